/// @file fuzz_gobo.cpp
/// @brief libFuzzer target: a gobo image as a light reads it
///        (io::read_gobo: OpenImageIO, the EXR checks before it, the
///        colour conversion to the working space, the luminance or alpha
///        map), by the extension CMake compiles it with (CUMULO_FUZZ_EXT).
#include "fuzz_input.h"

#include "cumulo/io/color.h"
#include "cumulo/io/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size)
{
    static const cumulo::io::ColorConfig config(CUMULO_OCIO_CONFIG);
    static const cumulo::io::ColorIn colors{&config, "lin_rec709", ""};
    return cumulo::fuzz::run(data, size, CUMULO_FUZZ_EXT, [](const std::string& path) {
        (void)cumulo::io::read_gobo(path, /*use_alpha=*/true, colors);
        (void)cumulo::io::read_gobo(path, /*use_alpha=*/false, colors);
    });
}
