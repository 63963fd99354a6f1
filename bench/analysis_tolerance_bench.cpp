// How far apart two honest analysis results are, and how far a made-up one is: the measure behind
// the tolerance with which the server validates MAgArRO's analysis units (analysis_check.h). For
// each example scene the analysis pre-render (a quarter of the frame's size, 4 samples) runs
// `--runs` times with 1 thread and as often with 2 (as providers of different machines would),
// and every pair of runs is compared; then each run's times are replaced as a lying provider
// could (flattened, shuffled, mirrored, one quadrant made 4 times costlier) and compared with the
// honest runs. Prints a markdown table of the time distances.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "bench_util.h"
#include "optimize/analysis_check.h"
#include "render/render.h"
#include "scene/scene.h"

using namespace yafrid;

namespace {

using yafrid_bench::median;

double max_of(const std::vector<double>& v) {
    return v.empty() ? 0 : *std::max_element(v.begin(), v.end());
}

// The lies: only the times change (rays and variance are checked bit for bit).
Image lie(const Image& honest, const std::string& how, uint32_t seed) {
    Image out = honest;
    const int w = honest.width(), h = honest.height();
    if (how == "flattened") {
        double mean = 0;
        for (const Rgb& p : honest.pixels()) mean += p.x;
        mean /= double(honest.pixels().size());
        for (Rgb& p : out.pixels()) p.x = float(mean);
    } else if (how == "shuffled") {
        std::vector<float> t;
        for (const Rgb& p : honest.pixels()) t.push_back(p.x);
        std::mt19937 rng(seed);
        std::shuffle(t.begin(), t.end(), rng);
        for (size_t i = 0; i < t.size(); ++i) out.pixels()[i].x = t[i];
    } else if (how == "mirrored") {
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x) out.at(x, y).x = honest.at(w - 1 - x, h - 1 - y).x;
    } else if (how == "quadrant x4") {
        for (int y = 0; y < h / 2; ++y)
            for (int x = 0; x < w / 2; ++x) out.at(x, y).x *= 4;
    }
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"Analysis validation: time distances of honest and lying results"};
    int width = 384, height = 288, runs = 4;
    std::vector<std::string> scenes = {YAFRID_EXAMPLES_DIR "/cornell-box/cornell-box.gltf",
                                       YAFRID_EXAMPLES_DIR "/mirror-glass/mirror-glass.glb"};
    app.add_option("--width", width, "Frame width (the analysis renders a quarter)");
    app.add_option("--height", height, "Frame height");
    app.add_option("--runs", runs, "Analysis renders per thread count")->check(CLI::Range(2, 50));
    app.add_option("--scene", scenes, "Scenes");
    CLI11_PARSE(app, argc, argv);

    const std::vector<std::string> lies = {"flattened", "shuffled", "mirrored", "quadrant x4"};
    fmt::print("| Scene | Analysis | Honest pairs | Honest median | Honest max |");
    for (const std::string& l : lies) fmt::print(" {} (min) |", l);
    fmt::print("\n|---|---|---:|---:|---:|");
    for (size_t i = 0; i < lies.size(); ++i) fmt::print("---:|");
    fmt::print("\n");
    for (const std::string& path : scenes) {
        auto scene = load_scene(path);
        if (!scene.ok()) {
            fmt::print(stderr, "{}\n", scene.error().message);
            return 1;
        }
        std::vector<Image> maps;
        for (int threads : {1, 2}) {
            SceneOptions so;
            so.threads = threads;
            auto renderer = Renderer::create(*scene, so);
            if (!renderer.ok()) {
                fmt::print(stderr, "{}\n", renderer.error().message);
                return 1;
            }
            RenderSettings s;
            s.width = width / 4;
            s.height = height / 4;
            s.spp = 4;
            s.threads = threads;
            for (int r = 0; r < runs; ++r) {
                Image cost;
                auto img = (*renderer)->render(s, {}, nullptr, {}, nullptr, &cost);
                if (!img.ok()) {
                    fmt::print(stderr, "{}\n", img.error().message);
                    return 1;
                }
                maps.push_back(std::move(cost));
            }
        }
        std::vector<double> honest;
        for (size_t i = 0; i < maps.size(); ++i)
            for (size_t j = i + 1; j < maps.size(); ++j) {
                AnalysisComparison c = compare_analyses(maps[i], maps[j], 1.0);
                if (!c.agree()) {  // rays or variance differ: not a time question at all
                    fmt::print(stderr, "{}: runs {} and {}: {}\n", path, i, j, c.disagreement);
                    return 1;
                }
                honest.push_back(c.time_distance);
            }
        std::string name = path.substr(path.find_last_of('/') + 1);
        fmt::print("| {} | {}x{} | {} | {:.3f} | {:.3f} |", name, width / 4, height / 4,
                   honest.size(), median(honest), max_of(honest));
        for (const std::string& l : lies) {
            double least = 1;
            for (size_t i = 0; i < maps.size(); ++i) {
                Image liar = lie(maps[i], l, uint32_t(i));
                for (size_t j = 0; j < maps.size(); ++j)
                    if (j != i) least = std::min(least, analysis_time_distance(liar, maps[j]));
            }
            fmt::print(" {:.3f} |", least);
        }
        fmt::print("\n");
    }
    return 0;
}
