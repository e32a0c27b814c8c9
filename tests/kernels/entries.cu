// CUDA entry points over the renderer's kernels, compiled to PTX by
// `make check-kernels` (scripts/check-kernels.sh) with clang's CUDA mode and
// no CUDA toolkit: the proof that everything a march and a DSM sweep run
// is device code (no OpenVDB, no STL container, no libm). Each entry is a
// driver as the CPU's TBB loops are: one thread per pixel, per frustum
// column, per box voxel, calling the same functions.
#include "cumulo/hostdev.h"
#include "cumulo/render/kernels/dsm_sweep.h"
#include "cumulo/render/kernels/photon_walk.h"
#include "cumulo/render/kernels/shade.h"

using namespace cumulo;
using namespace cumulo::render;

namespace {

// blockIdx.x · blockDim.x + threadIdx.x, without the CUDA headers.
__device__ inline int thread_index()
{
    return int(__nvvm_read_ptx_sreg_ctaid_x() * __nvvm_read_ptx_sreg_ntid_x() + __nvvm_read_ptx_sreg_tid_x());
}

} // namespace

/// One thread per pixel: the flat image, pixel_channels() floats a pixel.
extern "C" __global__ void cumulo_shade_frame(const FrameView* frame, float* image)
{
    const FrameView& F = *frame;
    const int p = thread_index();
    if (p >= F.camera.width * F.camera.height) return;
    PixelResult px;
    const int x = p % F.camera.width, y = p / F.camera.width;
    shade_pixel(F, x, y, px, image + static_cast<long long>(p) * pixel_channels(layer_count(F)));
}

/// One thread per pixel with deep output: each pixel's samples in its own
/// slice of @a deep (capacity samples), their number in @a counts (above
/// capacity: the host re-runs those pixels with more room, as the CPU
/// driver does).
extern "C" __global__ void cumulo_shade_frame_deep(const FrameView* frame, float* image, float* deep, int capacity,
                                                   int* counts, OpenSample* states)
{
    const FrameView& F = *frame;
    const int p = thread_index();
    if (p >= F.camera.width * F.camera.height) return;
    PixelResult px;
    DeepSink sink;
    sink.data = deep + static_cast<long long>(p) * capacity * deep_stride(F.deep, F.nlights);
    sink.capacity = capacity;
    const int x = p % F.camera.width, y = p / F.camera.width;
    shade_pixel(F, x, y, px, image + static_cast<long long>(p) * pixel_channels(layer_count(F)), &sink);
    counts[p] = sink.count;
    states[p] = sink.state;  // the last open sample, for inspection
}

/// One thread per frustum column (i, j): its optical depths τ(k), nz
/// floats, and where they change (light/dsm.cpp's sweep, column by column;
/// optically thick segments split by the light's dsm_k).
extern "C" __global__ void cumulo_sweep_frustum(light::FrustumMap F, BrickView density, Affine world_to_index,
                                                float step, float dsm_k, float* tau, float* scratch,
                                                light::ColumnSpan* spans)
{
    const int c = thread_index();
    if (c >= F.nx * F.ny) return;
    const long long off = static_cast<long long>(c) * F.nz;
    spans[c] =
        light::sweep_column(F, density, world_to_index, step, c % F.nx, c / F.nx, tau + off, scratch + off, dsm_k);
}

/// One thread per box-grid voxel: the optical depth from its world
/// position toward the light (a box DSM's march), capped, optically thick
/// steps split by the light's dsm_k.
extern "C" __global__ void cumulo_box_depths(BrickView density, Affine world_to_index, const double* box, const Vec3* X,
                                             Vec3 toward_light, float tmax, float step, float cap, float dsm_k,
                                             float* tau, int n)
{
    const int v = thread_index();
    if (v >= n) return;
    tau[v] =
        light::optical_depth_toward(density, world_to_index, box, box + 3, X[v], toward_light, tmax, step, cap, dsm_k);
}

/// One thread per photon of a distant light (multiple_scattering.cpp's
/// photon loop): from its start (index point, world direction: six floats)
/// a random walk whose scattered track lengths are added to @a tally
/// (fixed point, 64-bit atomics: 3 channels then kMsBins direction bins
/// per cell, as the CPU's), the photon's first-collision weight @a weight.
extern "C" __global__ void cumulo_walk_photons(BrickView density, Affine world_to_index, PhotonGrid grid,
                                               WalkParams params, const float* starts, int n, unsigned long long seed,
                                               float weight, double fixed_point, int nbins, long long* tally)
{
    const int i = thread_index();
    if (i >= n) return;
    Pcg32 rng(seed, static_cast<unsigned long long>(i));
    const float* s = starts + 6ll * i;
    auto first = [&](Vec3) { return weight; };
    auto add = [&](long long cell, const int*, const float v[3], int bin) {
        long long sum = 0;
        for (int c = 0; c < 3; ++c) {
            const long long q = static_cast<long long>(double(v[c]) * fixed_point + 0.5);
            sum += q;
            __atomic_fetch_add(&tally[cell * (3 + nbins) + c], q, __ATOMIC_RELAXED);
        }
        __atomic_fetch_add(&tally[cell * (3 + nbins) + 3 + bin], sum, __ATOMIC_RELAXED);
    };
    walk_photon(density, world_to_index, grid, params, Vec3{s[0], s[1], s[2]}, Vec3{s[3], s[4], s[5]}, rng, first,
                add);
}
