// Metrics: prometheus-cpp's histograms and text serializer.
#include "server/metrics.h"

#include <prometheus/text_serializer.h>

#include <sstream>

namespace yafrid {

namespace {

// Seconds: from a cached lookup (0.5 ms) to a long poll's end (tens of seconds).
const prometheus::Histogram::BucketBoundaries& latency_buckets() {
    static const prometheus::Histogram::BucketBoundaries b = {
        0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60};
    return b;
}

}  // namespace

Metrics::Metrics()
    : registry_(std::make_shared<prometheus::Registry>()),
      http_(prometheus::BuildHistogram()
                .Name("yafrid_http_request_duration_seconds")
                .Help("Time from a request's arrival to its answer, by route (long polls "
                      "included)")
                .Register(*registry_)),
      db_(prometheus::BuildHistogram()
              .Name("yafrid_db_operation_duration_seconds")
              .Help("Time of one store operation, by operation (waiting for the connection "
                    "included)")
              .Register(*registry_)) {}

prometheus::Histogram& Metrics::histogram(
    prometheus::Family<prometheus::Histogram>& family,
    std::map<std::string, prometheus::Histogram*, std::less<>>& by, const char* label,
    std::string_view value) {
    std::lock_guard lock(mu_);
    auto it = by.find(value);
    if (it != by.end()) return *it->second;
    prometheus::Histogram& h = family.Add({{label, std::string(value)}}, latency_buckets());
    by.emplace(std::string(value), &h);
    return h;
}

void Metrics::observe_request(const std::string& route, double seconds) {
    histogram(http_, http_by_route_, "route", route).Observe(seconds);
}

void Metrics::observe_db(std::string_view op, double seconds) {
    histogram(db_, db_by_op_, "op", op).Observe(seconds);
}

std::string Metrics::scrape(std::vector<prometheus::MetricFamily> now) const {
    std::vector<prometheus::MetricFamily> kept = registry_->Collect();
    now.insert(now.end(), std::make_move_iterator(kept.begin()),
               std::make_move_iterator(kept.end()));
    std::ostringstream out;
    prometheus::TextSerializer().Serialize(out, now);
    return out.str();
}

prometheus::MetricFamily gauge_family(std::string name, std::string help) {
    return prometheus::MetricFamily{
        std::move(name), std::move(help), prometheus::MetricType::Gauge, {}};
}

prometheus::MetricFamily counter_family(std::string name, std::string help) {
    return prometheus::MetricFamily{
        std::move(name), std::move(help), prometheus::MetricType::Counter, {}};
}

void add_sample(prometheus::MetricFamily& family, double value,
                std::vector<prometheus::ClientMetric::Label> labels) {
    prometheus::ClientMetric m;
    m.label = std::move(labels);
    if (family.type == prometheus::MetricType::Counter)
        m.counter.value = value;
    else
        m.gauge.value = value;
    family.metric.push_back(std::move(m));
}

}  // namespace yafrid
