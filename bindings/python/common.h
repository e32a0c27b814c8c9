/// @file common.h
/// @brief Shared pieces of the nanobind bindings: the Grid handle and array helpers.
#pragma once
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <openvdb/openvdb.h>
#include <vector>

namespace cumulo::python {

namespace nb = nanobind;

/// What Python calls cumulo.Grid: a shared handle on any OpenVDB grid.
struct Grid {
    openvdb::GridBase::Ptr ptr;
};

/// The float grid inside, or InputError naming @a what.
openvdb::FloatGrid::Ptr float_grid(const Grid& g, const char* what);

using Points = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

/// A numpy array that owns @a data.
template <typename T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& data, std::initializer_list<size_t> shape)
{
    auto* heap = new std::vector<T>(std::move(data));
    nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
    return nb::ndarray<nb::numpy, T>(heap->data(), shape, owner);
}

void bind_io(nb::module_& m);
void bind_model(nb::module_& m);
void bind_render(nb::module_& m);
void bind_image_io(nb::module_& m);  // cumulo._imageio
void bind_comp(nb::module_& m);      // cumulo._imageio

} // namespace cumulo::python
