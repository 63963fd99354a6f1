// The pixel filter's importance sampling: samples fall as the Blackman-Harris window says.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "render/sampling.h"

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
    // Narrower than the old tent of radius 1: its standard deviation is 1/sqrt(6) = 0.408 px.
    double var = 0;
    for (int i = 0; i < kSamples; ++i) {
        const float s = sample_blackman_harris_filter(Vec2f((i + 0.5f) / kSamples, 0.5f)).x;
        var += double(s) * s / kSamples;
    }
    EXPECT_LT(std::sqrt(var), 0.3);
    EXPECT_GT(std::sqrt(var), 0.15);
}

}  // namespace
}  // namespace yafrid
