// FuzzyTuner: loads the FuzzyLite Language rules and evaluates them per task.
#include "optimize/fuzzy_tuner.h"

#include <fl/Headers.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <utility>

#include "util/files.h"

namespace yafrid {

// OptimizationLevel Names
namespace {

struct LevelName {
    OptimizationLevel level;
    const char* name;
};

constexpr LevelName kLevelNames[] = {
    {OptimizationLevel::kNone, "none"},   {OptimizationLevel::kVerySmall, "very-small"},
    {OptimizationLevel::kSmall, "small"}, {OptimizationLevel::kNormal, "normal"},
    {OptimizationLevel::kBig, "big"},     {OptimizationLevel::kVeryBig, "very-big"},
};

// The paper's scale for the Optimization input: 0 none .. 5 very big.
double level_value(OptimizationLevel level) { return static_cast<double>(static_cast<int>(level)); }

double clamp01(double v) {
    if (std::isnan(v)) return 0.0;
    return std::clamp(v, 0.0, 1.0);
}

// A fraction from the engine: NaN (no rule fired) keeps the user's setting; never below `floor`.
double output_fraction(double v, double floor) {
    if (std::isnan(v)) return 1.0;
    return std::clamp(v, floor, 1.0);
}

int scale(int user, double fraction) {
    if (user < 1) return user;  // nothing to cut; leave what the user asked for
    const long scaled = std::lround(fraction * user);
    return static_cast<int>(std::clamp<long>(scaled, 1, user));
}

// Checks that an input variable exists and its range covers [lo, hi], the values the code feeds.
Status check_input(const fl::Engine& engine, const char* name, double lo, double hi) {
    if (!engine.hasInputVariable(name)) {
        return make_error(ErrorCode::kParse, "missing InputVariable '{}'", name);
    }
    const fl::InputVariable* v = engine.getInputVariable(name);
    if (v->getMinimum() > lo || v->getMaximum() < hi) {
        return make_error(ErrorCode::kParse,
                          "InputVariable '{}' has range {} {}; it must cover {} {}", name,
                          v->getMinimum(), v->getMaximum(), lo, hi);
    }
    return {};
}

Status check_output(const fl::Engine& engine, const char* name) {
    if (!engine.hasOutputVariable(name)) {
        return make_error(ErrorCode::kParse, "missing OutputVariable '{}'", name);
    }
    return {};
}

// fuzzylite's importer logs (rather than throws) a rule it cannot parse; reload each such rule
// to recover its message.
Status check_rules(fl::Engine& engine) {
    for (std::size_t b = 0; b < engine.numberOfRuleBlocks(); ++b) {
        fl::RuleBlock* block = engine.getRuleBlock(b);
        for (std::size_t r = 0; r < block->numberOfRules(); ++r) {
            fl::Rule* rule = block->getRule(r);
            if (rule->isLoaded()) continue;
            std::string why = "rule could not be loaded";
            try {
                rule->load(&engine);
            } catch (const std::exception& e) {
                why = e.what();
            }
            if (!rule->isLoaded()) {
                return make_error(ErrorCode::kParse, "rule '{}': {}", rule->getText(), why);
            }
        }
    }
    return {};
}

}  // namespace

const char* optimization_level_name(OptimizationLevel level) {
    for (const LevelName& ln : kLevelNames) {
        if (ln.level == level) return ln.name;
    }
    return "unknown";
}

Result<OptimizationLevel> parse_optimization_level(std::string_view name) {
    for (const LevelName& ln : kLevelNames) {
        if (name == ln.name) return ln.level;
    }
    return make_error(ErrorCode::kInvalidArgument,
                      "unknown optimization level '{}': use none, very-small, small, normal, big "
                      "or very-big",
                      name);
}

// FuzzyTuner Loading
FuzzyTuner::FuzzyTuner(std::unique_ptr<fl::Engine> engine, std::string path)
    : engine_(std::move(engine)), path_(std::move(path)) {
    complexity_ = engine_->getInputVariable(kComplexity);
    size_ = engine_->getInputVariable(kSize);
    optimization_ = engine_->getInputVariable(kOptimization);
    light_samples_ = engine_->getOutputVariable(kLightSamples);
    recursion_level_ = engine_->getOutputVariable(kRecursionLevel);
    if (engine_->hasInputVariable(kNeighbours))
        neighbours_ = engine_->getInputVariable(kNeighbours);
    if (engine_->hasOutputVariable(kInterpolationBand))
        interpolation_band_ = engine_->getOutputVariable(kInterpolationBand);
}

FuzzyTuner::~FuzzyTuner() = default;

Result<std::unique_ptr<FuzzyTuner>> FuzzyTuner::load(const std::string& fll_path) {
    const std::string where = "fuzzy rules " + fll_path;
    if (!std::ifstream(fll_path).good()) {
        return make_error(ErrorCode::kNotFound, "{}: cannot open the file", where);
    }
    std::unique_ptr<fl::Engine> engine;
    try {
        engine.reset(fl::FllImporter().fromFile(fll_path));
        if (!engine) {
            return make_error(ErrorCode::kParse, "{}: fuzzylite returned no engine", where);
        }
        Status s = check_rules(*engine);
        if (s.ok()) s = check_input(*engine, kComplexity, 0.0, 1.0);
        if (s.ok()) s = check_input(*engine, kSize, 0.0, 1.0);
        if (s.ok()) s = check_input(*engine, kOptimization, 0.0, 5.0);
        if (s.ok()) s = check_output(*engine, kLightSamples);
        if (s.ok()) s = check_output(*engine, kRecursionLevel);
        // The band's input and output come together or not at all.
        bool nd = engine->hasInputVariable(kNeighbours);
        bool ibs = engine->hasOutputVariable(kInterpolationBand);
        if (s.ok() && nd != ibs)
            s = make_error(ErrorCode::kParse, "{} and {} must be defined together", kNeighbours,
                           kInterpolationBand);
        if (s.ok() && nd) s = check_input(*engine, kNeighbours, 0.0, 1.0);
        if (!s.ok()) return s.error().with_context(where);
        std::string status;
        if (!engine->isReady(&status)) {
            return make_error(ErrorCode::kParse, "{}: engine not ready: {}", where, status);
        }
    } catch (const fl::Exception& e) {
        return make_error(ErrorCode::kParse, "{}: {}", where, e.getWhat());
    } catch (const std::exception& e) {
        return make_error(ErrorCode::kParse, "{}: {}", where, e.what());
    }
    return std::unique_ptr<FuzzyTuner>(new FuzzyTuner(std::move(engine), fll_path));
}

Result<std::filesystem::path> FuzzyTuner::default_rules_path() {
    auto p = shipped_path("rules/pathtracing.fll", "YAFRID_RULES");
    if (!p.ok()) return p.error().with_context("the shipped rule base");
    return p;
}

Result<std::unique_ptr<FuzzyTuner>> FuzzyTuner::load_default() {
    auto path = default_rules_path();
    if (!path.ok()) return path.error();
    return load(path->string());
}

// FuzzyTuner Evaluation
TuneFractions FuzzyTuner::fractions(double complexity01, double size01, OptimizationLevel level,
                                    double neighbours01) const {
    if (level == OptimizationLevel::kNone) return {};
    double light = fl::nan, recursion = fl::nan, band = fl::nan;
    try {
        std::lock_guard<std::mutex> lock(mutex_);
        complexity_->setValue(clamp01(complexity01));
        size_->setValue(clamp01(size01));
        optimization_->setValue(level_value(level));
        if (neighbours_) neighbours_->setValue(clamp01(neighbours01));
        engine_->process();
        light = light_samples_->getValue();
        recursion = recursion_level_->getValue();
        if (interpolation_band_) band = interpolation_band_->getValue();
    } catch (const std::exception&) {
        // A loaded, ready engine should not throw; if it does, keep the user's settings.
    }
    double band_fraction = std::isfinite(band) ? std::clamp(band, 0.25, 1.0) : 1.0;
    return {output_fraction(light, kMinLightSampleFraction),
            output_fraction(recursion, kMinRecursionFraction), band_fraction};
}

TaskParams FuzzyTuner::tune(double complexity01, double size01, OptimizationLevel level,
                            const TaskParams& user) const {
    if (level == OptimizationLevel::kNone) return user;
    const TuneFractions f = fractions(complexity01, size01, level);
    return {scale(user.light_samples, f.light_samples), scale(user.max_depth, f.recursion_level)};
}

}  // namespace yafrid
