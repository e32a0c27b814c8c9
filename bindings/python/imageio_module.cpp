/// @file imageio_module.cpp
/// @brief cumulo._imageio: everything that needs OpenImageIO (image files,
///        gobos, compositing). A module of its own so that importing
///        cumulo._core does not load OIIO and its ~260 shared libraries
///        (0.2 s of every command); cumulo imports it on first use.
#include "common.h"

namespace nb = nanobind;

NB_MODULE(_imageio, m)
{
    m.doc() = "cumulo's OpenImageIO part. Use the cumulo package, not this module.";
    // The types these functions take and return (Image, DeepImage,
    // ExrOptions) and the exception family are bound by _core; nanobind
    // shares them across modules by type name.
    nb::module_::import_("cumulo._core");
    cumulo::python::bind_image_io(m);
    cumulo::python::bind_comp(m);
}
