/// @file multiple_scattering.cpp
/// @brief Full multiple scattering: the photon-traced source of one light
///        (the photons, the majorant grid, the cache); the walk itself is
///        kernels/photon_walk.h.
#include "cumulo/render/multiple_scattering.h"
#include "cumulo/error.h"
#include "cumulo/grid_hash.h"
#include "cumulo/io/atomic_file.h"
#include "cumulo/io/vdb_file.h"
#include "cumulo/memory.h"
#include "cumulo/render/kernels/photon_walk.h"
#include "cumulo/render/kernels/rng.h"
#include "cumulo/threads.h"

#include <openvdb/tools/Dense.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <cstring>

namespace fs = std::filesystem;

namespace cumulo::render {

namespace {

Vec3 v3(const double d[3]) { return {float(d[0]), float(d[1]), float(d[2])}; }

/// The coarse grid over the density: cells of @a cell voxels, from one cell
/// below the active voxels' index box (one voxel around them) to one above,
/// so the grid's edge cells are empty space.
void grid_geometry(const Volume& volume, int cell, int o[3], int n[3])
{
    const DensityView dv = density_view(volume);
    for (int a = 0; a < 3; ++a) {
        o[a] = int(std::floor(dv.lo[a])) - cell;
        n[a] = int(std::ceil((double(dv.hi[a]) - o[a]) / cell)) + 1;
    }
}

/// Per cell the largest density a trilinear lookup with its floor in the
/// cell reads: voxels o + cell·c ... o + cell·(c + 1) along each axis.
std::vector<float> majorants(const Volume& volume, const int o[3], const int n[3], int cell)
{
    const BrickView& B = volume.view();
    const size_t cells = size_t(n[0]) * n[1] * n[2];
    std::vector<float> maj(cells, 0.f);
    tbb::parallel_for(tbb::blocked_range<int>(0, n[2]), [&](const tbb::blocked_range<int>& r) {
        for (int k = r.begin(); k != r.end(); ++k)
            for (int j = 0; j < n[1]; ++j)
                for (int i = 0; i < n[0]; ++i) {
                    const int x0 = o[0] + cell * i, y0 = o[1] + cell * j, z0 = o[2] + cell * k;
                    // No brick under the cell's voxels: the background.
                    bool any = false;
                    for (int cz = z0 >> 3; cz <= (z0 + cell) >> 3 && !any; ++cz)
                        for (int cy = y0 >> 3; cy <= (y0 + cell) >> 3 && !any; ++cy)
                            for (int cx = x0 >> 3; cx <= (x0 + cell) >> 3 && !any; ++cx) any = B.occupied(cx, cy, cz);
                    float m = B.background;
                    if (any)
                        for (int z = z0; z <= z0 + cell; ++z)
                            for (int y = y0; y <= y0 + cell; ++y)
                                for (int x = x0; x <= x0 + cell; ++x)
                                    m = std::max(m, B(Vec3{float(x), float(y), float(z)}));
                    maj[(size_t(k) * n[1] + j) * n[0] + i] = m;
                }
    });
    return maj;
}

PhaseDesc walk_phase(const RenderLight& light, const RenderSettings& S) { return light_phase(light.desc, S); }

/// Index → world of the density, as a kernel Affine.
Affine index_to_world(const Volume& volume)
{
    const openvdb::Mat4d M = volume.grid->transform().baseMap()->getAffineMap()->getMat4();
    Affine a;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) a.m[r][c] = float(M(c, r));
        a.m[r][3] = float(M(3, r));
    }
    return a;
}

/// The source's values as one hash: FNV-1a over 64-bit words of the dense
/// arrays (what the cache entry is checked by after it is read back).
std::uint64_t values_hash(const MsSource& ms)
{
    std::uint64_t h = 1469598103934665603ull;
    for (const std::vector<float>* v : {&ms.data, &ms.dirs}) {
        const size_t n = v->size() / 2;
        const auto* w = reinterpret_cast<const std::uint32_t*>(v->data());
        for (size_t i = 0; i < n; ++i) {
            h ^= (std::uint64_t(w[2 * i + 1]) << 32) | w[2 * i];
            h *= 1099511628211ull;
        }
        if (v->size() % 2) {
            h ^= w[v->size() - 1];
            h *= 1099511628211ull;
        }
    }
    return h;
}

using DenseXYZ = openvdb::tools::Dense<float, openvdb::tools::LayoutXYZ>;

/// The direction bins are kept to 16 bits per bin: per direction-grid cell
/// its largest bin (a float) and each bin as a fraction of it (q/65535).
/// The resolve only reads a cell's bins relative to their sum, which this
/// keeps to ~1e-5 of the cell's largest. The cache entry keeps them in a
/// file of their own, read as one block (kMsBins VDB grids were most of a
/// warm frame's read: 0.63-0.90 s at cells of 3 on the bench cloud, now
/// 0.20-0.33 s, BENCHMARKS.md). A traced source is quantised the same way
/// before it is used, so a frame renders the same from the cache or not.
struct QuantisedBins {
    std::vector<float> scale;       ///< per direction-grid cell
    std::vector<std::uint16_t> q;   ///< per cell × kMsBins
};

float dequantised(float scale, std::uint16_t q) { return scale * (float(q) * (1.f / 65535.f)); }

/// @a dirs quantised; @a dirs then holds what the quantised bins read back as.
QuantisedBins quantise_bins(std::vector<float>& dirs)
{
    const size_t dcells = dirs.size() / kMsBins;
    QuantisedBins qb;
    qb.scale.assign(dcells, 0.f);
    qb.q.assign(dirs.size(), 0);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, dcells, 256), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t c = r.begin(); c != r.end(); ++c) {
            float* s = &dirs[c * kMsBins];
            float m = 0.f;
            for (int b = 0; b < kMsBins; ++b) m = std::max(m, s[b]);
            qb.scale[c] = m;
            std::uint16_t* q = &qb.q[c * kMsBins];
            for (int b = 0; b < kMsBins; ++b) {
                q[b] = m > 0.f ? std::uint16_t(std::lround(double(s[b]) / double(m) * 65535.0)) : 0;
                s[b] = dequantised(m, q[b]);
            }
        }
    });
    return qb;
}

/// The bins' file beside an entry (`ms_<key>.bins`): an 8-byte magic, the
/// bin count, the direction grid's size and the key (BinsHeader), then per
/// direction-grid cell its scale and a 128-bit mask of its bins that are
/// not 0, then the 16-bit values of those bins, cell by cell (most bins of
/// a cell hold no light: ~70 % on the bench cloud, so the file is ~2.5×
/// smaller than every bin's 16 bits), little-endian as written. The
/// entry's content hash (in its VDB) covers what they read back as.
constexpr char kBinsMagic[8] = {'C', 'U', 'M', 'S', 'B', 'I', 'N', '2'};
static_assert(kMsBins <= 128, "a cell's bins are a 128-bit mask in the bins file");

struct BinsHeader {
    char magic[8];
    std::uint32_t nbins;
    std::int32_t nd[3];
    std::uint64_t key;
};
static_assert(sizeof(BinsHeader) == 32, "the bins file's header is 32 bytes");

std::string bins_path(const std::string& vdb_path) { return (fs::path(vdb_path).replace_extension(".bins")).string(); }

void write_bins(const std::string& path, const MsSource& ms, const QuantisedBins& qb)
{
    BinsHeader h{};
    std::memcpy(h.magic, kBinsMagic, sizeof(kBinsMagic));
    h.nbins = kMsBins;
    for (int a = 0; a < 3; ++a) h.nd[a] = ms.nd[a];
    h.key = ms.key;
    const size_t dcells = qb.scale.size();
    std::vector<std::uint64_t> masks(2 * dcells, 0);
    std::vector<std::uint16_t> values;
    values.reserve(qb.q.size() / 2);
    for (size_t c = 0; c < dcells; ++c)
        for (int b = 0; b < kMsBins; ++b)
            if (const std::uint16_t v = qb.q[c * kMsBins + size_t(b)]) {
                masks[2 * c + size_t(b >> 6)] |= std::uint64_t(1) << (b & 63);
                values.push_back(v);
            }
    const fs::path tmp = io::temporary_for(path);
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) throw IoError(file_message(path, "could not write: " + std::string(std::strerror(errno))));
    bool ok = std::fwrite(&h, sizeof(h), 1, f) == 1 &&
        std::fwrite(qb.scale.data(), sizeof(float), dcells, f) == dcells &&
        std::fwrite(masks.data(), sizeof(std::uint64_t), masks.size(), f) == masks.size() &&
        std::fwrite(values.data(), sizeof(std::uint16_t), values.size(), f) == values.size();
    const int err = errno;
    ok = (std::fclose(f) == 0) && ok;
    if (!ok) {
        io::discard_temporary(tmp);
        throw IoError(file_message(path, "could not write: " + std::string(std::strerror(err ? err : errno))));
    }
    io::commit_temporary(tmp, path);
}

/// The bins file at @a path into ms.dirs (ms.nd set); false with why in
/// @a problem when it is missing, short, long or not for this entry.
bool read_bins(const std::string& path, MsSource& ms, std::string& problem)
{
    const size_t dcells = size_t(ms.nd[0]) * ms.nd[1] * ms.nd[2];
    const std::uint64_t fixed = sizeof(BinsHeader) + dcells * (sizeof(float) + 2 * sizeof(std::uint64_t));
    std::error_code ec;
    const std::uintmax_t size = fs::file_size(path, ec);
    if (ec) {
        problem = "no bins file " + fs::path(path).filename().string();
        return false;
    }
    if (size < fixed) {
        problem =
            "its bins file has " + std::to_string(size) + " bytes, at least " + std::to_string(fixed) + " expected";
        return false;
    }
    std::ifstream in(path, std::ios::binary);
    BinsHeader h{};
    std::vector<float> scale(dcells);
    std::vector<std::uint64_t> masks(2 * dcells);
    in.read(reinterpret_cast<char*>(&h), sizeof(h));
    in.read(reinterpret_cast<char*>(scale.data()), std::streamsize(dcells * sizeof(float)));
    in.read(reinterpret_cast<char*>(masks.data()), std::streamsize(masks.size() * sizeof(std::uint64_t)));
    if (!in) {
        problem = "its bins file could not be read";
        return false;
    }
    if (std::memcmp(h.magic, kBinsMagic, sizeof(kBinsMagic)) != 0 || h.nbins != std::uint32_t(kMsBins) ||
        h.nd[0] != ms.nd[0] || h.nd[1] != ms.nd[1] || h.nd[2] != ms.nd[2] || h.key != ms.key) {
        problem = "its bins file is not this entry's";
        return false;
    }
    // Each cell's first value: the masks' bits before it.
    std::vector<size_t> first(dcells + 1, 0);
    for (size_t c = 0; c < dcells; ++c)
        first[c + 1] = first[c] + size_t(__builtin_popcountll(masks[2 * c]) + __builtin_popcountll(masks[2 * c + 1]));
    if (size != fixed + first[dcells] * sizeof(std::uint16_t)) {
        problem = "its bins file has " + std::to_string(size) + " bytes, " +
            std::to_string(fixed + first[dcells] * sizeof(std::uint16_t)) + " expected";
        return false;
    }
    std::vector<std::uint16_t> values(first[dcells]);
    in.read(reinterpret_cast<char*>(values.data()), std::streamsize(values.size() * sizeof(std::uint16_t)));
    if (!in) {
        problem = "its bins file could not be read";
        return false;
    }
    ms.dirs.assign(dcells * kMsBins, 0.f);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, dcells, 256), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t c = r.begin(); c != r.end(); ++c) {
            size_t k = first[c];
            for (int b = 0; b < kMsBins; ++b)
                if ((masks[2 * c + size_t(b >> 6)] >> (b & 63)) & 1u)
                    ms.dirs[c * kMsBins + size_t(b)] = dequantised(scale[c], values[k++]);
        }
    });
    return true;
}

/// The grid names of a source's VDB: ms.R, ms.G, ms.B (the bins are in
/// the entry's bins file).
std::vector<std::string> grid_names() { return {"ms.R", "ms.G", "ms.B"}; }

/// The cache entry at @a path as a source, or "" in @a problem when it is
/// one; why not otherwise (it is then rebuilt and rewritten).
bool read_entry(const std::string& path, std::uint64_t key, MsSource& ms, std::string& problem)
{
    openvdb::GridPtrVec grids, all;
    try {
        all = io::read_vdb(path);
        for (const std::string& name : grid_names()) {
            openvdb::GridBase::Ptr found;
            for (const auto& g : all)
                if (g->getName() == name) found = g;
            if (!found || !openvdb::gridPtrCast<openvdb::FloatGrid>(found)) {
                problem = "no float grid '" + name + "'";
                return false;
            }
            grids.push_back(found);
        }
    } catch (const std::exception& e) {
        problem = std::string("unreadable: ") + e.what();
        return false;
    }
    const openvdb::GridBase& g0 = *grids[0];
    const std::string k = io::string_metadata(g0, "cumulo_ms_key"), h = io::string_metadata(g0, "cumulo_ms_hash");
    if (k.empty() || h.empty()) {
        problem = "no key or content hash";
        return false;
    }
    if (k != to_hex(key)) {
        problem = "written for another key (" + k + ")";
        return false;
    }
    std::uint64_t photons = 0;
    double mean_bounces = 0.0;
    if (const auto m = g0.getMetadata<openvdb::Int64Metadata>("cumulo_ms_photons")) photons = std::uint64_t(m->value());
    if (const auto m = g0.getMetadata<openvdb::DoubleMetadata>("cumulo_ms_mean_bounces")) mean_bounces = m->value();
    const size_t cells = size_t(ms.n[0]) * ms.n[1] * ms.n[2];
    // The three grids to dense arrays, one task each, then interleaved.
    std::vector<std::vector<float>> dense;
    dense.resize(3);
    all.clear();
    tbb::parallel_for(0, 3, [&](int ch) {
        const openvdb::CoordBBox box(openvdb::Coord(0), openvdb::Coord(ms.n[0] - 1, ms.n[1] - 1, ms.n[2] - 1));
        dense[size_t(ch)].assign(cells, 0.f);
        DenseXYZ d(box, dense[size_t(ch)].data());
        openvdb::tools::copyToDense(*openvdb::gridPtrCast<openvdb::FloatGrid>(grids[size_t(ch)]), d);
    });
    ms.data.resize(cells * 3);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, cells, 4096), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t c = r.begin(); c != r.end(); ++c)
            for (int ch = 0; ch < 3; ++ch) ms.data[c * 3 + ch] = dense[size_t(ch)][c];
    });
    dense.clear();
    if (!read_bins(bins_path(path), ms, problem)) return false;
    if (h != to_hex(values_hash(ms))) {
        problem = "its content is not what was written (a damaged file)";
        return false;
    }
    ms.photons = photons;
    ms.mean_bounces = mean_bounces;
    return true;
}

} // namespace

const Vec3* ms_bin_directions()
{
    static const std::vector<Vec3> dirs = [] {
        std::vector<Vec3> d(kMsBins);
        const double golden = M_PI * (3.0 - std::sqrt(5.0));
        for (int i = 0; i < kMsBins; ++i) {
            const double z = 1.0 - (2.0 * i + 1.0) / kMsBins, r = std::sqrt(1.0 - z * z), phi = golden * i;
            d[i] = Vec3{float(r * std::cos(phi)), float(z), float(r * std::sin(phi))};
        }
        return d;
    }();
    return dirs.data();
}

const std::uint8_t* ms_bin_map()
{
    static const std::vector<std::uint8_t> map = [] {
        const int R = kMsBinMapRes;
        std::vector<std::uint8_t> m(size_t(6) * R * R);
        WalkParams W;
        W.bins = ms_bin_directions();
        W.nbins = kMsBins;
        for (int f = 0; f < 6; ++f)
            for (int v = 0; v < R; ++v)
                for (int u = 0; u < R; ++u) {
                    const float a = (u + 0.5f) / R * 2.f - 1.f, b = (v + 0.5f) / R * 2.f - 1.f;
                    const float s = (f & 1) ? -1.f : 1.f;
                    const Vec3 w = f < 2 ? Vec3{s, a, b} : (f < 4 ? Vec3{a, s, b} : Vec3{a, b, s});
                    const int t = cube_texel(normalize(w), R);
                    m[size_t(t)] = std::uint8_t(direction_bin(W, normalize(w)));
                }
        return m;
    }();
    return map.data();
}

namespace {

/// The phase's kind and parameters into a key (not its eccentricity).
void add_phase(Fnv1a& h, const PhaseDesc& p)
{
    h.add(int(p.kind));
    h.add(p.g);
    h.add(p.g2);
    h.add(p.w);
    h.add(p.droplet_um);
}

/// Walk parameters whose flights are binned by the source's directions,
/// through the bin map (the rest left at their defaults).
WalkParams binned()
{
    WalkParams W;
    W.bins = ms_bin_directions();
    W.nbins = kMsBins;
    W.bin_map = ms_bin_map();
    W.bin_map_res = kMsBinMapRes;
    return W;
}

constexpr int kKernelNT = 48, kKernelNP = 96, kKernelNS = 1024;

/// K_b(ω_o) = ∫_{bin b} p(ω'·ω_o) dω' on resolve_ms_view's grid of ω_o:
/// the share of 1024 stratified directions drawn from the phase around
/// ω_o that fall in bin b (Σ_b K_b = 1, so light the same from every
/// direction is seen as M whatever the phase). It depends on the phase
/// alone: computed once per phase and process (~0.5 s), then shared by
/// every frame of a shot.
std::shared_ptr<const std::vector<float>> phase_bin_kernel(const PhaseDesc& phase)
{
    static std::mutex mutex;
    static std::map<std::uint64_t, std::shared_ptr<const std::vector<float>>> memo;
    Fnv1a h;
    add_phase(h, phase);
    h.add(phase.eccentricity);
    {
        std::lock_guard<std::mutex> lock(mutex);
        if (auto it = memo.find(h.h); it != memo.end()) return it->second;
    }
    constexpr int NT = kKernelNT, NP = kKernelNP, NS = kKernelNS;
    const WalkParams nearest = binned();
    // K_b(ω_o) = ∫_{bin b} p(ω'·ω_o) dω': the share of directions drawn
    // from the phase around ω_o that fall in bin b (so Σ_b K_b = 1: light
    // the same from every direction is M whatever the phase), on a grid of
    // ω_o (cos θ and φ about y), bilinear between its entries.
    const std::vector<float> cdf = phase_cdf(phase);
    const PhaseSampler ps{cdf.data()};
    auto Kv = std::make_shared<std::vector<float>>(size_t(NT) * NP * kMsBins, 0.f);
    std::vector<float>& K = *Kv;
    tbb::parallel_for(tbb::blocked_range<int>(0, NT), [&](const tbb::blocked_range<int>& r) {
        for (int it = r.begin(); it != r.end(); ++it)
            for (int ip = 0; ip < NP; ++ip) {
                const double y = -1.0 + (it + 0.5) * 2.0 / NT, ph = (ip + 0.5) * 2.0 * M_PI / NP;
                const double st = std::sqrt(std::max(0.0, 1.0 - y * y));
                const Vec3 wo{float(st * std::cos(ph)), float(y), float(st * std::sin(ph))};
                Pcg32 rng(777, std::uint64_t(it) * NP + ip);
                float* k = &K[(size_t(it) * NP + ip) * kMsBins];
                for (int s = 0; s < NS; ++s) {
                    const float mu = ps.sample_cos((float(s) + rng.uniform()) / NS);
                    k[direction_bin(nearest, scatter_dir(wo, mu, rng))] += 1.f / NS;
                }
            }
    });
    std::lock_guard<std::mutex> lock(mutex);
    memo[h.h] = Kv;
    return Kv;
}

} // namespace

std::vector<float> resolve_ms_view(const MsSource& ms, const PhaseDesc& phase, Vec3 eye)
{
    if (is_isotropic(phase)) return ms.data;
    // Each bin's solid angle Ω_b: its texels' (a cube-map texel at face
    // coordinates (a, b) spans (2/R)² / (1 + a² + b²)^{3/2} sr).
    double omega[kMsBins] = {};
    {
        const int R = kMsBinMapRes;
        const std::uint8_t* map = ms_bin_map();
        for (int f = 0; f < 6; ++f)
            for (int v = 0; v < R; ++v)
                for (int u = 0; u < R; ++u) {
                    const double a = (u + 0.5) / R * 2.0 - 1.0, b = (v + 0.5) / R * 2.0 - 1.0;
                    omega[map[(size_t(f) * R + v) * R + u]] += (4.0 / (R * R)) / std::pow(1.0 + a * a + b * b, 1.5);
                }
    }
    constexpr int NT = kKernelNT, NP = kKernelNP;
    const std::shared_ptr<const std::vector<float>> Kp = phase_bin_kernel(phase);
    const std::vector<float>& K = *Kp;
    float scale[kMsBins];
    for (int b = 0; b < kMsBins; ++b) scale[b] = omega[b] > 0.0 ? float(4.0 * M_PI / omega[b]) : 0.f;
    constexpr int kLanes = 8;
    static_assert(kMsBins % kLanes == 0, "the bins are summed in lanes of 8");
    // The factor f = Σ_b M_b p̄_b / Σ_b M_b per direction-grid cell (its
    // centre's direction to the eye), then per cell trilinear between the
    // direction cells' centres.
    const int* nd = ms.nd;
    const size_t dcells = size_t(nd[0]) * nd[1] * nd[2];
    std::vector<float> factor(dcells, 1.f);
    const openvdb::math::Transform& xf = *ms.grid_transform;
    tbb::parallel_for(tbb::blocked_range<int>(0, nd[2]), [&](const tbb::blocked_range<int>& rk) {
        for (int k = rk.begin(); k != rk.end(); ++k)
            for (int j = 0; j < nd[1]; ++j)
                for (int i = 0; i < nd[0]; ++i) {
                    const size_t c = (size_t(k) * nd[1] + j) * nd[0] + i;
                    const float* s = &ms.dirs[c * kMsBins];
                    // Sums over the bins in kLanes partial sums (the same
                    // order whatever the thread), which the compiler
                    // vectorises: the resolve was ~0.2 s of CPU per frame
                    // at cells of 2 on the demo cloud in double, one bin at
                    // a time.
                    float lt[kLanes] = {};
                    for (int b = 0; b < kMsBins; b += kLanes)
                        for (int l = 0; l < kLanes; ++l) lt[l] += s[b + l];
                    double tot = 0.0;
                    for (int l = 0; l < kLanes; ++l) tot += lt[l];
                    if (!(tot > 0.0)) continue;
                    // Its centre: between cells 2i and 2i + 1.
                    const openvdb::Vec3d X = xf.indexToWorld(openvdb::Vec3d(2 * i + 0.5, 2 * j + 0.5, 2 * k + 0.5));
                    const Vec3 wo = normalize(eye - Vec3{float(X[0]), float(X[1]), float(X[2])});
                    // Bilinear in (cos θ, φ) of ω_o; φ wraps.
                    const double ft = std::min(std::max((wo.y + 1.0) * 0.5 * NT - 0.5, 0.0), NT - 1.0);
                    double fp = std::atan2(double(wo.z), double(wo.x));
                    if (fp < 0) fp += 2.0 * M_PI;
                    fp = fp / (2.0 * M_PI) * NP - 0.5;
                    const int t0 = std::min(int(ft), NT - 1), t1 = std::min(t0 + 1, NT - 1);
                    const int p0 = int(std::floor(fp)), p1 = p0 + 1;
                    const double at = ft - t0, ap = fp - p0;
                    const int q0 = (p0 % NP + NP) % NP, q1 = (p1 % NP + NP) % NP;
                    const float* k00 = &K[(size_t(t0) * NP + q0) * kMsBins];
                    const float* k01 = &K[(size_t(t0) * NP + q1) * kMsBins];
                    const float* k10 = &K[(size_t(t1) * NP + q0) * kMsBins];
                    const float* k11 = &K[(size_t(t1) * NP + q1) * kMsBins];
                    // Σ_b s_b (4π/Ω_b) K_b(ω_o), K bilinear between its four
                    // rows: the four rows' sums, then their blend.
                    float acc[4][kLanes] = {};
                    for (int b = 0; b < kMsBins; b += kLanes)
                        for (int l = 0; l < kLanes; ++l) {
                            const float w = s[b + l] * scale[b + l];
                            acc[0][l] += w * k00[b + l];
                            acc[1][l] += w * k01[b + l];
                            acc[2][l] += w * k10[b + l];
                            acc[3][l] += w * k11[b + l];
                        }
                    double d[4] = {0.0, 0.0, 0.0, 0.0};
                    for (int r = 0; r < 4; ++r)
                        for (int l = 0; l < kLanes; ++l) d[r] += acc[r][l];
                    const double seen = (1 - at) * ((1 - ap) * d[0] + ap * d[1]) + at * ((1 - ap) * d[2] + ap * d[3]);
                    factor[c] = float(seen / tot);
                }
    });
    const size_t cells = size_t(ms.n[0]) * ms.n[1] * ms.n[2];
    std::vector<float> out(cells * 3, 0.f);
    tbb::parallel_for(tbb::blocked_range<int>(0, ms.n[2]), [&](const tbb::blocked_range<int>& rk) {
        for (int k = rk.begin(); k != rk.end(); ++k)
            for (int j = 0; j < ms.n[1]; ++j)
                for (int i = 0; i < ms.n[0]; ++i) {
                    // Cell i's centre in direction-grid coordinates: i/2 − ¼.
                    const int q[3] = {i, j, k};
                    int a0[3], a1[3];
                    float w[3];
                    for (int a = 0; a < 3; ++a) {
                        const float g = std::min(std::max(0.5f * q[a] - 0.25f, 0.f), float(nd[a] - 1));
                        a0[a] = int(g);
                        a1[a] = std::min(a0[a] + 1, nd[a] - 1);
                        w[a] = g - float(a0[a]);
                    }
                    auto F = [&](int x, int y, int z) { return factor[(size_t(z) * nd[1] + y) * nd[0] + x]; };
                    const float fx00 = lerp(F(a0[0], a0[1], a0[2]), F(a1[0], a0[1], a0[2]), w[0]);
                    const float fx10 = lerp(F(a0[0], a1[1], a0[2]), F(a1[0], a1[1], a0[2]), w[0]);
                    const float fx01 = lerp(F(a0[0], a0[1], a1[2]), F(a1[0], a0[1], a1[2]), w[0]);
                    const float fx11 = lerp(F(a0[0], a1[1], a1[2]), F(a1[0], a1[1], a1[2]), w[0]);
                    const float f = lerp(lerp(fx00, fx10, w[1]), lerp(fx01, fx11, w[1]), w[2]);
                    const size_t c = (size_t(k) * ms.n[1] + j) * ms.n[0] + i;
                    for (int ch = 0; ch < 3; ++ch) out[c * 3 + ch] = ms.data[c * 3 + ch] * f;
                }
    });
    return out;
}

namespace {

/// The phase's cumulative mass over the table coordinate s (cos θ = 1 −
/// 2 s⁴, so dω = 2π·8 s³ ds), trapezoids between entries, not normalised.
std::vector<double> phase_cumulative(const PhaseDesc& phase)
{
    const std::vector<float> table = phase_table(phase, 0.0);
    const int N = kPhaseTableSize;
    std::vector<double> c(N, 0.0);
    auto f = [&](int i) {
        const double s = double(i) / (N - 1);
        return double(table[i]) * s * s * s;
    };
    for (int i = 1; i < N; ++i) c[i] = c[i - 1] + 0.5 * (f(i - 1) + f(i)) / (N - 1);
    return c;
}

/// The table coordinate of a cap of @a cap_degrees and the cumulative mass
/// there (linear between entries, as the sampler reads the CDF).
double cumulative_at_cap(const std::vector<double>& c, double cap_degrees)
{
    const int N = kPhaseTableSize;
    const double s = std::sqrt(std::sin(0.5 * cap_degrees * M_PI / 180.0));  // s² = sin(θ/2)
    const double x = std::min(s, 1.0) * (N - 1);
    const int i = std::min(int(x), N - 2);
    return c[i] + (x - i) * (c[i + 1] - c[i]);
}

/// Delta-M's extinction factor 1 − f ω̄ for a cap fraction @a f (ω̄ the
/// mean of the material colour): the photons' and the beam's.
double delta_m_factor(double f, const RenderSettings& S)
{
    return 1.0 - f * (S.color[0] + S.color[1] + S.color[2]) / 3.0;
}

} // namespace

std::vector<float> phase_cdf(const PhaseDesc& phase) { return phase_cdf(phase, 0.0); }

std::vector<float> phase_cdf(const PhaseDesc& phase, double cap_degrees)
{
    if (is_isotropic(phase)) return {};
    const int N = kPhaseTableSize;
    const std::vector<double> c = phase_cumulative(phase);
    // A cap: the CDF is 0 up to it (the sampler's u never lands inside),
    // then the rest of the mass, renormalised.
    const double c0 = cap_degrees > 0.0 ? cumulative_at_cap(c, cap_degrees) : 0.0;
    std::vector<float> out(N);
    for (int i = 0; i < N; ++i) out[i] = float(std::max(c[i] - c0, 0.0) / (c[N - 1] - c0));
    out[N - 1] = 1.f;
    return out;
}

double forward_cap_fraction(const PhaseDesc& phase, double cap_degrees)
{
    if (is_isotropic(phase) || !(cap_degrees > 0.0)) return 0.0;
    const std::vector<double> c = phase_cumulative(phase);
    return cumulative_at_cap(c, cap_degrees) / c[kPhaseTableSize - 1];
}

double ms_delta_m_scale(const light::LightDesc& D, const RenderSettings& S)
{
    if (!uses_full(D, S)) return 1.0;
    return delta_m_factor(forward_cap_fraction(light_phase(D, S), S.ms_delta_m), S);
}

bool uses_full(const light::LightDesc& D, const RenderSettings& S)
{
    return multiple_scattering_of(D, S) == light::MultipleScattering::Full;
}

std::uint64_t ms_key(const Volume& volume, const RenderLight& light, const RenderSettings& S)
{
    const light::LightDesc& D = light.desc;
    Fnv1a h;
    const char tag[] = "cumulo-ms-5";  // 5: the bins to 16 bits in a file of their own; 4: 128 bins (was 48)
    h.bytes(tag, sizeof(tag));
    h.add(volume.hash);
    h.add(int(D.type));
    h.add(int(D.decay));
    for (int a = 0; a < 3; ++a) {
        h.add(D.position[a]);
        h.add(D.direction[a]);
    }
    if (D.type == light::LightType::Spot) {
        h.add(D.cone);
        h.add(D.penumbra);
    }
    if (light.gobo) {
        // Where the gobo is projected from (a frustum map's near plane, or a
        // plane in the world) and what it holds.
        h.add(int(D.shadow));
        for (int a = 0; a < 3; ++a) {
            h.add(D.resolution[a]);
            h.add(D.gobo_point[a]);
            h.add(D.gobo_normal[a]);
            h.add(D.gobo_up[a]);
        }
        h.add(D.gobo_size[0]);
        h.add(D.gobo_size[1]);
        h.add(light.gobo->width);
        h.add(light.gobo->height);
        h.bytes(light.gobo->data.data(), light.gobo->data.size() * sizeof(float));
    }
    add_phase(h, walk_phase(light, S));
    h.add(S.K);
    if (forward_cap_fraction(walk_phase(light, S), S.ms_delta_m) > 0.0) {
        // (Added only when it truncates: isotropic keys are as before.)
        const char t[] = "delta-m";
        h.bytes(t, sizeof(t));
        h.add(S.ms_delta_m);
    }
    if (D.type == light::LightType::Distant && D.shadow_directions.size() > 1) {
        // (Added only when it emits from them: other keys are as before.)
        const char t[] = "directions";
        h.bytes(t, sizeof(t));
        for (const auto& d : D.shadow_directions)
            for (double c : d) h.add(c);
    }
    h.add(S.density_scale);
    for (int c = 0; c < 3; ++c) h.add(S.color[c]);
    h.add(S.ms_photons);
    h.add(ms_cell(volume, S));  // (the cell itself: 0, auto, keys as the cell it picks)
    h.add(S.ms_max_bounces);
    h.add(S.seed);
    if (S.ground) {
        // (Added only when on: keys without a ground are the same as before.)
        const char g[] = "ground";
        h.bytes(g, sizeof(g));
        h.add(S.ground_height);
        for (int c = 0; c < 3; ++c) h.add(S.ground_albedo[c]);
        h.add(S.ground_radius);
    }
    return h.h;
}

std::uint64_t ms_key(const Volume& volume, const std::vector<RenderLight>& lights, const RenderSettings& S)
{
    if (lights.size() == 1) return ms_key(volume, lights[0], S);
    // A group: each light's key and its share of the summed I · C (the
    // source is per unit of that sum, so the lights' ratios are its content).
    double sum[3] = {0, 0, 0};
    for (const RenderLight& l : lights)
        for (int c = 0; c < 3; ++c) sum[c] += l.desc.intensity * l.desc.color[c];
    Fnv1a h;
    const char tag[] = "cumulo-ms-group-1";
    h.bytes(tag, sizeof(tag));
    for (const RenderLight& l : lights) {
        h.add(ms_key(volume, l, S));
        for (int c = 0; c < 3; ++c) h.add(sum[c] > 0.0 ? l.desc.intensity * l.desc.color[c] / sum[c] : 0.0);
    }
    return h.h;
}

int ms_cell(const Volume& volume, const RenderSettings& S)
{
    if (S.ms_voxel > 0) return S.ms_voxel;
    const double tau = S.K * S.density_scale * double(volume.max_value) * volume.voxel_size;  // per voxel
    if (!(tau > 0.0) || !std::isfinite(tau)) return 8;
    int cell = int(std::lround(std::clamp(kMsCellDepth / tau, 2.0, 8.0)));
    // No finer than kMsAutoCells cells (a big, dense cloud): a count, not
    // the machine's memory, so every machine of a farm picks the same cell.
    for (; cell < 8; ++cell) {
        int o[3], n[3];
        grid_geometry(volume, cell, o, n);
        if (double(n[0]) * n[1] * n[2] <= double(kMsAutoCells)) break;
    }
    return cell;
}

double estimate_ms_bytes(const Volume& volume, const RenderSettings& S)
{
    int o[3], n[3];
    grid_geometry(volume, ms_cell(volume, S), o, n);
    const double cells = double(n[0]) * n[1] * n[2];
    // Tallies and the source (3 channels per cell, kMsBins per direction
    // cell: an eighth as many), majorants.
    return cells * (3 * (8 + 4) + kMsBins * (8 + 4) / 8.0 + 4);
}

openvdb::GridPtrVec MsSource::grids() const
{
    openvdb::GridPtrVec out;
    const size_t cells = size_t(n[0]) * n[1] * n[2];
    const std::vector<std::string> names = grid_names();
    out.resize(3);
    tbb::parallel_for(0, 3, [&](int ch) {
        std::vector<float> tmp(cells);
        for (size_t c = 0; c < cells; ++c) tmp[c] = data[c * 3 + size_t(ch)];
        auto g = openvdb::FloatGrid::create(0.f);
        g->setName(names[size_t(ch)]);
        g->setGridClass(openvdb::GRID_FOG_VOLUME);
        g->setTransform(grid_transform->copy());
        const openvdb::CoordBBox box(openvdb::Coord(0), openvdb::Coord(n[0] - 1, n[1] - 1, n[2] - 1));
        const DenseXYZ dense(box, tmp.data());
        openvdb::tools::copyFromDense(dense, *g, 0.f);
        out[size_t(ch)] = g;
    });
    return out;
}

namespace {

/// Where one light's photons start and what each carries (the emission of
/// build_ms_source's header).
struct Emitter {
    LightView L;
    bool distant = true;
    Vec3 dir, e1, e2, axis{0, 0, 1}, P;
    float u0 = 3.4e38f, u1 = -3.4e38f, v0 = 3.4e38f, v1 = -3.4e38f;
    double gref = 1.0;  ///< the weights' reference: A, or 4π R²
    /// The cone's 1 − cos θ_max (2: the whole sphere) and the directions'
    /// pdf, in double: for a light far away the cone is a few 10⁻⁶ sr.
    double one_minus_cos = 2.0, q = 1.0 / (4.0 * M_PI);
    std::uint64_t begin = 0, count = 0;  ///< its photons' indices
    Vec3 tint{1, 1, 1};                  ///< its photons' weight per channel
    size_t light = 0;                    ///< which light it emits for
    /// Its share of its light's power: one of a distant light's
    /// shadow_directions (its weight) or the whole light (1).
    double fraction = 1.0;
    /// A distant light's rays onto the ground around the cloud (those that
    /// miss the grid's box: the box's own rays are the light's main
    /// emitter's): they bounce off the ground into the cloud.
    bool ground_part = false;
};

/// The ground disc's emitter of distant light @a e: its rays over the
/// disc's projection on the light's plane.
Emitter ground_emitter(const Emitter& e, Vec3 centre, float radius, float start)
{
    Emitter g = e;
    g.ground_part = true;
    g.P = centre - e.dir * start;  // the rays' origins: before everything
    const float cu = dot(centre - g.P, e.e1), cv = dot(centre - g.P, e.e2);
    const float hu = radius * sqrt_f(e.e1.x * e.e1.x + e.e1.z * e.e1.z);
    const float hv = radius * sqrt_f(e.e2.x * e.e2.x + e.e2.z * e.e2.z);
    g.u0 = cu - hu;
    g.u1 = cu + hu;
    g.v0 = cv - hv;
    g.v1 = cv + hv;
    g.gref = double(g.u1 - g.u0) * double(g.v1 - g.v0);
    return g;
}

/// A distant light's photons start on a plane before the cloud's world box,
/// over the box's projection; a local light's leave its position into the
/// cone that holds the box's bounding sphere (all directions when inside).
Emitter emitter(const Volume& volume, const RenderLight& light, const RenderSettings& S,
                std::vector<std::vector<float>>& tables, const double* direction = nullptr)
{
    Emitter e;
    RenderLight plain = light;
    plain.ms = nullptr;
    e.L = light_view(plain, S, tables);
    const light::LightDesc& D = light.desc;
    const Vec3 wlo = v3(volume.lo), whi = v3(volume.hi);
    const Vec3 C = (wlo + whi) * 0.5f;
    const float R = 0.5f * length(whi - wlo);
    e.distant = D.type == light::LightType::Distant;
    e.dir = normalize(v3(direction ? direction : D.direction));
    e.P = v3(D.position);
    if (e.distant) {
        const Vec3 helper = std::fabs(e.dir.y) < 0.9f ? Vec3{0, 1, 0} : Vec3{1, 0, 0};
        e.e1 = normalize(cross(helper, e.dir));
        e.e2 = cross(e.dir, e.e1);
        for (int c = 0; c < 8; ++c) {
            const Vec3 X{c & 1 ? whi.x : wlo.x, c & 2 ? whi.y : wlo.y, c & 4 ? whi.z : wlo.z};
            const float u = dot(X - C, e.e1), v = dot(X - C, e.e2);
            e.u0 = std::min(e.u0, u);
            e.u1 = std::max(e.u1, u);
            e.v0 = std::min(e.v0, v);
            e.v1 = std::max(e.v1, v);
        }
        e.gref = double(e.u1 - e.u0) * double(e.v1 - e.v0);
    } else {
        const float d = length(C - e.P);
        if (d > 1.0001f * R) {
            e.axis = (C - e.P) * (1.f / d);
            const double x = (double(R) / d) * (double(R) / d);
            e.one_minus_cos = x / (1.0 + std::sqrt(1.0 - x));
            e.q = 1.0 / (2.0 * M_PI * e.one_minus_cos);
        }
        e.gref = 4.0 * M_PI * double(R) * double(R);
        const Vec3 helper = std::fabs(e.axis.y) < 0.9f ? Vec3{0, 1, 0} : Vec3{1, 0, 0};
        e.e1 = normalize(cross(helper, e.axis));
        e.e2 = cross(e.axis, e.e1);
    }
    return e;
}

double luminance(const double c[3]) { return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]; }

/// The source of one light, or of a group of lights traced together
/// (build_ms_source's two forms).
MsSource trace_source(const Volume& volume, const std::vector<RenderLight>& lights, const RenderSettings& S,
                      const std::string& cache, const std::atomic<bool>* cancel)
{
    const auto t_start = std::chrono::steady_clock::now();
    validate_settings(S);
    if (lights.empty()) throw InputError("a multiple-scattering source needs a light");
    const bool group = lights.size() > 1;
    std::uint64_t phase_key = 0;
    for (const RenderLight& light : lights) {
        validate_light(light.desc);
        if (!uses_full(light.desc, S))
            throw InputError("light '" + light.desc.name +
                             "' does not use multiple_scattering=\"full\": it has no source to build");
        Fnv1a h;
        add_phase(h, walk_phase(light, S));
        if (&light != &lights[0] && h.h != phase_key)
            throw InputError("light '" + light.desc.name +
                             "': the lights of one multiple-scattering source "
                             "need one phase function (it has its own)");
        phase_key = h.h;
    }
    const light::LightDesc& D = lights[0].desc;
    if (S.ground && !(S.ground_height <= volume.lo[1]))
        throw InputError("render setting ground_height (" + std::to_string(S.ground_height) +
                         ") must be at or below the cloud's base (y = " + std::to_string(volume.lo[1]) + ")");
    MsSource ms;
    ms.cell = ms_cell(volume, S);
    grid_geometry(volume, ms.cell, ms.o, ms.n);
    for (int a = 0; a < 3; ++a) ms.nd[a] = (ms.n[a] + 1) / 2;
    const size_t cells = size_t(ms.n[0]) * ms.n[1] * ms.n[2];
    check_memory(estimate_ms_bytes(volume, S),
                 "the multiple-scattering source of light '" + D.name + "' (" + std::to_string(ms.n[0]) + "x" +
                     std::to_string(ms.n[1]) + "x" + std::to_string(ms.n[2]) + " cells)",
                 "raise ms_voxel");
    // world → grid (cell centres at integers) and cell → world.
    const double cell = ms.cell;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) ms.world_to_grid.m[r][c] = float(volume.world_to_index.m[r][c] / cell);
        ms.world_to_grid.m[r][3] = float((volume.world_to_index.m[r][3] - ms.o[r]) / cell - 0.5);
    }
    {
        openvdb::Mat4d Sg = openvdb::Mat4d::identity();
        for (int a = 0; a < 3; ++a) {
            Sg(a, a) = cell;
            Sg(3, a) = ms.o[a] + 0.5 * cell;
        }
        const openvdb::Mat4d M = volume.grid->transform().baseMap()->getAffineMap()->getMat4();
        ms.grid_transform = openvdb::math::Transform::createLinearTransform(Sg * M);
    }
    // The source is per unit of its lights' summed I · C_light (one
    // light's own): set from these descs, cached or not (the key leaves
    // intensity and colour out).
    for (int c = 0; c < 3; ++c) {
        ms.radiance[c] = 0.0;
        for (const RenderLight& l : lights) ms.radiance[c] += l.desc.intensity * l.desc.color[c];
    }
    ms.key = ms_key(volume, lights, S);
    std::string path;
    if (!cache.empty()) {
        std::ostringstream name;
        name << "ms_" << std::hex << ms.key << ".vdb";
        path = (fs::path(cache) / name.str()).string();
        std::error_code ec;
        if (fs::exists(path, ec)) {
            std::string problem;
            if (read_entry(path, ms.key, ms, problem)) {
                ms.from_cache = true;
                ms.cache_path = path;
                ms.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
                return ms;
            }
            ms.cache_rejected = problem;
        }
    }

    // The kernels' views of the lights (gobo, cone and decay) and medium.
    std::vector<std::vector<float>> tables;
    // (Every emitter's view pushes its tables: reserved, so none moves.)
    size_t views = 0;
    for (const RenderLight& l : lights) views += 2 * std::max<size_t>(1, l.desc.shadow_directions.size());
    tables.reserve(views * (kMaxOctaves + 2));
    // The ground: a disc around the cloud's box (auto: its half diagonal
    // across plus 8 times its height above the ground, where a Lambertian
    // plane's light on the base is ~99 % of an infinite plane's).
    const Vec3 wlo = v3(volume.lo), whi = v3(volume.hi);
    const float gy = float(S.ground_height);
    const Vec3 gc{0.5f * (wlo.x + whi.x), gy, 0.5f * (wlo.z + whi.z)};
    const float gr = S.ground_radius > 0.0
        ? float(S.ground_radius)
        : 0.5f * sqrt_f((whi.x - wlo.x) * (whi.x - wlo.x) + (whi.z - wlo.z) * (whi.z - wlo.z)) +
            8.f * max_of(wlo.y - gy, float(cell * volume.voxel_size));
    // A distant light with shadow_directions (an environment region) emits
    // from each of them, its weight of the light's power: the source's
    // first collisions then lie where the region's light reaches, as its
    // soft map's single scattering does (light/dsm.cpp), not where its
    // centre direction's would.
    std::vector<Emitter> emitters;
    for (size_t k = 0; k < lights.size(); ++k) {
        const light::LightDesc& D = lights[k].desc;
        std::vector<std::array<double, 4>> dirs;
        if (D.type == light::LightType::Distant && D.shadow_directions.size() > 1) dirs = light::shadow_spread(D);
        else dirs.push_back({D.direction[0], D.direction[1], D.direction[2], 1.0});
        for (const auto& d : dirs) {
            emitters.push_back(emitter(volume, lights[k], S, tables, d.data()));
            emitters.back().light = k;
            emitters.back().fraction = d[3];
            if (S.ground && emitters.back().distant)
                emitters.push_back(
                    ground_emitter(emitters.back(), gc, gr, length((wlo + whi) * 0.5f - gc) + length(whi - wlo) + 1.f));
        }
    }
    const std::uint64_t N = std::uint64_t(S.ms_photons);
    // One light, one emitter: its photons carry weight 1 and the norm holds
    // its area. Otherwise each emitter gets photons in proportion to its
    // share, gref × its light's luminance (a ground part's × half the
    // ground's albedo: fewer of its photons reach the cloud; any share is
    // unbiased), each carrying its light's colour relative to the group's
    // sum (a group's source is per unit of that sum).
    double gnorm = emitters[0].gref;
    emitters[0].count = N;
    if (emitters.size() > 1) {
        const double albedo_lum = luminance(S.ground_albedo);
        const double* own = ms.radiance;  // the radiance the source is per unit of
        std::vector<double> share(emitters.size());
        double total = 0.0;
        for (size_t k = 0; k < emitters.size(); ++k) {
            const RenderLight& l = lights[emitters[k].light];
            double r[3];
            for (int c = 0; c < 3; ++c) r[c] = l.desc.intensity * l.desc.color[c];
            share[k] = emitters[k].gref * emitters[k].fraction * std::max(0.0, luminance(r)) *
                (emitters[k].ground_part ? 0.5 * albedo_lum : 1.0);
            total += share[k];
        }
        const double lref = luminance(own);
        gnorm = lref > 0.0 && total > 0.0 ? total / lref : 1.0;
        std::uint64_t begin = 0;
        double acc = 0.0;
        for (size_t k = 0; k < emitters.size(); ++k) {
            // Cumulative rounding: the counts sum to N exactly.
            acc += total > 0.0 ? share[k] / total : 0.0;
            const std::uint64_t end = k + 1 == emitters.size() ? N : std::min(N, std::uint64_t(std::llround(acc * N)));
            Emitter& e = emitters[k];
            e.begin = begin;
            e.count = total > 0.0 && end > begin ? end - begin : 0;
            begin = std::max(begin, end);
            const RenderLight& l = lights[e.light];
            for (int c = 0; c < 3; ++c) {
                const double r = l.desc.intensity * l.desc.color[c];
                // One light: its own colour is the unit (1, whatever it is).
                const double ratio = !group ? 1.0 : (own[c] > 0.0 ? r / own[c] : 0.0);
                const double w = e.count ? ratio * e.fraction * e.gref * double(N) / (double(e.count) * gnorm) : 0.0;
                (&e.tint.x)[c] = float(w);
            }
        }
    }
    const std::vector<float> maj = majorants(volume, ms.o, ms.n, ms.cell);
    PhotonGrid G;
    for (int a = 0; a < 3; ++a) {
        G.n[a] = ms.n[a];
        G.o[a] = ms.o[a];
    }
    G.cell = ms.cell;
    G.majorant = maj.data();
    // Delta-M (RenderSettings::ms_delta_m): the phase's forward cap cut out
    // of the walk, its mass f taken from the extinction and the albedo, so
    // that σ_s' p' = σ_s p outside the cap and the cap's light flies on as
    // unscattered (the march's single scattering sees it through the same
    // 1 − f ω̄: renderer.cpp light_view).
    const PhaseDesc wp = walk_phase(lights[0], S);
    const double fcap = forward_cap_fraction(wp, S.ms_delta_m);
    const double dm = delta_m_factor(fcap, S);
    const std::vector<float> cdf = phase_cdf(wp, fcap > 0.0 ? S.ms_delta_m : 0.0);
    WalkParams W = binned();
    W.K = float(S.K * dm);
    W.density_scale = float(S.density_scale);
    for (int c = 0; c < 3; ++c) W.albedo[c] = float(S.color[c] * (1.0 - fcap) / dm);
    W.max_bounces = S.ms_max_bounces;
    W.phase.cdf = cdf.empty() ? nullptr : cdf.data();
    const BrickView& rho = volume.view();
    const Affine w2i = volume.world_to_index, i2w = index_to_world(volume);
    if (S.ground) {
        W.ground = true;
        W.ground_y = gy;
        W.ground_cx = gc.x;
        W.ground_cz = gc.z;
        W.ground_r2 = gr * gr;
        for (int c = 0; c < 3; ++c) W.ground_albedo[c] = float(S.ground_albedo[c]);
        W.index_to_world = i2w;
    }
    // The grid's index box, what a photon is clipped to before its walk.
    float glo[3], ghi[3];
    for (int a = 0; a < 3; ++a) {
        glo[a] = float(ms.o[a]);
        ghi[a] = float(ms.o[a] + ms.n[a] * ms.cell);
    }
    const Vec3 C = (v3(volume.lo) + v3(volume.hi)) * 0.5f;
    const float R = 0.5f * length(v3(volume.hi) - v3(volume.lo));
    // Fixed point: 2^28 per cell crossing of weight 1 (a cell's integer sum
    // holds ~3·10¹⁰ of them).
    const double cell_world = cell * volume.voxel_size;
    const double fp = double(1 << 28) / cell_world;
    const size_t dcells = size_t(ms.nd[0]) * ms.nd[1] * ms.nd[2];
    std::vector<std::int64_t> acc(cells * 3, 0), acc_dir(dcells * kMsBins, 0);
    std::atomic<std::uint64_t> collisions{0}, reached{0};
    const std::uint64_t seed = (std::uint64_t(S.seed) + 1) * 0x9E3779B97F4A7C15ull;
    // The R2 sequence (Roberts 2018) with a shift from the seed: a distant
    // light's photons spread evenly over its plane.
    const double a1 = 0.7548776662466927, a2 = 0.5698402909980532;
    const double s1 = hash01(std::uint32_t(S.seed), 17u, 0x51u), s2 = hash01(std::uint32_t(S.seed), 29u, 0x93u);
    std::atomic<bool> stop{false};
    for (const Emitter& E : emitters) {
        if (!E.count) continue;
        tbb::parallel_for(
            tbb::blocked_range<std::uint64_t>(0, E.count, 2048), [&](const tbb::blocked_range<std::uint64_t>& r) {
                if (stop.load(std::memory_order_relaxed)) return;
                if (cancel && cancel->load(std::memory_order_relaxed)) {
                    stop = true;
                    return;
                }
                std::uint64_t col = 0, hit = 0;
                auto tally = [&](std::int64_t li, const int c[3], const float v[3], int bin) {
                    std::int64_t sum = 0;
                    for (int ch = 0; ch < 3; ++ch) {
                        const std::int64_t q = std::llround(double(v[ch]) * fp);
                        sum += q;
                        __atomic_fetch_add(&acc[size_t(li) * 3 + ch], q, __ATOMIC_RELAXED);
                    }
                    const size_t d = (size_t(c[2] >> 1) * ms.nd[1] + size_t(c[1] >> 1)) * ms.nd[0] + size_t(c[0] >> 1);
                    __atomic_fetch_add(&acc_dir[d * kMsBins + bin], sum, __ATOMIC_RELAXED);
                };
                for (std::uint64_t j = r.begin(); j != r.end(); ++j) {
                    const std::uint64_t i = E.begin + j;  // the photon's stream
                    Pcg32 rng(seed, i);
                    Vec3 X, w;
                    if (E.ground_part) {
                        // Onto the ground around the cloud: a ray that misses
                        // the grid's box lands on the disc and bounces up.
                        const double fu = std::fmod(s1 + a1 * double(j), 1.0), fv = std::fmod(s2 + a2 * double(j), 1.0);
                        X = E.P + E.e1 * (E.u0 + float(fu) * (E.u1 - E.u0)) + E.e2 * (E.v0 + float(fv) * (E.v1 - E.v0));
                        Vec3 pi = w2i.point(X);
                        const Vec3 di = w2i.vector(E.dir);
                        const float ov[3] = {pi.x, pi.y, pi.z}, dv[3] = {di.x, di.y, di.z};
                        float t0 = 0.f, t1 = 3.4e38f;
                        if (clip_box(ov, dv, glo, ghi, t0, t1)) continue;  // the main emitter's ray
                        Vec3 landing;
                        if (!ground_hit(W, X, E.dir, landing)) continue;
                        Vec3 wi;
                        const Vec3 fi =
                            E.L.shadow == light::ShadowGrid::Frustum ? E.L.frustum_lookup.to_index(landing) : Vec3{};
                        const float f = light_factor(E.L, landing, fi, wi);
                        if (!(f > 0.f)) continue;
                        const Vec3 up = cosine_up(rng);
                        pi = w2i.point(landing);
                        if (!enter_grid(G, pi, w2i.vector(up))) continue;
                        const Vec3 tint{E.tint.x * f * W.ground_albedo[0], E.tint.y * f * W.ground_albedo[1],
                                        E.tint.z * f * W.ground_albedo[2]};
                        auto unused = [](Vec3) { return 0.f; };  // lit from the start: no first collision
                        const int b = walk_photon(rho, w2i, G, W, pi, up, rng, unused, tally, tint, true);
                        if (b > 0) {
                            ++hit;
                            col += std::uint64_t(b);
                        }
                        continue;
                    }
                    if (E.distant) {
                        const double fu = std::fmod(s1 + a1 * double(j), 1.0), fv = std::fmod(s2 + a2 * double(j), 1.0);
                        X = C - E.dir * (2.f * R + 1.f) + E.e1 * (E.u0 + float(fu) * (E.u1 - E.u0)) +
                            E.e2 * (E.v0 + float(fv) * (E.v1 - E.v0));
                        w = E.dir;
                    } else {
                        X = E.P;
                    // 1 − cos θ uniform in [0, one_minus_cos]; sin θ from it
                    // without cancellation.
                        const double omc = double(rng.uniform()) * E.one_minus_cos;
                        const double cz = 1.0 - omc, sz = std::sqrt(std::max(0.0, omc * (2.0 - omc)));
                        const double phi = 2.0 * M_PI * double(rng.uniform());
                        w = normalize(E.axis * float(cz) + E.e1 * float(sz * std::cos(phi)) +
                                      E.e2 * float(sz * std::sin(phi)));
                    }
                    Vec3 p = w2i.point(X);
                    const Vec3 di = w2i.vector(w);
                    const float ov[3] = {p.x, p.y, p.z}, dv[3] = {di.x, di.y, di.z};
                    float t0 = 0.f, t1 = 3.4e38f;
                    if (!clip_box(ov, dv, glo, ghi, t0, t1)) continue;
                // Just inside the grid's box (its first cell, not on its face:
                // far from the cloud a nudge along t is below t's precision).
                    p = p + di * t0;
                    p.x = std::min(std::max(p.x, glo[0] + 1e-3f), ghi[0] - 1e-3f);
                    p.y = std::min(std::max(p.y, glo[1] + 1e-3f), ghi[1] - 1e-3f);
                    p.z = std::min(std::max(p.z, glo[2] + 1e-3f), ghi[2] - 1e-3f);
                    auto first = [&](Vec3 pi) {
                        const Vec3 Xw = i2w.point(pi);
                        const Vec3 fi =
                            E.L.shadow == light::ShadowGrid::Frustum ? E.L.frustum_lookup.to_index(Xw) : Vec3{};
                        Vec3 wi;
                        float f = light_factor(E.L, Xw, fi, wi);
                        if (!E.distant) {
                            const Vec3 d = Xw - E.P;
                            f *= float(double(dot(d, d)) / (E.q * E.gref));
                        }
                        return f;
                    };
                    const int b = walk_photon(rho, w2i, G, W, p, w, rng, first, tally, E.tint);
                    if (b > 0) {
                        ++hit;
                        col += std::uint64_t(b);
                    }
                }
                collisions.fetch_add(col, std::memory_order_relaxed);
                reached.fetch_add(hit, std::memory_order_relaxed);
            });
    }
    if (stop.load()) throw Error("cancelled");
    // M = φ / (4π I) = (gref / (N V)) Σ w ℓ (a group: gnorm, its lights'
    // areas folded into their tints).
    const double V = volume.grid->transform().voxelVolume() * cell * cell * cell;
    const double norm = gnorm / (double(N) * V) / fp;
    ms.data.resize(cells * 3);
    for (size_t i = 0; i < cells * 3; ++i) ms.data[i] = float(double(acc[i]) * norm);
    ms.dirs.resize(dcells * kMsBins);
    for (size_t i = 0; i < dcells * kMsBins; ++i) ms.dirs[i] = float(double(acc_dir[i]) * norm / 3.0);
    const QuantisedBins qb = quantise_bins(ms.dirs);
    ms.photons = N;
    ms.mean_bounces = reached.load() ? double(collisions.load()) / double(reached.load()) : 0.0;
    if (!path.empty()) {
        std::error_code ec;
        fs::create_directories(cache, ec);
        openvdb::GridPtrVec grids = ms.grids();
        grids[0]->insertMeta("cumulo_ms_key", openvdb::StringMetadata(to_hex(ms.key)));
        grids[0]->insertMeta("cumulo_ms_hash", openvdb::StringMetadata(to_hex(values_hash(ms))));
        grids[0]->insertMeta("cumulo_light", openvdb::StringMetadata(D.name));
        grids[0]->insertMeta("cumulo_ms_photons", openvdb::Int64Metadata(std::int64_t(N)));
        grids[0]->insertMeta("cumulo_ms_mean_bounces", openvdb::DoubleMetadata(ms.mean_bounces));
        if (group) grids[0]->insertMeta("cumulo_ms_lights", openvdb::Int64Metadata(std::int64_t(lights.size())));
        openvdb::GridCPtrVec out(grids.begin(), grids.end());
        // The bins first: an entry whose VDB is there has its bins too
        // (each file renamed into place when complete).
        write_bins(bins_path(path), ms, qb);
        io::write_vdb(path, out);
        ms.cache_path = path;
    }
    ms.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    return ms;
}

} // namespace

MsSource build_ms_source(const Volume& volume, const RenderLight& light, const RenderSettings& S,
                         const std::string& cache, const std::atomic<bool>* cancel)
{
    return trace_source(volume, {light}, S, cache, cancel);
}

MsSource build_ms_source(const Volume& volume, const std::vector<RenderLight>& lights, const RenderSettings& S,
                         const std::string& cache, const std::atomic<bool>* cancel)
{
    return trace_source(volume, lights, S, cache, cancel);
}

} // namespace cumulo::render
