// Routes: the Identifier (registration), provider figures, heartbeats, leaving, and the long
// poll for work.
#include "server/http/codecs.h"
#include "server/http/routes.h"

namespace yafrid {

void add_provider_routes(RouteTable& table, Distributor& d) {
    const std::string providers = "/api/v1/providers";
    // A provider account (or an administrator) registers a machine; the machine then calls with
    // its own id and token.
    table.add("POST", providers, Access::kProviderUser, [&d](Call& call) {
        auto j = body_json(call.request, true);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto registration = provider_registration_from_json(*j);
        if (!registration.ok()) return call.respond(HttpResponse::from_error(registration.error()));
        auto c = d.register_provider(*registration, call.me().user_id, call.request.address);
        if (!c.ok()) return call.respond(HttpResponse::from_error(c.error()));
        call.respond(ok_json(
            {{"id", c->id}, {"token", c->token}, {"lease_seconds", d.settings().lease_seconds}},
            201));
    });
    // Administrators see every machine; a provider account its own. Pages of at most ?limit=
    // (10,000 by default) by registration after the machine ?after=; "next_after" is the next
    // page's ?after=, absent on the last page.
    table.add("GET", providers, Access::kProviderUser, [&d](Call& call) {
        constexpr int64_t kMaxPage = 10000;
        auto limit = query_integer(call.request, "limit", 1, kMaxPage, kMaxPage);
        if (!limit.ok()) return call.respond(HttpResponse::from_error(limit.error()));
        auto at = call.request.query.find("after");
        auto ps =
            d.statistics().providers(call.is_admin() ? "" : call.me().user_id,
                                     at == call.request.query.end() ? "" : at->second, int(*limit));
        if (!ps.ok()) return call.respond(HttpResponse::from_error(ps.error()));
        json list = json::array();
        for (const ProviderStatus& p : *ps) list.push_back(to_json(p));
        json out{{"providers", list}};
        if (int64_t(ps->size()) == *limit) out["next_after"] = ps->back().record.id;
        call.respond(ok_json(out));
    });
    // A machine's work over the last ?hours= (default 24, by hour): its owner's or an
    // administrator's; another account's machine is not found.
    table.add("GET", providers + "/{id}/history", Access::kProviderUser, [&d](Call& call) {
        const std::string& id = call.request.params["id"];
        auto p = d.statistics().provider(id);
        if (!p.ok()) return call.respond(HttpResponse::from_error(p.error()));
        if (!p->has_value() || (!call.is_admin() && (*p)->owner_id != call.me().user_id))
            return call.respond(
                HttpResponse::from_error(make_error(ErrorCode::kNotFound, "no provider '{}'", id)));
        auto hours = query_integer(call.request, "hours", 1, 24 * 31, 24);
        if (!hours.ok()) return call.respond(HttpResponse::from_error(hours.error()));
        constexpr int64_t kHourMs = 3'600'000;
        int64_t now = d.now();
        // Whole hours, so that buckets line up from one call to the next.
        int64_t since = (now / kHourMs - *hours + 1) * kHourMs;
        auto h = d.statistics().machine_history(id, since, kHourMs);
        if (!h.ok()) return call.respond(HttpResponse::from_error(h.error()));
        json buckets = json::array();
        for (const MachineBucket& b : *h)
            buckets.push_back(
                {{"t_ms", b.t_ms}, {"units_done", b.units_done}, {"cpu_seconds", b.cpu_seconds}});
        call.respond(ok_json({{"id", id}, {"bucket_ms", kHourMs}, {"buckets", buckets}}));
    });
    // An administrator clears a machine's block (it was caught with a wrong result, and its
    // owner has fixed it): it works again, checked on every unit until it has agreed again.
    table.add("POST", providers + "/{id}/unblock", Access::kAdministrator, [&d](Call& call) {
        Status st = d.unblock_provider(call.request.params["id"]);
        if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
        call.respond(ok_json({{"id", call.request.params["id"]}, {"blocked", false}}));
    });
    table.add("POST", providers + "/{id}/heartbeat", Access::kProviderInPath, [&d](Call& call) {
        auto j = body_json(call.request, true);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto beat = heartbeat_from_json(*j);
        if (!beat.ok()) return call.respond(HttpResponse::from_error(beat.error()));
        beat->provider_id = call.provider.id;
        auto valid = d.heartbeat(*beat);
        if (!valid.ok()) return call.respond(HttpResponse::from_error(valid.error()));
        json out = {{"ok", true}};
        if (valid->has_value()) out["lease_valid"] = **valid;
        call.respond(ok_json(out));
    });
    table.add("POST", providers + "/{id}/leave", Access::kProviderInPath, [&d](Call& call) {
        auto left = d.leave(call.provider.id);
        if (!left.ok()) return call.respond(HttpResponse::from_error(left.error()));
        call.respond(
            ok_json({{"released", left->released}, {"orphaned_awards", left->orphaned_awards}}));
    });
    table.add("POST", providers + "/{id}/work", Access::kProviderInPath, [&d](Call& call) {
        auto wait = wait_ms_of(call.request, d);
        if (!wait.ok()) return call.respond(HttpResponse::from_error(wait.error()));
        // ?count=N (1 to 64): up to N units at once, answered {"units": [...]} (empty after the
        // wait when there is none); the first comes as without it, the others from the queue.
        auto count = query_integer(call.request, "count", 0, kMaxResultBatch, 0);
        if (!count.ok()) return call.respond(HttpResponse::from_error(count.error()));
        if (*count > 0) {
            return d.request_work(
                call.provider.id, *wait,
                [&d, respond = call.respond, count = int(*count),
                 provider = call.provider.id](Result<std::optional<WorkAssignment>> work) {
                    if (!work.ok()) return respond(HttpResponse::from_error(work.error()));
                    std::vector<WorkAssignment> leased;
                    if (work->has_value()) {
                        leased.push_back(std::move(**work));
                        d.lease_queued(provider, count - 1, leased);
                    }
                    json units = json::array();
                    for (const WorkAssignment& w : leased) units.push_back(to_json(w));
                    respond(ok_json({{"units", std::move(units)}}));
                });
        }
        d.request_work(call.provider.id, *wait,
                       [respond = call.respond](Result<std::optional<WorkAssignment>> work) {
                           if (!work.ok()) return respond(HttpResponse::from_error(work.error()));
                           if (!work->has_value()) return respond(no_content());
                           respond(ok_json(to_json(**work)));
                       });
    });
}

}  // namespace yafrid
