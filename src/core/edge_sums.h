// Splatted light as exact sums. A splatted sample counts in the 3 x 3 pixels around it, so a
// pixel at a tile's edge is made from the tile's samples and its neighbours'. Summed in fixed
// point, those sums are integers: added in any order, from any tiling, they are the same bits,
// so a tile can hand in the sums it has for its edge pixels and the ring around it instead of
// tracing that ring itself, and the composed pixels still equal a direct render's bit for bit.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/image.h"
#include "util/error.h"

namespace yafrid {

// A sum of fixed-point values: 2^-32 of a unit each (light and filter weights), 128 bits wide.
// The renderer sums each pixel's own samples in double (in sample order: the same bits in any
// unit, since a unit traces all of a pixel's samples) and adds those per-pixel sums, one per
// pixel they reach, in fixed point.
using FixedSum = __int128;
inline constexpr double kFixedScale = 4294967296.0;  // 2^32
// A single contribution (a pixel's samples' sum) is clamped to +-2^62 (about 1.07e9 in light): no
// light is that bright, and a sum of 2^64 of them still fits.
inline constexpr double kFixedLimit = 4611686018427387904.0;  // 2^62

// v in fixed point, rounded to the nearest (the same bits on every machine). v must not be NaN.
inline int64_t to_fixed(double v) {
    return std::llrint(std::clamp(v * kFixedScale, -kFixedLimit, kFixedLimit));
}

// One pixel's sums: light (red, green, blue), each sample's times its filter weight, and the
// weights.
struct FixedPixel {
    FixedSum v[4] = {0, 0, 0, 0};
    FixedPixel& operator+=(const FixedPixel& o) {
        for (int c = 0; c < 4; ++c) v[c] += o.v[c];
        return *this;
    }
    bool operator==(const FixedPixel&) const = default;
};

// The pixel of these sums: light / weight (black where nothing weighs: every sample around it
// was dropped).
inline Rgb pixel_from_sums(const FixedPixel& p) {
    if (p.v[3] <= 0) return Rgb(0.0f);
    const double w = double(p.v[3]);
    return Rgb(float(double(p.v[0]) / w), float(double(p.v[1]) / w), float(double(p.v[2]) / w));
}

// A tile's sums over the pixels its samples reach that it cannot make alone: the area (the tile
// grown by one pixel, in the frame) less the interior (the tile's pixels whose neighbourhood lies
// in the tile: at the frame's edge a pixel has no neighbour outside). Kept in the area's row
// order, the interior skipped.
class EdgeSums {
  public:
    EdgeSums() = default;
    EdgeSums(const Region& tile, int frame_width, int frame_height);

    const Region& area() const { return area_; }
    const Region& interior() const { return interior_; }
    bool contains(int x, int y) const { return area_.contains(x, y) && !interior_.contains(x, y); }
    size_t size() const { return values_.size(); }
    // (x, y) must be contained.
    FixedPixel& at(int x, int y) { return values_[index(x, y)]; }
    const FixedPixel& at(int x, int y) const { return values_[index(x, y)]; }
    std::vector<FixedPixel>& values() { return values_; }
    const std::vector<FixedPixel>& values() const { return values_; }
    // Calls f(x, sums) for every pixel held in row y (of the area), in order.
    template <typename F>
    void for_each_in_row(int y, F&& f) const {
        if (y < area_.y0 || y >= area_.y1) return;
        const bool split = y >= interior_.y0 && y < interior_.y1;  // the interior is in this row
        const FixedPixel* v = values_.data() + row_start(y);
        for (int x = area_.x0; x < area_.x1; ++x) {
            if (split && x == interior_.x0) x = interior_.x1;
            if (x >= area_.x1) break;
            f(x, *v++);
        }
    }
    // Calls f(x, y, sums) for every pixel held, in order.
    template <typename F>
    void for_each(F&& f) const {
        for (int y = area_.y0; y < area_.y1; ++y)
            for_each_in_row(y, [&](int x, const FixedPixel& p) { f(x, y, p); });
    }

  private:
    size_t row_start(int y) const;  // the index of row y's first pixel held
    size_t index(int x, int y) const;

    Region area_, interior_;
    std::vector<FixedPixel> values_;
};

// The interior of a tile of a width x height frame: the tile less its edge pixels on every side
// that is not the frame's (empty if nothing is left).
Region edge_sums_interior(const Region& tile, int frame_width, int frame_height);

// A tile as rendered: its pixels (its region's) and, for a tile with edge sums, those.
struct TileResult {
    Image pixels;
    EdgeSums edges;
};

// On the wire, after the tile's float pixels: each pixel's four sums, in order, as zigzag LEB128
// varints. Decoding checks the count and that every value is below 2^100 in magnitude (a sum
// of nine tiles' cannot overflow).
std::string encode_edge_sums(const EdgeSums& sums);
Result<EdgeSums> decode_edge_sums(std::string_view bytes, const Region& tile, int frame_width,
                                  int frame_height);

}  // namespace yafrid
