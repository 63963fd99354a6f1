// The provider's speed benchmark (see benchmark.h).
#include "provider/benchmark.h"

#include <algorithm>
#include <chrono>

#include "render/render.h"
#include "scene/scene.h"

namespace yafrid {

double benchmark_speed(int threads) {
    SceneDesc scene;
    MaterialDesc white;
    white.metallic = 0;
    white.specular = 0;
    white.base_color = Rgb(0.7f);
    MaterialDesc light = white;
    light.base_color = Rgb(0.0f);
    light.emissive = Rgb(1.0f);
    light.emissive_strength = 10;
    scene.materials = {white, light};
    auto quad = [](Vec3f p, Vec3f u, Vec3f v, int material) {
        MeshDesc m;
        m.positions = {p, p + u, p + u + v, p + v};
        Vec3f n = normalize(cross(u, v));
        m.normals = {n, n, n, n};
        m.indices = {0, 1, 2, 0, 2, 3};
        m.material = material;
        return m;
    };
    scene.meshes.push_back(quad(Vec3f(-1, -1, -1), Vec3f(2, 0, 0), Vec3f(0, 2, 0), 0));
    scene.meshes.push_back(quad(Vec3f(-1, -1, 1), Vec3f(2, 0, 0), Vec3f(0, 0, -2), 0));
    scene.meshes.push_back(
        quad(Vec3f(-0.3f, 0.99f, -0.3f), Vec3f(0.6f, 0, 0), Vec3f(0, 0, 0.6f), 1));
    NodeDesc root;
    root.meshes = {0, 1, 2};
    scene.nodes.push_back(root);
    scene.roots = {0};
    SceneOptions so;
    so.threads = threads;
    auto renderer = Renderer::create(scene, so);
    if (!renderer.ok()) return 0;
    RenderSettings s;
    s.width = s.height = 64;
    s.spp = 4;
    s.threads = threads;
    // The best of repeated short runs: the first pays for warming up, and any run can be
    // slowed by whatever else the machine does; the auctions and the Analyst's finish-time
    // prediction compare these speeds between providers, so they must not be noise.
    double best = 0;
    auto start = std::chrono::steady_clock::now();
    for (int run = 0; run < 20; ++run) {
        RenderStats stats;
        auto img = (*renderer)->render(s, {}, &stats);
        if (!img.ok() || stats.seconds <= 0) return best;
        best = std::max(best, stats.mpaths_per_second());
        if (run >= 4 && std::chrono::steady_clock::now() - start > std::chrono::milliseconds(300))
            break;
    }
    return best;
}

}  // namespace yafrid
