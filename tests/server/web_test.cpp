// The web interface's side of the server over real loopback sockets: its files (types, ETags,
// what is never served), the live-update event streams (a project's units as they are leased and
// done, a list that shows only the caller's projects, limits) and the password change.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <set>
#include <thread>

#include "../net/raw_socket.h"
#include "grid/http_client.h"
#include "grid/wire.h"
#include "net/web_assets.h"
#include "server/grid_server.h"
#include "test_tiles.h"
#include "util/hash.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

const char* kTriangleObj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

struct TempDir {
    fs::path path;
    TempDir() {
        path = fs::temp_directory_path() / ("yafrid-web-test-" + random_token(6));
        fs::create_directories(path);
    }
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
    void write(const std::string& name, const std::string& text) const {
        fs::create_directories((path / name).parent_path());
        std::ofstream(path / name) << text;
    }
};

// A web folder with a page, a script, and files that must never be served.
void write_web_folder(const TempDir& d) {
    d.write("index.html", "<!doctype html><title>t</title>");
    d.write("app.js", "export const x = 1;");
    d.write("style.css", "body{}");
    d.write(".secret.js", "hidden");
    d.write("notes.exe", "binary");
    d.write("sub/deep.js", "not flat");
}

HttpRequest get_request(const std::string& if_none_match = "") {
    HttpRequest r;
    r.method = "GET";
    if (!if_none_match.empty()) r.headers["if-none-match"] = if_none_match;
    return r;
}

std::string header_of(const HttpResponse& r, const std::string& name) {
    for (const auto& [n, v] : r.headers)
        if (n == name) return v;
    return "";
}

TEST(WebAssetsTest, ServesSafeFilesWithTheirTypesAndAnEtagAndNothingElse) {
    TempDir d;
    write_web_folder(d);
    auto web = WebAssets::load(d.path);
    ASSERT_TRUE(web.ok()) << web.error().message;
    EXPECT_EQ(web->size(), 3u);  // index.html, app.js, style.css
    HttpResponse page = web->serve("index.html", get_request());
    EXPECT_EQ(page.status, 200);
    EXPECT_EQ(page.content_type, "text/html; charset=utf-8");
    EXPECT_EQ(page.body, "<!doctype html><title>t</title>");
    EXPECT_EQ(header_of(page, "Cache-Control"), "no-cache");
    EXPECT_NE(header_of(page, "Content-Security-Policy").find("script-src 'self'"),
              std::string::npos);
    EXPECT_EQ(header_of(page, "X-Content-Type-Options"), "nosniff");
    std::string etag = header_of(page, "ETag");
    ASSERT_FALSE(etag.empty());
    // The browser's copy is current: 304, no body.
    HttpResponse again = web->serve("index.html", get_request(etag));
    EXPECT_EQ(again.status, 304);
    EXPECT_TRUE(again.body.empty());
    EXPECT_EQ(web->serve("index.html", get_request("\"stale\"")).status, 200);
    EXPECT_EQ(web->serve("app.js", get_request()).content_type, "text/javascript; charset=utf-8");
    EXPECT_EQ(web->serve("style.css", get_request()).content_type, "text/css; charset=utf-8");
    for (const char* never : {".secret.js", "notes.exe", "deep.js", "sub", "../store.db", ""}) {
        HttpResponse r = web->serve(never, get_request());
        EXPECT_EQ(r.status, 404) << never;
        EXPECT_EQ(r.content_type, "application/json") << never;
    }
}

TEST(WebAssetsTest, AFolderWithoutAPageIsNamedInTheError) {
    TempDir d;
    d.write("app.js", "x");
    auto web = WebAssets::load(d.path);
    ASSERT_FALSE(web.ok());
    EXPECT_NE(web.error().message.find(d.path.string()), std::string::npos) << web.error().message;
    EXPECT_NE(web.error().message.find("index.html"), std::string::npos) << web.error().message;
    auto none = WebAssets::load(d.path / "nowhere");
    ASSERT_FALSE(none.ok());
    EXPECT_NE(none.error().message.find("nowhere"), std::string::npos);
}

// One event stream, read event by event.
struct EventReader {
    int fd = -1;
    std::string buffer;
    EventReader(int port, const std::string& path, const std::string& token) {
        fd = connect_raw(port, 10000);
        std::string request = "GET " + path + " HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " +
                              token + "\r\nAccept: text/event-stream\r\n\r\n";
        EXPECT_EQ(::send(fd, request.data(), request.size(), MSG_NOSIGNAL),
                  ssize_t(request.size()));
    }
    ~EventReader() { ::close(fd); }
    bool fill() {
        char buf[8192];
        ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
        if (n <= 0) return false;
        buffer.append(buf, size_t(n));
        return true;
    }
    std::string status_line() {
        while (buffer.find("\r\n\r\n") == std::string::npos)
            if (!fill()) return "";
        size_t end = buffer.find("\r\n\r\n");
        std::string head = buffer.substr(0, end);
        buffer.erase(0, end + 4);
        return head.substr(0, head.find("\r\n"));
    }
    // The next event as {name, data}; {"", ""} when the stream ends or times out.
    std::pair<std::string, std::string> next() {
        for (;;) {
            size_t end = buffer.find("\n\n");
            while (end == std::string::npos) {
                if (!fill()) return {"", ""};
                end = buffer.find("\n\n");
            }
            std::string block = buffer.substr(0, end);
            buffer.erase(0, end + 2);
            std::string name, data;
            std::istringstream lines(block);
            for (std::string line; std::getline(lines, line);) {
                if (line.rfind("event: ", 0) == 0) name = line.substr(7);
                if (line.rfind("data: ", 0) == 0) data += line.substr(6);
            }
            if (!name.empty()) return {name, data};  // comments and retry: skipped
        }
    }
    // Events until one named `name` whose data satisfies `want`; false if the stream ends first.
    bool until(const std::string& name, const std::function<bool(const json&)>& want) {
        for (;;) {
            auto [n, data] = next();
            if (n.empty()) return false;
            if (n == name && want(json::parse(data))) return true;
        }
    }
};

class WebTest : public ::testing::Test {
  protected:
    void SetUp() override {
        write_web_folder(web_);
        ServerOptions o;
        o.data_dir = dir_.path / "data";
        o.port = 0;
        o.web = web_.path;
        o.distributor.poll_seconds = 1;
        o.distributor.validate_first = 0;
        o.distributor.validate_fraction = 0;
        o.live.max_streams_per_user = 3;
        o.live.min_interval_ms = 20;
        auto s = GridServer::create(o);
        ASSERT_TRUE(s.ok()) << s.error().message;
        server_ = std::move(s.value());
        auto port = server_->start();
        ASSERT_TRUE(port.ok()) << port.error().message;
        port_ = *port;
        admin_ = user("admin", Role::kAdministrator);
        alice_ = user("alice", Role::kClient);
        bob_ = user("bob", Role::kClient);
    }
    void TearDown() override {
        if (server_) server_->stop();
    }
    std::string user(const std::string& name, Role role, const std::string& password = "") {
        auto u = server_->accounts().create_user(name, role, password);
        EXPECT_TRUE(u.ok()) << u.error().message;
        return server_->accounts().issue_token(u->id, "test")->token;
    }
    std::string url() const { return fmt::format("http://127.0.0.1:{}", port_); }
    ClientResponse call(const std::string& token, const std::string& method,
                        const std::string& path, const std::string& body = "",
                        const std::string& type = "application/json",
                        const std::map<std::string, std::string>& headers = {}) {
        HttpClient c(url(), 10);
        c.set_bearer_token(token);
        auto r = c.request(method, path, body, type, headers);
        EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
        return r.ok() ? *r : ClientResponse{};
    }
    std::string submit(const std::string& token, int width = 8) {
        std::string h = sha256_hex(kTriangleObj);
        EXPECT_EQ(call(token, "PUT", "/api/v1/blobs/" + h, kTriangleObj, "application/octet-stream")
                      .status,
                  201);
        json body = {{"name", "tri"},
                     {"scene", {{"entry", "tri.obj"}, {"files", {{"tri.obj", h}}}}},
                     {"settings", {{"width", width}, {"height", 8}, {"workunit", 0}}}};
        auto r = call(token, "POST", "/api/v1/projects", body.dump());
        EXPECT_EQ(r.status, 201) << r.body;
        return json::parse(r.body)["id"];
    }

    TempDir dir_, web_;
    std::unique_ptr<GridServer> server_;
    int port_ = 0;
    std::string admin_, alice_, bob_;
};

TEST_F(WebTest, ThePageAndItsFilesAreServedAndNothingBesideThem) {
    HttpClient c(url(), 10);
    auto page = c.get("/");
    ASSERT_TRUE(page.ok());
    EXPECT_EQ(page->status, 200);
    EXPECT_EQ(page->body, "<!doctype html><title>t</title>");
    auto script = c.get("/app/app.js");
    ASSERT_TRUE(script.ok());
    EXPECT_EQ(script->status, 200);
    EXPECT_EQ(script->body, "export const x = 1;");
    // Nothing of the data folder or the web folder's hidden files, however the path is spelt.
    for (const char* path : {"/app/.secret.js", "/app/%2e%2e%2fdata%2fstore.db", "/app/../data",
                             "/app/sub/deep.js", "/data/store.db", "/app/notes.exe"}) {
        auto r = c.get(path);
        ASSERT_TRUE(r.ok()) << path;
        EXPECT_EQ(r->status, 404) << path << ": " << r->body;
    }
}

TEST_F(WebTest, AProjectStreamShowsItsUnitsAsTheyAreLeasedAndDone) {
    std::string id = submit(alice_);
    EventReader events(port_, "/api/v1/projects/" + id + "/events", alice_);
    EXPECT_EQ(events.status_line(), "HTTP/1.1 200 OK");
    // The first events carry the whole state: the project, then its one unit, queued.
    ASSERT_TRUE(events.until("project", [&](const json& p) { return p["id"] == id; }));
    ASSERT_TRUE(events.until("units", [](const json& u) {
        return u["units"].size() == 1 && u["units"][0]["state"] == "queued";
    }));
    // A provider takes it: the stream says who renders it.
    std::string provider_token = user("pat", Role::kProvider);
    auto reg = call(provider_token, "POST", "/api/v1/providers",
                    json{{"name", "m"}, {"threads", 1}}.dump());
    ASSERT_EQ(reg.status, 201) << reg.body;
    json machine = json::parse(reg.body);
    std::string machine_id = machine["id"], machine_token = machine["token"];
    auto work = call(machine_token, "POST", "/api/v1/providers/" + machine_id + "/work?wait=0");
    ASSERT_EQ(work.status, 200) << work.body;
    json w = json::parse(work.body);
    ASSERT_TRUE(events.until("units", [&](const json& u) {
        return u["units"][0]["state"] == "leased" && u["units"][0]["provider_id"] == machine_id;
    }));
    // The machine's account sees what it renders now; then, once delivered, nothing.
    auto rendering = [&] {
        auto r = call(provider_token, "GET", "/api/v1/providers");
        EXPECT_EQ(r.status, 200) << r.body;
        return json::parse(r.body)["providers"][0]["rendering"];
    };
    json now = rendering();
    ASSERT_TRUE(now.is_object()) << now.dump();
    EXPECT_EQ(now["unit_id"], w["unit_id"]);
    EXPECT_EQ(now["project_id"], id);
    // Its result: the unit is done, then the project (composed).
    Region r = *region_from_json(w["region"], "region");
    Image tile(r.width(), r.height());
    for (Rgb& c : tile.pixels()) c = Rgb(0.5f);
    auto assignment = work_assignment_from_json(w);
    ASSERT_TRUE(assignment.ok()) << assignment.error().message;
    std::string bytes = test::result_bytes(tile, *assignment);
    auto up =
        call(machine_token, "PUT", fmt::format("/api/v1/units/{}/result", int64_t(w["unit_id"])),
             bytes, "application/octet-stream",
             {{"X-Provider-Id", machine_id}, {"X-Checksum", sha256_hex(bytes)}});
    ASSERT_EQ(up.status, 200) << up.body;
    // Both arrive, in whichever order composition allows.
    bool unit_done = false, project_done = false;
    while (!(unit_done && project_done)) {
        auto [name, data] = events.next();
        ASSERT_FALSE(name.empty()) << "the stream ended before the project was done";
        json j = json::parse(data);
        if (name == "units") unit_done |= j["units"][0]["state"] == "done";
        if (name == "project") project_done |= j["state"] == "done";
    }
    EXPECT_TRUE(rendering().is_null());
    // The unit's pixels, as the page draws them.
    auto png = call(alice_, "GET",
                    fmt::format("/api/v1/projects/{}/units/{}/image", id, int64_t(w["unit_id"])));
    EXPECT_EQ(png.status, 200);
    EXPECT_EQ(png.body.substr(1, 3), "PNG");
    // Deleting it ends the stream with "gone".
    ASSERT_EQ(call(alice_, "DELETE", "/api/v1/projects/" + id).status, 200);
    ASSERT_TRUE(events.until("gone", [&](const json& g) { return g["id"] == id; }));
    EXPECT_EQ(events.next().first, "");  // closed
}

TEST_F(WebTest, ALargeProjectsFirstStateComesInEventsOfBoundedSize) {
    std::string h = sha256_hex(kTriangleObj);
    ASSERT_EQ(
        call(alice_, "PUT", "/api/v1/blobs/" + h, kTriangleObj, "application/octet-stream").status,
        201);
    json body = {{"scene", {{"entry", "tri.obj"}, {"files", {{"tri.obj", h}}}}},
                 {"settings", {{"width", 256}, {"height", 160}, {"workunit", 8}, {"overlap", 0}}}};
    auto made = call(alice_, "POST", "/api/v1/projects", body.dump());
    ASSERT_EQ(made.status, 201) << made.body;
    std::string id = json::parse(made.body)["id"];
    EventReader events(port_, "/api/v1/projects/" + id + "/events", alice_);
    EXPECT_EQ(events.status_line(), "HTTP/1.1 200 OK");
    std::set<int64_t> seen;
    size_t largest = 0;
    while (seen.size() < 640) {
        auto [name, data] = events.next();
        ASSERT_FALSE(name.empty()) << "the stream ended after " << seen.size() << " units";
        if (name != "units") continue;
        json u = json::parse(data)["units"];
        largest = std::max(largest, u.size());
        for (const json& x : u) seen.insert(x["id"].get<int64_t>());
    }
    EXPECT_EQ(seen.size(), 640u);  // 32 x 20 tiles
    EXPECT_LE(largest, 256u);
}

TEST_F(WebTest, AnotherClientsProjectStreamIsNotFound) {
    std::string id = submit(alice_);
    EventReader events(port_, "/api/v1/projects/" + id + "/events", bob_);
    EXPECT_EQ(events.status_line(), "HTTP/1.1 404 Not Found");
}

TEST_F(WebTest, TheListStreamShowsOnlyTheCallersProjects) {
    std::string first = submit(alice_);
    EventReader events(port_, "/api/v1/events", alice_);
    EXPECT_EQ(events.status_line(), "HTTP/1.1 200 OK");
    ASSERT_TRUE(events.until("projects", [&](const json& p) {
        return p["changed"].size() == 1 && p["changed"][0]["id"] == first;
    }));
    std::string bobs = submit(bob_);
    std::string second = submit(alice_, 16);
    std::string seen;
    ASSERT_TRUE(events.until("projects", [&](const json& p) {
        seen += p.dump();
        for (const json& x : p["changed"])
            if (x["id"] == second) return true;
        return false;
    }));
    EXPECT_EQ(seen.find(bobs), std::string::npos) << seen;
    ASSERT_EQ(call(alice_, "DELETE", "/api/v1/projects/" + first).status, 200);
    ASSERT_TRUE(events.until("projects", [&](const json& p) {
        return p["removed"].size() == 1 && p["removed"][0] == first;
    }));
}

TEST_F(WebTest, StreamsEndAfterTheirSecondsAndEachUserHasALimit) {
    EventReader short_one(port_, "/api/v1/events?seconds=1", alice_);
    EXPECT_EQ(short_one.status_line(), "HTTP/1.1 200 OK");
    auto t0 = std::chrono::steady_clock::now();
    while (!short_one.next().first.empty()) {
    }
    double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_GT(took, 0.5);
    EXPECT_LT(took, 8.0);
    EXPECT_EQ(EventReader(port_, "/api/v1/events?seconds=0", alice_).status_line(),
              "HTTP/1.1 400 Bad Request");
    // Three streams per user here: a fourth is refused, and another user's is not.
    std::vector<std::unique_ptr<EventReader>> open;
    for (int i = 0; i < 3; ++i) {
        open.push_back(std::make_unique<EventReader>(port_, "/api/v1/events", alice_));
        ASSERT_EQ(open.back()->status_line(), "HTTP/1.1 200 OK");
        ASSERT_TRUE(open.back()->until("projects", [](const json&) { return true; }));
    }
    EXPECT_EQ(EventReader(port_, "/api/v1/events", alice_).status_line(),
              "HTTP/1.1 429 Too Many Requests");
    EXPECT_EQ(EventReader(port_, "/api/v1/events", bob_).status_line(), "HTTP/1.1 200 OK");
}

TEST_F(WebTest, TheNewRoutesRefuseHostileInputNamingWhatIsWrong) {
    std::string id = submit(alice_);
    auto refused = [&](const std::string& token, const std::string& method, const std::string& path,
                       const std::string& body, int status, const std::string& says) {
        auto r = call(token, method, path, body);
        EXPECT_EQ(r.status, status) << method << " " << path << ": " << r.body;
        EXPECT_NE(r.body.find(says), std::string::npos) << method << " " << path << ": " << r.body;
    };
    std::string unit = "/api/v1/projects/" + id + "/units/";
    refused(alice_, "GET", unit + "abc/image", "", 400, "path parameter unit");
    refused(alice_, "GET", unit + "-1/image", "", 400, "path parameter unit");
    refused(alice_, "GET", unit + "99999999999999999999/image", "", 400, "path parameter unit");
    refused(alice_, "GET", unit + "424242/image", "", 404, "has no unit 424242");
    refused(alice_, "GET", unit + "1/image", "", 409, "not done");  // queued
    refused(bob_, "GET", unit + "1/image", "", 404, "no project");
    refused(alice_, "GET", "/api/v1/projects/" + id + "/events?seconds=nan", "", 400,
            "query parameter seconds");
    refused(alice_, "GET", "/api/v1/projects/" + id + "/events?seconds=100000", "", 400,
            "query parameter seconds");
    refused(alice_, "GET", "/api/v1/system/history?minutes=0", "", 400, "query parameter minutes");
    refused(alice_, "GET", "/api/v1/system/history?minutes=1e9", "", 400,
            "query parameter minutes");
    // A machine's history: only its account's (or an administrator's).
    std::string pat = user("pat", Role::kProvider), quinn = user("quinn", Role::kProvider);
    auto reg = call(pat, "POST", "/api/v1/providers", json{{"name", "m"}}.dump());
    ASSERT_EQ(reg.status, 201) << reg.body;
    std::string machine = json::parse(reg.body)["id"];
    std::string history = "/api/v1/providers/" + machine + "/history";
    EXPECT_EQ(call(pat, "GET", history).status, 200);
    EXPECT_EQ(call(admin_, "GET", history + "?hours=744").status, 200);
    refused(quinn, "GET", history, "", 404, "no provider");
    refused(pat, "GET", "/api/v1/providers/prov-none/history", "", 404, "no provider");
    refused(pat, "GET", history + "?hours=0", "", 400, "query parameter hours");
    refused(pat, "GET", history + "?hours=745", "", 400, "query parameter hours");
    // The password change: fields of the wrong type, missing, or huge.
    refused(alice_, "POST", "/api/v1/me/password", "[1]", 400, "body: expected an object");
    refused(alice_, "POST", "/api/v1/me/password", R"({"current_password": 5, "password": "x"})",
            400, "body.current_password: expected a string");
    refused(alice_, "POST", "/api/v1/me/password", R"({"current_password": "x"})", 400,
            "body.password");
    refused(alice_, "POST", "/api/v1/me/password",
            json{{"current_password", "x"}, {"password", std::string(5000, 'p')}}.dump(), 400,
            "at most 1024 characters");
    refused(alice_, "POST", "/api/v1/me/password", "{not json", 400, "request body");
    // A token-only account (alice here) has no password to change.
    refused(alice_, "POST", "/api/v1/me/password",
            R"({"current_password": "whatever", "password": "long enough"})", 409,
            "signs in with tokens only");
}

TEST_F(WebTest, APasswordChangeNeedsTheCurrentOneAndEndsTheOtherSessions) {
    std::string carol = user("carol", Role::kClient, "first password");
    auto login = call("", "POST", "/api/v1/login",
                      json{{"name", "carol"}, {"password", "first password"}}.dump());
    ASSERT_EQ(login.status, 200) << login.body;
    std::string other = json::parse(login.body)["token"];
    auto wrong = call(carol, "POST", "/api/v1/me/password",
                      json{{"current_password", "not it"}, {"password", "second password"}}.dump());
    EXPECT_EQ(wrong.status, 400);
    EXPECT_NE(wrong.body.find("current_password"), std::string::npos) << wrong.body;
    auto short_one =
        call(carol, "POST", "/api/v1/me/password",
             json{{"current_password", "first password"}, {"password", "short"}}.dump());
    EXPECT_EQ(short_one.status, 400);
    EXPECT_NE(short_one.body.find("password: at least"), std::string::npos) << short_one.body;
    auto ok =
        call(carol, "POST", "/api/v1/me/password",
             json{{"current_password", "first password"}, {"password", "second password"}}.dump());
    EXPECT_EQ(ok.status, 200) << ok.body;
    EXPECT_EQ(call(carol, "GET", "/api/v1/me").status, 200);  // this token stays
    EXPECT_EQ(call(other, "GET", "/api/v1/me").status, 401);  // the other one ends
    EXPECT_EQ(call("", "POST", "/api/v1/login",
                   json{{"name", "carol"}, {"password", "first password"}}.dump())
                  .status,
              401);
    EXPECT_EQ(call("", "POST", "/api/v1/login",
                   json{{"name", "carol"}, {"password", "second password"}}.dump())
                  .status,
              200);
}

}  // namespace
}  // namespace yafrid
