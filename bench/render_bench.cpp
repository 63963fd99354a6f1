// Engine benchmark: renders a scene several times and prints a table of seconds, million paths
// per second and million rays per second, with the medians. Default: the Cornell box at 512x512,
// 64 spp, max depth 8, 2 threads (the reference setting).
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <thread>
#include <vector>

#include "bench_util.h"
#include "render/render.h"
#include "scene/scene.h"

namespace {

using yafrid_bench::median;

}  // namespace

int main(int argc, char** argv) {
    using namespace yafrid;
    CLI::App app{"Yafrid render benchmark"};
    std::string scene_path = YAFRID_EXAMPLES_DIR "/cornell-box/cornell-box.gltf";
    RenderSettings s;
    s.width = s.height = 512;
    s.spp = 64;
    s.max_depth = 8;
    s.threads = 2;
    int runs = 5;
    app.add_option("--scene", scene_path, "Scene file");
    app.add_option("--width", s.width);
    app.add_option("--height", s.height);
    app.add_option("--spp", s.spp);
    app.add_option("--max-depth", s.max_depth);
    app.add_option("--light-samples", s.light_samples);
    app.add_option("--threads", s.threads);
    app.add_option("--runs", runs)->check(CLI::Range(1, 1000));
    CLI11_PARSE(app, argc, argv);

    auto scene = load_scene(scene_path);
    if (!scene.ok()) {
        fmt::print(stderr, "error: {}\n", scene.error().message);
        return 1;
    }
    SceneOptions options;
    options.threads = s.threads;
    auto renderer = Renderer::create(*scene, options);
    if (!renderer.ok()) {
        fmt::print(stderr, "error: {}\n", renderer.error().message);
        return 1;
    }
    fmt::print("scene: {} ({} triangles, {} lights)\n", scene_path, (*renderer)->triangle_count(),
               (*renderer)->light_count());
    fmt::print("settings: {}x{}, {} spp, max depth {}, {} light samples, {} threads, {} runs\n",
               s.width, s.height, s.spp, s.max_depth, s.light_samples, s.threads, runs);
    fmt::print("hardware threads: {}\n\n", std::thread::hardware_concurrency());
    fmt::print("| run | seconds | Mpaths/s | Mrays/s |\n|----:|--------:|---------:|--------:|\n");
    std::vector<double> secs, mpaths, mrays;
    for (int i = 0; i < runs; ++i) {
        RenderStats stats;
        auto image = (*renderer)->render(s, {}, &stats);
        if (!image.ok()) {
            fmt::print(stderr, "error: {}\n", image.error().message);
            return 1;
        }
        secs.push_back(stats.seconds);
        mpaths.push_back(stats.mpaths_per_second());
        mrays.push_back(stats.mrays_per_second());
        fmt::print("| {} | {:.3f} | {:.3f} | {:.2f} |\n", i + 1, stats.seconds,
                   stats.mpaths_per_second(), stats.mrays_per_second());
    }
    fmt::print("| median | {:.3f} | {:.3f} | {:.2f} |\n", median(secs), median(mpaths),
               median(mrays));
    return 0;
}
