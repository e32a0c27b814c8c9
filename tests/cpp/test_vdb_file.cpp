/// @file test_vdb_file.cpp
/// @brief read_vdb / read_vdb_grid / write_vdb / describe_grid (io/vdb_file.h)
///        on the shared .vdb files and on broken copies of them.

#include "temp_dir.h"
#include "cumulo/error.h"
#include "cumulo/grid_hash.h"
#include "cumulo/io/vdb_file.h"
#include "cumulo/model/level_set.h"
#include "cumulo/model/primitives.h"

#include <gtest/gtest.h>

#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <openvdb/points/PointDataGrid.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using cumulo::IoError;
using cumulo::io::describe_grid;
using cumulo::io::read_vdb;
using cumulo::io::read_vdb_grid;
using cumulo::io::write_vdb;

namespace {

const std::string kVdbDir = CUMULO_SHARED_DATA "/vdb/";

class VdbFile : public cumulo::test::TempDirTest {
protected:
    VdbFile() : TempDirTest("vdb_file") {}
    void SetUp() override
    {
        cumulo::io::initialize();
        TempDirTest::SetUp();
    }

    static std::string slurp(const std::string& path)
    {
        std::ifstream in(path, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }

    std::vector<std::string> listing() const
    {
        std::vector<std::string> names;
        for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename().string());
        std::sort(names.begin(), names.end());
        return names;
    }
};

std::vector<std::string> shared_vdb_files()
{
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(kVdbDir))
        if (e.path().extension() == ".vdb") files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    return files;
}

/// The message of the IoError that @a f throws (a failure if none or another type).
template <typename F>
std::string io_error_of(F&& f, const std::string& what)
{
    try {
        f();
    } catch (const IoError& e) {
        EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
        return e.what();
    } catch (const std::exception& e) {
        ADD_FAILURE() << what << ": wrong exception type: " << e.what();
        return {};
    } catch (...) {
        ADD_FAILURE() << what << ": non-std exception";
        return {};
    }
    ADD_FAILURE() << what << ": no exception";
    return {};
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

} // namespace

TEST_F(VdbFile, EverySharedFileReads)
{
    const auto files = shared_vdb_files();
    ASSERT_GE(files.size(), 4u);
    for (const std::string& f : files) {
        SCOPED_TRACE(f);
        openvdb::GridPtrVec grids;
        ASSERT_NO_THROW(grids = read_vdb(f));
        ASSERT_FALSE(grids.empty());
        for (const auto& g : grids) {
            ASSERT_TRUE(g);
            // Fully loaded: the voxels are there, as the file says.
            EXPECT_GT(g->activeVoxelCount(), 0u) << g->getName();
            auto count = g->getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_VOXEL_COUNT);
            if (count) EXPECT_EQ(openvdb::Index64(count->value()), g->activeVoxelCount());
            const auto info = describe_grid(*g);
            EXPECT_EQ(info.name, g->getName());
            EXPECT_EQ(info.active_voxels, g->activeVoxelCount());
            EXPECT_FALSE(info.index_bbox.empty());
            EXPECT_GT(info.leaf_count, 0u);
        }
    }
}

TEST_F(VdbFile, DescribePointGrid)
{
    auto grids = read_vdb(kVdbDir + "gaffer_points.vdb");
    ASSERT_EQ(grids.size(), 1u);
    ASSERT_TRUE(grids[0]->isType<openvdb::points::PointDataGrid>());
    const auto info = describe_grid(*grids[0]);
    EXPECT_EQ(info.grid_class, "point");
    EXPECT_EQ(info.name, "points");
    EXPECT_EQ(info.active_voxels, 5u);
    EXPECT_EQ(info.value_type, "ptdataidx32");
}

TEST_F(VdbFile, DescribeLevelSet)
{
    auto grids = read_vdb(kVdbDir + "gaffer_ls_sphere.vdb");
    ASSERT_EQ(grids.size(), 1u);
    const auto info = describe_grid(*grids[0]);
    EXPECT_EQ(info.grid_class, "level set");
    EXPECT_EQ(info.name, "ls_sphere");
    EXPECT_EQ(info.value_type, "float");
    EXPECT_EQ(info.active_voxels, 270638u);
    EXPECT_EQ(info.index_bbox, openvdb::CoordBBox(openvdb::Coord(-62), openvdb::Coord(62)));
    EXPECT_TRUE(info.linear_transform);
    EXPECT_FALSE(info.background.empty());
    EXPECT_NEAR(std::stod(info.background), 0.150024, 1e-5);
    // World bounds are the index box through the transform.
    const openvdb::Vec3d lo = grids[0]->transform().indexToWorld(openvdb::Vec3d(-62.0));
    EXPECT_NEAR(info.world_min.x(), lo.x(), 1e-9);
    EXPECT_GT(info.world_max.x(), info.world_min.x());
}

TEST_F(VdbFile, DescribeHalfFloatSmoke)
{
    auto grids = read_vdb(kVdbDir + "gaffer_smoke.vdb");
    ASSERT_EQ(grids.size(), 1u);
    const auto info = describe_grid(*grids[0]);
    EXPECT_TRUE(info.saved_as_half);
    EXPECT_EQ(info.active_voxels, 1049275u);
    EXPECT_EQ(info.name, "density");
    EXPECT_EQ(info.grid_class, "fog volume");
    EXPECT_EQ(info.index_bbox, openvdb::CoordBBox(openvdb::Coord(1, 2, 1), openvdb::Coord(111, 223, 112)));
    // The file's metadata is listed.
    bool has_class = false;
    for (const auto& m : info.metadata) has_class = has_class || m.name == "class";
    EXPECT_TRUE(has_class);
    // OIIO's sphere is stored in full floats (Houdini's level set sphere is half too).
    EXPECT_FALSE(describe_grid(*read_vdb(kVdbDir + "oiio_sphere.vdb")[0]).saved_as_half);
}

TEST_F(VdbFile, TruncatedCopiesAreIoErrorsNamingThePath)
{
    for (const std::string& f : shared_vdb_files()) {
        const std::string bytes = slurp(f);
        ASSERT_GT(bytes.size(), 1000u);
        const std::string stem = fs::path(f).stem().string();
        const std::pair<const char*, size_t> cuts[] = {
            {"half", bytes.size() / 2}, {"minus1", bytes.size() - 1}, {"head", 100}};
        for (const auto& [tag, len] : cuts) {
            const std::string path = write(stem + "_" + tag + ".vdb", bytes.substr(0, len));
            const std::string msg = io_error_of([&] { read_vdb(path); }, path);
            EXPECT_TRUE(contains(msg, path)) << msg;
            // The one-grid read that renders use sees it too.
            const std::string name = read_vdb(f)[0]->getName();
            const std::string msg1 = io_error_of([&] { read_vdb_grid(path, name); }, path + " " + name);
            EXPECT_TRUE(contains(msg1, path)) << msg1;
        }
    }
}

namespace {

/// A fog grid of about @a n³ voxels whose values depend on @a seed.
openvdb::FloatGrid::Ptr filled(const std::string& name, int n, float seed)
{
    auto g = openvdb::FloatGrid::create(0.f);
    g->setName(name);
    auto acc = g->getAccessor();
    for (int x = 0; x < n; ++x)
        for (int y = 0; y < n; ++y)
            for (int z = 0; z < n; ++z)
                acc.setValue(openvdb::Coord(x, y, z), seed + 1e-3f * float(x * n * n + y * n + z));
    return g;
}

} // namespace

TEST_F(VdbFile, OneGridReadEqualsTheFullReadOnEverySharedFile)
{
    // Houdini, Gaffer and OIIO files (half-float, level set, points): the
    // one-grid read gives the grid the whole-file read does.
    for (const std::string& f : shared_vdb_files())
        for (const auto& whole : read_vdb(f)) {
            openvdb::GridBase::Ptr one;
            ASSERT_NO_THROW(one = read_vdb_grid(f, whole->getName())) << f;
            EXPECT_EQ(one->type(), whole->type()) << f;
            EXPECT_EQ(one->activeVoxelCount(), whole->activeVoxelCount()) << f;
            EXPECT_EQ(one->saveFloatAsHalf(), whole->saveFloatAsHalf()) << f;
            EXPECT_EQ(one->memUsage(), whole->memUsage()) << f;
            auto a = openvdb::gridPtrCast<openvdb::FloatGrid>(one), b = openvdb::gridPtrCast<openvdb::FloatGrid>(whole);
            if (a && b) EXPECT_EQ(cumulo::content_hash(*a), cumulo::content_hash(*b)) << f;
        }
}

TEST_F(VdbFile, CorruptGridOffsetIsAnErrorNotALoop)
{
    // A descriptor whose end offset points back at itself would make a
    // skipping reader read it forever; past the file's end, read garbage.
    auto density = filled("density", 20, 1.f), temperature = filled("temperature", 20, 3.f);
    const std::string path = (dir_ / "two.vdb").string();
    write_vdb(path, {density, temperature});
    const std::string bytes = slurp(path);
    // The first descriptor follows the header: its name, type and instance
    // parent (empty: a 4-byte length) strings, then three int64 offsets
    // (grid, block, end).
    const size_t name_at = bytes.find("density");
    ASSERT_NE(name_at, std::string::npos);
    const std::string type = openvdb::FloatGrid::gridType();
    const size_t type_at = bytes.find(type, name_at);
    ASSERT_NE(type_at, std::string::npos);
    const size_t offsets = type_at + type.size() + 4;
    std::int64_t end = 0;
    std::memcpy(&end, &bytes[offsets + 16], sizeof end);
    ASSERT_GT(end, std::int64_t(offsets));  // the layout is as read here
    ASSERT_LT(end, std::int64_t(bytes.size()));
    for (const std::int64_t bad : {std::int64_t(0), std::int64_t(bytes.size()) * 4}) {
        std::string broken = bytes;
        std::memcpy(&broken[offsets + 16], &bad, sizeof bad);  // the end offset
        const std::string p = write("broken.vdb", broken);
        const std::string msg = io_error_of([&] { read_vdb_grid(p, "temperature"); }, "corrupt offset");
        EXPECT_TRUE(contains(msg, p)) << msg;
        EXPECT_TRUE(contains(msg, "grid 'density' ends at byte " + std::to_string(bad))) << msg;
    }
}

TEST_F(VdbFile, OneGridIsReadWithoutDecodingTheOthers)
{
    // Three grids of similar size: density, vel (vectors), temperature.
    auto density = filled("density", 40, 1.f), temperature = filled("temperature", 40, 3.f);
    auto vel = openvdb::Vec3fGrid::create(openvdb::Vec3f(0.f));
    vel->setName("vel");
    vel->tree().topologyUnion(density->tree());
    const std::string path = (dir_ / "pyro.vdb").string();
    write_vdb(path, {density, vel, temperature});
    for (const auto& [name, want] : {std::pair{"density", density}, std::pair{"temperature", temperature}}) {
        auto g = openvdb::gridPtrCast<openvdb::FloatGrid>(read_vdb_grid(path, name));
        ASSERT_TRUE(g) << name;
        EXPECT_EQ(g->getName(), name);
        EXPECT_EQ(cumulo::content_hash(*g), cumulo::content_hash(*want)) << name;
    }
    // Cut inside the first grid: every grid of the file is refused (the
    // descriptors after it cannot be read). Cut inside the last: the first
    // is whole and reads; the last is refused.
    const std::string bytes = slurp(path);
    const std::string early = write("early.vdb", bytes.substr(0, bytes.size() / 6));
    for (const char* name : {"density", "vel", "temperature"}) {
        const std::string msg = io_error_of([&] { read_vdb_grid(early, name); }, std::string("early ") + name);
        EXPECT_TRUE(contains(msg, early)) << msg;
    }
    const std::string late = write("late.vdb", bytes.substr(0, bytes.size() - 100));
    auto first = openvdb::gridPtrCast<openvdb::FloatGrid>(read_vdb_grid(late, "density"));
    ASSERT_TRUE(first);
    EXPECT_EQ(cumulo::content_hash(*first), cumulo::content_hash(*density));
    const std::string msg = io_error_of([&] { read_vdb_grid(late, "temperature"); }, "late temperature");
    EXPECT_TRUE(contains(msg, late)) << msg;
}

TEST_F(VdbFile, InstancedGridIsReadWithItsTree)
{
    // A grid sharing another's tree is written as an instance (no tree of
    // its own): reading it alone must still give the values.
    auto density = filled("density", 20, 1.f);
    openvdb::GridBase::Ptr alias = density->copyGrid();  // shares the tree
    alias->setName("density_alias");
    const std::string path = (dir_ / "instanced.vdb").string();
    write_vdb(path, {density, alias});
    auto g = openvdb::gridPtrCast<openvdb::FloatGrid>(read_vdb_grid(path, "density_alias"));
    ASSERT_TRUE(g);
    EXPECT_EQ(g->getName(), "density_alias");
    EXPECT_EQ(cumulo::content_hash(*g), cumulo::content_hash(*density));
}

TEST_F(VdbFile, TextFileIsNotAVdb)
{
    const std::string path = write("notes.vdb", "this is a plain text file, not a volume\n");
    const std::string msg = io_error_of([&] { read_vdb(path); }, path);
    EXPECT_TRUE(contains(msg, path)) << msg;
    EXPECT_TRUE(contains(msg, "not a VDB")) << msg;
}

TEST_F(VdbFile, MissingEmptyAndDirectoryAreIoErrors)
{
    const std::string missing = (dir_ / "nope.vdb").string();
    std::string msg = io_error_of([&] { read_vdb(missing); }, missing);
    EXPECT_TRUE(contains(msg, missing)) << msg;
    msg = io_error_of([&] { read_vdb_grid(missing, "density"); }, missing);
    EXPECT_TRUE(contains(msg, missing)) << msg;

    const std::string empty = write("empty.vdb", "");
    msg = io_error_of([&] { read_vdb(empty); }, empty);
    EXPECT_TRUE(contains(msg, empty)) << msg;

    msg = io_error_of([&] { read_vdb(dir_.string()); }, dir_.string());
    EXPECT_TRUE(contains(msg, dir_.string())) << msg;
}

TEST_F(VdbFile, WriteRoundTripPreservesContentAndLeavesNoTemporary)
{
    cumulo::model::SphereCluster c;
    c.spheres = {{{0.2, 0.5, -0.1}, 1.0}, {{1.0, 0.8, 0.3}, 0.6}};
    c.base_height = 0.1;
    auto grid = cumulo::model::sphere_cluster_level_set(c, 0.05);
    grid->insertMeta("cumulo_note", openvdb::StringMetadata("round trip"));
    const std::uint64_t before = cumulo::content_hash(*grid);

    const std::string path = (dir_ / "cloud.vdb").string();
    openvdb::MetaMap file_meta;
    file_meta.insertMeta("creator", openvdb::StringMetadata("cumulo tests"));
    ASSERT_NO_THROW(write_vdb(path, {grid}, file_meta));
    EXPECT_EQ(listing(), std::vector<std::string>{"cloud.vdb"});

    auto back = read_vdb(path);
    ASSERT_EQ(back.size(), 1u);
    auto fg = openvdb::gridPtrCast<openvdb::FloatGrid>(back[0]);
    ASSERT_TRUE(fg);
    EXPECT_EQ(fg->getName(), "surface");
    EXPECT_EQ(fg->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_EQ(fg->activeVoxelCount(), grid->activeVoxelCount());
    EXPECT_EQ(cumulo::content_hash(*fg), before);
    auto note = fg->getMetadata<openvdb::StringMetadata>("cumulo_note");
    ASSERT_TRUE(note);
    EXPECT_EQ(note->value(), "round trip");

    // Overwriting an existing file also goes through a temporary and leaves
    // only the target.
    auto other = cumulo::model::sphere_cluster_level_set(c, 0.08);
    ASSERT_NO_THROW(write_vdb(path, {other}));
    EXPECT_EQ(listing(), std::vector<std::string>{"cloud.vdb"});
    auto again = openvdb::gridPtrCast<openvdb::FloatGrid>(read_vdb_grid(path, "surface"));
    ASSERT_TRUE(again);
    EXPECT_EQ(cumulo::content_hash(*again), cumulo::content_hash(*other));
    EXPECT_NE(cumulo::content_hash(*again), before);
}

TEST_F(VdbFile, WriteIntoMissingFolderIsIoError)
{
    auto grid = openvdb::FloatGrid::create(0.f);
    grid->tree().setValue(openvdb::Coord(1, 2, 3), 1.f);
    const std::string path = (dir_ / "no_such_folder" / "out.vdb").string();
    const std::string msg = io_error_of([&] { write_vdb(path, {grid}); }, path);
    EXPECT_TRUE(contains(msg, path)) << msg;
    EXPECT_FALSE(fs::exists(dir_ / "no_such_folder"));
    EXPECT_TRUE(listing().empty());
}

TEST_F(VdbFile, ReadGridByNameAndUnknownNameListsTheNames)
{
    // Two named grids in one file.
    auto a = openvdb::FloatGrid::create(0.f);
    a->setName("density");
    a->tree().setValue(openvdb::Coord(0), 0.5f);
    auto b = openvdb::FloatGrid::create(0.f);
    b->setName("temperature");
    b->tree().setValue(openvdb::Coord(4), 2.f);
    const std::string path = (dir_ / "two.vdb").string();
    write_vdb(path, {a, b});

    auto g = read_vdb_grid(path, "temperature");
    ASSERT_TRUE(g);
    EXPECT_EQ(g->getName(), "temperature");
    auto fg = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
    ASSERT_TRUE(fg);
    EXPECT_EQ(fg->tree().getValue(openvdb::Coord(4)), 2.f);

    const std::string msg = io_error_of([&] { read_vdb_grid(path, "velocity"); }, "unknown name");
    EXPECT_TRUE(contains(msg, path)) << msg;
    EXPECT_TRUE(contains(msg, "velocity")) << msg;
    EXPECT_TRUE(contains(msg, "density")) << msg;
    EXPECT_TRUE(contains(msg, "temperature")) << msg;

    // And on a shared file.
    const std::string smoke = kVdbDir + "gaffer_smoke.vdb";
    const std::string msg2 = io_error_of([&] { read_vdb_grid(smoke, "heat"); }, "unknown name");
    EXPECT_TRUE(contains(msg2, "density")) << msg2;
    EXPECT_TRUE(contains(msg2, smoke)) << msg2;
}

namespace {

/// A float grid of eight full leaves: four of noise (random bits, finite:
/// zip stores those leaves uncompressed, they do not shrink) and four of a
/// smooth ramp.
openvdb::FloatGrid::Ptr noisy_and_smooth_grid()
{
    auto grid = openvdb::FloatGrid::create(0.0f);
    grid->setName("density");
    std::mt19937 rng(7);
    auto noise = [&rng] {
        const std::uint32_t bits = std::uint32_t(rng()) & 0xBFFFFFFFu;  // exponent < 128: finite
        float f;
        std::memcpy(&f, &bits, 4);
        return f;
    };
    auto acc = grid->getAccessor();
    for (int leaf = 0; leaf < 8; ++leaf)
        for (int i = 0; i < 8; ++i)
            for (int j = 0; j < 8; ++j)
                for (int k = 0; k < 8; ++k)
                    acc.setValue(openvdb::Coord(leaf * 8 + i, j, k), leaf < 4 ? noise() : 0.01f * float(i + j + k));
    return grid;
}

void write_with_compression(const std::string& path, const openvdb::GridBase::Ptr& grid, std::uint32_t flags)
{
    openvdb::io::File f(path);
    f.setCompression(flags);
    f.write({grid});
    f.close();
}

std::int64_t read_i64(const std::string& bytes, size_t at)
{
    std::int64_t v;
    std::memcpy(&v, bytes.data() + at, 8);
    return v;
}

} // namespace

// The tree's value chunks are read by cumulo's corrected definitions of
// OpenVDB 10's bloscFromStream and unzipFromStream (openvdb_fixes.cpp): every
// compression OpenVDB writes still reads back exactly, through both readers.
TEST_F(VdbFile, EveryCompressionReadsBackExactly)
{
    auto grid = noisy_and_smooth_grid();
    const std::uint64_t want = cumulo::content_hash(*grid);
    using namespace openvdb::io;
    const std::vector<std::uint32_t> all_flags = {COMPRESS_NONE, COMPRESS_ZIP, COMPRESS_BLOSC,
                                                  COMPRESS_ZIP | COMPRESS_ACTIVE_MASK,
                                                  COMPRESS_BLOSC | COMPRESS_ACTIVE_MASK};
    for (std::uint32_t flags : all_flags) {
        const std::string path = (dir_ / ("c" + std::to_string(flags) + ".vdb")).string();
        write_with_compression(path, grid, flags);
        auto all = read_vdb(path);
        ASSERT_EQ(all.size(), 1u) << flags;
        EXPECT_EQ(cumulo::content_hash(*openvdb::gridPtrCast<openvdb::FloatGrid>(all[0])), want) << flags;
        auto one = openvdb::gridPtrCast<openvdb::FloatGrid>(read_vdb_grid(path, "density"));
        ASSERT_TRUE(one) << flags;
        EXPECT_EQ(cumulo::content_hash(*one), want) << flags;
    }
}

// OpenVDB 10.0.1 reads a stored (uncompressed) chunk's claimed length into
// a buffer of the expected size before comparing the two: a heap overflow
// with the file's own bytes (fuzz_vdb, under ASan). The corrected reader
// compares first; its message is its own, so this also shows that
// libopenvdb calls cumulo's definition.
TEST_F(VdbFile, StoredChunkLongerThanItsBufferIsRefusedBeforeItIsRead)
{
    const std::string path = (dir_ / "zip.vdb").string();
    write_with_compression(path, noisy_and_smooth_grid(), openvdb::io::COMPRESS_ZIP);
    std::string bytes = slurp(path);
    // A noise leaf's 512 floats, stored: the length field is -2048.
    size_t at = std::string::npos;
    for (size_t i = 0; i + 8 <= bytes.size(); ++i)
        if (read_i64(bytes, i) == -2048) {
            at = i;
            break;
        }
    ASSERT_NE(at, std::string::npos) << "no stored chunk in the zip file";
    const std::int64_t longer = -2048 - 64;
    std::memcpy(&bytes[at], &longer, 8);
    const std::string bad = (dir_ / "zip_overflow.vdb").string();
    std::ofstream(bad, std::ios::binary) << bytes;
    for (const std::string& msg : {io_error_of([&] { read_vdb(bad); }, "read_vdb"),
                                   io_error_of([&] { read_vdb_grid(bad, "density"); }, "read_vdb_grid")}) {
        EXPECT_TRUE(contains(msg, bad)) << msg;
        EXPECT_TRUE(contains(msg, "a stored zip chunk of 2112 bytes where 2048 were expected")) << msg;
    }
}

// A blosc chunk whose header claims more compressed bytes than the chunk
// has: blosc would read past the chunk; the header is validated first.
TEST_F(VdbFile, BloscHeaderClaimingMoreThanItsChunkIsRefused)
{
    const std::string path = (dir_ / "blosc.vdb").string();
    write_with_compression(path, noisy_and_smooth_grid(), openvdb::io::COMPRESS_BLOSC);
    std::string bytes = slurp(path);
    // A chunk: its int64 length n, then blosc's 16-byte header, whose bytes
    // 4-7 are the data's size (2048) and 12-15 the chunk's (n).
    size_t at = std::string::npos;
    for (size_t i = 0; i + 24 <= bytes.size(); ++i) {
        const std::int64_t n = read_i64(bytes, i);
        std::uint32_t nbytes, cbytes;
        std::memcpy(&nbytes, bytes.data() + i + 12, 4);
        std::memcpy(&cbytes, bytes.data() + i + 20, 4);
        if (n > 16 && n < 4096 && nbytes == 2048 && cbytes == std::uint32_t(n)) {
            at = i;
            break;
        }
    }
    ASSERT_NE(at, std::string::npos) << "no blosc chunk found";
    std::uint32_t more;
    std::memcpy(&more, bytes.data() + at + 20, 4);
    more += 100;
    std::memcpy(&bytes[at + 20], &more, 4);
    const std::string bad = (dir_ / "blosc_header.vdb").string();
    std::ofstream(bad, std::ios::binary) << bytes;
    const std::string msg = io_error_of([&] { read_vdb(bad); }, "read_vdb");
    EXPECT_TRUE(contains(msg, "a corrupt blosc chunk")) << msg;
}

// OpenVDB writes each grid's delayed-load metadata (a mask and a compressed
// size per leaf, each list one blosc block, padded to 128 bytes when short),
// which cumulo checks before OpenVDB decodes it: files of 1 to 1000 leaves
// read back, and a block whose blosc header claims more than the block is
// refused (OpenVDB 10 decoded it past its buffer: fuzz_vdb under ASan).
TEST_F(VdbFile, DelayedLoadMetadataIsCheckedAndReadsBack)
{
    for (int n : {1, 4, 40, 80}) {  // (n/8)^3 leaves: 1, 1, 125, 1000
        SCOPED_TRACE(n);
        const std::string path = (dir_ / ("leaves" + std::to_string(n) + ".vdb")).string();
        auto grid = filled("density", n, 0.5f);
        write_with_compression(path, grid, openvdb::io::COMPRESS_BLOSC | openvdb::io::COMPRESS_ACTIVE_MASK);
        ASSERT_NE(slurp(path).find("__delayedload"), std::string::npos);
        const auto back = openvdb::gridPtrCast<openvdb::FloatGrid>(read_vdb_grid(path, "density"));
        ASSERT_TRUE(back);
        EXPECT_EQ(back->activeVoxelCount(), grid->activeVoxelCount());
        EXPECT_EQ(back->tree().leafCount(), grid->tree().leafCount());
    }
    const std::string path = (dir_ / "delayed.vdb").string();
    write_with_compression(path, filled("density", 40, 0.5f), openvdb::io::COMPRESS_BLOSC);
    std::string bytes = slurp(path);
    // The value: its uint32 length, the leaf count, the masks' block length
    // b, then blosc's header, whose bytes 12-15 are the block's size (b).
    const size_t type = bytes.find("__delayedload");
    ASSERT_NE(type, std::string::npos);
    const size_t value = type + std::strlen("__delayedload");
    std::uint32_t leaves, b, cbytes;
    std::memcpy(&leaves, bytes.data() + value + 4, 4);
    std::memcpy(&b, bytes.data() + value + 8, 4);
    std::memcpy(&cbytes, bytes.data() + value + 12 + 12, 4);
    ASSERT_EQ(leaves, 125u);
    ASSERT_GT(b, 16u);
    ASSERT_EQ(cbytes, b);
    cbytes += 100;
    std::memcpy(&bytes[value + 12 + 12], &cbytes, 4);
    const std::string bad = (dir_ / "delayed_bad.vdb").string();
    std::ofstream(bad, std::ios::binary) << bytes;
    const std::string msg = io_error_of([&] { read_vdb(bad); }, "read_vdb");
    EXPECT_TRUE(contains(msg, "(delayed load): the masks: a blosc block of " + std::to_string(b) + " bytes")) << msg;
}
