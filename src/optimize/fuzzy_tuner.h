// MAgArRO's expert knowledge: a Mamdani fuzzy engine (rules/pathtracing.fll) that tunes each task's
// light samples and recursion level from its complexity, its size and the user's optimization
// level.
#pragma once

#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "util/error.h"

namespace fl {
class Engine;
class InputVariable;
class OutputVariable;
}  // namespace fl

namespace yafrid {

// The user's optimization level, as in the paper (0 none .. 5 very big).
enum class OptimizationLevel { kNone, kVerySmall, kSmall, kNormal, kBig, kVeryBig };

// "none", "very-small", "small", "normal", "big", "very-big".
const char* optimization_level_name(OptimizationLevel level);
// The inverse of optimization_level_name; anything else is kInvalidArgument.
Result<OptimizationLevel> parse_optimization_level(std::string_view name);

// The render parameters a task is rendered with.
struct TaskParams {
    int light_samples = 1;
    int max_depth = 1;
    bool operator==(const TaskParams&) const = default;
};

// The fractions of the user's settings a task keeps (light samples in [1/8, 1], recursion level in
// [1/2, 1]), and the fraction of the largest blend band it gets where its parameters differ from a
// neighbour's, in [0.25, 1]. The original kept at least half of both; light samples may go lower
// because bench_knobs measured them as the knob that buys least (rules/pathtracing.fll).
inline constexpr double kMinLightSampleFraction = 0.125;
inline constexpr double kMinRecursionFraction = 0.5;
struct TuneFractions {
    double light_samples = 1.0;
    double recursion_level = 1.0;
    double interpolation_band = 1.0;
};

// Owns one fuzzylite engine. Thread-safe: evaluation is serialised by a mutex because
// fl::Engine::process writes to the engine's variables.
class FuzzyTuner {
  public:
    // Names the rule file must define.
    static constexpr const char* kComplexity = "Complexity";
    static constexpr const char* kSize = "Size";
    static constexpr const char* kOptimization = "Optimization";
    static constexpr const char* kLightSamples = "LightSamples";
    static constexpr const char* kRecursionLevel = "RecursionLevel";
    // Optional (the original's Nd input and Ibs output): how much the task's complexity differs
    // from its neighbours', and the size of its interpolation band. A rule base without them
    // gives every band its full size.
    static constexpr const char* kNeighbours = "Neighbours";
    static constexpr const char* kInterpolationBand = "InterpolationBand";

    // Reads a FuzzyLite Language file; a malformed or incomplete one is refused with the file's
    // name and fuzzylite's message. Never throws.
    static Result<std::unique_ptr<FuzzyTuner>> load(const std::string& fll_path);
    // The rules shipped with Yafrid, found beside the program: PREFIX/share/yafrid/rules/
    // pathtracing.fll for an installed one (or BUILD/share/... in the build tree), or the file
    // YAFRID_RULES names.
    static Result<std::filesystem::path> default_rules_path();
    static Result<std::unique_ptr<FuzzyTuner>> load_default();

    ~FuzzyTuner();
    FuzzyTuner(const FuzzyTuner&) = delete;
    FuzzyTuner& operator=(const FuzzyTuner&) = delete;

    // The fractions for a task: inputs are clamped to [0,1]; kNone gives exactly {1, 1}; an output
    // no rule fired for keeps 1. Results are clamped to the ranges above.
    TuneFractions fractions(double complexity01, double size01, OptimizationLevel level,
                            double neighbours01 = 0.0) const;
    double light_fraction(double complexity01, double size01, OptimizationLevel level) const {
        return fractions(complexity01, size01, level).light_samples;
    }
    double recursion_fraction(double complexity01, double size01, OptimizationLevel level) const {
        return fractions(complexity01, size01, level).recursion_level;
    }

    // The user's parameters scaled by the fractions and rounded; a setting of at least 1 stays at
    // least 1. kNone returns `user` unchanged, so rendering stays bit-identical.
    TaskParams tune(double complexity01, double size01, OptimizationLevel level,
                    const TaskParams& user) const;

    const std::string& path() const { return path_; }

  private:
    FuzzyTuner(std::unique_ptr<fl::Engine> engine, std::string path);

    // FuzzyTuner Private Members
    std::unique_ptr<fl::Engine> engine_;
    std::string path_;
    fl::InputVariable* complexity_ = nullptr;
    fl::InputVariable* size_ = nullptr;
    fl::InputVariable* optimization_ = nullptr;
    fl::OutputVariable* light_samples_ = nullptr;
    fl::OutputVariable* recursion_level_ = nullptr;
    fl::InputVariable* neighbours_ = nullptr;           // optional
    fl::OutputVariable* interpolation_band_ = nullptr;  // optional
    mutable std::mutex mutex_;  // guards the engine's state during process()
};

}  // namespace yafrid
