// Comparing two providers' analysis results (see analysis_check.h).
#include "optimize/analysis_check.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

namespace yafrid {
namespace {

bool same_bits(float a, float b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// The map's times summed per block and divided by their total (uniform if the total is 0). Each
// pixel's time is capped at kSpikeCap times the median of the map's non-zero times first: a pause
// of the machine (an interrupt, another process) lands on one pixel and can weigh more than a
// whole block.
constexpr double kSpikeCap = 8;

std::vector<double> time_distribution(const Image& m, int bx, int by) {
    std::vector<double> d(size_t(bx) * by, 0.0);
    std::vector<float> times;
    times.reserve(m.pixels().size());
    for (const Rgb& p : m.pixels()) times.push_back(std::isfinite(p.x) ? std::max(0.0f, p.x) : 0);
    std::vector<float> sorted;
    for (float t : times)
        if (t > 0) sorted.push_back(t);
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double cap = sorted.empty() ? 0 : kSpikeCap * sorted[sorted.size() / 2];
    double total = 0;
    for (int y = 0; y < m.height(); ++y) {
        const int row = int(int64_t(y) * by / m.height());
        for (int x = 0; x < m.width(); ++x) {
            double t = times[size_t(y) * m.width() + x];
            if (cap > 0) t = std::min(t, cap);
            d[size_t(row) * bx + size_t(int64_t(x) * bx / m.width())] += t;
            total += t;
        }
    }
    for (double& v : d) v = total > 0 ? v / total : 1.0 / double(d.size());
    return d;
}

}  // namespace

double analysis_time_distance(const Image& a, const Image& b, int blocks) {
    const int bx = std::max(1, std::min(blocks, a.width()));
    const int by = std::max(1, std::min(blocks, a.height()));
    std::vector<double> p = time_distribution(a, bx, by), q = time_distribution(b, bx, by);
    double sum = 0;
    for (size_t i = 0; i < p.size(); ++i) sum += std::abs(p[i] - q[i]);
    return 0.5 * sum;
}

AnalysisComparison compare_analyses(const Image& a, const Image& b, double tolerance) {
    AnalysisComparison c;
    if (a.width() != b.width() || a.height() != b.height()) {
        c.disagreement = fmt::format("the results are {}x{} and {}x{}", a.width(), a.height(),
                                     b.width(), b.height());
        return c;
    }
    for (int y = 0; y < a.height(); ++y)
        for (int x = 0; x < a.width(); ++x) {
            const Rgb& p = a.at(x, y);
            const Rgb& q = b.at(x, y);
            if (!same_bits(p.y, q.y) || !same_bits(p.z, q.z)) {
                c.disagreement = fmt::format(
                    "pixel ({}, {}): rays {} and {}, variance {} and {} (these are computed, and "
                    "equal on every machine)",
                    x, y, p.y, q.y, p.z, q.z);
                return c;
            }
        }
    c.time_distance = analysis_time_distance(a, b);
    if (!(c.time_distance <= tolerance))
        c.disagreement = fmt::format(
            "the measured times are distributed differently over the frame (distance {:.3f}, "
            "tolerance {:.3f})",
            c.time_distance, tolerance);
    return c;
}

}  // namespace yafrid
