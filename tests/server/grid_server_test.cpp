// The server over real HTTP on loopback: uploads, projects, providers, leases, results,
// composition, and bad requests that change nothing.
#include "server/grid_server.h"

#include <gtest/gtest.h>
#include <png.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <fstream>
#include <limits>
#include <mutex>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "grid/http_client.h"
#include "grid/wire.h"
#include "server/analyst.h"
#include "test_postgres.h"
#include "test_tiles.h"
#include "util/hash.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

struct TempDir {
    fs::path path;
    TempDir() {
        path = fs::temp_directory_path() / ("yafrid-server-test-" + random_token(6));
        fs::create_directories(path);
    }
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
};

const char* kTriangleObj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

// Each test runs on SQLite and on PostgreSQL (tests/server/test_postgres.h).
class GridServerTest : public ::testing::TestWithParam<test::StoreBackend> {
  protected:
    void SetUp() override {
        if (GetParam() == test::StoreBackend::kPostgres) {
            test::TestPostgres* pg = nullptr;
            YAFRID_REQUIRE_POSTGRES(pg);
            database_ = pg->fresh_database();
        }
        start();
    }
    void TearDown() override {
        if (server_) server_->stop();
    }
    void start(int lease_seconds = 30, const std::filesystem::path& rules = {},
               int poll_seconds = 1) {
        if (server_) server_->stop();
        server_.reset();
        ServerOptions o;
        o.rules = rules;
        o.data_dir = dir_.path / "data";
        o.database = database_;
        o.port = 0;
        o.distributor.poll_seconds = poll_seconds;
        o.distributor.lease_seconds = lease_seconds;
        // Validation copies only where a test asks for them (validation_test.cpp and below).
        o.distributor.validate_first = validate_first_;
        o.distributor.validate_fraction = 0;
        o.clock = [this] { return now_ms_.load(); };
        if (configure_) configure_(o);
        auto s = GridServer::create(o);
        ASSERT_TRUE(s.ok()) << s.error().message;
        server_ = std::move(s.value());
        auto port = server_->start();
        ASSERT_TRUE(port.ok()) << port.error().message;
        client_ = std::make_unique<HttpClient>(fmt::format("http://127.0.0.1:{}", *port), 10);
        // The tests call as an administrator (who may do everything), and as provider machines
        // with their own tokens; tests/server/authorization_test.cpp checks who may do what.
        Accounts& accounts = server_->accounts();
        auto admin = accounts.user_by_name("admin");
        if (!admin.ok()) admin = accounts.create_user("admin", Role::kAdministrator, "");
        ASSERT_TRUE(admin.ok()) << admin.error().message;
        auto token = accounts.issue_token(admin->id, "test");
        ASSERT_TRUE(token.ok()) << token.error().message;
        admin_token_ = token->token;
        client_->set_bearer_token(admin_token_);
    }
    ClientResponse call(const std::string& method, const std::string& path,
                        const std::string& body = "", const std::string& type = "application/json",
                        const std::map<std::string, std::string>& headers = {}) {
        auto r = client_->request(method, path, body, type, headers);
        EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
        return r.ok() ? *r : ClientResponse{};
    }
    std::string upload(const std::string& bytes) {
        std::string h = sha256_hex(bytes);
        auto r = call("PUT", "/api/v1/blobs/" + h, bytes, "application/octet-stream");
        EXPECT_EQ(r.status, 201) << r.body;
        return h;
    }
    json submit(const json& settings, int expect = 201) {
        std::string h = upload(kTriangleObj);
        json body = {{"name", "tri"},
                     {"scene", {{"entry", "tri.obj"}, {"files", {{"tri.obj", h}}}}},
                     {"settings", settings}};
        auto r = call("POST", "/api/v1/projects", body.dump());
        EXPECT_EQ(r.status, expect) << r.body;
        return json::parse(r.body);
    }
    // Registers a provider; returns {id, token}.
    std::pair<std::string, std::string> register_provider(const std::string& name) {
        auto r = call("POST", "/api/v1/providers", json{{"name", name}, {"threads", 1}}.dump());
        EXPECT_EQ(r.status, 201) << r.body;
        json j = json::parse(r.body);
        return {j["id"], j["token"]};
    }
    ClientResponse as_provider(const std::pair<std::string, std::string>& p,
                               const std::string& method, const std::string& path,
                               const std::string& body = "{}",
                               const std::string& type = "application/json",
                               std::map<std::string, std::string> headers = {}) {
        client_->set_bearer_token(p.second);
        headers["X-Provider-Id"] = p.first;
        auto r = call(method, path, body, type, headers);
        client_->set_bearer_token(admin_token_);
        return r;
    }
    // A made-up tile's bytes as a provider would hand them in for `work` (test_tiles.h).
    static std::string tile_bytes(const json& work, const Image& image) {
        auto w = work_assignment_from_json(work);
        EXPECT_TRUE(w.ok()) << (w.ok() ? "" : w.error().message);
        return w.ok() ? test::result_bytes(image, *w) : encode_tile(image);
    }
    // Uploads `image` as the result of the work unit `work` names.
    ClientResponse upload_result(const std::pair<std::string, std::string>& p, const json& work,
                                 const Image& image) {
        std::string bytes = tile_bytes(work, image);
        return as_provider(p, "PUT",
                           fmt::format("/api/v1/units/{}/result", work["unit_id"].get<int64_t>()),
                           bytes, "application/octet-stream", {{"X-Checksum", sha256_hex(bytes)}});
    }
    ClientResponse upload_tile(const std::pair<std::string, std::string>& p, const json& work) {
        Region r = *region_from_json(work["region"], "region");
        Image tile(r.width(), r.height());
        for (Rgb& c : tile.pixels()) c = Rgb(float(work["unit_id"].get<int>()));
        return upload_result(p, work, tile);
    }
    // The analysis of a 64x48 frame (16x12): the left half costs ten times the right half
    // (R: microseconds, G: rays).
    static Image left_heavy_cost() {
        Image cost(16, 12);
        for (int y = 0; y < 12; ++y)
            for (int x = 0; x < 16; ++x) cost.at(x, y) = Rgb(x < 8 ? 1000.0f : 100.0f, 8.0f, 0.0f);
        return cost;
    }
    // A long poll for work (?wait=wait_s) in a thread of its own; *status gets the answer's.
    std::thread wait_for_work(const std::pair<std::string, std::string>& prov, int wait_s,
                              int* status) {
        return std::thread([this, prov, wait_s, status] {
            HttpClient other(client_->base_url(), 10);
            other.set_bearer_token(prov.second);
            auto r = other.request(
                "POST", fmt::format("/api/v1/providers/{}/work?wait={}", prov.first, wait_s), "{}",
                "application/json", {{"X-Provider-Id", prov.first}});
            *status = r.ok() ? r->status : -1;
        });
    }
    json project(const std::string& id) {
        return json::parse(call("GET", "/api/v1/projects/" + id).body);
    }
    Distributor& distributor() { return server_->distributor(); }
    // Moves the server's clock and runs its timers at once.
    void advance(int64_t ms) {
        now_ms_ += ms;
        distributor().tick();
    }

    TempDir dir_;
    std::atomic<int64_t> now_ms_{1'000'000};
    std::unique_ptr<GridServer> server_;
    std::string database_;  // PostgreSQL's, for that instance
    std::unique_ptr<HttpClient> client_;
    std::string admin_token_;
    int validate_first_ = 0;
    std::function<void(ServerOptions&)> configure_;  // a test's own settings, before start()
};

TEST_P(GridServerTest, ProjectIsCutIntoTilesRenderedAndComposed) {
    json p = submit({{"width", 40}, {"height", 24}, {"spp", 1}, {"workunit", 16}, {"overlap", 2}});
    EXPECT_EQ(p["state"], "queued");
    EXPECT_EQ(p["units_total"], 6);  // 3 x 2 tiles
    auto prov = register_provider("a");
    std::set<int64_t> seen;
    for (int i = 0; i < 6; ++i) {
        auto w =
            as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
        ASSERT_EQ(w.status, 200) << w.body;
        json work = json::parse(w.body);
        EXPECT_TRUE(seen.insert(work["unit_id"].get<int64_t>()).second);
        EXPECT_EQ(project(p["id"])["state"], "rendering");
        auto up = upload_tile(prov, work);
        EXPECT_EQ(up.status, 200) << up.body;
        EXPECT_EQ(json::parse(up.body)["status"], "accepted");
    }
    auto none =
        as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    EXPECT_EQ(none.status, 204);
    distributor().wait_idle();  // the composition the last result queued
    json done = project(p["id"]);
    ASSERT_EQ(done["state"], "done") << done.dump();
    EXPECT_EQ(done["units_done"], 6);
    auto png = call("GET", "/api/v1/projects/" + p["id"].get<std::string>() + "/result?format=png");
    EXPECT_EQ(png.status, 200);
    EXPECT_EQ(png.body.substr(1, 3), "PNG");
    auto exr = call("GET", "/api/v1/projects/" + p["id"].get<std::string>() + "/result?format=exr");
    EXPECT_EQ(exr.status, 200);
    EXPECT_EQ(exr.body.substr(0, 4), std::string("\x76\x2f\x31\x01", 4));
}

TEST_P(GridServerTest, SilentProviderLosesItsLeaseAndTheUnitIsReassigned) {
    json p = submit({{"width", 16}, {"height", 16}, {"workunit", 0}});
    auto a = register_provider("a"), b = register_provider("b");
    auto w1 = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", a.first));
    ASSERT_EQ(w1.status, 200);
    EXPECT_EQ(
        as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", b.first)).status,
        204);
    advance(29'000);  // within the lease: nothing changes
    EXPECT_EQ(
        as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", b.first)).status,
        204);
    advance(2'000);  // a has said nothing for longer than the lease: the unit goes back
    ClientResponse w2 =
        as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", b.first));
    ASSERT_EQ(w2.status, 200);
    json work2 = json::parse(w2.body);
    EXPECT_EQ(work2["unit_id"], json::parse(w1.body)["unit_id"]);
    // The late result of a is accepted (tiles are deterministic); b's copy is then a duplicate.
    EXPECT_EQ(json::parse(upload_tile(a, json::parse(w1.body)).body)["status"], "accepted");
    EXPECT_EQ(json::parse(upload_tile(b, work2).body)["status"], "duplicate");
}

TEST_P(GridServerTest, BlocklistedProviderFirstInLineDoesNotHoldBackTheOthers) {
    start(30, {}, 2);
    json p = submit({{"width", 16}, {"height", 8}, {"workunit", 8}});
    ASSERT_EQ(p["units_total"], 2);
    auto a = register_provider("a"), b = register_provider("b"), c = register_provider("c");
    auto lease = [&](const std::pair<std::string, std::string>& prov) {
        auto r =
            as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
        EXPECT_EQ(r.status, 200) << r.body;
        return r.status == 200 ? json::parse(r.body) : json();
    };
    auto fail = [&](const std::pair<std::string, std::string>& prov, const json& work) {
        auto r = as_provider(prov, "POST",
                             fmt::format("/api/v1/units/{}/fail", work["unit_id"].get<int64_t>()),
                             json{{"lease", work["lease"]}, {"error", "out of memory"}}.dump());
        EXPECT_EQ(r.status, 200) << r.body;
        return json::parse(r.body)["outcome"].get<std::string>();
    };
    json kept = lease(c);  // c holds one unit all along
    json first = lease(a);
    EXPECT_EQ(fail(a, first), "requeued");
    json again = lease(a);  // the same unit, the only one queued
    ASSERT_EQ(again["unit_id"], first["unit_id"]);
    // a, then b wait for work: there is none.
    int a_status = 0, b_status = 0;
    std::thread a_waits = wait_for_work(a, 2, &a_status);
    distributor().wait_for_waiting(1);
    std::thread b_waits = wait_for_work(b, 2, &b_status);
    distributor().wait_for_waiting(2);
    // a fails the unit a second time: the project blocklists a and queues the unit again. a is
    // first in line and gets nothing; b must still be offered the unit now, not after its wait.
    EXPECT_EQ(fail(a, again), "provider_blocklisted");
    b_waits.join();                          // on the server's clock no time has passed
    EXPECT_EQ(distributor().waiting(), 1u);  // a still waits
    advance(2'000);                          // until its wait ends
    a_waits.join();
    EXPECT_EQ(b_status, 200);
    EXPECT_EQ(a_status, 204);
}

TEST_P(GridServerTest, AgentFirstInLineDoesNotHoldBackAProviderThatDoesNotBid) {
    start(30, {}, 2);
    json p = submit({{"width", 64},
                     {"height", 48},
                     {"spp", 8},
                     {"partition", "magarro"},
                     {"optimization", "normal"}});
    auto analyst = register_provider("analyst"), agent = register_provider("agent"),
         plain = register_provider("plain");
    auto w = as_provider(analyst, "POST",
                         fmt::format("/api/v1/providers/{}/work?wait=0", analyst.first));
    ASSERT_EQ(w.status, 200) << w.body;
    json analysis = json::parse(w.body);
    // The agent subscribes (its call for proposals finds no task yet); then the agent, and
    // behind it the provider that does not bid, wait for work.
    EXPECT_EQ(
        as_provider(agent, "POST", fmt::format("/api/v1/providers/{}/cfp?wait=0", agent.first))
            .status,
        204);
    int agent_status = 0, plain_status = 0;
    std::thread agent_waits = wait_for_work(agent, 2, &agent_status);
    distributor().wait_for_waiting(1);
    std::thread plain_waits = wait_for_work(plain, 2, &plain_status);
    distributor().wait_for_waiting(2);
    // The analysis result: the Analyst plans auctioned tasks. The agent has won none, so it gets
    // nothing; the provider behind it takes a task no agent has won, now.
    auto up = upload_result(analyst, analysis, left_heavy_cost());
    ASSERT_EQ(up.status, 200) << up.body;
    plain_waits.join();  // on the server's clock no time has passed
    advance(2'000);      // the agent's wait ends
    agent_waits.join();
    EXPECT_EQ(plain_status, 200);
    EXPECT_EQ(agent_status, 204);
}

TEST_P(GridServerTest, AnUploadAskingForTheNextUnitGetsItLeasedInTheSameAnswer) {
    json p = submit({{"width", 16}, {"height", 8}, {"workunit", 8}});
    ASSERT_EQ(p["units_total"], 2);
    auto a = register_provider("a"), b = register_provider("b");
    auto first = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", a.first));
    ASSERT_EQ(first.status, 200);
    json w1 = json::parse(first.body);
    auto put = [&](const json& work, const std::string& query) {
        Region r = *region_from_json(work["region"], "region");
        std::string bytes = tile_bytes(work, Image(r.width(), r.height()));
        return as_provider(
            a, "PUT",
            fmt::format("/api/v1/units/{}/result{}", work["unit_id"].get<int64_t>(), query), bytes,
            "application/octet-stream", {{"X-Checksum", sha256_hex(bytes)}});
    };
    // A question other than 0 or 1 is refused, naming it, before anything is stored.
    for (const char* query : {"?next=2", "?next=-1", "?next=abc", "?next=nan", "?next=1e400",
                              "?next=99999999999999999999", "?next="}) {
        auto bad = put(w1, query);
        EXPECT_EQ(bad.status, 400) << query << ": " << bad.body;
        EXPECT_NE(bad.body.find("next"), std::string::npos) << query << ": " << bad.body;
    }
    EXPECT_EQ(project(p["id"])["units_done"], 0);
    auto up = put(w1, "?next=1");
    ASSERT_EQ(up.status, 200) << up.body;
    json answer = json::parse(up.body);
    EXPECT_EQ(answer["status"], "accepted");
    ASSERT_TRUE(answer["next"].is_object()) << up.body;
    json w2 = answer["next"];
    EXPECT_NE(w2["unit_id"], w1["unit_id"]);
    // Leased to a: nobody else gets it, and a's lease on it is the one its heartbeat renews.
    EXPECT_EQ(
        as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", b.first)).status,
        204);
    auto hb = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/heartbeat", a.first),
                          json{{"unit_id", w2["unit_id"]}, {"lease", w2["lease"]}}.dump());
    EXPECT_EQ(json::parse(hb.body)["lease_valid"], true) << hb.body;
    // The last unit: nothing is left to lease, so next is null (and the project is done).
    auto last = put(w2, "?next=1");
    ASSERT_EQ(last.status, 200) << last.body;
    json end = json::parse(last.body);
    EXPECT_EQ(end["status"], "accepted");
    EXPECT_TRUE(end.contains("next") && end["next"].is_null()) << last.body;
    EXPECT_EQ(project(p["id"])["units_done"], 2);
    // A result refused (here: one sent again for a unit not leased to b) leases nothing.
    auto refused = as_provider(
        b, "PUT", fmt::format("/api/v1/units/{}/result?next=1", w1["unit_id"].get<int64_t>()), "x",
        "application/octet-stream", {{"X-Checksum", sha256_hex("x")}});
    EXPECT_GE(refused.status, 400) << refused.body;
    EXPECT_EQ(json::parse(refused.body).count("next"), 0u) << refused.body;
}

// A batch of results as POST /api/v1/providers/{id}/results takes it: a line of JSON, then the
// results' bytes. `entries` are its results' JSON (size and checksum added when absent).
std::string batch_body(std::vector<std::pair<json, std::string>> results) {
    json list = json::array();
    std::string bytes;
    for (auto& [entry, data] : results) {
        if (!entry.contains("size")) entry["size"] = data.size();
        if (!entry.contains("checksum")) entry["checksum"] = sha256_hex(data);
        list.push_back(entry);
        bytes += data;
    }
    return json{{"results", list}}.dump() + "\n" + bytes;
}

TEST_P(GridServerTest, AMachineLeasesSeveralUnitsAtOnceAndReturnsThemInOneRequest) {
    json p = submit({{"width", 48}, {"height", 8}, {"workunit", 8}});
    ASSERT_EQ(p["units_total"], 6);
    auto a = register_provider("a"), b = register_provider("b");
    const std::string work_a = fmt::format("/api/v1/providers/{}/work?wait=0", a.first);
    for (const char* query : {"&count=65", "&count=-1", "&count=abc", "&count="}) {
        auto bad = as_provider(a, "POST", work_a + query);
        EXPECT_EQ(bad.status, 400) << query << ": " << bad.body;
        EXPECT_NE(bad.body.find("count"), std::string::npos) << query << ": " << bad.body;
    }
    auto got = as_provider(a, "POST", work_a + "&count=3");
    ASSERT_EQ(got.status, 200) << got.body;
    json units = json::parse(got.body)["units"];
    ASSERT_EQ(units.size(), 3u) << got.body;
    std::set<int64_t> ids;
    for (const json& u : units) ids.insert(u["unit_id"].get<int64_t>());
    EXPECT_EQ(ids.size(), 3u);
    // All three are a's: b gets the other three and then none (an empty list, not 204).
    auto other =
        as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0&count=5", b.first));
    ASSERT_EQ(other.status, 200) << other.body;
    json b_units = json::parse(other.body)["units"];
    ASSERT_EQ(b_units.size(), 3u) << other.body;
    for (const json& u : b_units) EXPECT_EQ(ids.count(u["unit_id"].get<int64_t>()), 0u);
    auto none =
        as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0&count=2", b.first));
    ASSERT_EQ(none.status, 200) << none.body;
    EXPECT_TRUE(json::parse(none.body)["units"].empty()) << none.body;
    // Each lease is the machine's: its heartbeat renews it.
    auto hb =
        as_provider(a, "POST", fmt::format("/api/v1/providers/{}/heartbeat", a.first),
                    json{{"unit_id", units[2]["unit_id"]}, {"lease", units[2]["lease"]}}.dump());
    EXPECT_EQ(json::parse(hb.body)["lease_valid"], true) << hb.body;

    const std::string results_a = fmt::format("/api/v1/providers/{}/results", a.first);
    auto result_of = [&](const json& work) {
        Region r = *region_from_json(work["region"], "region");
        return tile_bytes(work, Image(r.width(), r.height()));
    };
    const std::string t0 = result_of(units[0]), t1 = result_of(units[1]), t2 = result_of(units[2]);
    // A body that is not a batch is refused as a whole, saying what is wrong, and nothing is
    // stored.
    const json u0 = {{"unit", units[0]["unit_id"]}}, u1 = {{"unit", units[1]["unit_id"]}};
    std::vector<std::pair<std::string, std::string>> bad_bodies = {
        {"newline", json{{"results", json::array()}}.dump()},
        {"first line", "not json\n"},
        {"results", "{\"units\": []}\n"},
        {"1 to 64", "{\"results\": []}\n"},
        {"results[0].size",
         json{{"results", {{{"unit", 1}, {"checksum", sha256_hex("")}}}}}.dump() + "\n"},
        {"results[0].unit",
         json{{"results", {{{"size", 0}, {"checksum", sha256_hex("")}}}}}.dump() + "\n"},
        {"results[0].checksum", json{{"results", {{{"unit", 1}, {"size", 0}}}}}.dump() + "\n"},
        {"results[1].unit", batch_body({{u0, t0}, {u0, t0}})},
        {"results[1].size",
         batch_body({{u0, t0}, {{{"unit", units[1]["unit_id"]}, {"size", 1e9}}, t1}})},
        {"whole numbers", batch_body({{{{"unit", 1.5}}, t0}})},
        {"follow", batch_body({{u0, t0}}) + "extra"},
        {"results[0].render_seconds",
         batch_body({{{{"unit", units[0]["unit_id"]}, {"render_seconds", -1}}, t0}})},
        {"results[0].photon_map",
         batch_body({{{{"unit", units[0]["unit_id"]}, {"photon_map", "x"}}, t0}})},
    };
    json many = json::array();
    for (int i = 0; i < 65; ++i)
        many.push_back({{"unit", i + 1}, {"size", 0}, {"checksum", sha256_hex("")}});
    bad_bodies.emplace_back("1 to 64", json{{"results", many}}.dump() + "\n");
    for (const auto& [what, body] : bad_bodies) {
        auto bad = as_provider(a, "POST", results_a, body, "application/octet-stream");
        EXPECT_EQ(bad.status, 400) << what << ": " << bad.body;
        EXPECT_NE(bad.body.find(what), std::string::npos) << what << ": " << bad.body;
    }
    auto bad_next = as_provider(a, "POST", results_a + "?next=65", batch_body({{u0, t0}}),
                                "application/octet-stream");
    EXPECT_EQ(bad_next.status, 400) << bad_next.body;
    EXPECT_EQ(project(p["id"])["units_done"], 0);

    // One result refused (its checksum is another's), one not a's (b's unit): each has its own
    // error, the others are recorded.
    json wrong_sum = {{"unit", units[1]["unit_id"]}, {"checksum", sha256_hex("other bytes")}};
    const std::string tb = result_of(b_units[0]);
    auto up = as_provider(
        a, "POST", results_a,
        batch_body(
            {{u0, t0},
             {wrong_sum, t1},
             {{{"unit", b_units[0]["unit_id"]}}, tb},
             {{{"unit", units[2]["unit_id"]}, {"render_seconds", 0.5}, {"cpu_seconds", 1}}, t2}}),
        "application/octet-stream");
    ASSERT_EQ(up.status, 200) << up.body;
    json answer = json::parse(up.body);
    ASSERT_EQ(answer["results"].size(), 4u) << up.body;
    EXPECT_EQ(answer["results"][0]["status"], "accepted") << up.body;
    EXPECT_EQ(answer["results"][1]["status"], "error") << up.body;
    EXPECT_EQ(answer["results"][1]["error"]["code"], "invalid_argument") << up.body;
    EXPECT_NE(answer["results"][1]["error"]["message"].get<std::string>().find("checksum"),
              std::string::npos)
        << up.body;
    EXPECT_EQ(answer["results"][2]["status"], "error") << up.body;
    EXPECT_EQ(answer["results"][2]["error"]["code"], "conflict") << up.body;
    EXPECT_EQ(answer["results"][3]["status"], "accepted") << up.body;
    EXPECT_EQ(answer["results"][3]["unit"], units[2]["unit_id"]) << up.body;
    EXPECT_TRUE(answer["next"].empty()) << up.body;  // no ?next=
    EXPECT_EQ(project(p["id"])["units_done"], 2);
    // Sent again: duplicates, and with ?next= the units nobody holds (none: b holds three, a one).
    auto again = as_provider(a, "POST", results_a + "?next=4", batch_body({{u0, t0}, {u1, t1}}),
                             "application/octet-stream");
    ASSERT_EQ(again.status, 200) << again.body;
    json second = json::parse(again.body);
    EXPECT_EQ(second["results"][0]["status"], "duplicate") << again.body;
    EXPECT_EQ(second["results"][1]["status"], "accepted") << again.body;
    EXPECT_TRUE(second["next"].empty()) << again.body;
    // b hands back one of its three by failing it (requeued); its batch of the other two gets
    // that one as its next unit, leased to it again.
    auto failed = as_provider(
        b, "POST", fmt::format("/api/v1/units/{}/fail", b_units[2]["unit_id"].get<int64_t>()),
        json{{"lease", b_units[2]["lease"]}, {"error", "out of memory"}}.dump());
    ASSERT_EQ(failed.status, 200) << failed.body;
    const std::string results_b = fmt::format("/api/v1/providers/{}/results", b.first);
    auto b_up =
        as_provider(b, "POST", results_b + "?next=3",
                    batch_body({{{{"unit", b_units[0]["unit_id"]}}, tb},
                                {{{"unit", b_units[1]["unit_id"]}}, result_of(b_units[1])}}),
                    "application/octet-stream");
    ASSERT_EQ(b_up.status, 200) << b_up.body;
    json b_answer = json::parse(b_up.body);
    EXPECT_EQ(b_answer["results"][0]["status"], "accepted") << b_up.body;
    EXPECT_EQ(b_answer["results"][1]["status"], "accepted") << b_up.body;
    ASSERT_EQ(b_answer["next"].size(), 1u) << b_up.body;
    const json last = b_answer["next"][0];
    EXPECT_EQ(last["unit_id"], b_units[2]["unit_id"]);
    EXPECT_NE(last["lease"], b_units[2]["lease"]);
    // Leased to b: a is offered nothing.
    auto a_none = as_provider(a, "POST", work_a + "&count=2");
    ASSERT_EQ(a_none.status, 200) << a_none.body;
    EXPECT_TRUE(json::parse(a_none.body)["units"].empty()) << a_none.body;
    auto end = as_provider(b, "POST", results_b + "?next=2",
                           batch_body({{{{"unit", last["unit_id"]}}, result_of(last)}}),
                           "application/octet-stream");
    ASSERT_EQ(end.status, 200) << end.body;
    EXPECT_EQ(json::parse(end.body)["results"][0]["status"], "accepted") << end.body;
    EXPECT_TRUE(json::parse(end.body)["next"].empty()) << end.body;
    EXPECT_EQ(project(p["id"])["units_done"], 6);
}

TEST_P(GridServerTest, ResultsReturnedTogetherGetTheNextUnitsLeasedInTheAnswer) {
    json p = submit({{"width", 64}, {"height", 8}, {"workunit", 8}});
    ASSERT_EQ(p["units_total"], 8);
    auto a = register_provider("a"), b = register_provider("b");
    auto got =
        as_provider(a, "POST", fmt::format("/api/v1/providers/{}/work?wait=0&count=2", a.first));
    ASSERT_EQ(got.status, 200) << got.body;
    json held = json::parse(got.body)["units"];
    ASSERT_EQ(held.size(), 2u);
    // 2, then 3, 3 and none: each answer leases what is left, up to ?next=, to a alone.
    std::set<int64_t> seen;
    std::vector<size_t> sizes;
    while (!held.empty() && sizes.size() < 8) {
        sizes.push_back(held.size());
        std::vector<std::pair<json, std::string>> results;
        for (const json& w : held) {
            EXPECT_TRUE(seen.insert(w["unit_id"].get<int64_t>()).second) << "handed out twice";
            Region r = *region_from_json(w["region"], "region");
            results.emplace_back(json{{"unit", w["unit_id"]}},
                                 tile_bytes(w, Image(r.width(), r.height())));
        }
        auto up =
            as_provider(a, "POST", fmt::format("/api/v1/providers/{}/results?next=3", a.first),
                        batch_body(results), "application/octet-stream");
        ASSERT_EQ(up.status, 200) << up.body;
        json answer = json::parse(up.body);
        for (const json& r : answer["results"]) EXPECT_EQ(r["status"], "accepted") << up.body;
        held = answer["next"];
        if (!held.empty()) {
            EXPECT_EQ(
                as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", b.first))
                    .status,
                seen.size() + held.size() == 8 ? 204 : 200);
        }
        if (seen.size() + held.size() < 8 && !held.empty()) {
            // b took one: give it back at once, so that a's next answer can have it.
            auto left = as_provider(b, "POST", fmt::format("/api/v1/providers/{}/leave", b.first));
            ASSERT_EQ(left.status, 200) << left.body;
        }
    }
    EXPECT_EQ(sizes, (std::vector<size_t>{2, 3, 3})) << "the answers' sizes";
    EXPECT_EQ(seen.size(), 8u);
    EXPECT_EQ(project(p["id"])["units_done"], 8);
}

TEST_P(GridServerTest, HeartbeatsKeepTheLease) {
    submit({{"width", 16}, {"height", 16}, {"workunit", 0}});
    auto a = register_provider("a"), b = register_provider("b");
    json work = json::parse(
        as_provider(a, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", a.first)).body);
    for (int i = 0; i < 4; ++i) {  // 80 s, more than twice the lease, with a heartbeat every 20
        advance(20'000);
        auto hb = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/heartbeat", a.first),
                              json{{"unit_id", work["unit_id"]}, {"lease", work["lease"]}}.dump());
        EXPECT_EQ(json::parse(hb.body)["lease_valid"], true);
    }
    advance(20'000);  // the timers ran: a still holds the unit
    EXPECT_EQ(
        as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", b.first)).status,
        204);
    advance(11'000);  // 31 s since a's last heartbeat: now the lease runs out
    auto taken = as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", b.first));
    ASSERT_EQ(taken.status, 200);
    EXPECT_EQ(json::parse(taken.body)["unit_id"], work["unit_id"]);
    auto late = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/heartbeat", a.first),
                            json{{"unit_id", work["unit_id"]}, {"lease", work["lease"]}}.dump());
    EXPECT_EQ(json::parse(late.body)["lease_valid"], false);
}

// A submission's scene is unpacked and parsed off the io threads: with one io thread and the
// submission held before it is parsed, the server still answers everyone else; released, the
// submission gets its answer.
TEST_P(GridServerTest, ASubmissionBeingParsedHoldsNoOtherRequest) {
    std::mutex mu;
    std::condition_variable cv;
    std::vector<std::function<void()>> held;
    configure_ = [&](ServerOptions& o) {
        o.threads = 1;
        o.intake = [&](std::function<void()> job) {
            std::lock_guard<std::mutex> lock(mu);
            held.push_back(std::move(job));
            cv.notify_all();
        };
    };
    start();
    std::string h = upload(kTriangleObj);
    json body = {{"name", "tri"},
                 {"scene", {{"entry", "tri.obj"}, {"files", {{"tri.obj", h}}}}},
                 {"settings", {{"width", 16}, {"height", 16}}}};
    std::atomic<int> status{0};
    std::thread submitter([&] {
        HttpClient c(fmt::format("http://127.0.0.1:{}", server_->port()), 30);
        c.set_bearer_token(admin_token_);
        auto r = c.post_json("/api/v1/projects", body.dump());
        status = r.ok() ? r->status : -1;
    });
    {
        std::unique_lock<std::mutex> lock(mu);
        ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(20), [&] { return !held.empty(); }));
    }
    EXPECT_EQ(call("GET", "/api/v1/health").status, 200);
    EXPECT_EQ(call("GET", "/api/v1/projects").status, 200);
    EXPECT_EQ(status.load(), 0);  // still waiting for its answer
    held.front()();               // the intake runs it (here, on this thread)
    submitter.join();
    EXPECT_EQ(status.load(), 201);
    EXPECT_EQ(json::parse(call("GET", "/api/v1/projects").body)["projects"].size(), 1u);
}

TEST_P(GridServerTest, BadRequestsGetJsonErrorsAndChangeNothing) {
    auto count = [&] {
        return json::parse(call("GET", "/api/v1/projects").body)["projects"].size();
    };
    auto r = call("POST", "/api/v1/projects", "{not json");
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(json::parse(r.body)["error"]["message"].get<std::string>().find("malformed JSON"),
              std::string::npos);
    // A heartbeat with fields of the wrong type.
    auto hb = register_provider("typed");
    r = as_provider(hb, "POST", fmt::format("/api/v1/providers/{}/heartbeat", hb.first),
                    R"({"unit_id": "seven", "lease": 3})");
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.body.find("unit_id"), std::string::npos) << r.body;
    // A blob whose content does not match its announced hash.
    r = call("PUT", "/api/v1/blobs/" + sha256_hex("something else"), "data",
             "application/octet-stream");
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.body.find("checksum mismatch"), std::string::npos);
    // A manifest naming a blob that was never uploaded.
    json body = {{"scene", {{"entry", "a.obj"}, {"files", {{"a.obj", sha256_hex("never sent")}}}}}};
    r = call("POST", "/api/v1/projects", body.dump());
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.body.find("has not been uploaded"), std::string::npos);
    // A path that climbs out of the scene.
    body = {{"scene", {{"entry", "../a.obj"}, {"files", {{"../a.obj", sha256_hex("x")}}}}}};
    r = call("POST", "/api/v1/projects", body.dump());
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.body.find("not a plain relative path"), std::string::npos);
    // A scene the engine refuses: the engine's message comes back, naming the file and line.
    std::string h = upload("v 0 0 0\nf 1 2 9\n");
    body = {{"scene", {{"entry", "bad.obj"}, {"files", {{"bad.obj", h}}}}}};
    r = call("POST", "/api/v1/projects", body.dump());
    EXPECT_EQ(r.status, 422);
    EXPECT_NE(r.body.find("bad.obj:2"), std::string::npos) << r.body;
    // Settings out of range name the field.
    json bad = submit({{"width", 0}}, 400);
    EXPECT_NE(bad["error"]["message"].get<std::string>().find("settings.width"), std::string::npos);
    EXPECT_EQ(count(), 0u);
    // Provider calls without the right token.
    auto prov = register_provider("p");
    r = call("POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    EXPECT_EQ(r.status, 403);
    client_->set_bearer_token("wrong");
    r = call("POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    EXPECT_EQ(r.status, 403);
    client_->set_bearer_token(admin_token_);
    // A tile with the wrong checksum or size is refused and the unit stays leased.
    submit({{"width", 16}, {"height", 16}, {"workunit", 0}});
    json work = json::parse(
        as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first))
            .body);
    std::string tile = encode_tile(Image(16, 16));
    r = as_provider(prov, "PUT",
                    fmt::format("/api/v1/units/{}/result", work["unit_id"].get<int64_t>()), tile,
                    "application/octet-stream", {{"X-Checksum", sha256_hex("other")}});
    EXPECT_EQ(r.status, 400);
    r = as_provider(prov, "PUT",
                    fmt::format("/api/v1/units/{}/result", work["unit_id"].get<int64_t>()), "short",
                    "application/octet-stream", {{"X-Checksum", sha256_hex("short")}});
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.body.find("RGB float tile"), std::string::npos);
    json p = json::parse(call("GET", "/api/v1/projects").body)["projects"][0];
    EXPECT_EQ(p["units_done"], 0);
    EXPECT_EQ(p["units_leased"], 1);
    EXPECT_EQ(call("GET", "/api/v1/nothing/here").status, 404);
}

// Numbers, ids and headers from providers are parsed strictly: NaN, negative, overflowing or
// malformed values get 400 naming the field, and nothing changes.
// A provider may lie: a result for a unit it was never leased, or a tile with NaN or infinite
// light, is refused and changes nothing; a request nested deeper than any of ours, or a project
// past the server's limits, is refused before it costs anything.
TEST_P(GridServerTest, ForeignOrNonFiniteResultsAndOversizedRequestsAreRefused) {
    auto a = register_provider("a");
    auto b = register_provider("b");
    json p = submit({{"width", 16}, {"height", 16}, {"workunit", 0}});
    json work = json::parse(
        as_provider(a, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", a.first)).body);
    Image tile(16, 16);
    for (Rgb& c : tile.pixels()) c = Rgb(0.5f);
    auto foreign = upload_result(b, work, tile);
    EXPECT_EQ(foreign.status, 409) << foreign.body;
    EXPECT_NE(foreign.body.find("not leased to provider " + b.first), std::string::npos);
    tile.at(3, 5) = Rgb(0.5f, std::numeric_limits<float>::quiet_NaN(), 0.5f);
    auto nan = upload_result(a, work, tile);
    EXPECT_EQ(nan.status, 400);
    EXPECT_NE(nan.body.find("pixel 3,5 is nan"), std::string::npos) << nan.body;
    tile.at(3, 5) = Rgb(std::numeric_limits<float>::infinity());
    EXPECT_EQ(upload_result(a, work, tile).status, 400);
    EXPECT_EQ(project(p["id"])["units_done"], 0);
    tile.at(3, 5) = Rgb(0.5f);
    EXPECT_EQ(upload_result(a, work, tile).status, 200);
    EXPECT_EQ(project(p["id"])["units_done"], 1);

    std::string deep = std::string(100, '[') + std::string(100, ']');
    auto nested = call("POST", "/api/v1/projects", deep);
    EXPECT_EQ(nested.status, 400);
    EXPECT_NE(nested.body.find("nested 100 levels deep"), std::string::npos) << nested.body;
    json many = submit({{"width", 16384}, {"height", 16384}, {"workunit", 8}, {"spp", 1}}, 400);
    EXPECT_NE(many["error"]["message"].get<std::string>().find("4194304 work units"),
              std::string::npos)
        << many;
    json costly = submit({{"width", 16384}, {"height", 16384}, {"spp", 1 << 20}}, 400);
    EXPECT_NE(costly["error"]["message"].get<std::string>().find("paths"), std::string::npos)
        << costly;
    EXPECT_EQ(json::parse(call("GET", "/api/v1/projects").body)["projects"].size(), 1u);
}

TEST_P(GridServerTest, PerClientLimitsAndTheRegistrationRateAreEnforcedNamingTheLimit) {
    configure_ = [](ServerOptions& o) {
        o.distributor.max_open_projects_per_client = 2;
        o.distributor.max_queued_units_per_client = 20;
        o.distributor.registrations_per_hour = 3;
    };
    start();
    // Units: 4 + 16 = 20 is the limit; one more unit is over it.
    submit({{"width", 16}, {"height", 16}, {"workunit", 8}});
    json over = submit({{"width", 32}, {"height", 40}, {"workunit", 8}}, 429);
    EXPECT_NE(over["error"]["message"].get<std::string>().find("--max-queued-units-per-client"),
              std::string::npos)
        << over;
    submit({{"width", 32}, {"height", 32}, {"workunit", 8}});
    json third = submit({{"width", 8}, {"height", 8}}, 429);
    EXPECT_NE(third["error"]["message"].get<std::string>().find("--max-open-projects-per-client"),
              std::string::npos)
        << third;
    EXPECT_EQ(json::parse(call("GET", "/api/v1/projects").body)["projects"].size(), 2u);
    // A cancelled project is no longer open.
    std::string first = json::parse(call("GET", "/api/v1/projects").body)["projects"][0]["id"];
    EXPECT_EQ(call("POST", "/api/v1/projects/" + first + "/cancel").status, 200);
    submit({{"width", 8}, {"height", 8}});

    for (int i = 0; i < 3; ++i) register_provider(fmt::format("m{}", i));
    auto fourth = call("POST", "/api/v1/providers", json{{"name", "m3"}}.dump());
    EXPECT_EQ(fourth.status, 429) << fourth.body;
    EXPECT_NE(fourth.body.find("--registrations-per-hour"), std::string::npos) << fourth.body;
    now_ms_ += 3'600'000;  // an hour later there is room again
    register_provider("m4");
}

TEST_P(GridServerTest, OneBlobUnderManyNamesCountsOncePerNameAndIsCopiedOnce) {
    configure_ = [](ServerOptions& o) { o.distributor.max_scene_bytes = 64 * 1024; };
    start();
    std::string obj = kTriangleObj;
    obj += "# " + std::string(1000, 'x') + "\n";  // about 1 KB
    std::string h = upload(obj);
    json files = {{"tri.obj", h}};
    for (int i = 0; i < 200; ++i) files[fmt::format("copy{}.obj", i)] = h;
    json body = {{"scene", {{"entry", "tri.obj"}, {"files", files}}},
                 {"settings", {{"width", 8}, {"height", 8}}}};
    auto r = call("POST", "/api/v1/projects", body.dump());
    EXPECT_EQ(r.status, 400) << r.body;
    EXPECT_NE(r.body.find("201 files of"), std::string::npos) << r.body;
    EXPECT_NE(r.body.find("--max-scene-bytes"), std::string::npos) << r.body;
    EXPECT_FALSE(fs::exists(dir_.path / "data" / "scenes") &&
                 !fs::is_empty(dir_.path / "data" / "scenes"));
    // Under the limit the scene holds one copy of the blob (beside the pool's, to restore it
    // from), linked under both names.
    files = {{"tri.obj", h}, {"again.obj", h}};
    body["scene"]["files"] = files;
    r = call("POST", "/api/v1/projects", body.dump());
    ASSERT_EQ(r.status, 201) << r.body;
    size_t linked = 0;
    for (const auto& e : fs::recursive_directory_iterator(dir_.path / "data" / "scenes"))
        if (e.is_regular_file() && fs::hard_link_count(e.path()) == 2) ++linked;
    EXPECT_EQ(linked, 2u);  // tri.obj and again.obj: one file
    EXPECT_EQ(fs::hard_link_count(dir_.path / "data" / "pool" / h.substr(0, 2) / h.substr(2)), 1u);
}

// Pool Recovery and Collection Tests
fs::path pool_file(const fs::path& data, const std::string& hash) {
    return data / "pool" / hash.substr(0, 2) / hash.substr(2);
}

void overwrite(const fs::path& file, const std::string& bytes) {
    fs::permissions(file, fs::perms::owner_write, fs::perm_options::add);
    std::ofstream(file, std::ios::binary | std::ios::trunc) << bytes;
}

TEST_P(GridServerTest, ACorruptSceneBlobIsRestoredFromTheUnpackedSceneOrFailsItsProject) {
    json p = submit({{"width", 8}, {"height", 8}, {"workunit", 0}});
    std::string h = sha256_hex(std::string(kTriangleObj));
    auto prov = register_provider("a");
    auto w = as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    ASSERT_EQ(w.status, 200) << w.body;
    fs::path data = dir_.path / "data";
    overwrite(pool_file(data, h), "v 9 9 9\n");  // a bit flip on the disk, say
    auto blob = as_provider(prov, "GET", "/api/v1/blobs/" + h, "");
    EXPECT_EQ(blob.status, 200) << blob.body;
    EXPECT_EQ(blob.body, kTriangleObj);
    EXPECT_EQ(sha256_file_hex(pool_file(data, h).string()), h);  // restored in the pool
    EXPECT_FALSE(fs::is_empty(data / "pool" / "corrupt"));       // the bad copy kept aside

    // Both copies bad: the project fails saying so, and the provider is not blamed.
    overwrite(pool_file(data, h), "v 9 9 9\n");
    for (const auto& e : fs::recursive_directory_iterator(data / "scenes"))
        if (e.is_regular_file() && e.path().filename() == "tri.obj") overwrite(e.path(), "x");
    auto lost = as_provider(prov, "GET", "/api/v1/blobs/" + h, "");
    EXPECT_EQ(lost.status, 500) << lost.body;
    EXPECT_EQ(lost.body.find(data.string()), std::string::npos) << "no server paths to clients";
    json failed = project(p["id"]);
    EXPECT_EQ(failed["state"], "failed");
    EXPECT_NE(failed["error"].get<std::string>().find("scene file 'tri.obj'"), std::string::npos)
        << failed;
    auto providers = json::parse(call("GET", "/api/v1/providers").body)["providers"];
    EXPECT_EQ(providers[0]["blocked"], false) << providers;
}

TEST_P(GridServerTest, ATileCorruptOnDiskBeforeCompositionIsRenderedAgain) {
    json p = submit({{"width", 16}, {"height", 8}, {"workunit", 8}});
    auto prov = register_provider("a");
    auto next = [&] {
        auto w =
            as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
        EXPECT_EQ(w.status, 200) << w.body;
        return json::parse(w.body);
    };
    json first = next();
    ASSERT_EQ(upload_tile(prov, first).status, 200);
    // The tile upload_tile sent, as the pool keeps it.
    Region r = *region_from_json(first["region"], "region");
    Image tile(r.width(), r.height());
    for (Rgb& c : tile.pixels()) c = Rgb(float(first["unit_id"].get<int>()));
    std::string tile_hash = sha256_hex(tile_bytes(first, tile));
    ASSERT_TRUE(fs::exists(pool_file(dir_.path / "data", tile_hash)));
    overwrite(pool_file(dir_.path / "data", tile_hash), "garbage");
    ASSERT_EQ(upload_tile(prov, next()).status, 200);
    distributor().wait_idle();  // the composition finds the lost tile
    json again = project(p["id"]);
    EXPECT_EQ(again["state"], "rendering") << again;
    EXPECT_EQ(again["units_done"], 1);
    json redo = next();
    EXPECT_EQ(redo["unit_id"], first["unit_id"]);
    ASSERT_EQ(upload_tile(prov, redo).status, 200);
    distributor().wait_idle();
    EXPECT_EQ(project(p["id"])["state"], "done");
}

TEST_P(GridServerTest, ADeletedProjectsBlobsAndSceneGoUnlessAnotherProjectUsesThem) {
    configure_ = [](ServerOptions& o) { o.distributor.blob_grace_ms = 0; };
    start();
    fs::path data = dir_.path / "data";
    std::string shared = upload(kTriangleObj);
    std::string own = upload("# only the first project's\n");
    std::string orphan = upload("# uploaded, never used\n");
    json body = {
        {"scene", {{"entry", "tri.obj"}, {"files", {{"tri.obj", shared}, {"notes.txt", own}}}}},
        {"settings", {{"width", 8}, {"height", 8}}}};
    auto a = call("POST", "/api/v1/projects", body.dump());
    ASSERT_EQ(a.status, 201) << a.body;
    json b = submit({{"width", 8}, {"height", 8}});  // tri.obj alone
    auto scenes = [&] {
        size_t n = 0;
        for (const auto& e : fs::directory_iterator(data / "scenes")) n += e.is_directory();
        return n;
    };
    EXPECT_EQ(scenes(), 2u);
    std::string a_id = json::parse(a.body)["id"];
    EXPECT_EQ(call("DELETE", "/api/v1/projects/" + a_id).status, 200);
    distributor().wait_idle();                         // the collection the deletion queued
    EXPECT_TRUE(fs::exists(pool_file(data, shared)));  // the second project uses it
    EXPECT_FALSE(fs::exists(pool_file(data, own)));
    EXPECT_FALSE(fs::exists(pool_file(data, orphan)));
    EXPECT_EQ(scenes(), 1u);
    // The remaining project still renders.
    auto prov = register_provider("a");
    auto w = as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    ASSERT_EQ(w.status, 200) << w.body;
    EXPECT_EQ(as_provider(prov, "GET", "/api/v1/blobs/" + shared, "").status, 200);
    EXPECT_EQ(json::parse(w.body)["project_id"], b["id"]);
}

TEST_P(GridServerTest, BlobsYoungerThanTheGraceAreKept) {
    std::string orphan = upload("# uploaded a moment ago\n");
    auto c = distributor().collect_garbage();
    ASSERT_TRUE(c.ok()) << c.error().message;
    EXPECT_EQ(c->blobs, 0);
    EXPECT_TRUE(fs::exists(pool_file(dir_.path / "data", orphan)));
}

TEST_P(GridServerTest, SignInsAreCountedPerAddressAcrossConnections) {
    // Each attempt on a connection of its own (another port): the address is what counts.
    int status = 0;
    for (int i = 0; i < 11 && status != 429; ++i) {
        HttpClient fresh(client_->base_url(), 10);
        json body = {{"name", fmt::format("nobody{}", i)}, {"password", "wrong password"}};
        auto r = fresh.post_json("/api/v1/login", body.dump());
        ASSERT_TRUE(r.ok()) << r.error().message;
        status = r->status;
        if (i < 10) {
            EXPECT_EQ(status, 401) << r->body;
        }
    }
    EXPECT_EQ(status, 429);
}

TEST_P(GridServerTest, HostileNumbersAndHeadersAreRefusedNamingTheField) {
    auto prov = register_provider("p");
    submit({{"width", 16}, {"height", 16}, {"workunit", 0}});
    auto expect_400 = [&](const ClientResponse& r, const std::string& field) {
        EXPECT_EQ(r.status, 400) << field << ": " << r.body;
        EXPECT_NE(r.body.find(field), std::string::npos) << field << ": " << r.body;
    };
    std::string work = fmt::format("/api/v1/providers/{}/work", prov.first);
    for (const char* wait : {"abc", "-1", "99999999999999999999", "1.5", "", "3601"})
        expect_400(as_provider(prov, "POST", work + "?wait=" + wait), "wait");
    std::string beat = fmt::format("/api/v1/providers/{}/heartbeat", prov.first);
    expect_400(as_provider(prov, "POST", beat, R"({"speed": -1})"), "speed");
    expect_400(as_provider(prov, "POST", beat, R"({"speed": 1e400})"), "1e400");
    expect_400(as_provider(prov, "POST", beat, R"({"speed": "fast"})"), "speed");
    expect_400(as_provider(prov, "POST", beat, R"({"unit_id": -5, "lease": "x"})"), "unit_id");
    expect_400(
        as_provider(prov, "POST", beat, R"({"unit_id": 18446744073709551615, "lease": "x"})"),
        "unit_id");
    expect_400(as_provider(prov, "POST", beat, R"({"unit_id": 3})"), "lease");
    EXPECT_EQ(as_provider(prov, "POST", beat, "NaN").status, 400);

    json w = json::parse(as_provider(prov, "POST", work + "?wait=0").body);
    std::string bytes = tile_bytes(w, Image(16, 16));
    auto put = [&](const std::string& unit, std::map<std::string, std::string> headers) {
        headers["X-Checksum"] = sha256_hex(bytes);
        return as_provider(prov, "PUT", "/api/v1/units/" + unit + "/result", bytes,
                           "application/octet-stream", headers);
    };
    std::string unit = std::to_string(w["unit_id"].get<int64_t>());
    for (const char* id : {"abc", "-1", "0", "99999999999999999999999", "7x"})
        expect_400(put(id, {}), "unit id");
    for (const char* seconds : {"nan", "-1", "1e999", "inf", "2s", "0x10"})
        expect_400(put(unit, {{"X-Render-Seconds", seconds}}), "x-render-seconds");
    expect_400(put(unit, {{"X-Cpu-Seconds", "NaN"}}), "x-cpu-seconds");
    expect_400(put(unit, {{"X-Render-Params", "{not json"}}), "X-Render-Params");
    for (const std::string& map :
         {std::string("../../etc/passwd"), std::string(64, 'A'), std::string(65, 'a')})
        expect_400(put(unit, {{"X-Photon-Map", map}}), "X-Photon-Map");
    expect_400(
        put(unit, {{"X-Render-Params", R"({"spp": -1, "light_samples": 1, "max_depth": 1})"}}),
        "spp");
    auto fail = as_provider(prov, "POST", "/api/v1/units/" + unit + "/fail", R"({"lease": 5})");
    expect_400(fail, "lease");
    // Without X-Provider-Id a unit route cannot tell whose token it is.
    client_->set_bearer_token(prov.second);
    auto anonymous = call("PUT", "/api/v1/units/" + unit + "/result", bytes,
                          "application/octet-stream", {{"X-Checksum", sha256_hex(bytes)}});
    client_->set_bearer_token(admin_token_);
    expect_400(anonymous, "X-Provider-Id");

    expect_400(call("POST", "/api/v1/providers", R"({"threads": -3})"), "threads");
    expect_400(call("POST", "/api/v1/providers", R"({"name": 5})"), "name");
    expect_400(call("POST", "/api/v1/providers", json{{"name", std::string(5000, 'n')}}.dump()),
               "name");
    expect_400(call("POST", "/api/v1/providers", R"({"bids": "yes"})"), "bids");
    std::string bids = fmt::format("/api/v1/providers/{}/bids", prov.first);
    expect_400(as_provider(prov, "POST", bids, R"({"round": 1, "ready_s": -1})"), "ready_s");
    expect_400(as_provider(prov, "POST", bids,
                           R"({"round": 1, "bids": [{"unit_id": 1, "duration_s": "x"}]})"),
               "bids[0]");
    json p = json::parse(call("GET", "/api/v1/projects").body)["projects"][0];
    expect_400(call("GET", "/api/v1/projects/" + p["id"].get<std::string>() + "/result?frame=x"),
               "frame");
    // Nothing changed: one provider, the unit still leased, no result.
    EXPECT_EQ(json::parse(call("GET", "/api/v1/providers").body)["providers"].size(), 1u);
    p = json::parse(call("GET", "/api/v1/projects").body)["projects"][0];
    EXPECT_EQ(p["units_done"], 0);
    EXPECT_EQ(p["units_leased"], 1);
}

// MAgArRO's task plan: the client's partition with per-task parameters, checked to tile the frame.
TEST_P(GridServerTest, TaskPlanGivesEachUnitItsOwnParameters) {
    std::string h = upload(kTriangleObj);
    json scene = {{"entry", "tri.obj"}, {"files", {{"tri.obj", h}}}};
    json settings = {{"width", 20}, {"height", 10}, {"light_samples", 4}, {"max_depth", 8}};
    auto post = [&](const json& units) {
        return call("POST", "/api/v1/projects",
                    json{{"scene", scene}, {"settings", settings}, {"units", units}}.dump());
    };
    json overlapping = json::array({{{"core", {0, 0, 12, 10}}}, {{"core", {10, 0, 20, 10}}}});
    auto r = post(overlapping);
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.body.find("overlaps another task's core at pixel 10,0"), std::string::npos)
        << r.body;
    json gap = json::array({{{"core", {0, 0, 10, 10}}}, {{"core", {11, 0, 20, 10}}}});
    r = post(gap);
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.body.find("pixel 10,0 is in no task's core"), std::string::npos) << r.body;
    json outside = json::array({{{"core", {0, 0, 30, 10}}}});
    EXPECT_EQ(post(outside).status, 400);
    EXPECT_EQ(json::parse(call("GET", "/api/v1/projects").body)["projects"].size(), 0u);
    json plan = json::array({{{"core", {0, 0, 10, 10}},
                              {"region", {0, 0, 12, 10}},
                              {"light_samples", 2},
                              {"max_depth", 5}},
                             {{"core", {10, 0, 20, 10}}, {"region", {8, 0, 20, 10}}}});
    r = post(plan);
    ASSERT_EQ(r.status, 201) << r.body;
    EXPECT_EQ(json::parse(r.body)["units_total"], 2);
    auto prov = register_provider("a");
    std::map<std::string, std::pair<int, int>> seen;
    for (int i = 0; i < 2; ++i) {
        json w = json::parse(
            as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first))
                .body);
        seen[w["region"].dump()] = {w["settings"]["light_samples"], w["settings"]["max_depth"]};
    }
    EXPECT_EQ(seen["[0,0,12,10]"], std::make_pair(2, 5));
    EXPECT_EQ(seen["[8,0,20,10]"], std::make_pair(4, 8));  // the project's own settings
}

// A quote: the analysis unit runs, the Analyst predicts every optimization level from it (CPU
// time, finish time on the providers online, tasks), and nothing is rendered: not the tiles, not
// the photon pass.
TEST_P(GridServerTest, AQuoteRunsTheAnalysisAndPredictsEveryLevelWithoutRendering) {
    json refused = submit({{"width", 64}, {"height", 48}, {"quote", true}}, 400);
    EXPECT_NE(refused.dump().find("settings.quote"), std::string::npos) << refused.dump();
    json p = submit({{"width", 64},
                     {"height", 48},
                     {"spp", 8},
                     {"light_samples", 4},
                     {"photons", 1000},
                     {"partition", "magarro"},
                     {"quote", true}});
    EXPECT_EQ(p["units_total"], 1) << "only the analysis unit: no photon pass";
    auto prov = register_provider("agent");
    as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/heartbeat", prov.first),
                json{{"speed", 2.0}}.dump());
    auto w = as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    ASSERT_EQ(w.status, 200) << w.body;
    json analysis = json::parse(w.body);
    ASSERT_EQ(analysis["kind"], "analysis");
    ASSERT_EQ(upload_result(prov, analysis, left_heavy_cost()).status, 200);
    distributor().wait_idle();  // the Analyst's quote
    json quoted = project(p["id"]);
    EXPECT_EQ(quoted["state"], "quoted") << quoted.dump();
    EXPECT_EQ(quoted["units_total"], 1);
    const json& quotes = quoted["settings"]["quotes"];
    ASSERT_EQ(quotes.size(), 6u) << quoted.dump();
    const char* levels[] = {"none", "very-small", "small", "normal", "big", "very-big"};
    for (size_t i = 0; i < 6; ++i) {
        EXPECT_EQ(quotes[i]["level"], levels[i]);
        EXPECT_GT(quotes[i]["predicted_cpu_seconds"].get<double>(), 0) << quotes[i].dump();
        EXPECT_GT(quotes[i]["predicted_wall_seconds"].get<double>(), 0) << quotes[i].dump();
        EXPECT_GT(quotes[i]["tasks"].get<int>(), 0);
    }
    // The levels are different plans (on this 64x48 frame very-big's blend bands cost more than
    // its cuts save: the quote says so before anything is rendered).
    EXPECT_NE(quotes[5]["predicted_cpu_seconds"], quotes[0]["predicted_cpu_seconds"]);
    // The photon pass is in the quote (1000 photons x kPhotonWork benchmark paths, at the
    // analysis provider's speed per thread).
    EXPECT_GT(quotes[0]["predicted_cpu_seconds"].get<double>(), 1000 * kPhotonWork * 1e-6 / 2.0);
    // Nothing is left to render.
    auto none =
        as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    EXPECT_EQ(none.status, 204) << none.body;
}

// The deadline mode: the Analyst chooses the level and samples whose predicted finish on the
// providers online fills the time left, writes them into the settings (keeping what was asked),
// and the units are rendered with them.
TEST_P(GridServerTest, ADeadlineProjectIsPlannedToFinishInTime) {
    json refused = submit({{"width", 64}, {"height", 48}, {"deadline_seconds", 60}}, 400);
    EXPECT_NE(refused.dump().find("settings.deadline_seconds"), std::string::npos)
        << refused.dump();
    json p = submit({{"width", 64},
                     {"height", 48},
                     {"spp", 8},
                     {"light_samples", 4},
                     {"partition", "magarro"},
                     {"deadline_seconds", 50}});
    auto prov = register_provider("agent");
    as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/heartbeat", prov.first),
                json{{"speed", 2.0}}.dump());
    auto w = as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    ASSERT_EQ(w.status, 200) << w.body;
    ASSERT_EQ(upload_result(prov, json::parse(w.body), left_heavy_cost()).status, 200);
    distributor().wait_idle();  // the Analyst's plan
    json planned = project(p["id"]);
    const json& s = planned["settings"];
    EXPECT_EQ(s["requested_spp"], 8) << s.dump();
    EXPECT_EQ(s["requested_optimization"], "none");
    const double finish =
        s["plan_seconds"].get<double>() + s["predicted_wall_seconds"].get<double>();
    EXPECT_LE(finish, 50.0) << s.dump();
    // At the 8 spp asked the prediction is far under the 50 s: the samples grow to fill them.
    EXPECT_GT(s["spp"].get<int>(), 8 * 5) << s.dump();
    EXPECT_GT(finish, 0.8 * 50.0) << s.dump();
    // The units are leased with the chosen samples (each task's own, or the project's).
    auto unit =
        as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    ASSERT_EQ(unit.status, 200) << unit.body;
    json u = json::parse(unit.body);
    EXPECT_EQ(u["kind"], "render");
    EXPECT_EQ(u["tuning"]["level"], s["optimization"]);
    EXPECT_GT(u["settings"]["spp"].get<int>(), 8 * 5) << u.dump();
}

// MAgArRO on the grid: a provider runs the analysis unit, the Analyst plans the tasks from its
// cost image, the tasks are auctioned, each agent leases what it won, and the frame is composed.
TEST_P(GridServerTest, MagarroProjectIsAnalysedPlannedAuctionedAndComposed) {
    json p = submit({{"width", 64},
                     {"height", 48},
                     {"spp", 8},
                     {"partition", "magarro"},
                     {"optimization", "normal"}});
    EXPECT_EQ(p["phase"], "analysis");
    EXPECT_EQ(p["units_total"], 1);
    std::string analysis_path = "/api/v1/projects/" + p["id"].get<std::string>() + "/analysis";
    auto early = call("GET", analysis_path);
    EXPECT_EQ(early.status, 409);
    EXPECT_NE(early.body.find("the analysis unit is queued"), std::string::npos) << early.body;
    auto fast = register_provider("fast"), slow = register_provider("slow");
    auto queue_only = register_provider("queue-only");
    for (auto* prov : {&fast, &slow}) {  // their benchmarks
        double speed = prov == &fast ? 4.0 : 1.0;
        as_provider(*prov, "POST", fmt::format("/api/v1/providers/{}/heartbeat", prov->first),
                    json{{"speed", speed}}.dump());
    }
    // The analysis unit: the whole frame at a quarter of the size, 4 samples.
    auto w = as_provider(slow, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", slow.first));
    ASSERT_EQ(w.status, 200) << w.body;
    json analysis = json::parse(w.body);
    EXPECT_EQ(analysis["kind"], "analysis");
    EXPECT_EQ(analysis["settings"]["width"], 16);
    EXPECT_EQ(analysis["settings"]["height"], 12);
    EXPECT_EQ(analysis["settings"]["spp"], 4);
    // A broken cost image is refused with the pixel at fault, and nothing is planned from it.
    Image broken(16, 12);
    broken.at(3, 2) = Rgb(std::nanf(""), 1.0f, 0.0f);
    auto refused = upload_result(slow, analysis, broken);
    EXPECT_EQ(refused.status, 400);
    EXPECT_NE(refused.body.find("pixel 3,2"), std::string::npos) << refused.body;
    EXPECT_EQ(project(p["id"])["units_total"], 1);
    // Its cost image: the left half costs ten times the right half (R: microseconds, G: rays).
    auto up = upload_result(slow, analysis, left_heavy_cost());
    ASSERT_EQ(up.status, 200) << up.body;
    distributor().wait_idle();  // the Analyst's plan
    json planned = project(p["id"]);
    ASSERT_GT(planned["units_total"].get<int>(), 2) << planned.dump();
    EXPECT_GT(planned["settings"]["predicted_cpu_seconds"].get<double>(), 0);
    EXPECT_GT(planned["settings"]["predicted_wall_seconds"].get<double>(), 0);
    EXPECT_EQ(planned["settings"]["predicted_providers"], 2);
    // Figure 5: the map at the frame's size with the partition drawn on it.
    auto picture = call("GET", analysis_path);
    EXPECT_EQ(picture.status, 200);
    EXPECT_EQ(picture.body.substr(1, 3), "PNG");

    std::set<int64_t> rendered;
    // A provider that never bids still takes a task no agent has won (here none has bid yet), so
    // that auctioned projects are rendered without agents too.
    auto taken = as_provider(queue_only, "POST",
                             fmt::format("/api/v1/providers/{}/work?wait=0", queue_only.first));
    ASSERT_EQ(taken.status, 200) << taken.body;
    json taken_unit = json::parse(taken.body);
    EXPECT_EQ(taken_unit["kind"], "render");
    rendered.insert(taken_unit["unit_id"].get<int64_t>());
    EXPECT_EQ(upload_tile(queue_only, taken_unit).status, 200);
    std::map<std::string, int> won;
    for (int round = 0; round < 100 && project(p["id"])["units_done"] < planned["units_total"];
         ++round) {
        // Both agents answer the call for proposals: duration = work / speed.
        for (auto* prov : {&fast, &slow}) {
            double speed = prov == &fast ? 4.0 : 1.0;
            auto cfp = as_provider(*prov, "POST",
                                   fmt::format("/api/v1/providers/{}/cfp?wait=0", prov->first));
            if (cfp.status != 200) continue;
            json c = json::parse(cfp.body);
            json bids = json::array();
            for (const json& t : c["tasks"]) {
                EXPECT_TRUE(t["params"]["tuning"].contains("complexity")) << t.dump();
                bids.push_back(
                    {{"unit_id", t["unit_id"]}, {"duration_s", t["work"].get<double>() / speed}});
            }
            auto b =
                as_provider(*prov, "POST", fmt::format("/api/v1/providers/{}/bids", prov->first),
                            json{{"round", c["round"]}, {"ready_s", 0}, {"bids", bids}}.dump());
            EXPECT_TRUE(b.status == 200 || b.status == 409) << b.body;
        }
        // Each agent leases what it won and renders it.
        for (auto* prov : {&fast, &slow}) {
            auto work = as_provider(*prov, "POST",
                                    fmt::format("/api/v1/providers/{}/work?wait=0", prov->first));
            if (work.status != 200) continue;
            json unit = json::parse(work.body);
            EXPECT_EQ(unit["kind"], "render");
            EXPECT_EQ(unit["tuning"]["level"], "normal");
            EXPECT_TRUE(rendered.insert(unit["unit_id"].get<int64_t>()).second);
            ++won[prov == &fast ? "fast" : "slow"];
            EXPECT_EQ(upload_tile(*prov, unit).status, 200);
        }
    }
    EXPECT_EQ(int(rendered.size()), planned["units_total"].get<int>() - 1);
    // The first round's costliest task goes to the fast agent; both agents get work.
    EXPECT_GT(won["fast"], 0);
    EXPECT_GT(won["slow"], 0);
    distributor().wait_idle();  // the composition
    json done = project(p["id"]);
    EXPECT_EQ(done["state"], "done") << done.dump();
    // A project cut in uniform tiles has no analysis to show.
    json uniform = submit({{"width", 8}, {"height", 8}});
    auto none = call("GET", "/api/v1/projects/" + uniform["id"].get<std::string>() + "/analysis");
    EXPECT_EQ(none.status, 404);
    EXPECT_NE(none.body.find("partition magarro"), std::string::npos) << none.body;
}

// Figure 7 f: an optimized render against the same scene and settings at level none. Every tile
// is 0.25 but one of the optimized render's, which is 0.5: the picture is white at that tile's
// core (the difference, times 8, is over 1) and black far from it; the figures say as much.
// A MAgArRO project with photons: its photon unit comes first, beside the analysis, and the
// Analyst's prediction counts the photon pass (kPhotonWork per photon at the analysing machine's
// speed per thread, and on the fastest machine before the first frame's tiles): the same
// project without photons is predicted exactly that much less.
TEST_P(GridServerTest, TheAnalystPredictsThePhotonPassToo) {
    auto fast = register_provider("fast"), slow = register_provider("slow");
    for (auto* prov : {&fast, &slow})
        as_provider(*prov, "POST", fmt::format("/api/v1/providers/{}/heartbeat", prov->first),
                    json{{"speed", prov == &fast ? 4.0 : 1.0}}.dump());
    json settings = {{"width", 64},
                     {"height", 48},
                     {"spp", 8},
                     {"partition", "magarro"},
                     {"optimization", "normal"}};
    auto predicted = [&](int photons) {
        json s = settings;
        s["photons"] = photons;
        json p = submit(s);
        EXPECT_EQ(p["units_total"], photons > 0 ? 2 : 1);
        EXPECT_EQ(p["phase"], "analysis");
        if (photons > 0) {  // the photon unit, first; it stays leased while the Analyst plans
            auto w = as_provider(slow, "POST",
                                 fmt::format("/api/v1/providers/{}/work?wait=0", slow.first));
            EXPECT_EQ(json::parse(w.body)["kind"], "photons") << w.body;
        }
        auto w =
            as_provider(fast, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", fast.first));
        json analysis = json::parse(w.body);
        EXPECT_EQ(analysis["kind"], "analysis");
        EXPECT_EQ(analysis["settings"]["photons"], 0);
        EXPECT_EQ(upload_result(fast, analysis, left_heavy_cost()).status, 200);
        distributor().wait_idle();
        json planned = project(p["id"]);
        EXPECT_EQ(planned["phase"], "rendering") << planned.dump();
        return std::pair{planned["settings"]["predicted_cpu_seconds"].get<double>(),
                         planned["settings"]["predicted_wall_seconds"].get<double>()};
    };
    auto with = predicted(2'000'000);
    auto without = predicted(0);
    const double pass = 2e6 * kPhotonWork * 1e-6 / 4.0;  // the fast machine, 1 thread
    EXPECT_NEAR(with.first - without.first, pass, 1e-9);
    EXPECT_NEAR(with.second - without.second, pass, 1e-9);
}

TEST_P(GridServerTest, AnOptimizedRenderIsComparedWithTheSameRenderAtLevelNone) {
    auto prov = register_provider("queue-only");
    json base = {{"width", 64}, {"height", 48}, {"spp", 8}};
    std::string changed_core;  // the optimized unit rendered brighter
    auto render = [&](const json& settings, bool brighter_unit) {
        json p = submit(settings);
        std::string id = p["id"];
        bool first = true;
        for (int i = 0; i < 100 && project(id)["state"] != "done"; ++i) {
            auto w = as_provider(prov, "POST",
                                 fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
            if (w.status != 200) {
                distributor().wait_idle();  // the Analyst's plan, or the composition
                continue;
            }
            json work = json::parse(w.body);
            if (work["kind"] == "analysis") {
                EXPECT_EQ(upload_result(prov, work, left_heavy_cost()).status, 200);
                continue;
            }
            Region r = *region_from_json(work["region"], "region");
            Image tile(r.width(), r.height());
            float v = brighter_unit && first ? 0.5f : 0.25f;
            if (brighter_unit && first) {
                auto units = json::parse(call("GET", "/api/v1/projects/" + id + "/units").body);
                for (const json& u : units["units"])
                    if (u["id"] == work["unit_id"]) changed_core = u["core"].dump();
            }
            first = false;
            for (Rgb& c : tile.pixels()) c = Rgb(v);
            EXPECT_EQ(upload_result(prov, work, tile).status, 200);
        }
        distributor().wait_idle();
        EXPECT_EQ(project(id)["state"], "done");
        return id;
    };
    json optimized = base;
    optimized["partition"] = "magarro";
    optimized["optimization"] = "very-big";
    std::string fast = render(optimized, true);
    std::string path = "/api/v1/projects/" + fast + "/difference";
    auto alone = call("GET", path);
    EXPECT_EQ(alone.status, 404);  // nothing at level none yet
    EXPECT_NE(alone.body.find("re-run it at level none"), std::string::npos) << alone.body;
    json plain_settings = base;
    plain_settings["workunit"] = 16;  // cut otherwise: the same picture
    std::string plain = render(plain_settings, false);
    json other = base;
    other["spp"] = 9;  // another picture: never the reference
    render(other, false);

    auto figures = call("GET", path);
    ASSERT_EQ(figures.status, 200) << figures.body;
    json j = json::parse(figures.body);
    EXPECT_EQ(j["reference"], plain);
    EXPECT_EQ(j["frame"], 0);
    EXPECT_EQ(j["scale"], 8);
    float step = linear_to_srgb(0.5f) - linear_to_srgb(0.25f);
    EXPECT_NEAR(j["max_abs"].get<double>(), step, 1e-3);
    EXPECT_GT(j["rel_mse"].get<double>(), 0);
    EXPECT_TRUE(j["psnr_db"].is_number());
    auto png = call("GET", path + "?format=png");
    ASSERT_EQ(png.status, 200);
    EXPECT_EQ(png.headers["content-type"], "image/png");
    png_image img{};
    img.version = PNG_IMAGE_VERSION;
    ASSERT_TRUE(png_image_begin_read_from_memory(&img, png.body.data(), png.body.size()));
    img.format = PNG_FORMAT_RGB;
    std::vector<uint8_t> rgb(PNG_IMAGE_SIZE(img));
    ASSERT_TRUE(png_image_finish_read(&img, nullptr, rgb.data(), 0, nullptr));
    ASSERT_EQ(img.width, 64u);
    Region core = *region_from_json(json::parse(changed_core), "core");
    auto at = [&](int x, int y) { return rgb[(size_t(y) * img.width + size_t(x)) * 3]; };
    EXPECT_EQ(at((core.x0 + core.x1) / 2, (core.y0 + core.y1) / 2), 255) << changed_core;
    int far_x = core.x0 >= 32 ? 0 : 63, far_y = core.y0 >= 24 ? 0 : 47;
    EXPECT_EQ(at(far_x, far_y), 0) << changed_core;
    // A render at level none has nothing to be compared with; bad parameters say what is wrong.
    auto self = call("GET", "/api/v1/projects/" + plain + "/difference");
    EXPECT_EQ(self.status, 409);
    EXPECT_NE(self.body.find("level none"), std::string::npos);
    EXPECT_EQ(call("GET", path + "?format=gif").status, 400);
    EXPECT_EQ(call("GET", path + "?frame=-1").status, 400);
    EXPECT_EQ(call("GET", path + "?frame=3").status, 404);
}

TEST_P(GridServerTest, AnalystPlansWithTheRuleBaseItIsGiven) {
    std::ifstream in(std::string(YAFRID_SOURCE_DIR) + "/rules/pathtracing.fll");
    std::stringstream shipped;
    shipped << in.rdbuf();
    // These rules keep the fewest light samples in every task, whatever it costs.
    std::string frugal = std::regex_replace(shipped.str(), std::regex("LightSamples is [A-Z]+"),
                                            "LightSamples is VS");
    std::filesystem::path rules = dir_.path / "frugal.fll";
    std::ofstream(rules) << frugal;
    start(30, rules);
    json p = submit({{"width", 64},
                     {"height", 48},
                     {"spp", 8},
                     {"light_samples", 4},
                     {"partition", "magarro"},
                     {"optimization", "normal"}});
    auto prov = register_provider("analyst");
    auto w = as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    ASSERT_EQ(w.status, 200) << w.body;
    json analysis = json::parse(w.body);
    auto up = upload_result(prov, analysis, left_heavy_cost());
    ASSERT_EQ(up.status, 200) << up.body;
    distributor().wait_idle();  // the Analyst's plan
    json units =
        json::parse(call("GET", "/api/v1/projects/" + p["id"].get<std::string>() + "/units").body);
    int render_units = 0;
    for (const json& u : units["units"]) {
        if (u["kind"] != "render") continue;
        ++render_units;
        // VS is an eighth to a quarter of the user's 4: one (the shipped rules keep 2 in the
        // cheap half at normal).
        EXPECT_EQ(u["params"]["light_samples"], 1) << u.dump();
        EXPECT_EQ(u["params"]["tuning"]["level"], "normal") << u.dump();
    }
    EXPECT_GT(render_units, 2);
    // A rule base that does not load keeps the server from starting, and says which file.
    server_->stop();
    server_.reset();
    std::ofstream(dir_.path / "broken.fll")
        << "Engine: broken\nRuleBlock:\n  rule: if X is Y then Z is W\n";
    ServerOptions o;
    o.data_dir = dir_.path / "data2";
    o.port = 0;
    o.rules = dir_.path / "broken.fll";
    auto refused = GridServer::create(o);
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("broken.fll"), std::string::npos)
        << refused.error().message;
}

TEST_P(GridServerTest, LeavingAgentsAwardsAreAuctionedAgain) {
    json p = submit({{"width", 32}, {"height", 32}, {"spp", 1}, {"partition", "magarro"}});
    auto a = register_provider("a"), b = register_provider("b");
    auto w = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", a.first));
    ASSERT_EQ(w.status, 200);
    json analysis = json::parse(w.body);
    Image cost(8, 8);
    for (Rgb& c : cost.pixels()) c = Rgb(100.0f, 4.0f, 0.0f);
    ASSERT_EQ(upload_result(a, analysis, cost).status, 200);
    distributor().wait_idle();  // the Analyst's plan
    auto cfp = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/cfp?wait=0", a.first));
    ASSERT_EQ(cfp.status, 200) << "no call for proposals";
    json c = json::parse(cfp.body);
    json bids = json::array();
    for (const json& t : c["tasks"]) bids.push_back({{"unit_id", t["unit_id"]}, {"duration_s", 1}});
    auto bid = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/bids", a.first),
                           json{{"round", c["round"]}, {"ready_s", 0}, {"bids", bids}}.dump());
    ASSERT_EQ(bid.status, 200) << bid.body;
    json awards = json::parse(bid.body)["awards"];
    ASSERT_EQ(awards.size(), 1u) << bid.body;
    json board = json::parse(call("GET", "/api/v1/blackboard").body);
    ASSERT_EQ(board["agents"].size(), 1u) << board.dump();
    EXPECT_EQ(board["agents"][0]["id"], a.first);
    EXPECT_EQ(board["agents"][0]["awards"], awards);
    // a leaves before starting its award (with a call for proposals still parked, as its bidder
    // thread leaves one): the task is auctioned again, and b wins it.
    std::thread parked([&] {
        HttpClient other(client_->base_url(), 10);
        other.set_bearer_token(a.second);
        auto r =
            other.request("POST", fmt::format("/api/v1/providers/{}/cfp?wait=1", a.first), "{}");
        EXPECT_TRUE(r.ok() && r->status == 204);
    });
    distributor().wait_for_waiting(1);
    auto leave = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/leave", a.first));
    EXPECT_EQ(json::parse(leave.body)["orphaned_awards"], 1);
    parked.join();
    // The parked request was answered at the goodbye and did not subscribe a again.
    EXPECT_EQ(json::parse(call("GET", "/api/v1/blackboard").body)["agents"].size(), 0u);
    bool b_won = false;
    for (int i = 0; i < 20 && !b_won; ++i) {
        auto cfp = as_provider(b, "POST", fmt::format("/api/v1/providers/{}/cfp?wait=0", b.first));
        if (cfp.status != 200) continue;
        json cb = json::parse(cfp.body);
        json bb = json::array();
        for (const json& t : cb["tasks"])
            bb.push_back({{"unit_id", t["unit_id"]}, {"duration_s", 1}});
        auto r = as_provider(b, "POST", fmt::format("/api/v1/providers/{}/bids", b.first),
                             json{{"round", cb["round"]}, {"ready_s", 0}, {"bids", bb}}.dump());
        json answer = json::parse(r.body);
        for (const json& won : answer["awards"]) b_won |= won == awards[0];
        auto work =
            as_provider(b, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", b.first));
        if (work.status == 200) {
            EXPECT_EQ(upload_tile(b, json::parse(work.body)).status, 200);
        }
    }
    EXPECT_TRUE(b_won);
}

TEST_P(GridServerTest, BadBidsAreRefusedWithTheReason) {
    auto a = register_provider("a");
    auto r = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/bids", a.first),
                         R"({"round": 5, "bids": [{"unit_id": 1, "duration_s": 1}]})");
    EXPECT_EQ(r.status, 409);
    EXPECT_NE(r.body.find("round 5 is not open"), std::string::npos) << r.body;
    r = as_provider(a, "POST", fmt::format("/api/v1/providers/{}/bids", a.first),
                    R"({"bids": "none"})");
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.body.find("round"), std::string::npos) << r.body;
    json bad = submit({{"width", 8}, {"height", 8}, {"optimization", "huge"}}, 400);
    EXPECT_NE(bad.dump().find("settings.optimization"), std::string::npos) << bad.dump();
    bad = submit({{"width", 8}, {"height", 8}, {"optimization", "big"}}, 400);
    EXPECT_NE(bad.dump().find("needs settings.partition"), std::string::npos) << bad.dump();
}

// The route table drives the check: every route is documented and nothing else is, and every
// route a provider must authenticate for documents its 403.
TEST_P(GridServerTest, RoutesMatchTheOpenApiDocument) {
    std::ifstream in(YAFRID_SOURCE_DIR "/docs/api.yaml");
    ASSERT_TRUE(in) << "docs/api.yaml missing";
    std::set<std::string> documented, with_401, with_403;
    std::map<std::string, std::string> access;  // operation -> its x-access
    std::string line, path, operation;
    bool in_paths = false;
    while (std::getline(in, line)) {
        if (line == "paths:") {
            in_paths = true;
            continue;
        }
        if (!in_paths) continue;
        if (line.rfind("  /", 0) == 0 && line.back() == ':') {
            path = line.substr(2, line.size() - 3);
        } else if (line.size() > 5 && line.rfind("    ", 0) == 0 && line[4] != ' ' &&
                   line.back() == ':') {
            std::string method = line.substr(4, line.size() - 5);
            for (char& c : method) c = char(std::toupper(static_cast<unsigned char>(c)));
            operation = method + " " + path;
            documented.insert(operation);
        } else if (line.rfind("      x-access: ", 0) == 0) {
            access[operation] = line.substr(16);
        } else if (line.find("\"401\":") != std::string::npos) {
            with_401.insert(operation);
        } else if (line.find("\"403\":") != std::string::npos) {
            with_403.insert(operation);
        }
    }
    std::set<std::string> served;
    for (const Route& r : server_->route_table().routes()) {
        std::string op = r.method + " " + r.path;
        served.insert(op);
        EXPECT_EQ(access[op], access_name(r.access)) << op << ": x-access differs from the route";
        if (r.access == Access::kPublic) continue;
        EXPECT_TRUE(with_401.count(op)) << op << " needs credentials: document its 401";
        EXPECT_TRUE(with_403.count(op)) << op << " checks who calls: document its 403";
    }
    EXPECT_EQ(documented, served);
}

TEST_P(GridServerTest, ProjectsSurviveARestartOfTheServer) {
    json p = submit({{"width", 32}, {"height", 16}, {"workunit", 16}});
    auto prov = register_provider("a");
    json work = json::parse(
        as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first))
            .body);
    ASSERT_EQ(upload_tile(prov, work).status, 200);
    server_->stop();
    server_.reset();
    start();
    json q = project(p["id"]);
    EXPECT_EQ(q["units_done"], 1);
    EXPECT_EQ(q["state"], "rendering");
    // The provider's credentials still work, and only the other tile is handed out.
    auto w = as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    ASSERT_EQ(w.status, 200) << w.body;
    EXPECT_NE(json::parse(w.body)["unit_id"], work["unit_id"]);
}

// GET /metrics: Prometheus' text format, for an administrator; its figures move as units are
// leased and done, leases expire and requests are answered.
TEST_P(GridServerTest, MetricsAreScrapedAndTheirFiguresMove) {
    // A sample's value: "NAME{LABELS} VALUE" (labels as written, "" for none); -1 if absent.
    auto value = [&](const std::string& text, const std::string& name,
                     const std::string& labels = "") {
        const std::string key = labels.empty() ? name + " " : name + "{" + labels + "} ";
        for (size_t at = text.find(key); at != std::string::npos; at = text.find(key, at + 1))
            if (at == 0 || text[at - 1] == '\n') return std::stod(text.substr(at + key.size()));
        return -1.0;
    };
    auto scrape = [&] {
        auto r = call("GET", "/metrics");
        EXPECT_EQ(r.status, 200) << r.body;
        return r.body;
    };
    const std::string before = scrape();
    EXPECT_NE(before.find("# TYPE yafrid_units gauge"), std::string::npos) << before;
    EXPECT_EQ(value(before, "yafrid_leases_granted_total"), 0);
    EXPECT_EQ(value(before, "yafrid_database_up",
                    GetParam() == test::StoreBackend::kPostgres ? "engine=\"postgresql\""
                                                                : "engine=\"sqlite\""),
              1);
    json p = submit({{"width", 32}, {"height", 16}, {"spp", 1}, {"workunit", 16}});
    auto prov = register_provider("a");
    auto w = as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    ASSERT_EQ(w.status, 200) << w.body;
    const std::string leased = scrape();
    EXPECT_EQ(value(leased, "yafrid_units", "state=\"queued\""), 1);
    EXPECT_EQ(value(leased, "yafrid_units", "state=\"leased\""), 1);
    EXPECT_EQ(value(leased, "yafrid_queue_length"), 1);
    EXPECT_EQ(value(leased, "yafrid_leases_granted_total"), 1);
    EXPECT_EQ(value(leased, "yafrid_providers", "state=\"busy\""), 1);
    EXPECT_EQ(value(leased, "yafrid_projects", "state=\"rendering\""), 1);
    ASSERT_EQ(upload_tile(prov, json::parse(w.body)).status, 200);
    // The second unit's lease runs out (30 s without a heartbeat).
    ASSERT_EQ(as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first))
                  .status,
              200);
    advance(31'000);
    const std::string after = scrape();
    EXPECT_EQ(value(after, "yafrid_units", "state=\"done\""), 1);
    EXPECT_EQ(value(after, "yafrid_results_total", "outcome=\"accepted\""), 1);
    EXPECT_EQ(value(after, "yafrid_leases_granted_total"), 2);
    EXPECT_EQ(value(after, "yafrid_leases_expired_total"), 1);
    EXPECT_NE(after.find("# TYPE yafrid_http_request_duration_seconds histogram"),
              std::string::npos);
    EXPECT_GE(value(after, "yafrid_pool_blobs"), 2);  // the scene and the tile
    // Every answer so far is in its route's histogram, and the store's operations in theirs.
    EXPECT_GE(value(after, "yafrid_http_request_duration_seconds_count",
                    "route=\"POST /api/v1/providers/{id}/work\""),
              2);
    EXPECT_GE(value(after, "yafrid_http_request_duration_seconds_count", "route=\"GET /metrics\""),
              2);
    EXPECT_GE(value(after, "yafrid_db_operation_duration_seconds_count", "op=\"lease_next_unit\""),
              2);
    // Not for anyone else.
    auto client = server_->accounts().create_user("cleo", Role::kClient, "");
    ASSERT_TRUE(client.ok());
    auto token = server_->accounts().issue_token(client->id, "t");
    ASSERT_TRUE(token.ok());
    client_->set_bearer_token(token->token);
    EXPECT_EQ(call("GET", "/metrics").status, 403);
    client_->set_bearer_token("");
    EXPECT_EQ(call("GET", "/metrics").status, 401);
    client_->set_bearer_token(admin_token_);
}

// A project's units are listed a page at a time; the pages together are every unit once.
TEST_P(GridServerTest, UnitsAreListedInPages) {
    json p = submit({{"width", 40}, {"height", 24}, {"spp", 1}, {"workunit", 8}});  // 15 units
    const std::string path = "/api/v1/projects/" + p["id"].get<std::string>() + "/units";
    std::vector<int64_t> ids;
    int64_t after = 0;
    int pages = 0;
    for (;;) {
        auto r = call("GET", fmt::format("{}?limit=4&after={}", path, after));
        ASSERT_EQ(r.status, 200) << r.body;
        json page = json::parse(r.body);
        ++pages;
        for (const json& u : page["units"]) ids.push_back(u["id"].get<int64_t>());
        if (!page.contains("next_after")) break;
        EXPECT_EQ(page["units"].size(), 4u);
        after = page["next_after"].get<int64_t>();
        ASSERT_LT(pages, 10);
    }
    EXPECT_EQ(pages, 4);  // 4 + 4 + 4 + 3
    EXPECT_EQ(ids.size(), 15u);
    EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));
    EXPECT_EQ(std::set<int64_t>(ids.begin(), ids.end()).size(), 15u);
    EXPECT_EQ(json::parse(call("GET", path).body)["units"].size(), 15u);  // one default page
    for (const char* q : {"?limit=0", "?limit=-3", "?limit=10001", "?limit=NaN", "?limit=1e3",
                          "?limit=99999999999999999999999"}) {
        auto bad = call("GET", path + q);
        EXPECT_EQ(bad.status, 400) << q;
        EXPECT_NE(bad.body.find("limit"), std::string::npos) << q << ": " << bad.body;
    }
    for (const char* q : {"?after=-1", "?after=x", "?after=9007199254740993"}) {
        auto bad = call("GET", path + q);
        EXPECT_EQ(bad.status, 400) << q;
        EXPECT_NE(bad.body.find("after"), std::string::npos) << q << ": " << bad.body;
    }
    // Past the last unit: an empty last page.
    json past = json::parse(call("GET", path + "?after=9007199254740992").body);
    EXPECT_TRUE(past["units"].empty());
    EXPECT_FALSE(past.contains("next_after"));
    EXPECT_EQ(call("GET", "/api/v1/projects/p-nothing/units?limit=3").status, 404);
}

// Projects and machines are listed in pages too, each page one query (the projects' figures are
// aggregates, so a listing reads no unit): every item once, in the order of the whole listing.
TEST_P(GridServerTest, ProjectsAndProvidersAreListedInPages) {
    for (int i = 0; i < 5; ++i)
        submit({{"width", 40}, {"height", 24}, {"spp", 1}, {"workunit", 8}});
    for (int i = 0; i < 3; ++i) register_provider(fmt::format("m{}", i));
    auto pages = [&](const std::string& path, const std::string& key, int limit, int* count) {
        std::vector<std::string> ids;
        std::string after;
        *count = 0;
        for (;;) {
            std::string at = fmt::format("{}?limit={}", path, limit);
            if (!after.empty()) at += "&after=" + after;
            auto r = call("GET", at);
            EXPECT_EQ(r.status, 200) << r.body;
            if (r.status != 200) break;
            json page = json::parse(r.body);
            ++*count;
            for (const json& x : page[key]) ids.push_back(x["id"].get<std::string>());
            if (!page.contains("next_after")) break;
            EXPECT_EQ(page[key].size(), size_t(limit));
            after = page["next_after"].get<std::string>();
            if (*count > 10) break;
        }
        return ids;
    };
    int count = 0;
    json whole = json::parse(call("GET", "/api/v1/projects").body)["projects"];
    ASSERT_EQ(whole.size(), 5u);
    std::vector<std::string> all;
    for (const json& p : whole) {
        all.push_back(p["id"].get<std::string>());
        EXPECT_EQ(p["units_total"].get<int64_t>(), 15) << p.dump();
        EXPECT_EQ(p["units_done"].get<int64_t>(), 0);
        EXPECT_EQ(p["units_pending"].get<int64_t>(), 0);
    }
    EXPECT_EQ(pages("/api/v1/projects", "projects", 2, &count), all);
    EXPECT_EQ(count, 3);  // 2 + 2 + 1
    std::vector<std::string> machines;
    const json listed = json::parse(call("GET", "/api/v1/providers").body);
    for (const json& m : listed["providers"]) machines.push_back(m["id"].get<std::string>());
    ASSERT_EQ(machines.size(), 3u);
    EXPECT_EQ(pages("/api/v1/providers", "providers", 1, &count), machines);
    EXPECT_EQ(count, 4);  // 1 + 1 + 1 and an empty last page
    for (const char* path : {"/api/v1/projects", "/api/v1/providers"}) {
        for (const char* q : {"?limit=0", "?limit=-3", "?limit=10001", "?limit=x", "?limit=NaN",
                              "?limit=99999999999999999999999"}) {
            auto bad = call("GET", std::string(path) + q);
            EXPECT_EQ(bad.status, 400) << path << q;
            EXPECT_NE(bad.body.find("limit"), std::string::npos) << bad.body;
        }
        auto gone = call("GET", std::string(path) + "?after=p-nothing");
        EXPECT_EQ(gone.status, 404) << path;
        EXPECT_NE(gone.body.find("after"), std::string::npos) << gone.body;
        // A cursor of 30 KB, or of SQL (' OR 1=1 --), is only an id that names nothing.
        for (const std::string& after :
             {std::string(30000, 'x'), std::string("%27%20OR%201%3D1%20--")}) {
            auto odd = call("GET", std::string(path) + "?after=" + after);
            EXPECT_EQ(odd.status, 404) << path << " " << odd.body.substr(0, 200);
        }
    }
}

// A huge project answers at once with its first units stored; the rest are added in batches
// off the request path, each unit once, in the order of the frame's tiles, while the first are
// already handed out.
TEST_P(GridServerTest, AHugeProjectsUnitsAreAddedInBatchesAfterItIsMade) {
    configure_ = [](ServerOptions& o) {
        o.distributor.max_units_per_project = 1'000'000;
        o.distributor.max_queued_units_per_client = 1'000'000;
    };
    start();
    const int kWidth = 64, kHeight = 80, kFrames = 2;  // in 8-px tiles: 10,240 units
    const int64_t kTotal = int64_t(kWidth) * kHeight * kFrames;
    json p = submit({{"width", 8 * kWidth},
                     {"height", 8 * kHeight},
                     {"spp", 1},
                     {"workunit", 8},
                     {"overlap", 0},
                     {"frame_first", 3},
                     {"frame_last", 3 + kFrames - 1}});
    ASSERT_TRUE(p.contains("id")) << p.dump();
    const std::string id = p["id"].get<std::string>();
    EXPECT_EQ(p["units_total"].get<int64_t>(), kTotal);
    EXPECT_GT(p["units_pending"].get<int64_t>(), 0);
    EXPECT_LE(p["units_pending"].get<int64_t>(), kTotal - Distributor::kUnitsInline);
    auto prov = register_provider("m");
    auto work =
        as_provider(prov, "POST", fmt::format("/api/v1/providers/{}/work?wait=0", prov.first));
    EXPECT_EQ(work.status, 200) << work.body;  // the first units are there at once
    for (int i = 0; i < 600 && project(id)["units_pending"].get<int64_t>() > 0; ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    json done = project(id);
    ASSERT_EQ(done["units_pending"].get<int64_t>(), 0) << done.dump();
    EXPECT_EQ(done["units_total"].get<int64_t>(), kTotal);
    std::vector<json> units;
    int64_t after = 0;
    for (;;) {
        json page = json::parse(
            call("GET", fmt::format("/api/v1/projects/{}/units?after={}", id, after)).body);
        for (json& u : page["units"]) units.push_back(std::move(u));
        if (!page.contains("next_after")) break;
        after = page["next_after"].get<int64_t>();
    }
    ASSERT_EQ(int64_t(units.size()), kTotal);
    int64_t last_id = 0, wrong = 0;
    for (int64_t k = 0; k < kTotal; ++k) {
        const json& u = units[size_t(k)];
        EXPECT_GT(u["id"].get<int64_t>(), last_id);
        last_id = u["id"].get<int64_t>();
        const int64_t t = k % (kWidth * kHeight);
        Region core = *region_from_json(u["core"], "core");
        const int x = 8 * int(t % kWidth), y = 8 * int(t / kWidth);
        Region expected{x, y, x + 8, y + 8};
        if (u["frame"].get<int>() != 3 + int(k / (kWidth * kHeight)) ||
            core.to_string() != expected.to_string())
            ++wrong;
    }
    EXPECT_EQ(wrong, 0);
}

// /health says which database the server runs on and that it answers.
TEST_P(GridServerTest, HealthNamesTheDatabaseAndWhetherItAnswers) {
    auto r = call("GET", "/api/v1/health");
    ASSERT_EQ(r.status, 200) << r.body;
    json h = json::parse(r.body);
    EXPECT_EQ(h["status"], "ok");
    EXPECT_EQ(h["database"]["engine"],
              GetParam() == test::StoreBackend::kPostgres ? "postgresql" : "sqlite");
    EXPECT_EQ(h["database"]["ok"], true);
    EXPECT_EQ(h["database"]["reconnects"], 0);
}

INSTANTIATE_TEST_SUITE_P(Sqlite, GridServerTest, ::testing::Values(test::StoreBackend::kSqlite));
INSTANTIATE_TEST_SUITE_P(Postgres, GridServerTest,
                         ::testing::Values(test::StoreBackend::kPostgres));

}  // namespace
}  // namespace yafrid
