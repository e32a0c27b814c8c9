/// @file fast_sweep.cpp
/// @brief Fast sweeping with leaf-buffer neighbour reads (fast_sweep.h).
#include "fast_sweep.h"

#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

namespace cumulo::model {

namespace {

using FloatLeaf = openvdb::FloatTree::LeafNodeType;
using NodeMask = FloatLeaf::NodeMaskType;
constexpr float kUnknown = std::numeric_limits<float>::max();
constexpr int kDim = int(FloatLeaf::DIM);  // 8

/// A leaf of the solve: its values, the voxels to update, and the buffers of
/// its six face neighbours (-x, +x, -y, +y, -z, +z; null: none, read as
/// unknown, as the tree's background is).
struct SweepLeaf {
    openvdb::Coord origin;
    float* data = nullptr;
    NodeMask todo;
    std::array<const float*, 6> nb{};
};

/// |value| of the voxel at local (i, j, k) + one step along @a axis (dir ±1).
inline float neighbour(const SweepLeaf& L, int i, int j, int k, int axis, int dir)
{
    int c[3] = {i, j, k};
    c[axis] += dir;
    const float* data = L.data;
    if (c[axis] < 0 || c[axis] >= kDim) {
        data = L.nb[2 * axis + (dir > 0 ? 1 : 0)];
        if (!data) return kUnknown;
        c[axis] = (c[axis] + kDim) % kDim;
    }
    return std::fabs(data[(c[0] << 6) | (c[1] << 3) | c[2]]);
}

/// OpenVDB's FastSweeping::SweepingKernel update of one voxel (a neighbour
/// is valid below 1000, as there).
inline void update(const SweepLeaf& L, int i, int j, int k, float h, float sqrt2h)
{
    float d[3];
    for (int a = 0; a < 3; ++a) d[a] = std::min(neighbour(L, i, j, k, a, -1), neighbour(L, i, j, k, a, +1));
    if (!(d[0] < 1000.f || d[1] < 1000.f || d[2] < 1000.f)) return;  // no valid neighbour
    float& value = L.data[(i << 6) | (j << 3) | k];
    const float sign = value >= 0.f ? 1.f : -1.f;
    const float absV = std::fabs(value);
    float d1 = d[0], d2 = d[1], d3 = d[2];
    if (d2 < d1) std::swap(d1, d2);
    if (d3 < d2) std::swap(d2, d3);
    if (d2 < d1) std::swap(d1, d2);
    float u = d1 + h;
    if (u <= d2) {  // one neighbour
        if (u < absV) value = sign * u;
        return;
    }
    if (d2 <= sqrt2h + d1) {  // two: (x - d1)² + (x - d2)² = h²
        const float D = 2.f * h * h - (d1 - d2) * (d1 - d2);
        u = 0.5f * (d1 + d2 + std::sqrt(D));
        if (u > d2 && u <= d3) {
            if (u < absV) value = sign * u;
            return;
        }
    }
    // three: 3x² − 2(d1 + d2 + d3)x + d1² + d2² + d3² − h² = 0
    const float d123 = d1 + d2 + d3;
    const float D = d123 * d123 - 3.f * (d1 * d1 + d2 * d2 + d3 * d3 - h * h);
    if (D >= 0.f) {
        u = float(1.0 / 3.0) * (d123 + std::sqrt(D));
        if (u < absV) value = sign * u;
    }
}

} // namespace

openvdb::FloatGrid::Ptr sweep_distance(const openvdb::FloatGrid& seed, const openvdb::BoolGrid& solve)
{
    // Initialisation as FastSweeping::initMask: unknown values ±FLT_MAX by
    // sign, the solve voxels made active, the voxels to update = the active
    // ones not known.
    openvdb::FloatGrid::Ptr out = seed.deepCopy();
    openvdb::tools::changeLevelSetBackground(out->tree(), kUnknown);
    out->tree().topologyUnion(solve.tree());
    out->tree().voxelizeActiveTiles();

    std::vector<FloatLeaf*> leafs;
    leafs.reserve(out->tree().leafCount());
    for (auto it = out->tree().beginLeaf(); it; ++it) leafs.push_back(it.getLeaf());
    std::vector<SweepLeaf> L(leafs.size());
    const openvdb::FloatTree& tree = out->tree();
    tbb::parallel_for(tbb::blocked_range<size_t>(0, leafs.size(), 64), [&](const tbb::blocked_range<size_t>& r) {
        openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(tree);
        for (size_t n = r.begin(); n != r.end(); ++n) {
            FloatLeaf& leaf = *leafs[n];
            SweepLeaf& s = L[n];
            s.origin = leaf.origin();
            s.data = leaf.buffer().data();
            for (auto v = leaf.cbeginValueOn(); v; ++v)
                if (!(std::fabs(s.data[v.pos()]) < kUnknown)) s.todo.setOn(v.pos());
            for (int a = 0; a < 3; ++a)
                for (int side = 0; side < 2; ++side) {
                    openvdb::Coord o = s.origin;
                    o[a] += side ? kDim : -kDim;
                    const FloatLeaf* nb = acc.probeConstLeaf(o);
                    s.nb[2 * a + side] = nb ? nb->buffer().data() : nullptr;
                }
        }
    });

    const float h = float(out->voxelSize()[0]);
    const float sqrt2h = std::sqrt(2.f) * h;
    // The leaves with voxels to update, ordered per family below.
    std::vector<size_t> todo;
    todo.reserve(L.size());
    for (size_t n = 0; n < L.size(); ++n)
        if (!L[n].todo.isOff()) todo.push_back(n);
    // The four hyperplane families: key = i + sy·j + sz·k.
    const int families[4][2] = {{1, 1}, {1, -1}, {-1, 1}, {-1, -1}};
    for (const auto& fam : families) {
        if (todo.empty()) break;
        const int sy = fam[0], sz = fam[1];
        auto key = [&](const openvdb::Coord& c) { return c.x() + sy * c.y() + sz * c.z(); };
        // Leaves sorted by their origin's key (a multiple of 8); a leaf's
        // voxels have keys origin key + [lo, hi].
        const int lo = std::min(0, sy * (kDim - 1)) + std::min(0, sz * (kDim - 1));
        const int hi = (kDim - 1) + std::max(0, sy * (kDim - 1)) + std::max(0, sz * (kDim - 1));
        std::vector<size_t> order = todo;
        std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
            const int ka = key(L[a].origin), kb = key(L[b].origin);
            return ka != kb ? ka < kb : a < b;
        });
        const int kmin = key(L[order.front()].origin) + lo, kmax = key(L[order.back()].origin) + hi;
        auto plane = [&](int K) {
            // The leaves whose keys reach K: origin key in [K − hi, K − lo].
            const auto first = std::lower_bound(order.begin(), order.end(), K - hi,
                                                [&](size_t n, int v) { return key(L[n].origin) < v; });
            const auto last =
                std::upper_bound(first, order.end(), K - lo, [&](int v, size_t n) { return v < key(L[n].origin); });
            if (first == last) return;
            tbb::parallel_for(
                tbb::blocked_range<size_t>(size_t(first - order.begin()), size_t(last - order.begin()), 8),
                [&](const tbb::blocked_range<size_t>& r) {
                    for (size_t q = r.begin(); q != r.end(); ++q) {
                        const SweepLeaf& s = L[order[q]];
                        const int local = K - key(s.origin);
                        for (int i = 0; i < kDim; ++i)
                            for (int j = 0; j < kDim; ++j) {
                                const int k = sz * (local - i - sy * j);
                                if (k < 0 || k >= kDim) continue;
                                if (s.todo.isOn(openvdb::Index((i << 6) | (j << 3) | k))) update(s, i, j, k, h, sqrt2h);
                            }
                    }
                });
        };
        for (int K = kmin; K <= kmax; ++K) plane(K);
        for (int K = kmax; K >= kmin; --K) plane(K);
    }

    // Finalisation as FastSweeping::sweep(finalize): voxels never reached
    // take the extreme values solved, and so does the background.
    openvdb::tree::LeafManager<openvdb::FloatTree> mgr(out->tree());
    using MM = std::pair<float, float>;
    const MM e = tbb::parallel_reduce(
        mgr.leafRange(), MM(kUnknown, -kUnknown),
        [](const openvdb::tree::LeafManager<openvdb::FloatTree>::LeafRange& r, MM m) {
            for (auto leaf = r.begin(); leaf; ++leaf)
                for (auto v = leaf->cbeginValueOn(); v; ++v) {
                    const float x = *v;
                    if (x < m.first && x != -kUnknown) m.first = x;
                    if (x > m.second && x != kUnknown) m.second = x;
                }
            return m;
        },
        [](MM a, MM b) { return MM(std::min(a.first, b.first), std::max(a.second, b.second)); });
    mgr.foreach([&](FloatLeaf& leaf, size_t) {
        for (auto v = leaf.beginValueOn(); v; ++v) {
            if (*v == -kUnknown) v.setValue(e.first);
            else if (*v == kUnknown) v.setValue(e.second);
        }
    });
    openvdb::tools::changeAsymmetricLevelSetBackground(out->tree(), e.second, e.first);
    return out;
}

} // namespace cumulo::model
