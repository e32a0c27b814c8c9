/// @file frustum.cpp
/// @brief Fitting light frusta around a cloud; the OpenVDB frustum transform.
#include "cumulo/light/frustum.h"
#include "cumulo/error.h"

#include <openvdb/math/Maps.h>

#include <algorithm>
#include <cmath>

namespace cumulo::light {

openvdb::math::Transform::Ptr to_openvdb(const FrustumMap& m)
{
    // Row-vector convention: rows are the images of the unit axes.
    openvdb::math::Mat4d a = openvdb::math::Mat4d::identity();
    const Vec3 axes[3] = {m.ax, m.ay, m.az};
    for (int r = 0; r < 3; ++r) {
        a(r, 0) = double(axes[r].x) * m.width;
        a(r, 1) = double(axes[r].y) * m.width;
        a(r, 2) = double(axes[r].z) * m.width;
    }
    a(3, 0) = m.origin.x;
    a(3, 1) = m.origin.y;
    a(3, 2) = m.origin.z;
    const double taper = 1.0 / (double(m.gamma) * m.depth + 1.0);
    openvdb::BBoxd box(openvdb::Vec3d(0.0), openvdb::Vec3d(m.nx - 1, m.ny - 1, m.nz - 1));
    auto second = openvdb::math::MapBase::Ptr(new openvdb::math::AffineMap(a));
    auto map = openvdb::math::MapBase::Ptr(new openvdb::math::NonlinearFrustumMap(box, taper, m.depth, second));
    return openvdb::math::Transform::Ptr(new openvdb::math::Transform(map));
}

namespace {
Vec3 v3(const double d[3]) { return {float(d[0]), float(d[1]), float(d[2])}; }

void basis(Vec3 forward, Vec3& ax, Vec3& ay)
{
    // Any up that is not parallel to the light.
    const Vec3 up = std::fabs(forward.y) < 0.99f ? Vec3{0, 1, 0} : Vec3{1, 0, 0};
    ax = cumulo::normalize(cumulo::cross(forward, up));
    ay = cumulo::cross(ax, forward);
}
} // namespace

FrustumMap fit_frustum(bool distant, const double position[3], const double direction[3], const double lo[3],
                       const double hi[3], int nx, int ny, int nz, double max_half_angle_deg)
{
    if (nx < 2 || ny < 2 || nz < 2 || nx > 8192 || ny > 8192 || nz > 8192)
        throw InputError("frustum resolution must be 2..8192 on each axis");
    for (int a = 0; a < 3; ++a)
        if (!(hi[a] >= lo[a])) throw InputError("frustum: empty bounds");
    Vec3 corners[8];
    for (int c = 0; c < 8; ++c)
        corners[c] = {float((c & 1) ? hi[0] : lo[0]), float((c & 2) ? hi[1] : lo[1]), float((c & 4) ? hi[2] : lo[2])};
    const Vec3 centre = {float(0.5 * (lo[0] + hi[0])), float(0.5 * (lo[1] + hi[1])), float(0.5 * (lo[2] + hi[2]))};
    FrustumMap m;
    m.nx = nx;
    m.ny = ny;
    m.nz = nz;
    const float aspect = float(ny - 1) / float(nx - 1);  // near-plane height / width
    if (distant) {
        Vec3 d = cumulo::normalize(v3(direction));
        if (cumulo::length(d) == 0.f) throw InputError("distant light: direction is zero");
        m.az = d;
        basis(d, m.ax, m.ay);
        float x0 = 1e30f, x1 = -1e30f, y0 = 1e30f, y1 = -1e30f, z0 = 1e30f, z1 = -1e30f;
        for (const Vec3& c : corners) {
            const Vec3 r = c - centre;
            x0 = std::min(x0, dot(r, m.ax));
            x1 = std::max(x1, dot(r, m.ax));
            y0 = std::min(y0, dot(r, m.ay));
            y1 = std::max(y1, dot(r, m.ay));
            z0 = std::min(z0, dot(r, m.az));
            z1 = std::max(z1, dot(r, m.az));
        }
        // One DSM voxel of margin on each side so trilinear lookups at the
        // box's edge stay inside the grid.
        const float ext = std::max(x1 - x0, (y1 - y0) / aspect);
        m.width = ext * float(nx - 1) / float(nx - 3 > 0 ? nx - 3 : 1);
        const float zext = std::max(1e-6f, z1 - z0);
        const float zpad = zext / float(std::max(1, nz - 3));
        m.gamma = 0.f;
        m.depth = (zext + 2.f * zpad) / m.width;
        m.origin = centre + m.ax * (0.5f * (x0 + x1)) + m.ay * (0.5f * (y0 + y1)) + m.az * (z0 - zpad);
        return m;
    }
    const Vec3 P = v3(position);
    Vec3 d = cumulo::normalize(v3(direction));
    if (cumulo::length(d) == 0.f) d = cumulo::normalize(centre - P);
    bool inside = true;
    for (int a = 0; a < 3; ++a) inside = inside && position[a] > lo[a] && position[a] < hi[a];
    if (inside) throw InputError("a frustum light cannot sit inside the cloud's bounds; use shadow=\"box\"");
    m.az = d;
    basis(d, m.ax, m.ay);
    float tx = 0.f, ty = 0.f, n = 1e30f, f = 0.f;
    for (const Vec3& c : corners) {
        const Vec3 r = c - P;
        const float z = dot(r, m.az);
        if (z <= 0.f)
            throw InputError("the cloud's bounds are behind or around the light; a frustum cannot hold them "
                             "(aim the light at the cloud or use shadow=\"box\")");
        tx = std::max(tx, std::fabs(dot(r, m.ax)) / z);
        ty = std::max(ty, std::fabs(dot(r, m.ay)) / z);
        n = std::min(n, z);
        f = std::max(f, z);
    }
    float t = std::max(tx, ty / aspect) * 1.02f;
    if (max_half_angle_deg > 0.0) t = std::min(t, float(std::tan(max_half_angle_deg * M_PI / 180.0)));
    const float zpad = (f - n) / float(std::max(1, nz - 3));
    n = std::max(n - zpad, 1e-3f * f);
    f = f + zpad;
    m.width = 2.f * n * t;
    m.gamma = m.width / n;  // apex (the light) 1/γ near-widths before the near plane
    m.depth = (f - n) / m.width;
    m.origin = P + m.az * n;
    return m;
}

} // namespace cumulo::light
