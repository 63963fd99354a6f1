// The pixel filter's importance sampling: samples fall as the Blackman-Harris window says.
#include "render/sampling.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace yafrid {
namespace {

// 2^16 evenly spaced u, binned into 30 bins across the window: each bin holds the share of the
// window's integral over it (midpoint rule, 200 points a bin), within 0.5 % of the largest bin.
TEST(PixelFilterTest, BlackmanHarrisSamplesFollowTheWindow) {
    constexpr int kBins = 30, kSamples = 1 << 16;
    const double half = 0.5 * kBlackmanHarrisWidth, bin = kBlackmanHarrisWidth / kBins;
    std::vector<double> found(kBins, 0), expected(kBins, 0);
    double total = 0;
    for (int b = 0; b < kBins; ++b) {
        for (int k = 0; k < 200; ++k) {
            double x = -half + bin * (b + (k + 0.5) / 200);
            expected[size_t(b)] += blackman_harris_filter(float(x));
        }
        total += expected[size_t(b)];
    }
    double largest = 0;
    for (double& e : expected) largest = std::max(largest, e /= total);
    double sum = 0;
    for (int i = 0; i < kSamples; ++i) {
        const float u = (i + 0.5f) / kSamples;
        const Vec2f s = sample_blackman_harris_filter(Vec2f(u, 1 - u));
        ASSERT_LE(std::abs(s.x), half);
        ASSERT_NEAR(s.x, -s.y, 2e-3f) << "the window is symmetric";
        sum += s.x;
        const int b = std::min(kBins - 1, int((s.x + half) / bin));
        found[size_t(b)] += 1.0 / kSamples;
    }
    EXPECT_NEAR(sum / kSamples, 0.0, 1e-4);
    for (int b = 0; b < kBins; ++b)
        EXPECT_NEAR(found[size_t(b)], expected[size_t(b)], 0.005 * largest) << "bin " << b;
    // The samples' spread is the window's own (integrated), about the old tent's 0.408 px.
    double var = 0, window_var = 0, window = 0;
    for (int i = 0; i < kSamples; ++i) {
        const float s = sample_blackman_harris_filter(Vec2f((i + 0.5f) / kSamples, 0.5f)).x;
        var += double(s) * s / kSamples;
        const double x = -half + kBlackmanHarrisWidth * (i + 0.5) / kSamples;
        window += blackman_harris_filter(float(x));
        window_var += x * x * blackman_harris_filter(float(x));
    }
    EXPECT_NEAR(std::sqrt(var), std::sqrt(window_var / window), 0.002);
    EXPECT_NEAR(std::sqrt(var), 0.43, 0.02);
}

// A sample's weights in the pixels before, at and after it are the window at its distance from
// their centres (to the table's interpolation, 1e-5 of the peak), mirror images for u and 1 - u,
// and never negative; its own pixel's weight is at least the window a third of the way out.
TEST(PixelFilterTest, SplatWeightsAreTheWindowAtTheThreePixelCentres) {
    const float peak = blackman_harris_filter(0);
    EXPECT_NEAR(peak, 1.0f, 1e-6f);
    const float least_own = blackman_harris_filter(0.5f);
    EXPECT_GT(least_own, 0.4f);
    constexpr int kSteps = 1 << 14;
    for (int i = 0; i <= kSteps; ++i) {
        const float u = std::min(float(i) / kSteps, 0x1.fffffep-1f);
        const SplatWeights w = blackman_harris_splat(u);
        ASSERT_NEAR(w.w[0], blackman_harris_filter(u + 0.5f), 1e-5f * peak) << u;
        ASSERT_NEAR(w.w[1], blackman_harris_filter(u - 0.5f), 1e-5f * peak) << u;
        ASSERT_NEAR(w.w[2], blackman_harris_filter(u - 1.5f), 1e-5f * peak) << u;
        for (float v : w.w) ASSERT_GE(v, 0.0f) << u;
        ASSERT_GE(w.w[1], least_own - 1e-5f) << u;
        const SplatWeights m = blackman_harris_splat(1 - u);
        ASSERT_NEAR(w.w[0], m.w[2], 2e-5f * peak) << u;
        ASSERT_NEAR(w.w[1], m.w[1], 2e-5f * peak) << u;
    }
}

// Copies of the window one pixel apart sum to nearly the same everywhere (within 7 % peak to
// peak; spanning 1.5 pixels they would vary ninefold), so the pixels share a sharp feature's light
// nearly alike whatever its sub-pixel position.
TEST(PixelFilterTest, ShiftedWindowsSumToNearlyOne) {
    double lo = 1e9, hi = 0;
    for (int k = 0; k < 100; ++k) {
        const double p = k / 100.0;
        double sum = 0;
        for (int c = -3; c <= 3; ++c) sum += blackman_harris_filter(float(p - c));
        lo = std::min(lo, sum);
        hi = std::max(hi, sum);
    }
    EXPECT_LT((hi - lo) / (0.5 * (hi + lo)), 0.07) << lo << " .. " << hi;
}

}  // namespace
}  // namespace yafrid
