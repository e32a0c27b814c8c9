/// @file level_set.cpp
/// @brief Mesh → level set (direct or by morphological closing), rebuilds, fog.
#include "cumulo/model/level_set.h"
#include "cumulo/error.h"

#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <openvdb/tree/LeafManager.h>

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

double available_memory_bytes()
{
    std::ifstream in("/proc/meminfo");
    std::string key;
    double kb = 0.0;
    std::string unit;
    while (in >> key >> kb >> unit)
        if (key == "MemAvailable:") return kb * 1024.0;
    return 0.0;
}

void check_memory(double bytes, const std::string& what)
{
    const double avail = available_memory_bytes();
    if (avail > 0.0 && bytes > 0.75 * avail) {
        std::ostringstream os;
        os.setf(std::ios::fixed);
        os.precision(1);
        os << what << " would need about " << bytes / double(1 << 30) << " GiB, more than the "
           << avail / double(1 << 30) << " GiB available; use a larger voxel size";
        throw InputError(os.str());
    }
}

namespace {

openvdb::math::Transform::Ptr linear_transform(double voxel_size)
{
    return openvdb::math::Transform::createLinearTransform(voxel_size);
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
    for (const auto& t : shell.triangles) { cc.unite(t[0], t[1]); cc.unite(t[1], t[2]); }
    for (const auto& q : shell.quads) { cc.unite(q[0], q[1]); cc.unite(q[1], q[2]); cc.unite(q[2], q[3]); }
    std::vector<double> volume(shell.points.size(), 0.0);
    auto tet = [&](openvdb::Index32 a, openvdb::Index32 b, openvdb::Index32 c) {
        const openvdb::Vec3d p0(shell.points[a]), p1(shell.points[b]), p2(shell.points[c]);
        return p0.dot(p1.cross(p2)) / 6.0;
    };
    for (const auto& t : shell.triangles) volume[cc.find(t[0])] += tet(t[0], t[1], t[2]);
    for (const auto& q : shell.quads)
        volume[cc.find(q[0])] += tet(q[0], q[1], q[2]) + tet(q[0], q[2], q[3]);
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
    for (const auto& t : mesh.triangles) { add(t[0], t[1]); add(t[1], t[2]); add(t[2], t[0]); }
    for (const auto& q : mesh.quads) { add(q[0], q[1]); add(q[1], q[2]); add(q[2], q[3]); add(q[3], q[0]); }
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
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>
        sampler(acc, grid.transform());
    for (int c = 0; c < 8; ++c) {
        const openvdb::Vec3d p((c & 1) ? hi.x() : lo.x(), (c & 2) ? hi.y() : lo.y(),
                               (c & 4) ? hi.z() : lo.z());
        if (!(sampler.wsSample(p) > 0.f))
            throw InputError("mesh → level set (" + method +
                             ") gave an inverted or leaking result; the mesh is not a usable solid");
    }
    bool inside = false;  // any negative value, tile or voxel
    for (auto it = grid.cbeginValueAll(); it && !inside; ++it) inside = *it < 0.f;
    if (!inside) throw InputError("mesh encloses no volume at this voxel size");
}

} // namespace

openvdb::FloatGrid::Ptr mesh_to_level_set(const Mesh& mesh, double voxel_size,
                                          double half_width_voxels, double closing_radius,
                                          MeshConversion* report)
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
        check_memory(estimate_band_bytes(mesh.surface_area(), voxel_size, 2.0 * hw),
                     "converting the mesh");
        if (rep.closed) {
            rep.method = "meshToLevelSet";
            grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(*xform, mesh.points,
                                                                      mesh.triangles, mesh.quads, hw);
        } else {
            // Open mesh: cap each hole with a fan from its centroid, then the
            // direct conversion. Exact away from the holes.
            rep.method = "capped";
            const Mesh capped = cap_holes(mesh, nullptr);
            grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(*xform, capped.points,
                                                                      capped.triangles, capped.quads, hw);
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
            os << "mesh has a hole " << rep.widest_hole << " wide, more than half its size ("
               << longest << "): too wide to close; cap it in the modelling package";
            throw InputError(os.str());
        }
        rep.method = "closing";
        rep.closing_radius = r;
        const float rv = float(r / voxel_size);
        check_memory(estimate_band_bytes(mesh.surface_area(), voxel_size, 2.0 * (rv + hw + 2.0)),
                     "closing the open mesh");
        // 1. Unsigned distance, wide enough to hold the shell at distance r.
        auto udf = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(
            *xform, mesh.points, mesh.triangles, mesh.quads, rv + hw + 2.f);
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

openvdb::FloatGrid::Ptr rebuild(const openvdb::FloatGrid& surface, double exterior_voxels,
                                double interior_voxels, double isovalue, double voxel_size)
{
    openvdb::math::Transform::Ptr xform;
    if (voxel_size > 0.0) {
        check_voxel_size(voxel_size, "voxel_size");
        xform = linear_transform(voxel_size);
    }
    auto out = openvdb::tools::levelSetRebuild(surface, float(isovalue), float(exterior_voxels),
                                               float(interior_voxels), xform.get());
    out->setName(surface.getName());
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    for (auto it = surface.beginMeta(); it != surface.endMeta(); ++it)
        if (it->second) out->insertMeta(it->first, *it->second);
    return out;
}

openvdb::FloatGrid::Ptr fog_from_level_set(const openvdb::FloatGrid& surface, double falloff)
{
    const double vs = surface.voxelSize().x();
    if (!(falloff > 0.0) || !std::isfinite(falloff))
        throw InputError("density falloff must be > 0 (world units)");
    // sdfToFogVolume ramps over min(cutoff, interior band): make the band
    // at least as deep as the falloff.
    const int in_voxels = int(std::max(1.0, std::ceil(falloff / vs) + 1.0));
    const int have = int(std::floor(surface.background() / vs + 1e-3));
    openvdb::FloatGrid::Ptr fog;
    if (have >= 1 && have <= 64 && in_voxels > have) {
        // Widen the interior band by fast sweeping (cheaper than a rebuild).
        fog = openvdb::tools::dilateSdf(surface, in_voxels - have, openvdb::tools::NN_FACE_EDGE_VERTEX, 1,
                                        openvdb::tools::FastSweepingDomain::SWEEP_LESS_THAN_ISOVALUE);
    } else {
        fog = openvdb::tools::levelSetRebuild(surface, 0.f, 1.f, float(in_voxels));
    }
    openvdb::tools::sdfToFogVolume(*fog, float(falloff));
    // OpenVDB 10's sdfToFogVolume scales by 1/falloff without clamping, and
    // leaves the interior's inactive leaf voxels at background/falloff:
    // clamp to [0, 1] and make every inside voxel an active 1.
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(fog->tree());
    leaves.foreach([](openvdb::FloatTree::LeafNodeType& leaf, size_t) {
        for (auto it = leaf.beginValueAll(); it; ++it) {
            const float v = *it;
            if (v >= 1.f || (!it.isValueOn() && v > 0.f)) {
                it.setValue(1.f);
                it.setValueOn(true);
            } else if (v < 0.f) {
                it.setValue(0.f);
            }
        }
    });
    fog->setName("density");
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    return fog;
}

std::uint64_t content_hash(const openvdb::FloatGrid& grid)
{
    // FNV-1a over the header words; each leaf hashed on its own (origin,
    // value mask, 512 values, a 64-bit multiply-rotate mix per word), in
    // parallel, and the leaf hashes folded in leaf order, so the result
    // does not depend on the thread count.
    std::uint64_t h = 1469598103934665603ull;
    auto mix = [&h](std::uint64_t v) {
        for (int i = 0; i < 8; ++i) { h ^= (v >> (8 * i)) & 0xffu; h *= 1099511628211ull; }
    };
    auto mixf = [&mix](float f) { std::uint32_t u; std::memcpy(&u, &f, 4); mix(u); };
    const openvdb::math::Mat4d m = grid.transform().baseMap()->getAffineMap()->getMat4();
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            double d = m(i, j);
            std::uint64_t u;
            std::memcpy(&u, &d, 8);
            mix(u);
        }
    mixf(grid.background());
    mix(std::uint64_t(grid.getGridClass()));
    // Tiles (every level above the leaves), active or not: a level set's
    // interior tiles carry its sign.
    auto tile = grid.cbeginValueAll();
    tile.setMaxDepth(openvdb::FloatTree::ValueAllCIter::LEAF_DEPTH - 1);
    for (; tile; ++tile) {
        const openvdb::Coord c = tile.getCoord();
        mix((std::uint64_t(std::uint32_t(c.x())) << 32) | std::uint32_t(c.y()));
        mix((std::uint64_t(std::uint32_t(c.z())) << 16) | (std::uint64_t(tile.getDepth()) << 1) |
            std::uint64_t(tile.isValueOn()));
        mixf(*tile);
    }
    using Leaf = openvdb::FloatTree::LeafNodeType;
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(grid.tree());
    std::vector<std::uint64_t> lh(leaves.leafCount());
    leaves.foreach([&lh](const Leaf& leaf, size_t i) {
        std::uint64_t x = 0x9e3779b97f4a7c15ull;
        auto step = [&x](std::uint64_t w) {
            x ^= w * 0xbf58476d1ce4e5b9ull;
            x = ((x << 27) | (x >> 37)) * 0x94d049bb133111ebull;
        };
        const openvdb::Coord o = leaf.origin();
        step((std::uint64_t(std::uint32_t(o.x())) << 32) | std::uint32_t(o.y()));
        step(std::uint32_t(o.z()));
        const auto& mask = leaf.getValueMask();
        for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w) step(mask.template getWord<openvdb::Index64>(w));
        const float* v = leaf.buffer().data();
        for (int k = 0; k < 512; k += 2) {
            std::uint64_t w;
            std::memcpy(&w, v + k, 8);
            step(w);
        }
        lh[i] = x ^ (x >> 31);
    });
    for (std::uint64_t x : lh) mix(x);
    return h;
}

} // namespace cumulo::model
