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

    // Costs at frame resolution, and samples where they are needed (every level but none).
    FrameCosts costs(analysis, a.spp, s.width, s.height, s.spp, user, s.pixel_filter);
    allocate_samples(tasks, costs, *level, s.spp);

    // Each zone is cut into pieces of its parameters when the providers online need more tasks
    // than there are zones (the partition's zones stop at half its minimum size), by the cost at
    // the zone's own parameters and samples.
    ImportanceMap micros = costs.micros();
    std::vector<Region> cores;
    for (const PlannedTask& t : tasks) {
        cores.push_back(t.core);
        double whole = costs.cpu_seconds(t.core, user);
        double factor = whole > 0 ? costs.cpu_seconds(t.core, t.params, t.spp) / whole : 1.0;
        for (int y = t.core.y0; y < t.core.y1; ++y)
            for (int x = t.core.x0; x < t.core.x1; ++x) micros.at(x, y) *= float(factor);
    }
    micros.build_summed_table();
    const std::vector<Piece> pieces =
        split_for_agents(micros, cores, size_t(kPiecesPerProvider) * speeds.size());
    std::vector<int> bands;
    for (size_t i = 0; i < tasks.size(); ++i) bands.push_back(blend_band(tasks, i, s.overlap));

    // Tasks whose parameters differ from a neighbour's get the rules' blend band; with equal
    // parameters the pixels agree and none is needed. A piece has it only on the sides it shares
    // with its zone's edge: inside the zone its neighbours are of its parameters.
    auto piece_region = [&](const Piece& piece) {
        const PlannedTask& t = tasks[piece.zone];
        const int band = bands[piece.zone];
        Region r = piece.region;
        if (r.x0 == t.core.x0) r.x0 = std::max(r.x0 - band, 0);
        if (r.y0 == t.core.y0) r.y0 = std::max(r.y0 - band, 0);
        if (r.x1 == t.core.x1) r.x1 = std::min(r.x1 + band, s.width);
        if (r.y1 == t.core.y1) r.y1 = std::min(r.y1 + band, s.height);
        return r;
    };
    // A frame blended at seams has every tile trace the ring around it and hand in pixels; one
    // without bands has its tiles hand in edge sums instead (wire.h: hands_in_edge_sums).
    bool blended = false;
    for (const Piece& piece : pieces) blended = blended || !(piece_region(piece) == piece.region);

    AnalystPlan plan;
    std::vector<UnitRecord> frame_units;
    std::vector<double> works;
    for (const Piece& piece : pieces) {
        const PlannedTask& t = tasks[piece.zone];
        const int band = bands[piece.zone];
        UnitRecord u;
        u.project_id = project_id;
        u.core = piece.region;
        u.region = piece_region(piece);
        u.params.trace_ring = blended;
        u.kind = UnitKind::kRender;
        u.scheduling = Scheduling::kAuction;
        // The map's pixels stand for pixel_ratio frame pixels each; resized() spread them.
        const int spp = t.spp > 0 ? t.spp : s.spp;
        double cpu = costs.cpu_seconds(u.region, t.params, spp,
                                       !hands_in_edge_sums(s, u.region, u.core, u.params));
        u.work = cpu * per_thread_speed;
        u.params.light_samples = t.params.light_samples;
        u.params.max_depth = t.params.max_depth;
        if (spp != s.spp) u.params.spp = spp;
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
        tuning.rays_per_path = costs.rays_per_path(u.region);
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

Result<DeadlinePlan> plan_for_deadline(const std::string& project_id, const ProjectSettings& s,
                                       const Image& analysis, const FuzzyTuner& tuner,
                                       double per_thread_speed, const std::vector<double>& speeds,
                                       double seconds, double fixed_seconds, int max_spp) {
    const double budget = seconds - fixed_seconds;
    max_spp = std::max(1, max_spp);
    auto plan_at = [&](int level, int spp) {
        ProjectSettings q = s;
        q.optimization = optimization_level_name(OptimizationLevel(level));
        q.spp = spp;
        return plan_from_analysis(project_id, q, analysis, tuner, per_thread_speed, speeds);
    };
    DeadlinePlan best;
    double best_error = 0;
    for (int level = 0; level <= 5; ++level) {
        auto at_user = plan_at(level, s.spp);
        if (!at_user.ok()) return at_user.error();
        const double wall = at_user->predicted_wall_seconds;
        int spp = 1;
        if (wall > 0 && budget > 0)
            spp = int(std::clamp(std::floor(s.spp * budget / wall), 1.0, double(max_spp)));
        // The schedule is not exactly proportional to the samples (tasks, rounding): fewer
        // samples until the prediction fits.
        auto plan = plan_at(level, spp);
        if (!plan.ok()) return plan.error();
        for (int k = 0; k < 8 && spp > 1 && plan->predicted_wall_seconds > budget; ++k) {
            spp = std::max(1, std::min(spp - 1, int(spp * budget / plan->predicted_wall_seconds)));
            plan = plan_at(level, spp);
            if (!plan.ok()) return plan.error();
        }
        const double error = kLevelErrorPerSample[level] / spp;
        const bool fits =
            plan->predicted_wall_seconds > 0 && plan->predicted_wall_seconds <= budget;
        // The lowest error among the plans that fit; while none fits, the fastest.
        bool better = best.level.empty() || (fits && !best.on_time) ||
                      (fits == best.on_time &&
                       (fits ? error < best_error * (1 - 1e-9)
                             : plan->predicted_wall_seconds < best.plan.predicted_wall_seconds));
        if (better) {
            best.level = optimization_level_name(OptimizationLevel(level));
            best.spp = spp;
            best.plan = std::move(plan.value());
            best.on_time = fits;
            best_error = error;
        }
    }
    return best;
}

}  // namespace yafrid
