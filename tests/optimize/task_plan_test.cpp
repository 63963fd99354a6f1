// MAgArRO's task plan: the rules' inputs per zone, the original's Nd (neighbours' difference) and
// the interpolation band it gives.
#include "optimize/task_plan.h"

#include <gtest/gtest.h>

namespace yafrid {
namespace {

TEST(TaskPlanTest, ZonesNextToVeryDifferentOnesGetWiderBands) {
    // Columns of 100 (x < 64), 300 (64..96) and 1000 (96..128) per pixel: the first two differ
    // by 2/9 of the frame's range of complexities, the last two by 7/9. The partition splits at
    // halves, so its zones follow the columns.
    ImportanceMap map(128, 32);
    for (int y = 0; y < 32; ++y)
        for (int x = 0; x < 128; ++x) map.at(x, y) = x < 64 ? 100.0f : (x < 96 ? 300.0f : 1000.0f);
    auto tuner = FuzzyTuner::load_default();
    ASSERT_TRUE(tuner.ok());
    PartitionOptions o;
    o.min_width = 32;
    o.min_height = 32;
    std::vector<PlannedTask> tasks =
        plan_tasks(map, 128, 32, **tuner, OptimizationLevel::kBig, TaskParams{4, 8}, o);
    double left_nd = -1, right_nd = -1, left_band = 0, right_band = 0;
    for (const PlannedTask& t : tasks) {
        if (t.core.x1 <= 64) {
            left_nd = std::max(left_nd, t.neighbours01);
            left_band = std::max(left_band, t.band01);
        }
        if (t.core.x0 >= 96) {
            right_nd = std::max(right_nd, t.neighbours01);
            right_band = std::max(right_band, t.band01);
        }
    }
    ASSERT_GE(left_nd, 0) << "no zone in the left column";
    ASSERT_GE(right_nd, 0) << "no zone in the right column";
    EXPECT_NEAR(left_nd, 2.0 / 9.0, 0.01);
    EXPECT_NEAR(right_nd, 7.0 / 9.0, 0.01);
    EXPECT_LT(left_band + 0.2, right_band) << left_band << " " << right_band;
}

TEST(TaskPlanTest, CostFactorFollowsTheLightSamplesAndTheDepthCut) {
    TaskParams user{3, 8};
    EXPECT_DOUBLE_EQ(cost_factor(20.0, user, user), 1.0);
    // 20 rays a path at 1 + 3 rays a bounce: 5 bounces. One light sample instead of three: a
    // bounce costs 1 + w instead of 1 + 3 w.
    const double w = kLightSampleCost;
    EXPECT_DOUBLE_EQ(cost_factor(20.0, user, TaskParams{1, 8}), (1 + w) / (1 + 3 * w));
    // A depth of 4 cuts the 5 bounces to 4; a depth of 6 does not bind.
    EXPECT_DOUBLE_EQ(cost_factor(20.0, user, TaskParams{3, 4}), 0.8);
    EXPECT_DOUBLE_EQ(cost_factor(20.0, user, TaskParams{3, 6}), 1.0);
}

TEST(TaskPlanTest, LevelNoneKeepsTheUsersParametersEverywhere) {
    ImportanceMap map(64, 32);
    for (int y = 0; y < 32; ++y)
        for (int x = 0; x < 64; ++x) map.at(x, y) = float(1 + x);
    auto tuner = FuzzyTuner::load_default();
    ASSERT_TRUE(tuner.ok());
    for (const PlannedTask& t :
         plan_tasks(map, 128, 64, **tuner, OptimizationLevel::kNone, TaskParams{3, 7}))
        EXPECT_EQ(t.params, (TaskParams{3, 7}));
}

}  // namespace
}  // namespace yafrid
