/// @file camera.cpp
#include "cumulo/render/camera.h"
#include "cumulo/error.h"

#include <cmath>
#include <sstream>

namespace cumulo::render {

double hfov_from_focal(double focal_mm, double aperture_inches)
{
    if (!(focal_mm > 0.0) || !(aperture_inches > 0.0))
        throw InputError("camera: focal length and aperture must be > 0");
    return 2.0 * std::atan(aperture_inches * 25.4 / (2.0 * focal_mm)) * 180.0 / M_PI;
}

Camera make_camera(const CameraDesc& d)
{
    auto finite3 = [](const double* v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); };
    if (!finite3(d.position) || !finite3(d.aim) || !finite3(d.up))
        throw InputError("camera: position, aim and up must be finite");
    if (d.width < 1 || d.height < 1 || d.width > 32768 || d.height > 32768) {
        std::ostringstream os;
        os << "camera: resolution " << d.width << "x" << d.height << " must be 1..32768 on each side";
        throw InputError(os.str());
    }
    const double hfov = d.focal > 0.0 ? hfov_from_focal(d.focal, d.aperture) : d.fov;
    if (!(hfov > 0.0 && hfov < 179.0)) throw InputError("camera: field of view must be in (0, 179) degrees");
    if (!(d.near >= 0.0) || !(d.far > d.near)) throw InputError("camera: need 0 <= near < far");
    Camera c;
    c.position = {float(d.position[0]), float(d.position[1]), float(d.position[2])};
    const Vec3 aim{float(d.aim[0]), float(d.aim[1]), float(d.aim[2])};
    const Vec3 f = aim - c.position;
    if (length(f) < 1e-9f) throw InputError("camera: aim equals position");
    c.forward = normalize(f);
    const Vec3 up{float(d.up[0]), float(d.up[1]), float(d.up[2])};
    const Vec3 r = cross(c.forward, up);
    if (length(r) < 1e-6f * length(up)) throw InputError("camera: up is parallel to the view direction");
    c.right = normalize(r);
    c.up = cross(c.right, c.forward);
    c.tan_half_h = float(std::tan(0.5 * hfov * M_PI / 180.0));
    c.tan_half_v = c.tan_half_h * float(d.height) / float(d.width);
    c.width = d.width;
    c.height = d.height;
    c.near = float(d.near);
    c.far = float(std::min(d.far, 1e30));
    return c;
}

} // namespace cumulo::render
