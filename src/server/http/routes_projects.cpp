// Routes: clients' projects (submit, list, show, units, analysis picture, cancel, delete, result).
#include "server/http/codecs.h"
#include "server/http/routes.h"
#include "util/parse.h"

namespace yafrid {

namespace {

void reply_blob(Call& call, Result<Blob> blob) {
    if (!blob.ok()) return call.respond(HttpResponse::from_error(blob.error()));
    HttpResponse out;
    out.content_type = blob->content_type;
    out.body = std::move(blob->bytes);
    call.respond(std::move(out));
}

// The project of the path if the caller may see it: its owner, or an administrator. Another
// client's project is "not found", as if it did not exist.
Status may_see(Call& call, Distributor& d) {
    const std::string& id = call.request.params["id"];
    auto p = d.project_record(id);
    if (!p.ok()) return p.error();
    if (!call.is_admin() && p->owner_id != call.me().user_id)
        return make_error(ErrorCode::kNotFound, "no project '{}'", id);
    return {};
}

// Runs the handler only for a caller who may see the project.
RouteHandler owned(Distributor& d, RouteHandler handler) {
    return [&d, handler = std::move(handler)](Call& call) {
        Status st = may_see(call, d);
        if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
        handler(call);
    };
}

}  // namespace

void add_project_routes(RouteTable& table, Distributor& d) {
    const std::string projects = "/api/v1/projects";
    table.add("POST", projects, Access::kClient, [&d](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto request = project_request_from_json(*j);
        if (!request.ok()) return call.respond(HttpResponse::from_error(request.error()));
        request->owner_id = call.me().user_id;
        reply(call, d.create_project(*request), 201);
    });
    // Administrators list every project; a client its own.
    table.add("GET", projects, Access::kClient, [&d](Call& call) {
        auto ps = d.list_projects(call.is_admin() ? "" : call.me().user_id);
        if (!ps.ok()) return call.respond(HttpResponse::from_error(ps.error()));
        json list = json::array();
        for (const ProjectStatus& p : *ps) list.push_back(to_json(p));
        call.respond(ok_json({{"projects", list}}));
    });
    table.add("GET", projects + "/{id}", Access::kClient,
              owned(d, [&d](Call& call) { reply(call, d.project(call.request.params["id"])); }));
    table.add("GET", projects + "/{id}/units", Access::kClient, owned(d, [&d](Call& call) {
                  auto p = d.project(call.request.params["id"]);
                  if (!p.ok()) return call.respond(HttpResponse::from_error(p.error()));
                  json list = json::array();
                  for (const UnitRecord& u : p->units) list.push_back(to_json(u));
                  call.respond(ok_json({{"units", list}}));
              }));
    // The paper's Figure 5: the importance map the analysis unit measured, with the Analyst's
    // partition (the render units' cores) drawn on it, at the frame's size.
    table.add("GET", projects + "/{id}/analysis", Access::kClient, owned(d, [&d](Call& call) {
                  reply_blob(call, d.analysis_picture(call.request.params["id"]));
              }));
    table.add("POST", projects + "/{id}/cancel", Access::kClient, owned(d, [&d](Call& call) {
                  const std::string& id = call.request.params["id"];
                  Status st = d.cancel(id);
                  if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
                  call.respond(ok_json({{"id", id}, {"state", "cancelled"}}));
              }));
    table.add("DELETE", projects + "/{id}", Access::kClient, owned(d, [&d](Call& call) {
                  const std::string& id = call.request.params["id"];
                  Status st = d.remove(id);
                  if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
                  call.respond(ok_json({{"id", id}, {"deleted", true}}));
              }));
    table.add("GET", projects + "/{id}/result", Access::kClient, owned(d, [&d](Call& call) {
                  auto& query = call.request.query;
                  std::string format = query.count("format") ? query["format"] : "png";
                  std::optional<int> frame;
                  if (query.count("frame")) {
                      auto f = parse_integer(query["frame"], "query parameter frame", 0, 1 << 24);
                      if (!f.ok()) return call.respond(HttpResponse::from_error(f.error()));
                      frame = int(*f);
                  }
                  reply_blob(call, d.result(call.request.params["id"], frame, format));
              }));
}

}  // namespace yafrid
