/// @file evolve.cpp
/// @brief The characteristic map of an evolving cloud (evolve.h).
#include "cumulo/model/evolve.h"
#include "cumulo/error.h"
#include "cumulo/noise/lanes.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <cmath>

namespace cumulo::model {

Advection flow_at(const Evolution& e, double t)
{
    Advection a = e.flow;
    for (int i = 0; i < 3; ++i) {
        a.field_a.fractal.translate[i] += float(e.drift[i] * t);
        a.field_b.fractal.translate[i] += float(e.drift[i] * t);
    }
    return a;
}

CharacteristicMap::CharacteristicMap(openvdb::FloatGrid::ConstPtr density, openvdb::FloatGrid::ConstPtr surface,
                                     const Evolution& evolution, double reach)
    : density0_(std::move(density)), surface0_(std::move(surface)), evolution_(evolution)
{
    if (!density0_ || !surface0_) throw InputError("evolve: needs the rest density and surface");
    if (!std::isfinite(reach) || reach < 0.0) throw InputError("evolve: reach must be a finite number >= 0");
    if (density0_->activeVoxelCount() == 0) throw InputError("evolve: the rest density is empty");
    if (density0_->transform() != surface0_->transform())
        throw InputError("evolve: the density and the surface need the same transform");
    make_velocity(evolution_.flow);  // refuses a bad flow now, not at the first step
    map_ = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
    map_->setTransform(density0_->transform().copy());
    map_->tree().topologyUnion(density0_->tree());
    map_->tree().topologyUnion(surface0_->tree());
    const int voxels = int(std::ceil(reach / density0_->voxelSize().x()));
    if (voxels > 0)
        openvdb::tools::dilateActiveValues(map_->tree(), voxels, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                           openvdb::tools::IGNORE_TILES);
    map_->tree().voxelizeActiveTiles();
    // The identity map everywhere: D = 0.
    openvdb::tree::LeafManager<openvdb::Vec3STree> leaves(map_->tree());
    leaves.foreach([](openvdb::Vec3STree::LeafNodeType& leaf, size_t) {
        for (auto it = leaf.beginValueOn(); it; ++it) it.setValue(openvdb::Vec3s(0.f));
    });
}

void CharacteristicMap::step(double dt)
{
    if (!std::isfinite(dt) || dt < 0.0) throw InputError("evolve: the time step must be a finite number >= 0");
    if (dt == 0.0) return;
    const double vs = map_->voxelSize().x();
    // Substeps: a semi-Lagrangian step is stable for any length; its error
    // grows with how far it goes, so a substep travels at most two voxels.
    // Curl noise peaks near twice its strength; a linear wind at its norm
    // times the cloud's half extent.
    const openvdb::CoordBBox ib = map_->evalActiveVoxelBoundingBox();
    const double extent = (map_->transform().indexToWorld(ib).extents()).length();
    double lin = 0.0;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) lin = std::max(lin, std::abs(evolution_.flow.linear(i, j)));
    const double vmax = 2.0 * evolution_.flow.strength + lin * 0.5 * extent;
    const int n = std::max(1, std::min(256, int(std::ceil(vmax * dt / (2.0 * vs)))));
    const double h = dt / n;
    // RK2 where a substep goes far enough for the flow to turn along it;
    // under half a voxel (a frame of a subtly evolving cloud) Euler's
    // backtrace differs from it by |∇v|·|v|·h²/2, far below a voxel, for
    // half the flow evaluations.
    const bool rk2 = vmax * h > 0.5 * vs;
    for (int s = 0; s < n; ++s) {
        const CurlNoiseVelocity v = make_velocity(flow_at(evolution_, t_ + 0.5 * h));
        const float fh = float(h);
        openvdb::Vec3SGrid::Ptr next = map_->deepCopy();
        const openvdb::math::Transform& xf = map_->transform();
        openvdb::tree::LeafManager<openvdb::Vec3STree> leaves(next->tree());
        leaves.foreach([&](openvdb::Vec3STree::LeafNodeType& leaf, size_t) {
            const auto acc = map_->getConstAccessor();
            openvdb::tools::GridSampler<openvdb::Vec3SGrid::ConstAccessor, openvdb::tools::BoxSampler> old(acc, xf);
            // The active voxels' positions, the flow at them eight at a time
            // (velocity_lanes, bit-identical to eval).
            using Leaf = openvdb::Vec3STree::LeafNodeType;
            constexpr int W = noise::kLanes;
            alignas(32) float x[3][Leaf::SIZE + W], mid[3][Leaf::SIZE + W], v1[3][Leaf::SIZE + W];
            alignas(32) float v2[3][Leaf::SIZE + W];
            openvdb::Index idx[Leaf::SIZE];
            int count = 0;
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const openvdb::Vec3d X = xf.indexToWorld(it.getCoord());
                for (int a = 0; a < 3; ++a) x[a][count] = float(X[a]);
                idx[count++] = it.pos();
            }
            if (count == 0) return;
            const int padded = noise::pad_lanes(count, {x[0], x[1], x[2]});
            for (int k = 0; k < padded; k += W) {
                velocity_lanes(v, x[0] + k, x[1] + k, x[2] + k, v1[0] + k, v1[1] + k, v1[2] + k);
                if (!rk2) continue;
                for (int a = 0; a < 3; ++a)
                    for (int l = k; l < k + W; ++l) mid[a][l] = x[a][l] - 0.5f * fh * v1[a][l];
                velocity_lanes(v, mid[0] + k, mid[1] + k, mid[2] + k, v2[0] + k, v2[1] + k, v2[2] + k);
            }
            const auto& vb = rk2 ? v2 : v1;  // the backtrace's velocity: RK2's midpoint, or Euler's
            for (int k = 0; k < count; ++k) {
                const openvdb::Vec3d X = xf.indexToWorld(leaf.offsetToGlobalCoord(idx[k]));
                const openvdb::Vec3d y(x[0][k] - fh * vb[0][k], x[1][k] - fh * vb[1][k], x[2][k] - fh * vb[2][k]);
                // X_new(x) = X_old(y) = y + D_old(y)
                leaf.setValueOnly(idx[k], openvdb::Vec3s(y - X) + old.wsSample(y));
            }
        });
        map_ = next;
        t_ += h;
    }
}

openvdb::FloatGrid::Ptr CharacteristicMap::sample(const openvdb::FloatGrid& rest, bool density) const
{
    const float bg = rest.background();
    auto out = openvdb::FloatGrid::create(bg);
    out->setTransform(rest.transform().copy());
    out->tree().topologyUnion(map_->tree());
    const openvdb::math::Transform& xf = out->transform();
    const bool flat = evolution_.flat_base;
    const double base = evolution_.base_height;
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(out->tree());
    leaves.foreach([&](openvdb::FloatTree::LeafNodeType& leaf, size_t) {
        const auto macc = map_->getConstAccessor();
        const auto racc = rest.getConstAccessor();
        openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> r(racc, xf);
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const openvdb::Vec3d X = xf.indexToWorld(it.getCoord());
            const openvdb::Vec3d from = X + openvdb::Vec3d(macc.getValue(it.getCoord()));
            float value = r.wsSample(from);
            if (density) {
                if (flat && X.y() < base) value = 0.f;
                it.setValue(value);
                if (value <= 0.f) leaf.setValueOff(it.pos(), 0.f);
            } else {
                if (flat) value = std::max(value, float(base - X.y()));  // outside below the base
                value = std::max(-bg, std::min(bg, value));
                it.setValue(value);
                if (std::abs(value) >= bg) leaf.setValueOff(it.pos(), value);
            }
        }
    });
    if (density) {
        openvdb::tools::pruneInactive(out->tree());
    } else {
        openvdb::tools::pruneLevelSet(out->tree());
    }
    for (auto m = rest.beginMeta(); m != rest.endMeta(); ++m) out->insertMeta(m->first, *m->second);
    out->setName(rest.getName());
    out->setGridClass(rest.getGridClass());
    return out;
}

openvdb::FloatGrid::Ptr CharacteristicMap::density() const { return sample(*density0_, true); }
openvdb::FloatGrid::Ptr CharacteristicMap::surface() const { return sample(*surface0_, false); }

openvdb::Vec3SGrid::Ptr CharacteristicMap::velocity(const openvdb::FloatGrid& density, const std::string& name) const
{
    return velocity_grid(density, flow_at(evolution_, t_), name);
}

} // namespace cumulo::model
