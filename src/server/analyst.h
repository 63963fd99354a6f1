// MAgArRO's Analyst on the server: the analysis unit a provider runs for a project (a fast
// pre-render that measures every pixel's cost), and the plan made from its result: the three-level
// partition, each task's parameters from the fuzzy rules, its estimated work, and the predictions
// of CPU time and finish time.
#pragma once

#include <string>
#include <vector>

#include "core/image.h"
#include "grid/wire.h"
#include "optimize/fuzzy_tuner.h"
#include "optimize/partition.h"
#include "server/store/store.h"

namespace yafrid {

// The pre-render's size: a quarter of the frame each way, 4 samples, the user's light samples
// and depth, at the first frame, without photons (the photon units' cost is predicted apart,
// photon_pass_work). Its cost per pixel is thread CPU time, so it does not depend on how many
// threads the provider has.
constexpr int kAnalysisScale = 4;
constexpr int kAnalysisSpp = 4;
ProjectSettings analysis_settings(const ProjectSettings& project);
// The analysis unit of a project (queued, first come first served).
UnitRecord analysis_unit(const std::string& project_id, const ProjectSettings& project);

// A frame's photon pass in benchmark Mpaths (its CPU seconds on a provider are this over the
// provider's speed per thread): kPhotonWork benchmark paths per photon shot, measured on the
// mirror-glass example (4.1: photons are aimed at its mirror and glass, and most go through
// them; bench/RESULTS.md, "Photon pass cost"). A scene with nothing that turns photons (the
// Cornell box) shoots none, which the server, not reading scenes, cannot know: it predicts the
// pass anyway. 0 without photons.
constexpr double kPhotonWork = 4.0;
double photon_pass_work(const ProjectSettings& s);

struct AnalystPlan {
    std::vector<UnitRecord> units;  // every frame's tasks, scheduled by auction
    double predicted_cpu_seconds = 0;
    double predicted_wall_seconds = 0;  // on `speeds`, 0 if none
};

// Plans the render units from an analysis image (Renderer::render's analysis output at
// analysis_settings' size) measured on a provider of `per_thread_speed` benchmark Mpaths/s per
// thread. Each unit's work (benchmark Mpaths) is its CPU time at its tuned parameters times that
// speed; the finish time is the auctions' schedule on providers of the given total speeds.
// A task whose parameters differ from a neighbour's gets a blend band: the rules' interpolation
// band (from how much its complexity differs from its neighbours') times max(overlap, 4) px;
// with level none no parameters differ, so no task has one and the frame is bit-identical to a
// direct render.
Result<AnalystPlan> plan_from_analysis(const std::string& project_id, const ProjectSettings& s,
                                       const Image& analysis, const FuzzyTuner& tuner,
                                       double per_thread_speed, const std::vector<double>& speeds);

// MAgArRO's deadline mode. Each level's error per sample against level none's, as the displayed
// relMSE at equal samples measured it (bench/RESULTS.md, "samples where they are needed": the
// mean of the Cornell box and mirror-glass at 256x192, 16 spp, 4 light samples, depth 8).
inline constexpr double kLevelErrorPerSample[6] = {1.0, 0.941, 0.944, 0.947, 0.937, 0.942};

struct DeadlinePlan {
    std::string level;     // the chosen optimization level
    int spp = 1;           // and samples per pixel
    AnalystPlan plan;      // its units and predictions
    bool on_time = false;  // its predicted finish is within the time given
};

// The best image whose predicted finish on `speeds` is within `seconds` of the plan: for every
// level, the samples per pixel that fill the time (the finish time grows with them), then the
// level whose expected error (kLevelErrorPerSample over the samples) is lowest; ties go to the
// lower level. `fixed_seconds` of the time are taken by what samples do not change (the first
// frame's photon pass). Samples stay within 1 and max_spp; with no time left the plan is the
// fastest level at 1 sample, and not on time. With no provider online there is no finish time to
// plan for: use plan_from_analysis.
Result<DeadlinePlan> plan_for_deadline(const std::string& project_id, const ProjectSettings& s,
                                       const Image& analysis, const FuzzyTuner& tuner,
                                       double per_thread_speed, const std::vector<double>& speeds,
                                       double seconds, double fixed_seconds, int max_spp);

}  // namespace yafrid
