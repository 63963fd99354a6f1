// Routes: MAgArRO's blackboard. Agents long-poll for calls for proposals and answer with bids;
// anyone may look at the board (agents, awards, the open round, waiting tasks).
#include "server/http/codecs.h"
#include "server/http/routes.h"

namespace yafrid {

void add_blackboard_routes(RouteTable& table, Distributor& d) {
    table.add("POST", "/api/v1/providers/{id}/cfp", Access::kProviderInPath, [&d](Call& call) {
        auto wait = wait_ms_of(call.request, d);
        if (!wait.ok()) return call.respond(HttpResponse::from_error(wait.error()));
        d.request_call(call.provider.id, *wait,
                       [respond = call.respond](std::optional<CallForProposals> c) {
                           if (!c) return respond(no_content());
                           respond(ok_json(to_json(*c)));
                       });
    });
    table.add("POST", "/api/v1/providers/{id}/bids", Access::kProviderInPath, [&d](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto bids = bid_set_from_json(*j, call.provider.id);
        if (!bids.ok()) return call.respond(HttpResponse::from_error(bids.error()));
        auto awards = d.bid(*bids);
        if (!awards.ok()) return call.respond(HttpResponse::from_error(awards.error()));
        call.respond(ok_json({{"accepted", true}, {"awards", *awards}}));
    });
    table.add("GET", "/api/v1/blackboard", Access::kUser,
              [&d](Call& call) { call.respond(ok_json(to_json(d.scheduler().snapshot()))); });
}

}  // namespace yafrid
