// The authorization matrix: every route of the server's route table, called by each kind of
// caller (anonymous, two clients, a provider account, its registered machine, another machine,
// an administrator), must get the status its access rule and ownership say. A route without a
// sample request here fails the test, so a new route cannot come without its rule being tested.
// Each route runs on a fresh server, so that revoking, leaving or deleting in one does not change
// another.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <functional>
#include <map>
#include <set>

#include "grid/http_client.h"
#include "grid/wire.h"
#include "server/grid_server.h"
#include "util/hash.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

const char* kTriangleObj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

enum Caller { kAnonymous, kClientA, kClientB, kProviderUser, kMachine, kOtherMachine, kAdmin };
const char* caller_name(Caller c) {
    const char* names[] = {"anonymous",   "client A (owner)", "client B",     "provider user",
                           "its machine", "another machine",  "administrator"};
    return names[c];
}

// One server with a user of each role, client A's project, and the provider user's machine
// holding the lease of that project's only unit.
struct World {
    fs::path dir;
    std::unique_ptr<GridServer> server;
    std::string url;
    std::map<Caller, std::string> token;
    std::string machine, other_machine;  // ids
    std::string project, scene_hash, user_b_id, group;
    int64_t unit = 0;
    std::string lease;

    World() {
        dir = fs::temp_directory_path() / ("yafrid-authz-test-" + random_token(6));
        ServerOptions o;
        o.data_dir = dir;
        o.port = 0;
        o.distributor.poll_seconds = 0;
        auto s = GridServer::create(o);
        EXPECT_TRUE(s.ok()) << s.error().message;
        server = std::move(s.value());
        auto port = server->start();
        EXPECT_TRUE(port.ok());
        url = fmt::format("http://127.0.0.1:{}", *port);
        Accounts& a = server->accounts();
        auto user = [&](const char* name, Role role, Caller c) {
            auto u = a.create_user(name, role, "");
            EXPECT_TRUE(u.ok()) << u.error().message;
            token[c] = a.issue_token(u->id, "test")->token;
            return u->id;
        };
        user("alice", Role::kClient, kClientA);
        user_b_id = user("bob", Role::kClient, kClientB);
        user("pat", Role::kProvider, kProviderUser);
        user("root", Role::kAdministrator, kAdmin);

        scene_hash = sha256_hex(kTriangleObj);
        EXPECT_EQ(call(kClientA, "PUT", "/api/v1/blobs/" + scene_hash, kTriangleObj).status, 201);
        auto p = call(kClientA, "POST", "/api/v1/projects", project_body());
        EXPECT_EQ(p.status, 201) << p.body;
        project = json::parse(p.body)["id"];
        for (auto [who, id] : {std::pair{kMachine, &machine}, {kOtherMachine, &other_machine}}) {
            auto r = call(kProviderUser, "POST", "/api/v1/providers", R"({"name": "m"})");
            EXPECT_EQ(r.status, 201) << r.body;
            json j = json::parse(r.body);
            *id = j["id"];
            token[who] = j["token"];
        }
        // Client A's render group, which bob has asked to join.
        auto g = call(kClientA, "POST", "/api/v1/groups", R"({"name": "studio"})");
        EXPECT_EQ(g.status, 201) << g.body;
        group = json::parse(g.body)["id"];
        EXPECT_EQ(call(kClientB, "POST", "/api/v1/groups/" + group + "/join").status, 200);
        auto w = call(kMachine, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", machine));
        EXPECT_EQ(w.status, 200) << w.body;
        json work = json::parse(w.body);
        unit = work["unit_id"];
        lease = work["lease"];
    }
    ~World() {
        server->stop();
        std::error_code ec;
        fs::remove_all(dir, ec);
    }
    std::string project_body() const {
        return json{{"name", "tri"},
                    {"scene", {{"entry", "tri.obj"}, {"files", {{"tri.obj", scene_hash}}}}},
                    {"settings", {{"width", 8}, {"height", 8}, {"workunit", 0}}}}
            .dump();
    }
    // Machines name themselves with X-Provider-Id; users send only their token.
    ClientResponse call(Caller who, const std::string& method, const std::string& path,
                        const std::string& body = "{}") {
        HttpClient c(url, 10);
        std::map<std::string, std::string> headers;
        if (who != kAnonymous) c.set_bearer_token(token[who]);
        if (who == kMachine) headers["X-Provider-Id"] = machine;
        if (who == kOtherMachine) headers["X-Provider-Id"] = other_machine;
        std::string type =
            method == "PUT" ? "application/octet-stream" : std::string("application/json");
        auto r = c.request(method, path, body, type, headers);
        EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
        return r.ok() ? *r : ClientResponse{};
    }
};

// For each route, the rule it must have (this table is the specification: a route whose rule
// changes fails here until the table says so), and a request: its path with the world's ids, and
// a body.
struct Sample {
    Access access = Access::kPublic;
    std::function<std::string(const World&)> path;
    std::function<std::string(const World&)> body;  // empty: "{}"
    bool owned = false;                             // a client's project: another client gets 404
    std::function<void(World&)> prepare;            // runs before the call
    bool group_owner = false;                       // client A's group: another client gets 403
};

Sample sample(Access access, std::function<std::string(const World&)> path,
              std::function<std::string(const World&)> body = {}, bool owned = false,
              std::function<void(World&)> prepare = {}) {
    return Sample{access, std::move(path), std::move(body), owned, std::move(prepare), false};
}

std::map<std::string, Sample> samples() {
    auto fixed = [](std::string p) { return [p](const World&) { return p; }; };
    auto project = [](std::string suffix) {
        return [suffix](const World& w) { return "/api/v1/projects/" + w.project + suffix; };
    };
    auto machine = [](std::string suffix) {
        return [suffix](const World& w) { return "/api/v1/providers/" + w.machine + suffix; };
    };
    std::map<std::string, Sample> m;
    m["GET /api/v1/health"] = sample(Access::kPublic, fixed("/api/v1/health"));
    m["GET /metrics"] = sample(Access::kAdministrator, fixed("/metrics"));
    m["GET /"] = sample(Access::kPublic, fixed("/"));
    m["GET /app/{file}"] = sample(Access::kPublic, fixed("/app/app.js"));
    // Event streams end after ?seconds=1 so that the matrix gets whole answers.
    m["GET /api/v1/events"] = sample(Access::kUser, fixed("/api/v1/events?seconds=1"));
    m["GET /api/v1/projects/{id}/events"] =
        sample(Access::kClient, project("/events?seconds=1"), {}, true);
    m["GET /api/v1/projects/{id}/units/{unit}/image"] = sample(
        Access::kClient,
        [](const World& w) {
            return fmt::format("/api/v1/projects/{}/units/{}/image", w.project, w.unit);
        },
        {}, true);
    m["POST /api/v1/me/password"] = sample(
        Access::kUser, fixed("/api/v1/me/password"),
        [](const World&) { return R"({"current_password": "x", "password": "long enough"})"; });
    m["GET /api/v1/system"] = sample(Access::kUser, fixed("/api/v1/system"));
    m["GET /api/v1/system/history"] = sample(Access::kUser, fixed("/api/v1/system/history"));
    m["GET /api/v1/blackboard"] = sample(Access::kUser, fixed("/api/v1/blackboard"));
    m["POST /api/v1/login"] = sample(
        Access::kPublic, fixed("/api/v1/login"),
        [](const World&) { return R"({"name": "lee", "password": "correct horse"})"; }, false,
        [](World& w) {
            EXPECT_TRUE(
                w.server->accounts().create_user("lee", Role::kClient, "correct horse").ok());
        });
    m["POST /api/v1/logout"] = sample(Access::kUser, fixed("/api/v1/logout"));
    m["GET /api/v1/me"] = sample(Access::kUser, fixed("/api/v1/me"));
    m["GET /api/v1/tokens"] = sample(Access::kUser, fixed("/api/v1/tokens"));
    m["POST /api/v1/tokens"] = sample(Access::kUser, fixed("/api/v1/tokens"));
    m["DELETE /api/v1/tokens/{id}"] = sample(Access::kUser, fixed("/api/v1/tokens/tok-none"));
    m["PATCH /api/v1/me"] = sample(Access::kUser, fixed("/api/v1/me"),
                                   [](const World&) { return R"({"public_work": true})"; });
    auto group = [](std::string suffix) {
        return [suffix](const World& w) { return "/api/v1/groups/" + w.group + suffix; };
    };
    auto bob = [](const World&) { return R"({"user": "bob"})"; };
    m["POST /api/v1/groups"] = sample(Access::kClient, fixed("/api/v1/groups"),
                                      [](const World&) { return R"({"name": "other"})"; });
    m["GET /api/v1/groups"] = sample(Access::kUser, fixed("/api/v1/groups"));
    for (const char* action : {"/invite", "/approve", "/remove"}) {
        Sample g = sample(Access::kClient, group(action), bob);
        g.group_owner = true;
        m[std::string("POST /api/v1/groups/{id}") + action] = g;
    }
    m["POST /api/v1/groups/{id}/join"] = sample(Access::kUser, group("/join"));
    m["POST /api/v1/groups/{id}/leave"] = sample(Access::kUser, group("/leave"));
    m["GET /api/v1/users"] = sample(Access::kAdministrator, fixed("/api/v1/users"));
    m["POST /api/v1/users"] =
        sample(Access::kAdministrator, fixed("/api/v1/users"),
               [](const World&) { return R"({"name": "carol", "role": "client"})"; });
    m["PATCH /api/v1/users/{id}"] = sample(
        Access::kAdministrator, [](const World& w) { return "/api/v1/users/" + w.user_b_id; },
        [](const World&) { return R"({"role": "client"})"; });
    m["PUT /api/v1/blobs/{hash}"] = sample(
        Access::kClient, [](const World&) { return "/api/v1/blobs/" + sha256_hex("more bytes"); },
        [](const World&) { return "more bytes"; });
    m["GET /api/v1/blobs/{hash}"] = sample(
        Access::kProviderInHeader, [](const World& w) { return "/api/v1/blobs/" + w.scene_hash; });
    m["POST /api/v1/blobs/missing"] = sample(Access::kClient, fixed("/api/v1/blobs/missing"),
                                             [](const World&) { return R"({"hashes": []})"; });
    m["POST /api/v1/projects"] = sample(Access::kClient, fixed("/api/v1/projects"),
                                        [](const World& w) { return w.project_body(); });
    m["GET /api/v1/projects"] = sample(Access::kClient, fixed("/api/v1/projects"));
    m["GET /api/v1/projects/{id}"] = sample(Access::kClient, project(""), {}, true);
    m["DELETE /api/v1/projects/{id}"] = sample(Access::kClient, project(""), {}, true);
    m["GET /api/v1/projects/{id}/scene"] = sample(Access::kClient, project("/scene"), {}, true);
    m["GET /api/v1/projects/{id}/units"] = sample(Access::kClient, project("/units"), {}, true);
    m["GET /api/v1/projects/{id}/analysis"] =
        sample(Access::kClient, project("/analysis"), {}, true);
    m["POST /api/v1/projects/{id}/cancel"] = sample(Access::kClient, project("/cancel"), {}, true);
    m["GET /api/v1/projects/{id}/result"] = sample(Access::kClient, project("/result"), {}, true);
    m["GET /api/v1/projects/{id}/difference"] =
        sample(Access::kClient, project("/difference"), {}, true);
    m["POST /api/v1/providers"] = sample(Access::kProviderUser, fixed("/api/v1/providers"));
    m["GET /api/v1/providers"] = sample(Access::kProviderUser, fixed("/api/v1/providers"));
    m["POST /api/v1/providers/{id}/heartbeat"] =
        sample(Access::kProviderInPath, machine("/heartbeat"));
    m["POST /api/v1/providers/{id}/work"] =
        sample(Access::kProviderInPath, machine("/work?wait=0"));
    m["POST /api/v1/providers/{id}/cfp"] = sample(Access::kProviderInPath, machine("/cfp?wait=0"));
    m["POST /api/v1/providers/{id}/bids"] = sample(Access::kProviderInPath, machine("/bids"),
                                                   [](const World&) { return R"({"round": 1})"; });
    m["POST /api/v1/providers/{id}/leave"] = sample(Access::kProviderInPath, machine("/leave"));
    m["POST /api/v1/providers/{id}/unblock"] = sample(Access::kAdministrator, machine("/unblock"));
    m["GET /api/v1/providers/{id}/history"] = sample(Access::kProviderUser, machine("/history"));
    m["PUT /api/v1/units/{id}/result"] = sample(
        Access::kProviderInHeader,
        [](const World& w) { return fmt::format("/api/v1/units/{}/result", w.unit); },
        [](const World&) { return "not a tile"; });
    m["POST /api/v1/providers/{id}/results"] =
        sample(Access::kProviderInPath, machine("/results"),
               [](const World&) { return "not a batch of results"; });
    m["POST /api/v1/units/{id}/fail"] = sample(
        Access::kProviderInHeader,
        [](const World& w) { return fmt::format("/api/v1/units/{}/fail", w.unit); },
        [](const World& w) {
            return json{{"lease", w.lease}, {"error", "e"}}.dump();
        });
    return m;
}

// What the rule gives each caller: 0 means "let through" (any status but 401 and 403, and for an
// owned project not the "no project" that another client gets).
int expected(Access a, bool owned, Caller c) {
    bool machine = c == kMachine || c == kOtherMachine;
    switch (a) {
        case Access::kPublic:
            return 0;
        case Access::kUser:
            return c == kAnonymous || machine ? 401 : 0;
        case Access::kClient:
            if (c == kAnonymous || machine) return 401;
            if (c == kProviderUser) return 403;
            return owned && c == kClientB ? 404 : 0;
        case Access::kProviderUser:
            if (c == kAnonymous || machine) return 401;
            return c == kClientA || c == kClientB ? 403 : 0;
        case Access::kAdministrator:
            if (c == kAnonymous || machine) return 401;
            return c == kAdmin ? 0 : 403;
        case Access::kProviderInPath:
            if (c == kAnonymous) return 401;
            return c == kMachine ? 0 : 403;  // a user's token is not the machine's
        case Access::kProviderInHeader:
            if (c == kAnonymous) return 401;
            // Users send no X-Provider-Id: refused before any token is looked at.
            if (!machine) return 400;
            return 0;
    }
    return -1;
}

TEST(AuthorizationTest, EveryRouteAnswersEachCallerAsItsRuleSays) {
    std::map<std::string, Sample> table = samples();
    std::set<std::string> seen;
    World probe;
    const auto routes = probe.server->route_table().routes();
    for (const Route& route : routes) {
        std::string op = route.method + " " + route.path;
        seen.insert(op);
        auto it = table.find(op);
        ASSERT_NE(it, table.end()) << op << ": a route without a case in the authorization matrix";
        const Sample& sample = it->second;
        EXPECT_EQ(int(route.access), int(sample.access))
            << op << ": the route's rule (" << access_name(route.access)
            << ") is not the one the matrix expects";
        for (Caller c :
             {kAnonymous, kClientA, kClientB, kProviderUser, kMachine, kOtherMachine, kAdmin}) {
            World w;
            if (sample.prepare) sample.prepare(w);
            auto r = w.call(c, route.method, sample.path(w), sample.body ? sample.body(w) : "{}");
            int want = expected(sample.access, sample.owned, c);
            if (sample.group_owner && c == kClientB) want = 403;
            std::string what = fmt::format("{} by {} ({}): HTTP {} {}", op, caller_name(c),
                                           access_name(route.access), r.status, r.body);
            if (want == 0) {
                EXPECT_NE(r.status, 401) << what;
                EXPECT_NE(r.status, 403) << what;
                // Not the answer another client gets (a project's own 404s, such as "no
                // analysis", are fine).
                if (sample.owned) {
                    EXPECT_EQ(r.body.find("no project '" + w.project + "'"), std::string::npos)
                        << what;
                }
                EXPECT_NE(r.status, 0) << what;
            } else {
                EXPECT_EQ(r.status, want) << what;
                if (want == 404) {
                    EXPECT_NE(r.body.find("no project '" + w.project + "'"), std::string::npos)
                        << what;
                }
            }
        }
    }
    for (const auto& [op, s] : table)
        EXPECT_TRUE(seen.count(op)) << op << ": a case for a route the server does not have";
}

// Ownership beyond the route's role: what each caller sees in lists and may download.
TEST(AuthorizationTest, ListsShowOnlyWhatTheCallerOwnsAndBlobsOnlyTheLeaseHoldersScene) {
    World w;
    auto b = w.call(kClientB, "POST", "/api/v1/projects", w.project_body());
    ASSERT_EQ(b.status, 201);
    auto count = [&](Caller c, const std::string& path, const char* key) {
        auto r = w.call(c, "GET", path);
        EXPECT_EQ(r.status, 200) << r.body;
        return json::parse(r.body)[key].size();
    };
    EXPECT_EQ(count(kClientA, "/api/v1/projects", "projects"), 1u);
    EXPECT_EQ(count(kClientB, "/api/v1/projects", "projects"), 1u);
    EXPECT_EQ(count(kAdmin, "/api/v1/projects", "projects"), 2u);
    EXPECT_EQ(count(kProviderUser, "/api/v1/providers", "providers"), 2u);
    EXPECT_EQ(count(kAdmin, "/api/v1/providers", "providers"), 2u);
    // A second provider account sees none of pat's machines.
    auto other = w.server->accounts().create_user("quinn", Role::kProvider, "");
    w.token[kProviderUser] = w.server->accounts().issue_token(other->id, "t")->token;
    EXPECT_EQ(count(kProviderUser, "/api/v1/providers", "providers"), 0u);

    // The scene: to the machine that holds the unit, not to another machine; and not after the
    // lease is handed back.
    EXPECT_EQ(w.call(kMachine, "GET", "/api/v1/blobs/" + w.scene_hash).body, kTriangleObj);
    EXPECT_EQ(w.call(kOtherMachine, "GET", "/api/v1/blobs/" + w.scene_hash).status, 404);
    ASSERT_EQ(w.call(kMachine, "POST", "/api/v1/providers/" + w.machine + "/leave").status, 200);
    EXPECT_EQ(w.call(kMachine, "GET", "/api/v1/blobs/" + w.scene_hash).status, 404);
}

// The web interface's way in: a session cookie (HttpOnly, SameSite=Strict) that reads but does
// not change anything without the session's CSRF token; signing out ends it.
TEST(AuthorizationTest, ASessionCookieNeedsItsCsrfTokenToChangeAnything) {
    World w;
    ASSERT_TRUE(w.server->accounts().create_user("lee", Role::kClient, "correct horse").ok());
    HttpClient c(w.url, 10);
    auto bad = c.post_json("/api/v1/login", R"({"name": "lee", "password": "wrong horse"})");
    ASSERT_TRUE(bad.ok());
    EXPECT_EQ(bad->status, 401);
    EXPECT_EQ(bad->headers.count("set-cookie"), 0u);
    auto r = c.post_json("/api/v1/login",
                         R"({"name": "lee", "password": "correct horse", "session": true})");
    ASSERT_TRUE(r.ok());
    ASSERT_EQ(r->status, 200) << r->body;
    json j = json::parse(r->body);
    EXPECT_FALSE(j.contains("token"));  // the secret is only in the cookie
    std::string csrf = j["csrf_token"];
    std::string cookie = r->headers["set-cookie"];
    EXPECT_NE(cookie.find("HttpOnly"), std::string::npos) << cookie;
    EXPECT_NE(cookie.find("SameSite=Strict"), std::string::npos) << cookie;
    std::string session = cookie.substr(0, cookie.find(';'));  // yafrid_session=...

    auto me = c.request("GET", "/api/v1/me", "", "", {{"Cookie", session}});
    ASSERT_EQ(me->status, 200) << me->body;
    EXPECT_EQ(json::parse(me->body)["name"], "lee");
    auto forged = c.request("POST", "/api/v1/projects", w.project_body(), "application/json",
                            {{"Cookie", session}});
    EXPECT_EQ(forged->status, 403) << forged->body;
    EXPECT_NE(forged->body.find("X-CSRF-Token"), std::string::npos);
    auto wrong = c.request("POST", "/api/v1/projects", w.project_body(), "application/json",
                           {{"Cookie", session}, {"X-CSRF-Token", csrf + "0"}});
    EXPECT_EQ(wrong->status, 403);
    auto made = c.request("POST", "/api/v1/projects", w.project_body(), "application/json",
                          {{"Cookie", session}, {"X-CSRF-Token", csrf}});
    EXPECT_EQ(made->status, 201) << made->body;

    auto out = c.request("POST", "/api/v1/logout", "{}", "application/json",
                         {{"Cookie", session}, {"X-CSRF-Token", csrf}});
    ASSERT_EQ(out->status, 200);
    EXPECT_NE(out->headers["set-cookie"].find("Max-Age=0"), std::string::npos);
    EXPECT_EQ(c.request("GET", "/api/v1/me", "", "", {{"Cookie", session}})->status, 401);
}

// An administrator manages users over the API; a new user's token works at once and stops
// working when the user is disabled.
TEST(AuthorizationTest, AdministratorsCreateAndDisableUsers) {
    World w;
    auto made = w.call(kAdmin, "POST", "/api/v1/users",
                       R"({"name": "carol", "role": "client", "password": "correct horse"})");
    ASSERT_EQ(made.status, 201) << made.body;
    std::string id = json::parse(made.body)["id"];
    EXPECT_FALSE(json::parse(made.body).contains("password_hash"));
    EXPECT_EQ(
        w.call(kAdmin, "POST", "/api/v1/users", R"({"name": "carol", "role": "client"})").status,
        409);
    auto bad_role = w.call(kAdmin, "POST", "/api/v1/users", R"({"name": "d", "role": "root"})");
    EXPECT_EQ(bad_role.status, 400);
    EXPECT_NE(bad_role.body.find("user.role"), std::string::npos);

    HttpClient c(w.url, 10);
    auto login = c.post_json("/api/v1/login", R"({"name": "carol", "password": "correct horse"})");
    ASSERT_EQ(login->status, 200);
    c.set_bearer_token(json::parse(login->body)["token"]);
    EXPECT_EQ(c.get("/api/v1/me")->status, 200);
    auto off = w.call(kAdmin, "PATCH", "/api/v1/users/" + id, R"({"disabled": true})");
    ASSERT_EQ(off.status, 200) << off.body;
    EXPECT_EQ(c.get("/api/v1/me")->status, 401);
    // An administrator cannot lock itself out.
    auto me = json::parse(w.call(kAdmin, "GET", "/api/v1/me").body);
    auto self = w.call(kAdmin, "PATCH", "/api/v1/users/" + me["id"].get<std::string>(),
                       R"({"role": "client"})");
    EXPECT_EQ(self.status, 409);
}

// Render groups: a group's project goes only to the machines of its provider members, and its
// client members see it (read-only) once they are in; a provider account can decline public work.
TEST(AuthorizationTest, AGroupsProjectIsRenderedOnlyByItsMembersMachines) {
    World w;
    Accounts& a = w.server->accounts();
    auto quinn = a.create_user("quinn", Role::kProvider, "");
    std::string quinn_token = a.issue_token(quinn->id, "t")->token;
    HttpClient q(w.url, 10);
    q.set_bearer_token(quinn_token);
    auto reg = q.post_json("/api/v1/providers", R"({"name": "outsider"})");
    ASSERT_EQ(reg->status, 201);
    std::string outsider = json::parse(reg->body)["id"];
    std::string outsider_token = json::parse(reg->body)["token"];
    auto outsider_work = [&] {
        HttpClient c(w.url, 10);
        c.set_bearer_token(outsider_token);
        return c
            .request("POST", "/api/v1/providers/" + outsider + "/work?wait=0", "{}",
                     "application/json", {{"X-Provider-Id", outsider}})
            ->status;
    };

    // A group project by client A; pat (the provider account) is invited and accepts.
    json body = json::parse(w.project_body());
    body["group"] = w.group;
    auto made = w.call(kClientA, "POST", "/api/v1/projects", body.dump());
    ASSERT_EQ(made.status, 201) << made.body;
    std::string project = json::parse(made.body)["id"];
    EXPECT_EQ(outsider_work(), 204);  // not for a machine outside the group
    ASSERT_EQ(
        w.call(kClientA, "POST", "/api/v1/groups/" + w.group + "/invite", R"({"user": "pat"})")
            .status,
        200);
    EXPECT_EQ(w.call(kProviderUser, "POST", "/api/v1/groups/" + w.group + "/join").body,
              R"({"state":"active"})");
    EXPECT_EQ(outsider_work(), 204);
    auto inside =
        w.call(kOtherMachine, "POST", "/api/v1/providers/" + w.other_machine + "/work?wait=0");
    ASSERT_EQ(inside.status, 200) << inside.body;
    EXPECT_EQ(json::parse(inside.body)["project_id"], project);
    // The outsider can download none of its files; the member's machine can.
    HttpClient c(w.url, 10);
    c.set_bearer_token(outsider_token);
    EXPECT_EQ(
        c.request("GET", "/api/v1/blobs/" + w.scene_hash, "", "", {{"X-Provider-Id", outsider}})
            ->status,
        404);
    EXPECT_EQ(w.call(kOtherMachine, "GET", "/api/v1/blobs/" + w.scene_hash).status, 200);

    // Client B asked to join: it sees the project once approved, and may not cancel it.
    EXPECT_EQ(w.call(kClientB, "GET", "/api/v1/projects/" + project).status, 404);
    ASSERT_EQ(
        w.call(kClientA, "POST", "/api/v1/groups/" + w.group + "/approve", R"({"user": "bob"})")
            .status,
        200);
    EXPECT_EQ(w.call(kClientB, "GET", "/api/v1/projects/" + project).status, 200);
    EXPECT_EQ(json::parse(w.call(kClientB, "GET", "/api/v1/projects").body)["projects"].size(), 1u);
    EXPECT_EQ(w.call(kClientB, "POST", "/api/v1/projects/" + project + "/cancel").status, 404);
    // An outsider may not submit to the group.
    auto foreign = w.call(kClientB, "POST", "/api/v1/projects", body.dump());
    EXPECT_EQ(foreign.status, 201);  // bob is a member now
    ASSERT_EQ(w.call(kClientB, "POST", "/api/v1/groups/" + w.group + "/leave").status, 200);
    foreign = w.call(kClientB, "POST", "/api/v1/projects", body.dump());
    EXPECT_EQ(foreign.status, 403) << foreign.body;
    EXPECT_EQ(w.call(kClientB, "GET", "/api/v1/projects/" + project).status, 404);

    // A provider account that declines public work gets only its groups' units.
    ASSERT_EQ(q.request("PATCH", "/api/v1/me", R"({"public_work": false})")->status, 200);
    auto pub = w.call(kClientA, "POST", "/api/v1/projects", w.project_body());
    ASSERT_EQ(pub.status, 201);
    EXPECT_EQ(outsider_work(), 204);
    ASSERT_EQ(q.request("PATCH", "/api/v1/me", R"({"public_work": true})")->status, 200);
    EXPECT_EQ(outsider_work(), 200);
}

// A machine blocked for a wrong result (set here as a conviction sets it) gets no work and cannot
// authenticate; an administrator unblocks it and it works again, checked on every unit.
TEST(AuthorizationTest, AnAdministratorUnblocksAMachine) {
    World w;
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open((w.dir / "store.db").c_str(), &db), SQLITE_OK);
    const std::string sql =
        "UPDATE providers SET blocked = 1, agreed = 5, disagreed = 1 WHERE id = '" +
        w.other_machine + "'";
    ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(db);
    auto work = [&] {
        return w.call(kOtherMachine, "POST",
                      "/api/v1/providers/" + w.other_machine + "/work?wait=0");
    };
    auto refused = work();
    EXPECT_EQ(refused.status, 403);
    EXPECT_NE(refused.body.find("is blocklisted"), std::string::npos) << refused.body;

    const std::string unblock = "/api/v1/providers/" + w.other_machine + "/unblock";
    EXPECT_EQ(w.call(kProviderUser, "POST", unblock).status, 403);  // not its owner's to clear
    auto cleared = w.call(kAdmin, "POST", unblock);
    EXPECT_EQ(cleared.status, 200) << cleared.body;
    EXPECT_EQ(w.call(kAdmin, "POST", unblock).status, 409);  // not blocked any more
    EXPECT_EQ(w.call(kAdmin, "POST", "/api/v1/providers/nobody/unblock").status, 404);
    EXPECT_NE(work().status, 403);
    auto list = json::parse(w.call(kAdmin, "GET", "/api/v1/providers").body)["providers"];
    bool found = false;
    for (const json& p : list) {
        if (p["id"] != w.other_machine) continue;
        found = true;
        EXPECT_EQ(p["blocked"], false);
        EXPECT_EQ(p["trust"]["agreed"], 0);
        EXPECT_EQ(p["trust"]["disagreed"], 1);
    }
    EXPECT_TRUE(found);
}

// The accounts' and groups' routes take only what they document: malformed, huge or mistyped
// fields get 400 naming the field, and nothing changes.
TEST(AuthorizationTest, HostileBodiesOnAccountAndGroupRoutesAreRefusedNamingTheField) {
    World w;
    auto expect_400 = [&](Caller c, const char* method, const std::string& path,
                          const std::string& body, const std::string& field) {
        auto r = w.call(c, method, path, body);
        EXPECT_EQ(r.status, 400) << path << " " << body << ": " << r.body;
        EXPECT_NE(r.body.find(field), std::string::npos) << path << " " << body << ": " << r.body;
    };
    expect_400(kAnonymous, "POST", "/api/v1/login", R"({"name": "alice"})", "login.password");
    expect_400(kAnonymous, "POST", "/api/v1/login", R"({"name": 5, "password": "x"})",
               "login.name");
    expect_400(kAnonymous, "POST", "/api/v1/login",
               json{{"name", std::string(100, 'a')}, {"password", "x"}}.dump(), "login.name");
    expect_400(kAnonymous, "POST", "/api/v1/login",
               R"({"name": "a", "password": "x", "session": "yes"})", "login.session");
    expect_400(kAnonymous, "POST", "/api/v1/login", "[[[[", "malformed JSON");
    expect_400(kClientA, "POST", "/api/v1/tokens", R"({"days": 0})", "token.days");
    expect_400(kClientA, "POST", "/api/v1/tokens", R"({"days": 1e400})", "1e400");
    expect_400(kClientA, "POST", "/api/v1/tokens", R"({"label": 7})", "token.label");
    expect_400(kClientA, "PATCH", "/api/v1/me", R"({"public_work": "no"})", "me.public_work");
    expect_400(kAdmin, "POST", "/api/v1/users", R"({"name": "x y", "role": "client"})",
               "name 'x y'");
    expect_400(kAdmin, "PATCH", "/api/v1/users/" + w.user_b_id, R"({"disabled": 1})",
               "user.disabled");
    expect_400(kClientA, "POST", "/api/v1/groups", R"({"name": "../etc"})", "group.name");
    expect_400(kClientA, "POST", "/api/v1/groups", R"({})", "group.name");
    expect_400(kClientA, "POST", "/api/v1/groups/" + w.group + "/invite", R"({"user": []})",
               "member.user");
    EXPECT_EQ(
        w.call(kClientA, "POST", "/api/v1/groups/" + w.group + "/invite", R"({"user": "nobody"})")
            .status,
        404);
    auto groups = json::parse(w.call(kClientA, "GET", "/api/v1/groups").body)["groups"];
    ASSERT_EQ(groups.size(), 1u);
    EXPECT_EQ(groups[0]["members"].size(), 1u);  // bob's request, nothing else
    EXPECT_EQ(json::parse(w.call(kAdmin, "GET", "/api/v1/users").body)["users"].size(), 4u);
}

}  // namespace
}  // namespace yafrid
