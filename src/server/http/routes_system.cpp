// Routes: health and the Statistics module's system figures.
#include "server/http/codecs.h"
#include "server/http/routes.h"

namespace yafrid {

void add_system_routes(RouteTable& table, Distributor& d) {
    table.add("GET", "/api/v1/health", Access::kPublic, [](Call& call) {
        call.respond(ok_json({{"status", "ok"}}));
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
