// MAgArRO's task plan.
#include "optimize/task_plan.h"

#include <algorithm>
#include <cmath>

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
