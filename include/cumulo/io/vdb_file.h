/// @file vdb_file.h
/// @brief Reading, writing and describing .vdb files.
///
/// Every function turns OpenVDB's exceptions into cumulo::IoError with the
/// file's path in the message, so the CLI can print one line and exit 2.
#pragma once
#include <openvdb/openvdb.h>
#include <string>
#include <vector>

namespace cumulo::io {

/// openvdb::initialize(), once per process (thread-safe).
void initialize();

/// Every grid of the file, fully loaded (no delayed loading: a truncated file
/// fails here, not later in a render).
/// @throw IoError missing file, not a VDB, truncated or corrupt data
openvdb::GridPtrVec read_vdb(const std::string& path);

/// One grid by name (the first of that name), read as read_vdb reads it but
/// without decoding the file's other grids: they are skipped by the offsets
/// their descriptors hold (a Houdini pyro cache's vel, temperature, ... are
/// not read to render its density). A truncated file still fails here.
/// @throw IoError also when no grid has that name; the message lists the
///        names the file has.
openvdb::GridBase::Ptr read_vdb_grid(const std::string& path, const std::string& name);

/// Writes the grids to @a path atomically: to a temporary name in the same
/// folder, renamed when complete. @throw IoError unwritable folder
void write_vdb(const std::string& path, const openvdb::GridCPtrVec& grids,
               const openvdb::MetaMap& file_metadata = openvdb::MetaMap());

/// A grid's string metadata @a name, "" when it has none (or one of
/// another type).
std::string string_metadata(const openvdb::GridBase& grid, const char* name);

/// What `cumulo info` prints for one grid.
struct GridInfo {
    std::string name;
    std::string value_type;     ///< "float", "vec3s", "ptdataidx32", ...
    std::string grid_class;     ///< "level set", "fog volume", "staggered", "point", "unknown"
    std::string transform;      ///< map type: "UniformScaleMap", "NonlinearFrustumMap", ...
    bool linear_transform = true;
    openvdb::Vec3d voxel_size{0.0};
    openvdb::CoordBBox index_bbox;       ///< active voxels (empty if none)
    openvdb::Vec3d world_min{0.0}, world_max{0.0};
    openvdb::Index64 active_voxels = 0;
    openvdb::Index64 leaf_count = 0;
    openvdb::Index64 memory_bytes = 0;
    bool saved_as_half = false;
    std::string background;     ///< the background value as text
    struct Meta {
        std::string name, type, value;
    };
    std::vector<Meta> metadata;
};

GridInfo describe_grid(const openvdb::GridBase& grid);

} // namespace cumulo::io
