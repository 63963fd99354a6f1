// Routes: the web interface (Yafrid-WEB): its page and files, and the live updates of the
// project list that its pages subscribe to.
#include "server/http/routes.h"

namespace yafrid {

void add_web_routes(RouteTable& table, const WebAssets* web, LiveUpdates& live) {
    auto serve = [web](Call& call, const std::string& name) {
        if (!web)
            return call.respond(HttpResponse::error(
                404, "not_found",
                "the web interface is not installed with this server (share/yafrid/web; or "
                "start it with --web FOLDER)"));
        call.respond(web->serve(name, call.request));
    };
    // One page: the interface routes by the URL's fragment (#/projects/ID), so every link into
    // it is this one path.
    table.add("GET", "/", Access::kPublic, [serve](Call& call) { serve(call, "index.html"); });
    table.add("GET", "/app/{file}", Access::kPublic,
              [serve](Call& call) { serve(call, call.request.params["file"]); });
    table.add("GET", "/api/v1/events", Access::kUser,
              [&live](Call& call) { open_live_stream(call, live, ""); });
}

}  // namespace yafrid
