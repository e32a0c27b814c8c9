/// @file level_set.cpp
/// @brief Mesh → level set (direct or by morphological closing), rebuilds, fog.
#include "cumulo/model/level_set.h"
#include "cumulo/error.h"
#include "cumulo/memory.h"
#include "fast_sweep.h"
#include "stencil.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <numeric>
#include <sstream>

namespace cumulo::model {

void check_voxel_size(double v, const std::string& field)
{
    if (!(v > 0.0) || !std::isfinite(v)) {
        std::ostringstream os;
        os << field << " must be a finite number > 0 (got " << v << ")";
        throw InputError(os.str());
    }
}

double default_voxel_size(const openvdb::Vec3d& lo, const openvdb::Vec3d& hi, double voxels_across)
{
    const openvdb::Vec3d d = hi - lo;
    const double longest = std::max({d.x(), d.y(), d.z()});
    if (!(longest > 0.0) || !std::isfinite(longest))
        throw InputError("cannot derive a voxel size from degenerate bounds");
    return longest / voxels_across;
}

double estimate_band_bytes(double area, double voxel_size, double band_voxels)
{
    const double voxels = area / (voxel_size * voxel_size) * band_voxels;
    // 4 bytes a value, leaves about half full at the band's edges (x2), the
    // input, the working copy and the rebuilt grid alive at once (x3), and the
    // mesh that a rebuild extracts (~x0.5).
    return voxels * 4.0 * 2.0 * 3.5;
}

namespace {

openvdb::math::Transform::Ptr linear_transform(double voxel_size)
{
    return openvdb::math::Transform::createLinearTransform(voxel_size);
}

/// A leaf of inactive ±far holding the sign of every value of @a src, or
/// without one (a tile there) the sign of @a tile: what a fast sweep takes
/// a new voxel's sign from.
openvdb::FloatTree::LeafNodeType* sign_leaf(const openvdb::Coord& origin, const openvdb::FloatTree::LeafNodeType* src,
                                            float tile, float far)
{
    auto* leaf = new openvdb::FloatTree::LeafNodeType(origin, tile > 0.f ? far : -far, false);
    if (src) {
        const float* data = src->buffer().data();
        for (openvdb::Index i = 0; i < openvdb::FloatTree::LeafNodeType::SIZE; ++i)
            leaf->setValueOnly(i, data[i] > 0.f ? far : -far);
    }
    return leaf;
}

/// Union-find over polygon vertices: connected components of a mesh.
struct Components {
    std::vector<openvdb::Index32> parent;
    explicit Components(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
    openvdb::Index32 find(openvdb::Index32 a)
    {
        while (parent[a] != a) a = parent[a] = parent[parent[a]];
        return a;
    }
    void unite(openvdb::Index32 a, openvdb::Index32 b)
    {
        a = find(a), b = find(b);
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
};

/// Keeps the components of a closed oriented mesh whose signed volume is
/// positive (outer sheets; inner sheets, oriented into their cavity, have
/// negative volume).
Mesh outer_sheets(const Mesh& shell)
{
    Components cc(shell.points.size());
    for (const auto& t : shell.triangles) {
        cc.unite(t[0], t[1]);
        cc.unite(t[1], t[2]);
    }
    for (const auto& q : shell.quads) {
        cc.unite(q[0], q[1]);
        cc.unite(q[1], q[2]);
        cc.unite(q[2], q[3]);
    }
    std::vector<double> volume(shell.points.size(), 0.0);
    auto tet = [&](openvdb::Index32 a, openvdb::Index32 b, openvdb::Index32 c) {
        const openvdb::Vec3d p0(shell.points[a]), p1(shell.points[b]), p2(shell.points[c]);
        return p0.dot(p1.cross(p2)) / 6.0;
    };
    for (const auto& t : shell.triangles) volume[cc.find(t[0])] += tet(t[0], t[1], t[2]);
    for (const auto& q : shell.quads) volume[cc.find(q[0])] += tet(q[0], q[1], q[2]) + tet(q[0], q[2], q[3]);
    Mesh out;
    out.points = shell.points;
    for (const auto& t : shell.triangles)
        if (volume[cc.find(t[0])] > 0.0) out.triangles.push_back(t);
    for (const auto& q : shell.quads)
        if (volume[cc.find(q[0])] > 0.0) out.quads.push_back(q);
    return out;
}

/// Closes every hole with a fan of triangles from its centroid: one triangle
/// per boundary edge (an edge used by a single polygon), the holes being the
/// connected sets of boundary edges. Order along a loop does not matter, so
/// tangled boundaries of scans are handled; meshToVolume needs a closed
/// surface but neither a manifold nor a consistently oriented one.
Mesh cap_holes(const Mesh& mesh, size_t* caps)
{
    std::vector<std::pair<std::uint64_t, std::uint64_t>> edges;  // (key, directed a<<32|b)
    auto add = [&](openvdb::Index32 a, openvdb::Index32 b) {
        if (a == b) return;
        const std::uint64_t key = (std::uint64_t(std::min(a, b)) << 32) | std::max(a, b);
        edges.push_back({key, (std::uint64_t(a) << 32) | b});
    };
    for (const auto& t : mesh.triangles) {
        add(t[0], t[1]);
        add(t[1], t[2]);
        add(t[2], t[0]);
    }
    for (const auto& q : mesh.quads) {
        add(q[0], q[1]);
        add(q[1], q[2]);
        add(q[2], q[3]);
        add(q[3], q[0]);
    }
    std::sort(edges.begin(), edges.end());
    std::vector<std::uint64_t> boundary;  // directed edges used once
    for (size_t i = 0; i < edges.size();) {
        size_t j = i;
        while (j < edges.size() && edges[j].first == edges[i].first) ++j;
        if (j - i == 1) boundary.push_back(edges[i].second);
        i = j;
    }
    Mesh out = mesh;
    if (caps) *caps = 0;
    if (boundary.empty()) return out;
    Components cc(mesh.points.size());
    for (std::uint64_t e : boundary) cc.unite(openvdb::Index32(e >> 32), openvdb::Index32(e & 0xffffffffu));
    // Centroid of each hole's vertices (each vertex counted once).
    std::vector<openvdb::Index32> hole_of(mesh.points.size(), openvdb::Index32(-1));
    std::vector<openvdb::Vec3d> sum;
    std::vector<double> count;
    std::vector<char> seen(mesh.points.size(), 0);
    for (std::uint64_t e : boundary) {
        for (openvdb::Index32 v : {openvdb::Index32(e >> 32), openvdb::Index32(e & 0xffffffffu)}) {
            const openvdb::Index32 root = cc.find(v);
            if (hole_of[root] == openvdb::Index32(-1)) {
                hole_of[root] = openvdb::Index32(sum.size());
                sum.emplace_back(0.0);
                count.push_back(0.0);
            }
            if (!seen[v]) {
                seen[v] = 1;
                sum[hole_of[root]] += openvdb::Vec3d(mesh.points[v]);
                count[hole_of[root]] += 1.0;
            }
        }
    }
    const openvdb::Index32 first = openvdb::Index32(out.points.size());
    for (size_t h = 0; h < sum.size(); ++h) out.points.emplace_back(sum[h] / count[h]);
    for (std::uint64_t e : boundary) {
        const openvdb::Index32 a = openvdb::Index32(e >> 32), b = openvdb::Index32(e & 0xffffffffu);
        // Reversed (b, a): the cap's edge runs against its neighbour's.
        out.triangles.emplace_back(b, a, first + hole_of[cc.find(a)]);
    }
    if (caps) *caps = sum.size();
    return out;
}

/// A leak or an inversion shows at the corners of the padded bounds: they
/// must be outside (φ > 0), and something must be inside.
void sanity_check(const openvdb::FloatGrid& grid, const Mesh& mesh, const std::string& method)
{
    auto [lo, hi] = mesh.bounds();
    const openvdb::Vec3d pad = (hi - lo) * 0.05 + openvdb::Vec3d(grid.voxelSize().x() * 4.0);
    lo -= pad;
    hi += pad;
    const openvdb::FloatGrid::ConstAccessor acc = grid.getConstAccessor();
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> sampler(
        acc, grid.transform());
    for (int c = 0; c < 8; ++c) {
        const openvdb::Vec3d p((c & 1) ? hi.x() : lo.x(), (c & 2) ? hi.y() : lo.y(), (c & 4) ? hi.z() : lo.z());
        if (!(sampler.wsSample(p) > 0.f))
            throw InputError("mesh → level set (" + method +
                             ") gave an inverted or leaking result; the mesh is not a usable solid");
    }
    bool inside = false;  // any negative value, tile or voxel
    for (auto it = grid.cbeginValueAll(); it && !inside; ++it) inside = *it < 0.f;
    if (!inside) throw InputError("mesh encloses no volume at this voxel size");
}

} // namespace

openvdb::FloatGrid::Ptr mesh_to_level_set(const Mesh& mesh, double voxel_size, double half_width_voxels,
                                          double closing_radius, MeshConversion* report)
{
    check_voxel_size(voxel_size, "voxel_size");
    if (mesh.points.empty() || mesh.polygon_count() == 0) throw InputError("mesh is empty");
    if (!(half_width_voxels >= 1.0)) throw InputError("half_width must be >= 1 voxel");
    const MeshTopology topo = analyze_topology(mesh);
    MeshConversion rep;
    rep.closed = topo.closed();
    rep.boundary_edges = topo.boundary_edges;
    rep.nonmanifold_edges = topo.nonmanifold_edges;
    rep.holes = topo.hole_diameters.size();
    rep.widest_hole = topo.widest_hole();

    auto [lo, hi] = mesh.bounds();
    const double longest = std::max({hi.x() - lo.x(), hi.y() - lo.y(), hi.z() - lo.z()});
    if (longest / voxel_size > 1.0e6)
        throw InputError("voxel_size " + std::to_string(voxel_size) +
                         " gives more than a million voxels across the mesh");
    const float hw = float(half_width_voxels);
    auto xform = linear_transform(voxel_size);
    openvdb::FloatGrid::Ptr grid;

    const bool force_closing = closing_radius > 0.0;
    if (!force_closing) {
        check_memory(estimate_band_bytes(mesh.surface_area(), voxel_size, 2.0 * hw), "converting the mesh");
        if (rep.closed) {
            rep.method = "meshToLevelSet";
            grid =
                openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(*xform, mesh.points, mesh.triangles, mesh.quads, hw);
        } else {
            // Open mesh: cap each hole with a fan from its centroid, then the
            // direct conversion. Exact away from the holes.
            rep.method = "capped";
            const Mesh capped = cap_holes(mesh, nullptr);
            grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(*xform, capped.points, capped.triangles,
                                                                      capped.quads, hw);
            try {
                sanity_check(*grid, mesh, rep.method);
            } catch (const InputError&) {
                grid.reset();  // a tangled scan: fall back to closing
            }
        }
    }
    if (!grid) {
        double r = closing_radius > 0.0 ? closing_radius : 0.5 * rep.widest_hole + 2.0 * voxel_size;
        if (rep.widest_hole > 0.5 * longest && closing_radius <= 0.0) {
            std::ostringstream os;
            os << "mesh has a hole " << rep.widest_hole << " wide, more than half its size (" << longest
               << "): too wide to close; cap it in the modelling package";
            throw InputError(os.str());
        }
        rep.method = "closing";
        rep.closing_radius = r;
        const float rv = float(r / voxel_size);
        check_memory(estimate_band_bytes(mesh.surface_area(), voxel_size, 2.0 * (rv + hw + 2.0)),
                     "closing the open mesh");
        // 1. Unsigned distance, wide enough to hold the shell at distance r.
        auto udf = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(*xform, mesh.points, mesh.triangles,
                                                                                   mesh.quads, rv + hw + 2.f);
        // 2. The shell's surface: watertight by construction (marching on a field).
        Mesh shell;
        openvdb::tools::volumeToMesh(*udf, shell.points, shell.triangles, shell.quads, r, 0.0);
        udf.reset();
        // 3. Drop the inner sheets; what is left bounds the dilated solid.
        Mesh outer = outer_sheets(shell);
        if (outer.polygon_count() == 0) throw InputError("mesh encloses no volume");
        // 4. Level set of the dilated solid with room inside for the erosion,
        // 5. then erode by r.
        auto dilated = openvdb::tools::meshToSignedDistanceField<openvdb::FloatGrid>(
            *xform, outer.points, outer.triangles, outer.quads, hw, rv + hw + 1.f);
        grid = openvdb::tools::levelSetRebuild(*dilated, float(-r), hw, hw);
    }
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    grid->setName("surface");
    sanity_check(*grid, mesh, rep.method);
    if (report) *report = rep;
    return grid;
}

openvdb::FloatGrid::Ptr as_level_set_of(openvdb::FloatGrid::Ptr out, const openvdb::FloatGrid& from)
{
    out->setName(from.getName());
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    for (auto it = from.beginMeta(); it != from.endMeta(); ++it)
        if (it->second) out->insertMeta(it->first, *it->second);
    return out;
}

openvdb::FloatGrid::Ptr rebuild(const openvdb::FloatGrid& surface, double exterior_voxels, double interior_voxels,
                                double isovalue, double voxel_size)
{
    openvdb::math::Transform::Ptr xform;
    if (voxel_size > 0.0) {
        check_voxel_size(voxel_size, "voxel_size");
        xform = linear_transform(voxel_size);
    }
    return as_level_set_of(openvdb::tools::levelSetRebuild(surface, float(isovalue), float(exterior_voxels),
                                                           float(interior_voxels), xform.get()),
                           surface);
}

void dilate_ball(openvdb::BoolTree& tree, int r)
{
    if (r <= 0) return;
    openvdb::tools::dilateActiveValues(tree, (r + 1) / 2, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    if (r / 2 > 0)
        openvdb::tools::dilateActiveValues(tree, r / 2, openvdb::tools::NN_FACE, openvdb::tools::IGNORE_TILES);
}

openvdb::FloatGrid::Ptr redistance(const openvdb::FloatGrid& field, double exterior_voxels, double interior_voxels)
{
    using openvdb::Coord;
    using openvdb::Index;
    using FloatLeaf = openvdb::FloatTree::LeafNodeType;
    const double vs = field.voxelSize().x();
    if (!(exterior_voxels > 0.0) || !(interior_voxels > 0.0))
        throw InputError("redistance: band widths must be > 0 voxels");
    // Beyond any distance the sweep computes.
    const float far = float((std::ceil(std::max(exterior_voxels, interior_voxels)) + 3.0) * vs);

    // 1. The interface: active voxels with a face neighbour (active or not)
    //    on the other side of zero, each given its distance to the crossing
    //    — |φ|/|∇φ| (central differences: right whatever the direction of
    //    the surface and whatever φ's scale), never more than the distance
    //    to the linear crossings along the axes (OpenVDB's own FastSweeping
    //    initialisation, which alone overestimates a diagonal surface's
    //    distance by up to 0.4 voxel). Only leaves holding some are made:
    //    the work follows the surface, not the (possibly wide) input band.
    openvdb::tree::LeafManager<const openvdb::FloatTree> in_leaves(field.tree());
    std::vector<FloatLeaf*> made(in_leaves.leafCount(), nullptr);
    in_leaves.foreach([&](const FloatLeaf& leaf, size_t idx) {
        auto acc = field.getConstAccessor();
        const float* data = leaf.buffer().data();
        FloatLeaf* out = nullptr;
        for (auto it = leaf.cbeginValueOn(); it; ++it) {
            const Index n = it.pos();
            const float v = data[n];
            const bool above = v > 0.f;
            float nb[6];
            face_neighbours(data, n, it.getCoord(), acc, nb);
            bool crossing = false;
            for (int f = 0; f < 6; ++f) crossing |= (nb[f] > 0.f) != above;
            if (!crossing) continue;
            float inv_d2 = 0.f;
            for (int axis = 0; axis < 3; ++axis) {
                float d = 2.f;  // in voxels; 2 = no crossing on this axis
                for (int f = 2 * axis; f < 2 * axis + 2; ++f)
                    if ((nb[f] > 0.f) != above) d = std::min(d, std::fabs(v / (v - nb[f])));
                if (d < 2.f) inv_d2 += 1.f / std::max(d * d, 1e-12f);
            }
            float dist = 1.f / std::sqrt(inv_d2);  // voxels, from the axes' crossings
            const float gx = 0.5f * (nb[1] - nb[0]), gy = 0.5f * (nb[3] - nb[2]), gz = 0.5f * (nb[5] - nb[4]);
            const float g = std::sqrt(gx * gx + gy * gy + gz * gz);  // per voxel
            if (g > 0.f) dist = std::min(dist, std::fabs(v) / g);
            if (!out) out = sign_leaf(leaf.origin(), &leaf, 0.f, far);
            out->setValueOn(n, above ? float(dist * vs) : -float(dist * vs));
        }
        made[idx] = out;
    });
    openvdb::FloatGrid::Ptr seed = openvdb::FloatGrid::create(far);
    seed->setTransform(field.transform().copy());
    for (FloatLeaf* leaf : made)
        if (leaf) seed->tree().addLeaf(leaf);
    if (seed->tree().leafCount() == 0)  // no surface left: levelSetRebuild makes the empty level set
        return rebuild(field, exterior_voxels, interior_voxels);

    // 2. The voxels to solve: within the band of the interface on each side
    //    (dilate_ball, which holds the Euclidean balls; one voxel more for
    //    surfaces on the far side of their interface voxel). The wider side
    //    is dilated on, then cut to that side's voxels.
    const int r_ex = int(std::ceil(exterior_voxels)) + 1, r_in = int(std::ceil(interior_voxels)) + 1;
    openvdb::BoolGrid::Ptr solve = openvdb::BoolGrid::create(false);
    solve->setTransform(field.transform().copy());
    solve->tree().topologyUnion(seed->tree());
    dilate_ball(solve->tree(), std::min(r_ex, r_in));
    if (r_ex != r_in) {
        // Dilated in steps of a few voxels, each cut back to the wider side,
        // so the dilation does not also fill the other side's (often solid)
        // interior. A voxel on the wider side within the box distance of the
        // interface is still reached: through voxels of its own side.
        const bool outside = r_ex > r_in;
        openvdb::BoolTree wider(solve->tree());
        auto cut = [&](openvdb::BoolTree& t) {
            openvdb::tree::LeafManager<openvdb::BoolTree> wl(t);
            wl.foreach([&](openvdb::BoolTree::LeafNodeType& leaf, size_t) {
                auto acc = field.getConstAccessor();
                const FloatLeaf* src = field.tree().probeConstLeaf(leaf.origin());
                if (!src) {  // a tile of the field: one side for the whole leaf
                    if ((acc.getValue(leaf.origin()) > 0.f) != outside) leaf.setValuesOff();
                    return;
                }
                for (auto it = leaf.beginValueOn(); it; ++it)
                    if ((src->getValue(it.pos()) > 0.f) != outside) it.setValueOff();
            });
            openvdb::tools::pruneInactive(t);
        };
        cut(wider);
        for (int left = std::abs(r_ex - r_in); left > 0;) {
            const int step = std::min(left, 6);
            dilate_ball(wider, step);
            cut(wider);
            left -= step;
        }
        solve->tree().topologyUnion(wider);
    }
    // Leaves the sweep reaches that hold no interface, with the field's sign
    // (a solved voxel takes its sign from the value it finds there).
    {
        std::vector<Coord> origins;
        for (auto it = solve->tree().cbeginLeaf(); it; ++it)
            if (!seed->tree().probeConstLeaf(it->origin())) origins.push_back(it->origin());
        std::vector<FloatLeaf*> extra(origins.size(), nullptr);
        tbb::parallel_for(tbb::blocked_range<size_t>(0, origins.size(), 64), [&](const tbb::blocked_range<size_t>& r) {
            auto acc = field.getConstAccessor();
            for (size_t i = r.begin(); i != r.end(); ++i)
                extra[i] =
                    sign_leaf(origins[i], field.tree().probeConstLeaf(origins[i]), acc.getValue(origins[i]), far);
        });
        for (FloatLeaf* leaf : extra) seed->tree().addLeaf(leaf);
    }

    // 3. Eikonal solve over those voxels from the fixed interface (fast
    //    sweeping, Zhao 2005: openvdb::tools::maskSdf's result, read from
    //    leaf buffers; fast_sweep.h).
    openvdb::FloatGrid::Ptr out = sweep_distance(*seed, *solve);
    // 4. Clip to the requested band: values beyond it inactive, ±background;
    //    tiles (never swept) take the field's sign.
    const float ex = float(exterior_voxels * vs), in = float(interior_voxels * vs);
    openvdb::tree::LeafManager<openvdb::FloatTree> out_leaves(out->tree());
    out_leaves.foreach([&](FloatLeaf& leaf, size_t) {
        for (auto it = leaf.beginValueOn(); it; ++it)
            if (!(*it < ex && *it > -in)) it.setValueOff();
    });
    openvdb::tools::changeAsymmetricLevelSetBackground(out_leaves, ex, -in);
    {
        auto acc = field.getConstAccessor();
        auto tile = out->tree().beginValueOff();
        tile.setMaxDepth(openvdb::FloatTree::ValueOffIter::LEAF_DEPTH - 1);
        for (; tile; ++tile) tile.setValue(acc.getValue(tile.getCoord()) > 0.f ? ex : -in);
    }
    // (Asymmetric: pruned leaves inside take -in, not -background.)
    openvdb::tools::pruneLevelSet(out->tree(), ex, -in);
    return as_level_set_of(out, field);
}

openvdb::FloatGrid::Ptr widen_band(const openvdb::FloatGrid& level_set, double exterior_voxels, double interior_voxels)
{
    using openvdb::Coord;
    using openvdb::Index;
    using FloatLeaf = openvdb::FloatTree::LeafNodeType;
    const double vs = level_set.voxelSize().x();
    if (!level_set.transform().isLinear()) return redistance(level_set, exterior_voxels, interior_voxels);
    const float bg = level_set.background();
    // 1. The coarse level set: the fine values at even voxels (coarse voxel
    //    I sits on fine voxel 2I), so its surface is the fine one, sampled.
    openvdb::math::Transform::Ptr cxf = level_set.transform().copy();
    cxf->preScale(2.0);
    std::vector<Coord> corigins;
    for (auto it = level_set.tree().cbeginLeaf(); it; ++it) {
        const Coord o = it->origin();
        // floor(o / 2) rounded down to the coarse leaf's origin (times 8, not
        // << 3: shifting a negative value left is undefined; UBSan, make test-asan)
        corigins.emplace_back((o.x() >> 4) * 8, (o.y() >> 4) * 8, (o.z() >> 4) * 8);
    }
    std::sort(corigins.begin(), corigins.end());
    corigins.erase(std::unique(corigins.begin(), corigins.end()), corigins.end());
    std::vector<FloatLeaf*> cleaves(corigins.size(), nullptr);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, corigins.size(), 16), [&](const tbb::blocked_range<size_t>& r) {
        auto acc = level_set.getConstAccessor();
        for (size_t i = r.begin(); i != r.end(); ++i) {
            auto* leaf = new FloatLeaf(corigins[i], bg, false);
            for (Index n = 0; n < FloatLeaf::SIZE; ++n) {
                const Coord g = leaf->offsetToGlobalCoord(n), fine(2 * g.x(), 2 * g.y(), 2 * g.z());
                float v;
                if (acc.probeValue(fine, v)) leaf->setValueOn(n, v);
                else leaf->setValueOnly(n, v > 0.f ? bg : -bg);
            }
            cleaves[i] = leaf;
        }
    });
    openvdb::FloatGrid::Ptr coarse = openvdb::FloatGrid::create(bg);
    coarse->setTransform(cxf);
    coarse->setGridClass(openvdb::GRID_LEVEL_SET);
    for (FloatLeaf* leaf : cleaves) coarse->tree().addLeaf(leaf);
    openvdb::tools::signedFloodFill(coarse->tree());  // inside tiles negative
    // 2. The wide band on the coarse grid (an eighth of the voxels).
    openvdb::FloatGrid::Ptr cwide =
        redistance(*coarse, std::ceil(exterior_voxels / 2.0) + 1.0, std::ceil(interior_voxels / 2.0) + 1.0);
    // 3. Back on the fine grid: the fine values where the input has them
    //    (near the surface), trilinear from the coarse band elsewhere.
    openvdb::FloatGrid::Ptr out = level_set.deepCopy();
    const float ex = float(exterior_voxels * vs), in = float(interior_voxels * vs);
    std::vector<Coord> forigins;
    for (auto it = cwide->tree().cbeginLeaf(); it; ++it)
        for (int a = 0; a < 2; ++a)
            for (int b = 0; b < 2; ++b)
                for (int c = 0; c < 2; ++c)
                    forigins.emplace_back(2 * it->origin().x() + 8 * a, 2 * it->origin().y() + 8 * b,
                                          2 * it->origin().z() + 8 * c);
    std::vector<FloatLeaf*> fleaves(forigins.size(), nullptr);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, forigins.size(), 16), [&](const tbb::blocked_range<size_t>& r) {
        auto facc = level_set.getConstAccessor();
        auto cacc = cwide->getConstAccessor();
        for (size_t i = r.begin(); i != r.end(); ++i) {
            const FloatLeaf* have = level_set.tree().probeConstLeaf(forigins[i]);
            auto* leaf = have ? new FloatLeaf(*have) : new FloatLeaf(forigins[i], facc.getValue(forigins[i]), false);
            bool any = have != nullptr;
            for (Index n = 0; n < FloatLeaf::SIZE; ++n) {
                if (leaf->isValueOn(n)) continue;  // the input's own value
                const Coord f = leaf->offsetToGlobalCoord(n);
                // Coarse index space: fine voxel f is at f / 2.
                const openvdb::Vec3d ci(0.5 * f.x(), 0.5 * f.y(), 0.5 * f.z());
                const float v = openvdb::tools::BoxSampler::sample(cacc, ci);
                if (v < ex && v > -in) {
                    leaf->setValueOn(n, v);
                    any = true;
                } else {
                    leaf->setValueOnly(n, v > 0.f ? std::max(v, ex) : std::min(v, -in));
                }
            }
            if (any) fleaves[i] = leaf;
            else delete leaf;
        }
    });
    for (FloatLeaf* leaf : fleaves)
        if (leaf) out->tree().addLeaf(leaf);
    openvdb::tools::changeAsymmetricLevelSetBackground(out->tree(), ex, -in);
    return out;
}

openvdb::FloatGrid::Ptr fog_from_level_set(const openvdb::FloatGrid& surface, double falloff, double scale)
{
    const double vs = surface.voxelSize().x();
    if (!(falloff > 0.0) || !std::isfinite(falloff)) throw InputError("density falloff must be > 0 (world units)");
    if (!(scale > 0.0) || !std::isfinite(scale)) throw InputError("density scale must be a finite number > 0");
    const float k = float(scale);
    // sdfToFogVolume ramps over min(cutoff, interior band): make the band
    // at least as deep as the falloff.
    const int in_voxels = int(std::max(1.0, std::ceil(falloff / vs) + 1.0));
    const int have = int(std::floor(surface.background() / vs + 1e-3));
    openvdb::FloatGrid::Ptr fog;
    if (have >= 1 && have <= 64) {
        // A band deep enough already is used as it is: a rebuild meshes the
        // surface and voxelises it again (0.9 s of a 2 s quick look of a
        // 125^3 level-set sphere whose 3-voxel band fits a 2-voxel falloff).
        // A shallower one is widened by fast sweeping (cheaper than a rebuild).
        fog = in_voxels <= have
            ? surface.deepCopy()
            : openvdb::tools::dilateSdf(surface, in_voxels - have, openvdb::tools::NN_FACE_EDGE_VERTEX, 1,
                                        openvdb::tools::FastSweepingDomain::SWEEP_LESS_THAN_ISOVALUE);
    } else {
        fog = openvdb::tools::levelSetRebuild(surface, 0.f, 1.f, float(in_voxels));
    }
    openvdb::tools::sdfToFogVolume(*fog, float(falloff));
    // OpenVDB 10's sdfToFogVolume scales by 1/falloff without clamping, and
    // leaves the interior's inactive leaf voxels at background/falloff:
    // clamp to [0, 1] and make every inside voxel an active 1.
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(fog->tree());
    leaves.foreach([k](openvdb::FloatTree::LeafNodeType& leaf, size_t) {
        for (auto it = leaf.beginValueAll(); it; ++it) {
            const float v = *it;
            if (v >= 1.f || (!it.isValueOn() && v > 0.f)) {
                it.setValue(k);
                it.setValueOn(true);
            } else if (v < 0.f) {
                it.setValue(0.f);
            } else if (k != 1.f) {
                it.setValue(v * k);
            }
        }
    });
    if (k != 1.f) {
        // Interior tiles (sdfToFogVolume made them active 1s).
        for (auto it = fog->tree().beginValueOn(); it; ++it)
            if (!it.isVoxelValue() && *it > 0.f) it.setValue(k);
    }
    fog->setName("density");
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    return fog;
}

openvdb::FloatGrid::Ptr cut_below(const openvdb::FloatGrid& surface, double height, double half_width_voxels)
{
    if (!std::isfinite(height)) throw InputError("base height must be a finite number");
    const openvdb::CoordBBox ib = surface.evalActiveVoxelBoundingBox();
    if (ib.empty()) throw InputError("base cut: the level set is empty");
    const openvdb::math::Transform& xf = surface.transform();
    const double vs = surface.voxelSize().x();
    const openvdb::BBoxd wb = xf.indexToWorld(ib);
    if (height <= wb.min().y()) return surface.deepCopy();  // nothing below the plane
    const double pad = vs * (4.0 + half_width_voxels);
    const openvdb::BBoxd keep(openvdb::Vec3d(wb.min().x() - pad, height, wb.min().z() - pad),
                              wb.max() + openvdb::Vec3d(pad));
    if (!(keep.max().y() > height)) throw InputError("base cut: the base is above the whole cloud");
    openvdb::FloatGrid::Ptr grid = surface.deepCopy();
    auto box = openvdb::tools::createLevelSetBox<openvdb::FloatGrid>(keep, xf, float(half_width_voxels));
    openvdb::tools::csgIntersection(*grid, *box);
    // CSG leaves a valid sign but not a distance near the seam: redistance.
    openvdb::FloatGrid::Ptr out = redistance(*grid, half_width_voxels, half_width_voxels);
    if (out->activeVoxelCount() == 0) throw InputError("base cut: the base is above the whole cloud");
    return as_level_set_of(out, surface);
}

} // namespace cumulo::model
