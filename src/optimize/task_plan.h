// MAgArRO's task plan: the Analyst's zones (from the importance map) scaled to frame pixels, each
// with the render parameters the fuzzy rules give it.
#pragma once

#include <vector>

#include "core/image.h"
#include "optimize/fuzzy_tuner.h"
#include "optimize/importance_map.h"
#include "optimize/partition.h"

namespace yafrid {

struct PlannedTask {
    Region core;                          // frame pixels of the zone
    TaskParams params;                    // light samples and depth after the fuzzy rules
    double complexity01 = 0, size01 = 0;  // the rules' inputs
    double neighbours01 = 0;              // the largest complexity difference to a neighbour
    double band01 = 1;  // the rules' interpolation band: a fraction of the largest blend band
};

// The importance map of an analysis render (Renderer::render's `analysis` image: R is the time
// per pixel).
ImportanceMap importance_map_from_analysis(const Image& analysis);

// Partitions the map in three levels and tunes every zone. Complexity and size are normalised to
// the frame's own range of zones (MAgArRO's relative terms). Zones map onto a width x height
// frame; the last row and column take the rounding remainder.
std::vector<PlannedTask> plan_tasks(const ImportanceMap& map, int width, int height,
                                    const FuzzyTuner& tuner, OptimizationLevel level,
                                    const TaskParams& user,
                                    const PartitionOptions& options = PartitionOptions{});

// What one light sample (a shadow ray and the light's evaluation) costs next to the rest of a
// bounce (its closest-hit ray, shading and sampling): 0.33 on the Cornell box and 0.29 on the
// paper-like scene, measured by bench/shadow_ray_bench.sh (bench/RESULTS.md).
inline constexpr double kLightSampleCost = 0.3;

// How a task's cost changes with its parameters, from the pre-render's rays per path (measured at
// the user's parameters): a path of b bounces traces about b (1 + light samples) rays and costs
// about b (1 + kLightSampleCost * light samples), and a lower depth cuts b. Returns the factor
// from the user's parameters to the tuned ones. The Analyst estimates tasks with it, and agents
// whose own rules choose other parameters.
double cost_factor(double rays_per_path, const TaskParams& user, const TaskParams& tuned);

// The blend band of tasks[i] in pixels: none where its parameters equal every neighbour's
// (cores sharing an edge), else the rules' interpolation band times max(overlap, 4), at least 1.
int blend_band(const std::vector<PlannedTask>& tasks, size_t i, int overlap);

}  // namespace yafrid
