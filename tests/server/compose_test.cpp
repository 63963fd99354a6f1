// Composition: the linear blend across overlap bands, and exactness where tiles agree.
#include "server/compose.h"

#include <gtest/gtest.h>

#include <array>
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

// A frame of splatted tiles with edge sums, as a renderer would hand them in: every source pixel
// gives random fixed-point light to its 3 x 3 neighbours; each tile's pixels are its own sums'
// (exact inside, partial at its edges) and its edge sums hold what it gave outside its interior.
struct SplatTiling {
    int width, height;
    std::vector<StreamedTile> tiles;
    std::vector<TileResult> results;
    Image truth;
    SplatTiling(int w, int h, int size, uint32_t seed) : width(w), height(h), truth(w, h) {
        std::mt19937_64 rng(seed);
        // gift[source][k]: what source pixel gives to its k-th neighbour (dy, dx in -1..1).
        std::vector<std::array<FixedPixel, 9>> gift(size_t(w) * h);
        std::vector<FixedPixel> total(size_t(w) * h);
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x)
                for (int k = 0; k < 9; ++k) {
                    const int nx = x + k % 3 - 1, ny = y + k / 3 - 1;
                    if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
                    FixedPixel& g = gift[size_t(y) * w + x][size_t(k)];
                    for (int c = 0; c < 4; ++c) g.v[c] = FixedSum(rng() >> 20);
                    total[size_t(ny) * w + nx] += g;
                }
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x) truth.at(x, y) = pixel_from_sums(total[size_t(y) * w + x]);
        for (int y0 = 0; y0 < h; y0 += size)
            for (int x0 = 0; x0 < w; x0 += size) {
                const Region r{x0, y0, std::min(x0 + size, w), std::min(y0 + size, h)};
                const Region area = grow_region(r, 1, w, h);
                std::vector<FixedPixel> own(size_t(area.area()));
                for (int y = r.y0; y < r.y1; ++y)
                    for (int x = r.x0; x < r.x1; ++x)
                        for (int k = 0; k < 9; ++k) {
                            const int nx = x + k % 3 - 1, ny = y + k / 3 - 1;
                            if (!area.contains(nx, ny)) continue;
                            own[size_t(ny - area.y0) * area.width() + (nx - area.x0)] +=
                                gift[size_t(y) * w + x][size_t(k)];
                        }
                TileResult t{Image(r.width(), r.height()), EdgeSums(r, w, h)};
                for (int y = r.y0; y < r.y1; ++y)
                    for (int x = r.x0; x < r.x1; ++x)
                        t.pixels.at(x - r.x0, y - r.y0) = pixel_from_sums(
                            own[size_t(y - area.y0) * area.width() + (x - area.x0)]);
                for (int y = area.y0; y < area.y1; ++y)
                    for (int x = area.x0; x < area.x1; ++x)
                        if (t.edges.contains(x, y))
                            t.edges.at(x, y) =
                                own[size_t(y - area.y0) * area.width() + (x - area.x0)];
                tiles.push_back(StreamedTile{r, r, true});
                results.push_back(std::move(t));
            }
    }
};

// The edge pixels are made from every tile's sums, the rest copied: the frame is the truth bit
// for bit, a band of rows at a time, on any threads; a tile's ring reaches the band above it.
TEST(ComposeTest, TilesWithEdgeSumsComposeToTheWholeSumsExactly) {
    for (int size : {5, 16, 40}) {
        SplatTiling t(97, 70, size, uint32_t(size));
        for (int threads : {1, 3}) {
            auto out = compose_frame_streamed(
                t.width, t.height, t.tiles,
                [&](size_t i) -> Result<TileResult> { return t.results[i]; }, nullptr, threads);
            ASSERT_TRUE(out.ok()) << out.error().message;
            size_t differ = 0;
            for (int y = 0; y < t.height; ++y)
                for (int x = 0; x < t.width; ++x) differ += !(out->at(x, y) == t.truth.at(x, y));
            EXPECT_EQ(differ, 0u) << size << " px, " << threads << " threads";
        }
    }
    // Edge sums of another shape than the tile's are an error, not a wrong frame.
    SplatTiling t(40, 40, 16, 1);
    auto wrong =
        compose_frame_streamed(t.width, t.height, t.tiles, [&](size_t i) -> Result<TileResult> {
            TileResult r = t.results[i];
            if (i == 4) r.edges = EdgeSums(Region{0, 0, 3, 3}, 40, 40);
            return r;
        });
    ASSERT_FALSE(wrong.ok());
    EXPECT_NE(wrong.error().message.find("tile 4: edge sums over"), std::string::npos)
        << wrong.error().message;
}

}  // namespace
}  // namespace yafrid
