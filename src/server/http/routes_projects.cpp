// Routes: clients' projects (submit, list, show, units, analysis picture, cancel, delete, result).
#include <spdlog/spdlog.h>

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

// The project of the path if the caller may see it: its owner, an administrator, or (to read
// only) a member of its group. Another client's project is "not found", as if it did not exist.
Status may_see(Call& call, Distributor& d, Groups& groups, bool to_read) {
    const std::string& id = call.request.params["id"];
    auto p = d.project_record(id);
    if (!p.ok()) return p.error();
    if (call.is_admin() || p->owner_id == call.me().user_id) return {};
    if (to_read && !p->group_id.empty()) {
        auto visible = groups.visible(call.me());
        if (!visible.ok()) return visible.error();
        if (visible->count(p->group_id)) return {};
    }
    return make_error(ErrorCode::kNotFound, "no project '{}'", id);
}

// Runs the handler only for a caller who may see the project (read) or change it (owner).
RouteHandler owned(Distributor& d, Groups& groups, RouteHandler handler, bool to_read = false) {
    return [&d, &groups, handler = std::move(handler), to_read](Call& call) {
        Status st = may_see(call, d, groups, to_read);
        if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
        handler(call);
    };
}
RouteHandler readable(Distributor& d, Groups& groups, RouteHandler handler) {
    return owned(d, groups, std::move(handler), true);
}

constexpr int64_t kMaxUnitsPage = 10000;
constexpr int64_t kMaxListPage = 10000;

// A page of the projects the caller may see: all for an administrator; a client's own and its
// groups'. At most ?limit= (kMaxListPage by default) after the project ?after=.
Result<std::vector<ProjectStatus>> visible_projects(Call& call, Distributor& d, Groups& groups,
                                                    int limit) {
    ProjectQuery q;
    q.all = call.is_admin();
    if (!q.all) {
        auto v = groups.visible(call.me());
        if (!v.ok()) return v.error();
        q.groups = std::move(v.value());
        q.owner_id = call.me().user_id;
    }
    if (auto it = call.request.query.find("after"); it != call.request.query.end())
        q.after = it->second;
    q.limit = limit;
    return d.list_projects(q);
}

Result<std::optional<int>> frame_parameter(Call& call) {
    auto& query = call.request.query;
    if (!query.count("frame")) return std::optional<int>();
    auto f = parse_integer(query["frame"], "query parameter frame", 0, 1 << 24);
    if (!f.ok()) return f.error();
    return std::optional<int>(int(*f));
}

}  // namespace

void add_project_routes(RouteTable& table, Distributor& d, Groups& groups, Offload offload,
                        LiveUpdates& live) {
    const std::string projects = "/api/v1/projects";
    table.add("POST", projects, Access::kClient, [&d, &groups, offload](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto request = project_request_from_json(*j);
        if (!request.ok()) return call.respond(HttpResponse::from_error(request.error()));
        request->owner_id = call.me().user_id;
        if (!request->group_id.empty()) {
            Status st = groups.may_submit(call.me(), request->group_id);
            if (!st.ok())
                return call.respond(HttpResponse::from_error(st.error().with_context("group")));
        }
        // The scene is unpacked and parsed on the intake thread; the answer comes from there.
        offload([&d, request = std::move(*request), respond = call.respond] {
            try {
                auto made = d.create_project(request);
                if (!made.ok()) return respond(HttpResponse::from_error(made.error()));
                respond(ok_json(to_json(*made), 201));
            } catch (const std::exception& e) {
                spdlog::error("POST /api/v1/projects: {}", e.what());
                respond(HttpResponse::from_error(
                    Error(ErrorCode::kInternal, "internal error while creating the project")));
            }
        });
    });
    // Administrators list every project; a client its own and its groups'.
    // Pages of at most ?limit= projects (10,000 by default) by creation, after the project
    // ?after=; "next_after" is the next page's ?after=, absent on the last page. Each project's
    // figures are kept in its row, so a page reads none of its units.
    table.add("GET", projects, Access::kClient, [&d, &groups](Call& call) {
        auto limit = query_integer(call.request, "limit", 1, kMaxListPage, kMaxListPage);
        if (!limit.ok()) return call.respond(HttpResponse::from_error(limit.error()));
        auto ps = visible_projects(call, d, groups, int(*limit));
        if (!ps.ok()) return call.respond(HttpResponse::from_error(ps.error()));
        json list = json::array();
        for (const ProjectStatus& p : *ps) list.push_back(to_json(p));
        json out{{"projects", list}};
        if (int64_t(ps->size()) == *limit) out["next_after"] = ps->back().project.id;
        call.respond(ok_json(out));
    });
    table.add("GET", projects + "/{id}", Access::kClient, readable(d, groups, [&d](Call& call) {
                  reply(call, d.project(call.request.params["id"], false));
              }));
    table.add(
        "GET", projects + "/{id}/units", Access::kClient, readable(d, groups, [&d](Call& call) {
            // Pages of at most ?limit= units (10,000 by default) after the unit ?after=;
            // "next_after" is the next page's ?after=, absent on the last page.
            auto limit = query_integer(call.request, "limit", 1, kMaxUnitsPage, kMaxUnitsPage);
            if (!limit.ok()) return call.respond(HttpResponse::from_error(limit.error()));
            auto after = query_integer(call.request, "after", 0, int64_t(1) << 53, 0);
            if (!after.ok()) return call.respond(HttpResponse::from_error(after.error()));
            auto units = d.units_page(call.request.params["id"], *after, int(*limit));
            if (!units.ok()) return call.respond(HttpResponse::from_error(units.error()));
            json list = json::array();
            for (const UnitRecord& u : *units) list.push_back(to_json(u));
            json out{{"units", list}};
            if (int64_t(units->size()) == *limit) out["next_after"] = units->back().id;
            call.respond(ok_json(out));
        }));
    // The scene's files by hash: the web interface submits a project again with other settings
    // (its files are in the pool already).
    table.add(
        "GET", projects + "/{id}/scene", Access::kClient,
        readable(d, groups, [&d](Call& call) { reply(call, d.scene(call.request.params["id"])); }));
    // A finished unit's pixels as PNG (the web interface draws the frame as it fills in).
    table.add("GET", projects + "/{id}/units/{unit}/image", Access::kClient,
              readable(d, groups, [&d](Call& call) {
                  auto unit = parse_integer(call.request.params["unit"], "path parameter unit", 1,
                                            int64_t(1) << 53);
                  if (!unit.ok()) return call.respond(HttpResponse::from_error(unit.error()));
                  reply_blob(call, d.unit_image(call.request.params["id"], *unit));
              }));
    // Server-sent events: the project's figures and its units as they change.
    table.add("GET", projects + "/{id}/events", Access::kClient,
              readable(d, groups, [&live](Call& call) {
                  open_live_stream(call, live, call.request.params["id"]);
              }));
    // The paper's Figure 5: the importance map the analysis unit measured, with the Analyst's
    // partition (the render units' cores) drawn on it, at the frame's size.
    table.add("GET", projects + "/{id}/analysis", Access::kClient,
              readable(d, groups, [&d](Call& call) {
                  reply_blob(call, d.analysis_picture(call.request.params["id"]));
              }));
    table.add("POST", projects + "/{id}/cancel", Access::kClient,
              owned(d, groups, [&d](Call& call) {
                  const std::string& id = call.request.params["id"];
                  Status st = d.cancel(id);
                  if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
                  call.respond(ok_json({{"id", id}, {"state", "cancelled"}}));
              }));
    table.add("DELETE", projects + "/{id}", Access::kClient, owned(d, groups, [&d](Call& call) {
                  const std::string& id = call.request.params["id"];
                  Status st = d.remove(id);
                  if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
                  call.respond(ok_json({{"id", id}, {"deleted", true}}));
              }));
    table.add("GET", projects + "/{id}/result", Access::kClient,
              readable(d, groups, [&d](Call& call) {
                  auto& query = call.request.query;
                  std::string format = query.count("format") ? query["format"] : "png";
                  auto frame = frame_parameter(call);
                  if (!frame.ok()) return call.respond(HttpResponse::from_error(frame.error()));
                  reply_blob(call, d.result(call.request.params["id"], *frame, format));
              }));
    // The paper's Figure 7 f: an optimized render against the same scene and settings rendered
    // at level none (the newest the caller may see): figures as JSON, or the picture as PNG.
    table.add(
        "GET", projects + "/{id}/difference", Access::kClient,
        readable(d, groups, [&d, &groups, offload](Call& call) {
            auto& query = call.request.query;
            std::string format = query.count("format") ? query["format"] : "json";
            if (format != "json" && format != "png")
                return call.respond(HttpResponse::error(400, "invalid_argument",
                                                        "query parameter format: json or png"));
            auto frame = frame_parameter(call);
            if (!frame.ok()) return call.respond(HttpResponse::from_error(frame.error()));
            auto seen = visible_projects(call, d, groups, 0);
            if (!seen.ok()) return call.respond(HttpResponse::from_error(seen.error()));
            std::vector<ProjectRecord> candidates;
            for (const ProjectStatus& p : *seen) candidates.push_back(p.project);
            // Two frames are read and compared: on the intake thread, not an io thread.
            offload([&d, id = call.request.params["id"], candidates = std::move(candidates),
                     frame = *frame, format, respond = call.respond] {
                auto c = d.compare_with_none(id, candidates, frame);
                if (!c.ok()) return respond(HttpResponse::from_error(c.error()));
                if (format == "png") {
                    HttpResponse out;
                    out.content_type = "image/png";
                    out.body = std::move(c->png);
                    return respond(std::move(out));
                }
                const DisplayedDifference& diff = c->difference;
                respond(ok_json({{"id", id},
                                 {"reference", c->reference_id},
                                 {"frame", c->frame},
                                 {"psnr_db", std::isfinite(diff.psnr) ? json(diff.psnr) : json()},
                                 {"rel_mse", diff.rel_mse},
                                 {"max_abs", diff.max_abs},
                                 {"scale", c->scale}}));
            });
        }));
}

}  // namespace yafrid
