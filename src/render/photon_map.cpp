// Shooting caustic photons and the hashed grid their density estimates query.
#include "render/photon_map.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>

#include "core/detmath.h"
#include "render/render_scene.h"
#include "render/sampler.h"

namespace yafrid {

namespace {

// The sampler's "pixel" for photons: photon i is sample i of this pixel's Sobol sequence, so the
// photons of one map are stratified over the lights, their surfaces and their directions.
constexpr int kPhotonPixel = -7;
constexpr int kChunk = 4096;  // photons per task: a fixed split, so the order is fixed

Rgb exp_rgb(const Rgb& v) { return {det::exp(v.x), det::exp(v.y), det::exp(v.z)}; }

Vec3f offset_along(const SurfaceHit& hit, const Vec3f& dir) {
    return offset_ray_origin(hit.p, dot(dir, hit.ng) > 0 ? hit.ng : -hit.ng);
}

// Photon `index`: from a light, through caustic bounces (a delta lobe, or any lobe of a sharp
// BSDF: Bsdf::is_sharp), kept at every surface with a rough part that it reaches after at least
// one of them; it ends at the first other bounce.
void trace_photon(const RenderScene& scene, const PhotonMapSettings& settings, uint32_t index,
                  float inv_count, std::vector<Photon>* out) {
    PixelSampler sampler(kPhotonPixel, kPhotonPixel, uint32_t(settings.frame), settings.seed);
    sampler.start_sample(index);
    float u_select = sampler.get_1d();
    Vec2f u_pos = sampler.get_2d();
    Vec2f u_dir = sampler.get_2d();
    PhotonStart start;
    if (!scene.sample_photon(u_select, u_pos, u_dir, &start)) return;
    Rgb flux = start.flux * inv_count;
    Ray ray = start.ray;
    Rgb sigma_inside(0.0f);
    for (int bounces = 0; bounces <= settings.max_depth; ++bounces) {
        SurfaceHit hit;
        if (!scene.intersect(ray, &hit)) return;
        if (bounces == 0 && start.range > 0) flux *= range_attenuation(start.range, hit.t * hit.t);
        if (!is_black(sigma_inside)) flux *= exp_rgb(sigma_inside * -hit.t);
        const Vec3f wo = -ray.d;
        ShadingPoint sp = scene.shade(hit, wo);
        const bool sharp = sp.bsdf.is_sharp();
        if (bounces >= 1 && sp.bsdf.has_non_delta() && !sharp) {
            const Vec3f n = dot(wo, hit.ng) >= 0 ? hit.ng : -hit.ng;
            out->push_back(Photon{hit.p, wo, n, flux});
        }
        if (bounces == settings.max_depth) return;
        const Vec3f wo_local = sp.frame.to_local(wo);
        const float u_lobe = sampler.get_1d();
        const Vec2f u = sampler.get_2d();
        std::optional<BsdfSample> bs = sp.bsdf.sample(wo_local, u_lobe, u);
        // A rough bounce ends a caustic path (the path tracer follows those).
        if (!bs || !(bs->delta || sharp) || bs->pdf <= 0 || is_black(bs->f)) return;
        const Vec3f wi = sp.frame.to_world(bs->wi);
        // Flux, not radiance: refraction does not scale it by 1/eta^2 (the BSDF's radiance form
        // does; undone here).
        float adjoint = bs->transmission ? bs->eta * bs->eta : 1.0f;
        flux *= bs->f * (std::abs(bs->wi.z) / bs->pdf * adjoint);
        if (!is_finite(flux) || is_black(flux)) return;
        if (bs->transmission && sp.has_volume) {
            sigma_inside = dot(wi, hit.ng) < 0 ? sp.sigma_a : Rgb(0.0f);
        } else if (bs->transmission) {
            sigma_inside = Rgb(0.0f);
        }
        ray.o = offset_along(hit, wi);
        ray.d = wi;
        ray.tmax = kInfinity;
    }
}

// Saturates far outside any real scene (a downloaded map may place photons anywhere finite): the
// integer conversion stays defined, and the grid's hash only spreads such photons less well.
int cell_coordinate(float v, float origin, float cell) {
    const float c = std::floor((v - origin) / cell);
    return int(std::clamp(c, -1073741824.0f, 1073741824.0f));
}

}  // namespace

float PhotonMap::automatic_radius(const RenderScene& scene, int photons) {
    const float n = float(std::max(photons, 1)) * scene.photon_density_gain();
    return 0.005f * (2 * scene.scene_radius()) * std::sqrt(200000.0f / n);
}

Result<PhotonMap> PhotonMap::build(const RenderScene& scene, const PhotonMapSettings& settings,
                                   int threads) {
    if (settings.photons < 0 || settings.photons > kMaxPhotons)
        return make_error(ErrorCode::kInvalidArgument, "photons: {} is not in [0, {}]",
                          settings.photons, kMaxPhotons);
    if (!std::isfinite(settings.radius) || settings.radius < 0)
        return make_error(ErrorCode::kInvalidArgument,
                          "photon radius: {} is not a finite, non-negative length",
                          settings.radius);
    if (settings.max_depth < 0)
        return make_error(ErrorCode::kInvalidArgument, "max depth is negative");
    PhotonMap map;
    map.shot_ = settings.photons;
    map.settings_ = settings;
    map.radius_ = settings.radius > 0 ? settings.radius : automatic_radius(scene, settings.photons);
    // Without a surface that turns photons none would be kept: none is shot.
    if (settings.photons == 0 || scene.caustic_casters().empty()) {
        map.build_grid();
        return map;
    }
    const int chunks = (settings.photons + kChunk - 1) / kChunk;
    std::vector<std::vector<Photon>> found(static_cast<size_t>(chunks));
    const float inv_count = 1.0f / float(settings.photons);
    // Each chunk's count is added here after its photons are written, and read after the loop:
    // the atomic orders the workers' writes before the reads below (TBB's own synchronisation is
    // in a library ThreadSanitizer does not see).
    std::atomic<size_t> stored{0};
    auto shoot = [&](int chunk) {
        const int begin = chunk * kChunk;
        const int end = std::min(settings.photons, begin + kChunk);
        for (int i = begin; i < end; ++i)
            trace_photon(scene, settings, uint32_t(i), inv_count, &found[size_t(chunk)]);
        stored.fetch_add(found[size_t(chunk)].size(), std::memory_order_acq_rel);
    };
    tbb::task_arena arena(threads > 0 ? threads : tbb::info::default_concurrency());
    arena.execute([&] {
        tbb::parallel_for(tbb::blocked_range<int>(0, chunks, 1),
                          [&](const tbb::blocked_range<int>& r) {
                              for (int c = r.begin(); c < r.end(); ++c) shoot(c);
                          });
    });
    const size_t total = stored.load(std::memory_order_acquire);
    map.photons_.reserve(total);
    for (const auto& f : found) map.photons_.insert(map.photons_.end(), f.begin(), f.end());
    map.build_grid();
    return map;
}

std::string PhotonMap::serialize() const { return encode_photon_map(settings_, radius_, photons_); }

Result<PhotonMap> PhotonMap::deserialize(std::string_view bytes) {
    auto data = decode_photon_map(bytes);
    if (!data.ok()) return data.error();
    PhotonMap map;
    map.settings_ = data->settings;
    map.shot_ = data->settings.photons;
    map.radius_ = data->radius;
    map.photons_ = std::move(data->photons);
    map.build_grid();
    return map;
}

uint32_t PhotonMap::bucket_of(int cx, int cy, int cz) const {
    const uint32_t buckets = uint32_t(bucket_start_.size() - 1);
    uint32_t h = hash_combine(hash_combine(hash_u32(uint32_t(cx)), uint32_t(cy)), uint32_t(cz));
    return h & (buckets - 1);
}

void PhotonMap::build_grid() {
    cell_ = 2 * radius_;
    Bounds3f box;
    for (const Photon& p : photons_) box.extend(p.p);
    origin_ = box.empty() ? Vec3f(0.0f) : box.lo;
    reach_ = box;
    if (!box.empty()) {
        reach_.extend(box.lo - Vec3f(radius_));
        reach_.extend(box.hi + Vec3f(radius_));
    }
    uint32_t buckets = 1;
    while (buckets < 2 * photons_.size() && buckets < (1u << 30)) buckets <<= 1;
    bucket_start_.assign(size_t(buckets) + 1, 0);
    // A counting sort by bucket, stable: photons keep their index order within a bucket.
    std::vector<uint32_t> bucket(photons_.size());
    for (size_t i = 0; i < photons_.size(); ++i) {
        const Vec3f& p = photons_[i].p;
        bucket[i] = bucket_of(cell_coordinate(p.x, origin_.x, cell_),
                              cell_coordinate(p.y, origin_.y, cell_),
                              cell_coordinate(p.z, origin_.z, cell_));
        ++bucket_start_[bucket[i] + 1];
    }
    for (size_t b = 0; b < buckets; ++b) bucket_start_[b + 1] += bucket_start_[b];
    std::vector<uint32_t> next(bucket_start_.begin(), bucket_start_.end() - 1);
    std::vector<Photon> sorted(photons_.size());
    for (size_t i = 0; i < photons_.size(); ++i) sorted[next[bucket[i]]++] = photons_[i];
    photons_ = std::move(sorted);
}

Rgb PhotonMap::estimate(const Vec3f& x, const Vec3f& n, const Bsdf& bsdf, const Frame& frame,
                        const Vec3f& wo_local) const {
    if (photons_.empty()) return Rgb(0.0f);
    for (int k = 0; k < 3; ++k)
        if (!(x[k] >= reach_.lo[k] && x[k] <= reach_.hi[k])) return Rgb(0.0f);
    const float r = radius_;
    const float r2 = r * r;
    // The disk of radius r around x meets at most two cells along each axis (cells are 2r).
    std::array<uint32_t, 8> buckets;
    int count = 0;
    const int x0 = cell_coordinate(x.x - r, origin_.x, cell_),
              y0 = cell_coordinate(x.y - r, origin_.y, cell_),
              z0 = cell_coordinate(x.z - r, origin_.z, cell_);
    const int x1 = cell_coordinate(x.x + r, origin_.x, cell_),
              y1 = cell_coordinate(x.y + r, origin_.y, cell_),
              z1 = cell_coordinate(x.z + r, origin_.z, cell_);
    for (int cz = z0; cz <= z1 && cz <= z0 + 1; ++cz)
        for (int cy = y0; cy <= y1 && cy <= y0 + 1; ++cy)
            for (int cx = x0; cx <= x1 && cx <= x0 + 1; ++cx)
                buckets[size_t(count++)] = bucket_of(cx, cy, cz);
    // Two cells may share a bucket: visit each bucket once, in a fixed order (an insertion sort
    // of at most 8, dropping repeats).
    int unique = 0;
    for (int k = 0; k < count; ++k) {
        const uint32_t b = buckets[size_t(k)];
        int at = 0;
        while (at < unique && buckets[size_t(at)] < b) ++at;
        if (at < unique && buckets[size_t(at)] == b) continue;
        for (int m = unique; m > at; --m) buckets[size_t(m)] = buckets[size_t(m - 1)];
        buckets[size_t(at)] = b;
        ++unique;
    }
    count = unique;
    Rgb sum(0.0f);
    for (int k = 0; k < count; ++k) {
        const uint32_t b = buckets[size_t(k)];
        for (uint32_t i = bucket_start_[b]; i < bucket_start_[b + 1]; ++i) {
            const Photon& p = photons_[i];
            const Vec3f d = p.p - x;
            if (dot(d, d) > r2) continue;
            // On this surface: the same side, and not a wall's other face or a nearby parallel
            // surface.
            if (dot(p.n, n) < 0.5f || std::abs(dot(d, n)) > 0.5f * r) continue;
            const Vec3f wi_local = frame.to_local(p.wi);
            sum += bsdf.eval(wo_local, wi_local) * p.flux;
        }
    }
    return sum * (1.0f / (kPi * r2));
}

}  // namespace yafrid
