// MAgArRO's Analyst on the server (see analyst.h).
#include "server/analyst.h"

#include <algorithm>
#include <cmath>

#include "optimize/task_plan.h"
#include "server/sched/blackboard.h"

namespace yafrid {

ProjectSettings analysis_settings(const ProjectSettings& project) {
    ProjectSettings a = project;
    a.width = std::max(1, project.width / kAnalysisScale);
    a.height = std::max(1, project.height / kAnalysisScale);
    a.spp = kAnalysisSpp;
    a.frame_last = a.frame_first;
    a.photons = 0;
    return a;
}

double photon_pass_work(const ProjectSettings& s) {
    return s.photons > 0 ? double(s.photons) * kPhotonWork * 1e-6 : 0;
}

UnitRecord analysis_unit(const std::string& project_id, const ProjectSettings& project) {
    ProjectSettings a = analysis_settings(project);
    UnitRecord u;
    u.project_id = project_id;
    u.frame = project.frame_first;
    u.region = u.core = Region{0, 0, a.width, a.height};
    u.kind = UnitKind::kAnalysis;
    u.scheduling = Scheduling::kQueue;
    return u;
}

Result<AnalystPlan> plan_from_analysis(const std::string& project_id, const ProjectSettings& s,
                                       const Image& analysis, const FuzzyTuner& tuner,
                                       double per_thread_speed, const std::vector<double>& speeds) {
    ProjectSettings a = analysis_settings(s);
    if (analysis.width() != a.width || analysis.height() != a.height) {
        return make_error(ErrorCode::kInvalidArgument, "analysis result is {}x{}, expected {}x{}",
                          analysis.width(), analysis.height(), a.width, a.height);
    }
    auto level = parse_optimization_level(s.optimization);
    if (!level.ok()) return level.error();
    ImportanceMap map = importance_map_from_analysis(analysis);
    TaskParams user{s.light_samples, s.max_depth};
    PartitionOptions po;
    po.min_tasks = kTasksPerProvider * int(speeds.size());
    std::vector<PlannedTask> tasks = plan_tasks(map, s.width, s.height, tuner, *level, user, po);

    // Costs at frame resolution: microseconds (R) and rays (G), totals kept by the resampling.
    ImportanceMap rays(analysis.width(), analysis.height());
    for (int y = 0; y < rays.height(); ++y)
        for (int x = 0; x < rays.width(); ++x) rays.at(x, y) = analysis.at(x, y).y;
    ImportanceMap micros = map.resized(s.width, s.height);
    ImportanceMap frame_rays = rays.resized(s.width, s.height);
    micros.build_summed_table();
    frame_rays.build_summed_table();
    double sample_ratio = double(s.spp) / a.spp;
    double pixel_ratio = double(s.width) * s.height / (double(a.width) * a.height);

    // Each zone is cut into pieces of its parameters when the providers online need more tasks
    // than there are zones (the partition's zones stop at half its minimum size).
    std::vector<Region> cores;
    for (const PlannedTask& t : tasks) cores.push_back(t.core);
    const std::vector<Piece> pieces =
        split_for_agents(micros, cores, size_t(kPiecesPerProvider) * speeds.size());
    std::vector<int> bands;
    for (size_t i = 0; i < tasks.size(); ++i) bands.push_back(blend_band(tasks, i, s.overlap));

    AnalystPlan plan;
    std::vector<UnitRecord> frame_units;
    std::vector<double> works;
    for (const Piece& piece : pieces) {
        const PlannedTask& t = tasks[piece.zone];
        // Tasks whose parameters differ from a neighbour's get the rules' blend band; with
        // equal parameters the pixels agree and none is needed. A piece has it only on the sides
        // it shares with its zone's edge: inside the zone its neighbours are of its parameters.
        const int band = bands[piece.zone];
        UnitRecord u;
        u.project_id = project_id;
        u.core = piece.region;
        u.region = u.core;
        if (u.core.x0 == t.core.x0) u.region.x0 = std::max(u.core.x0 - band, 0);
        if (u.core.y0 == t.core.y0) u.region.y0 = std::max(u.core.y0 - band, 0);
        if (u.core.x1 == t.core.x1) u.region.x1 = std::min(u.core.x1 + band, s.width);
        if (u.core.y1 == t.core.y1) u.region.y1 = std::min(u.core.y1 + band, s.height);
        u.kind = UnitKind::kRender;
        u.scheduling = Scheduling::kAuction;
        // The map's pixels stand for pixel_ratio frame pixels each; resized() spread them.
        double cpu = micros.sum(u.region) * 1e-6 * sample_ratio * pixel_ratio;
        double paths = double(u.region.area()) / pixel_ratio * a.spp;
        double rays_per_path = paths > 0 ? frame_rays.sum(u.region) / paths : 0;
        cpu *= cost_factor(rays_per_path, user, t.params);
        u.work = cpu * per_thread_speed;
        u.params.light_samples = t.params.light_samples;
        u.params.max_depth = t.params.max_depth;
        TaskTuning tuning;
        tuning.level = s.optimization;
        tuning.complexity = t.complexity01;
        tuning.size = t.size01;
        tuning.neighbours = t.neighbours01;
        tuning.user_light_samples = s.light_samples;
        tuning.user_max_depth = s.max_depth;
        // An agent's own rules may retune a task only where a blend band hides the seam: a
        // piece with a side inside its zone has none there, so it keeps the zone's parameters.
        const bool whole_zone = u.core == t.core;
        tuning.band = whole_zone ? band : 0;
        tuning.rays_per_path = rays_per_path;
        tuning.predicted_cpu_seconds = cpu;
        u.params.tuning = tuning;
        plan.predicted_cpu_seconds += cpu;
        works.push_back(u.work);
        frame_units.push_back(std::move(u));
    }
    int frames = s.frame_last - s.frame_first + 1;
    plan.predicted_cpu_seconds *= frames;
    std::vector<double> all_works;
    for (int frame = s.frame_first; frame <= s.frame_last; ++frame) {
        for (UnitRecord u : frame_units) {
            u.frame = frame;
            plan.units.push_back(std::move(u));
        }
        all_works.insert(all_works.end(), works.begin(), works.end());
    }
    if (!speeds.empty()) plan.predicted_wall_seconds = predict_makespan(all_works, speeds);
    return plan;
}

}  // namespace yafrid
