/// @file openvdb_fixes.cpp
/// @brief Corrected definitions of the two OpenVDB 10 functions that read a
///        tree's compressed value chunks, because the library's own write
///        past their buffer on a corrupt file (found by fuzz_vdb under ASan:
///        docs/hardening.md, "fuzz_vdb").
///
/// In OpenVDB 10.0.1 (Debian 12), io::bloscFromStream and io::unzipFromStream
/// read a chunk's length from the file; a negative length means "stored
/// uncompressed", and they then read that many bytes into the caller's
/// buffer of numBytes *before* checking that the two agree. A file claiming
/// a longer chunk overwrites the heap with its own bytes. (Current OpenVDB
/// checks first.) libopenvdb calls both through its PLT, so a definition in
/// the binary that loads it takes precedence: the executables link this
/// object, and the Python modules export these two symbols alone beside
/// their init function (bindings/python/exports.map), so that the library,
/// loaded as their dependency, binds to them. tests/python/test_fuzz_regressions.py
/// checks, by their messages, that the module's definitions are the ones
/// libopenvdb uses.
///
/// Apart from the order of the check, they do what OpenVDB's do (the chunk
/// format is OpenVDB's: Compression.h), plus three checks on the compressed
/// form: a compressed chunk larger than its data could be compressed to is
/// refused before it is allocated, the blosc header is validated against the
/// chunk's bytes before blosc reads it (c-blosc's blosc_cbuffer_validate), and
/// a short read fails at once.
#include <openvdb/Exceptions.h>
#include <openvdb/io/Compression.h>
#include <openvdb/version.h>

#include <blosc.h>
#include <zlib.h>

#include <istream>
#include <limits>
#include <memory>

#if OPENVDB_LIBRARY_MAJOR_VERSION_NUMBER == 10

namespace openvdb {
OPENVDB_USE_VERSION_NAMESPACE
namespace OPENVDB_VERSION_NAME {
namespace io {

namespace {

/// The chunk's length field: > 0 compressed bytes, <= 0 minus the
/// uncompressed bytes that follow.
Int64 read_chunk_length(std::istream& is, const char* codec)
{
    Int64 n = 0;
    is.read(reinterpret_cast<char*>(&n), 8);
    if (!is.good()) OPENVDB_THROW(RuntimeError, "truncated " << codec << " chunk (its length)");
    return n;
}

/// An uncompressed chunk: checked against the caller's buffer, then read.
void read_stored(std::istream& is, char* data, size_t numBytes, Int64 n, const char* codec)
{
    if (n == std::numeric_limits<Int64>::min() || size_t(-n) != numBytes)
        OPENVDB_THROW(RuntimeError,
                      "a stored " << codec << " chunk of " << (n == std::numeric_limits<Int64>::min() ? 0 : -n)
                                  << " bytes where " << numBytes << " were expected");
    if (data == nullptr) {
        is.seekg(std::streamoff(numBytes), std::ios_base::cur);
    } else {
        is.read(data, std::streamsize(numBytes));
        if (!is.good()) OPENVDB_THROW(RuntimeError, "truncated stored " << codec << " chunk");
    }
}

/// A compressed chunk's bytes, once its length is known to be possible.
std::unique_ptr<char[]> read_compressed(std::istream& is, Int64 n, size_t bound, size_t numBytes, const char* codec)
{
    if (size_t(n) > bound)
        OPENVDB_THROW(RuntimeError,
                      "a " << codec << " chunk of " << n << " bytes for " << numBytes << " bytes of data (at most "
                           << bound << ")");
    std::unique_ptr<char[]> bytes(new char[size_t(n)]);
    is.read(bytes.get(), std::streamsize(n));
    if (!is.good()) OPENVDB_THROW(RuntimeError, "truncated " << codec << " chunk");
    return bytes;
}

} // namespace

void bloscFromStream(std::istream& is, char* data, size_t numBytes)
{
    const Int64 n = read_chunk_length(is, "blosc");
    if (n <= 0) return read_stored(is, data, numBytes, n, "blosc");
    if (data == nullptr) {
        is.seekg(std::streamoff(n), std::ios_base::cur);
        return;
    }
    // bloscToStream compresses into numBytes + BLOSC_MAX_OVERHEAD bytes and
    // stores the chunk uncompressed when that does not fit.
    const auto bytes = read_compressed(is, n, numBytes + BLOSC_MAX_OVERHEAD, numBytes, "blosc");
    size_t claimed = 0;
    if (blosc_cbuffer_validate(bytes.get(), size_t(n), &claimed) != 0 || claimed != numBytes)
        OPENVDB_THROW(RuntimeError,
                      "a corrupt blosc chunk (" << n << " bytes, header for " << claimed << " where " << numBytes
                                                << " were expected)");
    const int got = blosc_decompress_ctx(bytes.get(), data, numBytes, /*numinternalthreads=*/1);
    if (got < 0 || size_t(got) != numBytes)
        OPENVDB_THROW(RuntimeError, "a corrupt blosc chunk (" << got << " of " << numBytes << " bytes decoded)");
}

void unzipFromStream(std::istream& is, char* data, size_t numBytes)
{
    const Int64 n = read_chunk_length(is, "zip");
    if (n <= 0) return read_stored(is, data, numBytes, n, "zip");
    if (data == nullptr) {
        is.seekg(std::streamoff(n), std::ios_base::cur);
        return;
    }
    // zipToStream compresses into compressBound(numBytes) bytes.
    const auto bytes = read_compressed(is, n, compressBound(uLong(numBytes)), numBytes, "zip");
    uLongf got = uLongf(numBytes);
    const int status =
        uncompress(reinterpret_cast<Bytef*>(data), &got, reinterpret_cast<const Bytef*>(bytes.get()), uLong(n));
    if (status != Z_OK || got != numBytes)
        OPENVDB_THROW(RuntimeError, "a corrupt zip chunk (" << got << " of " << numBytes << " bytes decoded)");
}

} // namespace io
} // namespace OPENVDB_VERSION_NAME
} // namespace openvdb

#endif
