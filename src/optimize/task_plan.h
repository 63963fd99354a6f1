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
    int spp = 0;        // samples per pixel (allocate_samples); 0: the user's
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

// The blend band of tasks[i] in pixels: none where its parameters equal every neighbour's (cores
// sharing an edge), else the rules' interpolation band times max(overlap, 4), at least 1. Samples
// per pixel do not count: more samples change a zone's noise, not its expected value, and a band
// hides a step in the value (a depth cut's lost light), not a change of noise.
int blend_band(const std::vector<PlannedTask>& tasks, size_t i, int overlap);

// Samples where they are needed. For zones whose errors are independent, the allocation of samples
// per pixel that gives the lowest expected relMSE for a given total cost is n_i ∝ σ_i / √c_i, with
// σ_i² the zone's relative variance per sample and c_i its cost per sample per pixel (both per
// pixel, so the zone's size cancels). No zone gets less than 1 / kSampleRatio or more than
// kSampleRatio times the user's samples: the pre-render's 4 samples a pixel see rare paths
// (caustics) too seldom to be trusted further.
inline constexpr double kSampleRatio = 4;
// Sets every task's spp so that the frame costs what user_spp everywhere costs (to rounding):
// noise[i] is tasks[i]'s summed relative variance and cost[i] its summed cost of one sample per
// pixel at its parameters (any common unit and resolution). Tasks of zero cost keep user_spp, and
// a frame without noise keeps user_spp everywhere.
void allocate_samples(std::vector<PlannedTask>& tasks, const std::vector<double>& noise,
                      const std::vector<double>& cost, int user_spp);

// An analysis image's figures over regions of the frame it was made for: the pre-render (at
// analysis_spp samples, the user's parameters, a fraction of the frame's size) resampled to the
// frame, whose costs it predicts at `spp` samples per pixel.
class FrameCosts {
  public:
    FrameCosts(const Image& analysis, int analysis_spp, int width, int height, int spp,
               const TaskParams& user, PixelFilter filter);
    // CPU seconds of a render of the region at `spp` samples per pixel (0: the frame's) and these
    // parameters, with the ring of one pixel around it that the render traces too (splatted,
    // unless `ring` is false: a tile that hands in edge sums traces its own pixels only).
    double cpu_seconds(const Region& r, const TaskParams& params, int spp = 0,
                       bool ring = true) const;
    // Rays per path the pre-render traced in the region (the cost model's input).
    double rays_per_path(const Region& r) const;
    // The region's summed relative variance per sample (at the frame's resolution).
    double noise(const Region& r) const { return noise_.sum(r); }
    // The pre-render's microseconds per pixel, resampled to the frame (totals kept).
    const ImportanceMap& micros() const { return micros_; }

  private:
    ImportanceMap micros_, rays_, noise_;
    int spp_ = 1, analysis_spp_ = 1;
    double pixel_ratio_ = 1;  // frame pixels per analysis pixel
    TaskParams user_;
    PixelFilter filter_ = PixelFilter::kSplat;
};

// allocate_samples on the tasks' zones as the analysis measured them, at their parameters; level
// none is left as it is (a plain render).
void allocate_samples(std::vector<PlannedTask>& tasks, const FrameCosts& costs,
                      OptimizationLevel level, int user_spp);

}  // namespace yafrid
