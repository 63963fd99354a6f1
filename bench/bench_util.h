// Helpers the benchmarks share.
#pragma once

#include <algorithm>
#include <vector>

namespace yafrid_bench {

// The median of the values (0 for none): benchmarks quote medians, the machines being noisy.
inline double median(std::vector<double> v) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace yafrid_bench
