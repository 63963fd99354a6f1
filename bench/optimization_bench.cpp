// MAgArRO quality and time: for each optimization level, the Analyst partitions the frame from a
// fast pre-render, the fuzzy rules tune each task's light samples and recursion depth, the tasks
// are rendered and blended, and the result is compared with the unoptimised render and with a
// converged reference (median time over runs, PSNR, relative MSE, a difference image like the
// paper's Figure 7 f). Prints a markdown table.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "bench_util.h"
#include "optimize/fuzzy_tuner.h"
#include "optimize/importance_map.h"
#include "optimize/partition.h"
#include "optimize/task_plan.h"
#include "render/render.h"
#include "scene/scene.h"
#include "server/compose.h"

using namespace yafrid;

namespace {

struct BenchOptions {
    std::string scene_path = YAFRID_EXAMPLES_DIR "/mirror-glass/mirror-glass.glb";
    RenderSettings settings;
    int overlap = 4;
    int runs = 3;
    int reference_spp = 0;  // 0: 8 x settings.spp
    float diff_scale = 8;
    std::string diff_png;    // |very-big - none| only (the first version's option)
    std::string diff_dir;    // every level's render and difference image
    bool allocate = true;    // samples where they are needed (allocate_samples)
    bool equal_time = true;  // a uniform render given each level's time
    int seeds = 1;           // relMSE: the mean over this many seeds (the first one timed)
};

using Quality = DisplayedDifference;  // core/image.h

// Linear and unclamped: noise averages out over the frame, an energy loss (a depth cut) does not.
double mean_luminance(const Image& image) {
    double sum = 0;
    for (const Rgb& p : image.pixels()) sum += luminance(p);
    return sum / double(image.pixels().size());
}

using yafrid_bench::median;

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// One optimization level: its task plan, the frame it renders and the time of every run.
struct LevelResult {
    OptimizationLevel level = OptimizationLevel::kNone;
    std::vector<PlannedTask> tasks;
    double light_samples = 0, depth = 0, spp = 0;  // means over the frame's pixels
    std::vector<double> seconds;                   // one per run
    Image frame;  // of the first run (every run renders the same pixels)
    double rel_mse = 0, displayed_rel_mse = 0;  // against the reference, means over the seeds
};

// Renders the tasks one after the other, each grown by its blend band as the Analyst gives it on
// the grid (only where a neighbour's parameters differ), and blends them. `seconds` receives the
// time of the tiles (the blending is not timed).
Result<Image> render_plan(const Renderer& renderer, const RenderSettings& s,
                          const std::vector<PlannedTask>& tasks, int overlap, double* seconds) {
    std::vector<Image> tiles;
    std::vector<ComposeTile> parts;
    tiles.reserve(tasks.size());
    auto t0 = std::chrono::steady_clock::now();
    for (size_t i = 0; i < tasks.size(); ++i) {
        const PlannedTask& task = tasks[i];
        const Region& core = task.core;
        int band = blend_band(tasks, i, overlap);
        RenderSettings ts = s;
        ts.light_samples = task.params.light_samples;
        ts.max_depth = task.params.max_depth;
        if (task.spp > 0) ts.spp = task.spp;
        Region region{std::max(core.x0 - band, 0), std::max(core.y0 - band, 0),
                      std::min(core.x1 + band, s.width), std::min(core.y1 + band, s.height)};
        auto tile = renderer.render(ts, region);
        if (!tile.ok()) return tile.error();
        tiles.push_back(std::move(tile.value()));
        parts.push_back(ComposeTile{region, core, nullptr});
    }
    *seconds = seconds_since(t0);
    for (size_t i = 0; i < parts.size(); ++i) parts[i].pixels = &tiles[i];
    return compose_frame(s.width, s.height, parts);
}

Status run_bench(const BenchOptions& o) {
    const RenderSettings& s = o.settings;
    auto scene = load_scene(o.scene_path);
    if (!scene.ok()) return scene.error();
    SceneOptions so;
    so.threads = s.threads;
    auto renderer = Renderer::create(*scene, so);
    if (!renderer.ok()) return renderer.error();
    auto tuner = FuzzyTuner::load_default();
    if (!tuner.ok()) return tuner.error();

    // The Analyst: a quarter-resolution, 4-sample pre-render timed per pixel.
    const int scale = 4;
    RenderSettings pre = s;
    pre.width = s.width / scale;
    pre.height = s.height / scale;
    pre.spp = 4;
    Image analysis;
    RenderStats pre_stats;
    auto pre_frame = (*renderer)->render(pre, {}, &pre_stats, {}, nullptr, &analysis);
    if (!pre_frame.ok()) return pre_frame.error().with_context("analysis pre-render");
    ImportanceMap map = importance_map_from_analysis(analysis);
    std::vector<Zone> zones = partition(map, PartitionOptions{}, 3);
    const TaskParams user{s.light_samples, s.max_depth};
    FrameCosts costs(analysis, pre.spp, s.width, s.height, s.spp, user, s.pixel_filter);

    std::vector<LevelResult> levels;
    for (int li = 0; li <= 5; ++li) {
        LevelResult r;
        r.level = OptimizationLevel(li);
        r.tasks = plan_tasks(map, s.width, s.height, **tuner, r.level, user);
        if (o.allocate) allocate_samples(r.tasks, costs, r.level, s.spp);
        for (const PlannedTask& task : r.tasks) {
            double share = double(task.core.area()) / (double(s.width) * s.height);
            r.light_samples += share * task.params.light_samples;
            r.depth += share * task.params.max_depth;
            r.spp += share * (task.spp > 0 ? task.spp : s.spp);
        }
        levels.push_back(std::move(r));
    }

    // Runs go round-robin over the levels, so that a slow spell of a shared machine falls on
    // every level alike rather than on one.
    for (int run = 0; run < o.runs; ++run) {
        for (LevelResult& r : levels) {
            // Level none keeps equal parameters everywhere: no band is needed and the frame is
            // bit-identical to a direct render. Otherwise differing tiles overlap and blend.
            double seconds = 0;
            auto frame = render_plan(**renderer, s, r.tasks, o.overlap, &seconds);
            if (!frame.ok()) return frame.error();
            r.seconds.push_back(seconds);
            fmt::print(stderr, "run {}/{}: {} {:.2f} s\n", run + 1, o.runs,
                       optimization_level_name(r.level), seconds);
            if (run == 0) {
                r.frame = std::move(frame.value());
            } else if (frame->pixels() != r.frame.pixels()) {
                fmt::print(stderr, "warning: level {} rendered different pixels in run {}\n",
                           optimization_level_name(r.level), run + 1);
            }
        }
    }
    const Image& none = levels[0].frame;
    auto direct = (*renderer)->render(s);
    if (!direct.ok()) return direct.error();
    bool none_is_direct = direct->pixels() == none.pixels();

    // The converged reference: level none with many more samples, under another seed so that its
    // samples do not include those of the renders it judges (that would favour level none).
    RenderSettings ref_settings = s;
    ref_settings.spp = o.reference_spp > 0 ? o.reference_spp : 8 * s.spp;
    ref_settings.seed = s.seed + 1000;
    fmt::print(stderr, "reference: {} spp\n", ref_settings.spp);
    RenderStats ref_stats;
    auto reference = (*renderer)->render(ref_settings, {}, &ref_stats);
    if (!reference.ok()) return reference.error().with_context("reference render");
    double ref_mean = mean_luminance(*reference);

    // The error of each level, averaged over the seeds (rare bright paths make one seed's
    // relMSE jump): the timed runs were the first seed.
    for (LevelResult& r : levels) {
        for (int k = 0; k < o.seeds; ++k) {
            Image other;
            if (k > 0) {
                RenderSettings ks = s;
                ks.seed = s.seed + uint32_t(k);
                double ignored = 0;
                auto frame = render_plan(**renderer, ks, r.tasks, o.overlap, &ignored);
                if (!frame.ok()) return frame.error();
                other = std::move(frame.value());
            }
            const Image& f = k == 0 ? r.frame : other;
            r.rel_mse += yafrid_bench::rel_mse(f, *reference) / o.seeds;
            r.displayed_rel_mse += compare_displayed(f, *reference).rel_mse / o.seeds;
        }
        fmt::print(stderr, "{}: relMSE {:.5f} over {} seed(s)\n", optimization_level_name(r.level),
                   r.rel_mse, o.seeds);
    }

    // Each level against a uniform render (level none's parameters everywhere) given the same
    // time: the samples per pixel scaled by the level's median time over none's.
    const double none_median = median(levels[0].seconds);
    std::vector<int> uniform_spp(levels.size(), s.spp);
    std::vector<double> uniform_rel(levels.size(), levels[0].rel_mse);
    std::vector<double> uniform_displayed(levels.size(), levels[0].displayed_rel_mse);
    if (o.equal_time) {
        for (size_t li = 1; li < levels.size(); ++li) {
            int spp =
                std::max(1, int(std::lround(s.spp * median(levels[li].seconds) / none_median)));
            uniform_spp[li] = spp;
            if (spp == s.spp) continue;
            uniform_rel[li] = uniform_displayed[li] = 0;
            for (int k = 0; k < o.seeds; ++k) {
                RenderSettings us = s;
                us.spp = spp;
                us.seed = s.seed + uint32_t(k);
                auto uniform = (*renderer)->render(us);
                if (!uniform.ok()) return uniform.error();
                uniform_rel[li] += yafrid_bench::rel_mse(*uniform, *reference) / o.seeds;
                uniform_displayed[li] += compare_displayed(*uniform, *reference).rel_mse / o.seeds;
            }
        }
    }

    if (!o.diff_dir.empty()) {
        std::error_code ec;
        std::filesystem::create_directories(o.diff_dir, ec);
        if (ec) return make_error(ErrorCode::kIo, "{}: {}", o.diff_dir, ec.message());
        std::filesystem::path dir = o.diff_dir;
        YAFRID_TRY(write_png(dir / "reference.png", *reference));
        for (const LevelResult& r : levels) {
            std::string name = optimization_level_name(r.level);
            YAFRID_TRY(write_png(dir / (name + ".png"), r.frame));
            YAFRID_TRY(write_png(dir / ("diff-" + name + ".png"),
                                 difference_image(r.frame, none, o.diff_scale)));
        }
    }
    if (!o.diff_png.empty()) {
        YAFRID_TRY(
            write_png(o.diff_png, difference_image(levels.back().frame, none, o.diff_scale)));
    }

    fmt::print("scene: {} ({}x{}, {} spp, {} light samples, max depth {}, {} threads)\n",
               o.scene_path, s.width, s.height, s.spp, s.light_samples, s.max_depth, s.threads);
    fmt::print("analysis: {}x{} at 4 spp in {:.2f} s; {} zones, cost imbalance {:.2f}\n", pre.width,
               pre.height, pre_stats.seconds, zones.size(), cost_imbalance(zones));
    fmt::print("reference: level none at {} spp, seed {}, rendered once in {:.1f} s\n",
               ref_settings.spp, ref_settings.seed, ref_stats.seconds);
    fmt::print("level none is bit for bit the direct render: {}\n", none_is_direct ? "yes" : "NO");
    fmt::print(
        "{} runs per level, round-robin; seconds: the tiles' render time (blending excluded); "
        "speed-up: median of none / median of the level\n",
        o.runs);
    fmt::print(
        "quality as displayed (clamped, sRGB); mean vs ref.: linear mean luminance against the "
        "reference's; difference images: |level - none| as displayed x {:g}\n\n",
        o.diff_scale);

    fmt::print(
        "samples where they are needed: {}; relMSE vs ref.: linear, as `yafrid compare`, and "
        "displayed (clamped sRGB), means over {} seed(s); uniform at equal time: a plain render "
        "at spp x (the level's median / none's), its relMSE, and that over the level's\n\n",
        o.allocate ? "yes" : "no (--uniform-samples)", o.seeds);
    fmt::print(
        "| level | runs (s) | median (s) | speed-up | spp | light samples | depth | PSNR vs none "
        "(dB) | displayed rel. MSE vs none | PSNR vs ref. (dB) | displayed rel. MSE vs ref. | "
        "relMSE vs ref. | mean vs ref. | uniform at equal time: spp | relMSE | displayed rel. MSE "
        "| displayed, uniform / level |\n");
    fmt::print(
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (size_t li = 0; li < levels.size(); ++li) {
        const LevelResult& r = levels[li];
        std::string runs;
        for (double t : r.seconds) runs += fmt::format("{}{:.2f}", runs.empty() ? "" : " ", t);
        double med = median(r.seconds);
        Quality vs_none = compare_displayed(r.frame, none);
        Quality vs_ref = compare_displayed(r.frame, *reference);
        double mean_diff = 100 * (mean_luminance(r.frame) / ref_mean - 1);
        double rel = r.rel_mse;
        fmt::print(
            "| {} | {} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.5f} | {:.2f} | "
            "{:.5f} | {:.5f} | {:+.2f} % | {} | {:.5f} | {:.5f} | {:.2f} |\n",
            optimization_level_name(r.level), runs, med, none_median / med, r.spp, r.light_samples,
            r.depth, vs_none.psnr, vs_none.rel_mse, vs_ref.psnr, r.displayed_rel_mse, rel,
            mean_diff, uniform_spp[li], uniform_rel[li], uniform_displayed[li],
            r.displayed_rel_mse > 0 ? uniform_displayed[li] / r.displayed_rel_mse : 0);
    }
    return {};
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"MAgArRO optimization levels: time and quality"};
    BenchOptions o;
    RenderSettings& s = o.settings;
    s.width = 512;
    s.height = 384;
    s.spp = 32;
    s.light_samples = 4;
    s.max_depth = 8;
    s.threads = 2;
    app.add_option("--scene", o.scene_path);
    app.add_option("--width", s.width)->check(CLI::Range(4, 1 << 15));
    app.add_option("--height", s.height)->check(CLI::Range(4, 1 << 15));
    app.add_option("--spp", s.spp)->check(CLI::PositiveNumber);
    app.add_option("--light-samples", s.light_samples)->check(CLI::PositiveNumber);
    app.add_option("--max-depth", s.max_depth)->check(CLI::PositiveNumber);
    app.add_option("--threads", s.threads);
    app.add_option("--overlap", o.overlap)->check(CLI::NonNegativeNumber);
    app.add_option("--runs", o.runs, "Timed runs per level (the table gives the median)")
        ->check(CLI::Range(1, 1000));
    app.add_option("--reference-spp", o.reference_spp,
                   "Samples per pixel of the converged reference (level none, another seed); "
                   "default 8 x --spp")
        ->check(CLI::PositiveNumber);
    app.add_option("--diff-dir", o.diff_dir,
                   "Write <level>.png, diff-<level>.png (|level - none| x --diff-scale) and "
                   "reference.png here");
    app.add_option("--diff-scale", o.diff_scale, "Amplification of the difference images")
        ->check(CLI::PositiveNumber);
    app.add_option("--diff", o.diff_png, "Write |very-big - none| x --diff-scale as PNG");
    app.add_flag("!--uniform-samples", o.allocate,
                 "Keep the user's samples in every task (no samples where they are needed)");
    app.add_option("--seeds", o.seeds,
                   "relMSE against the reference: the mean over this many seeds (the first is "
                   "the timed one)")
        ->check(CLI::Range(1, 100));
    app.add_flag("!--no-equal-time", o.equal_time,
                 "Skip the uniform renders given each level's time");
    CLI11_PARSE(app, argc, argv);

    Status status = run_bench(o);
    if (!status.ok()) {
        fmt::print(stderr, "error: {}\n", status.error().message);
        return 1;
    }
    return 0;
}
