/// @file bind_render.cpp
/// @brief Cameras, lights, deep shadow maps, the renderer, images in memory
///        and EXR output for Python (image files through OIIO: bind_image_io.cpp).
#include "common.h"
#include "cumulo/error.h"
#include "cumulo/io/exr_attributes.h"
#include "cumulo/io/image.h"
#include "cumulo/light/dsm.h"
#include "cumulo/render/camera_desc.h"
#include "cumulo/render/camera_exr.h"
#include "cumulo/render/multiple_scattering.h"
#include "cumulo/render/renderer.h"

#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/variant.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <cmath>
#include <limits>
#include <optional>
#include <thread>

namespace cumulo::python {

namespace {
using V3 = std::array<double, 3>;
V3 get3(const double* d) { return {d[0], d[1], d[2]}; }
void set3(double* d, V3 v)
{
    d[0] = v[0];
    d[1] = v[1];
    d[2] = v[2];
}

/// A light with its map and gobo, as Python hands it to render().
struct RenderLightPy {
    light::LightDesc desc;
    std::shared_ptr<light::DeepShadowMap> dsm;
    std::shared_ptr<io::Gobo> gobo;
    std::shared_ptr<render::MsSource> ms;
    std::string layer;  ///< RenderLight::layer
};

light::LightType light_type(const std::string& s)
{
    if (s == "distant") return light::LightType::Distant;
    if (s == "spot") return light::LightType::Spot;
    if (s == "point") return light::LightType::Point;
    throw InputError("light type '" + s + "' (use distant, spot or point)");
}
light::ShadowGrid shadow_grid(const std::string& s)
{
    if (s == "frustum") return light::ShadowGrid::Frustum;
    if (s == "box") return light::ShadowGrid::Box;
    if (s == "none") return light::ShadowGrid::None;
    throw InputError("shadow '" + s + "' (use frustum, box or none)");
}
light::Decay decay(const std::string& s)
{
    if (s == "none") return light::Decay::None;
    if (s == "linear") return light::Decay::Linear;
    if (s == "quadratic") return light::Decay::Quadratic;
    throw InputError("decay '" + s + "' (use none, linear or quadratic)");
}
/// A light's own phase field: None (NaN in C++) takes the render's.
std::optional<double> own(double v) { return std::isnan(v) ? std::nullopt : std::optional<double>(v); }
double own_or_nan(std::optional<double> v) { return v ? *v : std::numeric_limits<double>::quiet_NaN(); }

#define OWNPROP(field)                                                                                                 \
    def_prop_rw(                                                                                                       \
        #field, [](const light::LightDesc& l) { return own(l.field); },                                                \
        [](light::LightDesc& l, std::optional<double> v) { l.field = own_or_nan(v); }, "None: the render's " #field)

// A RenderSettings field whose None (NaN) is the value fitted for the
// octave model (render::octave_params); a NaN given is bad input, not unset.
#define FITTEDPROP(field, range)                                                                                       \
    def_prop_rw(                                                                                                       \
        #field, [](const render::RenderSettings& r) { return own(r.field); },                                          \
        [](render::RenderSettings& r, std::optional<double> v) {                                                       \
            if (v && std::isnan(*v)) throw InputError("render setting " #field " must be in " range);                  \
            r.field = own_or_nan(v);                                                                                   \
        },                                                                                                             \
        "None: fitted for octave_camera's model")

light::MultipleScattering multiple_scattering(const std::string& s)
{
    if (s == "none") return light::MultipleScattering::None;
    if (s == "octaves") return light::MultipleScattering::Octaves;
    if (s == "full") return light::MultipleScattering::Full;
    throw InputError("multiple_scattering '" + s + "' (use none, octaves or full)");
}

light::GoboChannel gobo_channel(const std::string& s)
{
    if (s == "alpha") return light::GoboChannel::Alpha;
    if (s == "luminance") return light::GoboChannel::Luminance;
    throw InputError("gobo_channel '" + s + "' (use alpha or luminance)");
}

/// Runs @a fn on a worker thread without the GIL, this thread polling for
/// Ctrl-C and SIGTERM every 50 ms and waking as soon as it is done (a plain
/// sleep cost up to 50 ms at the end): a signal sets @a cancel (which @a fn
/// polls), and what its handler raised (KeyboardInterrupt for Ctrl-C,
/// cumulo.signals.Terminated for SIGTERM) is raised once @a fn has stopped.
/// @a poll (with the GIL) runs at each wake until a signal: a progress
/// report; if it raises, @a fn is cancelled and that is raised.
template <class Fn, class Poll>
auto run_interruptible(std::atomic<bool>& cancel, Fn&& fn, Poll&& poll) -> decltype(fn())
{
    using R = decltype(fn());
    std::optional<R> result;
    std::exception_ptr err;
    std::mutex mutex;
    std::condition_variable finished;
    bool done = false;
    std::optional<nb::python_error> signal_error;
    {
        nb::gil_scoped_release release;
        std::thread worker([&] {
            try {
                result.emplace(fn());
            } catch (...) {
                err = std::current_exception();
            }
            std::lock_guard<std::mutex> lock(mutex);
            done = true;
            finished.notify_one();
        });
        for (;;) {
            {
                std::unique_lock<std::mutex> lock(mutex);
                if (finished.wait_for(lock, std::chrono::milliseconds(50), [&] { return done; })) break;
            }
            nb::gil_scoped_acquire acquire;
            if (!signal_error && PyErr_CheckSignals() != 0) {
                signal_error.emplace();
                cancel = true;
            }
            if (!signal_error) {
                try {
                    poll();
                } catch (...) {
                    cancel = true;
                    worker.join();
                    throw;
                }
            }
        }
        worker.join();
    }
    if (signal_error) throw std::move(*signal_error);
    if (err) std::rethrow_exception(err);
    return std::move(*result);
}

template <class Fn>
auto run_interruptible(std::atomic<bool>& cancel, Fn&& fn) -> decltype(fn())
{
    return run_interruptible(cancel, std::forward<Fn>(fn), [] {});
}

using ImageArray = nb::ndarray<nb::numpy, float, nb::ndim<3>>;
using CImage3 = nb::ndarray<const float, nb::ndim<3>, nb::c_contig, nb::device::cpu>;
} // namespace

#define V3PROP(Class, field)                                                                                           \
    def_prop_rw(#field, [](const Class& o) { return get3(o.field); }, [](Class& o, V3 v) { set3(o.field, v); })

void bind_render(nb::module_& m)
{
    using nb::arg;
    nb::class_<render::CameraDesc>(m, "CameraDesc")
        .def(nb::init<>())
        .V3PROP(render::CameraDesc, position)
        .V3PROP(render::CameraDesc, aim)
        .V3PROP(render::CameraDesc, up)
        // The lens fields: None where not given (docs/cameras.md).
        .def_rw("fov", &render::CameraDesc::fov, "horizontal, degrees; None: 45 when no lens is given")
        .def_rw("focal", &render::CameraDesc::focal, "focal length, mm")
        .def_rw("aperture", &render::CameraDesc::aperture, "Maya horizontal film aperture, inches")
        .def_rw("vertical_aperture", &render::CameraDesc::vertical_aperture, "Maya vertical film aperture, inches")
        .def_rw("aperture_mm", &render::CameraDesc::aperture_mm, "Houdini / Nuke horizontal aperture, mm")
        .def_rw("vertical_aperture_mm", &render::CameraDesc::vertical_aperture_mm, "Nuke vertical aperture, mm")
        .def_rw("sensor_width_mm", &render::CameraDesc::sensor_width_mm, "Blender sensor width, mm")
        .def_rw("sensor_height_mm", &render::CameraDesc::sensor_height_mm, "Blender sensor height, mm")
        .def_rw("fit", &render::CameraDesc::fit, "auto | horizontal | vertical")
        .def_rw("width", &render::CameraDesc::width)
        .def_rw("height", &render::CameraDesc::height)
        .def_rw("near", &render::CameraDesc::near)
        .def_rw("far", &render::CameraDesc::far);
    m.def("validate_camera", [](const render::CameraDesc& d) { render::make_camera(d); }, arg("camera"));
    m.def("horizontal_fov", &render::horizontal_fov, arg("camera"),
          "The horizontal field of view, degrees, of the camera's lens at its resolution.");
    m.def("hfov_from_focal", &render::hfov_from_focal, arg("focal_mm"), arg("aperture_inches"));
    m.def(
        "camera_ray",
        [](const render::CameraDesc& d, float px, float py) {
            const render::Camera c = render::make_camera(d);
            const cumulo::Vec3 v = c.direction(px, py);
            return std::array<float, 3>{v.x, v.y, v.z};
        },
        arg("camera"), arg("px"), arg("py"), "World direction through film position (px, py) in pixels.");

    nb::class_<light::LightDesc>(m, "LightDesc")
        .def(nb::init<>())
        .def_rw("name", &light::LightDesc::name)
        .def_prop_rw(
            "type", [](const light::LightDesc& l) { return std::string(light::to_string(l.type)); },
            [](light::LightDesc& l, const std::string& s) { l.type = light_type(s); })
        .def_prop_rw(
            "shadow", [](const light::LightDesc& l) { return std::string(light::to_string(l.shadow)); },
            [](light::LightDesc& l, const std::string& s) { l.shadow = shadow_grid(s); })
        .def_prop_rw(
            "decay", [](const light::LightDesc& l) { return std::string(light::to_string(l.decay)); },
            [](light::LightDesc& l, const std::string& s) { l.decay = decay(s); })
        .V3PROP(light::LightDesc, color)
        .def_rw("intensity", &light::LightDesc::intensity)
        .V3PROP(light::LightDesc, direction)
        .V3PROP(light::LightDesc, position)
        .def_rw("cone", &light::LightDesc::cone)
        .def_rw("penumbra", &light::LightDesc::penumbra)
        .def_rw("dsm_k", &light::LightDesc::dsm_k)
        .def_prop_rw(
            "resolution",
            [](const light::LightDesc& l) {
                return std::array<int, 3>{l.resolution[0], l.resolution[1], l.resolution[2]};
            },
            [](light::LightDesc& l, std::array<int, 3> r) {
                for (int i = 0; i < 3; ++i) l.resolution[i] = r[i];
            })
        .def_rw("box_voxel_size", &light::LightDesc::box_voxel_size)
        .def_prop_rw(
            "gobo",
            [](const light::LightDesc& l) {
                return l.gobo.empty() ? std::nullopt : std::optional<std::string>(l.gobo);
            },
            [](light::LightDesc& l, std::optional<std::string> g) { l.gobo = g ? *g : std::string(); },
            "the gobo image's path; None: no gobo")
        .def_prop_rw(
            "gobo_channel", [](const light::LightDesc& l) { return std::string(light::to_string(l.gobo_channel)); },
            [](light::LightDesc& l, const std::string& s) { l.gobo_channel = gobo_channel(s); })
        .def_rw("angle", &light::LightDesc::angle)
        .def_rw("shadow_directions", &light::LightDesc::shadow_directions)
        .def_rw("phase_directions", &light::LightDesc::phase_directions)
        .def_prop_rw(
            "phase",
            [](const light::LightDesc& l) {
                return l.phase == render::PhaseKind::Inherit ? std::nullopt
                                                             : std::optional<std::string>(render::to_string(l.phase));
            },
            [](light::LightDesc& l, std::optional<std::string> s) {
                l.phase = s ? render::phase_kind(*s) : render::PhaseKind::Inherit;
            },
            "None: the render's phase")
        .OWNPROP(phase_g)
        .OWNPROP(phase_g2)
        .OWNPROP(phase_w)
        .OWNPROP(droplet_um)
        .def_prop_rw(
            "multiple_scattering",
            [](const light::LightDesc& l) {
                return l.multiple_scattering == light::MultipleScattering::Inherit
                    ? std::nullopt
                    : std::optional<std::string>(light::to_string(l.multiple_scattering));
            },
            [](light::LightDesc& l, std::optional<std::string> s) {
                l.multiple_scattering = s ? multiple_scattering(*s) : light::MultipleScattering::Inherit;
            },
            "None: the render's")
        .V3PROP(light::LightDesc, gobo_point)
        .V3PROP(light::LightDesc, gobo_normal)
        .V3PROP(light::LightDesc, gobo_up)
        .def_prop_rw(
            "gobo_size",
            [](const light::LightDesc& l) { return std::array<double, 2>{l.gobo_size[0], l.gobo_size[1]}; },
            [](light::LightDesc& l, std::array<double, 2> s) {
                l.gobo_size[0] = s[0];
                l.gobo_size[1] = s[1];
            });
    m.def("validate_light", &render::validate_light, arg("light"));
    m.def("validate_layer_name", &render::validate_layer_name, arg("name"), arg("what") = "layer",
          "Checks a name that becomes an EXR layer (letters, digits, '_'; not a name EXR readers use).");
    m.def("validate_settings", &render::validate_settings, arg("settings"));
    m.def("uses_octaves", &render::uses_octaves, arg("light"), arg("settings"),
          "Whether the light's scattering is computed by multiple-scattering octaves.");
    m.def("dsm_read_k", &render::dsm_read_k, arg("light"), arg("settings"),
          "The smallest extinction the light's shadow map is read with (DsmOptions.read_k).");
    m.def("uses_full", &render::uses_full, arg("light"), arg("settings"),
          "Whether the light's scattering is computed by full (photon-traced) multiple scattering.");
    m.def(
        "mie_fit",
        [](double d) {
            const render::MieFit f = render::mie_fit(d);
            return std::array<double, 4>{f.g_hg, f.g_d, f.alpha, f.w_d};
        },
        arg("droplet_um"), "Jendersie & d'Eon's (g_HG, g_D, alpha, w_D) for droplet diameter d (um).");
    m.def(
        "phase_table",
        [](const render::RenderSettings& S, const light::LightDesc& L) {
            // The table the light's scattering reads (phase averaged over its disc).
            const render::PhaseDesc p = render::light_phase(L, S);
            render::validate_phase(p, "phase");
            return render::phase_table(p, render::disc_angle(L));
        },
        arg("settings"), arg("light"),
        "The light's phase table (kernels/phase.h): p*4pi at s = i/(N-1), s = ((1 - cos theta)/2)^(1/4).");
    m.def(
        "check_light_placement",
        [](const render::Volume& v, const light::LightDesc& l) {
        // A frustum must be able to hold the cloud: fit one (cheap) now, so a
        // misplaced light fails before any map is built.
            if (l.shadow != light::ShadowGrid::Frustum) return;
            try {
                light::light_frustum(v, l);
            } catch (const InputError& e) {
                throw InputError("light '" + l.name + "': " + e.what());
            }
        },
        arg("volume"), arg("light"));

    nb::class_<render::RenderSettings>(m, "RenderSettings")
        .def(nb::init<>())
        .def_rw("step", &render::RenderSettings::step)
        .def_rw("step_world", &render::RenderSettings::step_world)
        .def_rw("K", &render::RenderSettings::K)
        .def_rw("density_scale", &render::RenderSettings::density_scale)
        .def_rw("cutoff", &render::RenderSettings::cutoff)
        .V3PROP(render::RenderSettings, color)
        .def_prop_rw(
            "phase", [](const render::RenderSettings& r) { return std::string(render::to_string(r.phase)); },
            [](render::RenderSettings& r, const std::string& s) {
                r.phase = render::phase_kind(s);
                if (r.phase == render::PhaseKind::Inherit) throw InputError("phase 'inherit' is for lights");
            })
        .def_rw("phase_g", &render::RenderSettings::phase_g)
        .def_rw("phase_g2", &render::RenderSettings::phase_g2)
        .def_rw("phase_w", &render::RenderSettings::phase_w)
        .def_rw("droplet_um", &render::RenderSettings::droplet_um)
        .def_prop_rw(
            "multiple_scattering",
            [](const render::RenderSettings& r) { return std::string(light::to_string(r.multiple_scattering)); },
            [](render::RenderSettings& r, const std::string& s) { r.multiple_scattering = multiple_scattering(s); })
        // None: the values fitted for octave_camera's model (octave_params).
        .def_prop_rw(
            "octaves",
            [](const render::RenderSettings& r) {
                return r.octaves > 0 ? std::optional<int>(r.octaves) : std::nullopt;
            },
            [](render::RenderSettings& r, std::optional<int> v) {
                if (v && *v < 1) throw InputError("render setting octaves must be 1..8");
                r.octaves = v ? *v : 0;
            },
            "None: fitted for octave_camera's model")
        .FITTEDPROP(octave_extinction, "(0, 1]")
        .FITTEDPROP(octave_scattering, "(0, 1]")
        .FITTEDPROP(octave_eccentricity, "[0, 1]")
        .def_rw("octave_strides", &render::RenderSettings::octave_strides)
        .def_rw("octave_camera", &render::RenderSettings::octave_camera)
        .def_rw("ms_photons", &render::RenderSettings::ms_photons)
        .def_rw("ms_voxel", &render::RenderSettings::ms_voxel)
        .def_rw("ms_max_bounces", &render::RenderSettings::ms_max_bounces)
        .def_rw("ms_delta_m", &render::RenderSettings::ms_delta_m)
        .def_rw("ground", &render::RenderSettings::ground)
        .def_rw("ground_height", &render::RenderSettings::ground_height)
        .V3PROP(render::RenderSettings, ground_albedo)
        .def_rw("ground_radius", &render::RenderSettings::ground_radius)
        .def_rw("deep_per_light", &render::RenderSettings::deep_per_light)
        .def_rw("deep_max_alpha", &render::RenderSettings::deep_max_alpha)
        .def_rw("deep_max_steps", &render::RenderSettings::deep_max_steps)
        .def_rw("dsm_lookup_spacing", &render::RenderSettings::dsm_lookup_spacing)
        .def_rw("seed", &render::RenderSettings::seed)
        .def_rw("jitter", &render::RenderSettings::jitter)
        .def_rw("tile", &render::RenderSettings::tile);

    nb::class_<render::Volume>(m, "Volume")
        .def_prop_ro("voxel_size", [](const render::Volume& v) { return v.voxel_size; })
        .def_prop_ro("bounds", [](const render::Volume& v) { return std::make_pair(get3(v.lo), get3(v.hi)); })
        .def_prop_ro("hash", [](const render::Volume& v) { return v.hash; })
        .def_prop_ro("max_value", [](const render::Volume& v) { return v.max_value; });
    m.def(
        "make_volume",
        [](const Grid& g) {
            auto fg = float_grid(g, "make_volume");
            nb::gil_scoped_release release;
            return render::make_volume(fg);
        },
        arg("density"));

    nb::class_<light::DsmOptions>(m, "DsmOptions")
        .def(nb::init<>())
        .def(nb::init<const light::DsmOptions&>(), arg("other"), "A copy.")
        .def_rw("dsm_step", &light::DsmOptions::dsm_step)
        .def_rw("dsm_cache", &light::DsmOptions::dsm_cache)
        .def_rw("read_k", &light::DsmOptions::read_k);
    nb::class_<light::DeepShadowMap>(m, "DeepShadowMap")
        .def_prop_ro("kind", [](const light::DeepShadowMap& d) { return std::string(light::to_string(d.kind)); })
        .def_ro("from_cache", &light::DeepShadowMap::from_cache)
        .def_ro("seconds", &light::DeepShadowMap::seconds)
        .def_ro("key", &light::DeepShadowMap::key)
        .def_ro("cache_path", &light::DeepShadowMap::cache_path)
        .def_ro("cache_rejected", &light::DeepShadowMap::cache_rejected)
        .def_prop_ro("grid", [](const light::DeepShadowMap& d) { return Grid{d.grid}; })
        .def(
            "sample",
            [](const light::DeepShadowMap& d, Points pts) {
                const render::BrickView& tri = d.bricks->view;
                const light::FrustumLookup frustum(d.frustum);
                std::vector<float> out(pts.shape(0));
                for (size_t i = 0; i < out.size(); ++i) {
                    const cumulo::Vec3 X{pts(i, 0), pts(i, 1), pts(i, 2)};
                    const cumulo::Vec3 ijk =
                        d.kind == light::ShadowGrid::Frustum ? frustum.to_index(X) : d.world_to_index.point(X);
                    out[i] = tri(ijk);
                }
                return to_numpy(std::move(out), {pts.shape(0)});
            },
            arg("points"), "Optical depth (trilinear) at world points.");
    m.def(
        "build_dsm",
        [](const render::Volume& v, const light::LightDesc& l, const light::DsmOptions& o) {
            render::validate_light(l);
            nb::gil_scoped_release release;
            return std::make_shared<light::DeepShadowMap>(light::build_dsm(v, l, o));
        },
        arg("volume"), arg("light"), arg("options"));
    m.def("dsm_key", &light::dsm_key, arg("volume"), arg("light"), arg("options"));
    m.def(
        "estimate_dsm_bytes",
        [](const render::Volume& v, const light::LightDesc& l, const light::DsmOptions& o) {
            render::validate_light(l);
            nb::gil_scoped_release release;
            return light::estimate_dsm_bytes(v, l, o);
        },
        arg("volume"), arg("light"), arg("options"), "Rough bytes the light's DSM holds while a frame renders.");
    m.def(
        "march_optical_depth",
        [](const render::Volume& v, const light::LightDesc& l, Points pts, double step) {
            std::vector<float> out(pts.shape(0));
            for (size_t i = 0; i < out.size(); ++i) {
                const double X[3] = {pts(i, 0), pts(i, 1), pts(i, 2)};
                out[i] = float(light::march_optical_depth(v, l, X, step));
            }
            return to_numpy(std::move(out), {pts.shape(0)});
        },
        arg("volume"), arg("light"), arg("points"), arg("step"), "Brute-force optical depth toward the light.");

    nb::class_<io::Gobo>(m, "Gobo")
        .def_ro("width", &io::Gobo::width)
        .def_ro("height", &io::Gobo::height)
        .def_ro("data", &io::Gobo::data, "The attenuation values, row-major, y = 0 the top row.")
        .def("mean", [](const io::Gobo& g) {
            double s = 0;
            for (float v : g.data) s += v;
            return g.data.empty() ? 0.0 : s / double(g.data.size());
        });
    nb::class_<io::Image>(m, "Image")
        .def(nb::init<>())
        .def(
            "__init__",
            [](io::Image* img, CImage3 a, std::vector<std::string> names) {
                if (a.shape(2) != names.size())
                    throw InputError("image: channel names do not match the array's last axis");
                new (img) io::Image(int(a.shape(1)), int(a.shape(0)), names);
                std::memcpy(img->data.data(), a.data(), img->data.size() * sizeof(float));
            },
            arg("array"), arg("channels"))
        .def_ro("width", &io::Image::width)
        .def_ro("height", &io::Image::height)
        .def_ro("channels", &io::Image::channels)
        .def_prop_ro(
            "array",
            [](nb::handle self) {
                io::Image& img = nb::cast<io::Image&>(self);
                return ImageArray(img.data.data(), {size_t(img.height), size_t(img.width), img.channels.size()}, self);
            },
            "A numpy view (height, width, channels) of the pixels (no copy).");
    nb::class_<io::ExrAttribute>(m, "ExrAttribute",
                                 "A typed EXR header attribute: value a str, int, float, 2 or 3 floats (v2f, v3f), "
                                 "4 rows of 4 floats (m44f, row vectors: p' = p M) or 8 floats "
                                 "(chromaticities: red, green, blue, white CIE xy).")
        .def(nb::init<std::string, io::ExrValue>(), arg("name"), arg("value"))
        .def_rw("name", &io::ExrAttribute::name)
        .def_rw("value", &io::ExrAttribute::value)
        .def("__repr__", [](const io::ExrAttribute& a) {
            return "ExrAttribute('" + a.name + "', " + nb::cast<std::string>(nb::repr(nb::cast(a.value))) + ")";
        });
    m.def(
        "read_exr_attributes",
        [](const std::string& path) {
            nb::gil_scoped_release release;
            return io::read_exr_attributes(path);
        },
        arg("path"),
        "The typed and string attributes of an EXR file's header (not those OpenEXR sets itself); "
        "[] for a file that is not OpenEXR.");
    m.def("carried_attributes", &io::carried_attributes, arg("attributes"),
          "Of attributes, those compositing carries from its input to its output (the camera's).");
    m.def(
        "camera_exr_attributes", [](const render::CameraDesc& d) { return render::camera_exr_attributes(d); },
        arg("camera"),
        "The camera's EXR header attributes: worldToCamera, worldToNDC (Nuke's convention, "
        "docs/rendering.md) and cumulo/camera/* (position, lens, clips).");
    nb::class_<io::ExrOptions>(m, "ExrOptions")
        .def(nb::init<>())
        .def_rw("half", &io::ExrOptions::half)
        .def_rw("compression", &io::ExrOptions::compression)
        .def_rw("zip_level", &io::ExrOptions::zip_level)
        .def_rw("attributes", &io::ExrOptions::attributes)
        .def_rw("typed_attributes", &io::ExrOptions::typed_attributes);
    m.def(
        "write_exr",
        [](const std::string& p, const io::Image& img, const io::ExrOptions& o) {
            nb::gil_scoped_release release;
            io::write_exr(p, img, o);
        },
        arg("path"), arg("image"), arg("options"));
    nb::class_<io::DeepImage>(m, "DeepImage")
        .def(nb::init<>())
        .def_ro("width", &io::DeepImage::width)
        .def_ro("height", &io::DeepImage::height)
        .def_ro("channels", &io::DeepImage::channels)
        .def_prop_ro("sample_count", &io::DeepImage::sample_count)
        .def_prop_ro(
            "counts",
            [](nb::handle self) {
                io::DeepImage& d = nb::cast<io::DeepImage&>(self);
                return nb::ndarray<nb::numpy, std::uint32_t, nb::ndim<2>>(d.count.data(),
                                                                          {size_t(d.height), size_t(d.width)}, self);
            },
            "Samples per pixel (height, width), a view.")
        .def_prop_ro(
            "offsets",
            [](nb::handle self) {
                io::DeepImage& d = nb::cast<io::DeepImage&>(self);
                return nb::ndarray<nb::numpy, std::uint32_t, nb::ndim<2>>(d.offset.data(),
                                                                          {size_t(d.height), size_t(d.width)}, self);
            },
            "First sample of each pixel (height, width), a view.")
        .def_prop_ro(
            "samples",
            [](nb::handle self) {
                io::DeepImage& d = nb::cast<io::DeepImage&>(self);
                return nb::ndarray<nb::numpy, float, nb::ndim<2>>(d.data.data(),
                                                                  {size_t(d.sample_count()), d.channels.size()}, self);
            },
            "All samples (N, channels), pixel by pixel, front to back, a view.");
    nb::class_<io::DeepExrOptions>(m, "DeepExrOptions")
        .def(nb::init<>())
        .def_rw("half", &io::DeepExrOptions::half)
        .def_rw("attributes", &io::DeepExrOptions::attributes)
        .def_rw("typed_attributes", &io::DeepExrOptions::typed_attributes);
    m.def(
        "write_deep_exr",
        [](const std::string& p, const io::DeepImage& d, const io::DeepExrOptions& o) {
            nb::gil_scoped_release release;
            io::write_deep_exr(p, d, o);
        },
        arg("path"), arg("image"), arg("options"));

    nb::class_<render::RenderStats>(m, "RenderStats")
        .def_ro("seconds", &render::RenderStats::seconds)
        .def_ro("density_lookups", &render::RenderStats::density_lookups)
        .def_ro("dsm_lookups", &render::RenderStats::dsm_lookups)
        .def_ro("threads", &render::RenderStats::threads);
    nb::class_<RenderLightPy>(m, "RenderLight")
        .def(
            "__init__",
            [](RenderLightPy* r, const light::LightDesc& d, std::shared_ptr<light::DeepShadowMap> dsm,
               std::shared_ptr<io::Gobo> gobo, std::shared_ptr<render::MsSource> ms, const std::string& layer) {
                new (r) RenderLightPy{d, std::move(dsm), std::move(gobo), std::move(ms), layer};
            },
            arg("light"), arg("dsm").none(), arg("gobo").none(), arg("ms").none() = nb::none(), arg("layer") = "",
            "layer: the EXR layer its pass is added to ('' = its name; lights naming one layer sum into it).")
        .def_ro("light", &RenderLightPy::desc)
        .def_ro("layer", &RenderLightPy::layer);

    nb::class_<render::MsSource>(m, "MsSource")
        .def_ro("key", &render::MsSource::key)
        .def_ro("photons", &render::MsSource::photons)
        .def_ro("mean_bounces", &render::MsSource::mean_bounces)
        .def_ro("seconds", &render::MsSource::seconds)
        .def_ro("from_cache", &render::MsSource::from_cache)
        .def_ro("cache_path", &render::MsSource::cache_path)
        .def_ro("cache_rejected", &render::MsSource::cache_rejected)
        .def_ro("cell", &render::MsSource::cell)
        .def_prop_ro("radiance",
                     [](const render::MsSource& s) {
                         return std::array<double, 3>{s.radiance[0], s.radiance[1], s.radiance[2]};
                     })
        .def_prop_ro("shape", [](const render::MsSource& s) { return std::array<int, 3>{s.n[0], s.n[1], s.n[2]}; })
        .def(
            "values",
            [](const render::MsSource& s) {
                // (z, y, x, 3), a copy: M = fluence / (4 pi I) per cell.
                auto* buf = new std::vector<float>(s.data);
                nb::capsule owner(buf, [](void* p) noexcept { delete static_cast<std::vector<float>*>(p); });
                return nb::ndarray<nb::numpy, float, nb::ndim<4>>(
                    buf->data(), {size_t(s.n[2]), size_t(s.n[1]), size_t(s.n[0]), size_t(3)}, owner);
            },
            "The source per cell (z, y, x, RGB): the light's scattered fluence / (4 pi I).")
        .def(
            "value_at",
            [](const render::MsSource& s, std::array<double, 3> X) {
                const Vec3 v = s.view()(Vec3{float(X[0]), float(X[1]), float(X[2])});
                return std::array<float, 3>{v.x, v.y, v.z};
            },
            arg("world_point"), "M at a world point, as the march reads it (trilinear).");
    m.def("estimate_ms_bytes", &render::estimate_ms_bytes, arg("volume"), arg("settings"));
    m.def(
        "build_ms_source",
        [](const render::Volume& v, const RenderLightPy& l, const render::RenderSettings& s, const std::string& cache) {
            const render::RenderLight rl{l.desc, l.dsm.get(), l.gobo.get(), nullptr};
            std::atomic<bool> cancel{false};
            return std::make_shared<render::MsSource>(
                run_interruptible(cancel, [&] { return render::build_ms_source(v, rl, s, cache, &cancel); }));
        },
        arg("volume"), arg("light"), arg("settings"), arg("cache") = "",
        "Traces the light's photons (or reads them from the cache folder): its full multiple-scattering source.");
    m.def(
        "build_ms_source",
        [](const render::Volume& v, const std::vector<RenderLightPy>& ls, const render::RenderSettings& s,
           const std::string& cache) {
            std::vector<render::RenderLight> rl;
            for (const auto& l : ls) rl.push_back({l.desc, l.dsm.get(), l.gobo.get(), nullptr, l.layer});
            std::atomic<bool> cancel{false};
            return std::make_shared<render::MsSource>(
                run_interruptible(cancel, [&] { return render::build_ms_source(v, rl, s, cache, &cancel); }));
        },
        arg("volume"), arg("lights"), arg("settings"), arg("cache") = "",
        "One source for a group of lights traced together (an environment light's directions): per unit of "
        "their summed intensity x colour (radiance).");

    m.def(
        "render",
        [](const render::Volume& v, const render::CameraDesc& cd, const std::vector<RenderLightPy>& lights,
           const render::RenderSettings& s, nb::object progress, bool want_deep) {
            const render::Camera cam = render::make_camera(cd);
            std::vector<render::RenderLight> rl;
            for (const auto& l : lights) rl.push_back({l.desc, l.dsm.get(), l.gobo.get(), l.ms.get(), l.layer});
            render::RenderControl ctl;
            render::RenderStats stats;
            io::DeepImage deep;
            auto report = [&] {
                if (!progress.is_none()) progress(ctl.tiles_done.load(), ctl.tiles_total.load());
            };
            io::Image img = run_interruptible(
                ctl.cancel, [&] { return render::render(v, cam, rl, s, &ctl, &stats, want_deep ? &deep : nullptr); },
                report);
            report();  // the last report (all tiles done): the polling stops at once
            return nb::make_tuple(std::move(img), stats, want_deep ? nb::cast(std::move(deep)) : nb::none());
        },
        arg("volume"), arg("camera"), arg("lights"), arg("settings"), arg("progress").none() = nb::none(),
        arg("deep") = false, "Returns (image, stats, deep image or None).");
}

} // namespace cumulo::python
