// One trace through the simulator and through the real server path (HTTP on loopback to a
// GridServer, whose routes call the same Distributor), on the same clock: the same decisions —
// which unit goes to which provider, and when. The simulator has no scheduling logic of its own.
#include <gtest/gtest.h>

#include <atomic>
#include <map>

#include "grid/http_client.h"
#include "server/grid_server.h"
#include "sim/simulate.h"
#include "util/hash.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

// The simulator's actions, replayed over HTTP against a server whose clock is the action's time
// and whose timers run exactly when the simulator's did.
class Replay {
  public:
    explicit Replay(const fs::path& dir) : dir_(dir) {}

    Status start(const SimOptions& o) {
        ServerOptions so;
        so.data_dir = dir_;
        so.port = 0;
        so.distributor.lease_seconds = o.lease_seconds;
        so.distributor.poll_seconds = o.poll_seconds;
        so.distributor.bid_window_ms = o.bid_window_ms;
        so.distributor.validate_first = 0;  // as the simulator's Distributor
        so.distributor.validate_fraction = 0;
        so.clock = [this] { return now_ms_.load(); };
        so.timers = false;
        auto s = GridServer::create(so);
        if (!s.ok()) return s.error();
        server_ = std::move(s.value());
        auto port = server_->start();
        if (!port.ok()) return port.error();
        url_ = fmt::format("http://127.0.0.1:{}", *port);
        // Uploads and registrations go as an administrator (a client and a provider account).
        auto admin = server_->accounts().create_user("admin", Role::kAdministrator, "");
        if (!admin.ok()) return admin.error();
        auto token = server_->accounts().issue_token(admin->id, "replay");
        if (!token.ok()) return token.error();
        admin_token_ = token->token;
        return {};
    }
    void stop() {
        if (server_) server_->stop();
    }

    // The same project as the simulator's, with the same units (the Distributor's own call: the
    // decisions under test are the providers' requests, made over HTTP).
    Status submit(const std::vector<SimTask>& tasks, bool auction) {
        SimProject project = sim_project(tasks, auction);
        HttpClient c(url_);
        c.set_bearer_token(admin_token_);
        auto up = c.request("PUT", "/api/v1/blobs/" + project.record.manifest_hash,
                            project.manifest, "application/octet-stream");
        if (!up.ok()) return up.error();
        return server_->distributor().add_project(project.record, project.units);
    }

    Status run(const std::vector<SimAction>& actions) {
        for (const SimAction& a : actions) {
            now_ms_ = a.t_ms;
            YAFRID_TRY(apply(a));
        }
        return {};
    }

    std::vector<SimDecision> decisions;

  private:
    std::string admin_token_;
    struct Provider {
        std::string id, token, lease;
        int64_t unit = 0;
    };

    Result<ClientResponse> as(Provider& p, const std::string& method, const std::string& path,
                              const std::string& body, const std::string& type,
                              std::map<std::string, std::string> headers = {}) {
        HttpClient c(url_);
        c.set_bearer_token(p.token);
        headers["X-Provider-Id"] = p.id;
        return c.request(method, path, body, type, headers);
    }

    Status apply(const SimAction& a) {
        Provider& p = providers_[a.provider];
        std::string base = "/api/v1/providers/" + p.id;
        switch (a.kind) {
            case SimAction::kRegister: {
                HttpClient c(url_);
                c.set_bearer_token(admin_token_);
                json body = to_json(ProviderRegistration{a.provider, 1, a.speed, bids_, ""});
                auto r = c.request("POST", "/api/v1/providers", body.dump(), "application/json");
                if (!r.ok()) return r.error();
                json j = json::parse(r->body);
                p.id = j["id"];
                p.token = j["token"];
                return {};
            }
            case SimAction::kRequestWork: {
                auto r = as(p, "POST", base + "/work?wait=0", "{}", "application/json");
                if (!r.ok()) return r.error();
                if (r->status == 204) return {};
                auto w = work_assignment_from_json(json::parse(r->body));
                if (!w.ok()) return w.error();
                p.unit = w->unit_id;
                p.lease = w->lease;
                decisions.push_back(SimDecision{a.t_ms, a.provider, w->unit_id});
                return {};
            }
            case SimAction::kComplete: {
                auto u = server_->distributor().project("sim");
                if (!u.ok()) return u.error();
                Region region;
                for (const UnitRecord& unit : u->units)
                    if (unit.id == a.unit_id) region = unit.region;
                std::string bytes = encode_tile(Image(region.width(), region.height()));
                auto r = as(p, "PUT", fmt::format("/api/v1/units/{}/result", a.unit_id), bytes,
                            "application/octet-stream",
                            {{"X-Checksum", sha256_hex(bytes)},
                             {"X-Render-Seconds", fmt::format("{:.6f}", a.render_s)}});
                if (!r.ok()) return r.error();
                p.unit = 0;
                return {};
            }
            case SimAction::kHeartbeat: {
                json body = json::object();
                if (p.unit) body = {{"unit_id", p.unit}, {"lease", p.lease}};
                auto r = as(p, "POST", base + "/heartbeat", body.dump(), "application/json");
                return r.ok() ? Status() : Status(r.error());
            }
            case SimAction::kLeave: {
                auto r = as(p, "POST", base + "/leave", "{}", "application/json");
                return r.ok() ? Status() : Status(r.error());
            }
            case SimAction::kTick:
                server_->distributor().tick();
                return {};
            case SimAction::kCall: {
                auto r = as(p, "POST", base + "/cfp?wait=0", "{}", "application/json");
                return r.ok() ? Status() : Status(r.error());
            }
            case SimAction::kBid: {
                json bids = json::array();
                for (const Bid& b : a.bids.bids)
                    bids.push_back({{"unit_id", b.unit_id}, {"duration_s", b.duration_s}});
                json body = {{"round", a.bids.round}, {"ready_s", a.bids.ready_s}, {"bids", bids}};
                auto r = as(p, "POST", base + "/bids", body.dump(), "application/json");
                return r.ok() ? Status() : Status(r.error());
            }
        }
        return {};
    }

  public:
    bool bids_ = false;

  private:
    fs::path dir_;
    std::atomic<int64_t> now_ms_{0};
    std::unique_ptr<GridServer> server_;
    std::string url_;
    std::map<std::string, Provider> providers_;
};

struct TempDir {
    fs::path path = fs::temp_directory_path() / ("yafrid-replay-test-" + random_token(6));
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
};

// Tiles of a 96x32 frame with uneven costs.
std::vector<SimTask> uneven_tasks() {
    const double works[] = {3, 1, 2, 1, 1, 2, 4, 1, 1, 2, 1, 3};
    std::vector<SimTask> tasks;
    for (int i = 0; i < 12; ++i) {
        SimTask t;
        t.core = t.region =
            Region{(i % 6) * 16, (i / 6) * 16, (i % 6) * 16 + 16, (i / 6) * 16 + 16};
        t.work = t.estimated_work = works[i];
        tasks.push_back(t);
    }
    return tasks;
}

void expect_same_decisions(bool auction) {
    SimOptions o;
    o.latency_s = 0.01;
    o.bandwidth_bytes_s = 1e15;
    o.poll_seconds = 0;  // every request is answered at once, so the replay needs no threads
    o.auction = auction;
    o.record_actions = true;
    SimProvider late{"late", 1.0};
    late.join_s = 1.3;
    std::vector<SimProvider> providers = {{"slow", 1.0}, {"fast", 3.0}, late};
    auto sim = simulate(uneven_tasks(), providers, o);
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    ASSERT_EQ(sim->decisions.size(), 12u);
    std::set<std::string> who;
    for (const SimDecision& d : sim->decisions) who.insert(d.provider);
    EXPECT_EQ(who.size(), 3u);  // every provider took part, the late one too
    if (auction) {
        EXPECT_GE(sim->rounds, 3);  // the tasks went by auction
    }

    TempDir dir;
    Replay replay(dir.path);
    replay.bids_ = auction;
    ASSERT_TRUE(replay.start(o).ok());
    ASSERT_TRUE(replay.submit(uneven_tasks(), auction).ok());
    Status st = replay.run(sim->actions);
    replay.stop();
    ASSERT_TRUE(st.ok()) << st.error().message;
    ASSERT_EQ(replay.decisions.size(), sim->decisions.size());
    for (size_t i = 0; i < sim->decisions.size(); ++i)
        EXPECT_EQ(replay.decisions[i], sim->decisions[i])
            << "decision " << i << ": server " << replay.decisions[i].provider << " unit "
            << replay.decisions[i].unit_id << " at " << replay.decisions[i].t_ms
            << " ms, simulator " << sim->decisions[i].provider << " unit "
            << sim->decisions[i].unit_id << " at " << sim->decisions[i].t_ms << " ms";
}

TEST(ReplayTest, ServerOverHttpMakesTheSimulatorsQueueDecisions) { expect_same_decisions(false); }

TEST(ReplayTest, ServerOverHttpMakesTheSimulatorsAuctionDecisions) { expect_same_decisions(true); }

}  // namespace
}  // namespace yafrid
