/// @file fuzz_vdb.cpp
/// @brief libFuzzer target: the VDB reading path (cumulo::io::read_vdb, the
///        checks it makes before OpenVDB allocates, and describe_grid, what
///        `cumulo info` prints), and the one-grid reader by name.
#include "fuzz_input.h"

#include "cumulo/io/vdb_file.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size)
{
    static const bool init = (cumulo::io::initialize(), true);
    (void)init;
    return cumulo::fuzz::run(data, size, ".vdb", [](const std::string& path) {
        for (const auto& g : cumulo::io::read_vdb(path)) (void)cumulo::io::describe_grid(*g);
        (void)cumulo::io::read_vdb_grid(path, "density");
    });
}
