/// @file bind_image_io.cpp
/// @brief Image files through OpenImageIO for Python (cumulo._imageio):
///        PNG previews, reading images, gobos. The types they take and give
///        (Image, Gobo) are cumulo._core's.
#include "common.h"
#include "cumulo/io/image_io.h"

#include <nanobind/stl/array.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>

#include <memory>

namespace cumulo::python {

void bind_image_io(nb::module_& m)
{
    using nb::arg;
    m.def(
        "read_gobo",
        [](const std::string& path, bool alpha) {
            nb::gil_scoped_release release;
            return std::make_shared<io::Gobo>(io::read_gobo(path, alpha));
        },
        arg("path"), arg("use_alpha") = true);
    m.def(
        "write_png",
        [](const std::string& p, const io::Image& img, std::array<float, 3> bg) {
            nb::gil_scoped_release release;
            io::write_png(p, img, bg.data());
        },
        arg("path"), arg("image"), arg("background"));
    m.def(
        "read_image",
        [](const std::string& p, bool lin) {
            nb::gil_scoped_release release;
            return io::read_image(p, lin);
        },
        arg("path"), arg("linearize_srgb") = true);
}

} // namespace cumulo::python
