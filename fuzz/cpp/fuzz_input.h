/// @file fuzz_input.h
/// @brief What every fuzz target shares: the input bytes as a file (cumulo's
///        readers take paths, as the CLI does), and the rule that a reader
///        may only fail with cumulo's exception family.
#pragma once
#include "cumulo/error.h"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <unistd.h>

namespace cumulo::fuzz {

/// Writes the input to a file of this process (in /dev/shm when there is one:
/// the readers see a real file, at memory speed) and returns its path.
inline std::string as_file(const std::uint8_t* data, std::size_t size, const char* ext)
{
    static const std::string dir = [] {
        const char* shm = "/dev/shm";
        return std::string(access(shm, W_OK) == 0 ? shm : "/tmp");
    }();
    const std::string path = dir + "/cumulo-fuzz-" + std::to_string(getpid()) + ext;
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();
    if (size && std::fwrite(data, 1, size, f) != size) std::abort();
    std::fclose(f);
    return path;
}

/// Runs @a read on the input. A cumulo::Error (the one family bad input may
/// raise: it names the file and the field) is the expected refusal; any other
/// exception escapes, and libFuzzer reports it as a crash, as it does a
/// sanitizer finding, a timeout or an allocation over -malloc_limit_mb.
template <class F>
int run(const std::uint8_t* data, std::size_t size, const char* ext, F&& read)
{
    const std::string path = as_file(data, size, ext);
    try {
        read(path);
    } catch (const cumulo::Error&) {}
    std::remove(path.c_str());
    return 0;
}

} // namespace cumulo::fuzz
