// Fuzzes what the server does with a provider's render result before it stores it: the tile's
// pixels and edge sums decoded against a tile's place in the frame (the first two bytes choose
// it), then, if they decode, composed with a neighbour as the server composes a frame.
#include <string>

#include "fuzz_util.h"
#include "grid/wire.h"
#include "server/compose.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    (void)yafrid::fuzz::work_dir();  // logging off
    if (size < 2) return 0;
    using yafrid::Region;
    constexpr int kWidth = 24, kHeight = 16;
    // A tile of the frame: its corner and size from the first two bytes (down to 1 x 1).
    const int x0 = data[0] % 16, y0 = data[1] % 8;
    const int w = 1 + (data[0] / 16) % (kWidth - x0), h = 1 + (data[1] / 8) % (kHeight - y0);
    const Region tile{x0, y0, x0 + w, y0 + h};
    const std::string bytes(reinterpret_cast<const char*>(data + 2), size - 2);
    (void)yafrid::decode_tile_result(bytes, tile, kWidth, kHeight, false);
    auto result = yafrid::decode_tile_result(bytes, tile, kWidth, kHeight, true);
    if (!result.ok()) return 0;
    // The whole frame as that tile and one-pixel tiles around it, all with its sums' shape
    // rules: composition adds what the decoder let through.
    std::vector<yafrid::StreamedTile> tiles;
    std::vector<yafrid::TileResult> results;
    for (int y = 0; y < kHeight; ++y)
        for (int x = 0; x < kWidth; ++x) {
            if (tile.contains(x, y)) continue;
            const Region one{x, y, x + 1, y + 1};
            tiles.push_back({one, one, true});
            results.push_back({yafrid::Image(1, 1), yafrid::EdgeSums(one, kWidth, kHeight)});
        }
    tiles.push_back({tile, tile, true});
    results.push_back(std::move(result.value()));
    auto frame = yafrid::compose_frame_streamed(
        kWidth, kHeight, tiles,
        [&](size_t i) -> yafrid::Result<yafrid::TileResult> { return results[i]; }, nullptr, 1);
    (void)frame;
    return 0;
}
