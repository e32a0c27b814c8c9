/// @file vdb_file.cpp
/// @brief .vdb reading/writing with errors that name the file.
#include "cumulo/io/vdb_file.h"
#include "cumulo/io/atomic_file.h"
#include "cumulo/error.h"

#include <openvdb/io/Archive.h>
#include <openvdb/io/GridDescriptor.h>
#include <openvdb/io/Stream.h>
#include <openvdb/points/PointDataGrid.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <cstring>
#include <cerrno>
#include <fstream>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <unistd.h>

namespace fs = std::filesystem;

namespace cumulo::io {

void initialize()
{
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

namespace {

void check_readable(const std::string& path)
{
    std::error_code ec;
    if (!fs::exists(path, ec)) throw IoError(file_message(path, "no such file"));
    if (fs::is_directory(path, ec)) throw IoError(file_message(path, "is a directory, not a VDB file"));
    if (fs::file_size(path, ec) == 0) throw IoError(file_message(path, "empty file, not a VDB file"));
}

std::string clean(const std::string& what)
{
    // OpenVDB prefixes its messages with the exception type; keep the text.
    std::string s = what;
    for (const char* prefix : {"IoError: ", "ValueError: ", "RuntimeError: ", "TypeError: "})
        if (s.rfind(prefix, 0) == 0) s = s.substr(std::char_traits<char>::length(prefix));
    return s;
}

/// OpenVDB readers leave a read past the end of a truncated file to the
/// stream's state, and fill what they could not read with nothing; the
/// voxel count OpenVDB writes with each grid (Houdini's files lack it)
/// shows what came back short.
void check_voxel_count(const std::string& path, const openvdb::GridBase& g)
{
    auto count = g.getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_VOXEL_COUNT);
    if (count && openvdb::Index64(count->value()) != g.activeVoxelCount())
        throw IoError(file_message(path,
                                   "truncated or corrupt VDB file: grid '" + g.getName() + "' has " +
                                       std::to_string(g.activeVoxelCount()) + " of its " +
                                       std::to_string(count->value()) + " voxels"));
}

[[noreturn]] void rethrow_as_io_error(const std::string& path, const std::exception& e)
{
    const std::string msg = clean(e.what());
    if (msg.find("not a VDB file") != std::string::npos || msg.find("magic") != std::string::npos)
        throw IoError(file_message(path, "not a VDB file"));
    throw IoError(file_message(path, "unreadable or truncated VDB file (" + msg + ")"));
}

/// A file whose descriptors or data do not add up (the message says how).
struct Damaged : std::runtime_error {
    using std::runtime_error::runtime_error;
};

/// The lengths a VDB file's header region claims, checked against the file
/// before OpenVDB reads them: OpenVDB 10 allocates every string and metadata
/// value at the length its prefix claims (an 11 KB file made it allocate
/// and zero 2 GiB; found by fuzz_vdb). Walks what OpenVDB's own readers
/// would (Archive::readHeader for the fixed header; then the file's MetaMap,
/// the grid count, each descriptor: unique name, type, instance parent,
/// three offsets; and, at each grid's offset, its compression flags and
/// MetaMap) with the same layouts (MetaMap::readMeta, Metadata::read,
/// readString, GridDescriptor::read), only checking. The grids' transforms
/// and trees are OpenVDB's to read; an impossible block size there throws
/// std::bad_alloc, which the readers report as an unreadable file.
class SizeChecker : public openvdb::io::Archive {
public:
    void check(std::istream& is, std::int64_t file_size)
    {
        size_ = file_size;
        readHeader(is);
        meta_map(is, "the file's metadata");
        if (!inputHasGridOffsets()) return;  // grids inline: nothing more to walk without decoding
        const std::int32_t count = get<std::int32_t>(is, "the grid count");
        if (count < 0 || count > left(is) / 28) fail(is, "a grid count of " + std::to_string(count));
        std::vector<std::int64_t> grid_pos;
        for (std::int32_t i = 0; i < count; ++i) {
            const std::string n = "grid " + std::to_string(i + 1);
            std::string name = text(is, n + "'s name");
            name = name.substr(0, name.find('\x1e'));  // a unique name's suffix (GridDescriptor::stripSuffix)
            const std::string grid = "grid '" + name + "'";
            skip(is, grid + "'s type");
            if (fileVersion() >= openvdb::OPENVDB_FILE_VERSION_GRID_INSTANCING) skip(is, grid + "'s parent");
            const auto pos = get<std::int64_t>(is, grid + "'s offset");
            const auto block = get<std::int64_t>(is, grid + "'s block offset");
            const auto end = get<std::int64_t>(is, grid + "'s end offset");
            // Offsets that do not fit (a truncated file's last grid, a corrupt
            // descriptor) end the walk: the readers refuse those grids, and
            // still read the whole ones before them.
            const std::int64_t here = std::int64_t(is.tellg());
            if (!(here <= pos && pos <= block && block <= end && end <= size_)) break;
            grid_pos.push_back(pos);
            is.seekg(end);
        }
        for (size_t i = 0; i < grid_pos.size(); ++i) {
            is.seekg(grid_pos[i]);
            if (fileVersion() >= openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION)
                get<std::uint32_t>(is, "a grid's compression");
            meta_map(is, "grid " + std::to_string(i + 1) + "'s metadata");
        }
    }

private:
    std::int64_t size_ = 0;

    std::int64_t left(std::istream& is) const { return size_ - std::int64_t(is.tellg()); }

    [[noreturn]] void fail(std::istream& is, const std::string& what) const
    {
        is.clear();
        throw Damaged("truncated or corrupt VDB file: " + what + " (at byte " +
                      std::to_string(std::int64_t(is.tellg())) + " of " + std::to_string(size_) + ")");
    }

    template <class T>
    T get(std::istream& is, const std::string& what) const
    {
        T v{};
        if (left(is) < std::int64_t(sizeof(T)) || !is.read(reinterpret_cast<char*>(&v), sizeof(T)))
            fail(is, "the file ends inside " + what);
        return v;
    }

    /// The length prefix of a block (readString, Metadata::read), checked
    /// against the bytes left.
    std::uint32_t length(std::istream& is, const std::string& what) const
    {
        const auto n = get<std::uint32_t>(is, what + "'s length");
        if (std::int64_t(n) > left(is))
            fail(is, what + " claims " + std::to_string(n) + " bytes, " + std::to_string(left(is)) + " are left");
        return n;
    }
    /// A length-prefixed block, skipped.
    void skip(std::istream& is, const std::string& what) const
    {
        is.seekg(std::streamoff(length(is, what)), std::ios::cur);
    }
    /// A length-prefixed string, read.
    std::string text(std::istream& is, const std::string& what) const
    {
        std::string s(length(is, what), '\0');
        if (!s.empty() && !is.read(&s[0], std::streamsize(s.size()))) fail(is, "the file ends inside " + what);
        return s;
    }

    void meta_map(std::istream& is, const std::string& what) const
    {
        const auto count = get<std::int32_t>(is, what + "'s count");
        // Each entry is at least three 4-byte lengths.
        if (count < 0 || count > left(is) / 12) fail(is, what + ": a count of " + std::to_string(count));
        for (std::int32_t i = 0; i < count; ++i) {
            const std::string entry = what + ", entry " + std::to_string(i + 1);
            skip(is, entry + " name");
            skip(is, entry + " type");
            skip(is, entry + " value");
        }
    }
};

/// io::Stream's sequential read of a file, for one grid: the others are
/// skipped by the end offsets their descriptors hold instead of decoded.
/// Archive's protected readers do the reading (header, metadata, grid count,
/// descriptors, the grid), in Stream's order. Every offset is checked
/// against the file before it is followed (a truncated file's next
/// descriptor would be read from past its end, a corrupt one's could send
/// the loop backwards), and the wanted grid must end where its descriptor
/// says. A file without grid offsets, or a wanted grid that is an instance
/// of another (its tree is elsewhere), is left to the full Stream read
/// (fallback = true). A grid of a type this build does not know makes
/// OpenVDB's descriptor read throw, wanted or not, as Stream's would.
class OneGridReader : public openvdb::io::Archive {
public:
    openvdb::GridBase::Ptr read(std::istream& is, std::int64_t file_size, const std::string& name,
                                std::vector<std::string>& names, bool& fallback)
    {
        fallback = false;
        readHeader(is);
        if (!inputHasGridOffsets()) {
            fallback = true;
            return nullptr;
        }
        openvdb::io::StreamMetadata::Ptr meta(new openvdb::io::StreamMetadata);
        openvdb::io::setStreamMetadataPtr(is, meta, /*transfer=*/false);
        openvdb::io::setVersion(is, libraryVersion(), fileVersion());
        openvdb::io::setDataCompression(is, compression());
        openvdb::MetaMap file_meta;
        file_meta.readMeta(is);
        const std::int32_t count = readGridCount(is);
        for (std::int32_t i = 0; i < count; ++i) {
            if (is.peek() == std::char_traits<char>::eof())
                throw Damaged("truncated VDB file: it ends before grid " + std::to_string(i + 1) + " of " +
                              std::to_string(count));
            const std::int64_t at = std::int64_t(is.tellg());
            openvdb::io::GridDescriptor gd;
            gd.read(is);
            if (!is) return nullptr;  // past the end: the caller reports it
            if (gd.getEndPos() <= at || gd.getEndPos() > file_size)
                throw Damaged("truncated or corrupt VDB file: grid '" + gd.gridName() + "' ends at byte " +
                              std::to_string(gd.getEndPos()) + " of a " + std::to_string(file_size) + "-byte file");
            names.push_back(gd.gridName());
            if (gd.gridName() != name) {
                gd.seekToEnd(is);
                continue;
            }
            if (gd.isInstance()) {
                fallback = true;
                return nullptr;
            }
            openvdb::GridBase::Ptr grid = openvdb::GridBase::createGrid(gd.gridType());
            grid->setSaveFloatAsHalf(gd.saveFloatAsHalf());
            Archive::readGrid(grid, gd, is);
            if (is && std::int64_t(is.tellg()) != gd.getEndPos())
                throw Damaged("corrupt VDB file: grid '" + name + "' decoded to byte " +
                              std::to_string(std::int64_t(is.tellg())) + ", its descriptor says " +
                              std::to_string(gd.getEndPos()));
            return grid;
        }
        return nullptr;
    }
};

} // namespace

openvdb::GridPtrVec read_vdb(const std::string& path)
{
    initialize();
    check_readable(path);
    openvdb::GridPtrVec grids;
    try {
        // A sequential Stream over an ifstream, without delayed loading: a
        // read past the end of a truncated file then shows in the stream's
        // state now (memory-mapped lazy reads would fail, or SIGBUS, much
        // later in a render).
        std::ifstream in(path, std::ios::binary);
        if (!in) throw IoError(file_message(path, "cannot open for reading"));
        SizeChecker().check(in, std::int64_t(fs::file_size(path)));
        in.seekg(0);
        openvdb::io::Stream stream(in, /*delayLoad=*/false);
        openvdb::GridPtrVecPtr all = stream.getGrids();
        if (!all) throw IoError(file_message(path, "no grids"));
        if (in.fail()) throw IoError(file_message(path, "truncated VDB file (read past its end)"));
        grids = *all;
    } catch (const Error&) {
        throw;
    } catch (const Damaged& e) {
        throw IoError(file_message(path, e.what()));
    } catch (const std::exception& e) {
        rethrow_as_io_error(path, e);
    }
    for (const auto& g : grids) check_voxel_count(path, *g);
    return grids;
}

openvdb::GridBase::Ptr read_vdb_grid(const std::string& path, const std::string& name)
{
    initialize();
    check_readable(path);
    openvdb::GridBase::Ptr grid;
    std::vector<std::string> names;
    bool fallback = false;
    try {
        std::ifstream in(path, std::ios::binary);
        if (!in) throw IoError(file_message(path, "cannot open for reading"));
        const auto size = std::int64_t(fs::file_size(path));
        SizeChecker().check(in, size);
        in.seekg(0);
        grid = OneGridReader().read(in, size, name, names, fallback);
        if (in.fail()) throw IoError(file_message(path, "truncated VDB file (read past its end)"));
    } catch (const Error&) {
        throw;
    } catch (const Damaged& e) {
        throw IoError(file_message(path, e.what()));
    } catch (const std::exception& e) {
        rethrow_as_io_error(path, e);
    }
    if (fallback) {
        names.clear();
        for (const auto& g : read_vdb(path)) {
            if (g->getName() == name) return g;
            names.push_back(g->getName());
        }
    } else if (grid) {
        check_voxel_count(path, *grid);
        return grid;
    }
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + std::string("'") + n + "'";
    throw IoError(file_message(path, "no grid named '" + name + "' (grids: " + list + ")"));
}

namespace {

/// openvdb::io::File::write without its blind spot: File writes through an
/// std::ofstream whose state it never checks, so a full disk leaves a cut
/// file that looks written. This is the same archive (Archive::write,
/// seekable, as File writes it) into a stream that is checked once flushed
/// and closed.
class CheckedVdbWriter : public openvdb::io::Archive {
public:
    void write_to(const fs::path& file, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta) const
    {
        std::ofstream os(file, std::ios_base::out | std::ios_base::binary);
        if (!os) throw IoError("cannot open for writing: " + std::string(std::strerror(errno)));
        Archive::write(os, grids, /*seekable=*/true, meta);
        os.flush();
        const bool flushed = os.good();
        const int err = errno;
        os.close();
        if (!flushed || os.fail())
            throw IoError("the data did not reach the disk (" + std::string(std::strerror(err ? err : EIO)) + ")");
    }
};

} // namespace

void write_vdb(const std::string& path, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& file_metadata)
{
    initialize();
    const fs::path tmp = temporary_for(path);
    try {
        errno = 0;
        CheckedVdbWriter().write_to(tmp, grids, file_metadata);
    } catch (const std::exception& e) {
        discard_temporary(tmp);
        throw IoError(file_message(path, std::string("could not write: ") + clean(e.what())));
    }
    commit_temporary(tmp, path);
}

GridInfo describe_grid(const openvdb::GridBase& grid)
{
    GridInfo info;
    info.name = grid.getName();
    info.value_type = grid.valueType();
    const bool is_points = grid.isType<openvdb::points::PointDataGrid>();
    switch (grid.getGridClass()) {
    case openvdb::GRID_LEVEL_SET: info.grid_class = "level set"; break;
    case openvdb::GRID_FOG_VOLUME: info.grid_class = "fog volume"; break;
    case openvdb::GRID_STAGGERED: info.grid_class = "staggered"; break;
    default: info.grid_class = is_points ? "point" : "unknown"; break;
    }
    const openvdb::math::Transform& xf = grid.transform();
    info.transform = xf.mapType();
    info.linear_transform = xf.isLinear();
    info.voxel_size = grid.voxelSize();
    info.active_voxels = grid.activeVoxelCount();
    info.memory_bytes = grid.memUsage();
    info.saved_as_half = grid.saveFloatAsHalf();
    info.index_bbox = grid.evalActiveVoxelBoundingBox();
    if (!info.index_bbox.empty()) {
        // World bounds of the voxel centres' box, through the map (also right
        // for non-linear frustum maps: all eight corners are mapped).
        const openvdb::CoordBBox& b = info.index_bbox;
        openvdb::Vec3d lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
        for (int c = 0; c < 8; ++c) {
            const openvdb::Vec3d ijk((c & 1) ? b.max().x() : b.min().x(), (c & 2) ? b.max().y() : b.min().y(),
                                     (c & 4) ? b.max().z() : b.min().z());
            const openvdb::Vec3d w = xf.indexToWorld(ijk);
            lo = openvdb::math::minComponent(lo, w);
            hi = openvdb::math::maxComponent(hi, w);
        }
        info.world_min = lo;
        info.world_max = hi;
    }
    openvdb::tree::TreeBase::ConstPtr tree = grid.constBaseTreePtr();
    info.leaf_count = tree->leafCount();
    {
        std::ostringstream os;
        if (grid.isType<openvdb::FloatGrid>()) os << static_cast<const openvdb::FloatGrid&>(grid).background();
        else if (grid.isType<openvdb::DoubleGrid>()) os << static_cast<const openvdb::DoubleGrid&>(grid).background();
        else if (grid.isType<openvdb::Vec3SGrid>()) os << static_cast<const openvdb::Vec3SGrid&>(grid).background();
        info.background = os.str();
    }
    for (auto it = grid.beginMeta(); it != grid.endMeta(); ++it) {
        if (!it->second) continue;
        info.metadata.push_back({it->first, it->second->typeName(), it->second->str()});
    }
    return info;
}

std::string string_metadata(const openvdb::GridBase& g, const char* name)
{
    const auto m = g.getMetadata<openvdb::StringMetadata>(name);
    return m ? m->value() : std::string();
}

} // namespace cumulo::io
