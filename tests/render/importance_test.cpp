// The analysis pre-render predicts where rendering costs: per tile, the map's cost (time spent at
// a quarter of the resolution with few samples) against the CPU time of rendering that tile.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <numeric>

#include "render/render.h"
#include "scene/scene.h"

namespace yafrid {
namespace {

double process_cpu_seconds() {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + double(ts.tv_nsec) * 1e-9;
}

std::vector<double> ranks(const std::vector<double>& v) {
    std::vector<size_t> idx(v.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return v[a] < v[b]; });
    std::vector<double> r(v.size());
    for (size_t i = 0; i < idx.size();) {
        size_t j = i;
        while (j + 1 < idx.size() && v[idx[j + 1]] == v[idx[i]]) ++j;
        for (size_t k = i; k <= j; ++k) r[idx[k]] = (double(i) + double(j)) / 2;  // ties share
        i = j + 1;
    }
    return r;
}

double spearman(const std::vector<double>& a, const std::vector<double>& b) {
    std::vector<double> ra = ranks(a), rb = ranks(b);
    double ma = std::accumulate(ra.begin(), ra.end(), 0.0) / ra.size();
    double mb = std::accumulate(rb.begin(), rb.end(), 0.0) / rb.size();
    double num = 0, da = 0, db = 0;
    for (size_t i = 0; i < ra.size(); ++i) {
        num += (ra[i] - ma) * (rb[i] - mb);
        da += (ra[i] - ma) * (ra[i] - ma);
        db += (rb[i] - mb) * (rb[i] - mb);
    }
    return num / std::sqrt(da * db);
}

void check_scene(const std::string& path) {
    auto scene = load_scene(path);
    ASSERT_TRUE(scene.ok()) << scene.error().message;
    SceneOptions so;
    so.threads = 1;
    auto renderer = Renderer::create(*scene, so);
    ASSERT_TRUE(renderer.ok());
    const int W = 192, H = 144, tile = 24, scale = 4;
    RenderSettings pre;
    pre.width = W / scale;
    pre.height = H / scale;
    pre.spp = 4;
    pre.threads = 1;
    // Each pixel's cost is the least of three pre-renders, as each tile's time below is the least
    // of three renders: anything else the machine does (or a timer interrupt landing on a pixel)
    // only ever adds time.
    Image map;
    for (int run = 0; run < 3; ++run) {
        Image one;
        ASSERT_TRUE((*renderer)->render(pre, {}, nullptr, {}, nullptr, &one).ok());
        if (run == 0) {
            map = one;
            continue;
        }
        for (int y = 0; y < map.height(); ++y)
            for (int x = 0; x < map.width(); ++x)
                map.at(x, y).x = std::min(map.at(x, y).x, one.at(x, y).x);
    }
    RenderSettings s;
    s.width = W;
    s.height = H;
    s.spp = 16;
    s.threads = 1;
    std::vector<double> predicted;
    std::vector<Region> tiles;
    for (int y = 0; y < H; y += tile) {
        for (int x = 0; x < W; x += tile) {
            double cost = 0;
            for (int my = y / scale; my < (y + tile) / scale; ++my)
                for (int mx = x / scale; mx < (x + tile) / scale; ++mx) cost += map.at(mx, my).x;
            predicted.push_back(cost);
            tiles.push_back(Region{x, y, x + tile, y + tile});
        }
    }
    // Each tile's time is the least of three renders, made in three passes over all the tiles,
    // so that a pause of the machine lands on different tiles each pass.
    std::vector<double> measured(tiles.size(), 1e300);
    for (int run = 0; run < 3; ++run) {
        for (size_t i = 0; i < tiles.size(); ++i) {
            double t0 = process_cpu_seconds();
            ASSERT_TRUE((*renderer)->render(s, tiles[i]).ok());
            measured[i] = std::min(measured[i], process_cpu_seconds() - t0);
        }
    }
    double rho = spearman(predicted, measured);
    std::printf("%s: %zu tiles, Spearman correlation of map cost and CPU time: %.3f\n",
                path.c_str(), predicted.size(), rho);
    EXPECT_GE(rho, 0.8);
}

TEST(ImportanceMapTest, MapCostPredictsTileRenderTimeOnTheCornellBox) {
    check_scene(YAFRID_EXAMPLES_DIR "/cornell-box/cornell-box.gltf");
}

TEST(ImportanceMapTest, MapCostPredictsTileRenderTimeOnThePaperLikeScene) {
    check_scene(YAFRID_EXAMPLES_DIR "/mirror-glass/mirror-glass.glb");
}

}  // namespace
}  // namespace yafrid
