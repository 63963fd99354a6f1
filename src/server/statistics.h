// Statistics: figures on providers, projects and the system, from the store.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "server/store/store.h"

namespace yafrid {

struct ProviderStatus {
    ProviderRecord record;
    std::string state;  // "offline", "idle" or "busy"
    // The unit it holds a lease on now, and that unit's project (busy machines).
    std::optional<int64_t> unit_id;
    std::string project_id;
};

class Statistics {
  public:
    Statistics(Store& store, std::function<int64_t()> clock, int64_t online_ms)
        : store_(store), clock_(std::move(clock)), online_ms_(online_ms) {}

    // Seen within the online window and not gone.
    bool online(const ProviderRecord& p) const;
    // A page of machines by registration: all (owner_id empty) or one account's, after the
    // machine `after`, at most `limit` (0: all). One query for the page.
    Result<std::vector<ProviderStatus>> providers(const std::string& owner_id = "",
                                                  const std::string& after = "", int limit = 0);
    Result<std::optional<ProviderRecord>> provider(const std::string& id) {
        return store_.get_provider(id);
    }
    Result<SystemStats> system();
    // Sampling starts: the first interval runs from the last sample kept (before a restart) or
    // from now.
    Status begin_sampling(int64_t now_ms);
    // Keeps the figures of now, with what happened since the last sample (`lease_expiries` the
    // caller counted), forgetting samples older than `keep_ms`.
    Status sample(int64_t now_ms, int64_t lease_expiries, int64_t keep_ms);
    Result<std::vector<StatsSample>> history(int64_t since_ms, int limit);
    // A machine's units and CPU time by hour (or `bucket_ms`) since `since_ms`, every span
    // listed (zero where it did nothing).
    Result<std::vector<MachineBucket>> machine_history(const std::string& provider_id,
                                                       int64_t since_ms, int64_t bucket_ms);

  private:
    Store& store_;
    std::function<int64_t()> clock_;
    int64_t online_ms_;
    int64_t last_sample_ms_ = -1;  // -1: none yet (the first counts from start)
    int64_t last_validation_failures_ = 0;
    int64_t started_ms_ = -1;
};

}  // namespace yafrid
