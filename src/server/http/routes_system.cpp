// Routes: health and the Statistics module's system figures.
#include <spdlog/spdlog.h>

#include <chrono>
#include <memory>
#include <mutex>

#include "server/http/codecs.h"
#include "server/http/routes.h"

namespace yafrid {

namespace {

// The pool's size. Counting walks the folder: a pool that takes more than 10 ms to count is
// counted at most every 30 s.
class PoolSize {
  public:
    explicit PoolSize(Pool& pool) : pool_(pool) {}
    std::pair<uint64_t, uint64_t> blobs_and_bytes() {
        std::lock_guard lock(mu_);
        const auto now = std::chrono::steady_clock::now();
        if (!counted_ || !slow_ || now - at_ > std::chrono::seconds(30)) {
            blobs_ = bytes_ = 0;
            for (const Pool::Entry& e : pool_.list()) {
                ++blobs_;
                bytes_ += e.bytes;
            }
            at_ = std::chrono::steady_clock::now();
            slow_ = at_ - now > std::chrono::milliseconds(10);
            counted_ = true;
        }
        return {blobs_, bytes_};
    }

  private:
    Pool& pool_;
    std::mutex mu_;
    bool counted_ = false, slow_ = false;
    std::chrono::steady_clock::time_point at_;
    uint64_t blobs_ = 0, bytes_ = 0;
};

// The figures read at scrape: levels from the store (every server's), counts of this server.
Result<std::vector<prometheus::MetricFamily>> scrape_figures(Distributor& d, PoolSize& pool) {
    auto stats = d.statistics().system();
    if (!stats.ok()) return stats.error();
    const SystemStats& s = *stats;
    std::vector<prometheus::MetricFamily> out;
    auto by_state = [&](const char* name, const char* help,
                        std::vector<std::pair<const char*, double>> states) {
        auto f = gauge_family(name, help);
        for (const auto& [state, n] : states) add_sample(f, n, {{"state", state}});
        out.push_back(std::move(f));
    };
    by_state("yafrid_units", "Work units by state (every server's)",
             {{"queued", s.units_queued},
              {"leased", s.units_leased},
              {"done", double(s.units_done)},
              {"failed", double(s.units_failed)}});
    by_state("yafrid_projects", "Projects by state",
             {{"queued", s.projects_queued},
              {"rendering", s.projects_rendering},
              {"done", s.projects_done},
              {"failed", s.projects_failed}});
    by_state("yafrid_providers", "Provider machines by state (online: heard from recently)",
             {{"busy", s.providers_busy},
              {"idle", s.providers_online - s.providers_busy},
              {"offline", s.providers_total - s.providers_online}});
    auto gauge = [&](const char* name, const char* help, double v) {
        auto f = gauge_family(name, help);
        add_sample(f, v);
        out.push_back(std::move(f));
    };
    auto counter = [&](const char* name, const char* help, double v) {
        auto f = counter_family(name, help);
        add_sample(f, v);
        out.push_back(std::move(f));
    };
    gauge("yafrid_queue_length", "Work units waiting for a provider", s.units_queued);
    gauge("yafrid_long_polls_waiting", "Providers and agents waiting on this server for work",
          double(d.waiting()));
    const Distributor::Counters c = d.counters();
    counter("yafrid_leases_granted_total", "Units leased to providers by this server",
            double(c.leases));
    counter("yafrid_leases_expired_total", "Leases this server took back from silent providers",
            double(c.expiries));
    auto results = counter_family("yafrid_results_total", "Results this server took, by outcome");
    add_sample(results, double(c.accepted), {{"outcome", "accepted"}});
    add_sample(results, double(c.duplicates), {{"outcome", "duplicate"}});
    add_sample(results, double(c.awaiting_copy), {{"outcome", "awaiting_copy"}});
    out.push_back(std::move(results));
    counter("yafrid_unit_failures_total", "Units providers reported failed to this server",
            double(c.failures));
    counter("yafrid_validation_comparisons_total",
            "Results compared with another provider's copy (every server's)",
            double(s.units_validated));
    counter("yafrid_validation_disagreements_total", "Copies that disagreed (every server's)",
            double(s.validation_failures));
    const auto [blobs, bytes] = pool.blobs_and_bytes();
    gauge("yafrid_pool_blobs", "Blobs in the file pool (a large pool's, at most 30 s old)",
          double(blobs));
    gauge("yafrid_pool_bytes", "Bytes in the file pool (a large pool's, at most 30 s old)",
          double(bytes));
    const StoreHealth h = d.store_health();
    auto up = gauge_family("yafrid_database_up", "1 while the database answers");
    add_sample(up, h.ok ? 1 : 0, {{"engine", h.engine}});
    out.push_back(std::move(up));
    counter("yafrid_database_reconnects_total",
            "Lost database connections opened again since the start", double(h.reconnects));
    return out;
}

}  // namespace

void add_system_routes(RouteTable& table, Distributor& d, Pool& pool, Metrics* metrics) {
    if (metrics) {
        // Prometheus' text format, for an administrator's token (a scrape configuration's
        // `authorization: {credentials_file: ...}`): the figures are no one else's business.
        auto size = std::make_shared<PoolSize>(pool);
        table.add("GET", "/metrics", Access::kAdministrator, [&d, metrics, size](Call& call) {
            auto now = scrape_figures(d, *size);
            if (!now.ok()) return call.respond(HttpResponse::from_error(now.error()));
            HttpResponse r;
            r.status = 200;
            r.content_type = "text/plain; version=0.0.4; charset=utf-8";
            r.body = metrics->scrape(std::move(*now));
            call.respond(std::move(r));
        });
    }
    // Up, and whether its database answers: 503 while it does not (a lost PostgreSQL connection
    // is being opened again), so that a load balancer sends the providers to another server.
    table.add("GET", "/api/v1/health", Access::kPublic, [&d](Call& call) {
        const StoreHealth h = d.store_health();
        json database{{"engine", h.engine}, {"ok", h.ok}, {"reconnects", h.reconnects}};
        if (!h.ok) {
            // The details (hosts, paths) are for the log, not for anyone who asks.
            spdlog::warn("health: the database does not answer: {}", h.error);
            database["error"] = "the database does not answer";
        }
        HttpResponse r = ok_json({{"status", h.ok ? "ok" : "degraded"}, {"database", database}});
        if (!h.ok) r.status = 503;
        call.respond(std::move(r));
    });
    table.add("GET", "/api/v1/system", Access::kUser,
              [&d](Call& call) { reply(call, d.statistics().system()); });
    // The figures over time: a sample every stats interval, the last ?minutes= (default 60).
    table.add("GET", "/api/v1/system/history", Access::kUser, [&d](Call& call) {
        auto minutes = query_integer(call.request, "minutes", 1, 7 * 24 * 60, 60);
        if (!minutes.ok()) return call.respond(HttpResponse::from_error(minutes.error()));
        auto h = d.statistics().history(d.now() - *minutes * 60000, 10000);
        if (!h.ok()) return call.respond(HttpResponse::from_error(h.error()));
        json samples = json::array();
        for (const StatsSample& x : *h) samples.push_back(to_json(x));
        call.respond(
            ok_json({{"interval_ms", d.settings().stats_interval_ms}, {"samples", samples}}));
    });
}

}  // namespace yafrid
