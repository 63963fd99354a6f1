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
    ProjectSettings s = settings("none");
    s.pixel_filter = PixelFilter::kImportance;
    auto plan = plan_from_analysis("p", s, cost_image(3), *t, 2.0, {1.0, 1.0});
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

    // Splatted, units that hand in edge sums trace their own pixels only: the same cost.
    s.pixel_filter = PixelFilter::kSplat;
    auto sums = plan_from_analysis("p", s, cost_image(3), *t, 2.0, {1.0, 1.0});
    ASSERT_TRUE(sums.ok());
    EXPECT_NEAR(sums->predicted_cpu_seconds, expected, expected * 1e-3);
    for (const UnitRecord& u : sums->units) {
        EXPECT_FALSE(u.params.trace_ring);
        EXPECT_TRUE(hands_in_edge_sums(s, u.region, u.core, u.params)) << u.core.to_string();
    }
    // Without edge sums (a project from before them), each unit traces the ring of one pixel
    // around it too, and costs it: a frame pixel costs its analysis pixel's microseconds x 4
    // (16 spp over 4) / 16 (pixels) x 16.
    s.edge_sums = false;
    auto splat = plan_from_analysis("p", s, cost_image(3), *t, 2.0, {1.0, 1.0});
    ASSERT_TRUE(splat.ok());
    ASSERT_GT(splat->units.size(), 1u);
    const Image costs = cost_image(3);
    double ringed = 0;
    for (const UnitRecord& u : splat->units) {
        const Region r = grow_region(u.region, 1, s.width, s.height);
        for (int y = r.y0; y < r.y1; ++y)
            for (int x = r.x0; x < r.x1; ++x) ringed += costs.at(x / 4, y / 4).x * 4e-6;
    }
    EXPECT_GT(ringed, expected * 1.01);
    EXPECT_NEAR(splat->predicted_cpu_seconds, ringed, ringed * 1e-3);
}

TEST(AnalystTest, BandsGrowTheCoreWhereParametersDiffer) {
    auto t = tuner();
    auto band_of = [&](float ratio) {
        // normal: the cheap half keeps 2 of its 4 light samples, the dear zones 1, so their
        // parameters differ (at very-big both would keep 1 and the same depth).
        auto plan = plan_from_analysis("p", settings("normal"), cost_image(ratio), *t, 1.0, {1.0});
        EXPECT_TRUE(plan.ok());
        int widest = 0;
        for (const UnitRecord& u : plan->units) {
            if (!u.params.tuning) {
                ADD_FAILURE() << "a planned task without tuning";
                continue;
            }
            // The region is the core grown by one band on the sides where it has one (a whole
            // zone: all of them; a piece of a zone: those on its zone's edge), clipped to the
            // frame.
            int band = 0;
            const bool at_edge[4] = {u.region.x0 == 0, u.region.x1 == 64, u.region.y0 == 0,
                                     u.region.y1 == 48};
            const int grown[4] = {u.core.x0 - u.region.x0, u.region.x1 - u.core.x1,
                                  u.core.y0 - u.region.y0, u.region.y1 - u.core.y1};
            for (int side = 0; side < 4; ++side) {
                EXPECT_GE(grown[side], 0);
                if (grown[side] > 0 && band > 0 && !at_edge[side]) {
                    EXPECT_EQ(grown[side], band) << u.core.to_string();
                }
                if (!at_edge[side]) band = std::max(band, grown[side]);
            }
            const int told = u.params.tuning->band;
            if (told > 0) {  // a whole zone says its band, and has it on every side
                EXPECT_EQ(u.region.x0, std::max(0, u.core.x0 - told));
                EXPECT_EQ(u.region.x1, std::min(64, u.core.x1 + told));
            }
            widest = std::max(widest, band);
        }
        return widest;
    };
    int widest = band_of(20.0f);
    EXPECT_GT(widest, 0);
    EXPECT_LE(widest, 4);  // at most max(overlap, 4)
}

// Samples where they are needed: a frame of equal cost everywhere whose right half is 16 times
// as noisy (relative variance, B) as its left gets about 4 times the samples there (n ∝ σ), for
// the CPU time of the user's samples everywhere; level none keeps a plain render.
TEST(AnalystTest, NoisyZonesGetMoreSamplesForTheSameTime) {
    auto t = tuner();
    Image noisy = cost_image(1);
    for (int y = 0; y < noisy.height(); ++y)
        for (int x = 0; x < noisy.width(); ++x) noisy.at(x, y).z = x < 8 ? 0.1f : 1.6f;
    // One light sample: the rules have none to cut, and very-small cuts no depth.
    ProjectSettings plain = settings("none"), tuned = settings("very-small");
    plain.light_samples = tuned.light_samples = 1;
    auto none = plan_from_analysis("p", plain, noisy, *t, 1.0, {1.0});
    ASSERT_TRUE(none.ok()) << none.error().message;
    for (const UnitRecord& u : none->units) EXPECT_FALSE(u.params.spp) << u.core.to_string();
    auto plan = plan_from_analysis("p", tuned, noisy, *t, 1.0, {1.0});
    ASSERT_TRUE(plan.ok()) << plan.error().message;
    int left = 0, right = 0;
    for (const UnitRecord& u : plan->units) {
        ASSERT_TRUE(u.params.spp) << u.core.to_string();
        ASSERT_TRUE(u.core.x1 <= 32 || u.core.x0 >= 32) << u.core.to_string();
        (u.core.x1 <= 32 ? left : right) = *u.params.spp;
        // Samples change the noise, not the expected value: no band is needed at the seam.
        EXPECT_EQ(u.region, u.core);
    }
    // 16 + 16 = n + 4n: n = 6.4 and 25.6.
    EXPECT_EQ(left, 6);
    EXPECT_EQ(right, 26);
    // The same CPU time (very-small changes no light samples or depth here).
    EXPECT_NEAR(plan->predicted_cpu_seconds, none->predicted_cpu_seconds,
                0.05 * none->predicted_cpu_seconds);
}

// A 256x192 frame (analysis 64x48): cheap on the left, `ratio` times dearer on the right, with a
// dear spot at the top left.
Image big_cost_image(float ratio) {
    Image a(64, 48);
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 64; ++x)
            a.at(x, y) = Rgb(x < 32 ? 100.0f : 100.0f * ratio, 16.0f, 0.0f) *
                         (x < 10 && y < 10 ? 8.0f : 1.0f);
    return a;
}

// Many providers online: more tasks than the partition has zones. Each zone is cut into pieces
// of its parameters, at least kPiecesPerProvider per provider; pieces tile the frame; a seam
// between pieces of different parameters is blended from both sides, and none is needed inside
// a zone.
TEST(AnalystTest, ManyProvidersGetPiecesOfTheZonesWithTheirParameters) {
    auto t = tuner();
    const std::vector<double> forty(40, 1.0);
    for (const char* level : {"none", "very-big"}) {
        SCOPED_TRACE(level);
        ProjectSettings s = settings(level);
        s.width = 256;
        s.height = 192;
        auto many = plan_from_analysis("p", s, big_cost_image(20), *t, 1.0, forty);
        auto one = plan_from_analysis("p", s, big_cost_image(20), *t, 1.0, {1.0});
        ASSERT_TRUE(many.ok() && one.ok());
        EXPECT_GE(many->units.size(), size_t(kPiecesPerProvider) * forty.size());
        EXPECT_LT(one->units.size(), many->units.size());
        std::vector<const UnitRecord*> at(size_t(s.width) * s.height, nullptr);
        for (const UnitRecord& u : many->units) {
            for (int y = u.core.y0; y < u.core.y1; ++y)
                for (int x = u.core.x0; x < u.core.x1; ++x) {
                    ASSERT_EQ(at[size_t(y) * s.width + x], nullptr)
                        << "two cores hold " << x << "," << y;
                    at[size_t(y) * s.width + x] = &u;
                }
            if (std::string(level) == "none") {
                EXPECT_EQ(u.region, u.core);
                EXPECT_EQ(u.params.light_samples, 4);
                EXPECT_EQ(u.params.max_depth, 8);
            }
        }
        for (const UnitRecord* u : at) ASSERT_NE(u, nullptr) << "a pixel no core holds";
        // Across every edge between cores of different parameters both sides have a band.
        auto differ = [](const UnitRecord* a, const UnitRecord* b) {
            return a->params.light_samples != b->params.light_samples ||
                   a->params.max_depth != b->params.max_depth;
        };
        int seams = 0;
        for (int y = 0; y < s.height; ++y)
            for (int x = 0; x + 1 < s.width; ++x) {
                const UnitRecord *l = at[size_t(y) * s.width + x],
                                 *r = at[size_t(y) * s.width + x + 1];
                if (l == r || !differ(l, r)) continue;
                ++seams;
                ASSERT_GT(l->region.x1, l->core.x1)
                    << l->core.to_string() << " | " << r->core.to_string();
                ASSERT_LT(r->region.x0, r->core.x0)
                    << l->core.to_string() << " | " << r->core.to_string();
            }
        for (int y = 0; y + 1 < s.height; ++y)
            for (int x = 0; x < s.width; ++x) {
                const UnitRecord *a = at[size_t(y) * s.width + x],
                                 *b = at[size_t(y + 1) * s.width + x];
                if (a == b || !differ(a, b)) continue;
                ++seams;
                ASSERT_GT(a->region.y1, a->core.y1);
                ASSERT_LT(b->region.y0, b->core.y0);
            }
        if (std::string(level) == "none") {
            EXPECT_EQ(seams, 0);
            for (const UnitRecord& u : many->units) EXPECT_FALSE(u.params.trace_ring);
            // The same frame, cut finer: with edge sums, nothing outside a unit is traced, so
            // the same CPU time.
            EXPECT_NEAR(many->predicted_cpu_seconds, one->predicted_cpu_seconds,
                        1e-6 * one->predicted_cpu_seconds);
            // Tracing the ring instead, more pixels of ring, more CPU time.
            ProjectSettings ringed = s;
            ringed.edge_sums = false;
            auto many_ring = plan_from_analysis("p", ringed, big_cost_image(20), *t, 1.0, forty);
            auto one_ring = plan_from_analysis("p", ringed, big_cost_image(20), *t, 1.0, {1.0});
            ASSERT_TRUE(many_ring.ok() && one_ring.ok());
            EXPECT_GT(many_ring->predicted_cpu_seconds, one_ring->predicted_cpu_seconds * 1.01);
            EXPECT_LT(many_ring->predicted_cpu_seconds, one_ring->predicted_cpu_seconds * 1.6);
            // Importance sampled, nothing outside a unit is traced: the same CPU time.
            s.pixel_filter = PixelFilter::kImportance;
            auto many_fis = plan_from_analysis("p", s, big_cost_image(20), *t, 1.0, forty);
            auto one_fis = plan_from_analysis("p", s, big_cost_image(20), *t, 1.0, {1.0});
            ASSERT_TRUE(many_fis.ok() && one_fis.ok());
            EXPECT_NEAR(many_fis->predicted_cpu_seconds, one_fis->predicted_cpu_seconds,
                        1e-6 * one_fis->predicted_cpu_seconds);
        } else {
            EXPECT_GT(seams, 0);
            // A frame blended at seams: every tile traces the ring, bands or not.
            for (const UnitRecord& u : many->units) {
                EXPECT_TRUE(u.params.trace_ring);
                EXPECT_FALSE(hands_in_edge_sums(s, u.region, u.core, u.params));
            }
        }
        // And the finish time falls with the providers.
        EXPECT_LT(many->predicted_wall_seconds, one->predicted_wall_seconds / 8);
    }
}

// The deadline mode fills the time given with samples: twice the time, about twice the samples;
// a time too short for one sample gives one sample, and the plan says it is late.
TEST(AnalystTest, ADeadlineChoosesTheSamplesThatFillTheTime) {
    auto t = tuner();
    const ProjectSettings s = settings("none");
    auto none = plan_from_analysis("p", s, cost_image(3), *t, 1.0, {1.0, 1.0});
    ASSERT_TRUE(none.ok());
    const double t16 = none->predicted_wall_seconds;  // level none at the user's 16 spp
    ASSERT_GT(t16, 0);
    auto at = [&](double seconds, double fixed = 0) {
        auto d =
            plan_for_deadline("p", s, cost_image(3), *t, 1.0, {1.0, 1.0}, seconds, fixed, 1 << 20);
        EXPECT_TRUE(d.ok());
        return d.ok() ? *d : DeadlinePlan{};
    };
    DeadlinePlan same = at(t16), twice = at(2 * t16), half = at(t16 / 2);
    for (const DeadlinePlan* d : {&same, &twice, &half}) {
        EXPECT_TRUE(d->on_time) << d->level << " " << d->spp;
        EXPECT_LE(d->plan.predicted_wall_seconds, d == &same    ? t16
                                                  : d == &twice ? 2 * t16
                                                                : t16 / 2);
        for (const UnitRecord& u : d->plan.units) EXPECT_EQ(u.params.tuning->level, d->level);
    }
    // Levels above none run faster per sample (fewer light samples), so they may afford more.
    EXPECT_GE(same.spp, 14);
    EXPECT_LE(same.spp, 32);
    EXPECT_NEAR(twice.spp, 2.0 * same.spp, 0.25 * same.spp);
    EXPECT_NEAR(half.spp, 0.5 * same.spp, 0.25 * same.spp);
    // What the samples do not change (a photon pass) comes off the time first.
    DeadlinePlan photons = at(2 * t16, t16);
    EXPECT_NEAR(photons.spp, same.spp, 0.25 * same.spp);
    // Too little time: one sample, at the fastest level, late.
    DeadlinePlan late = at(t16 / 1000);
    EXPECT_EQ(late.spp, 1);
    EXPECT_FALSE(late.on_time);
    // The samples stay within the server's limit.
    auto capped = plan_for_deadline("p", s, cost_image(3), *t, 1.0, {1.0, 1.0}, 100 * t16, 0, 40);
    ASSERT_TRUE(capped.ok());
    EXPECT_EQ(capped->spp, 40);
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
