// Routes: render groups (create, list, invite, join, approve, leave, remove members).
#include "grid/field_reader.h"
#include "server/http/codecs.h"
#include "server/http/routes.h"

namespace yafrid {

namespace {

// {"user": NAME} of an invitation, approval or removal.
Result<std::string> user_of(const HttpRequest& req) {
    auto j = body_json(req);
    if (!j.ok()) return j.error();
    FieldReader r(*j, "member");
    YAFRID_TRY(r.object());
    std::string user;
    YAFRID_TRY(r.string("user", &user, 64, true));
    return user;
}

void done(Call& call, const Status& st) {
    if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
    call.respond(ok_json({{"ok", true}}));
}

}  // namespace

void add_group_routes(RouteTable& table, Groups& groups) {
    const std::string base = "/api/v1/groups";
    table.add("POST", base, Access::kClient, [&groups](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        FieldReader r(*j, "group");
        std::string name;
        Status st = r.object();
        if (st.ok()) st = r.string("name", &name, 64, true);
        if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
        reply(call, groups.create(call.me(), name), 201);
    });
    table.add("GET", base, Access::kUser, [&groups](Call& call) {
        auto views = groups.of(call.me());
        if (!views.ok()) return call.respond(HttpResponse::from_error(views.error()));
        json list = json::array();
        for (const Groups::View& v : *views) {
            json g = to_json(v.group);
            g["members"] = json::array();
            for (const GroupMember& m : v.members) g["members"].push_back(to_json(m));
            list.push_back(g);
        }
        call.respond(ok_json({{"groups", list}}));
    });
    table.add("POST", base + "/{id}/invite", Access::kClient, [&groups](Call& call) {
        auto user = user_of(call.request);
        if (!user.ok()) return call.respond(HttpResponse::from_error(user.error()));
        done(call, groups.invite(call.me(), call.request.params["id"], *user));
    });
    table.add("POST", base + "/{id}/approve", Access::kClient, [&groups](Call& call) {
        auto user = user_of(call.request);
        if (!user.ok()) return call.respond(HttpResponse::from_error(user.error()));
        done(call, groups.approve(call.me(), call.request.params["id"], *user));
    });
    table.add("POST", base + "/{id}/join", Access::kUser, [&groups](Call& call) {
        auto state = groups.join(call.me(), call.request.params["id"]);
        if (!state.ok()) return call.respond(HttpResponse::from_error(state.error()));
        call.respond(ok_json({{"state", member_state_name(*state)}}));
    });
    table.add("POST", base + "/{id}/leave", Access::kUser, [&groups](Call& call) {
        done(call, groups.leave(call.me(), call.request.params["id"]));
    });
    table.add("POST", base + "/{id}/remove", Access::kClient, [&groups](Call& call) {
        auto user = user_of(call.request);
        if (!user.ok()) return call.respond(HttpResponse::from_error(user.error()));
        done(call, groups.remove(call.me(), call.request.params["id"], *user));
    });
}

}  // namespace yafrid
