/// @file vdb_file.cpp
/// @brief .vdb reading/writing with errors that name the file.
#include "cumulo/io/vdb_file.h"
#include "cumulo/io/atomic_file.h"
#include "cumulo/error.h"

#include <openvdb/io/Archive.h>
#include <openvdb/io/GridDescriptor.h>
#include <openvdb/io/DelayedLoadMetadata.h>
#include <openvdb/io/Stream.h>
#include <openvdb/points/PointDataGrid.h>

#include <blosc.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <cstring>
#include <cerrno>
#include <fstream>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <vector>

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

/// The lengths a VDB file claims for what OpenVDB 10 allocates before it
/// reads it: every string and metadata value is allocated at the length its
/// prefix claims (an 11 KB file made OpenVDB allocate and zero 2 GiB; found
/// by fuzz_vdb). Each check walks, at the stream's position, what OpenVDB is
/// about to read there, with its layouts (MetaMap::readMeta, Metadata::read,
/// readString, GridDescriptor::read, Archive::readGrid, Transform::read), only
/// comparing lengths with the bytes the file has left; then it puts the
/// position back. The checks are made where OpenVDB reads, just before it
/// does (CheckedStream), not by following the file's offsets: io::Stream
/// reads grid after grid in sequence, wherever a corrupt file's offsets
/// point. The trees' value chunks are checked as they are read
/// (openvdb_fixes.cpp); a tree's other sizes are fixed by its node types.
class LengthCheck {
public:
    LengthCheck(std::istream& is, std::int64_t file_size, std::uint32_t file_version)
        : is_(is), size_(file_size), version_(file_version)
    {}

    /// A MetaMap (the file's metadata).
    void meta_map(const std::string& what)
    {
        const auto at = is_.tellg();
        meta_map_here(what);
        is_.seekg(at);
    }

    /// A grid count, against the smallest descriptor (two empty strings and
    /// three offsets: 32 bytes; files with instancing add a third string).
    void grid_count(std::int32_t count)
    {
        if (count < 0 || count > left() / 32) fail("a grid count of " + std::to_string(count));
    }

    /// Grid @a i's descriptor: unique name, type, instance parent, offsets.
    void descriptor(std::int32_t i)
    {
        const auto at = is_.tellg();
        const std::string n = "grid " + std::to_string(i + 1);
        skip(n + "'s name");
        skip(n + "'s type");
        if (version_ >= openvdb::OPENVDB_FILE_VERSION_GRID_INSTANCING) skip(n + "'s parent");
        is_.seekg(at);
    }

    /// What Archive::readGrid reads before the tree: the compression flags,
    /// the grid's MetaMap and the transform's type name.
    void grid_head(const std::string& grid)
    {
        const auto at = is_.tellg();
        if (version_ >= openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION)
            get<std::uint32_t>(grid + "'s compression");
        meta_map_here(grid + "'s metadata");
        skip(grid + "'s transform type");
        is_.seekg(at);
    }

private:
    std::istream& is_;
    std::int64_t size_;
    std::uint32_t version_;

    std::int64_t left() const { return size_ - std::int64_t(is_.tellg()); }

    [[noreturn]] void fail(const std::string& what) const
    {
        is_.clear();
        throw Damaged("truncated or corrupt VDB file: " + what + " (at byte " +
                      std::to_string(std::int64_t(is_.tellg())) + " of " + std::to_string(size_) + ")");
    }

    template <class T>
    T get(const std::string& what) const
    {
        T v{};
        if (left() < std::int64_t(sizeof(T)) || !is_.read(reinterpret_cast<char*>(&v), sizeof(T)))
            fail("the file ends inside " + what);
        return v;
    }

    /// A length-prefixed block's length (readString, Metadata::read),
    /// checked against the bytes left.
    std::uint32_t length(const std::string& what) const
    {
        const auto n = get<std::uint32_t>(what + "'s length");
        if (std::int64_t(n) > left())
            fail(what + " claims " + std::to_string(n) + " bytes, " + std::to_string(left()) + " are left");
        return n;
    }

    /// A length-prefixed block, checked and skipped.
    void skip(const std::string& what) const { is_.seekg(std::streamoff(length(what)), std::ios::cur); }

    /// A length-prefixed block read as text (a type name); a long one is
    /// skipped, as no type this reader looks for is that long.
    std::string short_text(const std::string& what) const
    {
        const auto n = length(what);
        std::string text;
        if (n <= 64) {
            text.resize(n);
            is_.read(text.data(), std::streamsize(n));
        } else {
            is_.seekg(std::streamoff(n), std::ios::cur);
        }
        return text;
    }

    void meta_map_here(const std::string& what) const
    {
        const auto count = get<std::int32_t>(what + "'s count");
        // Each entry is at least three 4-byte lengths.
        if (count < 0 || count > left() / 12) fail(what + ": a count of " + std::to_string(count));
        for (std::int32_t i = 0; i < count; ++i) {
            const std::string entry = what + ", entry " + std::to_string(i + 1);
            skip(entry + " name");
            if (short_text(entry + " type") == openvdb::io::DelayedLoadMetadata::staticTypeName()) delayed_load(entry);
            else skip(entry + " value");
        }
    }

    /// The delayed-load metadata OpenVDB writes with each grid (one mask and
    /// one compressed size per leaf buffer, each list stored raw or as one
    /// blosc block: DelayedLoadMetadata::readValue). OpenVDB 10 hands a block
    /// to blosc without comparing the block's header with the block, so a
    /// header claiming more than the block read past its buffer (a heap
    /// overflow, found by fuzz_vdb under ASan); and it sizes both lists by
    /// the stored leaf count. Each leaf of a file takes at least its 64-byte
    /// value mask, which bounds the count.
    void delayed_load(const std::string& what) const
    {
        const auto n = length(what + " value");
        if (n == 0) return;
        const std::int64_t end = std::int64_t(is_.tellg()) + n;
        const auto leaves = get<std::uint32_t>(what + " (delayed load): the leaf count");
        if (leaves > size_ / 64)
            fail(what + " (delayed load): " + std::to_string(leaves) + " leaves in a " + std::to_string(size_) +
                 "-byte file");
        list(what + " (delayed load): the masks", leaves, 1, end, /*optional=*/false);
        list(what + " (delayed load): the compressed sizes", leaves, 8, end, /*optional=*/true);
        is_.seekg(end);  // OpenVDB reads and discards what is left
    }

    void list(const std::string& what, std::uint32_t count, std::uint64_t size, std::int64_t end, bool optional) const
    {
        const auto bytes = get<std::uint32_t>(what + "' length");
        if (optional && bytes == std::numeric_limits<std::uint32_t>::max()) return;  // not stored
        const std::uint64_t raw = std::uint64_t(count) * size;
        const std::int64_t in_value = end - std::int64_t(is_.tellg());
        const std::uint64_t stored = bytes == 0 ? raw : bytes;
        if (in_value < 0 || stored > std::uint64_t(in_value))
            fail(what + " take " + std::to_string(stored) + " bytes, the value has " +
                 std::to_string(std::max<std::int64_t>(in_value, 0)) + " left");
        if (bytes == 0) {
            is_.seekg(std::streamoff(raw), std::ios::cur);
            return;
        }
        std::vector<char> block(bytes);
        is_.read(block.data(), std::streamsize(bytes));
        // OpenVDB pads a list shorter than 128 bytes to 128 before blosc.
        std::size_t claims = 0;
        if (blosc_cbuffer_validate(block.data(), bytes, &claims) != 0 || claims < raw ||
            claims > std::max<std::uint64_t>(raw, 256))
            fail(what + ": a blosc block of " + std::to_string(bytes) + " bytes whose header does not fit it or " +
                 std::to_string(count) + " entries");
    }
};

/// A stream that throws std::ios_base::failure on a failed read while this
/// lives, and stops throwing again however the scope is left.
struct ThrowingReads {
    std::istream& is;
    explicit ThrowingReads(std::istream& s) : is(s) { is.exceptions(std::ios::failbit | std::ios::badbit); }
    ~ThrowingReads() { is.exceptions(std::ios::goodbit); }  // an empty mask never throws
    ThrowingReads(const ThrowingReads&) = delete;
    ThrowingReads& operator=(const ThrowingReads&) = delete;
};

/// io::Stream's read of a file (Stream::Stream in OpenVDB 10: the header,
/// the file's metadata, the grid count, then each grid's descriptor and grid
/// in turn, instances connected at the end) through Archive's protected
/// readers, with a LengthCheck before each read that allocates what the
/// file claims; and the same for one grid by name, the others skipped by the
/// end offsets their descriptors hold instead of decoded (a Houdini pyro
/// cache's vel, temperature, ... are not read to render its density).
class CheckedStream : public openvdb::io::Archive {
public:
    CheckedStream(std::istream& is, std::int64_t file_size) : is_(is), size_(file_size) {}

    openvdb::GridPtrVec read_all()
    {
        const std::int32_t count = begin();
        openvdb::GridPtrVec grids;
        std::vector<openvdb::io::GridDescriptor> descriptors;
        NamedGridMap named;
        for (std::int32_t i = 0; i < count; ++i) {
            const openvdb::io::GridDescriptor gd = descriptor(i, count);
            grids.push_back(grid(gd));
            named[gd.uniqueName()] = grids.back();
            descriptors.push_back(gd);
        }
        for (const auto& gd : descriptors) connectInstance(gd, named);
        return grids;
    }

    /// nullptr when no grid has that name (@a names lists those it has), or
    /// with @a fallback set when the full read must do it: a file without
    /// grid offsets, or a wanted grid that is an instance of another (its
    /// tree is elsewhere). Every offset followed is checked against the file
    /// first (a corrupt one could send the loop backwards), and the wanted
    /// grid must end where its descriptor says.
    openvdb::GridBase::Ptr read_one(const std::string& name, std::vector<std::string>& names, bool& fallback)
    {
        fallback = false;
        const std::int32_t count = begin();
        if (!inputHasGridOffsets()) {
            fallback = true;
            return nullptr;
        }
        for (std::int32_t i = 0; i < count; ++i) {
            const std::int64_t at = std::int64_t(is_.tellg());
            const openvdb::io::GridDescriptor gd = descriptor(i, count);
            if (gd.getEndPos() <= at || gd.getEndPos() > size_)
                throw Damaged("truncated or corrupt VDB file: grid '" + gd.gridName() + "' ends at byte " +
                              std::to_string(gd.getEndPos()) + " of a " + std::to_string(size_) + "-byte file");
            names.push_back(gd.gridName());
            if (gd.gridName() != name) {
                gd.seekToEnd(is_);
                continue;
            }
            if (gd.isInstance()) {
                fallback = true;
                return nullptr;
            }
            openvdb::GridBase::Ptr g = grid(gd);
            if (is_ && std::int64_t(is_.tellg()) != gd.getEndPos())
                throw Damaged("corrupt VDB file: grid '" + name + "' decoded to byte " +
                              std::to_string(std::int64_t(is_.tellg())) + ", its descriptor says " +
                              std::to_string(gd.getEndPos()));
            return g;
        }
        return nullptr;
    }

private:
    std::istream& is_;
    std::int64_t size_;
    std::unique_ptr<LengthCheck> check_;
    /// The stream holds a pointer to it (not transferred), for the whole read.
    openvdb::io::StreamMetadata::Ptr meta_;

    /// Stream::Stream's start: the header, the stream tagged with its
    /// versions and compression, the file's metadata; the grid count.
    std::int32_t begin()
    {
        readHeader(is_);
        meta_.reset(new openvdb::io::StreamMetadata);
        openvdb::io::setStreamMetadataPtr(is_, meta_, /*transfer=*/false);
        openvdb::io::setVersion(is_, libraryVersion(), fileVersion());
        openvdb::io::setDataCompression(is_, compression());
        check_ = std::make_unique<LengthCheck>(is_, size_, fileVersion());
        check_->meta_map("the file's metadata");
        openvdb::MetaMap file_meta;
        file_meta.readMeta(is_);
        const std::int32_t count = readGridCount(is_);
        check_->grid_count(count);
        return count;
    }

    openvdb::io::GridDescriptor descriptor(std::int32_t i, std::int32_t count)
    {
        if (is_.peek() == std::char_traits<char>::eof())
            throw Damaged("truncated VDB file: it ends before grid " + std::to_string(i + 1) + " of " +
                          std::to_string(count));
        check_->descriptor(i);
        openvdb::io::GridDescriptor gd;
        gd.read(is_);
        if (!is_) throw Damaged("truncated VDB file: it ends inside grid " + std::to_string(i + 1) + "'s descriptor");
        return gd;
    }

    /// Stream::readGrid: a grid of the descriptor's type, read where the
    /// stream is.
    openvdb::GridBase::Ptr grid(const openvdb::io::GridDescriptor& gd)
    {
        if (!openvdb::GridBase::isRegistered(gd.gridType()))
            throw Damaged("unreadable VDB file: grid '" + gd.gridName() + "' is of type '" + gd.gridType() +
                          "', which this build of OpenVDB does not know");
        check_->grid_head("grid '" + gd.gridName() + "'");
        openvdb::GridBase::Ptr g = openvdb::GridBase::createGrid(gd.gridType());
        g->setSaveFloatAsHalf(gd.saveFloatAsHalf());
        // OpenVDB 10 reads a tree without looking at the stream's state: a
        // root node's tile and child counts (4 bytes each, from the file)
        // drive loops that go on reading a stream already past its end, up to
        // 2^32 times (fuzz_vdb: a 19 KB file, over 100 s). The first read
        // past the end throws instead; a whole tree never reads past it.
        try {
            const ThrowingReads throwing(is_);
            Archive::readGrid(g, gd, is_);
        } catch (const std::ios_base::failure&) {
            is_.clear();
            throw Damaged("truncated or corrupt VDB file: grid '" + gd.gridName() + "' reads past the end of the file");
        }
        return g;
    }
};

} // namespace

openvdb::GridPtrVec read_vdb(const std::string& path)
{
    initialize();
    check_readable(path);
    openvdb::GridPtrVec grids;
    try {
        // A sequential read (io::Stream's, CheckedStream) of an ifstream, without delayed loading: a
        // read past the end of a truncated file then shows in the stream's
        // state now (memory-mapped lazy reads would fail, or SIGBUS, much
        // later in a render).
        std::ifstream in(path, std::ios::binary);
        if (!in) throw IoError(file_message(path, "cannot open for reading"));
        grids = CheckedStream(in, std::int64_t(fs::file_size(path))).read_all();
        if (in.fail()) throw IoError(file_message(path, "truncated VDB file (read past its end)"));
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
        grid = CheckedStream(in, size).read_one(name, names, fallback);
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
