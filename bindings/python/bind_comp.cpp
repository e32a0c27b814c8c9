/// @file bind_comp.cpp
/// @brief Compositing for Python: pass regrading, deep flatten / merge /
///        holdout, depth maps, and deep images read back or built from arrays.
#include "common.h"
#include "cumulo/error.h"
#include "cumulo/io/compositing.h"

#include <nanobind/stl/array.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cstring>

namespace cumulo::python {

namespace {
using Counts = nb::ndarray<const std::uint32_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Samples = nb::ndarray<const float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
} // namespace

void bind_comp(nb::module_& m)
{
    using nb::arg;
    nb::class_<io::PassGrade>(m, "PassGrade")
        .def(nb::init<>())
        .def(
            "__init__",
            [](io::PassGrade* g, const std::string& name, std::array<float, 3> color, float intensity) {
                new (g) io::PassGrade{name, {color[0], color[1], color[2]}, intensity};
            },
            arg("name"), arg("color") = std::array<float, 3>{1, 1, 1}, arg("intensity") = 1.0f)
        .def_rw("name", &io::PassGrade::name)
        .def_prop_rw(
            "color", [](const io::PassGrade& g) { return std::array<float, 3>{g.color[0], g.color[1], g.color[2]}; },
            [](io::PassGrade& g, std::array<float, 3> c) {
                for (int i = 0; i < 3; ++i) g.color[i] = c[i];
            })
        .def_rw("intensity", &io::PassGrade::intensity);

    m.def(
        "light_passes",
        [](const std::string& p) {
            nb::gil_scoped_release release;
            return io::light_passes(p);
        },
        arg("path"), "The light passes (<name>.R/.G/.B) of a flat image, in channel order.");
    m.def(
        "comp",
        [](const std::string& in, const std::vector<io::PassGrade>& grades, const std::string& plate) {
            nb::gil_scoped_release release;
            return io::comp(in, grades, plate);
        },
        arg("input"), arg("grades"), arg("plate") = "",
        "Regraded light passes summed into a new beauty (R, G, B, A, graded passes, Z), optionally over a plate.");
    m.def(
        "deep_flatten_image",
        [](const std::string& in) {
            nb::gil_scoped_release release;
            return io::deep_flatten(in);
        },
        arg("input"), "The flattened deep image (ImageBufAlgo::flatten), float, display window.");
    m.def(
        "deep_flatten",
        [](const std::string& in, const std::string& out) {
            nb::gil_scoped_release release;
            io::deep_flatten(in, out);
        },
        arg("input"), arg("output"));
    m.def(
        "deep_merge",
        [](const std::vector<std::string>& in, const std::string& out, bool cull) {
            nb::gil_scoped_release release;
            io::deep_merge(in, out, cull);
        },
        arg("inputs"), arg("output"), arg("occlusion_cull") = false);
    m.def(
        "deep_holdout",
        [](const std::string& src, const std::string& holdout, const std::string& out) {
            nb::gil_scoped_release release;
            io::deep_holdout(src, holdout, out);
        },
        arg("source"), arg("holdout"), arg("output"));
    m.def(
        "depth",
        [](const std::string& in, bool normalized) {
            nb::gil_scoped_release release;
            return io::depth(in, normalized);
        },
        arg("input"), arg("normalized") = false, "Depth map: Z, A (or Y = normalized reversed depth, A).");
    m.def(
        "depth_range",
        [](const std::string& in) {
            nb::gil_scoped_release release;
            return io::depth_range(in);
        },
        arg("input"), "(z_min, z_max) over the covered pixels.");
    m.def(
        "read_deep_exr",
        [](const std::string& p) {
            nb::gil_scoped_release release;
            return io::read_deep_exr(p);
        },
        arg("path"), "A deep EXR, canonical: display window, R, G, B, A, Z, ZBack first, tidy, float.");
    m.def(
        "deep_untidy_pixels",
        [](const std::string& p) {
            nb::gil_scoped_release release;
            std::size_t n = 0;
            io::read_deep_exr(p, &n);
            return n;
        },
        arg("path"), "How many pixels of a deep EXR are not tidy (unsorted, overlapping or coincident samples).");
    m.def("is_tidy", &io::is_tidy, arg("image"), "Samples sorted front to back and not overlapping.");
    m.def(
        "make_deep_image",
        [](const std::vector<std::string>& channels, Counts counts, Samples samples) {
            io::DeepImage d;
            d.height = int(counts.shape(0));
            d.width = int(counts.shape(1));
            d.channels = channels;
            if (samples.shape(1) != channels.size())
                throw InputError("make_deep_image: samples have " + std::to_string(samples.shape(1)) + " columns for " +
                                 std::to_string(channels.size()) + " channels");
            const size_t npix = size_t(d.width) * d.height;
            d.count.assign(counts.data(), counts.data() + npix);
            d.offset.resize(npix);
            std::uint64_t total = 0;
            for (size_t p = 0; p < npix; ++p) {
                d.offset[p] = std::uint32_t(total);
                total += d.count[p];
            }
            if (total != samples.shape(0))
                throw InputError("make_deep_image: the counts add up to " + std::to_string(total) + " samples, got " +
                                 std::to_string(samples.shape(0)));
            d.data.assign(samples.data(), samples.data() + total * channels.size());
            return d;
        },
        arg("channels"), arg("counts"), arg("samples"),
        "A DeepImage from per-pixel counts (height, width) and samples (N, channels), pixel by pixel.");
}

} // namespace cumulo::python
