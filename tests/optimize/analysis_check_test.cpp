// Validation of analysis results: the computed channels must be equal bit for bit, the measured
// times distributed alike (a faster machine scales them all and passes; made-up times do not).
#include "optimize/analysis_check.h"

#include <gtest/gtest.h>

#include <cmath>

namespace yafrid {
namespace {

// A 32 x 24 cost image: the left third costs five times the rest.
Image map() {
    Image m(32, 24);
    for (int y = 0; y < m.height(); ++y)
        for (int x = 0; x < m.width(); ++x)
            m.at(x, y) = Rgb(x < 11 ? 50.0f : 10.0f, float(3 * x + y), 0.25f * float(y));
    return m;
}

TEST(AnalysisCheckTest, AScaledOrNoisyCopyAgreesAndTheDistanceIsZeroForItself) {
    Image a = map();
    EXPECT_EQ(analysis_time_distance(a, a), 0.0);
    Image faster = a;
    for (Rgb& p : faster.pixels()) p.x *= 0.3f;
    EXPECT_NEAR(analysis_time_distance(a, faster), 0.0, 1e-6);
    // Noise of +-20 % on every pixel, and one pixel with a pause 1000 times its cost (capped).
    Image noisy = a;
    for (int i = 0; Rgb & p : noisy.pixels()) p.x *= (i++ % 2) ? 1.2f : 0.8f;
    noisy.at(20, 5).x *= 1000;
    AnalysisComparison c = compare_analyses(a, noisy);
    EXPECT_TRUE(c.agree()) << c.disagreement;
    EXPECT_LT(c.time_distance, 0.05);
}

TEST(AnalysisCheckTest, ComputedChannelsMustBeEqualBitForBit) {
    Image a = map();
    Image b = a;
    b.at(7, 9).y = std::nextafter(b.at(7, 9).y, 1e9f);
    AnalysisComparison c = compare_analyses(a, b);
    EXPECT_FALSE(c.agree());
    EXPECT_NE(c.disagreement.find("pixel (7, 9): rays"), std::string::npos) << c.disagreement;
    Image v = a;
    v.at(0, 23).z = -0.0f;  // 0 and -0 are different bits
    EXPECT_FALSE(compare_analyses(a, v).agree());
    EXPECT_NE(compare_analyses(a, Image(32, 23)).disagreement.find("32x24 and 32x23"),
              std::string::npos);
}

TEST(AnalysisCheckTest, MadeUpTimesAreOutsideTheTolerance) {
    Image a = map();
    Image flat = a;
    for (Rgb& p : flat.pixels()) p.x = 1.0f;
    Image moved = a;  // the costly third moved to the right
    for (int y = 0; y < a.height(); ++y)
        for (int x = 0; x < a.width(); ++x) moved.at(x, y).x = a.at(a.width() - 1 - x, y).x;
    for (const Image* lie : {&flat, &moved}) {
        AnalysisComparison c = compare_analyses(a, *lie);
        EXPECT_FALSE(c.agree());
        EXPECT_GT(c.time_distance, kAnalysisTimeTolerance);
        EXPECT_NE(c.disagreement.find("distributed differently"), std::string::npos);
    }
    // The tolerance is the caller's: 1 accepts any times.
    EXPECT_TRUE(compare_analyses(a, flat, 1.0).agree());
    // All-zero times count as uniform.
    Image zero = a;
    for (Rgb& p : zero.pixels()) p.x = 0;
    EXPECT_NEAR(analysis_time_distance(zero, flat), 0.0, 1e-9);
}

}  // namespace
}  // namespace yafrid
