/// @file fast_sweep.h
/// @brief The Eikonal solve of redistance(): fast sweeping over a sparse
///        set of voxels from fixed interface values (private to the core).
#pragma once
#include <openvdb/openvdb.h>

namespace cumulo::model {

/// |∇φ| = 1 solved by fast sweeping (Zhao 2005, "A fast sweeping method for
/// Eikonal equations") over the voxels of @a solve, from the active voxels
/// of @a seed, whose values stay fixed; @a seed's inactive values give the
/// sign. What openvdb::tools::maskSdf(seed, solve) computes, bit for bit: the
/// same initialisation, the same eight sweep orders (the four diagonal
/// hyperplane families i ± j ± k, each forward then back), the same one-,
/// two- and three-neighbour upwind updates in the same floating-point
/// operations, and the same finalisation (unreached voxels take the extreme
/// solved values). Only the reads differ: a voxel's six neighbours come from
/// its leaf's buffer and its six face-adjacent leaves' buffers instead of a
/// ValueAccessor per read, and a hyperplane's voxels are enumerated per leaf
/// instead of precomputed as per-slice node masks; ~2.5× faster on the
/// model's bands (BENCHMARKS.md, modelling). Deterministic: the voxels of a
/// hyperplane depend only on the hyperplanes before it, so their order (and
/// the thread count) does not change a bit.
openvdb::FloatGrid::Ptr sweep_distance(const openvdb::FloatGrid& seed, const openvdb::BoolGrid& solve);

} // namespace cumulo::model
