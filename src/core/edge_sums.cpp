// Edge sums: where a tile's pixels need its neighbours' samples, and their varint encoding.
#include "core/edge_sums.h"

namespace yafrid {

Region edge_sums_interior(const Region& tile, int frame_width, int frame_height) {
    Region r{tile.x0 > 0 ? tile.x0 + 1 : tile.x0, tile.y0 > 0 ? tile.y0 + 1 : tile.y0,
             tile.x1 < frame_width ? tile.x1 - 1 : tile.x1,
             tile.y1 < frame_height ? tile.y1 - 1 : tile.y1};
    return r.empty() ? Region{} : r;
}

EdgeSums::EdgeSums(const Region& tile, int frame_width, int frame_height)
    : area_(grow_region(tile, 1, frame_width, frame_height)),
      interior_(edge_sums_interior(tile, frame_width, frame_height)),
      values_(size_t(area_.area() - interior_.area())) {}

size_t EdgeSums::row_start(int y) const {
    const size_t aw = size_t(area_.width());
    if (interior_.empty()) return size_t(y - area_.y0) * aw;
    const size_t rest = aw - size_t(interior_.width());  // pixels held in a row beside it
    const size_t above = size_t(std::min(y, interior_.y0) - area_.y0);
    const size_t beside = size_t(std::clamp(y, interior_.y0, interior_.y1) - interior_.y0);
    const size_t below = size_t(std::max(y, interior_.y1) - interior_.y1);
    return (above + below) * aw + beside * rest;
}

size_t EdgeSums::index(int x, int y) const {
    const size_t i = row_start(y);
    if (interior_.empty() || y < interior_.y0 || y >= interior_.y1) return i + size_t(x - area_.x0);
    return i + (x < interior_.x0 ? size_t(x - area_.x0)
                                 : size_t(interior_.x0 - area_.x0) + size_t(x - interior_.x1));
}

namespace {

using Unsigned = unsigned __int128;
// |value| < 2^100: nine tiles' sums of such values cannot overflow 127 bits.
constexpr Unsigned kMagnitudeLimit = Unsigned(1) << 100;

void put_varint(std::string& out, FixedSum v) {
    Unsigned z = (Unsigned(v) << 1) ^ Unsigned(v >> 127);  // zigzag: small magnitudes, few bytes
    while (z >= 0x80) {
        out.push_back(char(uint8_t(z) | 0x80));
        z >>= 7;
    }
    out.push_back(char(uint8_t(z)));
}

}  // namespace

std::string encode_edge_sums(const EdgeSums& sums) {
    std::string out;
    out.reserve(sums.size() * 4 * 6);
    for (const FixedPixel& p : sums.values())
        for (int c = 0; c < 4; ++c) put_varint(out, p.v[c]);
    return out;
}

Result<EdgeSums> decode_edge_sums(std::string_view bytes, const Region& tile, int frame_width,
                                  int frame_height) {
    EdgeSums sums(tile, frame_width, frame_height);
    const size_t count = sums.size() * 4;
    size_t at = 0, n = 0;
    for (FixedPixel& p : sums.values()) {
        for (int c = 0; c < 4; ++c, ++n) {
            Unsigned z = 0;
            int shift = 0;
            for (;;) {
                if (at >= bytes.size())
                    return make_error(ErrorCode::kInvalidArgument,
                                      "edge sums: the data ends in value {} of {}", n + 1, count);
                const uint8_t b = uint8_t(bytes[at++]);
                if (shift > 98)  // 15 bytes hold 105 bits: more than any value may have
                    return make_error(ErrorCode::kInvalidArgument,
                                      "edge sums: value {} of {} is longer than 15 bytes", n + 1,
                                      count);
                z |= Unsigned(b & 0x7f) << shift;
                shift += 7;
                if (!(b & 0x80)) break;
            }
            const Unsigned magnitude = (z >> 1) + (z & 1);  // |v|: z = 2|v| or 2|v| - 1
            if (magnitude >= kMagnitudeLimit)
                return make_error(ErrorCode::kInvalidArgument,
                                  "edge sums: value {} of {} is 2^100 or more in magnitude", n + 1,
                                  count);
            p.v[c] = (z & 1) ? -FixedSum(magnitude) : FixedSum(magnitude);
        }
    }
    if (at != bytes.size())
        return make_error(ErrorCode::kInvalidArgument,
                          "edge sums: {} bytes after the last of the {} values", bytes.size() - at,
                          count);
    return sums;
}

}  // namespace yafrid
