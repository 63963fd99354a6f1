// Validation of MAgArRO's analysis results, which are not all bit-reproducible. An analysis unit's
// result is a cost image: R = microseconds of CPU per pixel (measured: it differs with the
// machine's speed and with noise), G = rays traced and B = the relative luminance variance
// (computed: the same bits on every machine, like a tile's pixels). Two results agree when G and B
// are equal bit for bit and their times are distributed alike over the frame: each map's times are
// summed over a grid of blocks and divided by their total, and the two distributions may differ by
// at most `tolerance` in total-variation distance (half the sum of the absolute differences, 0 to
// 1). A faster or slower machine scales every time alike and passes; a result whose times were made
// up, flattened or moved to another part of the frame does not. docs/validation.md gives the
// measured figures behind the default tolerance.
#pragma once

#include <string>

#include "core/image.h"

namespace yafrid {

// The default tolerance (bench/analysis_tolerance_bench: honest pairs measured up to about a
// third of it on a loaded machine).
inline constexpr double kAnalysisTimeTolerance = 0.15;
// Blocks per side of the grid the times are summed over (fewer when the map is smaller).
inline constexpr int kAnalysisBlocks = 8;

// The total-variation distance of the two maps' time distributions over the block grid. Both
// must have the same size. A map whose times sum to 0 counts as uniform.
double analysis_time_distance(const Image& a, const Image& b, int blocks = kAnalysisBlocks);

struct AnalysisComparison {
    double time_distance = 0;
    std::string disagreement;  // empty: the results agree; else what differs, and where
    bool agree() const { return disagreement.empty(); }
};
AnalysisComparison compare_analyses(const Image& a, const Image& b,
                                    double tolerance = kAnalysisTimeTolerance);

}  // namespace yafrid
