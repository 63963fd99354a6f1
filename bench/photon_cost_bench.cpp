// The photon pass's cost in the providers' own unit of work: for each scene, the seconds one
// thread takes to shoot N photons (median of the runs, the scene built once) and the provider
// benchmark's speed per thread measured beside it, so that a photon costs
// seconds x speed / N benchmark paths. MAgArRO's Analyst predicts a photon unit with
// kPhotonWork paths per photon (server/analyst.h); the last column is the measurement over it.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <vector>

#include "bench_util.h"
#include "provider/benchmark.h"
#include "render/photon_map.h"
#include "render/render.h"
#include "scene/scene.h"
#include "server/analyst.h"

namespace {

using namespace yafrid;

using yafrid_bench::median;

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"Yafrid photon pass cost benchmark"};
    std::vector<std::string> scenes = {YAFRID_EXAMPLES_DIR "/mirror-glass/mirror-glass.glb",
                                       YAFRID_EXAMPLES_DIR "/cornell-box/cornell-box.gltf"};
    int photons = 2'000'000;
    int max_depth = 8;
    int runs = 5;
    app.add_option("--scene", scenes, "Scene files");
    app.add_option("--photons", photons, "Photons per pass")->check(CLI::Range(1, 100'000'000));
    app.add_option("--max-depth", max_depth)->check(CLI::Range(0, 1024));
    app.add_option("--runs", runs, "Runs per scene")->check(CLI::Range(1, 100));
    CLI11_PARSE(app, argc, argv);

    fmt::print("{} photons per pass, depth {}, 1 thread, {} runs (medians)\n\n", photons, max_depth,
               runs);
    fmt::print(
        "| scene | pass s | us / photon | benchmark Mpaths/s | paths / photon | "
        "over kPhotonWork ({}) |\n",
        kPhotonWork);
    fmt::print("|---|---:|---:|---:|---:|---:|\n");
    for (const std::string& path : scenes) {
        auto scene = load_scene(path);
        if (!scene.ok()) {
            fmt::print(stderr, "error: {}\n", scene.error().message);
            return 1;
        }
        SceneOptions options;
        options.threads = 1;
        auto renderer = Renderer::create(*scene, options);
        if (!renderer.ok()) {
            fmt::print(stderr, "error: {}\n", renderer.error().message);
            return 1;
        }
        PhotonMapSettings ps;
        ps.photons = photons;
        ps.max_depth = max_depth;
        std::vector<double> seconds, speeds, per_photon;
        for (int run = 0; run < runs; ++run) {
            const double speed = benchmark_speed(1);
            auto start = std::chrono::steady_clock::now();
            auto map = PhotonMap::build((*renderer)->scene(), ps, 1);
            const double s =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            if (!map.ok()) {
                fmt::print(stderr, "error: {}\n", map.error().message);
                return 1;
            }
            seconds.push_back(s);
            speeds.push_back(speed);
            per_photon.push_back(s * speed * 1e6 / photons);
        }
        const double paths = median(per_photon);
        std::string name = path.substr(path.find_last_of('/') + 1);
        fmt::print("| {} | {:.3f} | {:.3f} | {:.2f} | {:.2f} | {:.2f} |\n", name, median(seconds),
                   median(seconds) * 1e6 / photons, median(speeds), paths, paths / kPhotonWork);
        std::fflush(stdout);
    }
    return 0;
}
