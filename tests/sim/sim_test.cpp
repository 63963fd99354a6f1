// `yafrid simulate` on the real scheduler: replays, speed-ups, failures, joins, auctions, traces.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "sim/simulate.h"

namespace yafrid {
namespace {

// `n` tasks of `work` each, in a row of 16-pixel tiles.
std::vector<SimTask> row_of_tasks(int n, double work) {
    std::vector<SimTask> tasks;
    for (int i = 0; i < n; ++i) {
        SimTask t;
        t.core = t.region = Region{i * 16, 0, i * 16 + 16, 16};
        t.work = work;
        tasks.push_back(t);
    }
    return tasks;
}

SimOptions quiet_network() {
    SimOptions o;
    o.latency_s = 0;
    o.bandwidth_bytes_s = 1e15;
    return o;
}

TEST(SimulateTest, OneProviderTakesTheSumOfItsTasks) {
    auto r = simulate(row_of_tasks(10, 3.0), {SimProvider{"a", 2.0}}, quiet_network());
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_NEAR(r->makespan_s, 15.0, 1e-6);  // 10 x 3 / 2
    EXPECT_EQ(r->units, 10);
    EXPECT_EQ(r->leases, 10);
}

// The deadline mode: 64 tasks of 16 samples a pixel (work 1 each) on 8 providers of speed 1 take
// 8 s; twice that time affords twice the samples, half of it half, and the simulated render
// finishes by its deadline (within the network's few milliseconds). A deadline that not even one
// sample meets is planned at one sample, and said late.
TEST(SimulateTest, DeadlinePlansTheSamplesThatFillTheTimeAndFinishesByIt) {
    std::vector<SimProvider> providers;
    for (int i = 0; i < 8; ++i) providers.push_back(SimProvider{fmt::format("p{}", i), 1.0});
    SimOptions o;  // the default network: 0.5 ms each way
    const std::vector<SimTask> tasks = row_of_tasks(64, 1.0);
    EXPECT_NEAR(predicted_finish(tasks, providers), 8.0, 1e-9);
    for (auto [deadline, spp] : {std::pair{16.0, 32}, std::pair{4.0, 8}, std::pair{8.0, 16}}) {
        SCOPED_TRACE(deadline);
        auto r = simulate_deadline(tasks, 16, providers, o, deadline);
        ASSERT_TRUE(r.ok()) << r.error().message;
        EXPECT_EQ(r->spp, spp);
        EXPECT_TRUE(r->on_time);
        EXPECT_NEAR(r->predicted_s, deadline, 1e-9);
        EXPECT_EQ(r->run.units, 64);
        EXPECT_GE(r->run.finished_s, deadline);
        EXPECT_LT(r->run.finished_s, deadline * 1.01);
    }
    auto late = simulate_deadline(tasks, 16, providers, o, 0.1);
    ASSERT_TRUE(late.ok());
    EXPECT_EQ(late->spp, 1);
    EXPECT_FALSE(late->on_time);
    EXPECT_FALSE(simulate_deadline(tasks, 16, providers, o, -1).ok());
    EXPECT_FALSE(simulate_deadline(tasks, 16, providers, o, 0).ok());
    EXPECT_FALSE(simulate_deadline(tasks, 16, providers, o, std::nan("")).ok());
    auto endless = simulate_deadline(tasks, 16, providers, o, HUGE_VAL);
    ASSERT_FALSE(endless.ok());
    EXPECT_NE(endless.error().message.find("not a positive time"), std::string::npos);
    EXPECT_FALSE(simulate_deadline(tasks, 0, providers, o, 10).ok());
}

TEST(SimulateTest, OverheadAndLatencyAddPerUnit) {
    SimOptions o = quiet_network();
    o.unit_overhead_s = 0.1;
    o.latency_s = 0.01;  // assignment and upload each cross the network once per unit
    auto r = simulate(row_of_tasks(4, 1.0), {SimProvider{"a", 1.0}}, o);
    ASSERT_TRUE(r.ok());
    // 4 x (1 + 0.1 + 2 x 0.01) plus the 3 requests for the next unit.
    EXPECT_NEAR(r->makespan_s, 4 * 1.12 + 3 * 0.01, 1e-3);
}

TEST(SimulateTest, TwoEqualProvidersHalveTheTime) {
    auto r = simulate(row_of_tasks(8, 1.0), {SimProvider{"a", 1.0}, SimProvider{"b", 1.0}},
                      quiet_network());
    ASSERT_TRUE(r.ok());
    EXPECT_NEAR(r->makespan_s, 4.0, 1e-6);
    EXPECT_EQ(r->providers[0].units, 4);
    EXPECT_EQ(r->providers[1].units, 4);
}

TEST(SimulateTest, KilledProvidersUnitIsLeasedAgainAfterItsLeaseRunsOut) {
    SimOptions o = quiet_network();
    o.lease_seconds = 5;
    SimProvider dies{"dies", 1.0};
    dies.fail_s = 0.5;  // in the middle of its first unit
    auto r = simulate(row_of_tasks(2, 2.0), {dies, SimProvider{"lives", 1.0}}, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->units, 2);
    EXPECT_EQ(r->leases, 3);  // the lost unit was leased twice
    // The lease (5 s from 0) expires at the next tick after 5 s; then 2 s more on "lives".
    EXPECT_GE(r->makespan_s, 7.0);
    EXPECT_LT(r->makespan_s, 8.0);
    EXPECT_EQ(r->providers[1].units, 2);
}

TEST(SimulateTest, ProjectThatNobodyCanFinishIsAnError) {
    SimProvider dies{"dies", 1.0};
    dies.fail_s = 0.1;
    auto r = simulate(row_of_tasks(3, 1.0), {dies}, quiet_network());
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("cannot finish"), std::string::npos) << r.error().message;
    EXPECT_FALSE(simulate({}, {SimProvider{"a", 1.0}}, quiet_network()).ok());
    EXPECT_FALSE(simulate(row_of_tasks(1, 1.0), {SimProvider{"a", 0.0}}, quiet_network()).ok());
}

TEST(SimulateTest, JoiningProviderTakesItsShare) {
    SimProvider late{"late", 1.0};
    late.join_s = 2.0;
    auto r = simulate(row_of_tasks(6, 1.0), {SimProvider{"early", 1.0}, late}, quiet_network());
    ASSERT_TRUE(r.ok());
    // early does 0-2 alone (2 units), then both share the last 4.
    EXPECT_NEAR(r->makespan_s, 4.0, 1e-6);
    EXPECT_EQ(r->providers[1].units, 2);
}

TEST(SimulateTest, AuctionsGiveTheCostliestTaskToTheFastestAgent) {
    std::vector<SimTask> tasks = row_of_tasks(3, 1.0);
    tasks[0].work = 8.0;  // one costly task first, then cheap ones
    SimOptions o = quiet_network();
    o.auction = true;
    auto r = simulate(tasks, {SimProvider{"slow", 1.0}, SimProvider{"fast", 4.0}}, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->units, 3);
    EXPECT_GE(r->rounds, 1);
    // The queue gives the costly task to whoever asks first (8 s on slow); the auction gives it
    // to fast (2 s) and the cheap ones to slow.
    EXPECT_LT(r->makespan_s, 3.0);
    o.auction = false;
    auto q = simulate(tasks, {SimProvider{"slow", 1.0}, SimProvider{"fast", 4.0}}, o);
    ASSERT_TRUE(q.ok());
    EXPECT_GT(q->makespan_s, r->makespan_s);
}

TEST(SimulateTest, DeadAgentsAwardsAreAuctionedAgain) {
    SimOptions o = quiet_network();
    o.auction = true;
    o.poll_seconds = 1;  // agents are forgotten 6 s after their last sign of life
    o.lease_seconds = 2;
    SimProvider dies{"dies", 1.0};
    dies.fail_s = 0.5;
    auto r = simulate(row_of_tasks(6, 1.0), {dies, SimProvider{"lives", 1.0}}, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->units, 6);
    EXPECT_EQ(r->providers[1].units, 6);
}

TEST(SimulateTest, TraceGivesWorkFromMeasuredSecondsAndTheOverhead) {
    json project = {
        {"settings",
         {{"width", 32}, {"height", 16}, {"workunit", 16}, {"pixel_filter", "importance"}}}};
    json units = {{"units",
                   {{{"id", 1},
                     {"kind", "render"},
                     {"state", "done"},
                     {"frame", 0},
                     {"core", {0, 0, 16, 16}},
                     {"region", {0, 0, 16, 16}},
                     {"render_seconds", 2.0},
                     {"provider_id", "p"},
                     {"leased_ms", 1000},
                     {"finished_ms", 3100}},
                    {{"id", 2},
                     {"kind", "render"},
                     {"state", "done"},
                     {"frame", 0},
                     {"core", {16, 0, 32, 16}},
                     {"region", {16, 0, 32, 16}},
                     {"render_seconds", 1.0},
                     {"provider_id", "p"},
                     {"leased_ms", 3150},
                     {"finished_ms", 4250}}}}};
    json providers = {{"providers", {{{"id", "p"}, {"speed", 1.5}}}}};
    auto t = trace_from_json(project, units, providers);
    ASSERT_TRUE(t.ok()) << t.error().message;
    ASSERT_EQ(t->tasks.size(), 2u);
    EXPECT_DOUBLE_EQ(t->tasks[0].work, 3.0);
    EXPECT_DOUBLE_EQ(t->measured_makespan_s, 3.25);
    EXPECT_NEAR(t->unit_overhead_s, 0.1 + 0.05, 1e-9);  // on the unit + between units
    // Cut again: the density keeps the total, whatever the tiles, with the importance-sampled
    // filter. Splatted, a tile traces the ring of one pixel around it too: smaller tiles cost more.
    ImportanceMap density = cost_density(*t);
    double previous = 1e9;
    for (int size : {4, 8, 16}) {
        std::vector<SimTask> tiles = uniform_tasks(density, size, 0, 1, false);
        double total = 0;
        for (const SimTask& s : tiles) total += s.work;
        EXPECT_NEAR(total, 4.5, 1e-4) << size;
        double splatted = 0;
        for (const SimTask& s : uniform_tasks(density, size, 0, 1, true)) {
            EXPECT_NEAR(s.work, density.sum(grow_region(s.region, 1, 32, 16)), 1e-6);
            splatted += s.work;
        }
        EXPECT_GT(splatted, total) << size;
        EXPECT_LT(splatted, previous) << size;
        previous = splatted;
    }
    // A splatted unit that handed in edge sums traced its own pixels only; one of a project that
    // did not (or from before edge sums: the settings do not name them) traced the ring too: its
    // measured seconds are spread over those pixels.
    project["settings"]["pixel_filter"] = "splat";
    project["settings"]["edge_sums"] = true;
    auto sums = trace_from_json(project, units, providers);
    ASSERT_TRUE(sums.ok());
    EXPECT_NEAR(cost_density(*sums).total(), 4.5, 1e-4);
    for (bool older : {false, true}) {
        if (older)
            project["settings"].erase("edge_sums");
        else
            project["settings"]["edge_sums"] = false;
        auto splat = trace_from_json(project, units, providers);
        ASSERT_TRUE(splat.ok());
        EXPECT_FALSE(splat->settings.edge_sums);
        EXPECT_NEAR(cost_density(*splat).total(), 4.5 * 256 / (17 * 16), 1e-4) << older;
    }
    EXPECT_TRUE(traces_ring(PixelFilter::kSplat, false, false));
    EXPECT_TRUE(traces_ring(PixelFilter::kSplat, true, true));  // a blended frame's tiles do
    EXPECT_FALSE(traces_ring(PixelFilter::kSplat, true, false));
    EXPECT_FALSE(traces_ring(PixelFilter::kImportance, false, true));
    // Replaying the trace on its own provider gives the measured span back (no overhead lost).
    SimOptions o = quiet_network();
    o.unit_overhead_s = t->unit_overhead_s;
    auto r = simulate(t->tasks, {SimProvider{"p", 1.5}}, o);
    ASSERT_TRUE(r.ok());
    EXPECT_NEAR(r->makespan_s, 3.25 + 0.15 - 0.05, 0.06);
    json bad = units;
    bad["units"][0]["provider_id"] = "ghost";
    auto refused = trace_from_json(project, bad, providers);
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("'ghost'"), std::string::npos);
}

// A unit whose provider was descheduled while it rendered (stopped, or its machine busy): its
// CPU time over its 2 threads is 0.3 of its wall time where the provider's other units show 0.9
// (its threads' usual idle tail). Its work is what its CPU time says at that usual ratio; the
// others keep their wall time: a unit of one 16-px tile keeps one thread busy, not two, and a
// unit without the threads it used (older records) has nothing to compare.
TEST(SimulateTest, TraceTakesADescheduledUnitsCostFromItsCpuTime) {
    json project = {{"settings", {{"width", 160}, {"height", 16}, {"workunit", 32}}}};
    auto unit = [](int id, int x0, int x1, double render, double cpu, json used) {
        return json{{"id", id},
                    {"kind", "render"},
                    {"state", "done"},
                    {"frame", 0},
                    {"core", {x0, 0, x1, 16}},
                    {"region", {x0, 0, x1, 16}},
                    {"render_seconds", render},
                    {"cpu_seconds", cpu},
                    {"used", used},
                    {"provider_id", "p"},
                    {"leased_ms", 1000 + id * 5000},
                    {"finished_ms", 4100 + id * 5000}};
    };
    json two = {{"spp", 1}, {"light_samples", 1}, {"max_depth", 1}, {"threads", 2}};
    json units = {{"units",
                   {unit(1, 0, 32, 1.0, 1.8, two), unit(2, 32, 64, 2.0, 3.6, two),
                    unit(3, 64, 96, 3.0, 1.8, two), unit(4, 96, 128, 1.5, 0.1, nullptr),
                    unit(5, 128, 144, 1.0, 0.9, two)}}};
    json providers = {{"providers", {{{"id", "p"}, {"speed", 2.0}}}}};
    auto t = trace_from_json(project, units, providers);
    ASSERT_TRUE(t.ok()) << t.error().message;
    ASSERT_EQ(t->tasks.size(), 5u);
    EXPECT_DOUBLE_EQ(t->tasks[0].work, 2.0);  // as measured: its ratio is the usual one
    EXPECT_DOUBLE_EQ(t->tasks[1].work, 4.0);
    EXPECT_NEAR(t->tasks[2].work, 2.0, 1e-9);  // 0.9 s of threads at 0.9: 1 s, not 3 s
    EXPECT_DOUBLE_EQ(t->tasks[3].work, 3.0);   // no threads on record: the wall time
    EXPECT_DOUBLE_EQ(t->tasks[4].work, 2.0);   // one tile: one thread busy, as usual
}

TEST(SimulateTest, ProviderThatRanTheAnalysisHasTheSceneAlready) {
    json project = {{"settings", {{"width", 16}, {"height", 16}, {"partition", "magarro"}}}};
    auto unit = [](int id, const char* kind, const char* prov, int64_t leased, int64_t finished,
                   double render) {
        return json{{"id", id},
                    {"kind", kind},
                    {"state", "done"},
                    {"frame", 0},
                    {"core", {0, 0, 16, 16}},
                    {"region", {0, 0, 16, 16}},
                    {"render_seconds", render},
                    {"provider_id", prov},
                    {"leased_ms", leased},
                    {"finished_ms", finished}};
    };
    // The analysis (on "a") took 0.3 s more than its render: the scene load. b's first unit too.
    json units = {{"units",
                   {unit(1, "analysis", "a", 0, 400, 0.1), unit(2, "render", "a", 500, 1510, 1.0),
                    unit(3, "render", "b", 500, 1810, 1.0), unit(4, "render", "a", 1520, 2530, 1.0),
                    unit(5, "render", "b", 1820, 2830, 1.0)}}};
    json providers = {
        {"providers", {{{"id", "a"}, {"speed", 1.0}}, {{"id", "b"}, {"speed", 1.0}}}}};
    auto t = trace_from_json(project, units, providers);
    ASSERT_TRUE(t.ok()) << t.error().message;
    EXPECT_TRUE(t->had_analysis);
    EXPECT_EQ(t->analysis_provider, 0);
    EXPECT_EQ(t->tasks.size(), 4u);
    EXPECT_NEAR(t->scene_setup_s, 0.3, 0.02);
    SimOptions o;
    o.latency_s = 0;
    o.scene_setup_s = t->scene_setup_s;
    SimProvider a{"a", 1.0}, b{"b", 1.0};
    a.has_scene = true;
    auto r = simulate(t->tasks, {a, b}, o);
    ASSERT_TRUE(r.ok());
    // b pays the scene setup once; a does not.
    EXPECT_NEAR(r->makespan_s, 2.0 + t->scene_setup_s, 0.05);
}

TEST(SimulateTest, PartitionLevelsTileTheFrameAndKeepTheCost) {
    ImportanceMap density(64, 48);
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 64; ++x) density.at(x, y) = x < 16 ? 10.0f : 1.0f;
    density.build_summed_table();
    for (int level = 1; level <= 3; ++level) {
        std::vector<SimTask> tasks = partition_tasks(density, level, 1, false);
        long long area = 0;
        double total = 0;
        for (const SimTask& t : tasks) {
            area += t.core.area();
            total += t.work;
        }
        EXPECT_EQ(area, 64 * 48) << level;
        EXPECT_NEAR(total, density.total(), 1e-3) << level;
        // Splatted, each task costs its pixels and the ring around them.
        for (const SimTask& t : partition_tasks(density, level, 1, true))
            EXPECT_NEAR(t.work, density.sum(grow_region(t.region, 1, 64, 48)), 1e-3) << level;
    }
}

}  // namespace
}  // namespace yafrid
