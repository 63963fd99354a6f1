// Tile composition with linear blend masks.
#include "server/compose.h"

#include <algorithm>
#include <atomic>
#include <optional>
#include <thread>

namespace yafrid {

namespace {

// Ramp along one axis. A tile grown by a band b past its core edge shares 2b pixels with its
// neighbour (b of each core); across them its weight falls linearly from 1 to 0 while the
// neighbour's rises from 0 to 1, so the two always sum to 1: a linear cross-fade.
float ramp(int v, int region0, int region1, int core0, int core1) {
    float c = float(v) + 0.5f;
    float w = 1.0f;
    int left = core0 - region0, right = region1 - core1;
    if (left > 0 && c < float(core0 + left))
        w = std::min(w, (c - float(region0)) / float(2 * left));
    if (right > 0 && c > float(core1 - right))
        w = std::min(w, (float(region1) - c) / float(2 * right));
    return std::max(w, 0.0f);
}

}  // namespace

float blend_weight(const ComposeTile& t, int x, int y) {
    if (!t.region.contains(x, y)) return 0;
    return ramp(x, t.region.x0, t.region.x1, t.core.x0, t.core.x1) *
           ramp(y, t.region.y0, t.region.y1, t.core.y0, t.core.y1);
}

Image compose_frame(int width, int height, const std::vector<ComposeTile>& tiles) {
    std::vector<StreamedTile> placed;
    placed.reserve(tiles.size());
    for (const ComposeTile& t : tiles) placed.push_back(StreamedTile{t.region, t.core});
    auto out = compose_frame_streamed(
        width, height, placed, [&](size_t i) -> Result<Image> { return *tiles[i].pixels; }, nullptr,
        1);
    return out.ok() ? std::move(out.value()) : Image(width, height);
}

namespace {

// Runs f(i) for i in [0, n) on up to `threads` threads.
void parallel_for(size_t n, int threads, const std::function<void(size_t)>& f) {
    const size_t workers = std::min<size_t>(n, size_t(std::max(threads, 1)));
    if (workers <= 1) {
        for (size_t i = 0; i < n; ++i) f(i);
        return;
    }
    std::atomic<size_t> next{0};
    auto run = [&] {
        for (size_t i; (i = next.fetch_add(1)) < n;) f(i);
    };
    std::vector<std::thread> pool;
    for (size_t k = 1; k < workers; ++k) pool.emplace_back(run);
    run();
    for (std::thread& t : pool) t.join();
}

// One row's sums (compose_frame's per-pixel state, a row at a time), kept cleared between rows.
struct RowSums {
    std::vector<double> acc, wsum;
    std::vector<int> count, seen;
    std::vector<Rgb> first;
    std::vector<uint8_t> all_equal;
    explicit RowSums(int width)
        : acc(size_t(width) * 3, 0.0),
          wsum(size_t(width), 0.0),
          count(size_t(width), 0),
          seen(size_t(width), 0),
          first(size_t(width)),
          all_equal(size_t(width), 1) {}
};

}  // namespace

Result<Image> compose_frame_streamed(int width, int height, const std::vector<StreamedTile>& tiles,
                                     const std::function<Result<Image>(size_t)>& load,
                                     ComposeStats* stats, int threads) {
    return compose_frame_streamed(
        width, height, tiles,
        [&](size_t i) -> Result<TileResult> {
            auto image = load(i);
            if (!image.ok()) return image.error();
            return TileResult{std::move(image.value()), {}};
        },
        stats, threads);
}

Result<Image> compose_frame_streamed(int width, int height, const std::vector<StreamedTile>& tiles,
                                     const std::function<Result<TileResult>(size_t)>& load,
                                     ComposeStats* stats, int threads) {
    if (threads <= 0) threads = int(std::max(1u, std::thread::hardware_concurrency()));
    // Bands of rows: tall enough that a band's tiles are loaded side by side, short enough that
    // few tile rows reach one.
    constexpr int kBandRows = 32;
    Image out(width, height);
    // The rows a tile reaches: its region's, and the ring's for one with edge sums.
    std::vector<Region> reach(tiles.size());
    bool any_edge_sums = false;
    for (size_t i = 0; i < tiles.size(); ++i) {
        reach[i] =
            tiles[i].edge_sums ? grow_region(tiles[i].region, 1, width, height) : tiles[i].region;
        any_edge_sums = any_edge_sums || tiles[i].edge_sums;
    }
    std::vector<size_t> by_top(tiles.size());
    for (size_t i = 0; i < tiles.size(); ++i) by_top[i] = i;
    std::stable_sort(by_top.begin(), by_top.end(),
                     [&](size_t a, size_t b) { return reach[a].y0 < reach[b].y0; });
    std::vector<std::optional<TileResult>> held(tiles.size());
    std::vector<size_t> active;  // held, in the order of `tiles`
    size_t next = 0, holding = 0;
    ComposeStats counted;
    for (int y0 = 0; y0 < height; y0 += kBandRows) {
        const int y1 = std::min(height, y0 + kBandRows);
        // Let go of the tiles the composition has passed.
        std::erase_if(active, [&](size_t i) {
            if (reach[i].y1 > y0) return false;
            held[i].reset();
            --holding;
            return true;
        });
        // Load those that begin before this band ends, side by side.
        std::vector<size_t> loading;
        while (next < by_top.size() && reach[by_top[next]].y0 < y1) {
            const size_t i = by_top[next++];
            if (reach[i].y1 > y0) loading.push_back(i);  // (one wholly above is skipped)
        }
        std::vector<std::optional<Error>> failed(loading.size());
        parallel_for(loading.size(), threads, [&](size_t k) {
            const size_t i = loading[k];
            auto loaded = load(i);
            if (!loaded.ok()) {
                failed[k] = loaded.error();
                return;
            }
            const Region& r = tiles[i].region;
            const Image& image = loaded->pixels;
            if (image.width() != r.width() || image.height() != r.height()) {
                failed[k] = make_error(ErrorCode::kInvalidArgument,
                                       "tile {}: {}x{} pixels for the region {}", i, image.width(),
                                       image.height(), r.to_string());
                return;
            }
            if (tiles[i].edge_sums &&
                !(loaded->edges.area() == reach[i] &&
                  loaded->edges.interior() == edge_sums_interior(r, width, height))) {
                failed[k] = make_error(ErrorCode::kInvalidArgument,
                                       "tile {}: edge sums over {} for the region {}", i,
                                       loaded->edges.area().to_string(), r.to_string());
                return;
            }
            held[i] = std::move(loaded.value());
        });
        for (const auto& f : failed)
            if (f) return *f;
        counted.loads += loading.size();
        holding += loading.size();
        counted.most_held = std::max(counted.most_held, holding);
        active.insert(active.end(), loading.begin(), loading.end());
        std::sort(active.begin(), active.end());
        // Each row of the band: its tiles' weighted sums, in the order of `tiles`.
        parallel_for(size_t(y1 - y0), threads, [&](size_t k) {
            const int y = y0 + int(k);
            thread_local RowSums row(0);
            if (row.wsum.size() != size_t(width)) row = RowSums(width);
            // How many tiles cover each pixel of the row first: a pixel of one tile only (most
            // of a tile's core) is that tile's value, copied; the sums are for the bands.
            std::fill(row.count.begin(), row.count.end(), 0);
            for (size_t i : active) {
                const StreamedTile& t = tiles[i];
                if (y < t.region.y0 || y >= t.region.y1) continue;
                const int xa = std::max(t.region.x0, 0), xb = std::min(t.region.x1, width);
                for (int x = xa; x < xb; ++x) ++row.count[size_t(x)];
            }
            for (size_t i : active) {
                const StreamedTile& t = tiles[i];
                if (y < t.region.y0 || y >= t.region.y1) continue;
                const Image& pixels = held[i]->pixels;
                const ComposeTile placed{t.region, t.core, nullptr};
                const int xa = std::max(t.region.x0, 0), xb = std::min(t.region.x1, width);
                const Rgb* src = &pixels.at(0, y - t.region.y0) - t.region.x0;
                for (int x = xa; x < xb; ++x) {
                    const size_t j = size_t(x);
                    const Rgb& c = src[x];
                    if (row.count[j] == 1) {
                        out.at(x, y) = c;
                        continue;
                    }
                    if (row.seen[j] == 0) {
                        row.first[j] = c;
                    } else if (!(row.first[j] == c)) {
                        row.all_equal[j] = 0;
                    }
                    ++row.seen[j];
                    const double w = blend_weight(placed, x, y);
                    row.acc[3 * j] += w * c.x;
                    row.acc[3 * j + 1] += w * c.y;
                    row.acc[3 * j + 2] += w * c.z;
                    row.wsum[j] += w;
                }
            }
            for (int x = 0; x < width; ++x) {
                const size_t j = size_t(x);
                if (row.count[j] < 2) continue;
                if (row.all_equal[j] || row.wsum[j] <= 0) {
                    out.at(x, y) = row.first[j];
                } else {
                    out.at(x, y) = Rgb(float(row.acc[3 * j] / row.wsum[j]),
                                       float(row.acc[3 * j + 1] / row.wsum[j]),
                                       float(row.acc[3 * j + 2] / row.wsum[j]));
                }
                // Cleared for the next row here, where they were used.
                row.acc[3 * j] = row.acc[3 * j + 1] = row.acc[3 * j + 2] = 0;
                row.wsum[j] = 0;
                row.seen[j] = 0;
                row.all_equal[j] = 1;
            }
            if (!any_edge_sums) return;
            // The pixels that edge sums hold: the sums of every tile that holds them.
            thread_local std::vector<FixedPixel> sums;
            thread_local std::vector<uint8_t> held_here;
            sums.assign(size_t(width), FixedPixel{});
            held_here.assign(size_t(width), 0);
            for (size_t i : active) {
                if (!tiles[i].edge_sums || y < reach[i].y0 || y >= reach[i].y1) continue;
                held[i]->edges.for_each_in_row(y, [&](int x, const FixedPixel& p) {
                    sums[size_t(x)] += p;
                    held_here[size_t(x)] = 1;
                });
            }
            for (int x = 0; x < width; ++x)
                if (held_here[size_t(x)]) out.at(x, y) = pixel_from_sums(sums[size_t(x)]);
        });
    }
    if (stats) *stats = counted;
    return out;
}

}  // namespace yafrid
