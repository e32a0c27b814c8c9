/// @file module.cpp
/// @brief cumulo._core: the exception family, thread control, and the
///        submodules' bindings.
#include "common.h"
#include "cumulo/error.h"
#include "cumulo/io/vdb_file.h"

#include <tbb/global_control.h>

#include <memory>

namespace nb = nanobind;

namespace {
std::unique_ptr<tbb::global_control> g_threads;

void set_threads(int n)
{
    g_threads.reset();
    if (n > 0)
        g_threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, size_t(n));
}

int get_threads() { return int(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)); }
} // namespace

NB_MODULE(_core, m)
{
    m.doc() = "cumulo's C++ core (OpenVDB, OpenEXR, TBB). Use the cumulo package, not this module.";
    // Translators are tried newest first: register the base before subclasses.
    static nb::exception<cumulo::Error> error(m, "Error");
    static nb::exception<cumulo::IoError> io_error(m, "IoError", error);
    static nb::exception<cumulo::ParseError> parse_error(m, "ParseError", error);
    static nb::exception<cumulo::InputError> input_error(m, "InputError", error);

    cumulo::io::initialize();
    m.def("set_threads", &set_threads, nb::arg("n"),
          "Limit TBB to n threads (0: no limit). Results do not depend on it.");
    m.def("get_threads", &get_threads, "The number of threads TBB may use now.");

    cumulo::python::bind_io(m);
    cumulo::python::bind_model(m);
    cumulo::python::bind_render(m);
}
