// Helpers the benchmarks share.
#pragma once

#include <algorithm>
#include <vector>

#include "core/image.h"

namespace yafrid_bench {

// The median of the values (0 for none): benchmarks quote medians, the machines being noisy.
inline double median(std::vector<double> v) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// relMSE as `yafrid compare` gives it: linear, per channel, (a - ref)² / (ref² + kRelMseFloor),
// averaged over the frame. Both images must have the same size.
inline double rel_mse(const yafrid::Image& a, const yafrid::Image& ref) {
    double sum = 0;
    for (size_t i = 0; i < a.pixels().size(); ++i) {
        for (int c = 0; c < 3; ++c) {
            double r = ref.pixels()[i][c], d = a.pixels()[i][c] - r;
            sum += d * d / (r * r + yafrid::kRelMseFloor);
        }
    }
    return a.pixels().empty() ? 0 : sum / (3.0 * double(a.pixels().size()));
}

}  // namespace yafrid_bench
