/// @file renderer.cpp
/// @brief The frame loop: density and light views, TBB over tiles.
#include "cumulo/render/renderer.h"
#include "cumulo/error.h"
#include "cumulo/model/level_set.h"
#include "cumulo/render/kernels/march.h"
#include "cumulo/threads.h"

#include <tbb/blocked_range2d.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <cstring>
#include <cmath>
#include <set>
#include <sstream>

namespace cumulo::render {

namespace {

Vec3 v3(const double d[3]) { return {float(d[0]), float(d[1]), float(d[2])}; }

} // namespace

void validate_light(const light::LightDesc& L)
{
    const std::string w = "light '" + L.name + "': ";
    auto finite3 = [](const double* v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); };
    if (L.name.empty()) throw InputError("a light needs a name");
    if (!finite3(L.color) || L.color[0] < 0 || L.color[1] < 0 || L.color[2] < 0)
        throw InputError(w + "color must be finite and >= 0");
    if (!std::isfinite(L.intensity) || L.intensity < 0) throw InputError(w + "intensity must be finite and >= 0");
    if (!std::isfinite(L.dsm_k) || L.dsm_k < 0) throw InputError(w + "dsm_k must be finite and >= 0");
    if (!finite3(L.position)) throw InputError(w + "position must be finite");
    if (!finite3(L.direction)) throw InputError(w + "direction must be finite");
    if (L.type != light::LightType::Point) {
        const double l = std::sqrt(L.direction[0] * L.direction[0] + L.direction[1] * L.direction[1] +
                                   L.direction[2] * L.direction[2]);
        if (!(l > 0)) throw InputError(w + "direction must not be zero");
    }
    if (L.type == light::LightType::Spot &&
        (!(L.cone_degrees > 0 && L.cone_degrees < 179) || !(L.penumbra_degrees >= 0) ||
         L.penumbra_degrees > 0.5 * L.cone_degrees))
        throw InputError(w + "cone must be in (0, 179) degrees and penumbra in [0, cone/2]");
    if (L.shadow == light::ShadowGrid::Box && L.box_voxel_size < 0)
        throw InputError(w + "box_voxel_size must be > 0 (or 0 for automatic)");
}

io::Image render(const Volume& volume, const Camera& camera, const std::vector<RenderLight>& lights,
                 const RenderSettings& S, RenderControl* control, RenderStats* stats, io::DeepImage* deep)
{
    const auto t_start = std::chrono::steady_clock::now();
    if (lights.size() > size_t(PixelResult::kMaxLights))
        throw InputError("at most 32 lights per render");
    std::set<std::string> names;
    for (const auto& l : lights) {
        validate_light(l.desc);
        if (!names.insert(l.desc.name).second) throw InputError("two lights are named '" + l.desc.name + "'");
        if (l.desc.name == "R" || l.desc.name == "G" || l.desc.name == "B" || l.desc.name == "A" || l.desc.name == "Z")
            throw InputError("light name '" + l.desc.name + "' would clash with a beauty channel");
    }
    auto positive = [](double v, const char* f) {
        if (!(v > 0.0) || !std::isfinite(v)) throw InputError(std::string("render setting ") + f + " must be > 0");
    };
    const double step = S.step_world > 0.0 ? S.step_world : S.step_voxels * volume.voxel_size;
    positive(step, "step");
    if (step < 0.01 * volume.voxel_size) throw InputError("render setting step is below 1/100 voxel");
    positive(S.K, "K");
    positive(S.density_scale, "density_scale");
    if (!(S.cutoff >= 0.0 && S.cutoff < 1.0)) throw InputError("render setting cutoff must be in [0, 1)");
    if (!(S.phase_g > -1.0 && S.phase_g < 1.0)) throw InputError("render setting phase_g must be in (-1, 1)");
    for (int c = 0; c < 3; ++c)
        if (!(S.material[c] >= 0.0) || !std::isfinite(S.material[c])) throw InputError("render setting color must be >= 0");
    if (S.tile < 1 || S.tile > 1024) throw InputError("render setting tile must be 1..1024");

    std::vector<std::string> channels = {"R", "G", "B", "A"};
    for (const auto& l : lights)
        for (const char* c : {".R", ".G", ".B"}) channels.push_back(l.desc.name + c);
    channels.push_back("Z");
    model::check_memory(double(camera.width) * camera.height * channels.size() * 4.0 * 1.2,
                        "an image of " + std::to_string(camera.width) + "x" + std::to_string(camera.height),
                        "lower the image resolution");

    // The views the kernel reads.
    DensityView dv;
    dv.bricks = volume.view();
    dv.world_to_index = volume.world_to_index;
    const openvdb::CoordBBox ib = volume.grid->evalActiveVoxelBoundingBox();
    for (int a = 0; a < 3; ++a) {
        dv.lo[a] = float(ib.min()[a]) - 1.f;
        dv.hi[a] = float(ib.max()[a]) + 1.f;
    }
    std::vector<LightView> views(lights.size());
    for (size_t i = 0; i < lights.size(); ++i) {
        const light::LightDesc& D = lights[i].desc;
        LightView& L = views[i];
        L.type = D.type == light::LightType::Distant ? LightView::Distant
                 : D.type == light::LightType::Spot  ? LightView::Spot : LightView::Point;
        const float I = float(D.intensity);
        L.radiance = {I * float(D.color[0] * S.material[0]), I * float(D.color[1] * S.material[1]),
                      I * float(D.color[2] * S.material[2])};
        L.dir = normalize(v3(D.direction));
        L.pos = v3(D.position);
        if (D.type == light::LightType::Spot) {
            L.cos_outer = float(std::cos(0.5 * D.cone_degrees * M_PI / 180.0));
            L.cos_inner = float(std::cos((0.5 * D.cone_degrees - D.penumbra_degrees) * M_PI / 180.0));
            if (L.cos_inner <= L.cos_outer) L.cos_inner = L.cos_outer + 1e-6f;
        }
        L.decay = int(D.decay);
        L.k_dsm = float(D.dsm_k);
        const light::DeepShadowMap* dsm = lights[i].dsm;
        if (D.shadow != light::ShadowGrid::None) {
            if (!dsm || !dsm->bricks) throw InputError("light '" + D.name + "': its shadow map was not built");
            L.dsm = dsm->bricks->view;
            if (dsm->kind == light::ShadowGrid::Frustum) { L.shadow = LightView::Frustum; L.frustum = dsm->frustum; L.frustum_lookup = light::FrustumLookup(dsm->frustum); }
            else { L.shadow = LightView::Box; L.box = dsm->world_to_index; }
        }
        if (const io::Gobo* g = lights[i].gobo) {
            L.gobo = g->data.data();
            L.gobo_w = g->width;
            L.gobo_h = g->height;
            if (L.shadow == LightView::Frustum) {
                L.gobo_mode = LightView::NearPlane;
            } else {
                L.gobo_mode = LightView::WorldPlane;
                const Vec3 n = normalize(v3(D.gobo_normal));
                Vec3 up = v3(D.gobo_up);
                up = normalize(up - n * dot(up, n));
                if (length(n) == 0.f || length(up) == 0.f)
                    throw InputError("light '" + D.name + "': gobo plane needs a normal and an up not parallel to it");
                const Vec3 right = normalize(cross(up, n));
                L.plane_point = v3(D.gobo_point);
                L.plane_n = n;
                L.plane_u = right * float(1.0 / D.gobo_size[0]);
                L.plane_v = up * float(1.0 / D.gobo_size[1]);
            }
        }
    }
    // Box lights sharing one map and brick layout are packed (kPack per
    // voxel): one lookup serves them all (march.h, packed_depths).
    std::vector<std::vector<float>> packs, pack_ks;
    packs.reserve(views.size());
    pack_ks.reserve(views.size());
    {
        auto same_layout = [](const LightView& a, const LightView& b) {
            if (std::memcmp(&a.box, &b.box, sizeof(Affine)) != 0) return false;
            for (int k = 0; k < 3; ++k)
                if (a.dsm.c0[k] != b.dsm.c0[k] || a.dsm.n[k] != b.dsm.n[k]) return false;
            const size_t cells = size_t(a.dsm.n[0]) * size_t(a.dsm.n[1]) * size_t(a.dsm.n[2]);
            return a.dsm.index == b.dsm.index ||
                   std::memcmp(a.dsm.index, b.dsm.index, cells * sizeof(std::int32_t)) == 0;
        };
        std::vector<bool> taken(views.size(), false);
        for (size_t i = 0; i < views.size(); ++i) {
            if (views[i].shadow != LightView::Box || taken[i]) continue;
            std::vector<size_t> members = {i};
            for (size_t j = i + 1; j < views.size() && members.size() < size_t(kPack); ++j)
                if (views[j].shadow == LightView::Box && !taken[j] && same_layout(views[i], views[j]))
                    members.push_back(j);
            if (members.size() < 2) continue;
            const size_t nvals = lights[i].dsm->bricks->data.size();
            if (double(nvals) * kPack * 4.0 > 256.0 * 1024 * 1024) continue;  // keep packs small
            std::vector<float> packed(nvals * kPack, 0.f);
            for (size_t g = 0; g < members.size(); ++g) {
                const auto& src = lights[members[g]].dsm->bricks->data;
                if (src.size() != nvals) { packed.clear(); break; }
                for (size_t v = 0; v < nvals; ++v) packed[v * kPack + g] = src[v];
            }
            if (packed.empty()) continue;
            packs.push_back(std::move(packed));
            // Shadow only (isotropic phase, no cone, decay or gobo): the
            // pack's sums are formed in its lookup pass.
            bool plain = S.phase_g == 0.0;
            std::vector<float> ks(kPack, 0.f);
            for (size_t g = 0; g < members.size(); ++g) {
                const LightView& V = views[members[g]];
                plain = plain && V.type != LightView::Spot && V.decay == 0 && V.gobo_mode == LightView::NoGobo;
                ks[g] = V.k_dsm;
            }
            pack_ks.push_back(std::move(ks));
            for (size_t g = 0; g < members.size(); ++g) {
                taken[members[g]] = true;
                views[members[g]].packed = packs.back().data();
                views[members[g]].pack_slot = int(g);
                views[members[g]].pack_k = plain ? pack_ks.back().data() : nullptr;
            }
        }
    }
    MarchParams P;
    P.step = float(step);
    P.K = float(S.K);
    P.density_scale = float(S.density_scale);
    P.cutoff = float(S.cutoff);
    P.phase_g = float(S.phase_g);
    P.seed = S.seed;
    P.jitter = S.jitter;

    DeepParams DP;
    DP.enabled = deep != nullptr;
    DP.per_light = S.deep_per_light;
    DP.max_alpha = float(S.deep_max_alpha);
    DP.max_steps = S.deep_max_steps;
    if (DP.enabled && (!(DP.max_alpha > 0.f && DP.max_alpha <= 0.9f) || DP.max_steps < 1))
        throw InputError("deep settings: max_alpha must be in (0, 0.9] and max_steps >= 1");

    // Every value of every pixel is written by the march below (in
    // parallel, where its pages are first touched).
    io::Image img(camera.width, camera.height, channels, /*zero=*/false);
    const int nl = int(lights.size());
    const int nc = img.channel_count();
    const int tile = S.tile;
    const int tx = (camera.width + tile - 1) / tile, ty = (camera.height + tile - 1) / tile;
    if (control) { control->tiles_total = tx * ty; control->tiles_done = 0; }
    struct Counters { std::uint64_t samples = 0, lookups = 0; };
    tbb::enumerable_thread_specific<Counters> counters;
    // Deep samples per tile (pixel order inside), stitched in pixel order below.
    struct TileDeep { std::vector<float> data; std::vector<std::uint32_t> counts; };
    std::vector<TileDeep> tile_deep(DP.enabled ? size_t(tx) * ty : 0);
    tbb::parallel_for(tbb::blocked_range2d<int>(0, ty, 1, 0, tx, 1), [&](const tbb::blocked_range2d<int>& r) {
        PixelResult px;
        Counters& cnt = counters.local();
        for (int by = r.rows().begin(); by != r.rows().end(); ++by)
            for (int bx = r.cols().begin(); bx != r.cols().end(); ++bx) {
                if (control && control->cancel.load(std::memory_order_relaxed)) return;
                const int x1 = std::min(camera.width, (bx + 1) * tile), y1 = std::min(camera.height, (by + 1) * tile);
                TileDeep* td = DP.enabled ? &tile_deep[size_t(by) * tx + bx] : nullptr;
                DeepSink sink;
                if (td) sink.out = &td->data;
                for (int y = by * tile; y < y1; ++y)
                    for (int x = bx * tile; x < x1; ++x) {
                        px.samples = px.lookups = 0;
                        sink.count = 0;
                        march_ray(camera, dv, views.data(), nl, P, x, y, px,
                                  td ? &DP : nullptr, td ? &sink : nullptr);
                        if (td) td->counts.push_back(std::uint32_t(sink.count));
                        float* o = &img.data[(size_t(y) * camera.width + x) * nc];
                        float R = 0.f, G = 0.f, B = 0.f;
                        for (int l = 0; l < nl; ++l) {
                            o[4 + 3 * l] = px.light[l].x;
                            o[5 + 3 * l] = px.light[l].y;
                            o[6 + 3 * l] = px.light[l].z;
                            R += px.light[l].x; G += px.light[l].y; B += px.light[l].z;
                        }
                        o[0] = R; o[1] = G; o[2] = B; o[3] = px.alpha;
                        o[nc - 1] = px.depth;
                        cnt.samples += px.samples;
                        cnt.lookups += px.lookups;
                    }
                if (control) control->tiles_done.fetch_add(1, std::memory_order_relaxed);
            }
    });
    if (control && control->cancel.load()) throw Error("cancelled");
    if (deep) {
        deep->width = camera.width;
        deep->height = camera.height;
        deep->channels = {"R", "G", "B", "A", "Z", "ZBack"};
        if (DP.per_light)
            for (const auto& l : lights)
                for (const char* c : {".R", ".G", ".B"}) deep->channels.push_back(l.desc.name + c);
        const size_t dnc = deep->channels.size(), npix = size_t(camera.width) * camera.height;
        deep->count.assign(npix, 0);
        deep->offset.assign(npix, 0);
        // Tiles hold their pixels row by row; map them back to the image.
        std::vector<const float*> first(npix, nullptr);
        for (int by = 0; by < ty; ++by)
            for (int bx = 0; bx < tx; ++bx) {
                const TileDeep& td = tile_deep[size_t(by) * tx + bx];
                const float* p = td.data.data();
                size_t k = 0;
                const int x1 = std::min(camera.width, (bx + 1) * tile), y1 = std::min(camera.height, (by + 1) * tile);
                for (int y = by * tile; y < y1; ++y)
                    for (int x = bx * tile; x < x1; ++x, ++k) {
                        const size_t pix = size_t(y) * camera.width + x;
                        deep->count[pix] = td.counts[k];
                        first[pix] = p;
                        p += size_t(td.counts[k]) * dnc;
                    }
            }
        std::uint64_t total = 0;
        for (size_t i = 0; i < npix; ++i) { deep->offset[i] = std::uint32_t(total); total += deep->count[i]; }
        if (total > 0xffffffffull) throw InputError("deep image has more than 4 billion samples");
        deep->data.resize(total * dnc);
        for (size_t i = 0; i < npix; ++i)
            if (deep->count[i])
                std::copy(first[i], first[i] + size_t(deep->count[i]) * dnc, deep->data.begin() + size_t(deep->offset[i]) * dnc);
    }
    if (stats) {
        stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
        stats->density_lookups = stats->dsm_lookups = 0;
        for (const Counters& c : counters) { stats->density_lookups += c.samples; stats->dsm_lookups += c.lookups; }
        stats->threads = allowed_threads();
    }
    return img;
}

} // namespace cumulo::render
