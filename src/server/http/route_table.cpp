// The route table (see route_table.h).
#include "server/http/route_table.h"

namespace yafrid {

const char* access_name(Access a) { return a == Access::kPublic ? "public" : "provider"; }

void RouteTable::add(std::string method, std::string path, Access access, RouteHandler handler) {
    routes_.push_back(Route{std::move(method), std::move(path), access, std::move(handler)});
}

std::vector<std::string> RouteTable::names() const {
    std::vector<std::string> out;
    for (const Route& r : routes_) out.push_back(r.method + " " + r.path);
    return out;
}

void RouteTable::install(HttpServer& http, Identifier& identifier) const {
    for (const Route& route : routes_) {
        Access access = route.access;
        RouteHandler handler = route.handler;
        http.route(
            route.method, route.path,
            [access, handler, &identifier](HttpRequest& req, Respond respond) {
                Call call{req, std::move(respond), {}};
                if (access != Access::kPublic) {
                    const std::string prefix = "Bearer ";
                    std::string auth = req.header("authorization");
                    if (auth.rfind(prefix, 0) != 0)
                        return call.respond(HttpResponse::error(
                            403, "permission_denied", "missing 'Authorization: Bearer TOKEN'"));
                    std::string id = access == Access::kProviderInPath
                                         ? req.params["id"]
                                         : req.header("x-provider-id");
                    if (id.empty())
                        return call.respond(HttpResponse::error(
                            400, "invalid_argument",
                            "header X-Provider-Id: expected the provider's id"));
                    auto p = identifier.authenticate(id, auth.substr(prefix.size()));
                    if (!p.ok()) return call.respond(HttpResponse::from_error(p.error()));
                    call.provider = std::move(p.value());
                }
                handler(call);
            });
    }
}

}  // namespace yafrid
