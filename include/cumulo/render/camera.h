/// @file camera.h
/// @brief A pinhole camera. World is right-handed, Y up; camera space looks
///        down −Z with +X right and +Y up (Maya's and OpenGL's convention).
///
/// Field of view is horizontal. From Maya's focal length f (mm) and
/// horizontal film aperture a (inches, Maya's unit; 1.417 in = 36 mm):
/// hfov = 2·atan(a·25.4 / (2 f)).
#pragma once
#include "cumulo/math.h"

namespace cumulo::render {

/// The camera as the kernels use it: an orthonormal frame and the film.
struct Camera {
    Vec3 position;
    Vec3 right, up, forward;  ///< world directions of camera +X, +Y, −Z
    float tan_half_h = 0.5f;  ///< tan(hfov / 2)
    float tan_half_v = 0.5f;  ///< tan(vfov / 2) = tan_half_h · height / width
    int width = 640, height = 360;
    float near = 1e-3f, far = 1e30f;  ///< clip distances along forward

    /// Direction (unit) through film position (px, py) in pixels, (0, 0)
    /// the top-left corner of the image.
    CUMULO_HOSTDEV Vec3 direction(float px, float py) const
    {
        const float sx = (2.f * px / float(width) - 1.f) * tan_half_h;
        const float sy = (1.f - 2.f * py / float(height)) * tan_half_v;
        return normalize(forward + right * sx + up * sy);
    }
};

/// What a user gives (settings files, Python).
struct CameraDesc {
    double position[3] = {0, 0, 10};
    double aim[3] = {0, 0, 0};
    double up[3] = {0, 1, 0};
    double fov = 45.0;        ///< horizontal, degrees; used when focal <= 0
    double focal = 0.0;       ///< Maya focal length, mm; > 0 overrides fov
    double aperture = 1.417;  ///< Maya horizontal film aperture, inches
    int width = 640, height = 360;
    double near = 1e-3, far = 1e30;  ///< clip distances along the view axis
};

/// @throw InputError for a degenerate frame (aim == position, up parallel
///        to the view), fov outside (0, 180), resolution < 1.
Camera make_camera(const CameraDesc& desc);

/// hfov in degrees from Maya's focal length (mm) and aperture (inches).
double hfov_from_focal(double focal_mm, double aperture_inches);

} // namespace cumulo::render
