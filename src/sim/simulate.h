// `yafrid simulate`: a discrete-event simulation of a project on virtual providers, driving the
// server's own Distributor on virtual time (with its Store, SQLite in a temporary folder, its
// Scheduler and the MAgArRO blackboard): it decides every lease, wait, award, expiry and
// reassignment; only time and the providers are simulated. Depends on server (never on render).
#pragma once

#include <string>
#include <vector>

#include "core/image.h"
#include "grid/wire.h"
#include "optimize/importance_map.h"
#include "server/sched/blackboard.h"
#include "server/store/store.h"
#include "util/error.h"

namespace yafrid {

// One work unit to simulate.
struct SimTask {
    int frame = 0;
    Region core, region;
    double work = 0;            // what it really costs: benchmark Mpaths (seconds x speed)
    double estimated_work = 0;  // what the Analyst predicted (the agents bid with it); 0: = work
};

// A virtual provider.
struct SimProvider {
    std::string name;
    double speed = 1;     // benchmark Mpaths/s of the whole provider
    double join_s = 0;    // it registers at this time
    double fail_s = -1;   // kill -9 at this time (< 0: never): its unit is lost, its lease expires
    double leave_s = -1;  // asks to stop at this time (< 0: never): finishes its unit, leaves
    bool has_scene = false;  // it loaded the scene already (it ran the analysis unit)
};

struct SimOptions {
    bool auction = false;            // MAgArRO: tasks go by auction (else the queue)
    double latency_s = 0.0005;       // one way, per message
    double bandwidth_bytes_s = 1e9;  // for result uploads (12 bytes a pixel) and the scene
    double scene_bytes = 0;          // each provider downloads the scene once
    double unit_overhead_s = 0;      // per unit on the provider, besides rendering and transfers
    double scene_setup_s = 0;        // each provider once, before its first unit (BVH build)
    int lease_seconds = 30;
    int bid_window_ms = 250;
    int poll_seconds = 20;
    bool record_actions = false;  // SimResult::actions: what the providers did, to replay it
};

// What a virtual provider (or the server's timer) did, in order: replaying these against a real
// server on the same clock must give the same decisions.
struct SimAction {
    enum Kind { kRegister, kRequestWork, kComplete, kHeartbeat, kLeave, kTick, kCall, kBid };
    Kind kind = kTick;
    int64_t t_ms = 0;
    std::string provider;  // its name (ids differ between servers)
    int64_t unit_id = 0;   // kComplete, kHeartbeat
    double speed = 0;      // kRegister
    double render_s = 0;   // kComplete
    BidSet bids;           // kBid (its agent is the provider's id in the simulation)
};

struct SimProviderResult {
    std::string name;
    int units = 0;
    double busy_s = 0;
};

// One of the Distributor's decisions: this unit leased to this provider at this time.
struct SimDecision {
    int64_t t_ms = 0;      // the Distributor's clock
    std::string provider;  // its name
    int64_t unit_id = 0;
    bool operator==(const SimDecision&) const = default;
};

struct SimResult {
    double makespan_s = 0;  // first lease to last result
    double finished_s = 0;  // time 0 to the last result
    int units = 0;
    int leases = 0;  // > units when some were lost and leased again
    int rounds = 0;  // auctions the agents bid in
    std::vector<SimProviderResult> providers;
    std::vector<SimDecision> decisions;  // every lease, in order
    std::vector<SimAction> actions;      // with SimOptions::record_actions
};

// The project a simulation runs: its record, its units and the scene manifest (pool bytes) the
// Distributor hands out with each unit.
struct SimProject {
    ProjectRecord record;
    std::vector<UnitRecord> units;
    std::string manifest;
};
SimProject sim_project(const std::vector<SimTask>& tasks, bool auction);

// Simulates one project of `tasks` (all frames) on `providers`. Errors: an empty input, or a
// project that cannot finish (every provider failed or left with work left).
Result<SimResult> simulate(const std::vector<SimTask>& tasks,
                           const std::vector<SimProvider>& providers, const SimOptions& options);

// MAgArRO's deadline mode on virtual providers. The tasks' work is that of `spp` samples per pixel;
// the plan gives the frame the most samples per pixel (1 to max_spp) whose finish, predicted as the
// Analyst predicts it (predict_makespan of the tasks' estimates on the speeds of the providers
// online at time 0), is within `deadline_s`; then the plan is simulated, and its finish (time 0
// to the last result) is what the deadline is held against. Samples scale every task's work and
// estimate alike (a sample costs the same throughout a task); the Analyst's choice of level is not
// simulated.
struct SimDeadlineResult {
    int spp = 1;             // the plan's samples per pixel
    double predicted_s = 0;  // its predicted finish
    bool on_time = false;    // predicted within the deadline (false: even 1 sample is late)
    SimResult run;
};
Result<SimDeadlineResult> simulate_deadline(const std::vector<SimTask>& tasks, int spp,
                                            const std::vector<SimProvider>& providers,
                                            const SimOptions& options, double deadline_s,
                                            int max_spp = 1 << 16);
// The finish the Analyst predicts for the tasks on the providers online at time 0.
double predicted_finish(const std::vector<SimTask>& tasks,
                        const std::vector<SimProvider>& providers, double scale = 1);

// A measured project, as the server reports it: the units (GET /projects/{id}/units), the
// providers' speeds (GET /providers) and the project (GET /projects/{id}).
struct SimTrace {
    ProjectSettings settings;
    std::vector<SimTask> tasks;      // render units, work from their measured render seconds
    std::vector<double> speeds;      // of the providers that rendered them, in first-use order
    double measured_makespan_s = 0;  // first render lease to last render result
    double unit_overhead_s = 0;      // median per-unit time besides rendering, measured
    double scene_setup_s = 0;        // the longest extra time of a first unit (scene load, BVH)
    int analysis_provider = -1;      // index in `speeds` of who ran the analysis unit, or -1
    bool had_analysis = false;       // a MAgArRO project: one provider loaded the scene early
};
// Builds a trace from the three JSON answers; errors name the field.
Result<SimTrace> trace_from_json(const json& project, const json& units, const json& providers);

// The trace's measured cost spread over the pixels (cost per pixel of the pixels each unit traced,
// put on its core), for cutting the frame again: uniform tiles or MAgArRO's partition.
ImportanceMap cost_density(const SimTrace& trace);
// Whether the tasks of a frame trace the ring of one pixel around them: splatted, when they do
// not hand in edge sums instead (wire.h: hands_in_edge_sums; a blended frame's tiles never do).
bool traces_ring(PixelFilter filter, bool edge_sums, bool blended);
// Uniform tiles of `size` pixels grown by `overlap` (0 or >= the frame: whole frames). A task's
// work is that of the pixels it traces: its region and, with `ring`, the ring of one pixel
// around it.
std::vector<SimTask> uniform_tasks(const ImportanceMap& density, int size, int overlap, int frames,
                                   bool ring);
// MAgArRO's partition of the density at `levels` (1: split, 2: + join, 3: + balance, with at
// least kTasksPerProvider zones per provider), its zones cut into pieces for `providers` online
// as the Analyst cuts them (split_for_agents: kPiecesPerProvider each; 0 providers: the zones
// alone); each task's estimate is its cost on the density (a perfect Analyst).
std::vector<SimTask> partition_tasks(const ImportanceMap& density, int levels, int frames,
                                     bool ring, int providers = 0);

}  // namespace yafrid
