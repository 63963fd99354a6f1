// A sliding-window rate limiter over named keys ("address 1.2.3.4", "name ana"): at most N events
// per key in any window. Sign-ins and provider registrations use it.
#pragma once

#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

namespace yafrid {

class RateLimiter {
  public:
    // `max_events` <= 0: no limit.
    RateLimiter(int max_events, int64_t window_ms) : max_(max_events), window_ms_(window_ms) {}

    // Counts one event for every key, or none when one of them is at its limit: then the
    // milliseconds until that key has room again. Thread-safe.
    std::optional<int64_t> note(const std::vector<std::string>& keys, int64_t now_ms);
    int max_events() const { return max_; }
    int64_t window_ms() const { return window_ms_; }

  private:
    static constexpr size_t kForgetAbove = 100000;  // keys kept before quiet ones are dropped

    int max_;
    int64_t window_ms_;
    std::mutex mutex_;
    std::unordered_map<std::string, std::deque<int64_t>> events_;  // key -> times in the window
};

}  // namespace yafrid
