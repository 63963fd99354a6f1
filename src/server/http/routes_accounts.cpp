// Routes: signing in and out, the caller's own account and API tokens, and the administrators'
// user management.
#include "grid/field_reader.h"
#include "server/http/codecs.h"
#include "server/http/routes.h"

namespace yafrid {

constexpr int64_t kDayMs = int64_t(24) * 3600 * 1000;

void add_account_routes(RouteTable& table, Accounts& accounts) {
    table.add("POST", "/api/v1/login", Access::kPublic, [&accounts](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto login = login_request_from_json(*j);
        if (!login.ok()) return call.respond(HttpResponse::from_error(login.error()));
        auto t = accounts.login(login->name, login->password, login->session, login->label,
                                call.request.address);
        if (!t.ok()) return call.respond(HttpResponse::from_error(t.error()));
        auto u = accounts.user(t->record.user_id);
        if (!u.ok()) return call.respond(HttpResponse::from_error(u.error()));
        json out = {{"user", to_json(*u)},
                    {"token_id", t->record.id},
                    {"expires_ms", t->record.expires_ms}};
        if (!login->session) {
            out["token"] = t->token;
            return call.respond(ok_json(out));
        }
        // The web interface's session: a cookie scripts cannot read, sent only by our own pages,
        // and a CSRF token the page keeps and sends with every change.
        out["csrf_token"] = t->csrf_token;
        HttpResponse r = ok_json(out);
        r.headers.emplace_back(
            "Set-Cookie",
            fmt::format("{}={}; Path=/; HttpOnly; SameSite=Strict; Max-Age={}", kSessionCookie,
                        t->token, accounts.settings().session_ttl_ms / 1000));
        call.respond(std::move(r));
    });
    table.add("POST", "/api/v1/logout", Access::kUser, [&accounts](Call& call) {
        Status st = accounts.revoke(call.me().user_id, call.me().token_id);
        if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
        HttpResponse r = ok_json({{"signed_out", true}});
        if (call.me().session)
            r.headers.emplace_back(
                "Set-Cookie",
                fmt::format("{}=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0", kSessionCookie));
        call.respond(std::move(r));
    });
    table.add("GET", "/api/v1/me", Access::kUser,
              [&accounts](Call& call) { reply(call, accounts.user(call.me().user_id)); });
    // A user's own settings: for now whether a provider account's machines also take public
    // projects (false: only its groups').
    table.add("PATCH", "/api/v1/me", Access::kUser, [&accounts](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        FieldReader r(*j, "me");
        Accounts::Change change;
        Status st = r.object();
        if (st.ok()) st = r.boolean("public_work", &change.public_work, true);
        if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
        reply(call, accounts.change(call.me().user_id, change));
    });
    // A user's own new password: the current one, then the new. Other sessions and tokens end.
    table.add("POST", "/api/v1/me/password", Access::kUser, [&accounts](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        FieldReader r(*j, "body");
        std::string current, password;
        Status st = r.object();
        if (st.ok()) st = r.string("current_password", &current, 1024, true);
        if (st.ok()) st = r.string("password", &password, 1024, true);
        if (st.ok())
            st = accounts.change_password(call.me(), current, password, call.request.address);
        if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
        call.respond(ok_json({{"changed", true}}));
    });
    table.add("GET", "/api/v1/tokens", Access::kUser, [&accounts](Call& call) {
        auto ts = accounts.tokens(call.me().user_id);
        if (!ts.ok()) return call.respond(HttpResponse::from_error(ts.error()));
        json list = json::array();
        for (const TokenRecord& t : *ts) {
            json x = to_json(t);
            x["current"] = t.id == call.me().token_id;
            list.push_back(x);
        }
        call.respond(ok_json({{"tokens", list}}));
    });
    table.add("POST", "/api/v1/tokens", Access::kUser, [&accounts](Call& call) {
        auto j = body_json(call.request, true);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto req = token_request_from_json(*j);
        if (!req.ok()) return call.respond(HttpResponse::from_error(req.error()));
        auto t = accounts.issue_token(call.me().user_id, req->label, req->days * kDayMs);
        if (!t.ok()) return call.respond(HttpResponse::from_error(t.error()));
        json out = to_json(t->record);
        out["token"] = t->token;
        call.respond(ok_json(out, 201));
    });
    table.add("DELETE", "/api/v1/tokens/{id}", Access::kUser, [&accounts](Call& call) {
        const std::string& id = call.request.params["id"];
        Status st = accounts.revoke(call.me().user_id, id);
        if (!st.ok()) return call.respond(HttpResponse::from_error(st.error()));
        call.respond(ok_json({{"id", id}, {"revoked", true}}));
    });

    // Administrators
    table.add("GET", "/api/v1/users", Access::kAdministrator, [&accounts](Call& call) {
        auto us = accounts.users();
        if (!us.ok()) return call.respond(HttpResponse::from_error(us.error()));
        json list = json::array();
        for (const UserRecord& u : *us) list.push_back(to_json(u));
        call.respond(ok_json({{"users", list}}));
    });
    table.add("POST", "/api/v1/users", Access::kAdministrator, [&accounts](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto u = new_user_from_json(*j);
        if (!u.ok()) return call.respond(HttpResponse::from_error(u.error()));
        reply(call, accounts.create_user(u->name, u->role, u->password), 201);
    });
    table.add("PATCH", "/api/v1/users/{id}", Access::kAdministrator, [&accounts](Call& call) {
        auto j = body_json(call.request);
        if (!j.ok()) return call.respond(HttpResponse::from_error(j.error()));
        auto change = user_change_from_json(*j);
        if (!change.ok()) return call.respond(HttpResponse::from_error(change.error()));
        const std::string& id = call.request.params["id"];
        // An administrator cannot lock itself out (someone must be left to manage the server).
        if (id == call.me().user_id && ((change->disabled && *change->disabled) ||
                                        (change->role && *change->role != Role::kAdministrator)))
            return call.respond(HttpResponse::error(
                409, "conflict", "an administrator cannot disable itself or drop its own role"));
        reply(call, accounts.change(id, *change));
    });
}

}  // namespace yafrid
