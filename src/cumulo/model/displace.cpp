/// @file displace.cpp
/// @brief Cumulo displacement of a level set, one layer at a time.
#include "cumulo/model/displace.h"
#include "cumulo/error.h"
#include "cumulo/model/level_set.h"
#include "cumulo/noise/lanes.h"
#include "stencil.h"

#include <openvdb/tree/LeafManager.h>

#include <tbb/parallel_reduce.h>

#include <cmath>
#include <limits>
#include <sstream>

namespace cumulo::model {

void validate(const NoiseLayer& L, const std::string& where)
{
    auto bad = [&](const char* field, double v, const char* rule) {
        std::ostringstream os;
        os << where << ": " << field << " = " << v << " " << rule;
        throw InputError(os.str());
    };
    const auto& F = L.fractal;
    const double all[] = {F.octaves,      F.fjump,     F.roughness, F.frequency, F.translate[0], F.translate[1],
                          F.translate[2], L.amplitude, L.gamma,     L.billow,    L.scale,        L.offset};
    for (double v : all)
        if (!std::isfinite(v)) bad("a value", v, "is not a finite number");
    if (F.octaves < 0.f || F.octaves > noise::FractalNoise::kMaxOctaves)
        bad("octaves", F.octaves, "must be in [0, 16]");
    if (F.fjump <= 0.f) bad("fjump", F.fjump, "must be > 0");
    if (F.roughness < 0.f) bad("roughness", F.roughness, "must be >= 0");
    if (F.frequency <= 0.f) bad("frequency", F.frequency, "must be > 0");
    if (L.amplitude < 0.f) bad("amplitude", L.amplitude, "must be >= 0");
    if (L.gamma <= 0.f) bad("gamma", L.gamma, "must be > 0");
    if (L.billow < 0.f) bad("billow", L.billow, "must be >= 0");
    if (L.scale <= 0.f) bad("scale", L.scale, "must be > 0");
}

noise::FractalNoise make_noise(const NoiseLayer& layer)
{
    noise::FractalNoise n;
    n.perlin = noise::PerlinNoise::make(layer.seed);
    n.params = layer.fractal;
    return n;
}

LayerDisplacement::LayerDisplacement(const NoiseLayer& l, const NoiseLayer* prev)
    : noise(make_noise(l)), layer(l), has_previous(prev != nullptr)
{
    if (prev) {
        previous = *prev;
        previous_noise = make_noise(*prev);
    }
}

float LayerDisplacement::operator()(const float x[3]) const
{
    const float f = std::fabs(noise.eval(x));
    float n = layer.amplitude * std::pow(f, layer.gamma);
    if (has_previous && layer.billow > 0.f) {
        // Eq. 4.2: the previous layer's noise, relative to Q = scale, shapes
        // this one — small in its creases, full on its puffs.
        const float fp = std::fabs(previous_noise.eval(x));
        const float np = previous.amplitude * std::pow(fp, previous.gamma);
        const float m = std::min(1.f, np / layer.scale);
        n *= std::pow(m, layer.billow);
    }
    return layer.offset + n;
}

void LayerDisplacement::lanes(const float* x, const float* y, const float* z, float* out) const
{
    // operator()'s operations lane by lane; the noise eight at a time.
    constexpr int W = noise::kLanes;
    alignas(32) float f[W], fp[W];
    noise::fractal_lanes(noise, x, y, z, f);
    const bool billow = has_previous && layer.billow > 0.f;
    if (billow) noise::fractal_lanes(previous_noise, x, y, z, fp);
    for (int l = 0; l < W; ++l) {
        float n = layer.amplitude * std::pow(std::fabs(f[l]), layer.gamma);
        if (billow) {
            const float np = previous.amplitude * std::pow(std::fabs(fp[l]), previous.gamma);
            const float m = std::min(1.f, np / layer.scale);
            n *= std::pow(m, layer.billow);
        }
        out[l] = layer.offset + n;
    }
}

float LayerDisplacement::max_push() const
{
    // |f| <= 1 (FractalNoise clamps), so n <= amplitude, and eq. 4.2's
    // modulation m <= min(1, previous amplitude / Q).
    float m = 1.f;
    if (has_previous && layer.billow > 0.f) m = std::pow(std::min(1.f, previous.amplitude / layer.scale), layer.billow);
    return layer.offset + layer.amplitude * m;
}

Band layer_band(const LayerDisplacement& D, double voxel_size, double half_width)
{
    // Eq. 4.1: room outside for the largest outward push, and inside for a
    // negative offset (D >= offset everywhere).
    Band b;
    b.exterior = int(std::ceil(std::max(0.f, D.max_push()) / voxel_size + half_width)) + 1;
    b.interior = int(std::ceil(std::max(0.f, -D.layer.offset) / voxel_size + half_width)) + 1;
    return b;
}

namespace {

/// Width in voxels of a level set's band inside the surface (from its most
/// negative active value).
int interior_band(const openvdb::FloatGrid& g)
{
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(g.tree());
    const float lo = tbb::parallel_reduce(
        leaves.leafRange(), 0.f,
        [](const openvdb::tree::LeafManager<const openvdb::FloatTree>::LeafRange& r, float m) {
            for (auto leaf = r.begin(); leaf; ++leaf)
                for (auto it = leaf->cbeginValueOn(); it; ++it) m = std::min(m, *it);
            return m;
        },
        [](float a, float b) { return std::min(a, b); });
    return int(std::floor(-lo / g.voxelSize().x() + 1e-3)) + 1;
}

/// The largest D at the closest surface points of the voxels next to the
/// surface (|φ| < one voxel).
float sampled_max_push(const openvdb::FloatGrid& g, const LayerDisplacement& D)
{
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(g.tree());
    const float vs = float(g.voxelSize().x()), inv_vs = 1.f / vs;
    const openvdb::math::Transform& xf = g.transform();
    return tbb::parallel_reduce(
        leaves.leafRange(), -std::numeric_limits<float>::max(),
        [&](const openvdb::tree::LeafManager<const openvdb::FloatTree>::LeafRange& r, float m) {
            auto acc = g.getConstAccessor();
            for (auto leaf = r.begin(); leaf; ++leaf) {
                const float* data = leaf->buffer().data();
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    const float phi = *it;
                    if (std::fabs(phi) >= vs) continue;
                    float nb[6];
                    face_neighbours(data, it.pos(), it.getCoord(), acc, nb);
                    const openvdb::Vec3f c = closest_point(xf.indexToWorld(it.getCoord()), phi, nb, inv_vs);
                    const float cpt[3] = {c.x(), c.y(), c.z()};
                    m = std::max(m, D(cpt));
                }
            }
            return m;
        },
        [](float a, float b) { return std::max(a, b); });
}

} // namespace

openvdb::FloatGrid::Ptr displace(const openvdb::FloatGrid& surface, const NoiseLayer& layer, const NoiseLayer* previous,
                                 double half_width, const NoiseLayer* next)
{
    validate(layer, "noise layer");
    if (next) validate(*next, "next noise layer");
    const double vs = surface.voxelSize().x();
    const LayerDisplacement D(layer, previous);
    const Band need = layer_band(D, vs, half_width);
    // The input is a narrow-band level set (a rebuild), or the previous
    // layer's output already as wide as this layer needs (displace with
    // `next`): widen it only when it is not.
    int have = int(std::floor(surface.background() / vs + 1e-3));
    openvdb::FloatGrid::Ptr narrowed, wide;
    const openvdb::FloatGrid* src = &surface;
    if (have < 1) {  // not a narrow band: make it one
        narrowed = rebuild(surface, half_width, half_width);
        src = narrowed.get();
        have = int(half_width);
    }
    const int have_in = std::min(have, interior_band(*src));
    if (have < need.exterior || have_in < need.interior) {
        // Widen the band to what the layer needs, by fast sweeping
        // (redistance: an Eikonal solve from the surface). The exterior only
        // as far as D reaches on this surface: its largest value at the
        // surface voxels (one voxel of margin; D is smooth at its maximum),
        // often well under the bound.
        const float reach = std::min(D.max_push(), sampled_max_push(*src, D) + float(vs));
        const int wex = std::max(int(std::ceil(std::max(0.f, reach) / vs + half_width)) + 1, have);
        const int win = std::max(need.interior, have_in);
        // Wide bands (a layer's full amplitude) on the coarse grid: an eighth
        // of the sweep, the far field of the (smooth) input interpolated.
        wide = wex > 16 ? widen_band(*src, wex, win) : redistance(*src, wex, win);
        src = wide.get();
    }
    openvdb::FloatGrid::Ptr out = src->deepCopy();
    const openvdb::math::Transform& xf = src->transform();
    const float inv_vs = float(1.0 / vs);

    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(out->tree());
    const bool affine = xf.isLinear();
    leaves.foreach([&](openvdb::FloatTree::LeafNodeType& leaf, size_t) {
        using Leaf = openvdb::FloatTree::LeafNodeType;
        auto acc = src->getConstAccessor();
        const Leaf* in = src->tree().probeConstLeaf(leaf.origin());  // out is src's copy
        const float* data = in->buffer().data();
        // World position of a voxel: affine in its index (one matrix per leaf).
        const openvdb::Vec3d w0 = xf.indexToWorld(leaf.origin());
        const openvdb::Vec3d dx_ = xf.indexToWorld(leaf.origin().offsetBy(1, 0, 0)) - w0;
        const openvdb::Vec3d dy_ = xf.indexToWorld(leaf.origin().offsetBy(0, 1, 0)) - w0;
        const openvdb::Vec3d dz_ = xf.indexToWorld(leaf.origin().offsetBy(0, 0, 1)) - w0;
        // The closest points of the leaf's active voxels, then D at them
        // eight at a time (the padding lanes repeat the last point).
        constexpr int W = noise::kLanes;
        alignas(32) float cx[Leaf::SIZE + W], cy[Leaf::SIZE + W], cz[Leaf::SIZE + W], dv[Leaf::SIZE + W];
        openvdb::Index idx[Leaf::SIZE];
        int count = 0;
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const openvdb::Index n = it.pos();
            const openvdb::Coord l = Leaf::offsetToLocalCoord(n), ijk = it.getCoord();
            float nb[6];
            face_neighbours(data, n, ijk, acc, nb);
            const openvdb::Vec3d w = affine ? w0 + dx_ * l.x() + dy_ * l.y() + dz_ * l.z() : xf.indexToWorld(ijk);
            const openvdb::Vec3f c = closest_point(w, data[n], nb, inv_vs);
            cx[count] = c.x();
            cy[count] = c.y();
            cz[count] = c.z();
            idx[count++] = n;
        }
        if (count == 0) return;
        const int padded = noise::pad_lanes(count, {cx, cy, cz});
        for (int k = 0; k < padded; k += W) D.lanes(cx + k, cy + k, cz + k, dv + k);
        float* outv = leaf.buffer().data();
        for (int k = 0; k < count; ++k) outv[idx[k]] = data[idx[k]] - dv[k];
    });
    // φ − D is no distance any more, but its sign is right: re-distance its
    // zero crossing by fast sweeping (no mesh; the mesh-based
    // levelSetRebuild was ~60% of a layer) — on the band the next layer
    // needs when there is one, so that it need not widen it again.
    if (!next) return redistance(*out, half_width, half_width);
    const Band band = layer_band(LayerDisplacement(*next, &layer), vs, half_width);
    return redistance(*out, band.exterior, band.interior);
}

} // namespace cumulo::model
