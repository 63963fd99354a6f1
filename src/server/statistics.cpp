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
        std::string state = p.blocked    ? "blocked"
                            : !online(p) ? "offline"
                                         : (unit->has_value() ? "busy" : "idle");
        out.push_back(ProviderStatus{std::move(p), std::move(state)});
    }
    return out;
}

Result<SystemStats> Statistics::system() {
    auto s = store_.system_stats(clock_(), online_ms_);
    if (!s.ok()) return s;
    auto v = store_.validation_counts();
    if (!v.ok()) return v.error();
    s->units_validated = v->first;
    s->validation_failures = v->second;
    return s;
}

}  // namespace yafrid
