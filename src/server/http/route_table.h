// The server's route table: for each route its method, path, handler and who may call it. The
// HTTP server, the OpenAPI check (docs/api.yaml) and, with accounts, the authorization matrix all
// read this one table.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "server/http/http_server.h"
#include "server/identifier.h"
#include "server/store/store.h"

namespace yafrid {

// Who may call a route.
enum class Access {
    kPublic,            // anyone who reaches the server
    kProviderInPath,    // the provider named by the path's {id}, with its bearer token
    kProviderInHeader,  // the provider named by X-Provider-Id, with its bearer token
};
const char* access_name(Access a);  // "public", "provider"

// One request as a handler sees it: the request, the answer, and the caller once identified.
struct Call {
    HttpRequest& request;
    Respond respond;
    ProviderRecord provider;  // provider routes: the authenticated provider
};
using RouteHandler = std::function<void(Call& call)>;

struct Route {
    std::string method;
    std::string path;  // pattern, "{name}" segments are parameters
    Access access = Access::kPublic;
    RouteHandler handler;
};

class RouteTable {
  public:
    void add(std::string method, std::string path, Access access, RouteHandler handler);
    const std::vector<Route>& routes() const { return routes_; }
    // "METHOD PATH" of every route.
    std::vector<std::string> names() const;
    // Installs every route; provider routes authenticate the caller before their handler runs
    // (403 without the right token, 404 for an unknown provider).
    void install(HttpServer& http, Identifier& identifier) const;

  private:
    std::vector<Route> routes_;
};

}  // namespace yafrid
