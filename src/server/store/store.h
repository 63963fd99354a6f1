// The server's persistence interface. Everything the Distributor, Identifier and Statistics keep
// goes through it; implementations (SQLite now, PostgreSQL later) turn driver errors into Errors.
// Scheduling primitives (lease, complete, fail) are single transactions, so several server
// threads (or, later, servers) never hand one work unit to two providers at once.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "core/image.h"
#include "grid/wire.h"
#include "util/error.h"

namespace yafrid {

// kQuoted: a quote-only project (settings.quote) whose Analyst has predicted every level.
// kDeleting: being deleted (delete_project_batch): no lookup or listing shows it any more.
enum class ProjectState {
    kQueued,
    kRendering,
    kComposing,
    kDone,
    kFailed,
    kCancelled,
    kQuoted,
    kDeleting
};
enum class UnitState { kQueued, kLeased, kDone, kFailed };
// What a unit computes: pixels of the frame, MAgArRO's analysis (a fast pre-render of the whole
// frame whose result is the cost of every pixel, from which the Analyst plans the render units),
// or a frame's caustic photon map (render/photon_map.h), which every render unit of the frame
// uses: those are not leased until it is done.
enum class UnitKind { kRender, kAnalysis, kPhotons };
// How a queued unit finds its provider: the queue (first come, first served, by priority and age)
// or an auction among subscribed agents (MAgArRO's contract net, server/sched/blackboard.h).
enum class Scheduling { kQueue, kAuction };

const char* project_state_name(ProjectState s);  // "queued", "rendering", ...
std::optional<ProjectState> parse_project_state(const std::string& s);
const char* unit_state_name(UnitState s);
std::optional<UnitState> parse_unit_state(const std::string& s);
const char* unit_kind_name(UnitKind k);  // "render", "analysis", "photons"
std::optional<UnitKind> parse_unit_kind(const std::string& s);
const char* scheduling_name(Scheduling s);  // "queue", "auction"
std::optional<Scheduling> parse_scheduling(const std::string& s);
inline bool is_final(ProjectState s) {
    return s == ProjectState::kDone || s == ProjectState::kFailed ||
           s == ProjectState::kCancelled || s == ProjectState::kQuoted ||
           s == ProjectState::kDeleting;
}

struct ProjectRecord {
    std::string id;
    std::string name;
    std::string owner_id;       // the user who submitted it (empty: from before accounts)
    std::string group_id;       // a render group: only its providers render it (empty: public)
    std::string manifest_hash;  // pool blob: the scene manifest (entry file + files by hash)
    std::string settings_json;  // ProjectSettings as JSON (grid/wire.h)
    ProjectState state = ProjectState::kQueued;
    int priority = 0;  // higher first
    int64_t created_ms = 0, updated_ms = 0;
    int64_t started_ms = 0, finished_ms = 0;  // first lease, final state (0: not yet)
    std::string error;                        // why it failed
    // Tile units not stored yet: a huge project's units are added in batches off the request
    // path (Store::add_pending_units). The project is not finished while any are pending.
    int64_t units_pending = 0;
};

// A project's units in figures, kept in its row as its units change (listings read no unit).
struct UnitSummary {
    int64_t total = 0;  // stored units and pending ones
    int64_t queued = 0, leased = 0, done = 0, failed = 0;
    int64_t pending = 0;     // not stored yet (ProjectRecord::units_pending)
    double cpu_seconds = 0;  // the done units', the analysis unit's left out
    int64_t render_first_ms = 0, render_last_ms = 0;        // first lease and last result of those
    double analysis_seconds = 0, analysis_cpu_seconds = 0;  // the done analysis unit's
    double photon_seconds = 0;                              // the done photon units' renders
    bool has_analysis = false, has_render = false;          // units of those kinds exist
};

// Which projects a listing shows, and where its page starts.
struct ProjectQuery {
    bool all = true;               // every project (an administrator), or only:
    std::string owner_id;          //   the owner's,
    std::set<std::string> groups;  //   and those of these groups
    std::string after;             // the last project of the previous page (empty: from the first)
    int limit = 0;                 // at most this many (0: all)
};

struct UnitRecord {
    int64_t id = 0;  // assigned by the store
    std::string project_id;
    int frame = 0;
    Region region;  // pixels to render: the tile grown by the overlap band, clamped to the frame
    Region core;    // the tile itself
    UnitState state = UnitState::kQueued;
    int attempts = 0;         // leases handed out so far
    std::string provider_id;  // current or last lease holder
    std::string lease;        // current lease token (empty when not leased)
    int64_t deadline_ms = 0;  // lease deadline
    std::string result_hash;  // pool blob of the float tile, when done
    double render_seconds = 0, cpu_seconds = 0;
    UnitParams params;               // planned parameters (over the project's)
    std::optional<UsedParams> used;  // what the provider that rendered it used
    int64_t leased_ms = 0, finished_ms = 0;
    std::string error;  // last failure
    UnitKind kind = UnitKind::kRender;
    Scheduling scheduling = Scheduling::kQueue;
    // Estimated work in benchmark paths (millions): the unit's cost in units of the providers'
    // benchmark, so that a provider's expected time is work / its speed. 0: unknown.
    double work = 0;
};

struct ProviderRecord {
    std::string id;
    std::string name;
    std::string owner_id;    // the user account that registered this machine
    std::string token_hash;  // SHA-256 of the provider's secret token
    int threads = 0;
    double speed = 0;  // benchmark, million paths per second
    int64_t created_ms = 0, last_seen_ms = 0;
    bool left = false;  // said goodbye
    int64_t units_done = 0, units_failed = 0;
    double cpu_seconds = 0;
    std::string build;  // the engine build it reported: results are compared within one build
    int64_t agreed = 0, disagreed = 0;  // exact validation: results checked against others'
    bool blocked = false;               // a wrong result: blocklisted on every project
};

// A provider machine in a listing, with the unit it holds (if any).
struct ProviderListing {
    ProviderRecord record;
    std::optional<int64_t> unit_id;
    std::string project_id;  // the unit's project
};

// Accounts: the paper's three roles.
enum class Role { kClient, kProvider, kAdministrator };
const char* role_name(Role r);  // "client", "provider", "administrator"
std::optional<Role> parse_role(const std::string& s);

struct UserRecord {
    std::string id;
    std::string name;  // unique
    Role role = Role::kClient;
    std::string password_hash;  // Argon2id string (util/hash.h); empty: no password login
    bool disabled = false;
    int64_t created_ms = 0;
    bool public_work = true;  // provider accounts: its machines also take public projects
};

// A render group: its projects are rendered only by the machines of its provider members.
struct GroupRecord {
    std::string id;
    std::string name;
    std::string owner_id;  // the client who made it
    int64_t created_ms = 0;
};
enum class MemberState { kInvited, kRequested, kActive };
const char* member_state_name(MemberState s);  // "invited", "requested", "active"
struct GroupMember {
    std::string group_id, user_id, user_name;
    Role role = Role::kClient;
    MemberState state = MemberState::kActive;
};

// Which projects a provider machine may render: public ones unless its account opted out, and
// those of the groups whose active provider member its account is. A blocked machine none.
struct WorkScope {
    bool public_work = true;
    std::set<std::string> groups;
    bool allows(const std::string& group_id) const {
        return group_id.empty() ? public_work : groups.count(group_id) > 0;
    }
};

// An API token or a web session of a user. The token itself is shown once; the store keeps its
// SHA-256 (tokens are 192-bit random, so a fast hash is enough).
struct TokenRecord {
    std::string id;  // public handle, for listing and revoking
    std::string user_id;
    std::string token_hash;
    std::string label;
    bool session = false;   // a web session (cookie, with a CSRF token)
    std::string csrf_hash;  // sessions: SHA-256 of the CSRF token
    int64_t created_ms = 0, expires_ms = 0;
};

struct BlobReferences {
    std::vector<std::string> manifests;  // projects' scene manifests
    std::vector<std::string> results;    // tiles, analysis maps, composed frames
};

struct FrameResult {
    int frame = 0;
    std::string exr_hash, png_hash;
};

enum class CompleteOutcome {
    kAccepted,   // the unit is done with this result
    kDuplicate,  // the unit was already done (or this provider's result is in): nothing changes
    kUnknownUnit,
    kAwaitingCopy,  // kept; the unit waits for another provider's copy to compare it with
};

// One provider's result of a unit: its blob, and the key it was compared by ('' : the hash).
struct UnitResult {
    std::string provider_id, result_hash, agreement;
};

struct CompleteResult {
    CompleteOutcome outcome = CompleteOutcome::kUnknownUnit;
    // This result made every unit of the project done while it was rendering; the store has moved
    // the project to composing in the same transaction, so exactly one result reports it.
    bool project_ready = false;
    // This result was the first one of an analysis unit: the Analyst can plan the render units.
    bool analysis_ready = false;
    std::string project_id;  // the unit's project (when known)
    // Exact validation: providers whose result lost to the majority (now blocklisted everywhere)
    // and the units of theirs that were reset to be rendered again.
    std::vector<std::string> liars;
    // Providers outvoted on a tolerance only (their result dropped, they are not blamed).
    std::vector<std::string> outvoted;
    int units_reset = 0;
    std::vector<std::string> projects_reset;  // projects that went back to rendering
};

enum class FailOutcome {
    kRequeued,             // back in the queue for someone else
    kProviderBlocklisted,  // second failure of this provider on the project: it gets no more
    kProjectFailed,        // the unit failed on 3 different providers
    kStale,                // the lease had already moved on; nothing changed
};

// When failures blocklist a provider or fail a project: the Distributor's policy, which the store
// applies in the failure's transaction.
struct FailurePolicy {
    int failures_before_blocklist = 2;       // failures of one provider on one project
    int providers_before_project_fails = 3;  // distinct providers one unit failed on
};

struct SystemStats {
    int providers_total = 0, providers_online = 0, providers_busy = 0;
    int projects_queued = 0, projects_rendering = 0, projects_done = 0, projects_failed = 0;
    int units_queued = 0, units_leased = 0;
    int64_t units_done = 0, units_failed = 0;
    int64_t units_validated = 0, validation_failures = 0;  // exact validation so far
};

// The system's figures at one time, kept for charts over time: levels then, and what happened
// in the interval that ended then.
struct StatsSample {
    int64_t t_ms = 0;
    int providers_online = 0, providers_busy = 0;
    int projects_queued = 0, projects_rendering = 0;
    int units_queued = 0, units_leased = 0;
    int64_t units_done = 0;           // results accepted in the interval
    int64_t lease_expiries = 0;       // leases lost to silence in the interval
    int64_t validation_failures = 0;  // disagreements found in the interval
};

// A provider machine's work in one span of time (its history, from the units it rendered).
struct MachineBucket {
    int64_t t_ms = 0;  // the span's start
    int64_t units_done = 0;
    double cpu_seconds = 0;
};

// Whether the database answers (GET /api/v1/health).
struct StoreHealth {
    std::string engine;      // "sqlite" or "postgresql"
    bool ok = true;          // a trivial query ran
    int64_t reconnects = 0;  // connections lost and opened again since the start
    std::string error;       // why not, when not ok
};

class Store {
  public:
    virtual ~Store() = default;

    virtual StoreHealth health() = 0;
    // Runs `body` with every store call this thread makes in it in one database transaction,
    // committed once at the end: a machine's results and its next units cost one commit, not one
    // each. Each call's own transaction is a savepoint in it (a call that fails undoes only its
    // own writes). If `body` fails, or the commit does, nothing it wrote is kept. Other threads'
    // calls wait until it ends. A batch in a batch is part of the outer one.
    virtual Status batch(const std::function<Status()>& body) = 0;
    // Calls `f` (from a thread of the store's) when another server on the same database has
    // changed something: new work, results, states. Only PostgreSQL tells; elsewhere never.
    virtual void on_external_change(std::function<void()> f) = 0;
    // Calls `f` with each operation's name and seconds (waiting for the connection included).
    virtual void observe_latency(std::function<void(std::string_view op, double seconds)> f) = 0;

    // Projects
    // Inserts the project and its work units (their ids are assigned) in one transaction.
    virtual Status create_project(const ProjectRecord& project,
                                  const std::vector<UnitRecord>& units) = 0;
    virtual Result<std::optional<ProjectRecord>> get_project(const std::string& id) = 0;
    virtual Result<std::vector<ProjectRecord>> list_projects() = 0;
    // The queued or rendering projects a deadline plan was made for (settings hold
    // requested_spp), by creation: what the re-plan looks at every 2 s, reading no other.
    virtual Result<std::vector<ProjectRecord>> open_deadline_projects() = 0;
    // A page of projects by creation (created_ms, then id), as the query says. kNotFound when
    // q.after names no project.
    virtual Result<std::vector<ProjectRecord>> list_projects_page(const ProjectQuery& q) = 0;
    // The project's units in figures (one row, whatever the number of units).
    virtual Result<UnitSummary> unit_summary(const std::string& project_id) = 0;
    // Adds the next batch of a project's pending units in one transaction, if the project is
    // open and still has exactly `pending` units pending (so that two servers cannot both add
    // one batch). Returns the units still pending after it; kConflict when the count moved
    // (another server added them), kNotFound when the project is gone or final.
    virtual Result<int64_t> add_pending_units(const std::string& project_id, int64_t pending,
                                              const std::vector<UnitRecord>& units,
                                              int64_t now_ms) = 0;
    // Open projects with units pending (to go on adding them after a restart).
    virtual Result<std::vector<std::string>> projects_with_pending_units() = 0;
    // Sets state (and error; finished_ms when final). Returns false if the project is unknown.
    virtual Result<bool> set_project_state(const std::string& id, ProjectState state,
                                           const std::string& error, int64_t now_ms) = 0;
    // Cancels a project that is not final; its leased units become failed, and its queued ones
    // too (a batch per transaction) unless `queued_later`: then fail_queued_units does (none of
    // them is leased meanwhile: the project is final).
    virtual Result<bool> cancel_project(const std::string& id, int64_t now_ms,
                                        bool queued_later = false) = 0;
    // Fails up to `limit` queued units of a final project: true while some remain.
    virtual Result<bool> fail_queued_units(const std::string& id, int64_t now_ms, int limit) = 0;
    // Cancelled projects that still have queued units (a cancel a server did not finish).
    virtual Result<std::vector<std::string>> final_projects_with_queued_units() = 0;
    // Deletes a project and everything of it at once (a huge one: start_deleting_project, then
    // delete_project_batch).
    virtual Result<bool> delete_project(const std::string& id) = 0;
    // Hides a project at once: state deleting, so that no lookup or listing shows it and none of
    // its units is leased; its leased units are failed. False if there is no such project.
    virtual Result<bool> start_deleting_project(const std::string& id, int64_t now_ms) = 0;
    // Deletes up to `limit` units of a project being deleted (with what goes with them), and the
    // project itself once it has none left: true while some remain.
    virtual Result<bool> delete_project_batch(const std::string& id, int limit) = 0;
    // Projects being deleted (to go on after a restart).
    virtual Result<std::vector<std::string>> projects_being_deleted() = 0;
    virtual Status set_frame_result(const std::string& project_id, const FrameResult& r) = 0;
    virtual Result<std::vector<FrameResult>> frame_results(const std::string& project_id) = 0;
    // Projects in state composing (to resume composition after a restart).
    virtual Result<std::vector<std::string>> projects_to_compose() = 0;

    // Work units
    virtual Result<std::vector<UnitRecord>> list_units(const std::string& project_id) = 0;
    // At most `limit` of a project's units with ids above `after_id`, by id (a page of a listing).
    virtual Result<std::vector<UnitRecord>> list_units_page(const std::string& project_id,
                                                            int64_t after_id, int limit) = 0;
    virtual Result<std::optional<UnitRecord>> get_unit(int64_t id) = 0;
    // In one transaction: the queued unit of highest project priority, then oldest project, then
    // lowest id, among projects that are queued or rendering and have not blocklisted the
    // provider (a render unit only once its frame's photon unit, if any, is done); marks it leased
    // to the provider with `lease` until now + lease_ms (attempts + 1) and its project rendering.
    // nullopt when there is nothing to do.
    virtual Result<std::optional<UnitRecord>> lease_next_unit(const std::string& provider_id,
                                                              const std::string& lease,
                                                              int64_t now_ms, int64_t lease_ms) = 0;
    // Up to leases.size() units as lease_next_unit leases one, in one transaction, the i-th
    // with leases[i]: fewer when the queue has fewer for the provider.
    virtual Result<std::vector<UnitRecord>> lease_next_units(const std::string& provider_id,
                                                             const std::vector<std::string>& leases,
                                                             int64_t now_ms, int64_t lease_ms) = 0;
    // Leases one given unit (an auction's award) like lease_next_unit: only if it is queued, its
    // project is queued or rendering and has not blocklisted the provider, and its frame's
    // photon unit (if any) is done. nullopt otherwise.
    virtual Result<std::optional<UnitRecord>> lease_unit(int64_t unit_id,
                                                         const std::string& provider_id,
                                                         const std::string& lease, int64_t now_ms,
                                                         int64_t lease_ms) = 0;
    // Queued units scheduled by auction, of projects that are queued or rendering, whose frame's
    // photon unit (if any) is done, by project priority, age and unit id.
    virtual Result<std::vector<UnitRecord>> queued_auction_units() = 0;
    // Finished analysis units of projects that are not final and have no render unit yet: their
    // results await the Analyst (after a restart, or a failed attempt).
    virtual Result<std::vector<int64_t>> unplanned_analyses() = 0;
    // The photon unit of a project's frame (nullopt: the project has none).
    virtual Result<std::optional<UnitRecord>> photon_unit(const std::string& project_id,
                                                          int frame) = 0;
    virtual Result<bool> is_blocklisted(const std::string& project_id,
                                        const std::string& provider_id) = 0;
    // The Analyst's plan: adds units to a project that is not final and replaces its settings
    // (with the prediction), in one transaction. kConflict when it has render units already
    // (another server sharing the database planned it first).
    virtual Status add_units(const std::string& project_id, const std::vector<UnitRecord>& units,
                             const std::string& settings_json, int64_t now_ms) = 0;
    // MAgArRO's re-plan of a deadline: replaces the settings of a project that is not final and
    // the params and work of those of `units` (by id) that are still queued and have no result
    // yet (a unit awaiting a validation copy keeps the parameters its first result was rendered
    // with), in one transaction. Returns how many units changed.
    virtual Result<int> replan_units(const std::string& project_id,
                                     const std::vector<UnitRecord>& units,
                                     const std::string& settings_json, int64_t now_ms) = 0;
    // Pushes the deadline of a unit still leased with `lease`; false if the lease moved on.
    virtual Result<bool> renew_lease(int64_t unit_id, const std::string& lease,
                                     int64_t deadline_ms) = 0;
    // Hands one lease back (the unit goes back to the queue) if it is still held with `lease`.
    virtual Result<bool> release_lease(int64_t unit_id, const std::string& lease) = 0;
    // Every (project, provider) pair of the blocklist.
    virtual Result<std::vector<std::pair<std::string, std::string>>> blocklist() = 0;
    // Units whose lease ran out go back to the queue. Returns how many.
    virtual Result<int> expire_leases(int64_t now_ms) = 0;
    // Stores a result (the Distributor checks first that the unit was leased to the provider).
    // Any result for a unit that is not done is accepted, even from an expired lease (tiles are
    // deterministic, so a late copy is as good as a fresh one); a second result for a done unit is
    // a duplicate and changes nothing. Updates the provider's figures (the unit's provider_id
    // becomes the provider that sent the result).
    //
    // Exact validation: `copies` (the Distributor's choice for a unit's first result) is how many
    // agreeing results the unit needs. Until it has them it goes back to the queue for a
    // provider that has not rendered it, of the same build. Equal SHA-256s agree; on a
    // disagreement one more copy is asked for, and when a hash has the majority the others'
    // providers are blocklisted everywhere and their unchecked results reset for re-rendering.
    //
    // `agreement`, when given, is what results are compared by instead of the hash: results that
    // are not bit-reproducible (MAgArRO's analysis) are given the key of an earlier result they
    // agree with by tolerance (Distributor::analysis_agreement). A key "EXACT|SOFT" convicts
    // only a provider whose EXACT part lost; one outvoted on SOFT alone is dropped, unblamed.
    virtual Result<CompleteResult> complete_unit(int64_t unit_id, const std::string& provider_id,
                                                 const std::string& result_hash,
                                                 const RenderReport& report, int64_t now_ms,
                                                 int copies = 1,
                                                 const std::string& agreement = "") = 0;
    // The results delivered for a unit (first first).
    virtual Result<std::vector<UnitResult>> unit_results(int64_t unit_id) = 0;
    // Units that wait for a validation copy since before `before_ms` (no other provider came) are
    // taken with the results they have, if those agree. Returns the projects made ready.
    // `now_ms` is their finish time (the statistics count them in the interval they settle in).
    virtual Result<std::vector<std::string>> settle_waiting_units(int64_t before_ms,
                                                                  int64_t now_ms) = 0;
    // Validation figures: results compared, and disagreements found.
    virtual Result<std::pair<int64_t, int64_t>> validation_counts() = 0;
    // Units whose result was accepted in [from_ms, to_ms).
    virtual Result<int64_t> units_done_between(int64_t from_ms, int64_t to_ms) = 0;
    // The units the machine rendered (and that are still on record) finished since `since_ms`,
    // by spans of `bucket_ms` from `since_ms`, oldest first; spans without any are left out.
    virtual Result<std::vector<MachineBucket>> machine_history(const std::string& provider_id,
                                                               int64_t since_ms,
                                                               int64_t bucket_ms) = 0;
    // Keeps a sample and forgets those older than `keep_since_ms`.
    virtual Status add_stats_sample(const StatsSample& sample, int64_t keep_since_ms) = 0;
    // The samples taken after `since_ms`, oldest first, at most `limit`.
    virtual Result<std::vector<StatsSample>> stats_samples(int64_t since_ms, int limit) = 0;
    // Units whose results were lost (a blob corrupt on disk) go back to the queue with their
    // results forgotten, and their project (composing or done) back to rendering. How many.
    virtual Result<int> requeue_units(const std::string& project_id,
                                      const std::vector<int64_t>& unit_ids, int64_t now_ms) = 0;
    // Every pool blob the store refers to: projects' manifests, and results (of units, of
    // validation copies, of frames). The files a manifest lists are the caller's to add.
    virtual Result<BlobReferences> blob_references() = 0;
    // A user's open projects (queued, rendering or composing) and their work units not yet done
    // (queued or leased): what the per-client limits count.
    virtual Result<std::pair<int64_t, int64_t>> open_work_of(const std::string& owner_id) = 0;
    // Records a failure of the unit on the provider (only while the provider holds `lease`),
    // blocklisting the provider or failing the project as `policy` says.
    virtual Result<FailOutcome> fail_unit(int64_t unit_id, const std::string& provider_id,
                                          const std::string& lease, const std::string& error,
                                          const FailurePolicy& policy, int64_t now_ms) = 0;
    // A provider that leaves hands back its leases.
    virtual Result<int> release_provider_units(const std::string& provider_id) = 0;
    // Whether the unit was ever leased to the provider (each lease is recorded).
    virtual Result<bool> was_leased_to(int64_t unit_id, const std::string& provider_id) = 0;

    // Providers (the Identifier)
    virtual Status create_provider(const ProviderRecord& p) = 0;
    virtual Result<std::optional<ProviderRecord>> get_provider(const std::string& id) = 0;
    virtual Result<std::vector<ProviderRecord>> list_providers() = 0;
    // A page of machines by registration (created_ms, then id) with the unit each holds: all
    // (owner_id empty) or one account's; after the machine `after`; at most `limit` (0: all).
    virtual Result<std::vector<ProviderListing>> list_providers_page(const std::string& owner_id,
                                                                     const std::string& after,
                                                                     int limit) = 0;
    // Heartbeat: last_seen = now (and speed if > 0); clears `left`.
    virtual Result<bool> touch_provider(const std::string& id, int64_t now_ms, double speed) = 0;
    virtual Result<bool> set_provider_left(const std::string& id, bool left) = 0;
    // The unit a provider holds a lease on now, if any (for the busy/idle state).
    virtual Result<std::optional<int64_t>> leased_unit_of(const std::string& provider_id) = 0;
    // How many of a user's machines are blocked (caught delivering a wrong result).
    virtual Result<int> blocked_machines_of(const std::string& owner_id) = 0;
    // An administrator clears a machine's block: it takes work again, untrusted (its agreeing
    // results start from zero, so validation checks every unit of it again); its disagreements
    // stay on record. False if the provider is unknown or was not blocked.
    virtual Result<bool> unblock_provider(const std::string& id) = 0;
    // What the machine may render now (the lease queries apply the same rule). An unknown or
    // blocked machine: nothing.
    virtual Result<WorkScope> work_scope_of(const std::string& provider_id) = 0;

    // Accounts
    // kConflict when the name is taken.
    virtual Status create_user(const UserRecord& u) = 0;
    virtual Result<std::optional<UserRecord>> get_user(const std::string& id) = 0;
    virtual Result<std::optional<UserRecord>> find_user(const std::string& name) = 0;
    virtual Result<std::vector<UserRecord>> list_users() = 0;
    // Replaces role, password hash and disabled; false if the user is unknown.
    virtual Result<bool> update_user(const UserRecord& u) = 0;
    // A user's own new password, in one transaction: only if its hash is still `old_hash` and the
    // account is enabled (else false, and nothing changes), and every token of the user but
    // `keep_token_id` is revoked.
    virtual Result<bool> change_password_hash(const std::string& user_id,
                                              const std::string& old_hash,
                                              const std::string& new_hash,
                                              const std::string& keep_token_id) = 0;
    virtual Status create_token(const TokenRecord& t) = 0;
    virtual Result<std::optional<TokenRecord>> find_token(const std::string& token_hash) = 0;
    virtual Result<std::vector<TokenRecord>> list_tokens(const std::string& user_id) = 0;
    // Revokes one token of the user; false if it has no such token.
    virtual Result<bool> delete_token(const std::string& user_id, const std::string& token_id) = 0;
    // Revokes every token of the user (a disabled account, a reset password). Returns how many.
    virtual Result<int> delete_user_tokens(const std::string& user_id) = 0;
    // Forgets tokens that expired before now. Returns how many.
    virtual Result<int> delete_expired_tokens(int64_t now_ms) = 0;

    // Render groups
    virtual Status create_group(const GroupRecord& g) = 0;  // kConflict when the name is taken
    virtual Result<std::optional<GroupRecord>> get_group(const std::string& id) = 0;
    // Groups the user owns or belongs to (any member state).
    virtual Result<std::vector<GroupRecord>> groups_of(const std::string& user_id) = 0;
    virtual Result<std::vector<GroupMember>> members(const std::string& group_id) = 0;
    // Adds or changes a membership.
    virtual Status set_member(const std::string& group_id, const std::string& user_id,
                              MemberState state) = 0;
    virtual Result<bool> remove_member(const std::string& group_id, const std::string& user_id) = 0;
    virtual Result<std::optional<MemberState>> membership(const std::string& group_id,
                                                          const std::string& user_id) = 0;

    // Statistics: online = seen within online_window_ms of now.
    virtual Result<SystemStats> system_stats(int64_t now_ms, int64_t online_window_ms) = 0;
};

// SQLite in WAL mode at `path` (created with the schema if new; migrated if old).
Result<std::unique_ptr<Store>> open_sqlite_store(const std::filesystem::path& path);
// A PostgreSQL database, by a libpq connection string or URI (postgresql://user@host:port/db):
// the same tables, migrated at open; several servers may share it.
Result<std::unique_ptr<Store>> open_postgres_store(const std::string& conninfo);
// A postgresql:// or postgres:// URI opens PostgreSQL, anything else is a SQLite file's path.
Result<std::unique_ptr<Store>> open_store(const std::string& where);
bool is_postgres_uri(const std::string& where);
// The URI with its password (if any) replaced by ***, for logs and messages.
std::string redacted_database(const std::string& where);

}  // namespace yafrid
