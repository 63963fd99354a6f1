// The server's Analyst: from an analysis unit's cost image to auctioned tasks with parameters,
// blend bands, work estimates and predictions.
#include "server/analyst.h"

#include <gtest/gtest.h>

namespace yafrid {
namespace {

// A 64x48 frame whose analysis (16x12) is cheap on the left and `ratio` times dearer on the right.
Image cost_image(float ratio) {
    Image a(16, 12);
    for (int y = 0; y < 12; ++y)
        for (int x = 0; x < 16; ++x) a.at(x, y) = Rgb(x < 8 ? 100.0f : 100.0f * ratio, 16.0f, 0.0f);
    return a;
}

ProjectSettings settings(const char* level) {
    ProjectSettings s;
    s.width = 64;
    s.height = 48;
    s.spp = 16;
    s.light_samples = 4;
    s.max_depth = 8;
    s.partition = "magarro";
    s.optimization = level;
    return s;
}

std::unique_ptr<FuzzyTuner> tuner() {
    auto t = FuzzyTuner::load_default();
    EXPECT_TRUE(t.ok());
    return t.ok() ? std::move(t).value() : nullptr;
}

TEST(AnalystTest, LevelNoneGivesTheUsersParametersAndNoBands) {
    auto t = tuner();
    auto plan = plan_from_analysis("p", settings("none"), cost_image(10), *t, 1.0, {1.0, 1.0});
    ASSERT_TRUE(plan.ok()) << plan.error().message;
    ASSERT_GT(plan->units.size(), 1u);
    for (const UnitRecord& u : plan->units) {
        EXPECT_EQ(u.region, u.core);
        EXPECT_EQ(u.scheduling, Scheduling::kAuction);
        EXPECT_EQ(u.params.light_samples, 4);
        EXPECT_EQ(u.params.max_depth, 8);
        ASSERT_TRUE(u.params.tuning);
        EXPECT_EQ(u.params.tuning->level, "none");
    }
}

TEST(AnalystTest, CostsAndPredictionsFollowTheMeasuredImage) {
    auto t = tuner();
    auto plan = plan_from_analysis("p", settings("none"), cost_image(3), *t, 2.0, {1.0, 1.0});
    ASSERT_TRUE(plan.ok());
    // 16x12 pixels of 100 or 300 us at 4 spp, for a 64x48 frame (16x the pixels) at 16 spp.
    double expected = (96 * 100.0 + 96 * 300.0) * 1e-6 * 16 * 4;
    EXPECT_NEAR(plan->predicted_cpu_seconds, expected, expected * 1e-3);
    double work = 0;
    for (const UnitRecord& u : plan->units) work += u.work;
    EXPECT_NEAR(work, expected * 2.0, expected * 2e-3);  // CPU seconds x per-thread speed
    // Two providers of speed 1 take at least half the work each.
    EXPECT_GE(plan->predicted_wall_seconds, work / 2 - 1e-9);
    EXPECT_LT(plan->predicted_wall_seconds, work);
}

TEST(AnalystTest, BandsGrowTheCoreWhereParametersDiffer) {
    auto t = tuner();
    auto band_of = [&](float ratio) {
        auto plan =
            plan_from_analysis("p", settings("very-big"), cost_image(ratio), *t, 1.0, {1.0});
        EXPECT_TRUE(plan.ok());
        int widest = 0;
        bool some_without = false;
        for (const UnitRecord& u : plan->units) {
            if (!u.params.tuning) {
                ADD_FAILURE() << "a planned task without tuning";
                continue;
            }
            int band = u.params.tuning->band;
            widest = std::max(widest, band);
            // The region is the core grown by the band, clipped to the frame.
            EXPECT_EQ(u.region.x0, std::max(0, u.core.x0 - band));
            EXPECT_EQ(u.region.x1, std::min(64, u.core.x1 + band));
            some_without |= band == 0;
        }
        (void)some_without;
        return widest;
    };
    int widest = band_of(20.0f);
    EXPECT_GT(widest, 0);
    EXPECT_LE(widest, 4);  // at most max(overlap, 4)
}

TEST(AnalystTest, AWrongSizedAnalysisIsRefused) {
    auto t = tuner();
    auto plan = plan_from_analysis("p", settings("none"), Image(5, 5), *t, 1.0, {});
    ASSERT_FALSE(plan.ok());
    EXPECT_NE(plan.error().message.find("expected 16x12"), std::string::npos)
        << plan.error().message;
}

}  // namespace
}  // namespace yafrid
