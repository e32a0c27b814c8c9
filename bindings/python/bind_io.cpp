/// @file bind_io.cpp
/// @brief cumulo.Grid and .vdb file I/O for Python.
#include "common.h"
#include "cumulo/error.h"
#include "cumulo/io/vdb_file.h"
#include "cumulo/grid_hash.h"

#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/array.h>

#include <openvdb/tools/Dense.h>

#include <cmath>

namespace cumulo::python {

openvdb::FloatGrid::Ptr float_grid(const Grid& g, const char* what)
{
    if (!g.ptr) throw InputError(std::string(what) + ": empty grid handle");
    auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g.ptr);
    if (!f)
        throw InputError(std::string(what) + ": grid '" + g.ptr->getName() + "' holds " + g.ptr->valueType() +
                         " values, not float");
    return f;
}

namespace {

nb::object meta_to_python(const openvdb::Metadata& m)
{
    using namespace openvdb;
    if (auto* v = dynamic_cast<const StringMetadata*>(&m)) return nb::str(v->value().c_str());
    if (auto* v = dynamic_cast<const BoolMetadata*>(&m)) return nb::bool_(v->value());
    if (auto* v = dynamic_cast<const Int32Metadata*>(&m)) return nb::int_(v->value());
    if (auto* v = dynamic_cast<const Int64Metadata*>(&m)) return nb::int_(v->value());
    if (auto* v = dynamic_cast<const FloatMetadata*>(&m)) return nb::float_(v->value());
    if (auto* v = dynamic_cast<const DoubleMetadata*>(&m)) return nb::float_(v->value());
    if (auto* v = dynamic_cast<const Vec3IMetadata*>(&m))
        return nb::make_tuple(v->value().x(), v->value().y(), v->value().z());
    if (auto* v = dynamic_cast<const Vec3SMetadata*>(&m))
        return nb::make_tuple(v->value().x(), v->value().y(), v->value().z());
    if (auto* v = dynamic_cast<const Vec3DMetadata*>(&m))
        return nb::make_tuple(v->value().x(), v->value().y(), v->value().z());
    return nb::str(m.str().c_str());
}

void set_meta(Grid& g, const std::string& key, nb::handle value)
{
    using namespace openvdb;
    try {
        if (nb::isinstance<nb::bool_>(value)) g.ptr->insertMeta(key, BoolMetadata(nb::cast<bool>(value)));
        else if (nb::isinstance<nb::int_>(value)) g.ptr->insertMeta(key, Int64Metadata(nb::cast<int64_t>(value)));
        else if (nb::isinstance<nb::float_>(value)) g.ptr->insertMeta(key, DoubleMetadata(nb::cast<double>(value)));
        else if (nb::isinstance<nb::str>(value)) g.ptr->insertMeta(key, StringMetadata(nb::cast<std::string>(value)));
        else if (nb::isinstance<nb::tuple>(value) || nb::isinstance<nb::list>(value)) {
            auto t = nb::cast<std::array<double, 3>>(value);
            g.ptr->insertMeta(key, Vec3DMetadata(Vec3d(t[0], t[1], t[2])));
        } else throw InputError("metadata '" + key + "': use bool, int, float, str or a 3-tuple");
    } catch (const nb::cast_error&) {
        throw InputError("metadata '" + key + "': use bool, a 64-bit int, float, str or a 3-tuple of numbers");
    } catch (const std::bad_cast&) {
        throw InputError("metadata '" + key + "': use bool, a 64-bit int, float, str or a 3-tuple of numbers");
    }
}

nb::dict metadata(const Grid& g)
{
    nb::dict d;
    for (auto it = g.ptr->beginMeta(); it != g.ptr->endMeta(); ++it)
        if (it->second) d[it->first.c_str()] = meta_to_python(*it->second);
    return d;
}

/// Index→world as a 4x4 matrix for column vectors (world = M · [i j k 1]ᵀ);
/// OpenVDB stores the transpose (row vectors).
std::array<std::array<double, 4>, 4> index_to_world(const Grid& g)
{
    const auto& xf = g.ptr->transform();
    if (!xf.isLinear()) throw InputError("grid '" + g.ptr->getName() + "' has a non-linear (frustum) transform");
    const openvdb::Mat4d m = xf.baseMap()->getAffineMap()->getMat4();
    std::array<std::array<double, 4>, 4> r{};
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) r[i][j] = m(j, i);
    return r;
}

openvdb::math::Transform::Ptr transform_from(const std::array<std::array<double, 4>, 4>& M)
{
    openvdb::Mat4d m;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            if (!std::isfinite(M[i][j])) throw InputError("index_to_world has a non-finite entry");
            m(j, i) = M[i][j];
        }
    if (std::fabs(m.det()) < 1e-300) throw InputError("index_to_world is singular");
    return openvdb::math::Transform::createLinearTransform(m);
}

nb::dict info_dict(const Grid& g)
{
    const io::GridInfo i = io::describe_grid(*g.ptr);
    nb::dict d;
    d["name"] = i.name;
    d["value_type"] = i.value_type;
    d["class"] = i.grid_class;
    d["transform"] = i.transform;
    d["linear"] = i.linear_transform;
    d["voxel_size"] = nb::make_tuple(i.voxel_size.x(), i.voxel_size.y(), i.voxel_size.z());
    if (i.index_bbox.empty()) {
        d["index_bbox"] = nb::none();
        d["world_bbox"] = nb::none();
    } else {
        const auto& b = i.index_bbox;
        d["index_bbox"] = nb::make_tuple(nb::make_tuple(b.min().x(), b.min().y(), b.min().z()),
                                         nb::make_tuple(b.max().x(), b.max().y(), b.max().z()));
        d["world_bbox"] = nb::make_tuple(nb::make_tuple(i.world_min.x(), i.world_min.y(), i.world_min.z()),
                                         nb::make_tuple(i.world_max.x(), i.world_max.y(), i.world_max.z()));
    }
    d["active_voxels"] = i.active_voxels;
    d["leaf_count"] = i.leaf_count;
    d["memory_bytes"] = i.memory_bytes;
    d["saved_as_half"] = i.saved_as_half;
    d["background"] = i.background;
    d["metadata"] = metadata(g);
    return d;
}

using Dense3 = nb::ndarray<float, nb::ndim<3>, nb::c_contig, nb::device::cpu>;
using CDense3 = nb::ndarray<const float, nb::ndim<3>, nb::c_contig, nb::device::cpu>;

/// Fills @a out (shape nx, ny, nz; C order, z fastest = OpenVDB's LayoutZYX)
/// with the grid's values over the box starting at @a origin.
void copy_to_array(const Grid& g, Dense3 out, std::array<int, 3> origin)
{
    auto fg = float_grid(g, "to_numpy");
    const openvdb::Coord lo(origin[0], origin[1], origin[2]);
    const openvdb::Coord hi = lo + openvdb::Coord(int(out.shape(0)) - 1, int(out.shape(1)) - 1, int(out.shape(2)) - 1);
    openvdb::tools::Dense<float, openvdb::tools::LayoutZYX> dense(openvdb::CoordBBox(lo, hi), out.data());
    nb::gil_scoped_release release;
    openvdb::tools::copyToDense(*fg, dense);
}

Grid grid_from_array(CDense3 array, std::array<int, 3> origin, std::array<std::array<double, 4>, 4> m, float background,
                     float tolerance, const std::string& name, const std::string& grid_class)
{
    auto xf = transform_from(m);
    auto grid = openvdb::FloatGrid::create(background);
    grid->setTransform(xf);
    grid->setName(name);
    grid->setGridClass(openvdb::GridBase::stringToGridClass(grid_class));
    const openvdb::Coord lo(origin[0], origin[1], origin[2]);
    const openvdb::Coord hi =
        lo + openvdb::Coord(int(array.shape(0)) - 1, int(array.shape(1)) - 1, int(array.shape(2)) - 1);
    // Read the numpy buffer in place (no copy): Dense wraps the pointer.
    openvdb::tools::Dense<const float, openvdb::tools::LayoutZYX> dense(openvdb::CoordBBox(lo, hi), array.data());
    {
        nb::gil_scoped_release release;
        openvdb::tools::copyFromDense(dense, *grid, tolerance);
    }
    return Grid{grid};
}

} // namespace

void bind_io(nb::module_& m)
{
    nb::class_<Grid>(m, "Grid", "A handle on an OpenVDB grid (shared, not copied).")
        .def_prop_rw(
            "name", [](const Grid& g) { return g.ptr->getName(); },
            [](Grid& g, const std::string& n) { g.ptr->setName(n); })
        .def_prop_ro("value_type", [](const Grid& g) { return g.ptr->valueType(); })
        .def_prop_rw(
            "grid_class", [](const Grid& g) { return openvdb::GridBase::gridClassToString(g.ptr->getGridClass()); },
            [](Grid& g, const std::string& c) { g.ptr->setGridClass(openvdb::GridBase::stringToGridClass(c)); },
            "'level set', 'fog volume', 'staggered' or 'unknown'")
        .def_prop_ro("voxel_size",
                     [](const Grid& g) {
                         const auto v = g.ptr->voxelSize();
                         return std::array<double, 3>{v.x(), v.y(), v.z()};
                     })
        .def_prop_ro("index_to_world", &index_to_world)
        .def_prop_ro("active_voxel_count", [](const Grid& g) { return g.ptr->activeVoxelCount(); })
        .def_prop_ro("active_bbox",
                     [](const Grid& g) -> nb::object {
                         const openvdb::CoordBBox b = g.ptr->evalActiveVoxelBoundingBox();
                         if (b.empty()) return nb::none();
                         return nb::make_tuple(nb::make_tuple(b.min().x(), b.min().y(), b.min().z()),
                                               nb::make_tuple(b.max().x(), b.max().y(), b.max().z()));
                     })
        .def_prop_rw(
            "save_float_as_half", [](const Grid& g) { return g.ptr->saveFloatAsHalf(); },
            [](Grid& g, bool h) { g.ptr->setSaveFloatAsHalf(h); })
        .def_prop_ro("background", [](const Grid& g) { return float_grid(g, "background")->background(); })
        .def("info", &info_dict, "What `cumulo info` prints, as a dict.")
        .def("metadata", &metadata, "Grid metadata as a dict of Python values.")
        .def("set_metadata", &set_meta, nb::arg("key"), nb::arg("value"))
        .def(
            "remove_metadata", [](Grid& g, const std::string& key) { g.ptr->removeMeta(key); }, nb::arg("key"),
            "Drops a metadata item (no error when absent).")
        .def(
            "copy", [](const Grid& g) { return Grid{g.ptr->deepCopyGrid()}; }, "A deep copy.")
        .def(
            "content_hash", [](const Grid& g) { return cumulo::content_hash(*float_grid(g, "content_hash")); },
            "64-bit hash of the values and topology (float grids).")
        .def("_copy_to_array", &copy_to_array, nb::arg("out"), nb::arg("origin"))
        .def("__repr__", [](const Grid& g) {
            return "<cumulo.Grid '" + g.ptr->getName() + "' " + g.ptr->valueType() + ", " +
                std::to_string(g.ptr->activeVoxelCount()) + " active voxels>";
        });

    m.def(
        "read_vdb",
        [](const std::string& path) {
            openvdb::GridPtrVec grids;
            {
                nb::gil_scoped_release release;
                grids = io::read_vdb(path);
            }
            std::vector<Grid> out;
            for (auto& g : grids) out.push_back(Grid{g});
            return out;
        },
        nb::arg("path"));
    m.def(
        "read_vdb_grid",
        [](const std::string& path, const std::string& name) {
            openvdb::GridBase::Ptr g;
            {
                nb::gil_scoped_release release;
                g = io::read_vdb_grid(path, name);
            }
            return Grid{g};
        },
        nb::arg("path"), nb::arg("name"), "One grid by name; the file's other grids are skipped, not read.");
    m.def(
        "write_vdb",
        [](const std::string& path, const std::vector<Grid>& grids) {
            openvdb::GridCPtrVec v;
            for (const Grid& g : grids) v.push_back(g.ptr);
            nb::gil_scoped_release release;
            io::write_vdb(path, v);
        },
        nb::arg("path"), nb::arg("grids"));
    m.def("_grid_from_array", &grid_from_array, nb::arg("array"), nb::arg("origin"), nb::arg("index_to_world"),
          nb::arg("background"), nb::arg("tolerance"), nb::arg("name"), nb::arg("grid_class"));
}

} // namespace cumulo::python
