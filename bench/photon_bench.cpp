// Photon map benchmark: error against time with and without the caustic photon map. Renders a
// converged path-traced reference (another seed), then path tracing alone and with photon maps
// of several sizes at several sample counts, and prints for each the median time and the relMSE
// against the reference over the frame and over its caustic pixels (where the map's estimate at
// the first surface the camera sees is at least a tenth of the reference). Last, at equal time:
// the path tracer's relMSE on the caustic pixels (interpolated, log-log, on its own curve) over
// the photon map's.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "bench_util.h"
#include "core/image.h"
#include "render/photon_map.h"
#include "render/render.h"
#include "render/render_scene.h"
#include "scene/scene.h"

namespace {

using namespace yafrid;

using yafrid_bench::median;

// Mean over the chosen pixels of the squared error over (reference^2 + 0.01), per channel.
double rel_mse(const Image& img, const Image& ref, const std::vector<char>& mask) {
    double sum = 0;
    size_t n = 0;
    for (int y = 0; y < ref.height(); ++y)
        for (int x = 0; x < ref.width(); ++x) {
            if (!mask[size_t(y) * size_t(ref.width()) + size_t(x)]) continue;
            for (int c = 0; c < 3; ++c) {
                double a = img.at(x, y)[c], b = ref.at(x, y)[c];
                sum += (a - b) * (a - b) / (b * b + 0.01);
            }
            ++n;
        }
    return n ? sum / double(3 * n) : 0;
}

struct Point {
    int photons, spp;
    double seconds, frame_error, caustic_error;
};

// The path tracer's caustic error at `seconds`, interpolated log-log between its measurements.
double traced_error_at(const std::vector<Point>& traced, double seconds) {
    if (traced.empty()) return 0;
    if (seconds <= traced.front().seconds) return traced.front().caustic_error;
    for (size_t i = 1; i < traced.size(); ++i) {
        const Point &a = traced[i - 1], &b = traced[i];
        if (seconds <= b.seconds) {
            double u = std::log(seconds / a.seconds) / std::log(b.seconds / a.seconds);
            return std::exp(std::log(a.caustic_error) * (1 - u) + std::log(b.caustic_error) * u);
        }
    }
    // Past the last: error falls as 1/time for an unbiased estimator.
    return traced.back().caustic_error * traced.back().seconds / seconds;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"Yafrid photon map benchmark"};
    std::string scene_path = YAFRID_EXAMPLES_DIR "/mirror-glass/mirror-glass.glb";
    RenderSettings base;
    base.width = base.height = 128;
    base.max_depth = 8;
    base.threads = 2;
    int reference_spp = 4096;
    std::vector<int> spps = {16, 32, 64, 128, 256};
    std::vector<int> photon_counts = {0, 50000, 200000, 1000000};
    int runs = 3;
    app.add_option("--scene", scene_path, "Scene file");
    app.add_option("--width", base.width);
    app.add_option("--height", base.height);
    app.add_option("--max-depth", base.max_depth);
    app.add_option("--threads", base.threads);
    app.add_option("--reference-spp", reference_spp, "Samples of the path-traced reference");
    app.add_option("--spp", spps, "Sample counts to measure");
    app.add_option("--photons", photon_counts, "Photon counts (0: path tracing alone)");
    app.add_option("--runs", runs, "Runs per measurement (the time is their median)")
        ->check(CLI::Range(1, 100));
    CLI11_PARSE(app, argc, argv);

    auto scene = load_scene(scene_path);
    if (!scene.ok()) {
        fmt::print(stderr, "error: {}\n", scene.error().message);
        return 1;
    }
    SceneOptions options;
    options.threads = base.threads;
    auto renderer = Renderer::create(*scene, options);
    if (!renderer.ok()) {
        fmt::print(stderr, "error: {}\n", renderer.error().message);
        return 1;
    }
    RenderSettings ref_settings = base;
    ref_settings.spp = reference_spp;
    ref_settings.seed = 1000;  // another seed than the measured renders
    auto t0 = std::chrono::steady_clock::now();
    auto reference = (*renderer)->render(ref_settings);
    if (!reference.ok()) {
        fmt::print(stderr, "error: {}\n", reference.error().message);
        return 1;
    }
    const double ref_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    // The caustic pixels, by the largest map measured.
    const int most = *std::max_element(photon_counts.begin(), photon_counts.end());
    std::vector<char> all(size_t(base.width) * size_t(base.height), 1);
    std::vector<char> caustic(all.size(), 0);
    size_t caustic_pixels = 0;
    if (most > 0) {
        PhotonMapSettings ps;
        ps.photons = most;
        ps.max_depth = base.max_depth;
        auto map = PhotonMap::build((*renderer)->scene(), ps, base.threads);
        if (!map.ok()) {
            fmt::print(stderr, "error: {}\n", map.error().message);
            return 1;
        }
        const RenderScene& rs = (*renderer)->scene();
        for (int y = 0; y < base.height; ++y)
            for (int x = 0; x < base.width; ++x) {
                Ray ray = rs.camera_ray(x + 0.5f, y + 0.5f, base.width, base.height);
                SurfaceHit hit;
                if (!rs.intersect(ray, &hit)) continue;
                ShadingPoint sp = rs.shade(hit, -ray.d);
                if (!sp.bsdf.has_non_delta()) continue;
                Vec3f n = dot(-ray.d, hit.ng) >= 0 ? hit.ng : -hit.ng;
                Rgb e = map->estimate(hit.p, n, sp.bsdf, sp.frame, sp.frame.to_local(-ray.d));
                if (luminance(e) >= 0.1f * luminance(reference->at(x, y))) {
                    caustic[size_t(y) * size_t(base.width) + size_t(x)] = 1;
                    ++caustic_pixels;
                }
            }
    }
    fmt::print(
        "scene: {}; {}x{}, max depth {}, {} threads; reference: {} spp, seed 1000, {:.1f} s\n",
        scene_path, base.width, base.height, base.max_depth, base.threads, reference_spp,
        ref_seconds);
    fmt::print(
        "caustic pixels: {} of {} (the {}-photon map's estimate >= 10 % of the reference)\n\n",
        caustic_pixels, all.size(), most);
    fmt::print("| photons | spp | seconds | relMSE frame | relMSE caustics |\n");
    fmt::print("|---:|---:|---:|---:|---:|\n");
    std::vector<Point> points;
    for (int photons : photon_counts)
        for (int spp : spps) {
            RenderSettings s = base;
            s.spp = spp;
            s.photons = photons;
            std::vector<double> seconds;
            Result<Image> image = Image();
            for (int run = 0; run < runs; ++run) {
                auto fresh = Renderer::create(*scene, options);  // the map is built in the time
                if (!fresh.ok()) return 1;
                auto start = std::chrono::steady_clock::now();
                image = (*fresh)->render(s);
                seconds.push_back(
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
                        .count());
                if (!image.ok()) {
                    fmt::print(stderr, "error: {}\n", image.error().message);
                    return 1;
                }
            }
            Point p{photons, spp, median(seconds), rel_mse(*image, *reference, all),
                    rel_mse(*image, *reference, caustic)};
            points.push_back(p);
            fmt::print("| {} | {} | {:.3f} | {:.5f} | {:.5f} |\n", photons, spp, p.seconds,
                       p.frame_error, p.caustic_error);
            std::fflush(stdout);
        }
    std::vector<Point> traced;
    for (const Point& p : points)
        if (p.photons == 0) traced.push_back(p);
    if (!traced.empty() && caustic_pixels > 0) {
        fmt::print(
            "\nAt equal time, on the caustic pixels: path tracing's relMSE over the map's\n\n");
        fmt::print("| photons | spp | seconds | ratio |\n|---:|---:|---:|---:|\n");
        for (const Point& p : points) {
            if (p.photons == 0) continue;
            fmt::print("| {} | {} | {:.3f} | {:.2f} |\n", p.photons, p.spp, p.seconds,
                       traced_error_at(traced, p.seconds) / p.caustic_error);
        }
    }
    return 0;
}
