// Instancing benchmark: a glTF file of one 100k-triangle mesh drawn N times by
// EXT_mesh_gpu_instancing, loaded and rendered with Embree instances and, for the smaller N,
// flattened into world-space copies. Prints, per configuration, the median load + BVH build
// time, the peak memory above what the process held before, and the median render time.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench_util.h"
#include "render/render.h"
#include "scene/scene.h"
#include "util/files.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

using yafrid_bench::median;

template <typename T>
void append(std::vector<uint8_t>* bin, const std::vector<T>& v) {
    while (bin->size() % 4) bin->push_back(0);
    const auto* p = reinterpret_cast<const uint8_t*>(v.data());
    bin->insert(bin->end(), p, p + v.size() * sizeof(T));
}

// scene.gltf + scene.bin in `dir`: an n x n grid (2 (n-1)^2 triangles), instanced `count` times
// on a square lattice, each turned about Y, lit by a sun, with a camera over the lattice.
fs::path write_scene(const fs::path& dir, int n, int count) {
    std::vector<float> pos, nrm;
    std::vector<uint32_t> idx;
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            float u = float(x) / float(n - 1), v = float(y) / float(n - 1);
            pos.insert(pos.end(), {u - 0.5f, 0.1f * std::sin(6 * u) * std::cos(6 * v), v - 0.5f});
            nrm.insert(nrm.end(), {0, 1, 0});
        }
    for (int y = 0; y + 1 < n; ++y)
        for (int x = 0; x + 1 < n; ++x) {
            uint32_t a = uint32_t(y * n + x), b = a + 1, c = a + uint32_t(n), d = c + 1;
            idx.insert(idx.end(), {a, c, b, b, c, d});
        }
    const int side = int(std::ceil(std::sqrt(double(count))));
    std::vector<float> t, r;
    for (int i = 0; i < count; ++i) {
        const float a = 0.1f * float(i);
        t.insert(t.end(), {float(i % side) * 1.1f, 0, float(i / side) * 1.1f});
        r.insert(r.end(), {0, std::sin(a), 0, std::cos(a)});
    }
    std::vector<uint8_t> bin;
    using nlohmann::json;
    json views = json::array(), accessors = json::array();
    auto add = [&](const auto& data, int component, size_t elements, const char* type) {
        while (bin.size() % 4) bin.push_back(0);
        views.push_back({{"buffer", 0},
                         {"byteOffset", bin.size()},
                         {"byteLength", data.size() * sizeof(data[0])}});
        append(&bin, data);
        accessors.push_back({{"bufferView", views.size() - 1},
                             {"componentType", component},
                             {"count", elements},
                             {"type", type}});
        return int(accessors.size()) - 1;
    };
    const int p = add(pos, 5126, pos.size() / 3, "VEC3");
    accessors[size_t(p)]["min"] = {-0.5, -0.1, -0.5};
    accessors[size_t(p)]["max"] = {0.5, 0.1, 0.5};
    const int nm = add(nrm, 5126, nrm.size() / 3, "VEC3");
    const int ix = add(idx, 5125, idx.size(), "SCALAR");
    const int ti = add(t, 5126, size_t(count), "VEC3");
    const int ri = add(r, 5126, size_t(count), "VEC4");
    const float extent = float(side) * 1.1f;
    json doc = {
        {"asset", {{"version", "2.0"}}},
        {"extensionsUsed", {"EXT_mesh_gpu_instancing", "KHR_lights_punctual"}},
        {"extensions",
         {{"KHR_lights_punctual", {{"lights", {{{"type", "directional"}, {"intensity", 3}}}}}}}},
        {"buffers", {{{"byteLength", bin.size()}, {"uri", "scene.bin"}}}},
        {"bufferViews", views},
        {"accessors", accessors},
        {"materials",
         {{{"pbrMetallicRoughness",
            {{"baseColorFactor", {0.6, 0.6, 0.6, 1}}, {"metallicFactor", 0}}}}}},
        {"meshes",
         {{{"primitives",
            {{{"attributes", {{"POSITION", p}, {"NORMAL", nm}}},
              {"indices", ix},
              {"material", 0}}}}}}},
        {"cameras", {{{"type", "perspective"}, {"perspective", {{"yfov", 0.9}, {"znear", 0.01}}}}}},
        {"nodes",
         {{{"mesh", 0},
           {"extensions",
            {{"EXT_mesh_gpu_instancing",
              {{"attributes", {{"TRANSLATION", ti}, {"ROTATION", ri}}}}}}}},
          // Looking down at 45 degrees onto the lattice's middle.
          {{"camera", 0},
           {"translation", {extent / 2, extent * 0.7f + 2, extent / 2 + extent * 0.7f + 2}},
           {"rotation", {-0.38268343, 0, 0, 0.92387953}}},
          // The sun, 60 degrees up, from the side.
          {{"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}},
           {"rotation", {-0.5, 0.5, 0.2, 0.6782}}}}},
        {"scenes", {{{"nodes", {0, 1, 2}}}}},
        {"scene", 0},
    };
    fs::create_directories(dir);
    std::ofstream(dir / "scene.bin", std::ios::binary)
        .write(reinterpret_cast<const char*>(bin.data()), std::streamsize(bin.size()));
    std::ofstream(dir / "scene.gltf") << doc.dump();
    return dir / "scene.gltf";
}

struct Measurement {
    bool ok = false;
    size_t triangles = 0;
    double build_s = 0, render_s = 0, peak_mb = 0;
};

Measurement measure(const fs::path& file, const yafrid::RenderSettings& s, bool instancing) {
    using namespace yafrid;
    Measurement m;
    reset_peak_memory();  // to what is resident now
    const long before = process_memory_kb("VmRSS");
    auto t0 = Clock::now();
    auto scene = load_scene(file);
    if (!scene.ok()) {
        fmt::print(stderr, "error: {}\n", scene.error().message);
        return m;
    }
    SceneOptions options;
    options.threads = s.threads;
    options.instancing = instancing;
    auto renderer = Renderer::create(*scene, options);
    if (!renderer.ok()) {
        fmt::print(stderr, "error: {}\n", renderer.error().message);
        return m;
    }
    auto t1 = Clock::now();
    auto image = (*renderer)->render(s);
    auto t2 = Clock::now();
    if (!image.ok()) {
        fmt::print(stderr, "error: {}\n", image.error().message);
        return m;
    }
    m.ok = true;
    m.triangles = (*renderer)->triangle_count();
    m.build_s = std::chrono::duration<double>(t1 - t0).count();
    m.render_s = std::chrono::duration<double>(t2 - t1).count();
    m.peak_mb = double(process_memory_kb("VmHWM") - before) / 1024;
    return m;
}

}  // namespace

int main(int argc, char** argv) {
    using namespace yafrid;
    CLI::App app{"Yafrid instancing benchmark"};
    int grid = 225;  // 100,352 triangles
    std::vector<int> counts = {1, 10, 100, 1000, 10000};
    int flatten_up_to = 100;
    int runs = 3;
    RenderSettings s;
    s.width = s.height = 256;
    s.spp = 4;
    s.max_depth = 3;
    s.threads = 2;
    app.add_option("--grid", grid, "Vertices along the mesh's side")->check(CLI::Range(2, 2000));
    app.add_option("--counts", counts, "Instance counts");
    app.add_option("--flatten-up-to", flatten_up_to, "Also flatten counts up to this");
    app.add_option("--runs", runs)->check(CLI::Range(1, 100));
    app.add_option("--spp", s.spp);
    app.add_option("--threads", s.threads);
    std::string keep;
    app.add_option("--keep", keep, "Write the scenes into this folder and keep them");
    CLI11_PARSE(app, argc, argv);

    char pattern[] = "/tmp/yafrid-instancing-XXXXXX";
    if (keep.empty() && !mkdtemp(pattern)) {
        fmt::print(stderr, "error: cannot make a temporary folder\n");
        return 1;
    }
    const fs::path dir = keep.empty() ? fs::path(pattern) : fs::path(keep);
    fmt::print("mesh: {} triangles; image {}x{}, {} spp, max depth {}, {} threads, {} runs\n\n",
               2 * (grid - 1) * (grid - 1), s.width, s.height, s.spp, s.max_depth, s.threads, runs);
    fmt::print("| instances | mode | world triangles | load + build s | peak MB | render s |\n");
    fmt::print("|---:|---|---:|---:|---:|---:|\n");
    for (int count : counts) {
        const fs::path file = write_scene(dir / std::to_string(count), grid, count);
        for (bool instancing : {true, false}) {
            if (!instancing && count > flatten_up_to) continue;
            std::vector<double> build, render, peak;
            size_t triangles = 0;
            for (int run = 0; run < runs; ++run) {
                // Each run in a child process of its own, so that its peak is its own.
                auto m = yafrid_bench::in_child([&] { return measure(file, s, instancing); });
                if (!m) {
                    fmt::print(stderr, "error: the run of {} instances failed\n", count);
                    return 1;
                }
                triangles = m->triangles;
                build.push_back(m->build_s);
                render.push_back(m->render_s);
                peak.push_back(m->peak_mb);
            }
            fmt::print("| {} | {} | {} | {:.3f} | {:.0f} | {:.3f} |\n", count,
                       instancing ? "instanced" : "flattened", triangles, median(build),
                       median(peak), median(render));
            std::fflush(stdout);
        }
    }
    std::error_code ec;
    if (keep.empty()) fs::remove_all(dir, ec);
    return 0;
}
