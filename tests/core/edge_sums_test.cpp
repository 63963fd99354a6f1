// Edge sums: which pixels a tile holds sums for, fixed point that adds in any order, and the
// varint encoding's round trip and its errors (a provider may send anything).
#include "core/edge_sums.h"

#include <gtest/gtest.h>

#include <map>
#include <random>

namespace yafrid {
namespace {

// Every pixel of the area but the interior, each once, in row order; at() finds each.
TEST(EdgeSumsTest, HoldsTheAreaLessTheInteriorEachPixelOnceInRowOrder) {
    const int w = 40, h = 30;
    for (Region tile :
         {Region{10, 10, 20, 18}, Region{0, 0, 12, 9}, Region{30, 25, 40, 30}, Region{0, 0, 40, 30},
          Region{5, 5, 6, 20}, Region{5, 5, 7, 7}, Region{0, 4, 40, 5}, Region{0, 4, 40, 10}}) {
        SCOPED_TRACE(tile.to_string());
        EdgeSums e(tile, w, h);
        EXPECT_EQ(e.area(), grow_region(tile, 1, w, h));
        size_t expected = 0;
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x) {
                // A pixel is the tile's alone when its neighbourhood in the frame is in the tile.
                const bool alone = tile.contains(x, y) && (x == 0 || tile.contains(x - 1, y)) &&
                                   (x == w - 1 || tile.contains(x + 1, y)) &&
                                   (y == 0 || tile.contains(x, y - 1)) &&
                                   (y == h - 1 || tile.contains(x, y + 1));
                const bool held = e.area().contains(x, y) && !alone;
                EXPECT_EQ(e.contains(x, y), held) << x << "," << y;
                if (held) ++expected;
            }
        ASSERT_EQ(e.size(), expected);
        size_t i = 0;
        int last_y = -1, last_x = -1;
        e.for_each([&](int x, int y, const FixedPixel&) {
            EXPECT_TRUE(y > last_y || (y == last_y && x > last_x)) << x << "," << y;
            EXPECT_EQ(&e.at(x, y), &e.values()[i]) << x << "," << y;
            last_x = x;
            last_y = y;
            ++i;
        });
        EXPECT_EQ(i, expected);
    }
}

// Integer sums: the same values added in any order are the same bits, where doubles are not.
TEST(EdgeSumsTest, FixedPointSumsAreTheSameInAnyOrder) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> light(0.0, 1.0);
    std::vector<double> values;
    for (int i = 0; i < 1000; ++i) values.push_back(std::pow(light(rng), 8) * 1000.0);
    FixedSum forward = 0, backward = 0;
    double dforward = 0, dbackward = 0;
    for (double v : values) {
        forward += to_fixed(v);
        dforward += v;
    }
    for (auto it = values.rbegin(); it != values.rend(); ++it) {
        backward += to_fixed(*it);
        dbackward += *it;
    }
    EXPECT_TRUE(forward == backward);
    EXPECT_NE(dforward, dbackward);  // why fixed point: the doubles' low bits differ
    EXPECT_NEAR(double(forward) / kFixedScale, dforward, 1e-6 * dforward);
    // Absurd light is clamped, not wrapped.
    EXPECT_EQ(to_fixed(1e30), int64_t(kFixedLimit));
    EXPECT_EQ(to_fixed(-1e30), -int64_t(kFixedLimit));
    FixedPixel p;
    p.v[0] = to_fixed(3.0);
    p.v[1] = to_fixed(1.5);
    p.v[3] = to_fixed(2.0);
    EXPECT_EQ(pixel_from_sums(p), Rgb(1.5f, 0.75f, 0.0f));
    EXPECT_EQ(pixel_from_sums(FixedPixel{}), Rgb(0.0f));
}

TEST(EdgeSumsTest, EncodingRoundTripsAndBadBytesAreClearErrors) {
    const Region tile{8, 8, 24, 20};
    EdgeSums e(tile, 64, 48);
    std::mt19937_64 rng(3);
    for (FixedPixel& p : e.values())
        for (int c = 0; c < 4; ++c)
            p.v[c] =
                FixedSum(int64_t(rng() >> 1)) * FixedSum(int64_t(rng() % 5000)) * (c == 2 ? -1 : 1);
    e.values()[0].v[0] = 0;
    e.values()[1].v[1] = (FixedSum(1) << 99) - 1;  // the largest magnitude allowed, either sign
    e.values()[2].v[2] = -((FixedSum(1) << 99) - 1);
    const std::string bytes = encode_edge_sums(e);
    auto back = decode_edge_sums(bytes, tile, 64, 48);
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_TRUE(back->values() == e.values());

    auto message = [&](std::string_view b, const Region& r) {
        auto d = decode_edge_sums(b, r, 64, 48);
        EXPECT_FALSE(d.ok());
        return d.ok() ? std::string() : d.error().message;
    };
    EXPECT_NE(message(std::string_view(bytes).substr(0, bytes.size() - 1), tile).find("ends in"),
              std::string::npos);
    EXPECT_NE(message(bytes + "x", tile).find("1 bytes after the last"), std::string::npos);
    // Another tile's shape: too few or too many values for it.
    EXPECT_FALSE(decode_edge_sums(bytes, Region{8, 8, 24, 21}, 64, 48).ok());
    EXPECT_FALSE(decode_edge_sums(bytes, Region{8, 8, 24, 19}, 64, 48).ok());
    // A value of 2^100 or more, and one that never ends.
    EdgeSums big(tile, 64, 48);
    big.values()[5].v[3] = FixedSum(1) << 100;
    EXPECT_NE(message(encode_edge_sums(big), tile).find("2^100"), std::string::npos);
    EXPECT_NE(message(std::string(40, '\xff'), tile).find("longer than 15 bytes"),
              std::string::npos);
}

}  // namespace
}  // namespace yafrid
