/// @file math.h
/// @brief Small math shared by the kernels on CPU and GPU (CUMULO_HOSTDEV):
///        Vec3, lerp, the float functions a kernel may call, and the one
///        ray/box clip. No OpenVDB, no STL containers, no libm call on the
///        device (see check-kernels in the Makefile).
#pragma once
#include "cumulo/hostdev.h"

namespace cumulo {

// The float functions of <cmath> as compiler builtins: on the host they are
// what std::sqrt, std::fabs, std::ceil, std::floor compile to (libstdc++'s
// float overloads are these builtins: the same instructions, bit for bit);
// on NVPTX they lower to single instructions (sqrt.rn, abs, cvt.rpi, cvt.rmi)
// with no libdevice. log and pow have no such instruction: fastmath.h.
CUMULO_HOSTDEV inline float sqrt_f(float x) { return __builtin_sqrtf(x); }
CUMULO_HOSTDEV inline float abs_f(float x) { return __builtin_fabsf(x); }
CUMULO_HOSTDEV inline float ceil_f(float x) { return __builtin_ceilf(x); }
CUMULO_HOSTDEV inline float floor_f(float x) { return __builtin_floorf(x); }
CUMULO_HOSTDEV inline double abs_d(double x) { return __builtin_fabs(x); }

template <typename T>
CUMULO_HOSTDEV inline T min_of(T a, T b)
{
    return b < a ? b : a;
}
template <typename T>
CUMULO_HOSTDEV inline T max_of(T a, T b)
{
    return a < b ? b : a;
}

/// a + t·(b − a): the value at t between a (t = 0) and b (t = 1), in
/// std::lerp's argument order (C++20), everywhere in the tree.
CUMULO_HOSTDEV inline float lerp(float a, float b, float t) { return a + t * (b - a); }

struct Vec3 {
    float x = 0, y = 0, z = 0;
};
CUMULO_HOSTDEV inline Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
CUMULO_HOSTDEV inline Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
CUMULO_HOSTDEV inline Vec3 operator*(Vec3 a, float s) { return {a.x * s, a.y * s, a.z * s}; }
CUMULO_HOSTDEV inline float dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
CUMULO_HOSTDEV inline Vec3 cross(Vec3 a, Vec3 b)
{
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
CUMULO_HOSTDEV inline float length(Vec3 a) { return sqrt_f(dot(a, a)); }
CUMULO_HOSTDEV inline Vec3 normalize(Vec3 a)
{
    const float l = length(a);
    return l > 0.f ? a * (1.f / l) : a;
}

/// The ray/box clip (Kay & Kajiya's slabs), the only one in the tree: the
/// camera ray against the density's index box, a DSM's march toward the
/// light against the cloud's world box, a frustum column against the brick
/// map's cells. Narrows [t0, t1] to the part of o + t·d inside [lo, hi] and
/// returns whether any is left (t1 > t0). An axis along which |d| < 1e-20
/// is parallel: inside its slab (lo ≤ o ≤ hi) it does not narrow, outside
/// the ray misses. T is float, or double where the box is in double.
template <typename T>
CUMULO_HOSTDEV inline bool clip_box(const T o[3], const T d[3], const T lo[3], const T hi[3], T& t0, T& t1)
{
    for (int a = 0; a < 3; ++a) {
        if ((d[a] < T(0) ? -d[a] : d[a]) < T(1e-20)) {
            if (o[a] < lo[a] || o[a] > hi[a]) return false;
            continue;
        }
        T ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
        if (ta > tb) {
            const T s = ta;
            ta = tb;
            tb = s;
        }
        t0 = ta > t0 ? ta : t0;
        t1 = tb < t1 ? tb : t1;
    }
    return t1 > t0;
}

} // namespace cumulo
