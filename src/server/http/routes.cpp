// The whole route table and the handlers' helpers (see routes.h).
#include "server/http/routes.h"

#include <random>

#include "util/parse.h"

namespace yafrid {

RouteTable server_routes(const RouteContext& c) {
    RouteTable table;
    Distributor& d = c.distributor;
    add_web_routes(table, c.web, c.live);
    add_system_routes(table, d, c.pool, c.metrics);
    add_account_routes(table, c.accounts);
    add_blob_routes(table, c.pool, d);
    add_project_routes(table, d, c.groups, c.offload, c.live);
    add_group_routes(table, c.groups);
    add_provider_routes(table, d);
    add_blackboard_routes(table, d);
    add_unit_routes(table, d);
    return table;
}

void open_live_stream(Call& call, LiveUpdates& live, const std::string& project_id) {
    auto seconds =
        query_integer(call.request, "seconds", 1,
                      std::max<int64_t>(1, live.settings().stream_lifetime_ms / 1000), 0);
    if (!seconds.ok()) return call.respond(HttpResponse::from_error(seconds.error()));
    int64_t lifetime_ms = *seconds * 1000;  // 0: the settings' lifetime
    Status st = live.may_open(call.me());
    if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
    call.respond(HttpResponse::event_stream(
        [&live, who = call.me(), project_id, lifetime_ms](std::shared_ptr<EventStream> stream) {
            // The browser's EventSource reconnects by itself after this many milliseconds.
            stream->retry(2000);
            live.add(who, project_id, std::move(stream), lifetime_ms);
        }));
}

HttpResponse ok_json(const json& j, int status) { return HttpResponse::json(status, j.dump()); }

HttpResponse no_content() {
    HttpResponse r;
    r.status = 204;
    return r;
}

Result<json> body_json(const HttpRequest& req, bool empty_is_object) {
    if (req.body.empty() && empty_is_object) return json::object();
    return parse_json(req.body, "request body");
}

Result<int64_t> query_integer(const HttpRequest& req, const std::string& name, int64_t lo,
                              int64_t hi, int64_t absent) {
    auto it = req.query.find(name);
    if (it == req.query.end()) return absent;
    return parse_integer(it->second, "query parameter " + name, lo, hi);
}

Result<int64_t> wait_ms_of(const HttpRequest& req, const Distributor& d) {
    auto s = query_integer(req, "wait", 0, 3600, d.settings().poll_seconds);
    if (!s.ok()) return s.error();
    int64_t ms = std::min<int64_t>(*s, d.settings().poll_seconds) * 1000;
    // A long poll ends at a random moment in the last quarter of its wait, so that machines
    // that began waiting together (a server start, the end of a project) do not all come back
    // at once, time after time: 10,000 polls ending in one instant were the heartbeats' slowest
    // moments.
    if (ms >= 4) {
        thread_local std::minstd_rand jitter(std::random_device{}());
        ms -= std::uniform_int_distribution<int64_t>(0, ms / 4)(jitter);
    }
    return ms;
}

}  // namespace yafrid
