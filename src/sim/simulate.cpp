// The discrete-event simulation on the real scheduler (see simulate.h).
#include "sim/simulate.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <queue>

#include "grid/bid_model.h"
#include "optimize/partition.h"
#include "server/sched/scheduler.h"
#include "server/store/store.h"
#include "util/hash.h"

namespace yafrid {

namespace fs = std::filesystem;

namespace {

enum class EventType { kJoin, kRequest, kFinish, kFail, kLeave, kBid, kRoundClose, kTick };

struct Event {
    double t = 0;
    int64_t seq = 0;
    EventType type = EventType::kTick;
    int provider = -1;
    int64_t unit = 0;
    int64_t token = 0;  // kFinish: the render it ends; kBid: the round
    bool operator>(const Event& o) const { return t != o.t ? t > o.t : seq > o.seq; }
};

struct ProviderState {
    SimProvider spec;
    bool joined = false, alive = true, leaving = false, left = false;
    bool waiting = false;
    bool scene_loaded = false;
    int64_t unit = 0;  // rendering this unit (0: none)
    std::string lease;
    int64_t render_token = 0;
    double start_t = 0;
    int64_t bid_round = 0;
    BidModel bids;  // the agent's own arithmetic, as in the provider
    SimProviderResult result;
};

int64_t to_ms(double t) { return int64_t(std::llround(t * 1000.0)); }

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

class Simulation {
  public:
    Simulation(const std::vector<SimTask>& tasks, const std::vector<SimProvider>& providers,
               const SimOptions& options, Store& store)
        : tasks_(tasks), options_(options), store_(store), scheduler_(store, scheduler_options()) {
        for (const SimProvider& p : providers) {
            ProviderState s;
            s.spec = p;
            s.scene_loaded = p.has_scene;
            s.bids.set_speed(p.speed);
            if (s.spec.name.empty()) s.spec.name = fmt::format("sim-{}", providers_.size() + 1);
            s.result.name = s.spec.name;
            providers_.push_back(s);
        }
    }

    Result<SimResult> run() {
        ProjectRecord project;
        project.id = "sim";
        project.name = "simulation";
        project.manifest_hash = std::string(64, '0');
        project.settings_json = "{}";
        std::vector<UnitRecord> units;
        for (const SimTask& t : tasks_) {
            UnitRecord u;
            u.frame = t.frame;
            u.core = t.core;
            u.region = t.region;
            u.scheduling = options_.auction ? Scheduling::kAuction : Scheduling::kQueue;
            u.work = t.estimated_work > 0 ? t.estimated_work : t.work;
            units.push_back(u);
        }
        YAFRID_TRY(store_.create_project(project, units));
        auto stored = store_.list_units("sim");
        if (!stored.ok()) return stored.error();
        for (size_t i = 0; i < stored->size(); ++i) work_of_[(*stored)[i].id] = tasks_[i].work;
        YAFRID_TRY(scheduler_.refresh(0));

        for (size_t i = 0; i < providers_.size(); ++i) {
            const SimProvider& p = providers_[i].spec;
            push(p.join_s, EventType::kJoin, int(i));
            if (p.fail_s >= 0) push(p.fail_s, EventType::kFail, int(i));
            if (p.leave_s >= 0) push(p.leave_s, EventType::kLeave, int(i));
        }
        push(0.5, EventType::kTick);

        while (!events_.empty() && !done_) {
            Event e = events_.top();
            events_.pop();
            now_ = e.t;
            YAFRID_TRY(handle(e));
            if (!done_ && e.type == EventType::kTick && !anyone_can_work())
                return make_error(ErrorCode::kInvalidArgument,
                                  "the project cannot finish: at {:.1f} s every provider has "
                                  "failed or left with {} unit(s) not done",
                                  now_, int(tasks_.size()) - result_.units);
            if (e.type == EventType::kTick && now_ - last_progress_ > 3600)
                return make_error(ErrorCode::kInvalidArgument,
                                  "the project made no progress for an hour of simulated time "
                                  "at {:.1f} s ({} of {} unit(s) done): no provider may take "
                                  "what is left",
                                  now_, result_.units, int(tasks_.size()));
        }
        result_.makespan_s = last_result_ - first_lease_;
        result_.finished_s = last_result_;
        for (const ProviderState& p : providers_) result_.providers.push_back(p.result);
        return result_;
    }

  private:
    SchedulerOptions scheduler_options() const {
        SchedulerOptions so;
        so.lease_ms = int64_t(options_.lease_seconds) * 1000;
        so.agent_window_ms = int64_t(options_.poll_seconds + 5) * 1000;
        so.board.bid_window_ms = options_.bid_window_ms;
        return so;
    }

    void push(double t, EventType type, int provider = -1, int64_t unit = 0, int64_t token = 0) {
        events_.push(Event{t, next_seq_++, type, provider, unit, token});
    }

    bool anyone_can_work() const {
        for (const ProviderState& p : providers_)
            if (p.alive && !p.left && (!p.joined || !p.leaving || p.unit)) return true;
        return false;
    }

    Status handle(const Event& e) {
        ProviderState* p = e.provider >= 0 ? &providers_[size_t(e.provider)] : nullptr;
        switch (e.type) {
            case EventType::kJoin: {
                ProviderRecord r;
                r.id = p->spec.name;
                r.name = p->spec.name;
                r.token_hash = std::string(64, '0');
                r.threads = 1;
                r.speed = p->spec.speed;
                r.created_ms = r.last_seen_ms = to_ms(now_);
                YAFRID_TRY(store_.create_provider(r));
                p->joined = true;
                last_progress_ = now_;  // a newcomer may take what nobody could
                if (options_.auction) scheduler_.subscribe(p->spec.name, to_ms(now_));
                push(now_ + options_.latency_s, EventType::kRequest, e.provider);
                break;
            }
            case EventType::kRequest:
                YAFRID_TRY(offer(e.provider));
                break;
            case EventType::kFinish: {
                if (!p->alive || p->render_token != e.token) break;  // lost with its provider
                double render_s = work_of_[e.unit] / p->spec.speed;
                auto c = store_.complete_unit(e.unit, p->spec.name, "sim", render_s, render_s, "{}",
                                              to_ms(now_));
                if (!c.ok()) return c.error();
                if (c->outcome == CompleteOutcome::kAccepted) {
                    ++result_.units;
                    last_result_ = last_progress_ = now_;
                }
                if (c->project_ready) done_ = true;
                ++p->result.units;
                p->result.busy_s += now_ - p->start_t;
                p->bids.observe(estimate_of(e.unit), render_s);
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
                p->waiting = false;
                break;
            case EventType::kLeave:
                if (!p->alive || p->left) break;
                p->leaving = true;
                if (!p->unit) YAFRID_TRY(leave(*p));
                break;
            case EventType::kBid: {
                if (!p->alive || p->left) break;
                auto it = rounds_.find(e.token);
                if (it == rounds_.end()) break;
                BidSet b;
                b.agent = p->spec.name;
                b.round = e.token;
                b.ready_s = backlog(*p);
                for (const AuctionTask& t : it->second)
                    b.bids.push_back(Bid{t.unit_id, p->bids.seconds(t.work)});
                auto awards = scheduler_.bid(b, to_ms(now_));
                if (awards.ok() && !awards->empty()) ++result_.rounds;
                break;
            }
            case EventType::kRoundClose:
                if (!scheduler_.close_if_due(to_ms(now_)).empty()) ++result_.rounds;
                break;
            case EventType::kTick: {
                for (ProviderState& q : providers_) {
                    if (!q.alive || q.left || !q.joined) continue;
                    // Heartbeats: leases of live providers are renewed, agents stay subscribed.
                    if (q.unit)
                        (void)store_.renew_lease(
                            q.unit, q.lease, to_ms(now_) + int64_t(options_.lease_seconds) * 1000);
                    if (options_.auction) scheduler_.touch(q.spec.name, to_ms(now_));
                }
                auto n = scheduler_.tick(to_ms(now_));
                if (!n.ok()) return n.error();
                push(now_ + 0.5, EventType::kTick);
                break;
            }
        }
        return kick();
    }

    // What the agent still has to do: the rest of its current task and the tasks it has won.
    double backlog(const ProviderState& p) {
        double ready = 0;
        if (p.unit)
            ready += std::max(0.0, p.bids.seconds(estimate_of(p.unit)) - (now_ - p.start_t));
        for (int64_t u : scheduler_.awards_of(p.spec.name)) ready += p.bids.seconds(estimate_of(u));
        return ready;
    }

    double estimate_of(int64_t unit) {
        auto it = estimates_.find(unit);
        if (it != estimates_.end()) return it->second;
        auto u = store_.get_unit(unit);
        double w = u.ok() && u->has_value() ? (*u)->work : 0.0;
        estimates_[unit] = w;
        return w;
    }

    Status leave(ProviderState& p) {
        p.left = true;
        p.waiting = false;
        auto released = store_.release_provider_units(p.spec.name);
        if (!released.ok()) return released.error();
        if (options_.auction) (void)scheduler_.unsubscribe(p.spec.name);
        YAFRID_TRY(scheduler_.refresh(to_ms(now_)));
        return {};
    }

    // The provider asks for work (its request reached the server now).
    Status offer(int index) {
        ProviderState& p = providers_[size_t(index)];
        if (!p.alive || p.left || p.leaving || p.unit || !p.joined) return {};
        std::string lease = fmt::format("lease-{}", ++next_lease_);
        auto u = scheduler_.next_unit(p.spec.name, lease, to_ms(now_));
        if (!u.ok()) return u.error();
        if (!u->has_value()) {
            p.waiting = true;
            return {};
        }
        const UnitRecord& unit = **u;
        p.waiting = false;
        p.unit = unit.id;
        p.lease = lease;
        p.render_token = ++next_render_;
        p.start_t = now_;
        estimates_[unit.id] = unit.work;
        ++result_.leases;
        if (result_.leases == 1) first_lease_ = now_;
        double bw = options_.bandwidth_bytes_s;
        double duration = options_.latency_s + work_of_[unit.id] / p.spec.speed +
                          options_.unit_overhead_s + double(unit.region.area()) * 12.0 / bw +
                          options_.latency_s;
        if (!p.scene_loaded) {
            duration += options_.scene_bytes / bw + options_.scene_setup_s;
            p.scene_loaded = true;
        }
        push(now_ + duration, EventType::kFinish, index, unit.id, p.render_token);
        return {};
    }

    // After every event: waiting providers are offered work, agents get calls for proposals, and
    // the open round's window is watched.
    Status kick() {
        if (done_) return {};
        for (size_t i = 0; i < providers_.size(); ++i)
            if (providers_[i].waiting) YAFRID_TRY(offer(int(i)));
        if (!options_.auction) return {};
        for (size_t i = 0; i < providers_.size(); ++i) {
            ProviderState& p = providers_[i];
            if (!p.alive || p.left || !p.joined || p.leaving) continue;
            auto r = scheduler_.call_for(p.spec.name, to_ms(now_));
            if (!r || r->id == p.bid_round) continue;
            p.bid_round = r->id;
            rounds_[r->id] = r->tasks;  // the tasks offered (the same for every agent)
            // The call reaches the agent and its bid comes back.
            push(now_ + 2 * options_.latency_s, EventType::kBid, int(i), 0, r->id);
        }
        auto deadline = scheduler_.round_deadline();
        if (deadline && *deadline != watched_deadline_) {
            watched_deadline_ = *deadline;
            push(double(*deadline) / 1000.0 + 1e-6, EventType::kRoundClose);
        }
        return {};
    }

    // Simulation Private Members
    const std::vector<SimTask>& tasks_;
    SimOptions options_;
    Store& store_;
    Scheduler scheduler_;
    std::vector<ProviderState> providers_;
    std::priority_queue<Event, std::vector<Event>, std::greater<Event>> events_;
    std::map<int64_t, double> work_of_;    // unit -> real work
    std::map<int64_t, double> estimates_;  // unit -> estimated work
    std::map<int64_t, std::vector<AuctionTask>> rounds_;
    int64_t next_seq_ = 0, next_lease_ = 0, next_render_ = 0;
    int64_t watched_deadline_ = -1;
    double now_ = 0, first_lease_ = 0, last_result_ = 0;
    double last_progress_ = 0;  // the last accepted result (or the start)
    bool done_ = false;
    SimResult result_;
};

double median(std::vector<double> v) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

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
    Simulation sim(tasks, providers, options, **store);
    return sim.run();
}

Result<SimTrace> trace_from_json(const json& project, const json& units, const json& providers) {
    SimTrace trace;
    try {
        auto s = project_settings_from_json(project.at("settings"));
        if (!s.ok()) return s.error();
        trace.settings = *s;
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
    for (const SimTask& t : trace.tasks) {
        double per_pixel = t.work / double(std::max<long long>(1, t.region.area())) / frames;
        for (int y = t.core.y0; y < t.core.y1; ++y)
            for (int x = t.core.x0; x < t.core.x1; ++x) map.at(x, y) += float(per_pixel);
    }
    map.build_summed_table();
    return map;
}

std::vector<SimTask> uniform_tasks(const ImportanceMap& density, int size, int overlap,
                                   int frames) {
    std::vector<SimTask> tasks;
    int w = density.width(), h = density.height();
    if (size <= 0) size = std::max(w, h);
    for (int f = 0; f < frames; ++f)
        for (int y = 0; y < h; y += size)
            for (int x = 0; x < w; x += size) {
                SimTask t;
                t.frame = f;
                t.core = Region{x, y, std::min(x + size, w), std::min(y + size, h)};
                t.region =
                    Region{std::max(t.core.x0 - overlap, 0), std::max(t.core.y0 - overlap, 0),
                           std::min(t.core.x1 + overlap, w), std::min(t.core.y1 + overlap, h)};
                t.work = t.estimated_work = density.sum(t.region);
                tasks.push_back(t);
            }
    return tasks;
}

std::vector<SimTask> partition_tasks(const ImportanceMap& density, int levels, int frames,
                                     int min_tasks) {
    PartitionOptions o;
    o.min_tasks = min_tasks;
    std::vector<Zone> zones = partition(density, o, levels);
    std::vector<SimTask> tasks;
    for (int f = 0; f < frames; ++f)
        for (const Zone& z : zones) {
            SimTask t;
            t.frame = f;
            t.core = t.region = z.region;
            t.work = t.estimated_work = density.sum(z.region);
            tasks.push_back(t);
        }
    return tasks;
}

}  // namespace yafrid
