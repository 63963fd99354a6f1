// What each of MAgArRO's knobs buys: the whole frame rendered at every combination of light
// samples and recursion depth asked for (at the same samples per pixel), timed, and compared with
// a converged reference at the largest of both (another seed), so that a depth cut's lost light
// counts as error. Prints, for each combination, the median time, the relMSE as displayed
// (clamped sRGB, what the Analyst's rules aim at) and linear, the mean luminance against the
// reference's, and the efficiency 1 / (time x displayed relMSE) against the largest combination's:
// above 1, the cut reaches a given error sooner than the full setting does with more samples.
// Usage: bench_knobs [--scene F] [--width W] [--height H] [--spp N] [--light-samples 1,4,16]
//                    [--depths 4,6,8] [--runs R] [--seeds K] [--reference-spp N] [--threads T]
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include "bench_util.h"
#include "render/render.h"
#include "scene/scene.h"

using namespace yafrid;

namespace {

struct Options {
    std::string scene_path = YAFRID_EXAMPLES_DIR "/mirror-glass/mirror-glass.glb";
    RenderSettings settings;
    std::vector<int> light_samples = {1, 2, 4, 8, 16};
    std::vector<int> depths = {4, 5, 6, 8};
    int runs = 3;
    int seeds = 4;
    int reference_spp = 0;  // 0: 16 x settings.spp
};

double mean_luminance(const Image& image) {
    double sum = 0;
    for (const Rgb& p : image.pixels()) sum += luminance(p);
    return sum / double(image.pixels().size());
}

struct Point {
    int light_samples = 0, depth = 0;
    std::vector<double> seconds;
    double displayed = 0, linear = 0, mean = 0;
};

Status run(const Options& o) {
    auto scene = load_scene(o.scene_path);
    if (!scene.ok()) return scene.error();
    SceneOptions so;
    so.threads = o.settings.threads;
    auto renderer = Renderer::create(*scene, so);
    if (!renderer.ok()) return renderer.error();

    std::vector<Point> points;
    for (int d : o.depths)
        for (int l : o.light_samples) points.push_back(Point{l, d, {}, 0, 0, 0});
    auto settings_of = [&](const Point& p, uint32_t seed) {
        RenderSettings s = o.settings;
        s.light_samples = p.light_samples;
        s.max_depth = p.depth;
        s.seed = seed;
        return s;
    };
    // Timed runs go round-robin over the combinations, so that a slow spell of a shared machine
    // falls on all of them alike.
    for (int run = 0; run < o.runs; ++run)
        for (Point& p : points) {
            const auto t0 = std::chrono::steady_clock::now();
            auto frame = (*renderer)->render(settings_of(p, o.settings.seed));
            if (!frame.ok()) return frame.error();
            p.seconds.push_back(
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
            fmt::print(stderr, "run {}/{}: {} light samples, depth {}: {:.2f} s\n", run + 1, o.runs,
                       p.light_samples, p.depth, p.seconds.back());
        }

    RenderSettings ref = o.settings;
    ref.light_samples = *std::max_element(o.light_samples.begin(), o.light_samples.end());
    ref.max_depth = *std::max_element(o.depths.begin(), o.depths.end());
    ref.spp = o.reference_spp > 0 ? o.reference_spp : 16 * o.settings.spp;
    ref.seed = o.settings.seed + 1000;
    fmt::print(stderr, "reference: {} spp, {} light samples, depth {}\n", ref.spp,
               ref.light_samples, ref.max_depth);
    auto reference = (*renderer)->render(ref);
    if (!reference.ok()) return reference.error().with_context("reference render");
    const double ref_mean = mean_luminance(*reference);

    for (Point& p : points)
        for (int k = 0; k < o.seeds; ++k) {
            auto frame = (*renderer)->render(settings_of(p, o.settings.seed + uint32_t(k)));
            if (!frame.ok()) return frame.error();
            p.displayed += compare_displayed(*frame, *reference).rel_mse / o.seeds;
            p.linear += yafrid_bench::rel_mse(*frame, *reference) / o.seeds;
            p.mean += mean_luminance(*frame) / o.seeds;
        }

    const Point& full = points.back();  // the largest depth and light samples
    const double full_eff = 1.0 / (yafrid_bench::median(full.seconds) * full.displayed);
    fmt::print(
        "{} at {}x{}, {} spp, {} threads; reference {} spp (seed {}); {} run(s), {} "
        "seed(s)\n\n",
        o.scene_path, o.settings.width, o.settings.height, o.settings.spp, o.settings.threads,
        ref.spp, ref.seed, o.runs, o.seeds);
    fmt::print(
        "| light samples | depth | runs (s) | median (s) | time / full | displayed relMSE | "
        "linear relMSE | mean vs ref. | efficiency / full |\n");
    fmt::print("|---:|---:|---|---:|---:|---:|---:|---:|---:|\n");
    for (const Point& p : points) {
        std::string runs;
        for (double s : p.seconds) runs += fmt::format("{}{:.2f}", runs.empty() ? "" : " ", s);
        const double med = yafrid_bench::median(p.seconds);
        fmt::print("| {} | {} | {} | {:.2f} | {:.2f} | {:.5f} | {:.5f} | {:+.2f} % | {:.2f} |\n",
                   p.light_samples, p.depth, runs, med, med / yafrid_bench::median(full.seconds),
                   p.displayed, p.linear, 100.0 * (p.mean / ref_mean - 1.0),
                   1.0 / (med * p.displayed) / full_eff);
    }
    return {};
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    RenderSettings& s = o.settings;
    s.width = 256;
    s.height = 192;
    s.spp = 16;
    s.threads = 2;
    CLI::App app{"Time and error of the frame at each light-sample count and depth"};
    app.add_option("--scene", o.scene_path);
    app.add_option("--width", s.width)->check(CLI::Range(4, 1 << 15));
    app.add_option("--height", s.height)->check(CLI::Range(4, 1 << 15));
    app.add_option("--spp", s.spp)->check(CLI::PositiveNumber);
    app.add_option("--threads", s.threads)->check(CLI::PositiveNumber);
    app.add_option("--light-samples", o.light_samples)->delimiter(',')->check(CLI::Range(1, 1024));
    app.add_option("--depths", o.depths)->delimiter(',')->check(CLI::Range(1, 64));
    app.add_option("--runs", o.runs)->check(CLI::Range(1, 100));
    app.add_option("--seeds", o.seeds, "relMSE: the mean over this many seeds")
        ->check(CLI::Range(1, 100));
    app.add_option("--reference-spp", o.reference_spp)->check(CLI::NonNegativeNumber);
    CLI11_PARSE(app, argc, argv);
    std::sort(o.light_samples.begin(), o.light_samples.end());
    std::sort(o.depths.begin(), o.depths.end());
    if (Status st = run(o); !st.ok()) {
        fmt::print(stderr, "bench_knobs: {}\n", st.error().message);
        return 1;
    }
    return 0;
}
