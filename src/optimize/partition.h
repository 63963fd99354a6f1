// The Analyst's partition of a frame's importance map into zones (tasks) of about equal cost, in
// MAgArRO's three levels: split by complexity spread, join similar neighbours, balance by cost.
// Depends on core (Region, Image) and optimize/importance_map only.
#pragma once

#include <vector>

#include "core/image.h"
#include "optimize/importance_map.h"

namespace yafrid {

// One task of a frame: a rectangle of the map with its cost.
struct Zone {
    Region region;
    double cost = 0;        // sum of the map's costs over the region
    double complexity = 0;  // mean cost per pixel (cost / area)
};

// Settings of the partition; every field has a usable default.
struct PartitionOptions {
    // Level 1 never makes a zone narrower or lower than this; level 3 never below half of it.
    // 0 means the paper's default, from the frame: width/6 and height/4 (at least 1 pixel).
    int min_width = 0, min_height = 0;
    // Level 1 splits a zone while its per-pixel cost's standard deviation divided by its mean
    // exceeds this (the paper used 30 on 0-255). Negative: always split down to the minimum size.
    double max_complexity_spread = 0.3;
    // Level 2 joins neighbours sharing a whole edge while all the level-1 zones they are made of
    // differ in complexity by less than this fraction of the largest (the paper: 20 on 0-255).
    double join_tolerance = 0.15;
    // Level 3 splits the costliest zones until there are this many. 0: from the map, as in the
    // prototype (zones at or above the mean cost count twice, at 1.5x the mean four times), and
    // then on while the costliest zone exceeds max_imbalance times the mean.
    int target_tasks = 0;
    // Level 3 with target_tasks == 0 stops once max cost / mean cost is at most this.
    double max_imbalance = 1.5;
    // Level 3 with target_tasks == 0 splits on until there are at least this many zones (within
    // the minimum size): the Analyst asks for a few tasks per provider online, so that many
    // providers are not left idle by a partition made for few.
    int min_tasks = 0;
};

// Level 1: recursive split (quadrants, or halves along the axis that still allows it) while the
// zone's normalised spread exceeds max_complexity_spread and its halves keep the minimum size.
std::vector<Zone> partition_level1(const ImportanceMap& map, const PartitionOptions& options);
// Level 2: joins neighbours that share a whole edge and have similar complexity, until nothing
// changes. `zones` must tile the map; the result is rectangles again.
std::vector<Zone> partition_level2(const ImportanceMap& map, std::vector<Zone> zones,
                                   const PartitionOptions& options);
// Level 3: splits the costliest zones along their longer side at the cost median until the
// target count is reached or the costs are balanced; never below half the minimum size.
std::vector<Zone> partition_level3(const ImportanceMap& map, std::vector<Zone> zones,
                                   const PartitionOptions& options);
// Levels 1..`levels` in order (0: the whole frame as one zone). Zones sorted by y0, then x0.
std::vector<Zone> partition(const ImportanceMap& map, const PartitionOptions& options,
                            int levels = 3);

// Tasks for many agents. The zones are where MAgArRO's parameters change, and they stop at half
// the partition's minimum size (at most 96 of them with the paper's minimum). A farm of many
// agents needs more tasks than that, so each zone is cut into pieces that keep its parameters.

// The partition makes at least this many zones per provider online (within its minimum size)...
inline constexpr int kTasksPerProvider = 2;
// ...and its zones are cut into at least this many pieces per provider online (4 per provider
// left the auctions 6 % short of the uniform queue at 8 providers; 8 are within 1 %, and 16 gain
// nothing more: bench/RESULTS.md, "MAgArRO scaling")...
inline constexpr int kPiecesPerProvider = 8;
// ...none narrower or lower than this many pixels (8 px capped a 512x384 frame at 1,605 pieces,
// too few for 1,024 providers).
inline constexpr int kMinPieceSide = 4;

// A piece of zones[zone] (a task of that zone's parameters) with its cost.
struct Piece {
    Region region;
    double cost = 0;
    size_t zone = 0;
};

// Cuts the zones (rectangles of `map`, which tile it) into pieces, the costliest piece first, at
// its cost median along its longer side, until there are at least `target` pieces or none can be
// cut without a side below min_side. With target <= zones.size() every zone is one piece.
// Pieces are sorted by zone, then by y0 and x0.
std::vector<Piece> split_for_agents(const ImportanceMap& map, const std::vector<Region>& zones,
                                    size_t target, int min_side = kMinPieceSide);

// The paper's Figure 5: the map in grey (normalised to its maximum, square-root tone) with the
// zones' border pixels in orange. Same size as the map.
Image draw_partition(const ImportanceMap& map, const std::vector<Zone>& zones);
// Max zone cost over mean zone cost; 1 for no zones or a zero-cost frame.
double cost_imbalance(const std::vector<Zone>& zones);

}  // namespace yafrid
