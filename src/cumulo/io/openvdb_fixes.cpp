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

/// A compressed chunk's bytes, as read_chunk returns them.
struct Chunk {
    std::unique_ptr<char[]> bytes;
    size_t size = 0;
};

/// A chunk, in Compression.h's layout: an Int64 length, > 0 for that many
/// compressed bytes, <= 0 for minus the uncompressed bytes that follow. A
/// stored chunk is checked against the caller's buffer of @a numBytes, then
/// read into @a data (skipped when @a data is null, as a compressed one is
/// too): an empty Chunk, nothing left to decode. Otherwise the compressed
/// bytes, once their length is known to be at most @a bound, what numBytes
/// of data compress to at worst.
Chunk read_chunk(std::istream& is, char* data, size_t numBytes, size_t bound, const char* codec)
{
    Int64 n = 0;
    is.read(reinterpret_cast<char*>(&n), 8);
    if (!is.good()) OPENVDB_THROW(RuntimeError, "truncated " << codec << " chunk (its length)");
    if (n <= 0) {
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
        return {};
    }
    if (data == nullptr) {
        is.seekg(std::streamoff(n), std::ios_base::cur);
        return {};
    }
    if (size_t(n) > bound)
        OPENVDB_THROW(RuntimeError,
                      "a " << codec << " chunk of " << n << " bytes for " << numBytes << " bytes of data (at most "
                           << bound << ")");
    Chunk c{std::unique_ptr<char[]>(new char[size_t(n)]), size_t(n)};
    is.read(c.bytes.get(), std::streamsize(n));
    if (!is.good()) OPENVDB_THROW(RuntimeError, "truncated " << codec << " chunk");
    return c;
}

} // namespace

void bloscFromStream(std::istream& is, char* data, size_t numBytes)
{
    // bloscToStream compresses into numBytes + BLOSC_MAX_OVERHEAD bytes and
    // stores the chunk uncompressed when that does not fit.
    const Chunk c = read_chunk(is, data, numBytes, numBytes + BLOSC_MAX_OVERHEAD, "blosc");
    if (!c.bytes) return;
    size_t claimed = 0;
    if (blosc_cbuffer_validate(c.bytes.get(), c.size, &claimed) != 0 || claimed != numBytes)
        OPENVDB_THROW(RuntimeError,
                      "a corrupt blosc chunk (" << c.size << " bytes, header for " << claimed << " where " << numBytes
                                                << " were expected)");
    const int got = blosc_decompress_ctx(c.bytes.get(), data, numBytes, /*numinternalthreads=*/1);
    if (got < 0 || size_t(got) != numBytes)
        OPENVDB_THROW(RuntimeError, "a corrupt blosc chunk (" << got << " of " << numBytes << " bytes decoded)");
}

void unzipFromStream(std::istream& is, char* data, size_t numBytes)
{
    // zipToStream compresses into compressBound(numBytes) bytes.
    const Chunk c = read_chunk(is, data, numBytes, compressBound(uLong(numBytes)), "zip");
    if (!c.bytes) return;
    uLongf got = uLongf(numBytes);
    const int status =
        uncompress(reinterpret_cast<Bytef*>(data), &got, reinterpret_cast<const Bytef*>(c.bytes.get()), uLong(c.size));
    if (status != Z_OK || got != numBytes)
        OPENVDB_THROW(RuntimeError, "a corrupt zip chunk (" << got << " of " << numBytes << " bytes decoded)");
}

} // namespace io
} // namespace OPENVDB_VERSION_NAME
} // namespace openvdb

#endif
