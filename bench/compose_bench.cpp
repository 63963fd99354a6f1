// Composition benchmark: a frame (8K by default, 7680x4320) cut into tiles of --tile pixels grown
// by --overlap (128 px: 2,040 tiles) whose results lie in a pool on disk, as the server's do.
// Composed as the server does (compose_frame_streamed: each tile read from the pool and decoded
// when the composition reaches its band of rows, let go after) and, to compare, with every tile
// read first and then composed. Each run in a child process of its own, so that its peak
// memory is its own. Prints, per mode, the median composition time, the peak memory above what
// the process held before, the most tiles held at once, and the median EXR + PNG encoding time
// of the frame (side by side, as the server does).
#include <fmt/format.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <future>
#include <random>
#include <string>
#include <vector>

#include "bench_util.h"
#include "grid/wire.h"
#include "server/compose.h"
#include "server/pool.h"
#include "util/files.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace yafrid;
using yafrid_bench::median;

struct Tiling {
    std::vector<StreamedTile> tiles;
    std::vector<std::string> hashes;  // each tile's result in the pool
};

// Each tile's pixels: a smooth gradient of its own (neighbours differ, so the bands blend).
Tiling make_tiles(Pool& pool, int width, int height, int size, int overlap) {
    Tiling t;
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (int y = 0; y < height; y += size)
        for (int x = 0; x < width; x += size) {
            Region core{x, y, std::min(x + size, width), std::min(y + size, height)};
            Region region{std::max(x - overlap, 0), std::max(y - overlap, 0),
                          std::min(core.x1 + overlap, width), std::min(core.y1 + overlap, height)};
            Image img(region.width(), region.height());
            const float a = u(rng), b = u(rng);
            for (int j = 0; j < img.height(); ++j)
                for (int i = 0; i < img.width(); ++i)
                    img.at(i, j) = Rgb(a + 0.001f * float(i), b + 0.001f * float(j), a * b);
            auto hash = pool.put(encode_tile(img));
            if (!hash.ok()) {
                fmt::print(stderr, "error: {}\n", hash.error().message);
                std::exit(1);
            }
            t.tiles.push_back({region, core});
            t.hashes.push_back(*hash);
        }
    return t;
}

struct Measurement {
    bool ok = false;
    double compose_s = 0, encode_s = 0, peak_mb = 0;
    size_t most_held = 0;
};

Measurement measure(Pool& pool, const Tiling& t, int width, int height, bool streamed) {
    Measurement m;
    reset_peak_memory();  // to what is resident now
    const long before = process_memory_kb("VmRSS");
    auto read = [&](size_t i) -> Result<Image> {
        auto bytes = pool.get(t.hashes[i]);
        if (!bytes.ok()) return bytes.error();
        return decode_tile(*bytes, t.tiles[i].region.width(), t.tiles[i].region.height());
    };
    const auto t0 = Clock::now();
    Result<Image> frame = Image();
    ComposeStats stats;
    if (streamed) {
        frame = compose_frame_streamed(width, height, t.tiles, read, &stats);
    } else {
        std::vector<Image> all;
        all.reserve(t.tiles.size());
        for (size_t i = 0; i < t.tiles.size(); ++i) {
            auto img = read(i);
            if (!img.ok()) return m;
            all.push_back(std::move(*img));
        }
        stats.most_held = all.size();
        frame = compose_frame_streamed(
            width, height, t.tiles, [&](size_t i) -> Result<Image> { return std::move(all[i]); },
            nullptr);
    }
    const auto t1 = Clock::now();
    if (!frame.ok()) {
        fmt::print(stderr, "error: {}\n", frame.error().message);
        return m;
    }
    auto png = std::async(std::launch::async, [&] { return encode_png(*frame); });
    auto exr = encode_exr(*frame);
    const bool encoded = exr.ok() && png.get().ok();
    const auto t2 = Clock::now();
    m.ok = encoded;
    m.compose_s = std::chrono::duration<double>(t1 - t0).count();
    m.encode_s = std::chrono::duration<double>(t2 - t1).count();
    m.most_held = stats.most_held;
    m.peak_mb = double(process_memory_kb("VmHWM") - before) / 1024;
    return m;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"Yafrid composition benchmark"};
    int width = 7680, height = 4320, tile = 128, overlap = 8, runs = 5;
    std::string keep;
    app.add_option("--width", width, "Frame width")->check(CLI::Range(16, 16384));
    app.add_option("--height", height, "Frame height")->check(CLI::Range(16, 16384));
    app.add_option("--tile", tile, "Tile size in pixels")->check(CLI::Range(8, 4096));
    app.add_option("--overlap", overlap, "Overlap band in pixels")->check(CLI::Range(0, 64));
    app.add_option("--runs", runs, "Runs per mode (the median is printed)")
        ->check(CLI::Range(1, 50));
    CLI11_PARSE(app, argc, argv);
    const fs::path dir =
        fs::temp_directory_path() / fmt::format("yafrid-compose-bench-{}", getpid());
    Pool pool(dir / "pool");
    Tiling t = make_tiles(pool, width, height, tile, overlap);
    fmt::print("{}x{} frame, {} tiles of {} px with a {}-px overlap band, {} runs, {} threads\n\n",
               width, height, t.tiles.size(), tile, overlap, runs,
               std::thread::hardware_concurrency());
    fmt::print("| mode | compose s | peak MB | tiles held at most | EXR + PNG s |\n");
    fmt::print("|---|---:|---:|---:|---:|\n");
    for (bool streamed : {true, false}) {
        std::vector<double> compose, encode, peak;
        size_t held = 0;
        for (int run = 0; run < runs; ++run) {
            auto m =
                yafrid_bench::in_child([&] { return measure(pool, t, width, height, streamed); });
            if (!m) {
                fmt::print(stderr, "error: a run failed\n");
                return 1;
            }
            compose.push_back(m->compose_s);
            encode.push_back(m->encode_s);
            peak.push_back(m->peak_mb);
            held = m->most_held;
        }
        fmt::print("| {} | {:.3f} | {:.0f} | {} | {:.3f} |\n",
                   streamed ? "streamed (the server's)" : "every tile read first", median(compose),
                   median(peak), held, median(encode));
        std::fflush(stdout);
    }
    std::error_code ec;
    fs::remove_all(dir, ec);
    return 0;
}
