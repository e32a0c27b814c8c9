/// @file bind_model.cpp
/// @brief cumulo modelling kernels for Python (the orchestration lives in
///        python/cumulo/model.py).
#include "common.h"
#include "cumulo/error.h"
#include "cumulo/model/advect.h"
#include "cumulo/model/displace.h"
#include "cumulo/model/evolve.h"
#include "cumulo/memory.h"
#include "cumulo/model/level_set.h"
#include "cumulo/model/mesh.h"
#include "cumulo/model/primitives.h"

#include <nanobind/stl/array.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Interpolation.h>

namespace cumulo::python {

namespace {
using V3 = std::array<double, 3>;
V3 from_vec(const openvdb::Vec3d& v) { return {v.x(), v.y(), v.z()}; }
openvdb::Vec3d to_vec(const V3& v) { return {v[0], v[1], v[2]}; }
} // namespace

void bind_model(nb::module_& m)
{
    using namespace cumulo::model;
    using nb::arg;

    nb::class_<noise::FractalParams>(m, "FractalParams")
        .def(nb::init<>())
        .def_rw("octaves", &noise::FractalParams::octaves)
        .def_rw("fjump", &noise::FractalParams::fjump)
        .def_rw("roughness", &noise::FractalParams::roughness)
        .def_rw("frequency", &noise::FractalParams::frequency)
        .def_prop_rw(
            "translate",
            [](const noise::FractalParams& p) {
                return std::array<float, 3>{p.translate[0], p.translate[1], p.translate[2]};
            },
            [](noise::FractalParams& p, std::array<float, 3> t) {
                for (int i = 0; i < 3; ++i) p.translate[i] = t[i];
            });

    nb::class_<NoiseLayer>(m, "NoiseLayer")
        .def(nb::init<>())
        .def_rw("fractal", &NoiseLayer::fractal)
        .def_rw("amplitude", &NoiseLayer::amplitude)
        .def_rw("gamma", &NoiseLayer::gamma)
        .def_rw("billow", &NoiseLayer::billow)
        .def_rw("scale", &NoiseLayer::scale)
        .def_rw("offset", &NoiseLayer::offset)
        .def_rw("seed", &NoiseLayer::seed);

    nb::class_<Advection>(m, "Advection")
        .def(nb::init<>())
        .def_rw("field_a", &Advection::field_a)
        .def_rw("field_b", &Advection::field_b)
        .def_rw("strength", &Advection::strength)
        .def_rw("time", &Advection::time)
        .def_rw("substeps", &Advection::substeps)
        .def_rw("masked", &Advection::masked)
        .def_prop_rw(
            "mask_from", [](const Advection& a) { return from_vec(a.mask_from); },
            [](Advection& a, V3 v) { a.mask_from = to_vec(v); })
        .def_prop_rw(
            "mask_to", [](const Advection& a) { return from_vec(a.mask_to); },
            [](Advection& a, V3 v) { a.mask_to = to_vec(v); })
        .def_prop_rw(
            "linear",
            [](const Advection& a) {
                std::array<double, 9> m;
                for (int i = 0; i < 9; ++i) m[i] = a.linear(i / 3, i % 3);
                return m;
            },
            [](Advection& a, std::array<double, 9> m) {
                for (int i = 0; i < 9; ++i) a.linear(i / 3, i % 3) = m[i];
            },
            "The linear flow L (row-major 3x3, per unit time): v += L·(x − linear_origin).")
        .def_prop_rw(
            "linear_origin", [](const Advection& a) { return from_vec(a.linear_origin); },
            [](Advection& a, V3 v) { a.linear_origin = to_vec(v); });

    nb::class_<Evolution>(m, "Evolution")
        .def(nb::init<>())
        .def_rw("flow", &Evolution::flow)
        .def_prop_rw(
            "drift", [](const Evolution& e) { return from_vec(e.drift); },
            [](Evolution& e, V3 v) { e.drift = to_vec(v); })
        .def_rw("flat_base", &Evolution::flat_base)
        .def_rw("base_height", &Evolution::base_height);

    nb::class_<CharacteristicMap>(m, "CharacteristicMap")
        .def(
            "__init__",
            [](CharacteristicMap* self, const Grid& density, const Grid& surface, const Evolution& e, double reach) {
                auto d = float_grid(density, "CharacteristicMap density");
                auto s = float_grid(surface, "CharacteristicMap surface");
                nb::gil_scoped_release release;
                new (self) CharacteristicMap(d, s, e, reach);
            },
            arg("density"), arg("surface"), arg("evolution"), arg("reach"))
        .def(
            "step",
            [](CharacteristicMap& c, double dt) {
                nb::gil_scoped_release release;
                c.step(dt);
            },
            arg("dt"))
        .def_prop_ro("time", &CharacteristicMap::time)
        .def("density",
             [](const CharacteristicMap& c) {
                 nb::gil_scoped_release release;
                 return Grid{c.density()};
             })
        .def("surface",
             [](const CharacteristicMap& c) {
                 nb::gil_scoped_release release;
                 return Grid{c.surface()};
             })
        .def(
            "velocity",
            [](const CharacteristicMap& c, const Grid& density, const std::string& name) {
                auto d = float_grid(density, "velocity");
                nb::gil_scoped_release release;
                return Grid{c.velocity(*d, name)};
            },
            arg("density"), arg("name") = "vel");

    nb::class_<Sphere>(m, "Sphere")
        .def(nb::init<>())
        .def(
            "__init__", [](Sphere* s, V3 c, double r) { new (s) Sphere{to_vec(c), r}; }, arg("center"), arg("radius"))
        .def_prop_rw(
            "center", [](const Sphere& s) { return from_vec(s.center); }, [](Sphere& s, V3 v) { s.center = to_vec(v); })
        .def_rw("radius", &Sphere::radius);

    nb::class_<SphereCluster>(m, "SphereCluster")
        .def(nb::init<>())
        .def_rw("spheres", &SphereCluster::spheres)
        .def_rw("base_height", &SphereCluster::base_height)
        .def_rw("flatten_base", &SphereCluster::flatten_base)
        .def("bounds", [](const SphereCluster& c) {
            auto [lo, hi] = c.bounds();
            return std::pair<V3, V3>(from_vec(lo), from_vec(hi));
        });
    m.def("default_cloud", &default_cloud, "The demo cloud's sphere cluster.");

    nb::class_<Mesh>(m, "Mesh")
        .def_prop_ro("point_count", [](const Mesh& s) { return s.points.size(); })
        .def_prop_ro("triangle_count", [](const Mesh& s) { return s.triangles.size(); })
        .def_prop_ro("quad_count", [](const Mesh& s) { return s.quads.size(); })
        .def("bounds",
             [](const Mesh& s) {
                 auto [lo, hi] = s.bounds();
                 return std::pair<V3, V3>(from_vec(lo), from_vec(hi));
             })
        .def("surface_area", &Mesh::surface_area)
        .def(
            "scaled",
            [](const Mesh& s, double k, V3 t) {
                Mesh o = s;
                for (auto& p : o.points) p = openvdb::Vec3s(openvdb::Vec3d(p) * k + to_vec(t));
                return o;
            },
            arg("factor"), arg("translate") = V3{0, 0, 0}, "A copy scaled by factor, then translated.");

    nb::class_<MeshTopology>(m, "MeshTopology")
        .def_ro("edge_count", &MeshTopology::edge_count)
        .def_ro("boundary_edges", &MeshTopology::boundary_edges)
        .def_ro("nonmanifold_edges", &MeshTopology::nonmanifold_edges)
        .def_ro("hole_diameters", &MeshTopology::hole_diameters)
        .def("closed", &MeshTopology::closed);

    nb::class_<MeshConversion>(m, "MeshConversion")
        .def_ro("closed", &MeshConversion::closed)
        .def_ro("boundary_edges", &MeshConversion::boundary_edges)
        .def_ro("nonmanifold_edges", &MeshConversion::nonmanifold_edges)
        .def_ro("holes", &MeshConversion::holes)
        .def_ro("widest_hole", &MeshConversion::widest_hole)
        .def_ro("closing_radius", &MeshConversion::closing_radius)
        .def_ro("method", &MeshConversion::method);

    m.def("read_mesh", &read_mesh, arg("path"), nb::call_guard<nb::gil_scoped_release>());
    m.def(
        "make_mesh",
        [](const std::string& where, Points points, std::vector<int> counts, std::vector<int> indices) {
            std::vector<openvdb::Vec3s> p(points.shape(0));
            for (size_t i = 0; i < p.size(); ++i) p[i] = openvdb::Vec3s(points(i, 0), points(i, 1), points(i, 2));
            nb::gil_scoped_release release;
            return make_mesh(where, p, counts, indices);
        },
        arg("where"), arg("points"), arg("face_counts"), arg("face_indices"),
        "A Mesh from points (N, 3) float32, face vertex counts and face vertex indices (USD's layout).");
    m.def(
        "read_ply_vertices",
        [](const std::string& path) {
            PlyVertices v;
            {
                nb::gil_scoped_release release;
                v = read_ply_vertices(path);
            }
            nb::dict out;
            for (size_t c = 0; c < v.names.size(); ++c) {
                const size_t n = v.values[c].size();
                out[v.names[c].c_str()] = nb::make_tuple(v.types[c], to_numpy(std::move(v.values[c]), {n}));
            }
            return out;
        },
        arg("path"),
        "A PLY file's vertex columns: {name: (PLY type, float32 array)} in the file's order (the mesh "
        "reader's checks; faces and list properties skipped).");
    m.def("analyze_topology", &analyze_topology, arg("mesh"));
    m.def(
        "mesh_to_level_set",
        [](const Mesh& mesh, double vs, double hw, double r) {
            MeshConversion rep;
            openvdb::FloatGrid::Ptr g;
            {
                nb::gil_scoped_release release;
                g = mesh_to_level_set(mesh, vs, hw, r, &rep);
            }
            return std::make_pair(Grid{g}, rep);
        },
        arg("mesh"), arg("voxel_size"), arg("half_width") = 3.0, arg("closing_radius") = -1.0);
    m.def(
        "sphere_cluster_level_set",
        [](const SphereCluster& c, double vs, double hw) {
            nb::gil_scoped_release release;
            return Grid{sphere_cluster_level_set(c, vs, hw)};
        },
        arg("cluster"), arg("voxel_size"), arg("half_width") = 3.0);
    m.def(
        "displace",
        [](const Grid& g, const NoiseLayer& layer, const NoiseLayer* prev, double hw, const NoiseLayer* next) {
            auto fg = float_grid(g, "displace");
            nb::gil_scoped_release release;
            return Grid{displace(*fg, layer, prev, hw, next)};
        },
        arg("surface"), arg("layer"), arg("previous").none() = nb::none(), arg("half_width") = 3.0,
        arg("next").none() = nb::none());
    m.def("validate_layer", &validate, arg("layer"), arg("where"));
    m.def(
        "advect",
        [](const Grid& g, const Advection& a, double hw) {
            auto fg = float_grid(g, "advect");
            nb::gil_scoped_release release;
            return Grid{advect(*fg, a, hw)};
        },
        arg("surface"), arg("advection"), arg("half_width") = 3.0);
    m.def("validate_advection", [](const Advection& a) { make_velocity(a); }, arg("advection"));
    m.def(
        "velocity_grid",
        [](const Grid& g, const Advection& a, const std::string& name) {
            auto fg = float_grid(g, "velocity_grid");
            nb::gil_scoped_release release;
            return Grid{velocity_grid(*fg, a, name)};
        },
        arg("density"), arg("advection"), arg("name") = "vel",
        "The advection's flow at the density's active voxels: a vec3 grid for motion blur.");
    m.def(
        "fog_from_level_set",
        [](const Grid& g, double falloff, double scale) {
            auto fg = float_grid(g, "fog_from_level_set");
            nb::gil_scoped_release release;
            return Grid{fog_from_level_set(*fg, falloff, scale)};
        },
        arg("surface"), arg("falloff"), arg("scale") = 1.0);
    m.def(
        "cut_below",
        [](const Grid& g, double height, double hw) {
            auto fg = float_grid(g, "cut_below");
            nb::gil_scoped_release release;
            return Grid{cut_below(*fg, height, hw)};
        },
        arg("surface"), arg("height"), arg("half_width") = 3.0,
        "The level set with everything below y = height removed (a flat cloud base).");
    m.def(
        "rebuild",
        [](const Grid& g, double ex, double in, double iso, double vs) {
            auto fg = float_grid(g, "rebuild");
            nb::gil_scoped_release release;
            return Grid{rebuild(*fg, ex, in, iso, vs)};
        },
        arg("surface"), arg("exterior_voxels") = 3.0, arg("interior_voxels") = 3.0, arg("isovalue") = 0.0,
        arg("voxel_size") = 0.0, "levelSetRebuild; voxel_size > 0 resamples to it.");
    m.def(
        "merge_grids",
        [](const std::vector<Grid>& grids, const std::string& op) {
            if (grids.empty()) throw InputError("merge_grids: no grids");
            if (op != "max" && op != "min" && op != "replace")
                throw InputError("merge_grids: op must be 'max', 'min' or 'replace', got '" + op + "'");
            for (const Grid& g : grids) {
                if (!g.ptr) throw InputError("merge_grids: empty grid handle");
                if (g.ptr->transform() != grids[0].ptr->transform())
                    throw InputError("merge_grids: the grids need the same transform (voxel size and offset)");
                if (g.ptr->type() != grids[0].ptr->type())
                    throw InputError("merge_grids: the grids hold different value types");
            }
            nb::gil_scoped_release release;
            // OpenVDB's composites (each steals the second grid's tree, so
            // it gets a copy): compMax for fog densities, compMin for level
            // sets (the union of their interiors), compReplace for the rest.
            auto merge = [&](auto typed) -> openvdb::GridBase::Ptr {
                using GridT = typename decltype(typed)::element_type;
                typename GridT::Ptr out = openvdb::gridPtrCast<GridT>(grids[0].ptr)->deepCopy();
                for (size_t i = 1; i < grids.size(); ++i) {
                    typename GridT::Ptr other = openvdb::gridPtrCast<GridT>(grids[i].ptr)->deepCopy();
                    if constexpr (std::is_same_v<GridT, openvdb::FloatGrid>) {
                        if (op == "max") openvdb::tools::compMax(*out, *other);
                        else if (op == "min") openvdb::tools::compMin(*out, *other);
                        else openvdb::tools::compReplace(*out, *other);
                    } else {
                        if (op != "replace") throw InputError("merge_grids: vector grids merge only by 'replace'");
                        openvdb::tools::compReplace(*out, *other);
                    }
                }
                return out;
            };
            if (openvdb::gridPtrCast<openvdb::FloatGrid>(grids[0].ptr)) return Grid{merge(openvdb::FloatGrid::Ptr())};
            if (openvdb::gridPtrCast<openvdb::Vec3SGrid>(grids[0].ptr)) return Grid{merge(openvdb::Vec3SGrid::Ptr())};
            throw InputError("merge_grids: float or vec3s grids only, got " + grids[0].ptr->valueType());
        },
        arg("grids"), arg("op"),
        "One grid from several of the same transform: 'max' (fog densities), 'min' (level sets: the union), "
        "'replace' (later grids' active values win; vec3 velocity grids).");
    m.def(
        "default_voxel_size", [](V3 lo, V3 hi, double n) { return default_voxel_size(to_vec(lo), to_vec(hi), n); },
        arg("lo"), arg("hi"), arg("voxels_across") = 200.0);
    m.def("check_voxel_size", &check_voxel_size, arg("value"), arg("field"));
    m.def("estimate_band_bytes", &estimate_band_bytes, arg("area"), arg("voxel_size"), arg("band_voxels"));
    m.def("check_memory", &check_memory, arg("bytes"), arg("what"), arg("advice") = "use a larger voxel size");
    m.def("available_memory_bytes", [] { return available_memory_bytes(); });

    // Samplers for tests and tools: world points (N, 3) float32 → arrays.
    m.def(
        "sample_grid",
        [](const Grid& g, Points pts) {
            auto fg = float_grid(g, "sample_grid");
            std::vector<float> out(pts.shape(0));
            const openvdb::FloatGrid::ConstAccessor acc = fg->getConstAccessor();
            openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> s(
                acc, fg->transform());
            for (size_t i = 0; i < out.size(); ++i)
                out[i] = s.wsSample(openvdb::Vec3d(pts(i, 0), pts(i, 1), pts(i, 2)));
            return to_numpy(std::move(out), {pts.shape(0)});
        },
        arg("grid"), arg("points"), "Trilinear samples at world points.");
    m.def(
        "sample_velocity",
        [](const Advection& a, Points pts) {
            const CurlNoiseVelocity v = make_velocity(a);
            std::vector<float> out(pts.shape(0) * 3);
            for (size_t i = 0; i < pts.shape(0); ++i) {
                const float x[3] = {pts(i, 0), pts(i, 1), pts(i, 2)};
                v.eval(x, &out[3 * i]);
            }
            return to_numpy(std::move(out), {pts.shape(0), 3});
        },
        arg("advection"), arg("points"));
    m.def(
        "sample_noise",
        [](const NoiseLayer& layer, Points pts) {
            const noise::FractalNoise n = make_noise(layer);
            std::vector<float> out(pts.shape(0) * 4);
            for (size_t i = 0; i < pts.shape(0); ++i) {
                const float x[3] = {pts(i, 0), pts(i, 1), pts(i, 2)};
                out[4 * i] = n.eval(x, &out[4 * i + 1]);
            }
            return to_numpy(std::move(out), {pts.shape(0), 4});
        },
        arg("layer"), arg("points"), "Fractal noise value and gradient: columns f, df/dx, df/dy, df/dz.");
    m.def(
        "sample_displacement",
        [](const NoiseLayer& layer, const NoiseLayer* prev, Points pts) {
            const LayerDisplacement D(layer, prev);
            std::vector<float> out(pts.shape(0));
            for (size_t i = 0; i < out.size(); ++i) {
                const float x[3] = {pts(i, 0), pts(i, 1), pts(i, 2)};
                out[i] = D(x);
            }
            return to_numpy(std::move(out), {pts.shape(0)});
        },
        arg("layer"), arg("previous").none(), arg("points"));
}

} // namespace cumulo::python
