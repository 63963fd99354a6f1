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
}

}  // namespace yafrid
