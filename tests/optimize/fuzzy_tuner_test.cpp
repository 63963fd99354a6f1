// Tests of FuzzyTuner and the shipped rules/pathtracing.fll.
#include "optimize/fuzzy_tuner.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace yafrid {
namespace {

constexpr OptimizationLevel kCuttingLevels[] = {
    OptimizationLevel::kVerySmall, OptimizationLevel::kSmall, OptimizationLevel::kNormal,
    OptimizationLevel::kBig, OptimizationLevel::kVeryBig};

std::unique_ptr<FuzzyTuner> default_tuner() {
    auto tuner = FuzzyTuner::load_default();
    EXPECT_TRUE(tuner.ok()) << tuner.error().message;
    return tuner.ok() ? std::move(tuner).value() : nullptr;
}

// A file in the test's temporary folder, removed at the end of the test.
class TempFile {
  public:
    TempFile(const std::string& name, const std::string& text)
        : path_(std::filesystem::path(testing::TempDir()) /
                (std::to_string(::getpid()) + "_" + name)) {
        std::ofstream(path_) << text;
    }
    ~TempFile() { std::filesystem::remove(path_); }
    std::string path() const { return path_.string(); }

  private:
    std::filesystem::path path_;
};

std::string read_default_rules() {
    std::ifstream in(std::string(YAFRID_SOURCE_DIR) + "/rules/pathtracing.fll");
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

TEST(FuzzyTunerTest, DefaultRulesLoad) {
    auto tuner = FuzzyTuner::load_default();
    ASSERT_TRUE(tuner.ok()) << tuner.error().message;
    EXPECT_NE(tuner.value()->path().find("pathtracing.fll"), std::string::npos);
}

TEST(FuzzyTunerTest, LevelNoneReturnsUserParametersExactly) {
    auto tuner = default_tuner();
    ASSERT_TRUE(tuner);
    const TaskParams user{37, 9};
    for (double c : {-1.0, 0.0, 0.3, 0.9, 1.0, 2.0}) {
        for (double s : {-1.0, 0.0, 0.5, 0.7, 1.0, 3.0}) {
            EXPECT_EQ(tuner->tune(c, s, OptimizationLevel::kNone, user), user);
            const TuneFractions f = tuner->fractions(c, s, OptimizationLevel::kNone);
            EXPECT_EQ(f.light_samples, 1.0);
            EXPECT_EQ(f.recursion_level, 1.0);
        }
    }
}

TEST(FuzzyTunerTest, FractionsStayWithinTheirFloorsAndOne) {
    auto tuner = default_tuner();
    ASSERT_TRUE(tuner);
    for (OptimizationLevel level : kCuttingLevels) {
        for (int i = -1; i <= 21; ++i) {
            for (int j = -1; j <= 21; ++j) {
                const TuneFractions f = tuner->fractions(i / 20.0, j / 20.0, level);
                EXPECT_GE(f.light_samples, kMinLightSampleFraction);
                EXPECT_LE(f.light_samples, 1.0);
                EXPECT_GE(f.recursion_level, 0.5);
                EXPECT_LE(f.recursion_level, 1.0);
            }
        }
    }
}

TEST(FuzzyTunerTest, StrongerLevelNeverKeepsMore) {
    auto tuner = default_tuner();
    ASSERT_TRUE(tuner);
    constexpr double kTolerance = 1e-9;
    for (int i = 0; i <= 20; ++i) {
        for (int j = 0; j <= 20; ++j) {
            const double c = i / 20.0, s = j / 20.0;
            TuneFractions previous;  // {1, 1}
            for (OptimizationLevel level : kCuttingLevels) {
                const TuneFractions f = tuner->fractions(c, s, level);
                EXPECT_LE(f.light_samples, previous.light_samples + kTolerance)
                    << "C=" << c << " S=" << s << " level " << optimization_level_name(level);
                EXPECT_LE(f.recursion_level, previous.recursion_level + kTolerance)
                    << "C=" << c << " S=" << s << " level " << optimization_level_name(level);
                previous = f;
            }
        }
    }
}

TEST(FuzzyTunerTest, ComplexBigTaskIsCutMoreThanSimpleSmallOne) {
    auto tuner = default_tuner();
    ASSERT_TRUE(tuner);
    const TuneFractions heavy = tuner->fractions(0.95, 0.95, OptimizationLevel::kVeryBig);
    const TuneFractions light = tuner->fractions(0.05, 0.05, OptimizationLevel::kVeryBig);
    EXPECT_LT(heavy.light_samples, light.light_samples);
    EXPECT_LT(heavy.recursion_level, light.recursion_level);
    const TaskParams user{64, 8};
    const TaskParams h = tuner->tune(0.95, 0.95, OptimizationLevel::kVeryBig, user);
    const TaskParams l = tuner->tune(0.05, 0.05, OptimizationLevel::kVeryBig, user);
    EXPECT_LT(h.light_samples, l.light_samples);
    EXPECT_LT(h.max_depth, l.max_depth);
}

// The paper's R1 antecedent (a complex, large task at very big): light samples to VS, as in the
// paper, but on the re-derived scale (about a fifth); depth to N, not VS (rules/pathtracing.fll:
// a depth cut loses light that no samples bring back, and saves little time).
TEST(FuzzyTunerTest, PaperRuleR1CutsLightSamplesToVerySmallAndDepthToNormal) {
    auto tuner = default_tuner();
    ASSERT_TRUE(tuner);
    const TuneFractions f = tuner->fractions(0.9, 0.7, OptimizationLevel::kVeryBig);
    EXPECT_LE(f.light_samples, 0.25);
    EXPECT_GE(f.recursion_level, 0.7);
    EXPECT_LE(f.recursion_level, 0.8);
    const TaskParams t = tuner->tune(0.9, 0.7, OptimizationLevel::kVeryBig, TaskParams{100, 10});
    EXPECT_GE(t.light_samples, 13);
    EXPECT_LE(t.light_samples, 25);
    EXPECT_GE(t.max_depth, 7);
    EXPECT_LE(t.max_depth, 8);
}

TEST(FuzzyTunerTest, TunedSettingsStayAtLeastOne) {
    auto tuner = default_tuner();
    ASSERT_TRUE(tuner);
    for (OptimizationLevel level : kCuttingLevels) {
        EXPECT_EQ(tuner->tune(1.0, 1.0, level, TaskParams{1, 1}), (TaskParams{1, 1}));
        const TaskParams zero = tuner->tune(1.0, 1.0, level, TaskParams{0, 0});
        EXPECT_EQ(zero, (TaskParams{0, 0}));
    }
}

TEST(FuzzyTunerTest, SyntaxErrorIsRefusedWithFileAndFuzzyliteMessage) {
    TempFile file("syntax.fll", "Engine: broken\nInputVariable: Complexity\n  flavour: spicy\n");
    auto tuner = FuzzyTuner::load(file.path());
    ASSERT_FALSE(tuner.ok());
    EXPECT_EQ(tuner.error().code, ErrorCode::kParse);
    EXPECT_NE(tuner.error().message.find(file.path()), std::string::npos) << tuner.error().message;
    // fuzzylite names the key it did not recognise.
    EXPECT_NE(tuner.error().message.find("flavour"), std::string::npos) << tuner.error().message;
}

TEST(FuzzyTunerTest, BadRuleIsRefusedWithFileAndFuzzyliteMessage) {
    std::string text = read_default_rules();
    ASSERT_FALSE(text.empty());
    text += "  rule: if Complexity is HUGE then LightSamples is VS\n";
    TempFile file("badrule.fll", text);
    auto tuner = FuzzyTuner::load(file.path());
    ASSERT_FALSE(tuner.ok());
    EXPECT_NE(tuner.error().message.find(file.path()), std::string::npos) << tuner.error().message;
    EXPECT_NE(tuner.error().message.find("HUGE"), std::string::npos) << tuner.error().message;
}

TEST(FuzzyTunerTest, MissingOptimizationVariableIsRefused) {
    const std::string text = R"(Engine: partial
InputVariable: Complexity
  enabled: true
  range: 0.000 1.000
  term: LOW Triangle 0.000 0.000 1.000
InputVariable: Size
  enabled: true
  range: 0.000 1.000
  term: LOW Triangle 0.000 0.000 1.000
OutputVariable: LightSamples
  enabled: true
  range: 0.500 1.000
  aggregation: Maximum
  defuzzifier: Centroid 100
  default: nan
  term: VS Triangle 0.375 0.500 0.625
OutputVariable: RecursionLevel
  enabled: true
  range: 0.500 1.000
  aggregation: Maximum
  defuzzifier: Centroid 100
  default: nan
  term: VS Triangle 0.375 0.500 0.625
RuleBlock: mamdani
  enabled: true
  conjunction: Minimum
  disjunction: Maximum
  implication: Minimum
  activation: General
  rule: if Complexity is LOW and Size is LOW then LightSamples is VS and RecursionLevel is VS
)";
    TempFile file("nooptimization.fll", text);
    auto tuner = FuzzyTuner::load(file.path());
    ASSERT_FALSE(tuner.ok());
    EXPECT_NE(tuner.error().message.find(file.path()), std::string::npos) << tuner.error().message;
    EXPECT_NE(tuner.error().message.find("Optimization"), std::string::npos)
        << tuner.error().message;
}

TEST(FuzzyTunerTest, InterpolationBandWidensWithTheNeighboursDifference) {
    auto tuner = default_tuner();
    ASSERT_NE(tuner, nullptr);
    for (OptimizationLevel level : kCuttingLevels) {
        double alike = tuner->fractions(0.5, 0.5, level, 0.0).interpolation_band;
        double some = tuner->fractions(0.5, 0.5, level, 0.5).interpolation_band;
        double unlike = tuner->fractions(0.5, 0.5, level, 1.0).interpolation_band;
        EXPECT_GE(alike, 0.25);
        EXPECT_LT(alike, 0.45) << optimization_level_name(level);
        EXPECT_LT(alike, some);
        EXPECT_LT(some, unlike);
        EXPECT_GT(unlike, 0.85) << optimization_level_name(level);
    }
}

TEST(FuzzyTunerTest, RulesWithoutTheBandGiveEveryBandItsFullSize) {
    // The shipped rules without Neighbours, InterpolationBand and their three rules.
    std::string text = read_default_rules();
    size_t a = text.find("InputVariable: Neighbours");
    size_t b = text.find("# The rules partition");
    ASSERT_TRUE(a != std::string::npos && b != std::string::npos && a < b);
    text.erase(a, b - a);
    size_t rules = text.find("  # The interpolation band follows");
    ASSERT_NE(rules, std::string::npos);
    text.erase(rules);  // its three rules close the file
    TempFile file("noband.fll", text);
    auto tuner = FuzzyTuner::load(file.path());
    ASSERT_TRUE(tuner.ok()) << tuner.error().message;
    EXPECT_DOUBLE_EQ((*tuner)->fractions(0.5, 0.5, OptimizationLevel::kBig, 0.0).interpolation_band,
                     1.0);
    // One without the other is refused.
    std::string half = read_default_rules();
    size_t out = half.find("OutputVariable: InterpolationBand");
    half.erase(out, half.find("# The rules partition") - out);
    half.erase(half.find("  # The interpolation band follows"));
    TempFile half_file("halfband.fll", half);
    auto refused = FuzzyTuner::load(half_file.path());
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("defined together"), std::string::npos)
        << refused.error().message;
}

TEST(FuzzyTunerTest, MissingFileIsNotFound) {
    auto tuner = FuzzyTuner::load("/nonexistent/yafrid/rules.fll");
    ASSERT_FALSE(tuner.ok());
    EXPECT_EQ(tuner.error().code, ErrorCode::kNotFound);
    EXPECT_NE(tuner.error().message.find("/nonexistent/yafrid/rules.fll"), std::string::npos);
}

TEST(FuzzyTunerTest, OptimizationLevelNamesRoundTrip) {
    for (OptimizationLevel level :
         {OptimizationLevel::kNone, OptimizationLevel::kVerySmall, OptimizationLevel::kSmall,
          OptimizationLevel::kNormal, OptimizationLevel::kBig, OptimizationLevel::kVeryBig}) {
        auto parsed = parse_optimization_level(optimization_level_name(level));
        ASSERT_TRUE(parsed.ok()) << parsed.error().message;
        EXPECT_EQ(parsed.value(), level);
    }
    EXPECT_STREQ(optimization_level_name(OptimizationLevel::kVeryBig), "very-big");
}

TEST(FuzzyTunerTest, UnknownOptimizationLevelIsRefused) {
    auto parsed = parse_optimization_level("huge");
    ASSERT_FALSE(parsed.ok());
    EXPECT_EQ(parsed.error().code, ErrorCode::kInvalidArgument);
    EXPECT_NE(parsed.error().message.find("huge"), std::string::npos);
    EXPECT_FALSE(parse_optimization_level("").ok());
    EXPECT_FALSE(parse_optimization_level("Very-Big").ok());
}

}  // namespace
}  // namespace yafrid
