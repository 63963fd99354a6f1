// Helpers the benchmarks share.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <optional>
#include <type_traits>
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

// Runs measure() in a child process of its own (so that the peak memory it reports is its own)
// and returns its measurement, a trivially copyable struct with a bool `ok`; nothing when the
// child failed or its measurement is not ok.
template <typename F>
auto in_child(F measure) -> std::optional<decltype(measure())> {
    using M = decltype(measure());
    static_assert(std::is_trivially_copyable_v<M>, "the measurement crosses a pipe");
    int fds[2];
    if (pipe(fds) != 0) return std::nullopt;
    const pid_t child = fork();
    if (child == 0) {
        close(fds[0]);
        M m = measure();
        if (write(fds[1], &m, sizeof m) != ssize_t(sizeof m)) _exit(1);
        _exit(m.ok ? 0 : 1);
    }
    close(fds[1]);
    M m{};
    const bool got = read(fds[0], &m, sizeof m) == ssize_t(sizeof m);
    close(fds[0]);
    int status = 0;
    waitpid(child, &status, 0);
    if (!got || !m.ok) return std::nullopt;
    return m;
}

}  // namespace yafrid_bench
