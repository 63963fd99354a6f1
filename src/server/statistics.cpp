// Statistics (see statistics.h).
#include "server/statistics.h"

namespace yafrid {

bool Statistics::online(const ProviderRecord& p) const {
    return !p.left && clock_() - p.last_seen_ms <= online_ms_;
}

Result<std::vector<ProviderStatus>> Statistics::providers() {
    auto ps = store_.list_providers();
    if (!ps.ok()) return ps.error();
    std::vector<ProviderStatus> out;
    for (ProviderRecord& p : *ps) {
        auto unit = store_.leased_unit_of(p.id);
        if (!unit.ok()) return unit.error();
        std::string state = !online(p) ? "offline" : (unit->has_value() ? "busy" : "idle");
        out.push_back(ProviderStatus{std::move(p), std::move(state)});
    }
    return out;
}

Result<SystemStats> Statistics::system() { return store_.system_stats(clock_(), online_ms_); }

}  // namespace yafrid
