// The discrete-event simulation on the real scheduler (see simulate.h).
#include "sim/simulate.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <queue>
#include <set>

#include "grid/bid_model.h"
#include "optimize/partition.h"
#include "server/distributor.h"
#include "server/sched/blackboard.h"
#include "server/store/store.h"
#include "util/hash.h"

namespace yafrid {

namespace fs = std::filesystem;

namespace {

enum class EventType { kJoin, kRequest, kCall, kFinish, kFail, kLeave, kBid, kHeartbeat, kTimer };

struct Event {
    double t = 0;
    int64_t seq = 0;
    EventType type = EventType::kTimer;
    int provider = -1;
    int64_t unit = 0;
    int64_t token = 0;  // kFinish: the render it ends
    bool operator>(const Event& o) const { return t != o.t ? t > o.t : seq > o.seq; }
};

struct VirtualProvider {
    SimProvider spec;
    std::string id;  // the Identifier's
    bool joined = false, alive = true, leaving = false, left = false;
    bool scene_loaded = false;
    int64_t unit = 0;  // rendering this unit (0: none)
    std::string lease;
    int64_t render_token = 0;
    double start_t = 0;
    BidModel bids;  // the agent's own arithmetic, as in the provider
    SimProviderResult result;
};

int64_t to_ms(double t) { return int64_t(std::llround(t * 1000.0)); }

// A provider whose request for work is answered empty at once naps this long (as the agent does).
constexpr double kNapWhenNotHeldS = 0.5;

// A folder that is removed with the simulation.
struct TempFolder {
    fs::path path;
    TempFolder() {
        std::error_code ec;
        fs::path base =
            fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
        path = base / ("yafrid-sim-" + random_token(8));
    }
    ~TempFolder() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
};

DistributorSettings distributor_settings(const SimOptions& o) {
    DistributorSettings d;
    d.lease_seconds = o.lease_seconds;
    d.poll_seconds = o.poll_seconds;
    d.bid_window_ms = o.bid_window_ms;
    // Virtual providers do not lie; a validation copy would be one more unit to render, which
    // the traces the simulator learns from do not have (their servers ran without validation).
    d.validate_first = 0;
    d.validate_fraction = 0;
    d.registrations_per_hour = 0;  // the virtual providers are our own
    return d;
}

// The virtual providers and the event queue around the server's own Distributor: every lease,
// wait, award, expiry and reassignment is the Distributor's decision, on virtual time.
class Simulation {
  public:
    Simulation(const std::vector<SimTask>& tasks, const std::vector<SimProvider>& providers,
               const SimOptions& options, Store& store, Pool& pool, const FuzzyTuner& tuner,
               const fs::path& dir)
        : tasks_(tasks),
          options_(options),
          distributor_(
              DistributorContext{store, pool, dir / "scenes", tuner, [this] { return to_ms(now_); },
                                 [this](size_t) { return fmt::format("{}", ++tokens_); },
                                 [this](int64_t at) { wake_at(at); }, nullptr},
              distributor_settings(options)),
          store_(store),
          pool_(pool) {
        for (const SimProvider& p : providers) {
            VirtualProvider s;
            s.spec = p;
            s.scene_loaded = p.has_scene;
            s.bids.set_speed(p.speed);
            if (s.spec.name.empty()) s.spec.name = fmt::format("sim-{}", providers_.size() + 1);
            s.result.name = s.spec.name;
            providers_.push_back(s);
        }
    }

    Result<SimResult> run() {
        SimProject project = sim_project(tasks_, options_.auction);
        auto manifest = pool_.put(project.manifest);
        if (!manifest.ok()) return manifest.error();
        YAFRID_TRY(distributor_.add_project(project.record, project.units));
        auto stored = store_.list_units("sim");
        if (!stored.ok()) return stored.error();
        for (size_t i = 0; i < stored->size(); ++i) {
            work_of_[(*stored)[i].id] = tasks_[i].work;
            estimate_of_[(*stored)[i].id] = (*stored)[i].work;
        }

        for (size_t i = 0; i < providers_.size(); ++i) {
            const SimProvider& p = providers_[i].spec;
            push(p.join_s, EventType::kJoin, int(i));
            if (p.fail_s >= 0) push(p.fail_s, EventType::kFail, int(i));
            if (p.leave_s >= 0) push(p.leave_s, EventType::kLeave, int(i));
        }
        push(0.5, EventType::kHeartbeat);

        while (!events_.empty() && !done_) {
            Event e = events_.top();
            events_.pop();
            now_ = e.t;
            YAFRID_TRY(handle(e));
            if (done_ || e.type != EventType::kHeartbeat) continue;
            if (!anyone_can_work())
                return make_error(ErrorCode::kInvalidArgument,
                                  "the project cannot finish: at {:.1f} s every provider has "
                                  "failed or left with {} unit(s) not done",
                                  now_, int(tasks_.size()) - result_.units);
            if (now_ - last_progress_ > 3600)
                return make_error(ErrorCode::kInvalidArgument,
                                  "the project made no progress for an hour of simulated time "
                                  "at {:.1f} s ({} of {} unit(s) done): no provider may take "
                                  "what is left",
                                  now_, result_.units, int(tasks_.size()));
        }
        result_.makespan_s = last_result_ - first_lease_;
        result_.finished_s = last_result_;
        for (const VirtualProvider& p : providers_) result_.providers.push_back(p.result);
        return result_;
    }

  private:
    void record(SimAction::Kind kind, const VirtualProvider* p, int64_t unit = 0, double x = 0) {
        if (!options_.record_actions) return;
        SimAction a;
        a.kind = kind;
        a.t_ms = to_ms(now_);
        if (p) a.provider = p->spec.name;
        a.unit_id = unit;
        (kind == SimAction::kRegister ? a.speed : a.render_s) = x;
        actions_.push_back(a);
    }

    void push(double t, EventType type, int provider = -1, int64_t unit = 0, int64_t token = 0) {
        events_.push(Event{t, next_seq_++, type, provider, unit, token});
    }

    // The Distributor asks to be ticked then (a wait or an auction round ends).
    void wake_at(int64_t at_ms) {
        if (!timers_.insert(at_ms).second) return;
        push(std::max(now_, double(at_ms) / 1000.0), EventType::kTimer);
    }

    bool anyone_can_work() const {
        for (const VirtualProvider& p : providers_)
            if (p.alive && !p.left && (!p.joined || !p.leaving || p.unit)) return true;
        return false;
    }

    bool active(const VirtualProvider& p) const { return p.alive && !p.left && p.joined; }

    Status handle(const Event& e) {
        VirtualProvider* p = e.provider >= 0 ? &providers_[size_t(e.provider)] : nullptr;
        switch (e.type) {
            case EventType::kJoin: {
                record(SimAction::kRegister, p, 0, p->spec.speed);
                auto c = distributor_.register_provider(
                    ProviderRegistration{p->spec.name, 1, p->spec.speed, options_.auction, ""});
                if (!c.ok()) return c.error();
                p->id = c->id;
                p->joined = true;
                last_progress_ = now_;  // a newcomer may take what nobody could
                push(now_ + options_.latency_s, EventType::kRequest, e.provider);
                if (options_.auction) push(now_ + options_.latency_s, EventType::kCall, e.provider);
                break;
            }
            case EventType::kRequest:
                if (active(*p) && !p->leaving && !p->unit) request_work(e.provider);
                break;
            case EventType::kCall:
                if (active(*p) && !p->leaving) request_call(e.provider);
                break;
            case EventType::kFinish: {
                if (!p->alive || p->render_token != e.token) break;  // lost with its provider
                double render_s = work_of_[e.unit] / p->spec.speed;
                RenderReport report;
                report.render_seconds = report.cpu_seconds = render_s;
                record(SimAction::kComplete, p, e.unit, render_s);
                auto c = distributor_.complete(p->id, e.unit, "sim", report);
                if (!c.ok()) return c.error();
                if (*c == CompleteOutcome::kAccepted) {
                    ++result_.units;
                    last_result_ = last_progress_ = now_;
                    if (result_.units == int(tasks_.size())) done_ = true;
                }
                ++p->result.units;
                p->result.busy_s += now_ - p->start_t;
                p->bids.observe(estimate_of_[e.unit], render_s);
                p->unit = 0;
                if (p->leaving) {
                    YAFRID_TRY(leave(*p));
                } else {
                    push(now_ + options_.latency_s, EventType::kRequest, e.provider);
                }
                break;
            }
            case EventType::kFail:
                // kill -9: no result, no goodbye; the lease runs out, the board forgets it later.
                p->alive = false;
                break;
            case EventType::kLeave:
                if (!p->alive || p->left) break;
                p->leaving = true;
                if (!p->unit) YAFRID_TRY(leave(*p));
                break;
            case EventType::kBid: {
                if (!active(*p)) break;
                auto it = calls_.find(e.token);
                if (it == calls_.end()) break;
                BidSet b;
                b.agent = p->id;
                b.round = it->second.round;
                b.ready_s = backlog(*p);
                for (const OfferedTask& t : it->second.tasks)
                    b.bids.push_back(Bid{t.unit_id, p->bids.seconds(t.work)});
                calls_.erase(it);
                if (options_.record_actions) {
                    record(SimAction::kBid, p);
                    actions_.back().bids = b;
                }
                // A round closed before the bid came (409) is an agent's lot, as on the grid.
                if (distributor_.bid(b).ok()) rounds_bid_.insert(b.round);
                result_.rounds = int(rounds_bid_.size());
                push(now_ + options_.latency_s, EventType::kCall, e.provider);
                break;
            }
            case EventType::kHeartbeat: {
                for (VirtualProvider& q : providers_) {
                    if (!active(q)) continue;
                    // Heartbeats: leases of live providers are renewed, agents stay subscribed.
                    Heartbeat beat;
                    beat.provider_id = q.id;
                    if (q.unit) {
                        beat.unit_id = q.unit;
                        beat.lease = q.lease;
                    }
                    record(SimAction::kHeartbeat, &q, q.unit);
                    auto renewed = distributor_.heartbeat(beat);
                    if (!renewed.ok()) return renewed.error();
                }
                record(SimAction::kTick, nullptr);
                distributor_.tick();
                push(now_ + 0.5, EventType::kHeartbeat);
                break;
            }
            case EventType::kTimer:
                timers_.erase(to_ms(now_));
                record(SimAction::kTick, nullptr);
                distributor_.tick();
                break;
        }
        return {};
    }

    // The provider asks for work (its request reached the server now) and waits for it.
    void request_work(int index) {
        record(SimAction::kRequestWork, &providers_[size_t(index)]);
        double asked = now_;
        distributor_.request_work(
            providers_[size_t(index)].id, int64_t(options_.poll_seconds) * 1000,
            [this, index, asked](Result<std::optional<WorkAssignment>> work) {
                VirtualProvider& p = providers_[size_t(index)];
                if (!active(p)) return;  // killed: the lease runs out
                if (!work.ok() || !work->has_value()) {
                    // Nothing (or an error): it asks again, as the provider does; an answer that
                    // came at once (a server that holds no long polls) makes it nap first.
                    double nap = now_ == asked ? kNapWhenNotHeldS : 0.0;
                    push(now_ + std::max(options_.latency_s, nap), EventType::kRequest, index);
                    return;
                }
                start(p, index, **work);
            });
    }

    void start(VirtualProvider& p, int index, const WorkAssignment& w) {
        p.unit = w.unit_id;
        p.lease = w.lease;
        p.render_token = ++next_render_;
        p.start_t = now_;
        ++result_.leases;
        if (result_.leases == 1) first_lease_ = now_;
        decisions_.push_back(SimDecision{to_ms(now_), p.spec.name, w.unit_id});
        double bw = options_.bandwidth_bytes_s;
        double duration = options_.latency_s + work_of_[w.unit_id] / p.spec.speed +
                          options_.unit_overhead_s + double(w.region.area()) * 12.0 / bw +
                          options_.latency_s;
        if (!p.scene_loaded) {
            duration += options_.scene_bytes / bw + options_.scene_setup_s;
            p.scene_loaded = true;
        }
        push(now_ + duration, EventType::kFinish, index, w.unit_id, p.render_token);
    }

    // The agent asks for a call for proposals and waits for one; its bid comes back later.
    void request_call(int index) {
        record(SimAction::kCall, &providers_[size_t(index)]);
        double asked = now_;
        distributor_.request_call(
            providers_[size_t(index)].id, int64_t(options_.poll_seconds) * 1000,
            [this, index, asked](std::optional<CallForProposals> c) {
                if (!active(providers_[size_t(index)])) return;
                if (!c) {
                    // As for work: an empty answer that came at once makes the agent nap first.
                    double nap = now_ == asked ? kNapWhenNotHeldS : 0.0;
                    push(now_ + std::max(options_.latency_s, nap), EventType::kCall, index);
                    return;
                }
                int64_t token = ++next_call_;
                calls_[token] = std::move(*c);
                // The call reaches the agent and its bid comes back.
                push(now_ + 2 * options_.latency_s, EventType::kBid, index, 0, token);
            });
    }

    // What the agent still has to do: the rest of its current task and the tasks it has won.
    double backlog(const VirtualProvider& p) {
        double ready = 0;
        if (p.unit)
            ready += std::max(0.0, p.bids.seconds(estimate_of_[p.unit]) - (now_ - p.start_t));
        for (int64_t u : distributor_.scheduler().awards_of(p.id))
            ready += p.bids.seconds(estimate_of_[u]);
        return ready;
    }

    Status leave(VirtualProvider& p) {
        p.left = true;
        record(SimAction::kLeave, &p);
        auto left = distributor_.leave(p.id);
        if (!left.ok()) return left.error();
        return {};
    }

    // Simulation Private Members
    const std::vector<SimTask>& tasks_;
    SimOptions options_;
    int64_t tokens_ = 0;
    Distributor distributor_;
    Store& store_;
    Pool& pool_;
    std::vector<VirtualProvider> providers_;
    std::priority_queue<Event, std::vector<Event>, std::greater<Event>> events_;
    std::set<int64_t> timers_;                   // ticks asked for, not run yet
    std::set<int64_t> rounds_bid_;               // auctions some agent bid in
    std::map<int64_t, double> work_of_;          // unit -> real work
    std::map<int64_t, double> estimate_of_;      // unit -> estimated work
    std::map<int64_t, CallForProposals> calls_;  // calls on their way to their agents
    int64_t next_seq_ = 0, next_render_ = 0, next_call_ = 0;
    double now_ = 0, first_lease_ = 0, last_result_ = 0;
    double last_progress_ = 0;  // the last accepted result (or the start)
    bool done_ = false;

  public:
    SimResult result_;
    std::vector<SimDecision> decisions_;
    std::vector<SimAction> actions_;
};

double median(std::vector<double> v) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

SimProject sim_project(const std::vector<SimTask>& tasks, bool auction) {
    SimProject p;
    // A project the Distributor can hand out: a manifest (to put in the pool), default settings.
    p.manifest = to_json(SceneManifest{"sim.obj", {{"sim.obj", sha256_hex("")}}}).dump();
    p.record.id = "sim";
    p.record.name = "simulation";
    p.record.manifest_hash = sha256_hex(p.manifest);
    p.record.settings_json = to_json(ProjectSettings{}).dump();
    for (const SimTask& t : tasks) {
        UnitRecord u;
        u.frame = t.frame;
        u.core = t.core;
        u.region = t.region;
        u.scheduling = auction ? Scheduling::kAuction : Scheduling::kQueue;
        u.work = t.estimated_work > 0 ? t.estimated_work : t.work;
        p.units.push_back(u);
    }
    return p;
}

double predicted_finish(const std::vector<SimTask>& tasks,
                        const std::vector<SimProvider>& providers, double scale) {
    std::vector<double> works, speeds;
    for (const SimTask& t : tasks)
        works.push_back((t.estimated_work > 0 ? t.estimated_work : t.work) * scale);
    for (const SimProvider& p : providers)
        if (p.join_s <= 0) speeds.push_back(p.speed);
    return predict_makespan(std::move(works), speeds);
}

Result<SimDeadlineResult> simulate_deadline(const std::vector<SimTask>& tasks, int spp,
                                            const std::vector<SimProvider>& providers,
                                            const SimOptions& options, double deadline_s,
                                            int max_spp) {
    if (spp < 1)
        return make_error(ErrorCode::kInvalidArgument,
                          "deadline: the tasks' spp must be at least 1");
    if (!(deadline_s > 0) || !std::isfinite(deadline_s))
        return make_error(ErrorCode::kInvalidArgument, "deadline: {} s is not a positive time",
                          deadline_s);
    auto finish = [&](int n) { return predicted_finish(tasks, providers, double(n) / spp); };
    SimDeadlineResult out;
    // The predicted finish grows with the samples: the most that fit, by bisection.
    int lo = 1, hi = std::max(1, max_spp);
    if (finish(lo) <= deadline_s) {  // else even one sample is late: the plan takes one
        out.on_time = true;
        while (lo < hi) {
            const int mid = lo + (hi - lo + 1) / 2;
            if (finish(mid) <= deadline_s)
                lo = mid;
            else
                hi = mid - 1;
        }
    }
    out.spp = lo;
    out.predicted_s = finish(lo);
    std::vector<SimTask> scaled = tasks;
    const double k = double(lo) / spp;
    for (SimTask& t : scaled) {
        t.work *= k;
        t.estimated_work *= k;
    }
    auto run = simulate(scaled, providers, options);
    if (!run.ok()) return run.error();
    out.run = std::move(*run);
    return out;
}

Result<SimResult> simulate(const std::vector<SimTask>& tasks,
                           const std::vector<SimProvider>& providers, const SimOptions& options) {
    if (tasks.empty()) return make_error(ErrorCode::kInvalidArgument, "nothing to simulate");
    if (providers.empty())
        return make_error(ErrorCode::kInvalidArgument, "simulate: at least one provider");
    for (const SimProvider& p : providers)
        if (!(p.speed > 0))
            return make_error(ErrorCode::kInvalidArgument, "provider '{}': speed must be > 0",
                              p.name);
    TempFolder dir;
    auto store = open_sqlite_store(dir.path / "sim.db");
    if (!store.ok()) return store.error();
    Pool pool(dir.path / "pool");
    // The Analyst does not run here (the tasks are given), but the Distributor holds a rule base.
    auto tuner = FuzzyTuner::load_default();
    if (!tuner.ok()) return tuner.error();
    Simulation sim(tasks, providers, options, **store, pool, **tuner, dir.path);
    auto result = sim.run();
    if (result.ok()) {
        result->decisions = std::move(sim.decisions_);
        result->actions = std::move(sim.actions_);
    }
    return result;
}

Result<SimTrace> trace_from_json(const json& project, const json& units, const json& providers) {
    SimTrace trace;
    try {
        auto s = project_settings_from_json(project.at("settings"));
        if (!s.ok()) return s.error();
        trace.settings = *s;
        // A project saved by a server from before edge sums says nothing of them: its tiles
        // traced the ring (the store's migration 15 says the same of such projects).
        if (project.at("settings").is_object() && !project.at("settings").contains("edge_sums"))
            trace.settings.edge_sums = false;
        std::map<std::string, double> speed;
        for (const json& p : providers.at("providers"))
            speed[p.at("id").get<std::string>()] = p.at("speed").get<double>();
        struct Done {
            std::string provider;
            int64_t leased = 0, finished = 0;
            double render = 0;
        };
        std::map<std::string, std::vector<Done>> by_provider;
        std::vector<std::string> order;
        int64_t first = 0, last = 0;
        std::string analysis_provider;
        double analysis_extra = 0;
        // A provider descheduled while it rendered a unit (its machine busy with other work,
        // its process stopped) took longer than the unit's work: its CPU time over its threads,
        // against the wall time, falls well below what it is on the provider's other units. Such
        // a unit's render time is its CPU time over threads at the provider's usual ratio.
        // (A unit of fewer of the renderer's 16-px tiles than threads keeps only that many busy.)
        auto cpu_per_wall = [](const json& u) -> std::optional<double> {
            const json& used = u.contains("used") ? u.at("used") : json();
            int threads = used.is_object() ? used.value("threads", 0) : 0;
            double cpu = u.value("cpu_seconds", 0.0), wall = u.value("render_seconds", 0.0);
            if (threads <= 0 || !(cpu > 0) || !(wall > 0)) return std::nullopt;
            auto r = region_from_json(u.at("region"), "region");
            if (!r.ok() || r->empty()) return std::nullopt;
            int64_t tiles =
                int64_t((r->x1 + 15) / 16 - r->x0 / 16) * ((r->y1 + 15) / 16 - r->y0 / 16);
            double busy = double(std::min<int64_t>(threads, std::max<int64_t>(1, tiles)));
            return cpu / busy / wall;
        };
        std::map<std::string, std::vector<double>> ratios;
        for (const json& u : units.at("units")) {
            if (u.value("kind", "render") != "render" || u.at("state") != "done") continue;
            if (auto r = cpu_per_wall(u))
                ratios[u.at("provider_id").get<std::string>()].push_back(*r);
        }
        std::map<std::string, double> usual;
        for (auto& [prov, rs] : ratios) usual[prov] = median(rs);
        for (const json& u : units.at("units")) {
            if (u.value("kind", "render") == "analysis" && u.at("state") == "done") {
                // The analysis unit loaded the scene on its provider: it pays no setup later.
                trace.had_analysis = true;
                analysis_provider = u.at("provider_id").get<std::string>();
                analysis_extra =
                    double(u.at("finished_ms").get<int64_t>() - u.at("leased_ms").get<int64_t>()) /
                        1000.0 -
                    u.at("render_seconds").get<double>();
                continue;
            }
            if (u.value("kind", "render") != "render" || u.at("state") != "done") continue;
            std::string prov = u.at("provider_id").get<std::string>();
            auto sp = speed.find(prov);
            if (sp == speed.end() || !(sp->second > 0))
                return make_error(ErrorCode::kInvalidArgument,
                                  "units: unit {} was rendered by '{}', whose speed is unknown",
                                  u.value("id", 0), prov);
            SimTask t;
            t.frame = u.at("frame").get<int>();
            auto core = region_from_json(u.at("core"), "core");
            auto region = region_from_json(u.at("region"), "region");
            if (!core.ok()) return core.error();
            if (!region.ok()) return region.error();
            t.core = *core;
            t.region = *region;
            double render = u.at("render_seconds").get<double>();
            if (auto r = cpu_per_wall(u); r && *r < 0.8 * usual[prov])
                render *= *r / usual[prov];  // descheduled: its CPU time at the usual ratio
            t.work = render * sp->second;
            t.estimated_work = u.value("work", 0.0);
            trace.tasks.push_back(t);
            if (!by_provider.count(prov)) order.push_back(prov);
            Done d{prov, u.at("leased_ms").get<int64_t>(), u.at("finished_ms").get<int64_t>(),
                   render};
            by_provider[prov].push_back(d);
            if (!first || d.leased < first) first = d.leased;
            last = std::max(last, d.finished);
        }
        if (trace.tasks.empty())
            return make_error(ErrorCode::kInvalidArgument,
                              "units: no finished render unit to learn costs from");
        for (size_t i = 0; i < order.size(); ++i) {
            trace.speeds.push_back(speed[order[i]]);
            if (order[i] == analysis_provider) trace.analysis_provider = int(i);
        }
        trace.measured_makespan_s = double(last - first) / 1000.0;
        // Per unit, the time a provider spends besides rendering: on the unit (download, upload)
        // and between units (asking for the next one).
        std::vector<double> on_unit, between;
        for (auto& [prov, ds] : by_provider) {
            std::sort(ds.begin(), ds.end(),
                      [](const Done& a, const Done& b) { return a.leased < b.leased; });
            for (size_t i = 0; i < ds.size(); ++i) {
                on_unit.push_back(double(ds[i].finished - ds[i].leased) / 1000.0 - ds[i].render);
                if (i + 1 < ds.size())
                    between.push_back(double(ds[i + 1].leased - ds[i].finished) / 1000.0);
            }
        }
        trace.unit_overhead_s = std::max(0.0, median(on_unit) + median(between));
        // A provider's first unit also loads the scene and builds its BVH (or its analysis unit
        // did): the longest such extra is what a provider new to the scene pays.
        double setup = analysis_extra - median(on_unit);
        for (auto& [prov, ds] : by_provider)
            if (prov != analysis_provider)
                setup = std::max(setup, double(ds[0].finished - ds[0].leased) / 1000.0 -
                                            ds[0].render - median(on_unit));
        trace.scene_setup_s = std::max(0.0, setup);
    } catch (const json::exception& e) {
        return make_error(ErrorCode::kParse, "trace: {}", e.what());
    }
    return trace;
}

ImportanceMap cost_density(const SimTrace& trace) {
    const ProjectSettings& s = trace.settings;
    ImportanceMap map(s.width, s.height);
    int frames = s.frame_last - s.frame_first + 1;
    bool blended = false;
    for (const SimTask& t : trace.tasks) blended = blended || !(t.region == t.core);
    const Region frame{0, 0, s.width, s.height};
    for (const SimTask& t : trace.tasks) {
        // The unit traced the ring around its region too, unless it handed in edge sums (and a
        // whole frame has no ring).
        const bool ring = traces_ring(s.pixel_filter, s.edge_sums, blended);
        const long long traced = (ring ? grow_region(t.region, 1, s.width, s.height)
                                       : intersect_regions(t.region, frame))
                                     .area();
        double per_pixel = t.work / double(std::max<long long>(1, traced)) / frames;
        for (int y = t.core.y0; y < t.core.y1; ++y)
            for (int x = t.core.x0; x < t.core.x1; ++x) map.at(x, y) += float(per_pixel);
    }
    map.build_summed_table();
    return map;
}

bool traces_ring(PixelFilter filter, bool edge_sums, bool blended) {
    return filter == PixelFilter::kSplat && (!edge_sums || blended);
}

std::vector<SimTask> uniform_tasks(const ImportanceMap& density, int size, int overlap, int frames,
                                   bool ring) {
    std::vector<SimTask> tasks;
    int w = density.width(), h = density.height();
    if (size <= 0) size = std::max(w, h);
    for (int f = 0; f < frames; ++f)
        for (int y = 0; y < h; y += size)
            for (int x = 0; x < w; x += size) {
                SimTask t;
                t.frame = f;
                t.core = Region{x, y, std::min(x + size, w), std::min(y + size, h)};
                t.region = grow_region(t.core, overlap, w, h);
                t.work = t.estimated_work = density.sum(grow_region(t.region, ring ? 1 : 0, w, h));
                tasks.push_back(t);
            }
    return tasks;
}

std::vector<SimTask> partition_tasks(const ImportanceMap& density, int levels, int frames,
                                     bool ring, int providers) {
    PartitionOptions o;
    o.min_tasks = kTasksPerProvider * std::max(providers, 0);
    std::vector<Region> zones;
    for (const Zone& z : partition(density, o, levels)) zones.push_back(z.region);
    const std::vector<Piece> pieces = split_for_agents(
        density, zones, size_t(kPiecesPerProvider) * size_t(std::max(providers, 0)));
    std::vector<SimTask> tasks;
    for (int f = 0; f < frames; ++f)
        for (const Piece& p : pieces) {
            SimTask t;
            t.frame = f;
            t.core = t.region = p.region;
            t.work = t.estimated_work =
                density.sum(grow_region(p.region, ring ? 1 : 0, density.width(), density.height()));
            tasks.push_back(t);
        }
    return tasks;
}

}  // namespace yafrid
