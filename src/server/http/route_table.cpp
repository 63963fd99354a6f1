// The route table (see route_table.h).
#include "server/http/route_table.h"

#include <chrono>

namespace yafrid {

const char* access_name(Access a) {
    switch (a) {
        case Access::kPublic:
            return "public";
        case Access::kUser:
            return "user";
        case Access::kClient:
            return "client";
        case Access::kProviderUser:
            return "provider user";
        case Access::kAdministrator:
            return "administrator";
        case Access::kProviderInPath:
        case Access::kProviderInHeader:
            return "provider machine";
    }
    return "unknown";
}

bool role_allowed(Access a, Role role) {
    switch (a) {
        case Access::kPublic:
        case Access::kUser:
            return true;
        case Access::kClient:
            return role == Role::kClient || role == Role::kAdministrator;
        case Access::kProviderUser:
            return role == Role::kProvider || role == Role::kAdministrator;
        case Access::kAdministrator:
            return role == Role::kAdministrator;
        case Access::kProviderInPath:
        case Access::kProviderInHeader:
            return false;
    }
    return false;
}

namespace {

std::string cookie_value(const std::string& header, const std::string& name) {
    size_t at = 0;
    while (at < header.size()) {
        size_t end = header.find(';', at);
        if (end == std::string::npos) end = header.size();
        std::string part = header.substr(at, end - at);
        size_t start = part.find_first_not_of(' ');
        if (start != std::string::npos) part = part.substr(start);
        if (part.size() > name.size() && part.compare(0, name.size(), name) == 0 &&
            part[name.size()] == '=')
            return part.substr(name.size() + 1);
        at = end + 1;
    }
    return {};
}

HttpResponse unauthenticated(const std::string& message) {
    HttpResponse r = HttpResponse::error(401, "unauthenticated", message);
    r.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"yafrid\"");
    return r;
}

// The signed-in user of a request, from its bearer token or its session cookie.
Result<Principal> authenticate_user(HttpRequest& req, Accounts& accounts) {
    const std::string prefix = "Bearer ";
    std::string auth = req.header("authorization");
    if (!auth.empty()) {
        if (auth.rfind(prefix, 0) != 0)
            return make_error(ErrorCode::kUnauthenticated,
                              "header Authorization: expected 'Bearer TOKEN'");
        return accounts.authenticate(auth.substr(prefix.size()));
    }
    std::string session = cookie_value(req.header("cookie"), kSessionCookie);
    if (session.empty())
        return make_error(ErrorCode::kUnauthenticated,
                          "sign in first: send 'Authorization: Bearer TOKEN' (yafrid login)");
    auto p = accounts.authenticate(session);
    if (!p.ok()) return p.error();
    if (!p->session)
        return make_error(ErrorCode::kUnauthenticated, "the session cookie holds no session");
    // A session rides on a cookie the browser sends by itself: anything that changes state must
    // also carry the CSRF token that only our own pages know.
    bool safe = req.method == "GET" || req.method == "HEAD";
    if (!safe && !Accounts::csrf_matches(*p, req.header("x-csrf-token")))
        return make_error(ErrorCode::kPermission,
                          "header X-CSRF-Token: missing or wrong for this session");
    return p;
}

}  // namespace

void RouteTable::add(std::string method, std::string path, Access access, RouteHandler handler) {
    routes_.push_back(Route{std::move(method), std::move(path), access, std::move(handler), false});
}

void RouteTable::add_upload(std::string method, std::string path, Access access,
                            RouteHandler handler) {
    routes_.push_back(Route{std::move(method), std::move(path), access, std::move(handler), true});
}

std::vector<std::string> RouteTable::names() const {
    std::vector<std::string> out;
    for (const Route& r : routes_) out.push_back(r.method + " " + r.path);
    return out;
}

void RouteTable::install(HttpServer& http, Identifier& identifier, Accounts& accounts,
                         const BodyLimit& upload_limit, Metrics* metrics) const {
    for (const Route& route : routes_) {
        Access access = route.access;
        RouteHandler handler = route.handler;
        std::string name = route.method + " " + route.path;
        http.route(
            route.method, route.path,
            [access, handler, &identifier, &accounts, metrics, name](HttpRequest& req,
                                                                     Respond respond) {
                if (metrics) {
                    // The answer may come later (a long poll): time it when it does.
                    respond = [respond = std::move(respond), metrics, &name,
                               start = std::chrono::steady_clock::now()](HttpResponse r) {
                        metrics->observe_request(name, std::chrono::duration<double>(
                                                           std::chrono::steady_clock::now() - start)
                                                           .count());
                        respond(std::move(r));
                    };
                }
                Call call{req, std::move(respond), {}, std::nullopt};
                bool machine =
                    access == Access::kProviderInPath || access == Access::kProviderInHeader;
                if (access != Access::kPublic && !machine) {
                    auto p = authenticate_user(req, accounts);
                    if (!p.ok()) {
                        if (p.error().code == ErrorCode::kUnauthenticated)
                            return call.respond(unauthenticated(p.error().message));
                        return call.respond(HttpResponse::from_error(p.error()));
                    }
                    if (!role_allowed(access, p->role))
                        return call.respond(HttpResponse::error(
                            403, "permission_denied",
                            fmt::format("{} {}: not for the role '{}' (this route is for {})",
                                        req.method, req.path, role_name(p->role),
                                        access_name(access))));
                    call.user = std::move(p.value());
                }
                if (machine) {
                    const std::string prefix = "Bearer ";
                    std::string auth = req.header("authorization");
                    if (auth.rfind(prefix, 0) != 0)
                        return call.respond(
                            unauthenticated("missing 'Authorization: Bearer TOKEN' (the provider "
                                            "machine's token from its registration)"));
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
            },
            route.upload ? std::optional<BodyLimit>(upload_limit) : std::nullopt);
    }
}

}  // namespace yafrid
