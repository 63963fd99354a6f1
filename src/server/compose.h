// Composition of a frame from its tiles: each tile is blended in with a linear-interpolation mask
// across the overlap bands it shares with its neighbours (the paper's seam smoothing).
#pragma once

#include <functional>
#include <vector>

#include "core/edge_sums.h"
#include "core/image.h"
#include "util/error.h"

namespace yafrid {

struct ComposeTile {
    Region region;  // where the tile's pixels lie in the frame (the tile grown by the overlap)
    Region core;    // the tile proper; region minus core is its overlap band
    const Image* pixels = nullptr;  // region.width() x region.height()
};

// Tiles must cover the frame. Where two tiles overlap (2 x the band: each grows into the other's
// core) the weight of each falls linearly to 0 at its region's edge and the pair sums to 1, so
// neighbours cross-fade. Where every tile covering a
// pixel holds the same value (equal parameters: tiles are bit-identical to the full frame), that
// value is kept exactly, so the frame equals a direct render bit for bit.
Image compose_frame(int width, int height, const std::vector<ComposeTile>& tiles);

// A tile of a streamed composition: where it lies; its pixels come from the loader when the
// composition reaches its first row. A tile with edge sums (a splatted tile that traced only its
// own pixels: region == core) reaches one pixel further, and the frame's pixels that edge sums
// hold are made from the sums of every tile that holds them (core/edge_sums.h), not blended.
struct StreamedTile {
    Region region;
    Region core;
    bool edge_sums = false;
};
struct ComposeStats {
    size_t loads = 0;      // tiles loaded (each once)
    size_t most_held = 0;  // tiles held at once, at most
};
// compose_frame with the tiles streamed: the frame is composed in bands of rows, top to bottom;
// a tile is loaded (load(i), tiles[i]'s pixels, region-sized) when the first band it reaches
// begins and let go once the composition has passed its last row, so only the tiles that
// reach one band are held, not all. Bands and the rows within a band are composed on `threads`
// threads (0: the machine's); each pixel's tiles are summed in their order in `tiles`, so the
// frame is bit-identical to compose_frame's. The first load error is returned.
Result<Image> compose_frame_streamed(int width, int height, const std::vector<StreamedTile>& tiles,
                                     const std::function<Result<Image>(size_t)>& load,
                                     ComposeStats* stats = nullptr, int threads = 0);
Result<Image> compose_frame_streamed(int width, int height, const std::vector<StreamedTile>& tiles,
                                     const std::function<Result<TileResult>(size_t)>& load,
                                     ComposeStats* stats = nullptr, int threads = 0);

// The weight of a pixel (x, y) of the frame in a tile: product of the ramps in x and y.
float blend_weight(const ComposeTile& tile, int x, int y);

}  // namespace yafrid
