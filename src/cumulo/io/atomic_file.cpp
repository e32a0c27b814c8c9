/// @file atomic_file.cpp
#include "cumulo/io/atomic_file.h"
#include "cumulo/error.h"

#include <atomic>
#include <unistd.h>

namespace fs = std::filesystem;

namespace cumulo::io {

fs::path temporary_for(const std::string& path)
{
    const fs::path target(path);
    const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) throw IoError(file_message(path, "folder '" + dir.string() + "' does not exist"));
    if (::access(dir.c_str(), W_OK) != 0)
        throw IoError(file_message(path, "folder '" + dir.string() + "' is not writable"));
    if (fs::is_directory(target, ec)) throw IoError(file_message(path, "is a directory"));
    static std::atomic<unsigned> counter{0};
    return dir /
        ("." + target.filename().string() + ".tmp" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
}

void commit_temporary(const fs::path& tmp, const std::string& path)
{
    std::error_code ec;
    fs::rename(tmp, fs::path(path), ec);
    if (ec) {
        discard_temporary(tmp);
        throw IoError(file_message(path, "could not rename the temporary file: " + ec.message()));
    }
}

void discard_temporary(const fs::path& tmp) noexcept
{
    std::error_code ec;
    fs::remove(tmp, ec);
}

} // namespace cumulo::io
