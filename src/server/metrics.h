// The server's figures in the Prometheus text format (GET /metrics): latency histograms of the
// HTTP routes and of the store's operations, kept as they happen (prometheus-cpp's core library),
// and the levels and counts read when Prometheus scrapes (units and providers by state, leases,
// results, validation, the pool).
#pragma once

#include <prometheus/family.h>
#include <prometheus/histogram.h>
#include <prometheus/metric_family.h>
#include <prometheus/registry.h>

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace yafrid {

class Metrics {
  public:
    Metrics();
    // One answered request of the route "METHOD /path/{pattern}" (its pattern, not its path: the
    // label set stays bounded); long polls count the time they waited.
    void observe_request(const std::string& route, double seconds);
    // One store operation (its name), waiting for the connection included.
    void observe_db(std::string_view op, double seconds);
    // Everything in the text format (version 0.0.4), `now` (the figures read at scrape) first.
    std::string scrape(std::vector<prometheus::MetricFamily> now) const;

  private:
    prometheus::Histogram& histogram(prometheus::Family<prometheus::Histogram>& family,
                                     std::map<std::string, prometheus::Histogram*, std::less<>>& by,
                                     const char* label, std::string_view value);

    std::shared_ptr<prometheus::Registry> registry_;
    prometheus::Family<prometheus::Histogram>& http_;
    prometheus::Family<prometheus::Histogram>& db_;
    std::mutex mu_;  // guards the maps (the histograms are thread-safe themselves)
    std::map<std::string, prometheus::Histogram*, std::less<>> http_by_route_, db_by_op_;
};

// Building the scrape's own families.
prometheus::MetricFamily gauge_family(std::string name, std::string help);
prometheus::MetricFamily counter_family(std::string name, std::string help);
// Adds one sample with the given labels ({name, value} pairs) to `family`.
void add_sample(prometheus::MetricFamily& family, double value,
                std::vector<prometheus::ClientMetric::Label> labels = {});

}  // namespace yafrid
