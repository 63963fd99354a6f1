// The server's route table: for each route its method, path, handler and who may call it. The
// HTTP server, the OpenAPI check (docs/api.yaml) and the authorization matrix test all read this
// one table.
#pragma once

#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "net/http_server.h"
#include "server/accounts.h"
#include "server/identifier.h"
#include "server/metrics.h"
#include "server/store/store.h"

namespace yafrid {

// Who may call a route. User routes take a user's API token (Authorization: Bearer) or a web
// session (the session cookie, plus the X-CSRF-Token header on requests that change anything);
// machine routes take a registered provider machine's own token. Which objects a caller may see
// (its own projects, its own machines) the handlers decide from Call::user.
enum class Access {
    kPublic,            // anyone who reaches the server
    kUser,              // any signed-in user
    kClient,            // clients (their own projects) and administrators
    kProviderUser,      // provider accounts (their own machines) and administrators
    kAdministrator,     // administrators only
    kProviderInPath,    // the provider machine named by the path's {id}, with its token
    kProviderInHeader,  // the provider machine named by X-Provider-Id, with its token
};
const char* access_name(Access a);  // "public", "user", "client", ...
// Whether a signed-in user of this role passes the route's role check.
bool role_allowed(Access a, Role role);

// The name of the web session's cookie.
inline constexpr const char* kSessionCookie = "yafrid_session";

// One request as a handler sees it: the request, the answer, and the caller once identified.
struct Call {
    HttpRequest& request;
    Respond respond;
    ProviderRecord provider;        // machine routes: the authenticated provider machine
    std::optional<Principal> user;  // user routes: the signed-in user
    bool is_admin() const { return user && user->role == Role::kAdministrator; }
    // The signed-in user; only user routes have one (elsewhere it throws, which the HTTP server
    // answers with 500: a route whose rule does not fit its handler is a bug, never a way in).
    const Principal& me() const {
        if (!user) throw std::logic_error("a handler that needs a user on a route without one");
        return *user;
    }
};
using RouteHandler = std::function<void(Call& call)>;

struct Route {
    std::string method;
    std::string path;  // pattern, "{name}" segments are parameters
    Access access = Access::kPublic;
    RouteHandler handler;
    bool upload = false;  // takes files (up to the upload limit), not a JSON body
};

class RouteTable {
  public:
    void add(std::string method, std::string path, Access access, RouteHandler handler);
    // A route whose body is a file: scene files, results.
    void add_upload(std::string method, std::string path, Access access, RouteHandler handler);
    const std::vector<Route>& routes() const { return routes_; }
    // "METHOD PATH" of every route.
    std::vector<std::string> names() const;
    // Installs every route; routes that are not public authenticate the caller and check its
    // role before their handler runs (401 without valid credentials, 403 for a role the route
    // does not allow or a session request without its CSRF token, 404 for an unknown provider).
    // Upload routes take bodies up to `upload_limit`, the others the server's default limit.
    // With `metrics`, each answer's time is observed under the route's "METHOD PATTERN".
    void install(HttpServer& http, Identifier& identifier, Accounts& accounts,
                 const BodyLimit& upload_limit, Metrics* metrics = nullptr) const;

  private:
    std::vector<Route> routes_;
};

}  // namespace yafrid
