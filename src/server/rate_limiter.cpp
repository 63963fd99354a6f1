// The rate limiter (see rate_limiter.h).
#include "server/rate_limiter.h"

namespace yafrid {

std::optional<int64_t> RateLimiter::note(const std::vector<std::string>& keys, int64_t now_ms) {
    if (max_ <= 0) return std::nullopt;
    std::lock_guard<std::mutex> lock(mutex_);
    if (events_.size() > kForgetAbove) {  // many addresses: forget those quiet for a window
        for (auto it = events_.begin(); it != events_.end();)
            it = it->second.empty() || it->second.back() <= now_ms - window_ms_ ? events_.erase(it)
                                                                                : std::next(it);
    }
    for (const std::string& key : keys) {
        std::deque<int64_t>& times = events_[key];
        while (!times.empty() && times.front() <= now_ms - window_ms_) times.pop_front();
        if (int(times.size()) >= max_) return times.front() + window_ms_ - now_ms;
    }
    for (const std::string& key : keys) events_[key].push_back(now_ms);
    return std::nullopt;
}

}  // namespace yafrid
