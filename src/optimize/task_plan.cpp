// MAgArRO's task plan.
#include "optimize/task_plan.h"

#include <algorithm>
#include <cmath>

#include "util/check.h"

namespace yafrid {

ImportanceMap importance_map_from_analysis(const Image& analysis) {
    ImportanceMap map(analysis.width(), analysis.height());
    for (int y = 0; y < map.height(); ++y)
        for (int x = 0; x < map.width(); ++x) map.at(x, y) = analysis.at(x, y).x;
    return map;
}

namespace {
bool share_an_edge(const Region& a, const Region& b) {
    bool side = (a.x1 == b.x0 || b.x1 == a.x0) && a.y0 < b.y1 && b.y0 < a.y1;
    bool top = (a.y1 == b.y0 || b.y1 == a.y0) && a.x0 < b.x1 && b.x0 < a.x1;
    return side || top;
}
}  // namespace

double cost_factor(double rays_per_path, const TaskParams& user, const TaskParams& tuned) {
    double bounces = std::max(1.0, rays_per_path / (1.0 + user.light_samples));
    double tuned_bounces = std::min(bounces, double(std::max(1, tuned.max_depth)));
    auto per_bounce = [](int light_samples) { return 1.0 + kLightSampleCost * light_samples; };
    return (tuned_bounces * per_bounce(tuned.light_samples)) /
           (bounces * per_bounce(user.light_samples));
}

int blend_band(const std::vector<PlannedTask>& tasks, size_t i, int overlap) {
    const PlannedTask& t = tasks[i];
    for (size_t j = 0; j < tasks.size(); ++j)
        if (j != i && !(tasks[j].params == t.params) && share_an_edge(tasks[j].core, t.core))
            return std::max(1, int(std::lround(t.band01 * std::max(overlap, 4))));
    return 0;
}

void allocate_samples(std::vector<PlannedTask>& tasks, const std::vector<double>& noise,
                      const std::vector<double>& cost, int user_spp) {
    YAFRID_CHECK(noise.size() == tasks.size() && cost.size() == tasks.size());
    const double lo = std::max(1.0, user_spp / kSampleRatio), hi = user_spp * kSampleRatio;
    // The unclamped share of each task, √(σ² / c) per pixel (the sums' pixel counts cancel).
    std::vector<double> share(tasks.size(), 0.0);
    double budget = 0;
    bool any_noise = false;
    for (size_t i = 0; i < tasks.size(); ++i) {
        tasks[i].spp = user_spp;
        if (!(cost[i] > 0)) continue;
        budget += user_spp * cost[i];
        share[i] = std::sqrt(std::max(0.0, noise[i]) / cost[i]);
        any_noise = any_noise || share[i] > 0;
    }
    if (!any_noise || !(budget > 0)) return;
    auto spent = [&](double lambda) {
        double total = 0;
        for (size_t i = 0; i < tasks.size(); ++i)
            if (cost[i] > 0) total += std::clamp(lambda * share[i], lo, hi) * cost[i];
        return total;
    };
    // spent() grows with lambda from lo's cost to hi's, and the budget lies between: bisection.
    double a = 0, b = 1;
    while (spent(b) < budget && b < 1e300) b *= 2;
    for (int k = 0; k < 200 && b - a > 1e-12 * b; ++k) {
        double m = 0.5 * (a + b);
        (spent(m) < budget ? a : b) = m;
    }
    for (size_t i = 0; i < tasks.size(); ++i)
        if (cost[i] > 0) tasks[i].spp = int(std::lround(std::clamp(b * share[i], lo, hi)));
}

FrameCosts::FrameCosts(const Image& analysis, int analysis_spp, int width, int height, int spp,
                       const TaskParams& user, PixelFilter filter)
    : spp_(spp), analysis_spp_(analysis_spp), user_(user), filter_(filter) {
    ImportanceMap micros(analysis.width(), analysis.height()), rays(micros), noise(micros);
    for (int y = 0; y < micros.height(); ++y) {
        for (int x = 0; x < micros.width(); ++x) {
            micros.at(x, y) = analysis.at(x, y).x;
            rays.at(x, y) = analysis.at(x, y).y;
            noise.at(x, y) = analysis.at(x, y).z;
        }
    }
    // resized() keeps the totals: each analysis pixel's figures are spread over its frame pixels.
    micros_ = micros.resized(width, height);
    rays_ = rays.resized(width, height);
    noise_ = noise.resized(width, height);
    micros_.build_summed_table();
    rays_.build_summed_table();
    noise_.build_summed_table();
    pixel_ratio_ = double(width) * height / (double(analysis.width()) * analysis.height());
}

double FrameCosts::rays_per_path(const Region& r) const {
    double paths = double(r.area()) / pixel_ratio_ * analysis_spp_;
    return paths > 0 ? rays_.sum(r) / paths : 0.0;
}

double FrameCosts::cpu_seconds(const Region& r, const TaskParams& params, int spp,
                               bool ring) const {
    double sample_ratio = double(spp > 0 ? spp : spp_) / analysis_spp_;
    const Region traced = ring ? traced_region(r, micros_.width(), micros_.height(), filter_) : r;
    return micros_.sum(traced) * 1e-6 * sample_ratio * pixel_ratio_ *
           cost_factor(rays_per_path(r), user_, params);
}

void allocate_samples(std::vector<PlannedTask>& tasks, const FrameCosts& costs,
                      OptimizationLevel level, int user_spp) {
    if (level == OptimizationLevel::kNone) return;
    std::vector<double> noise, cost;
    for (const PlannedTask& t : tasks) {
        noise.push_back(costs.noise(t.core));
        cost.push_back(costs.cpu_seconds(t.core, t.params, 1));
    }
    allocate_samples(tasks, noise, cost, user_spp);
}

std::vector<PlannedTask> plan_tasks(const ImportanceMap& map, int width, int height,
                                    const FuzzyTuner& tuner, OptimizationLevel level,
                                    const TaskParams& user, const PartitionOptions& options) {
    std::vector<Zone> zones = partition(map, options, 3);
    double cmin = 1e300, cmax = 0, amin = 1e300, amax = 0;
    for (const Zone& z : zones) {
        cmin = std::min(cmin, z.complexity);
        cmax = std::max(cmax, z.complexity);
        amin = std::min(amin, double(z.region.area()));
        amax = std::max(amax, double(z.region.area()));
    }
    auto to_frame = [](int v, int map_size, int frame_size) {
        return v >= map_size ? frame_size
                             : std::min(frame_size, int(int64_t(v) * frame_size / map_size));
    };
    // Nd: each zone's largest complexity difference to a zone it shares an edge with.
    std::vector<double> neighbours(zones.size(), 0.0);
    for (size_t i = 0; i < zones.size(); ++i)
        for (size_t j = 0; j < zones.size(); ++j)
            if (i != j && share_an_edge(zones[i].region, zones[j].region))
                neighbours[i] =
                    std::max(neighbours[i], std::abs(zones[i].complexity - zones[j].complexity));
    std::vector<PlannedTask> tasks;
    for (size_t zi = 0; zi < zones.size(); ++zi) {
        const Zone& z = zones[zi];
        PlannedTask t;
        t.core = Region{
            to_frame(z.region.x0, map.width(), width), to_frame(z.region.y0, map.height(), height),
            to_frame(z.region.x1, map.width(), width), to_frame(z.region.y1, map.height(), height)};
        if (t.core.empty()) continue;
        t.complexity01 = cmax > cmin ? (z.complexity - cmin) / (cmax - cmin) : 0.5;
        t.size01 = amax > amin ? (double(z.region.area()) - amin) / (amax - amin) : 0.5;
        t.neighbours01 = cmax > cmin ? neighbours[zi] / (cmax - cmin) : 0.0;
        t.params = tuner.tune(t.complexity01, t.size01, level, user);
        t.band01 =
            tuner.fractions(t.complexity01, t.size01, level, t.neighbours01).interpolation_band;
        tasks.push_back(t);
    }
    return tasks;
}

}  // namespace yafrid
