// Composition: the linear blend across overlap bands, and exactness where tiles agree.
#include "server/compose.h"

#include <gtest/gtest.h>

#include <random>

namespace yafrid {
namespace {

Image filled(const Region& r, Rgb c) {
    Image img(r.width(), r.height());
    for (Rgb& p : img.pixels()) p = c;
    return img;
}

TEST(ComposeTest, TilesWithEqualPixelsComposeExactly) {
    // Two tiles of one 8x2 frame meeting at x = 4, each grown by 2 pixels; same values inside
    // the overlap (as with equal render parameters) must give those values bit for bit.
    Region left_core{0, 0, 4, 2}, right_core{4, 0, 8, 2};
    Region left{0, 0, 6, 2}, right{2, 0, 8, 2};
    Image frame(8, 2);
    for (int y = 0; y < 2; ++y)
        for (int x = 0; x < 8; ++x)
            frame.at(x, y) = Rgb(0.1f * x + 0.013f, 0.7f / (x + 1), float(y));
    Image a = frame.crop(left), b = frame.crop(right);
    Image out = compose_frame(8, 2, {{left, left_core, &a}, {right, right_core, &b}});
    for (int y = 0; y < 2; ++y)
        for (int x = 0; x < 8; ++x) EXPECT_TRUE(out.at(x, y) == frame.at(x, y)) << x;
}

TEST(ComposeTest, OverlapBandCrossFadesLinearly) {
    Region left_core{0, 0, 4, 1}, right_core{4, 0, 8, 1};
    Region left{0, 0, 6, 1}, right{2, 0, 8, 1};
    Image a = filled(left, Rgb(1.0f)), b = filled(right, Rgb(0.0f));
    Image out = compose_frame(8, 1, {{left, left_core, &a}, {right, right_core, &b}});
    // Outside the band each tile alone.
    EXPECT_EQ(out.at(0, 0).x, 1.0f);
    EXPECT_EQ(out.at(1, 0).x, 1.0f);
    EXPECT_EQ(out.at(6, 0).x, 0.0f);
    EXPECT_EQ(out.at(7, 0).x, 0.0f);
    // Inside: monotonic fall from 1 to 0, symmetric about the seam at x = 4.
    for (int x = 2; x < 6; ++x) {
        EXPECT_GT(out.at(x, 0).x, 0.0f);
        EXPECT_LT(out.at(x, 0).x, 1.0f);
        EXPECT_GT(out.at(x - 1, 0).x, out.at(x, 0).x);
    }
    EXPECT_NEAR(out.at(3, 0).x + out.at(4, 0).x, 1.0f, 1e-6f);
    EXPECT_NEAR(out.at(2, 0).x + out.at(5, 0).x, 1.0f, 1e-6f);
    // The weights are linear ramps: equal steps across the band.
    float step1 = out.at(2, 0).x - out.at(3, 0).x, step2 = out.at(3, 0).x - out.at(4, 0).x;
    EXPECT_NEAR(step1, step2, 1e-6f);
}

TEST(ComposeTest, WeightIsOneInTheCoreAndFallsToTheRegionEdge) {
    ComposeTile t{Region{0, 0, 10, 10}, Region{2, 2, 8, 8}, nullptr};
    EXPECT_EQ(blend_weight(t, 5, 5), 1.0f);
    EXPECT_LT(blend_weight(t, 0, 5), blend_weight(t, 1, 5));
    EXPECT_GT(blend_weight(t, 0, 5), 0.0f);
    EXPECT_EQ(blend_weight(t, 10, 5), 0.0f);
    EXPECT_NEAR(blend_weight(t, 0, 0), blend_weight(t, 0, 5) * blend_weight(t, 5, 0), 1e-7f);
}

// A frame cut into tiles of `size` grown by `band`, each tile of its own noise (as tiles with
// different parameters are), so that the bands really blend.
struct NoisyTiling {
    std::vector<StreamedTile> tiles;
    std::vector<Image> images;
    NoisyTiling(int width, int height, int size, int band, uint32_t seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<float> u(0.0f, 4.0f);
        for (int y = 0; y < height; y += size)
            for (int x = 0; x < width; x += size) {
                Region core{x, y, std::min(x + size, width), std::min(y + size, height)};
                Region region{std::max(x - band, 0), std::max(y - band, 0),
                              std::min(core.x1 + band, width), std::min(core.y1 + band, height)};
                tiles.push_back({region, core});
                Image img(region.width(), region.height());
                for (Rgb& p : img.pixels()) p = Rgb(u(rng), u(rng), u(rng));
                images.push_back(std::move(img));
            }
    }
};

// The blend as its definition says, pixel by pixel over every tile in order: the weighted mean
// of the tiles covering a pixel, or their value where they all agree.
Image reference_blend(int width, int height, const NoisyTiling& t) {
    Image out(width, height);
    for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x) {
            double acc[3] = {0, 0, 0}, wsum = 0;
            int count = 0;
            bool equal = true;
            Rgb first;
            for (size_t i = 0; i < t.tiles.size(); ++i) {
                const StreamedTile& s = t.tiles[i];
                if (!s.region.contains(x, y)) continue;
                const Rgb& c = t.images[i].at(x - s.region.x0, y - s.region.y0);
                if (count++ == 0)
                    first = c;
                else if (!(first == c))
                    equal = false;
                double w = blend_weight(ComposeTile{s.region, s.core, nullptr}, x, y);
                acc[0] += w * c.x;
                acc[1] += w * c.y;
                acc[2] += w * c.z;
                wsum += w;
            }
            out.at(x, y) = equal || wsum <= 0 ? first
                                              : Rgb(float(acc[0] / wsum), float(acc[1] / wsum),
                                                    float(acc[2] / wsum));
        }
    return out;
}

// Streamed composition holds the tiles of a band of rows, not all; loads each once; gives the
// blend's definition bit for bit on any number of threads.
TEST(ComposeTest, StreamedCompositionHoldsABandOfTilesAndEqualsTheBlend) {
    const int width = 96, height = 1000;
    NoisyTiling t(width, height, 16, 3, 7);  // 6 x 63 = 378 tiles
    Image expected = reference_blend(width, height, t);
    for (int threads : {1, 4}) {
        ComposeStats stats;
        auto out = compose_frame_streamed(
            width, height, t.tiles, [&](size_t i) -> Result<Image> { return t.images[i]; }, &stats,
            threads);
        ASSERT_TRUE(out.ok()) << out.error().message;
        EXPECT_EQ(stats.loads, t.tiles.size());
        // A 32-row band reaches at most 4 tile rows (16 px, grown by 3): 24 of 378 tiles.
        EXPECT_LE(stats.most_held, 4u * 6u) << threads;
        size_t differ = 0;
        for (int y = 0; y < height; ++y)
            for (int x = 0; x < width; ++x) differ += !(out->at(x, y) == expected.at(x, y));
        EXPECT_EQ(differ, 0u) << threads << " threads";
    }
}

TEST(ComposeTest, AStreamedTileThatCannotBeLoadedOrHasTheWrongSizeIsAnError) {
    NoisyTiling t(64, 64, 16, 2, 3);
    auto failing = compose_frame_streamed(64, 64, t.tiles, [&](size_t i) -> Result<Image> {
        if (i == 9) return make_error(ErrorCode::kNotFound, "unit 9: gone");
        return t.images[i];
    });
    ASSERT_FALSE(failing.ok());
    EXPECT_NE(failing.error().message.find("unit 9: gone"), std::string::npos);
    auto wrong = compose_frame_streamed(64, 64, t.tiles, [&](size_t i) -> Result<Image> {
        return i == 5 ? Image(3, 3) : t.images[i];
    });
    ASSERT_FALSE(wrong.ok());
    EXPECT_NE(wrong.error().message.find("tile 5: 3x3 pixels"), std::string::npos)
        << wrong.error().message;
}

}  // namespace
}  // namespace yafrid
