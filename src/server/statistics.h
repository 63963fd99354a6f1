// Statistics: figures on providers, projects and the system, from the store.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "server/store/store.h"

namespace yafrid {

struct ProviderStatus {
    ProviderRecord record;
    std::string state;  // "offline", "idle" or "busy"
};

class Statistics {
  public:
    Statistics(Store& store, std::function<int64_t()> clock, int64_t online_ms)
        : store_(store), clock_(std::move(clock)), online_ms_(online_ms) {}

    // Seen within the online window and not gone.
    bool online(const ProviderRecord& p) const;
    Result<std::vector<ProviderStatus>> providers();
    Result<SystemStats> system();

  private:
    Store& store_;
    std::function<int64_t()> clock_;
    int64_t online_ms_;
};

}  // namespace yafrid
