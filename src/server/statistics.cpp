// Statistics (see statistics.h).
#include "server/statistics.h"

#include <algorithm>

namespace yafrid {

bool Statistics::online(const ProviderRecord& p) const {
    return !p.left && clock_() - p.last_seen_ms <= online_ms_;
}

Result<std::vector<ProviderStatus>> Statistics::providers(const std::string& owner_id,
                                                          const std::string& after, int limit) {
    auto ps = store_.list_providers_page(owner_id, after, limit);
    if (!ps.ok()) return ps.error();
    std::vector<ProviderStatus> out;
    out.reserve(ps->size());
    for (ProviderListing& l : *ps) {
        const ProviderRecord& p = l.record;
        std::string state = p.blocked    ? "blocked"
                            : !online(p) ? "offline"
                                         : (l.unit_id ? "busy" : "idle");
        out.push_back(ProviderStatus{std::move(l.record), std::move(state), l.unit_id,
                                     std::move(l.project_id)});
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

Status Statistics::begin_sampling(int64_t now_ms) {
    auto last = store_.stats_samples(0, 1);
    if (!last.ok()) return last.error();
    last_sample_ms_ = last->empty() ? now_ms : std::min(now_ms, last->back().t_ms);
    auto v = store_.validation_counts();
    if (!v.ok()) return v.error();
    last_validation_failures_ = v->second;
    return {};
}

Status Statistics::sample(int64_t now_ms, int64_t lease_expiries, int64_t keep_ms) {
    if (last_sample_ms_ < 0) YAFRID_TRY(begin_sampling(now_ms));
    auto s = system();
    if (!s.ok()) return s.error();
    auto done = store_.units_done_between(last_sample_ms_, now_ms);
    if (!done.ok()) return done.error();
    StatsSample x;
    x.t_ms = now_ms;
    x.providers_online = s->providers_online;
    x.providers_busy = s->providers_busy;
    x.projects_queued = s->projects_queued;
    x.projects_rendering = s->projects_rendering;
    x.units_queued = s->units_queued;
    x.units_leased = s->units_leased;
    x.units_done = *done;
    x.lease_expiries = lease_expiries;
    x.validation_failures =
        std::max<int64_t>(0, s->validation_failures - last_validation_failures_);
    YAFRID_TRY(store_.add_stats_sample(x, now_ms - keep_ms));
    last_sample_ms_ = now_ms;
    last_validation_failures_ = s->validation_failures;
    return {};
}

Result<std::vector<MachineBucket>> Statistics::machine_history(const std::string& provider_id,
                                                               int64_t since_ms,
                                                               int64_t bucket_ms) {
    auto got = store_.machine_history(provider_id, since_ms, bucket_ms);
    if (!got.ok()) return got.error();
    std::vector<MachineBucket> out;
    size_t next = 0;
    for (int64_t t = since_ms; t < clock_(); t += bucket_ms) {
        if (next < got->size() && (*got)[next].t_ms == t)
            out.push_back((*got)[next++]);
        else
            out.push_back(MachineBucket{t, 0, 0.0});
    }
    return out;
}

Result<std::vector<StatsSample>> Statistics::history(int64_t since_ms, int limit) {
    return store_.stats_samples(since_ms, limit);
}

}  // namespace yafrid
