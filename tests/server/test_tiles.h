// A made-up tile's upload as a provider hands it in: its pixels and, where the assignment asks
// for them, edge sums that give each of its edge pixels its own value (and nothing to the ring
// around it), so the composed frame holds every tile's pixels as they are.
#pragma once

#include <string>

#include "core/edge_sums.h"
#include "grid/wire.h"

namespace yafrid::test {

inline std::string result_bytes(const Image& tile, const WorkAssignment& w) {
    if (!w.edge_sums) return encode_tile(tile);
    EdgeSums edges(w.region, w.settings.width, w.settings.height);
    for (int y = w.region.y0; y < w.region.y1; ++y)
        for (int x = w.region.x0; x < w.region.x1; ++x) {
            if (!edges.contains(x, y)) continue;
            const Rgb& c = tile.at(x - w.region.x0, y - w.region.y0);
            FixedPixel& p = edges.at(x, y);
            for (int k = 0; k < 3; ++k) p.v[k] = to_fixed(double(c[k]));
            p.v[3] = to_fixed(1.0);
        }
    return encode_tile_result(tile, &edges);
}

}  // namespace yafrid::test
