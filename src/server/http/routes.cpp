// The whole route table and the handlers' helpers (see routes.h).
#include "server/http/routes.h"

#include "util/parse.h"

namespace yafrid {

RouteTable server_routes(Distributor& d, Pool& pool, Accounts& accounts, Groups& groups,
                         Offload offload) {
    RouteTable table;
    add_system_routes(table, d);
    add_account_routes(table, accounts);
    add_blob_routes(table, pool, d);
    add_project_routes(table, d, groups, std::move(offload));
    add_group_routes(table, groups);
    add_provider_routes(table, d);
    add_blackboard_routes(table, d);
    add_unit_routes(table, d);
    return table;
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

Result<int64_t> wait_ms_of(const HttpRequest& req, const Distributor& d) {
    auto it = req.query.find("wait");
    if (it == req.query.end()) return int64_t(d.settings().poll_seconds) * 1000;
    auto s = parse_integer(it->second, "query parameter wait", 0, 3600);
    if (!s.ok()) return s.error();
    return std::min<int64_t>(*s, d.settings().poll_seconds) * 1000;
}

}  // namespace yafrid
