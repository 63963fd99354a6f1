// The Distributor: projects → work units, leases and timeouts, the long polls of waiting
// providers and agents, MAgArRO's auctions, the Analyst and composition queue. It knows nothing of
// HTTP or JSON: the server's routes and `yafrid simulate` call the same typed methods, and every
// timer runs from tick(now), so tests and the simulator drive it on virtual time.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/image.h"
#include "grid/wire.h"
#include "optimize/analysis_check.h"
#include "optimize/fuzzy_tuner.h"
#include "server/identifier.h"
#include "server/pool.h"
#include "server/sched/scheduler.h"
#include "server/statistics.h"
#include "server/store/store.h"

namespace yafrid {

// The Distributor's policy: timeouts and thresholds (the store only counts; it decides nothing).
struct DistributorSettings {
    int lease_seconds = 30;   // a unit returns to the queue after this without a heartbeat
    int poll_seconds = 20;    // the longest a provider's request for work (or proposals) waits
    int online_seconds = 60;  // a provider unseen for longer is offline
    int bid_window_ms = 250;  // how long an auction waits for agents that have not bid
    int tick_ms = 500;        // how often leases and awards are checked
    int analysis_retry_ms = 10000;  // analyses left unplanned (a store error) are tried again
    FailurePolicy failures;         // blocklist and project-failure thresholds
    // Exact validation: every render unit of a provider is rendered again by another provider of
    // the same build until the first has this many agreeing results, then a random share of
    // them; a unit no second provider comes for within validation_wait_ms (0: two leases) is
    // taken as it is.
    int validate_first = 3;
    double validate_fraction = 0.05;
    int64_t validation_wait_ms = 0;
    // MAgArRO's analysis units are validated the same way, their measured times by tolerance
    // (optimize/analysis_check.h); outvoted on the times alone, a provider is not blocklisted.
    double analysis_tolerance = kAnalysisTimeTolerance;
    // Limits on one project (each refusal names its limit).
    int64_t max_units_per_project = 100000;
    double max_paths_per_project = 1e12;  // width x height x spp x frames
    // Per client (administrators too): open projects, and their work units not yet done.
    int64_t max_open_projects_per_client = 100;
    int64_t max_queued_units_per_client = 1000000;
    // Garbage collection of the pool (see Distributor::collect_garbage).
    int64_t blob_grace_ms = 3'600'000;
    int64_t gc_interval_ms = 3'600'000;
    // The system's figures are kept this often (0: never) for this long (charts over time).
    int64_t stats_interval_ms = 60'000;
    int64_t stats_keep_ms = int64_t(7) * 24 * 3'600'000;
    // The files of one scene together (a blob listed under several names counts each time).
    uint64_t max_scene_bytes = uint64_t(4) << 30;
    // An account with this many machines caught lying registers no more (0: no limit).
    int max_convicted_machines = 3;
    // Providers of older builds are refused at registration (empty: any version).
    std::string min_provider_version;
    // New provider machines an hour, per account and per address (0: no limit).
    int registrations_per_hour = 120;
};

// The one derivation of the scheduler's options from the Distributor's settings.
SchedulerOptions scheduler_options(const DistributorSettings& s);

// A task of a client's own plan (MAgArRO's partition made by the client): its core, the region it
// renders (core plus blend band) and, if given, its own light samples and depth.
struct ClientTask {
    Region core, region;
    std::optional<int> light_samples, max_depth;
};

struct ProjectRequest {
    std::string name;      // empty: the scene's entry file
    std::string owner_id;  // the user submitting it
    std::string group_id;  // a render group (checked by the caller), or empty: public
    SceneManifest scene;
    ProjectSettings settings;
    std::vector<ClientTask> plan;  // empty: the Distributor cuts the frame
};

// A project with its units and results, as the clients see it.
struct ProjectStatus {
    ProjectRecord project;
    UnitSummary summary;            // the units in figures (always)
    std::vector<UnitRecord> units;  // every unit: Distributor::project(id) only
    std::vector<FrameResult> results;
    int64_t now_ms = 0;
    // A new project's answer only: what the scene's importer skipped ("meshes[1]...: LINES
    // skipped"), with the file named as the client knows it.
    std::vector<std::string> warnings;
};

// A result as a provider uploads it: the float tile and what it measured.
struct UnitUpload {
    std::string provider_id;
    int64_t unit_id = 0;
    std::string bytes;     // encode_tile() bytes
    std::string checksum;  // their SHA-256, as the provider announced it
    RenderReport report;   // seconds and the parameters it used
};

// A batch of one machine's results (Distributor::submit_results): each result's outcome or
// error, in the uploads' order, and the next units leased to it.
struct BatchOutcome {
    std::vector<Result<CompleteOutcome>> results;
    std::vector<WorkAssignment> next;
};

struct LeaveOutcome {
    int released = 0;  // leases handed back
    size_t orphaned_awards = 0;
};

// A blob with its media type (an image result, the analysis picture).
struct Blob {
    std::string content_type;
    std::string bytes;
};

// The paper's Figure 7 f: an optimized render's frame against the same scene rendered with the
// same settings at optimization level none.
struct Comparison {
    std::string reference_id;  // the project rendered at level none
    int frame = 0;
    DisplayedDifference difference;
    float scale = 8;  // the picture shows |a - b| (displayed values) times this
    std::string png;  // the difference picture
};

// Values that never go stale (a project's fixed settings, a content-addressed manifest), shared
// between threads; emptied when it holds `limit` of them, after which they are read again as
// needed.
template <typename V>
class StableCache {
  public:
    explicit StableCache(size_t limit) : limit_(limit) {}
    std::optional<V> find(const std::string& key) const {
        std::lock_guard<std::mutex> lock(mu_);
        auto it = map_.find(key);
        if (it == map_.end()) return std::nullopt;
        return it->second;
    }
    void put(const std::string& key, V value) {
        std::lock_guard<std::mutex> lock(mu_);
        if (map_.size() >= limit_) map_.clear();
        map_.emplace(key, std::move(value));
    }

  private:
    mutable std::mutex mu_;
    std::unordered_map<std::string, V> map_;
    size_t limit_;
};

struct DistributorContext {
    Store& store;
    Pool& pool;
    std::filesystem::path scenes_dir;  // scenes unpacked from the pool, to check them once
    const FuzzyTuner& tuner;           // the Analyst's rule base
    std::function<int64_t()> clock;    // milliseconds
    // Ids and lease tokens (random in the server; a counter in the simulator).
    std::function<std::string(size_t bytes)> token;
    // Asks for tick() at this time of the clock (a wait or an auction round ends then); empty:
    // the caller ticks on its own schedule.
    std::function<void(int64_t at_ms)> wake_at;
    // Told (from any thread, with no lock of the Distributor's held) that a project or unit may
    // have changed: the web interface's live updates read the store again.
    std::function<void()> changed;
};

// A project's settings, as stored with it (errors name the field).
Result<ProjectSettings> settings_of(const ProjectRecord& p);

class Distributor {
  public:
    // Called once with a provider's work, or nullopt when its wait ends empty.
    using WorkCallback = std::function<void(Result<std::optional<WorkAssignment>>)>;
    // Called with an agent's call for proposals (nullopt when its wait ends empty).
    using CallCallback = std::function<void(std::optional<CallForProposals>)>;

    Distributor(DistributorContext context, DistributorSettings settings);
    ~Distributor();
    Distributor(const Distributor&) = delete;
    Distributor& operator=(const Distributor&) = delete;

    const DistributorSettings& settings() const { return settings_; }
    int64_t now() const { return context_.clock(); }
    Identifier& identifier() { return identifier_; }
    Statistics& statistics() { return statistics_; }
    // What this server's Distributor did since it started (GET /metrics).
    struct Counters {
        int64_t leases = 0;                                       // units leased to providers
        int64_t expiries = 0;                                     // leases lost to silence
        int64_t accepted = 0, duplicates = 0, awaiting_copy = 0;  // results, by outcome
        int64_t failures = 0;                                     // units reported failed
    };
    Counters counters() const {
        return Counters{leases_.load(),     expiries_.load(),      accepted_.load(),
                        duplicates_.load(), awaiting_copy_.load(), failures_.load()};
    }
    StoreHealth store_health() { return context_.store.health(); }
    Scheduler& scheduler() { return scheduler_; }

    // Projects
    // Checks the scene (parsed once, so a bad one is refused with the engine's message), cuts the
    // project into units (tiles or frames, the client's plan, or MAgArRO's analysis unit).
    Result<ProjectStatus> create_project(const ProjectRequest& request);
    // Tile units stored when a project is made; the rest are added in batches after it, while
    // fewer than kQueuedAhead of its units wait in the queue (the store holds what the
    // providers will take in the next minute or more, not millions of rows at once).
    static constexpr int64_t kUnitsInline = 4096;
    static constexpr int64_t kUnitsPerBatch = 512;
    static constexpr int64_t kQueuedAhead = 65536;
    // A deleted project's units are deleted, a cancelled one's queued units failed, this many
    // per job (Distributor::remove, cancel).
    static constexpr int kUnitsPerDeleteBatch = 5000;
    // A project whose units are made already (the simulator's): stored and offered.
    Status add_project(const ProjectRecord& project, const std::vector<UnitRecord>& units);
    // Every project, or those of one owner and of the given groups (their units in figures).
    Result<std::vector<ProjectStatus>> list_projects(const std::string& owner_id = "",
                                                     const std::set<std::string>& groups = {});
    // A page of them (ProjectQuery).
    Result<std::vector<ProjectStatus>> list_projects(const ProjectQuery& query);
    // One project in figures, and with every unit when `with_units`.
    Result<ProjectStatus> project(const std::string& id, bool with_units = true);
    // A page of a project's units (ids above `after`, at most `limit`); kNotFound for no project.
    Result<std::vector<UnitRecord>> units_page(const std::string& id, int64_t after, int limit);
    // The project's record alone (kNotFound when there is none).
    Result<ProjectRecord> project_record(const std::string& id);
    Status cancel(const std::string& id);
    Status remove(const std::string& id);
    // A frame of a finished project, "png" or "exr" (frame: the first when not given).
    Result<Blob> result(const std::string& id, std::optional<int> frame, const std::string& format);
    // The paper's Figure 5: the measured importance map with the partition drawn on it.
    Result<Blob> analysis_picture(const std::string& id);
    // Project `id`'s frame (the first when not given) against the newest finished project among
    // `candidates` (those the caller may see) with the same scene and settings at optimization
    // level none. kConflict when `id` is not finished or not optimized, kNotFound when no such
    // render exists.
    Result<Comparison> compare_with_none(const std::string& id,
                                         const std::vector<ProjectRecord>& candidates,
                                         std::optional<int> frame);
    // The project's scene: its entry file and every file's pool hash (to submit it again).
    Result<SceneManifest> scene(const std::string& id);
    // A finished render unit's pixels (its region, overlap included) as PNG.
    Result<Blob> unit_image(const std::string& id, int64_t unit_id);

    // Providers and agents
    // The Identifier registers the provider machine of the user `owner_id`; an agent (one that
    // bids) joins the blackboard now.
    Result<Credentials> register_provider(const ProviderRegistration& registration,
                                          const std::string& owner_id = "",
                                          const std::string& address = "");
    // The bytes of a pool blob for the provider: a file of the scene of the unit it holds
    // (kNotFound for anything else). A blob
    // found corrupt on disk is restored from the scene's unpacked copy; if that is bad too, the
    // project fails, saying so (the provider is not blamed).
    Result<std::string> scene_blob(const std::string& provider_id, const std::string& hash);
    // Removes pool blobs, and unpacked scenes, that no project refers to any more and that are
    // older than the settings' blob_grace_ms (an upload whose project is still to come). Runs
    // as a background job after a project is deleted and every gc_interval_ms.
    struct Collected {
        int blobs = 0;
        uint64_t bytes = 0;
        int scenes = 0;
    };
    Result<Collected> collect_garbage();
    // A request for work: answered at once if there is some (or wait_ms is 0), else parked until
    // work comes or wait_ms (at most poll_seconds) passes.
    void request_work(const std::string& provider_id, int64_t wait_ms, WorkCallback done);
    // Subscribes the agent and answers with a call for proposals when a round has tasks for it,
    // or nullopt after wait_ms.
    void request_call(const std::string& agent, int64_t wait_ms, CallCallback done);
    Result<std::vector<int64_t>> bid(const BidSet& bids);
    // A sign of life; renews the lease on `unit` if it is still held with `lease` (its answer).
    Result<std::optional<bool>> heartbeat(const Heartbeat& beat);
    Result<LeaveOutcome> leave(const std::string& provider_id);
    // An administrator clears a machine's block (Store::unblock_provider): kNotFound if there is
    // no such machine, kConflict if it is not blocked.
    Status unblock_provider(const std::string& provider_id);
    // A result: checked (size, checksum; an analysis's costs finite and >= 0), stored, recorded.
    Result<CompleteOutcome> submit_result(const UnitUpload& upload);
    // Several results of one machine, each checked as submit_result checks it, recorded in one
    // store batch (one commit for them all), then up to `next` units leased to the machine
    // (lease_several). A result that fails its checks or its recording has its own error and
    // the others are recorded; if the batch's commit fails, every result recorded in it has that
    // error (none is kept) and no unit is leased.
    Result<BatchOutcome> submit_results(const std::vector<UnitUpload>& uploads, int next);
    // Up to `count` units for the machine now (no wait): the first as request_work leases one
    // (awards first, then the queue, then open auction tasks), the others from the queue in one
    // store batch. Empty when there is nothing for it.
    Result<std::vector<WorkAssignment>> lease_several(const std::string& provider_id, int count);
    // Up to `count` more units of the queue for the machine, in one transaction, appended to
    // `out` (awards and auction tasks come only by request_work). If the transaction fails, none
    // is leased (and the log says why).
    void lease_queued(const std::string& provider_id, int count, std::vector<WorkAssignment>& out);
    // A result already checked and stored in the pool (the simulator's); `agreement` as in
    // Store::complete_unit.
    Result<CompleteOutcome> complete(const std::string& provider_id, int64_t unit_id,
                                     const std::string& result_hash, const RenderReport& report,
                                     const std::string& agreement = "");
    Result<FailOutcome> fail(const std::string& provider_id, int64_t unit_id,
                             const std::string& lease, const std::string& error);

    // Timers: lease expiry, ends of waits, auction rounds, unplanned analyses. Returns when it
    // should run next (milliseconds of the clock).
    int64_t tick();

    // The Analyst and composition run here, one job at a time, off the request threads.
    // Runs queued jobs until the queue is empty (tests and the simulator call it directly).
    void run_pending();
    // Runs jobs as they come until stop() (the server's composition thread).
    void run_background();
    void stop();
    // After a restart: compositions and Analyst plans that were interrupted are queued again.
    void recover();
    // From now on, changes another server makes in the shared database wake this one's waiting
    // providers, auctions and live pages (PostgreSQL's LISTEN; nothing for SQLite). Call once
    // everything context.changed reaches is built.
    void hear_other_servers();
    // Blocks until no job is queued or running.
    void wait_idle();
    // Providers (and agents) parked now.
    size_t waiting() const;
    // Blocks until at least n requests are parked (tests order events with it, not with sleeps).
    void wait_for_waiting(size_t n);

  private:
    struct Waiter;
    // A project's settings as created, cached (every upload needs them): only the fields that
    // never change after creation may be read from it (the frame's size, the pixel filter,
    // edge_sums, photons), not those the Analyst re-plans.
    Result<ProjectSettings> fixed_settings(const std::string& project_id);
    // The scene manifest stored under `hash` in the pool, parsed (cached: a hash names one
    // content).
    Result<std::shared_ptr<const SceneManifest>> manifest_of(const std::string& hash);
    // Whether a photon unit's map, or the map a render unit's tile used, is the right one.
    Status check_photons(const UnitRecord& unit, const UnitUpload& upload);
    // The key an analysis result is compared by (Store::complete_unit's `agreement`).
    Result<std::string> analysis_agreement(const UnitRecord& unit, const std::string& provider_id,
                                           const Image& result, const std::string& result_hash);
    Result<int> copies_for(const std::string& provider_id, int64_t unit_id,
                           const std::string& lease);
    // Its units in figures (and every unit when `with_units`) and its results.
    Result<ProjectStatus> status_of(ProjectRecord project, bool with_units);
    Result<WorkAssignment> assignment_for(const UnitRecord& unit);
    Result<std::optional<WorkAssignment>> try_lease(const std::string& provider_id);
    // A result checked and its bytes in the pool, to be recorded (submit_result's first half).
    struct CheckedResult {
        std::string provider_id;
        int64_t unit_id = 0;
        std::string result_hash;
        RenderReport report;
        std::string agreement;
        UnitRecord unit;  // as it was read for the checks
    };
    Result<CheckedResult> check_result(const UnitUpload& upload);
    // complete() in two halves: the store's record (copies_for and Store::complete_unit; only
    // store calls, so it may run in a Store::batch), then what follows from it (counts, logs,
    // waking waiters, composition, the Analyst), once it is committed. `photons`: the unit
    // made a frame's photon map.
    // `known`: the unit as the caller read it (else it is read here).
    Result<CompleteResult> record_result(const std::string& provider_id, int64_t unit_id,
                                         const std::string& result_hash, const RenderReport& report,
                                         const std::string& agreement, bool& photons,
                                         const UnitRecord* known = nullptr);
    CompleteOutcome after_record(const CompleteResult& c, int64_t unit_id, bool photons);
    // What a lease leads to (try_lease's): counted, the live view told, an agent called.
    void after_lease(const UnitRecord& u, const std::string& provider_id);
    bool offer_work(const std::shared_ptr<Waiter>& w);
    bool finish(const std::shared_ptr<Waiter>& w, Result<std::optional<WorkAssignment>> work,
                std::optional<CallForProposals> call);
    std::shared_ptr<Waiter> park(std::list<std::shared_ptr<Waiter>>& list,
                                 const std::string& provider_id, int64_t wait_ms,
                                 WorkCallback on_work, CallCallback on_call);
    void end_waits_of(const std::string& provider_id);
    CallForProposals call_for_proposals(const Blackboard::Round& r, const std::string& agent);
    void wake_waiters();
    void notify_agents();
    // One agent's parked call gets the open round if it may bid now (it has just leased an
    // award, so it has room again).
    void notify_agent(const std::string& agent);
    void on_awards(const std::vector<Award>& awards);
    void on_units_changed();
    void notify_changed();  // context_.changed, if set
    // A request for work is a sign of life: the machine's last_seen is written (and `left`
    // cleared) at most once every kTouchEveryMs, not at every request (thousands a second; each
    // a commit). A heartbeat, or a leave, writes at once.
    Status touch_sign(const std::string& provider_id);
    void set_failed(const std::string& project_id, const std::string& why);
    void schedule_compose(const std::string& project_id);
    void schedule_gc();
    void schedule_analyst(int64_t unit_id);
    // A huge project's pending units are added kUnitsPerBatch at a time, each batch a job of its
    // own (one transaction), so that other requests and jobs go on between them.
    void schedule_fill(const std::string& project_id);
    // A deleted project's units go kUnitsPerDeleteBatch at a time, each batch a job of its own
    // (one transaction), then the project: the request that deleted it returns at once.
    void schedule_delete(const std::string& project_id);
    // A cancelled project's queued units are failed kUnitsPerDeleteBatch at a time likewise.
    void schedule_cancel(const std::string& project_id);
    void enqueue(std::deque<std::string>& queue, std::set<std::string>& pending,
                 const std::string& project_id);
    template <typename F>
    void run_batch(std::unique_lock<std::mutex>& lock, std::deque<std::string>& queue,
                   std::set<std::string>& pending, F&& one);
    // Adds the project's next batch; true when more remain to be added now (false too when the
    // queue holds kQueuedAhead of its units: the periodic resume goes on later).
    bool fill_project(const std::string& id);
    // Analyses not planned yet (after a restart, a failed attempt), and compositions that another
    // server on the database left unfinished.
    void resume_analyses();
    bool run_one(std::unique_lock<std::mutex>& lock);
    Status plan_project(const UnitRecord& analysis);
    // MAgArRO's deadline mode, every kReplanMs: a project whose predicted finish on the providers
    // online has moved away from its deadline (providers came or went, estimates erred) gets the
    // samples of its queued tasks scaled to the time left.
    void replan_deadlines(int64_t now_ms);
    static constexpr int64_t kReplanMs = 2000;
    // A project composing for longer than this is composed again (its server may be gone).
    static constexpr int64_t kStaleComposeMs = 120'000;
    // The most samples per pixel a project may be given within this server's path limit
    // (max_paths_per_project), at least 1.
    int max_spp_of(const ProjectSettings& s) const;
    // The providers online that may render a project of this render group (empty: public), and
    // their benchmark speeds: what the Analyst and the deadline re-plan predict on. `scopes`
    // keeps the machines' work scopes between calls of one pass.
    Status online_for_group(const std::vector<ProviderRecord>& providers, const std::string& group,
                            std::map<std::string, WorkScope>* scopes, std::vector<std::string>* ids,
                            std::vector<double>* speeds);
    Status compose_project(const std::string& id);

    // Distributor Private Members
    std::atomic<int64_t> leases_{0}, expiries_{0}, accepted_{0}, duplicates_{0}, awaiting_copy_{0},
        failures_{0};
    DistributorContext context_;
    DistributorSettings settings_;
    Identifier identifier_;
    Statistics statistics_;
    Scheduler scheduler_;

    mutable std::mutex waiters_mutex_;
    std::condition_variable waiters_cv_;
    std::list<std::shared_ptr<Waiter>> work_waiters_, call_waiters_;

    std::mutex jobs_mutex_;
    std::condition_variable jobs_cv_;
    StableCache<ProjectSettings> fixed_settings_{4096};
    // Scene manifests by their hash, read and parsed once instead of at every lease.
    StableCache<std::shared_ptr<const SceneManifest>> manifests_{1024};
    // When each machine's last request for work was written as its sign of life (touch_sign).
    std::mutex touched_mutex_;
    std::unordered_map<std::string, int64_t> touched_ms_;
    static constexpr int64_t kTouchEveryMs = 1000;
    std::deque<std::string> compose_queue_;
    std::set<std::string> compose_pending_;
    std::deque<int64_t> analysis_queue_;
    std::set<int64_t> analysis_pending_;
    std::deque<std::string> fill_queue_;
    std::set<std::string> fill_pending_;
    std::deque<std::string> delete_queue_;
    std::set<std::string> delete_pending_;
    std::deque<std::string> cancel_queue_;
    std::set<std::string> cancel_pending_;
    int running_jobs_ = 0;
    bool stopping_ = false;
    bool gc_pending_ = false;

    std::mutex tick_mutex_;
    int64_t next_expiry_ms_ = 0, next_analysis_retry_ms_ = 0, next_gc_ms_ = 0;
    int64_t next_stats_ms_ = 0;
    int64_t next_replan_ms_ = 0;
    int64_t expiries_since_sample_ = 0;  // leases lost since the last statistics sample
    // Held shared while a project takes its blobs (create_project), exclusively while the
    // garbage collector decides what to remove.
    std::shared_mutex blobs_mutex_;
};

}  // namespace yafrid
