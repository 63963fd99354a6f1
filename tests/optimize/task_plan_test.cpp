// MAgArRO's task plan: the rules' inputs per zone, the original's Nd (neighbours' difference) and
// the interpolation band it gives.
#include "optimize/task_plan.h"

#include <gtest/gtest.h>

#include <numeric>
#include <random>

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

// Two zones of equal cost, the second four times as noisy: n ∝ σ / √c gives it twice the samples,
// and the frame costs what the user's samples everywhere cost.
TEST(AllocateSamplesTest, TheNoisierZoneGetsSamplesInProportionToItsNoise) {
    std::vector<PlannedTask> tasks(2);
    allocate_samples(tasks, {1.0, 4.0}, {1.0, 1.0}, 16);
    // 16 + 16 = n + 2n: n = 10.67.
    EXPECT_EQ(tasks[0].spp, 11);
    EXPECT_EQ(tasks[1].spp, 21);
    // A zone four times dearer per sample at equal noise gets half the samples.
    allocate_samples(tasks, {1.0, 1.0}, {1.0, 4.0}, 30);
    EXPECT_NEAR(double(tasks[0].spp) / tasks[1].spp, 2.0, 0.1);
    EXPECT_NEAR(tasks[0].spp * 1.0 + tasks[1].spp * 4.0, 30 * 5.0, 5.0);
}

TEST(AllocateSamplesTest, EqualZonesAndANoiselessFrameKeepTheUsersSamples) {
    std::vector<PlannedTask> tasks(3);
    allocate_samples(tasks, {2.0, 2.0, 2.0}, {5.0, 5.0, 5.0}, 24);
    for (const PlannedTask& t : tasks) EXPECT_EQ(t.spp, 24);
    allocate_samples(tasks, {0.0, 0.0, 0.0}, {1.0, 2.0, 3.0}, 24);
    for (const PlannedTask& t : tasks) EXPECT_EQ(t.spp, 24);
    // A zone of no cost (nothing measured) keeps the user's samples and does not enter the sums.
    allocate_samples(tasks, {1.0, 9.0, 5.0}, {1.0, 1.0, 0.0}, 24);
    EXPECT_EQ(tasks[2].spp, 24);
    EXPECT_LT(tasks[0].spp, tasks[1].spp);
}

TEST(AllocateSamplesTest, NoZoneLeavesTheClampAndTheBudgetHolds) {
    std::vector<PlannedTask> tasks(4);
    // One zone a million times noisier: the others keep a quarter of the samples (4) and it gets
    // what is left of the budget, 64 - 3 x 4.
    allocate_samples(tasks, {1.0, 1.0, 1.0, 1e6}, {1.0, 1.0, 1.0, 1.0}, 16);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(tasks[i].spp, 4);
    EXPECT_EQ(tasks[3].spp, 52);
    // Of eight zones, one a million times noisier gets at most 4x the user's samples.
    tasks.assign(8, PlannedTask{});
    allocate_samples(tasks, {1, 1, 1, 1, 1, 1, 1, 1e6}, {1, 1, 1, 1, 1, 1, 1, 1}, 16);
    EXPECT_EQ(tasks[7].spp, 64);
    // The rest share 8 x 16 - 64 = 64 samples.
    for (int i = 0; i < 7; ++i) EXPECT_NEAR(tasks[i].spp, 64.0 / 7, 0.5);
}

// The allocation is the optimum it claims: over random frames it never gives a higher expected
// relMSE (Σ noise / n) than the user's samples everywhere, at the same cost to rounding.
TEST(AllocateSamplesTest, ItLowersTheExpectedErrorAtTheSameCost) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int frame = 0; frame < 200; ++frame) {
        size_t n = 2 + rng() % 30;
        std::vector<PlannedTask> tasks(n);
        std::vector<double> noise(n), cost(n);
        for (size_t i = 0; i < n; ++i) {
            noise[i] = std::pow(10.0, 3 * u(rng));
            cost[i] = std::pow(10.0, u(rng));
        }
        const int spp = 64;
        allocate_samples(tasks, noise, cost, spp);
        double uniform_error = 0, error = 0, spent = 0, budget = 0;
        for (size_t i = 0; i < n; ++i) {
            uniform_error += noise[i] / spp;
            error += noise[i] / tasks[i].spp;
            spent += tasks[i].spp * cost[i];
            budget += spp * cost[i];
            EXPECT_GE(tasks[i].spp, 16);
            EXPECT_LE(tasks[i].spp, 256);
        }
        EXPECT_LE(error, uniform_error * 1.0001) << "frame " << frame;
        EXPECT_NEAR(spent, budget, budget * 0.02) << "frame " << frame;
    }
}

}  // namespace
}  // namespace yafrid
