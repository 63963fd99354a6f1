// The server's composition root (see grid_server.h).
#include "server/grid_server.h"

#include <spdlog/spdlog.h>

#include <boost/asio.hpp>
#include <chrono>
#include <mutex>
#include <optional>
#include <thread>

#include "grid/http_client.h"
#include "net/http_server.h"
#include "server/http/routes.h"
#include "util/hash.h"

namespace yafrid {

namespace fs = std::filesystem;

namespace {
int64_t system_now_ms() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
}
}  // namespace

struct GridServer::Impl {
    ServerOptions options;
    Metrics metrics;  // first: the store reports its latencies to it
    std::unique_ptr<Store> store;
    std::unique_ptr<Pool> pool;
    std::unique_ptr<FuzzyTuner> tuner;  // the Analyst's rule base
    std::unique_ptr<Distributor> distributor;
    std::unique_ptr<Accounts> accounts;
    std::unique_ptr<Groups> groups;
    std::unique_ptr<LiveUpdates> live;
    std::optional<WebAssets> web;
    RouteTable routes;
    // New projects' scenes are unpacked and parsed here, one at a time, off the io threads.
    boost::asio::thread_pool intake{1};
    HttpServer http;  // last: its handlers use everything above
    std::thread jobs;
    int port = 0;

    // The Distributor's timer: one asio timer, armed for the earliest time it asked for and at
    // least every tick (the clock may be a test's, which real time does not move).
    std::mutex timer_mutex;
    std::unique_ptr<boost::asio::steady_timer> timer;
    bool armed = false;
    int64_t armed_at = 0;

    static HttpServerOptions http_options(const ServerOptions& o) {
        HttpServerOptions h = o.http;
        h.threads = o.threads;
        return h;
    }

    explicit Impl(const ServerOptions& o) : options(o), http(http_options(o)) {
        if (!options.clock) options.clock = system_now_ms;
    }

    void arm(int64_t at_ms) {
        std::lock_guard<std::mutex> lock(timer_mutex);
        if (!timer || (armed && at_ms >= armed_at)) return;
        armed = true;
        armed_at = at_ms;
        int64_t delay =
            std::clamp<int64_t>(at_ms - options.clock(), 1, options.distributor.tick_ms);
        timer->expires_after(std::chrono::milliseconds(delay));
        timer->async_wait([this](const boost::system::error_code& ec) {
            if (ec) return;  // re-armed earlier, or stopping
            {
                std::lock_guard<std::mutex> l(timer_mutex);
                armed = false;
            }
            arm(distributor->tick());
        });
    }
};

HttpServerOptions default_http_options() {
    HttpServerOptions h;
    h.idle_timeout_seconds = 300;
    return h;
}

GridServer::GridServer() = default;
GridServer::~GridServer() { stop(); }

Result<std::unique_ptr<GridServer>> GridServer::create(const ServerOptions& options) {
    std::error_code ec;
    fs::create_directories(options.data_dir, ec);
    if (ec)
        return make_error(ErrorCode::kIo, "cannot create data folder {}: {}",
                          options.data_dir.string(), ec.message());
    bool tls = !options.tls.cert_chain.empty() || !options.tls.private_key.empty();
    if (tls && (options.tls.cert_chain.empty() || options.tls.private_key.empty()))
        return make_error(ErrorCode::kInvalidArgument,
                          "TLS needs both --tls-cert and --tls-key (one of them is missing)");
    if (!tls && !options.insecure && !is_loopback_host(options.host))
        return make_error(ErrorCode::kInvalidArgument,
                          "--listen {}: plain HTTP on an address other than loopback would send "
                          "passwords and tokens in the clear; give --tls-cert and --tls-key, or "
                          "--insecure (behind a TLS proxy, or on a trusted network)",
                          options.host);
    const std::string& min = options.distributor.min_provider_version;
    if (!min.empty() && !compare_versions(min, min))
        return make_error(ErrorCode::kInvalidArgument,
                          "--min-provider-version '{}': expected a version such as 0.2.0", min);
    std::unique_ptr<GridServer> s(new GridServer());
    s->impl_ = std::make_unique<Impl>(options);
    Impl& m = *s->impl_;
    auto store = options.database.empty() ? open_sqlite_store(options.data_dir / "store.db")
                                          : open_store(options.database);
    if (!store.ok()) return store.error();
    m.store = std::move(store.value());
    m.store->observe_latency(
        [&m](std::string_view op, double seconds) { m.metrics.observe_db(op, seconds); });
    m.pool = std::make_unique<Pool>(options.data_dir / "pool");
    auto tuner = options.rules.empty() ? FuzzyTuner::load_default()
                                       : FuzzyTuner::load(options.rules.string());
    if (!tuner.ok()) return tuner.error().with_context("the Analyst's rule base");
    m.tuner = std::move(tuner.value());
    DistributorContext context{*m.store,
                               *m.pool,
                               options.data_dir / "scenes",
                               *m.tuner,
                               m.options.clock,
                               [](size_t bytes) { return random_token(bytes); },
                               [&m](int64_t at) { m.arm(at); },
                               [&m] {
                                   if (m.live) m.live->changed();
                               }};
    m.distributor = std::make_unique<Distributor>(context, options.distributor);
    m.accounts = std::make_unique<Accounts>(*m.store, m.options.clock, options.accounts);
    m.groups = std::make_unique<Groups>(*m.store, *m.accounts, m.options.clock);
    m.live = std::make_unique<LiveUpdates>(*m.distributor, *m.groups, *m.accounts, options.live);
    auto web_dir = options.web.empty() ? WebAssets::default_path() : Result<fs::path>(options.web);
    auto web = web_dir.ok() ? WebAssets::load(*web_dir) : Result<WebAssets>(web_dir.error());
    if (web.ok()) {
        m.web.emplace(std::move(web.value()));
    } else if (!options.web.empty()) {
        return web.error().with_context("--web");
    } else {
        spdlog::warn("serving no web interface: {}", web.error().message);
    }
    RouteContext routes{*m.distributor,
                        *m.pool,
                        *m.accounts,
                        *m.groups,
                        [&m](std::function<void()> job) {
                            if (m.options.intake) return m.options.intake(std::move(job));
                            boost::asio::post(m.intake, std::move(job));
                        },
                        *m.live,
                        m.web ? &*m.web : nullptr,
                        &m.metrics};
    m.routes = server_routes(routes);
    m.routes.install(m.http, m.distributor->identifier(), *m.accounts,
                     BodyLimit{options.max_upload_bytes, "max-upload-bytes"}, &m.metrics);
    if (tls) {
        if (auto st = m.http.use_tls(options.tls); !st.ok()) return st.error();
    }
    return s;
}

Result<int> GridServer::start() {
    Impl& m = *impl_;
    auto port = m.http.listen(m.options.host, m.options.port);
    if (!port.ok()) return port.error();
    m.port = *port;
    m.distributor->hear_other_servers();
    m.distributor->recover();  // compositions and plans a restart interrupted
    m.jobs = std::thread([&m] { m.distributor->run_background(); });
    if (m.options.timers) {
        {
            std::lock_guard<std::mutex> lock(m.timer_mutex);
            m.timer = std::make_unique<boost::asio::steady_timer>(m.http.io());
        }
        m.arm(m.distributor->tick());
    }
    m.http.start();
    return m.port;
}

void GridServer::stop() {
    if (!impl_) return;
    Impl& m = *impl_;
    // A submission being parsed finishes, and its client gets the answer, before anything stops;
    // queued ones are dropped unanswered (their connections then close): nothing of theirs was
    // stored yet.
    m.intake.stop();
    m.intake.join();
    if (m.distributor) m.distributor->stop();
    if (m.live) m.live->stop();
    m.http.stop();
    if (m.jobs.joinable()) m.jobs.join();
}

int GridServer::port() const { return impl_->port; }
bool GridServer::tls() const { return impl_->http.tls(); }
const RouteTable& GridServer::route_table() const { return impl_->routes; }
Distributor& GridServer::distributor() { return *impl_->distributor; }
Accounts& GridServer::accounts() { return *impl_->accounts; }

}  // namespace yafrid
