// The path tracer: next-event estimation with multiple importance sampling, Russian roulette,
// Beer-Lambert absorption in glass volumes; and Renderer, which runs it over tiles on a pool.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <ctime>
#include <mutex>

#include "core/detmath.h"
#include "core/edge_sums.h"
#include "render/photon_map.h"
#include "render/render.h"
#include "render/render_scene.h"
#include "render/sampler.h"

namespace yafrid {

namespace {

constexpr int kTileSize = 16;
constexpr int kRouletteDepth = 3;
constexpr SplatWeights kOwnPixelOnly = {{0.0f, 1.0f, 0.0f}};

struct RayCounts {
    uint64_t camera = 0, bounce = 0, shadow = 0;
};

// A ray origin just off the surface, on the side that `dir` leaves towards.
Vec3f offset_origin(const SurfaceHit& hit, const Vec3f& dir) {
    return offset_ray_origin(hit.p, dot(dir, hit.ng) > 0 ? hit.ng : -hit.ng);
}

// CPU time of the calling thread: a pixel's cost should not include time the thread spent
// preempted by other work on the machine.
double thread_cpu_micros() {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return double(ts.tv_sec) * 1e6 + double(ts.tv_nsec) * 1e-3;
}

// A cheap clock for the analysis' per-pixel times. The thread CPU clock is a system call (about
// 0.35 us here): read around every pixel, it and what it does to the caches made a 4-sample
// pixel's time some 15-20 % longer than the same samples cost in a render. The monotonic clock is
// read in user space; a tile's pixel times are then scaled to the tile's thread CPU time, so time
// the thread spent preempted counts for none of them.
double monotonic_micros() {
    return double(std::chrono::duration_cast<std::chrono::nanoseconds>(
                      std::chrono::steady_clock::now().time_since_epoch())
                      .count()) *
           1e-3;
}

Rgb exp_rgb(const Rgb& v) { return {det::exp(v.x), det::exp(v.y), det::exp(v.z)}; }

// One path's radiance estimate. With a caustic photon map, light that reaches a rough surface
// (one with a diffuse or glossy part that is not sharp) through one or more caustic bounces
// (L S+ D, S a delta lobe or a sharp BSDF) comes from the map at every rough surface of the path,
// and those paths are not counted again here: not when the path hits such a light through
// caustic bounces after a rough one, nor by light sampling at a sharp surface after a rough
// bounce. The map at the later surfaces matters as much as at the first: the sharp reflections
// of a point light in near-mirror metal, seen on a wall lit through the floor, were this
// scene's worst fireflies (bench/RESULTS.md).
Rgb trace_path(const RenderScene& scene, const RenderSettings& s, Ray ray, PixelSampler& sampler,
               RayCounts& counts, const PhotonMap* caustics) {
    Rgb L(0.0f), beta(1.0f);
    bool specular = true;        // the last bounce sampled a delta lobe (or there was none)
    bool caustic_bounce = true;  // the last bounce was a caustic one (delta lobe or sharp BSDF)
    int rough_bounces = 0;       // other bounces so far (every one after the last is caustic)
    float prev_pdf = 0;
    Vec3f prev_p;
    Rgb sigma_inside(0.0f);  // absorption of the volume the ray travels in
    // Product of eta^2 over refractions: radiance scaling that Russian roulette should ignore.
    float eta_scale = 1;
    // Without light sampling, paths that hit lights keep their full weight.
    const bool nee = s.light_samples > 0 && scene.light_count() > 0;
    const float inv_light_samples = 1.0f / float(std::max(s.light_samples, 1));
    for (int depth = 0;; ++depth) {
        SurfaceHit hit;
        bool found = scene.intersect(ray, &hit);
        if (depth == 0)
            ++counts.camera;
        else
            ++counts.bounce;
        if (!found) {
            if (scene.has_environment()) {
                Rgb le = scene.environment(ray.d);
                if (specular || !nee) {
                    L += beta * le;
                } else {
                    L += beta * le * power_heuristic(prev_pdf, scene.light_pdf_environment(ray.d));
                }
            }
            break;
        }
        if (!is_black(sigma_inside)) beta *= exp_rgb(sigma_inside * -hit.t);
        Vec3f wo = -ray.d;
        Rgb le = scene.emitted(hit, wo);
        // The map holds this light: a rough bounce, then caustic ones to a light that shoots
        // photons.
        if (caustics && caustic_bounce && rough_bounces > 0 && scene.emits_photons(hit))
            le = Rgb(0.0f);
        if (!is_black(le)) {
            if (specular || !nee) {
                L += beta * le;
            } else {
                L += beta * le * power_heuristic(prev_pdf, scene.light_pdf_hit(prev_p, hit));
            }
        }
        if (depth >= s.max_depth) break;

        ShadingPoint sp = scene.shade(hit, wo);
        Vec3f wo_local = sp.frame.to_local(wo);
        float wo_side = dot(wo, hit.ng);
        const bool sharp = sp.bsdf.is_sharp();
        if (caustics && sp.bsdf.has_non_delta() && !sharp) {
            const Vec3f n = wo_side >= 0 ? hit.ng : -hit.ng;
            L += beta * caustics->estimate(hit.p, n, sp.bsdf, sp.frame, wo_local);
        }

        // Next-event estimation. At a sharp surface after a rough bounce, the lights that shoot
        // photons are the map's.
        const bool map_lights = caustics && sharp && rough_bounces > 0;
        if (nee && sp.bsdf.has_non_delta()) {
            // One block of dimensions for all of the vertex's light samples (sampler.h).
            const uint32_t block = sampler.reserve(3);
            const uint32_t first = sampler.index() * uint32_t(s.light_samples);
            for (int i = 0; i < s.light_samples; ++i) {
                float u_select = sampler.get_1d_at(block, first + uint32_t(i));
                Vec2f u_light = sampler.get_2d_at(block + 1, first + uint32_t(i));
                LightSample ls;
                if (!scene.sample_light(hit.p, u_select, u_light, &ls)) continue;
                if (map_lights && ls.photons) continue;
                Vec3f wi_local = sp.frame.to_local(ls.wi);
                // The shading and geometric normals must agree on the side of wi.
                bool geo_reflect = (dot(ls.wi, hit.ng) > 0) == (wo_side > 0);
                bool sh_reflect = (wi_local.z > 0) == (wo_local.z > 0);
                if (geo_reflect != sh_reflect) continue;
                Rgb f = sp.bsdf.eval(wo_local, wi_local);
                if (is_black(f)) continue;
                Ray shadow;
                shadow.o = offset_origin(hit, ls.wi);
                shadow.d = ls.wi;
                shadow.tmax = std::isinf(ls.dist) ? kInfinity : ls.dist * 0.9999f;
                ++counts.shadow;
                if (scene.occluded(shadow)) continue;
                float w =
                    ls.delta ? 1.0f : power_heuristic(ls.pdf, sp.bsdf.pdf(wo_local, wi_local));
                L += beta * f * ls.li * (std::abs(wi_local.z) * w / ls.pdf * inv_light_samples);
            }
        }

        // Continue the path by sampling the BSDF.
        float u_lobe = sampler.get_1d();
        Vec2f u_dir = sampler.get_2d();
        std::optional<BsdfSample> bs = sp.bsdf.sample(wo_local, u_lobe, u_dir);
        if (!bs || bs->pdf <= 0 || is_black(bs->f)) break;
        Vec3f wi = sp.frame.to_world(bs->wi);
        // A diffuse or glossy direction that the shading normal allows but the geometry does not
        // would go through the surface; a specular one is kept (its direction is exact, and
        // dropping it would lose energy at the grazing edges of smooth glass and mirrors).
        bool geo_reflect = (dot(wi, hit.ng) > 0) == (wo_side > 0);
        bool sh_reflect = (bs->wi.z > 0) == (wo_local.z > 0);
        if (geo_reflect != sh_reflect && !bs->delta) break;
        beta *= bs->f * (std::abs(bs->wi.z) / bs->pdf);
        if (!is_finite(beta)) break;
        specular = bs->delta;
        caustic_bounce = bs->delta || sharp;
        if (!caustic_bounce) ++rough_bounces;
        prev_pdf = bs->pdf;
        prev_p = hit.p;
        if (bs->transmission && sp.has_volume) {
            // Entering the volume if we leave against the outward normal.
            sigma_inside = dot(wi, hit.ng) < 0 ? sp.sigma_a : Rgb(0.0f);
        } else if (bs->transmission) {
            sigma_inside = Rgb(0.0f);
        }
        if (bs->transmission) eta_scale *= bs->eta * bs->eta;
        // Russian roulette: a path survives with probability sqrt(throughput) (as Cycles does),
        // not the throughput itself (pbrt-v4): in the Cornell box that cuts the relMSE at 64 spp
        // by 25 % for 8 % more rays (bench/RESULTS.md). Lossless paths are never cut (max_depth
        // bounds them).
        float rr_throughput = max_component(beta) * eta_scale;
        if (depth + 1 >= kRouletteDepth && rr_throughput < 1) {
            float q = std::max(0.0f, 1 - std::sqrt(rr_throughput));
            if (sampler.get_1d() < q) break;
            beta *= 1 / (1 - q);
        }
        ray.o = offset_origin(hit, wi);
        ray.d = wi;
        ray.tmax = kInfinity;
    }
    return L;
}

}  // namespace

Renderer::Renderer(std::unique_ptr<RenderScene> scene) : scene_(std::move(scene)) {}
Renderer::~Renderer() = default;

Result<std::unique_ptr<Renderer>> Renderer::create(const SceneDesc& scene,
                                                   const SceneOptions& options) {
    auto built = RenderScene::build(scene, options);
    if (!built.ok()) return built.error();
    return std::unique_ptr<Renderer>(new Renderer(std::move(built.value())));
}

size_t Renderer::triangle_count() const { return scene_->triangle_count(); }
size_t Renderer::stored_triangle_count() const { return scene_->stored_triangle_count(); }
size_t Renderer::instance_count() const { return scene_->instance_count(); }
size_t Renderer::light_count() const { return scene_->light_count(); }

Result<std::shared_ptr<const PhotonMap>> Renderer::photon_map(const RenderSettings& s,
                                                              double* seconds) const {
    if (seconds) *seconds = 0;
    std::lock_guard<std::mutex> lock(photon_mutex_);
    const int depth = s.photon_depth >= 0 ? s.photon_depth : s.max_depth;
    const std::array<int64_t, 5> key = {s.photons,
                                        int64_t(std::bit_cast<uint32_t>(s.photon_radius)),
                                        int64_t(s.seed), s.frame, depth};
    if (photon_map_ && key == photon_key_) return photon_map_;
    PhotonMapSettings ps;
    ps.photons = s.photons;
    ps.radius = s.photon_radius;
    ps.seed = s.seed;
    ps.frame = s.frame;
    ps.max_depth = depth;
    auto start = std::chrono::steady_clock::now();
    auto built = PhotonMap::build(*scene_, ps, s.threads);
    if (!built.ok()) return built.error();
    photon_map_ = std::make_shared<const PhotonMap>(std::move(built.value()));
    photon_key_ = key;
    if (seconds)
        *seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return photon_map_;
}

std::shared_ptr<const PhotonMap> Renderer::photon_map_in_use() const {
    std::lock_guard<std::mutex> lock(photon_mutex_);
    return photon_map_;
}

Status Renderer::use_photon_map(std::shared_ptr<const PhotonMap> map) const {
    const PhotonMapSettings& ps = map->settings();
    const float radius =
        ps.radius > 0 ? ps.radius : PhotonMap::automatic_radius(*scene_, ps.photons);
    if (map->radius() != radius)
        return make_error(ErrorCode::kInvalidArgument,
                          "photon map: radius {} is not this scene's ({} for {} photons)",
                          map->radius(), radius, ps.photons);
    std::lock_guard<std::mutex> lock(photon_mutex_);
    photon_key_ = {ps.photons, int64_t(std::bit_cast<uint32_t>(ps.radius)), int64_t(ps.seed),
                   ps.frame, ps.max_depth};
    photon_map_ = std::move(map);
    return {};
}

Result<Image> Renderer::render(const RenderSettings& s, const Region& region_in, RenderStats* stats,
                               const ProgressCallback& progress, const std::atomic<bool>* cancel,
                               Image* analysis, const TileCallback& on_tile,
                               EdgeSums* edge_sums) const {
    if (s.width <= 0 || s.height <= 0) {
        return make_error(ErrorCode::kInvalidArgument, "image size {}x{} is not positive", s.width,
                          s.height);
    }
    if (s.spp <= 0) return make_error(ErrorCode::kInvalidArgument, "spp must be at least 1");
    if (s.max_depth < 0) return make_error(ErrorCode::kInvalidArgument, "max depth is negative");
    if (s.light_samples < 0)
        return make_error(ErrorCode::kInvalidArgument, "light samples is negative");
    Region region = region_in.empty() ? Region{0, 0, s.width, s.height} : region_in;
    if (region.x0 < 0 || region.y0 < 0 || region.x1 > s.width || region.y1 > s.height) {
        return make_error(ErrorCode::kInvalidArgument, "region {} lies outside the {}x{} frame",
                          region.to_string(), s.width, s.height);
    }
    std::shared_ptr<const PhotonMap> caustics;
    double photon_seconds = 0;
    if (s.photons > 0) {
        auto map = photon_map(s, &photon_seconds);
        if (!map.ok()) return map.error();
        caustics = std::move(map.value());
    } else if (s.photons < 0 || !std::isfinite(s.photon_radius) || s.photon_radius < 0) {
        return make_error(ErrorCode::kInvalidArgument,
                          "photons and photon radius must not be "
                          "negative");
    }
    Image image(region.width(), region.height());
    if (analysis) *analysis = Image(region.width(), region.height());
    // Splatted, samples count in the 3 x 3 pixels around them (sampling.h), so the pixels traced
    // are the region's and, inside the frame, a ring of one more around it (importance sampled,
    // a sample counts in its own pixel: no ring, and a tile needs no other). They are traced in
    // tiles of the frame's 16-pixel grid; every tile sums its samples' weighted light and weights
    // into a buffer over its pixels and the ring around them. A pixel is the sum of the buffers of
    // the tiles around it, taken in the grid's order: each buffer sums the same samples in the same
    // order whatever the region, so a pixel is the same bits in any region and on any thread
    // count. A tile's pixels are made once the tiles around it are traced, and its buffer is let
    // go once the tiles around it are made. The sums are fixed point (core/edge_sums.h): integers,
    // which a tile of the grid that traces only its own pixels can hand in for its edges, to be
    // added to its neighbours' in any order.
    const bool splat = s.pixel_filter == PixelFilter::kSplat;
    const int reach = splat ? 1 : 0;  // how far a sample's light reaches, in pixels (and tiles)
    const Region traced =
        edge_sums ? region : traced_region(region, s.width, s.height, s.pixel_filter);
    if (edge_sums) *edge_sums = EdgeSums(region, s.width, s.height);
    std::mutex edge_mutex;
    const int tx0 = traced.x0 / kTileSize, ty0 = traced.y0 / kTileSize;
    const int tiles_x = (traced.x1 + kTileSize - 1) / kTileSize - tx0,
              tiles_y = (traced.y1 + kTileSize - 1) / kTileSize - ty0;
    const int count = tiles_x * tiles_y;
    struct TileState {
        Region cell;     // the grid cell, in the frame
        Region sources;  // the pixels it traces: cell ∩ traced
        Region target;   // the pixels it makes: cell ∩ region (maybe empty)
        Region buffer;   // the pixels its samples reach: cell grown by one, in the frame
        std::vector<FixedPixel> sums;  // per buffer pixel: light (3) and weight
        std::atomic<int> untraced{0};  // tiles around it (itself too) not traced yet
        std::atomic<int> readers{0};   // tiles around it (itself too) not made yet
    };
    std::vector<TileState> tiles(static_cast<size_t>(count));
    auto tile_at = [&](int i, int j) -> TileState* {  // grid column i, row j (relative)
        return i < 0 || j < 0 || i >= tiles_x || j >= tiles_y ? nullptr
                                                              : &tiles[size_t(j * tiles_x + i)];
    };
    int targets = 0;
    for (int j = 0; j < tiles_y; ++j) {
        for (int i = 0; i < tiles_x; ++i) {
            TileState& t = *tile_at(i, j);
            const int cx = (tx0 + i) * kTileSize, cy = (ty0 + j) * kTileSize;
            t.cell = intersect_regions({cx, cy, cx + kTileSize, cy + kTileSize},
                                       {0, 0, s.width, s.height});
            t.sources = intersect_regions(t.cell, traced);
            t.target = intersect_regions(t.cell, region);
            t.buffer = grow_region(t.cell, reach, s.width, s.height);
            if (!t.target.empty()) ++targets;
        }
    }
    for (int j = 0; j < tiles_y; ++j) {
        for (int i = 0; i < tiles_x; ++i) {
            TileState& t = *tile_at(i, j);
            for (int dj = -reach; dj <= reach; ++dj) {
                for (int di = -reach; di <= reach; ++di) {
                    TileState* n = tile_at(i + di, j + dj);
                    if (!n) continue;
                    if (!t.target.empty()) t.untraced.fetch_add(1, std::memory_order_relaxed);
                    if (!n->target.empty()) t.readers.fetch_add(1, std::memory_order_relaxed);
                }
            }
        }
    }
    std::atomic<int> done{0};
    std::atomic<uint64_t> camera_rays{0}, bounce_rays{0}, shadow_rays{0};
    std::atomic<bool> cancelled{false};
    std::mutex progress_mutex;
    const RenderScene& scene = *scene_;
    auto start = std::chrono::steady_clock::now();

    auto release = [&](TileState& t) {
        if (t.readers.fetch_sub(1, std::memory_order_acq_rel) == 1)
            std::vector<FixedPixel>().swap(t.sums);
    };
    // Makes the pixels of tile (i, j) from the buffers around it, once all of them are traced.
    auto make_tile = [&](int i, int j) {
        TileState& t = *tile_at(i, j);
        for (int y = t.target.y0; y < t.target.y1; ++y) {
            for (int x = t.target.x0; x < t.target.x1; ++x) {
                FixedPixel sum;
                for (int dj = -reach; dj <= reach; ++dj) {
                    for (int di = -reach; di <= reach; ++di) {
                        const TileState* n = tile_at(i + di, j + dj);
                        if (!n || !n->buffer.contains(x, y)) continue;
                        sum += n->sums[size_t(y - n->buffer.y0) * size_t(n->buffer.width()) +
                                       size_t(x - n->buffer.x0)];
                    }
                }
                // A pixel's own samples always weigh (the window is positive over its pixel):
                // none counts only where every sample around it was dropped.
                image.at(x - region.x0, y - region.y0) = pixel_from_sums(sum);
            }
        }
        for (int dj = -reach; dj <= reach; ++dj)
            for (int di = -reach; di <= reach; ++di)
                if (TileState* n = tile_at(i + di, j + dj)) release(*n);
        if (progress || on_tile) {
            std::lock_guard<std::mutex> lock(progress_mutex);
            if (on_tile) on_tile(t.target, image);
            if (progress) progress(++done, targets);  // under the lock, so reports arrive in order
        }
    };

    auto trace_tile = [&](int tile) {
        if (cancel && cancel->load(std::memory_order_relaxed)) {
            cancelled = true;
            return;
        }
        const int ti = tile % tiles_x, tj = tile / tiles_x;
        TileState& t = tiles[size_t(tile)];
        t.sums.assign(size_t(t.buffer.area()), FixedPixel{});
        const size_t stride = size_t(t.buffer.width());
        RayCounts counts;
        const double tile_cpu_start = analysis ? thread_cpu_micros() : 0.0;
        double tile_pixel_micros = 0;
        for (int y = t.sources.y0; y < t.sources.y1; ++y) {
            for (int x = t.sources.x0; x < t.sources.x1; ++x) {
                PixelSampler sampler(x, y, uint32_t(s.frame), s.seed);
                uint64_t rays_before = counts.camera + counts.bounce + counts.shadow;
                double pixel_start = analysis ? monotonic_micros() : 0.0;
                double lum_sum = 0, lum_sq = 0;
                // The pixels this one's samples reach (3 x 3 when splatted), in the frame.
                const int bx0 = x > 0 ? -reach : 0, bx1 = x + 1 < s.width ? reach : 0;
                const int by0 = y > 0 ? -reach : 0, by1 = y + 1 < s.height ? reach : 0;
                // This pixel's samples' light and weights for each pixel they reach, summed in
                // sample order: whichever unit traces the pixel, it traces all of its samples in
                // that order, so these are the same bits in every unit. Only the sums of the
                // pixels around a pixel come from several units: those are fixed point.
                double acc[3][3][4] = {};
                for (int i = 0; i < s.spp; ++i) {
                    sampler.start_sample(uint32_t(i));
                    const Vec2f u = sampler.get_2d();
                    const Vec2f at =
                        splat ? u : Vec2f(0.5f, 0.5f) + sample_blackman_harris_filter(u);
                    Ray ray = scene.camera_ray(float(x) + at.x, float(y) + at.y, s.width, s.height);
                    Rgb l = trace_path(scene, s, ray, sampler, counts, caustics.get());
                    // A non-finite sample would poison the pixels: drop it (it is a bug or an
                    // overflow, never light).
                    if (!is_finite(l)) continue;
                    // Importance sampled, a sample weighs 1 in its own pixel (w[1]).
                    const SplatWeights wx = splat ? blackman_harris_splat(u.x) : kOwnPixelOnly;
                    const SplatWeights wy = splat ? blackman_harris_splat(u.y) : kOwnPixelOnly;
                    for (int dy = by0; dy <= by1; ++dy) {
                        for (int dx = bx0; dx <= bx1; ++dx) {
                            const double w = double(wy.w[dy + 1]) * double(wx.w[dx + 1]);
                            double* v = acc[dy + 1][dx + 1];
                            v[0] += w * l.x;
                            v[1] += w * l.y;
                            v[2] += w * l.z;
                            v[3] += w;
                        }
                    }
                    // The noise as displayed: a sample brighter than white shows as white, and
                    // the pre-render's few samples must not let one firefly decide a zone.
                    double lum = std::clamp(double(luminance(l)), 0.0, 1.0);
                    lum_sum += lum;
                    lum_sq += lum * lum;
                }
                FixedPixel* base =
                    &t.sums[size_t(y - t.buffer.y0) * stride + size_t(x - t.buffer.x0)];
                for (int dy = by0; dy <= by1; ++dy) {
                    FixedPixel* row = base + ptrdiff_t(dy) * ptrdiff_t(stride);
                    for (int dx = bx0; dx <= bx1; ++dx)
                        for (int c = 0; c < 4; ++c)
                            row[dx].v[c] += to_fixed(acc[dy + 1][dx + 1][c]);
                }
                if (analysis) {
                    double micros = std::max(0.0, monotonic_micros() - pixel_start);
                    tile_pixel_micros += micros;
                    if (!region.contains(x, y)) continue;  // the ring's: not the region's cost
                    double rays =
                        double(counts.camera + counts.bounce + counts.shadow - rays_before);
                    double mean = lum_sum / s.spp;
                    double var =
                        s.spp > 1 ? std::max(0.0, (lum_sq - lum_sum * mean) / (s.spp - 1)) : 0.0;
                    // Relative, as the benchmarks' relMSE weighs errors.
                    var /= mean * mean + kRelMseFloor;
                    analysis->at(x - region.x0, y - region.y0) =
                        Rgb(float(micros), float(rays), float(var));
                }
            }
        }
        if (analysis && tile_pixel_micros > 0) {
            // The wall time of a pixel holds whatever preempted the thread during it: the tile's
            // CPU time, shared out in proportion, does not (it is the lesser of the two).
            const double scale =
                std::min(1.0, (thread_cpu_micros() - tile_cpu_start) / tile_pixel_micros);
            for (int y = t.target.y0; y < t.target.y1; ++y)
                for (int x = t.target.x0; x < t.target.x1; ++x)
                    analysis->at(x - region.x0, y - region.y0).x *= float(scale);
        }
        camera_rays += counts.camera;
        bounce_rays += counts.bounce;
        shadow_rays += counts.shadow;
        if (edge_sums) {
            // Only the tiles at the region's edge reach pixels it cannot make alone.
            const Region inner = edge_sums->interior();
            const Region reached = grow_region(t.sources, reach, s.width, s.height);
            if (!(intersect_regions(reached, inner) == reached)) {
                std::lock_guard<std::mutex> lock(edge_mutex);
                for (int y = reached.y0; y < reached.y1; ++y)
                    for (int x = reached.x0; x < reached.x1; ++x)
                        if (edge_sums->contains(x, y))
                            edge_sums->at(x, y) +=
                                t.sums[size_t(y - t.buffer.y0) * stride + size_t(x - t.buffer.x0)];
            }
        }
        for (int dj = -reach; dj <= reach; ++dj) {
            for (int di = -reach; di <= reach; ++di) {
                TileState* n = tile_at(ti + di, tj + dj);
                if (n && !n->target.empty() &&
                    n->untraced.fetch_sub(1, std::memory_order_acq_rel) == 1)
                    make_tile(ti + di, tj + dj);
            }
        }
        // Its buffer is let go by the last of the tiles around it to be made (there is at least
        // one: every pixel traced touches the region).
    };

    int threads = s.threads > 0 ? s.threads : tbb::info::default_concurrency();
    tbb::task_arena arena(threads);
    arena.execute([&] {
        tbb::parallel_for(tbb::blocked_range<int>(0, count, 1),
                          [&](const tbb::blocked_range<int>& r) {
                              for (int t = r.begin(); t < r.end(); ++t) trace_tile(t);
                          });
    });
    if (cancelled) return make_error(ErrorCode::kInvalidArgument, "render cancelled");
    if (stats) {
        stats->photons_stored = caustics ? caustics->size() : 0;
        stats->photon_seconds = photon_seconds;
        stats->camera_rays = camera_rays;
        stats->bounce_rays = bounce_rays;
        stats->shadow_rays = shadow_rays;
        stats->paths = uint64_t(traced.area()) * uint64_t(s.spp);
        stats->seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    }
    return image;
}

}  // namespace yafrid
