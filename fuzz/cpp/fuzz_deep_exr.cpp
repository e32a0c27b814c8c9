/// @file fuzz_deep_exr.cpp
/// @brief libFuzzer target: a deep (or flat) EXR as the compositing verbs
///        read it (comp::read_deep: samples, tidying, the display channels;
///        light_passes: the per-light layers).
#include "fuzz_input.h"

#include "cumulo/comp/files.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size)
{
    return cumulo::fuzz::run(data, size, ".exr", [](const std::string& path) {
        std::size_t untidy = 0;
        (void)cumulo::comp::read_deep(path, &untidy);
        (void)cumulo::comp::light_passes(path);
    });
}
