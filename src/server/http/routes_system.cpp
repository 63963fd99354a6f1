// Routes: health and the Statistics module's system figures.
#include <spdlog/spdlog.h>

#include "server/http/codecs.h"
#include "server/http/routes.h"

namespace yafrid {

void add_system_routes(RouteTable& table, Distributor& d) {
    // Up, and whether its database answers: 503 while it does not (a lost PostgreSQL connection
    // is being opened again), so that a load balancer sends the providers to another server.
    table.add("GET", "/api/v1/health", Access::kPublic, [&d](Call& call) {
        const StoreHealth h = d.store_health();
        json database{{"engine", h.engine}, {"ok", h.ok}, {"reconnects", h.reconnects}};
        if (!h.ok) {
            // The details (hosts, paths) are for the log, not for anyone who asks.
            spdlog::warn("health: the database does not answer: {}", h.error);
            database["error"] = "the database does not answer";
        }
        HttpResponse r = ok_json({{"status", h.ok ? "ok" : "degraded"}, {"database", database}});
        if (!h.ok) r.status = 503;
        call.respond(std::move(r));
    });
    table.add("GET", "/api/v1/system", Access::kUser,
              [&d](Call& call) { reply(call, d.statistics().system()); });
    // The figures over time: a sample every stats interval, the last ?minutes= (default 60).
    table.add("GET", "/api/v1/system/history", Access::kUser, [&d](Call& call) {
        auto minutes = query_integer(call.request, "minutes", 1, 7 * 24 * 60, 60);
        if (!minutes.ok()) return call.respond(HttpResponse::from_error(minutes.error()));
        auto h = d.statistics().history(d.now() - *minutes * 60000, 10000);
        if (!h.ok()) return call.respond(HttpResponse::from_error(h.error()));
        json samples = json::array();
        for (const StatsSample& x : *h) samples.push_back(to_json(x));
        call.respond(
            ok_json({{"interval_ms", d.settings().stats_interval_ms}, {"samples", samples}}));
    });
}

}  // namespace yafrid
