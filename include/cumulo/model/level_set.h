/// @file level_set.h
/// @brief Proxy → narrow-band level set, rebuilds, fog density, and the
///        checks (voxel size, memory) done before any big allocation.
///
/// Sign convention (OpenVDB): φ < 0 inside, φ > 0 outside, world units.
#pragma once
#include "cumulo/model/mesh.h"
#include <openvdb/openvdb.h>
#include <cstdint>
#include <string>

namespace cumulo::model {

/// @throw InputError unless 0 < v < inf; @a field names the setting.
void check_voxel_size(double v, const std::string& field);

/// The voxel size that puts @a voxels_across voxels along the longest side
/// of a box (cumulo's default: 200).
double default_voxel_size(const openvdb::Vec3d& lo, const openvdb::Vec3d& hi, double voxels_across = 200.0);

/// How a mesh became a level set, for logs and metadata.
struct MeshConversion {
    bool closed = false;           ///< watertight input: converted directly
    size_t boundary_edges = 0;
    size_t nonmanifold_edges = 0;
    size_t holes = 0;
    double widest_hole = 0.0;      ///< world units
    double closing_radius = 0.0;   ///< world units; 0 when not needed
    std::string method;            ///< "meshToLevelSet", "capped" or "closing"
};

/// Mesh → level set at @a voxel_size with a band of @a half_width voxels.
///
/// Closed (watertight) meshes go straight through
/// openvdb::tools::meshToLevelSet. Open meshes (scans) would leak there, so
/// each hole — a connected set of boundary edges — is first *capped* with a
/// fan of triangles from its centroid (method "capped"); the surface is then
/// exact away from the holes. If the capped result still fails the sanity
/// check (badly tangled boundaries), or if @a closing_radius > 0 is given, the
/// mesh is *closed morphologically* instead (method "closing"): the surface
/// φ = r of the mesh's unsigned distance field is extracted (a watertight
/// shell), its inner sheets — the components with negative signed volume —
/// are dropped, the outer sheet becomes a level set eroded by r. That caps
/// holes narrower than 2r but also fills concave details narrower than 2r.
/// r defaults to half the widest hole plus two voxels; holes wider than half
/// the mesh's longest side are refused.
/// @throw InputError bad voxel size, a hole too wide to close, a mesh that
///                   encloses no volume, or a result that fails the sanity
///                   check (outside corner must be outside)
openvdb::FloatGrid::Ptr mesh_to_level_set(const Mesh& mesh, double voxel_size, double half_width_voxels = 3.0,
                                          double closing_radius = -1.0, MeshConversion* report = nullptr);

/// Marks @a out a level set made from @a from: its name and metadata, class
/// level set. Returns @a out.
openvdb::FloatGrid::Ptr as_level_set_of(openvdb::FloatGrid::Ptr out, const openvdb::FloatGrid& from);

/// levelSetRebuild with an asymmetric band (in voxels), keeping name,
/// class and metadata. With @a voxel_size > 0 the result is resampled to
/// that voxel size (a new linear transform).
openvdb::FloatGrid::Ptr rebuild(const openvdb::FloatGrid& surface, double exterior_voxels, double interior_voxels,
                                double isovalue = 0.0, double voxel_size = 0.0);

/// Makes a narrow-band signed distance field of the zero crossing of any
/// field whose sign is right (a displaced level set, say): the voxels next
/// to the crossing and those within the band of them are solved by fast
/// sweeping (model/fast_sweep.cpp: tools::maskSdf bit for bit), the rest
/// dropped. Much cheaper than rebuild() — no mesh — and the zero crossing
/// stays where it was (the linear crossings along the axes), so it is what
/// displace() ends with.
/// Bands in voxels; keeps name and metadata; class level set.
openvdb::FloatGrid::Ptr redistance(const openvdb::FloatGrid& field, double exterior_voxels, double interior_voxels);

/// Dilates @a tree's active voxels to hold every voxel within Euclidean
/// distance @a r (voxels) of them, with fewer voxels than r box (26-
/// neighbour) steps: ⌈r/2⌉ box steps and ⌊r/2⌋ face (6-neighbour) steps. The
/// sum of a cube of radius a and an octahedron of radius b reaches a + b
/// along the axes, where it is narrowest (for b <= a), and a√3 + b/√3 along
/// the diagonals, not r√3: on the model's bands 12–15 % fewer voxels than
/// box steps (BENCHMARKS.md, modelling).
void dilate_ball(openvdb::BoolTree& tree, int r);

/// Widens a narrow-band level set to a band of @a exterior_voxels outside
/// and @a interior_voxels inside: solved by fast sweeping on a grid twice as
/// coarse (an eighth of the voxels; the distance far from a surface varies
/// slowly) and interpolated, the input's own values kept near the surface.
/// What a wide displacement layer (eq. 4.1) needs, for a fraction of the cost.
openvdb::FloatGrid::Ptr widen_band(const openvdb::FloatGrid& level_set, double exterior_voxels, double interior_voxels);

/// Fog density in [0, 1] from a level set (openvdb::tools::sdfToFogVolume):
/// 0 at the surface rising linearly to 1 at depth @a falloff (world units),
/// 1 beyond (active), all times @a scale (thin ice clouds are a fraction of
/// a cumulus's extinction). Named "density".
/// @throw InputError falloff <= 0, scale <= 0 or not finite
openvdb::FloatGrid::Ptr fog_from_level_set(const openvdb::FloatGrid& surface, double falloff, double scale = 1.0);

/// The level set with everything below the plane y = @a height removed
/// (csgIntersection with a box above it, then redistanced): the flat base a
/// cumulus has at its condensation level, cut *after* the noise and the
/// advection so that neither can bulge it. Keeps name and metadata.
/// @throw InputError height not finite; the cut leaves nothing
openvdb::FloatGrid::Ptr cut_below(const openvdb::FloatGrid& surface, double height, double half_width_voxels = 3.0);

/// Rough bytes needed to hold a narrow band of @a band_voxels total width
/// over @a area world units² of surface at @a voxel_size, with the few copies
/// the modelling steps keep alive.
double estimate_band_bytes(double area, double voxel_size, double band_voxels);

} // namespace cumulo::model
