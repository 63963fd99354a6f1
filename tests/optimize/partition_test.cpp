// The Analyst's partition tiles the frame with rectangles whose costs are balanced.
#include "optimize/partition.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <random>

namespace yafrid {
namespace {

ImportanceMap uniform_map(int w, int h, float c) {
    ImportanceMap map(w, h);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) map.at(x, y) = c;
    return map;
}

// A background of 1 with a bright Gaussian spot of `peak` at (cx, cy).
ImportanceMap hot_spot_map(int w, int h, int cx, int cy, double sigma, double peak) {
    ImportanceMap map(w, h);
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            double d2 = double(x - cx) * (x - cx) + double(y - cy) * (y - cy);
            map.at(x, y) = float(1.0 + peak * std::exp(-d2 / (2 * sigma * sigma)));
        }
    }
    return map;
}

// Noise on a few random blobs, so that every level has work to do.
ImportanceMap random_map(int w, int h, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    ImportanceMap map(w, h);
    struct Blob {
        double x, y, r, a;
    };
    std::vector<Blob> blobs;
    for (int i = 0; i < 4; ++i)
        blobs.push_back({u(rng) * w, u(rng) * h, 1 + u(rng) * 0.2 * (w + h), u(rng) * 20});
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            double c = 0.5 + u(rng);
            for (const Blob& b : blobs) {
                double d2 = (x - b.x) * (x - b.x) + (y - b.y) * (y - b.y);
                c += b.a * std::exp(-d2 / (b.r * b.r));
            }
            map.at(x, y) = float(c);
        }
    }
    return map;
}

// Disjoint non-empty rectangles covering the frame exactly, in (y0, x0) order, with exact costs.
void expect_valid_partition(const ImportanceMap& map, const std::vector<Zone>& zones) {
    std::vector<int> covered(size_t(map.width()) * map.height(), 0);
    for (size_t i = 0; i < zones.size(); ++i) {
        const Zone& z = zones[i];
        const Region& r = z.region;
        ASSERT_FALSE(r.empty()) << r.to_string();
        ASSERT_TRUE(r.x0 >= 0 && r.y0 >= 0 && r.x1 <= map.width() && r.y1 <= map.height())
            << r.to_string();
        for (int y = r.y0; y < r.y1; ++y)
            for (int x = r.x0; x < r.x1; ++x) ++covered[size_t(y) * map.width() + x];
        double want = map.sum(r);
        EXPECT_NEAR(z.cost, want, 1e-9 * std::max(1.0, std::abs(want))) << r.to_string();
        EXPECT_NEAR(z.complexity, want / double(r.area()), 1e-9 * std::max(1.0, want))
            << r.to_string();
        if (i > 0) {
            const Region& p = zones[i - 1].region;
            EXPECT_TRUE(p.y0 < r.y0 || (p.y0 == r.y0 && p.x0 < r.x0))
                << p.to_string() << " before " << r.to_string();
        }
    }
    for (size_t i = 0; i < covered.size(); ++i)
        ASSERT_EQ(covered[i], 1) << "pixel " << i % map.width() << "," << i / map.width();
}

const Zone& zone_at(const std::vector<Zone>& zones, int x, int y) {
    for (const Zone& z : zones)
        if (z.region.contains(x, y)) return z;
    ADD_FAILURE() << "no zone holds " << x << "," << y;
    return zones.front();
}

TEST(PartitionTest, UniformMapGivesOneZoneAndLevel2JoinsForcedSplitsBack) {
    ImportanceMap map = uniform_map(120, 80, 2.5f);
    EXPECT_EQ(partition_level1(map, {}).size(), 1u);
    EXPECT_EQ(partition(map, {}, 2).size(), 1u);

    PartitionOptions always_split;
    always_split.max_complexity_spread = -1;
    std::vector<Zone> level1 = partition_level1(map, always_split);
    EXPECT_EQ(level1.size(), 16u);  // 4 x 4 at the paper's minimum of width/6 x height/4
    expect_valid_partition(map, level1);
    std::vector<Zone> level2 = partition_level2(map, level1, always_split);
    ASSERT_EQ(level2.size(), 1u);
    EXPECT_EQ(level2[0].region, (Region{0, 0, 120, 80}));
    // Level 3 halves the one zone at the mean, as the prototype did, and stops: costs are equal.
    std::vector<Zone> level3 = partition_level3(map, level2, always_split);
    expect_valid_partition(map, level3);
    EXPECT_LE(level3.size(), 4u);
    EXPECT_NEAR(cost_imbalance(level3), 1.0, 1e-9);
}

TEST(PartitionTest, HotSpotGetsFinerZonesAroundIt) {
    ImportanceMap map = hot_spot_map(240, 160, 190, 40, 8, 50);
    PartitionOptions options;
    options.min_width = options.min_height = 8;
    std::vector<Zone> level1 = partition_level1(map, options);
    expect_valid_partition(map, level1);
    const Zone& spot = zone_at(level1, 190, 40);
    const Zone& far = zone_at(level1, 20, 140);
    EXPECT_LT(spot.region.area() * 16, far.region.area());
    EXPECT_GT(spot.complexity, 4 * far.complexity);

    std::vector<Zone> level2 = partition_level2(map, level1, options);
    expect_valid_partition(map, level2);
    EXPECT_LT(level2.size(), level1.size());
    EXPECT_LT(zone_at(level2, 190, 40).region.area() * 16, zone_at(level2, 20, 140).region.area());
}

TEST(PartitionTest, InvariantsHoldAtEveryLevelOnRandomMaps) {
    struct Case {
        int w, h, min_w, min_h;
    };
    for (Case c : {Case{64, 48, 0, 0}, Case{97, 61, 5, 3}, Case{200, 113, 7, 9},
                   Case{33, 250, 2, 2}, Case{160, 90, 1, 1}}) {
        for (unsigned seed = 1; seed <= 3; ++seed) {
            ImportanceMap map = random_map(c.w, c.h, seed);
            PartitionOptions options;
            options.min_width = c.min_w;
            options.min_height = c.min_h;
            for (int levels = 0; levels <= 3; ++levels) {
                SCOPED_TRACE(testing::Message()
                             << c.w << "x" << c.h << " seed " << seed << " levels " << levels);
                std::vector<Zone> zones = partition(map, options, levels);
                expect_valid_partition(map, zones);
                if (levels == 0) {
                    EXPECT_EQ(zones.size(), 1u);
                }
            }
            std::vector<Zone> l1 = partition_level1(map, options);
            std::vector<Zone> l3 = partition_level3(map, l1, options);
            expect_valid_partition(map, l3);
            options.target_tasks = 20;
            std::vector<Zone> l3_target = partition_level3(map, l1, options);
            expect_valid_partition(map, l3_target);
        }
    }
}

TEST(PartitionTest, Level3ReducesImbalanceOnSkewedMap) {
    // Cost grows steeply to the right and to the bottom (12x from corner to corner on each axis):
    // levels 1 and 2 leave very unequal zones.
    ImportanceMap map(192, 108);
    for (int y = 0; y < 108; ++y)
        for (int x = 0; x < 192; ++x) map.at(x, y) = float(std::exp(2.5 * x / 192 + 2.5 * y / 108));
    PartitionOptions options;
    options.min_width = 16;
    options.min_height = 12;
    std::vector<Zone> level2 = partition(map, options, 2);
    std::vector<Zone> level3 = partition_level3(map, level2, options);
    expect_valid_partition(map, level3);
    EXPECT_GT(cost_imbalance(level2), 3.0);
    EXPECT_LT(cost_imbalance(level3), 1.6);
    EXPECT_GT(level3.size(), level2.size());

    // A broad hot spot, at the paper's default minimum size.
    ImportanceMap spot = hot_spot_map(192, 108, 140, 30, 20, 50);
    std::vector<Zone> spot1 = partition(spot, {}, 1);
    std::vector<Zone> spot3 = partition(spot, {}, 3);
    EXPECT_GT(cost_imbalance(spot1), 3.0);
    EXPECT_LT(cost_imbalance(spot3), 1.6);
}

TEST(PartitionTest, TargetTasksIsReached) {
    ImportanceMap map = random_map(300, 200, 7);
    PartitionOptions options;
    options.target_tasks = 40;
    std::vector<Zone> zones = partition(map, options);
    expect_valid_partition(map, zones);
    EXPECT_EQ(zones.size(), 40u);
    EXPECT_LT(cost_imbalance(zones), 2.0);
}

TEST(PartitionTest, MinimumSizeIsRespected) {
    ImportanceMap map = hot_spot_map(240, 160, 60, 120, 3, 500);
    PartitionOptions options;
    options.min_width = 20;
    options.min_height = 16;
    options.max_complexity_spread = 0.01;
    for (int levels = 1; levels <= 3; ++levels) {
        int min_w = levels == 3 ? 10 : 20, min_h = levels == 3 ? 8 : 16;
        for (const Zone& z : partition(map, options, levels)) {
            EXPECT_GE(z.region.width(), min_w) << levels << ": " << z.region.to_string();
            EXPECT_GE(z.region.height(), min_h) << levels << ": " << z.region.to_string();
        }
    }
    // The default minimum is the paper's: width/6 x height/4.
    for (const Zone& z : partition_level1(map, PartitionOptions{0, 0, 0.01})) {
        EXPECT_GE(z.region.width(), 40);
        EXPECT_GE(z.region.height(), 40);
    }
}

TEST(PartitionTest, TinyMapsWork) {
    ImportanceMap one = uniform_map(1, 1, 3);
    for (int levels = 0; levels <= 3; ++levels) {
        std::vector<Zone> zones = partition(one, {}, levels);
        ASSERT_EQ(zones.size(), 1u);
        EXPECT_EQ(zones[0].region, (Region{0, 0, 1, 1}));
        EXPECT_DOUBLE_EQ(zones[0].cost, 3.0);
    }
    ImportanceMap small = random_map(7, 3, 11);
    for (int levels = 0; levels <= 3; ++levels)
        expect_valid_partition(small, partition(small, {}, levels));
    PartitionOptions options;
    options.target_tasks = 21;
    std::vector<Zone> pixels = partition(small, options);
    expect_valid_partition(small, pixels);
    EXPECT_EQ(pixels.size(), 21u);  // down to single pixels, never empty
    EXPECT_TRUE(partition(ImportanceMap(), {}).empty());
}

TEST(PartitionTest, DrawPartitionColoursBorders) {
    ImportanceMap map = hot_spot_map(90, 60, 30, 30, 5, 20);
    std::vector<Zone> zones = partition(map, {});
    Image image = draw_partition(map, zones);
    ASSERT_EQ(image.width(), 90);
    ASSERT_EQ(image.height(), 60);
    auto grey = [](const Rgb& c) { return c.x == c.y && c.y == c.z; };
    for (const Zone& z : zones) {
        const Region& r = z.region;
        EXPECT_FALSE(grey(image.at(r.x0, r.y0)));
        EXPECT_FALSE(grey(image.at(r.x1 - 1, r.y1 - 1)));
        if (r.width() > 2 && r.height() > 2) {
            const Rgb& inside = image.at(r.x0 + 1, r.y0 + 1);
            EXPECT_TRUE(grey(inside));
            EXPECT_NEAR(inside.x, std::sqrt(map.at(r.x0 + 1, r.y0 + 1) / (1 + 20.0)), 1e-3);
        }
    }
}

TEST(PartitionTest, Level2NeverJoinsDissimilarZones) {
    for (unsigned seed = 1; seed <= 4; ++seed) {
        ImportanceMap map = random_map(160, 120, seed);
        PartitionOptions options;
        options.min_width = options.min_height = 5;
        options.join_tolerance = 0.15;
        std::vector<Zone> level1 = partition_level1(map, options);
        std::vector<Zone> level2 = partition_level2(map, level1, options);
        expect_valid_partition(map, level2);
        EXPECT_LT(level2.size(), level1.size());
        for (const Zone& joined : level2) {
            double lo = 1e300, hi = -1e300;
            for (const Zone& part : level1) {
                const Region& p = part.region;
                if (!joined.region.contains(p.x0, p.y0)) continue;
                // Level 2 only unites whole level-1 zones.
                EXPECT_TRUE(joined.region.contains(p.x1 - 1, p.y1 - 1)) << p.to_string();
                lo = std::min(lo, part.complexity);
                hi = std::max(hi, part.complexity);
            }
            EXPECT_TRUE(hi == lo || hi - lo < options.join_tolerance * hi)
                << joined.region.to_string() << " joins " << lo << " and " << hi;
        }
    }
}

TEST(PartitionTest, CostImbalanceIsMaxOverMean) {
    std::vector<Zone> zones = {{Region{0, 0, 1, 1}, 1, 1}, {Region{1, 0, 2, 1}, 3, 3}};
    EXPECT_DOUBLE_EQ(cost_imbalance(zones), 1.5);
    EXPECT_DOUBLE_EQ(cost_imbalance({}), 1.0);
}

// Pieces for many agents: each zone is tiled by its own pieces, none below the minimum side, as
// many as asked for where the zones allow it, and of about equal cost.
TEST(SplitForAgentsTest, PiecesTileTheirZonesAndReachTheTarget) {
    ImportanceMap map = random_map(512, 384, 5);
    PartitionOptions options;
    options.min_tasks = 16;
    std::vector<Region> zones;
    for (const Zone& z : partition(map, options, 3)) zones.push_back(z.region);
    ASSERT_LT(zones.size(), 200u);
    for (size_t target : {size_t(0), zones.size(), size_t(256), size_t(1024), size_t(4096)}) {
        SCOPED_TRACE(testing::Message() << "target " << target);
        std::vector<Piece> pieces = split_for_agents(map, zones, target, 8);
        // Short of the target only when no piece can be cut: both sides below 2 x 8 px.
        bool cuttable = false;
        for (const Piece& p : pieces) cuttable |= p.region.width() >= 16 || p.region.height() >= 16;
        if (cuttable) {
            EXPECT_GE(pieces.size(), std::max(target, zones.size()));
        }
        if (target <= zones.size()) {
            ASSERT_EQ(pieces.size(), zones.size());
            for (size_t i = 0; i < zones.size(); ++i) {
                EXPECT_EQ(pieces[i].region, zones[i]);
                EXPECT_EQ(pieces[i].zone, i);
            }
        }
        std::vector<int> owner(size_t(map.width()) * map.height(), -1);
        double total = 0;
        for (const Piece& p : pieces) {
            ASSERT_LT(p.zone, zones.size());
            const Region& z = zones[p.zone];
            EXPECT_TRUE(p.region.x0 >= z.x0 && p.region.y0 >= z.y0 && p.region.x1 <= z.x1 &&
                        p.region.y1 <= z.y1)
                << p.region.to_string() << " outside its zone " << z.to_string();
            // A piece below the minimum side is only a zone that was already that small.
            if (!(p.region == z)) {
                EXPECT_GE(p.region.width(), 8) << p.region.to_string();
                EXPECT_GE(p.region.height(), 8) << p.region.to_string();
            }
            double cost = 0;
            for (int y = p.region.y0; y < p.region.y1; ++y)
                for (int x = p.region.x0; x < p.region.x1; ++x) {
                    int& o = owner[size_t(y) * map.width() + x];
                    ASSERT_EQ(o, -1) << "pixel " << x << "," << y << " is in two pieces";
                    o = int(p.zone);
                    cost += map.at(x, y);
                }
            EXPECT_NEAR(p.cost, cost, 1e-6 * cost);
            total += cost;
        }
        for (size_t i = 0; i < owner.size(); ++i) ASSERT_GE(owner[i], 0) << "pixel " << i;
        // The costliest piece is cut first: one far above the mean is one that cannot be cut.
        if (target >= 256) {
            const double mean = total / double(pieces.size());
            for (const Piece& p : pieces)
                if (p.cost > 2.5 * mean) {
                    EXPECT_TRUE(p.region.width() < 16 && p.region.height() < 16)
                        << p.region.to_string() << " costs " << p.cost / mean << " x the mean";
                }
        }
    }
}

TEST(SplitForAgentsTest, NoPieceIsCutBelowTheMinimumSide) {
    ImportanceMap map = uniform_map(20, 16, 1);
    std::vector<Piece> pieces = split_for_agents(map, {Region{0, 0, 20, 16}}, 100, 8);
    // 20 x 16 holds two 8-px pieces each way at most (10 x 8 each).
    EXPECT_EQ(pieces.size(), 4u);
    for (const Piece& p : pieces) {
        EXPECT_GE(p.region.width(), 8);
        EXPECT_GE(p.region.height(), 8);
        EXPECT_DOUBLE_EQ(p.cost, double(p.region.area()));
    }
}

TEST(PartitionTest, FullHdRandomMapPartitionsQuickly) {
    ImportanceMap map = random_map(1920, 1080, 42);
    auto start = std::chrono::steady_clock::now();
    std::vector<Zone> zones = partition(map, {});
    double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_LT(seconds, 2.0);
    map.build_summed_table();  // so that the check below is quick
    expect_valid_partition(map, zones);
}

}  // namespace
}  // namespace yafrid
