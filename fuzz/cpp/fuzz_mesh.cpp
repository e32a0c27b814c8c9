/// @file fuzz_mesh.cpp
/// @brief libFuzzer target: read_mesh on OBJ, PLY (ascii, binary both
///        endians) and OFF, or read_ply_vertices (points files), by the
///        extension CMake compiles it with (CUMULO_FUZZ_EXT).
#include "fuzz_input.h"

#include "cumulo/model/mesh.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size)
{
    return cumulo::fuzz::run(data, size, CUMULO_FUZZ_EXT, [](const std::string& path) {
#ifdef CUMULO_FUZZ_POINTS
        (void)cumulo::model::read_ply_vertices(path);
#else
        (void)cumulo::model::read_mesh(path);
#endif
    });
}
