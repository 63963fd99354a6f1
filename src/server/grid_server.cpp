// The Yafrid server: routes, the Distributor, the Identifier and Statistics.
#include "server/grid_server.h"

#include <spdlog/spdlog.h>

#include <boost/asio.hpp>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <fstream>
#include <list>
#include <mutex>
#include <set>
#include <thread>

#include "grid/wire.h"
#include "optimize/fuzzy_tuner.h"
#include "optimize/importance_map.h"
#include "optimize/partition.h"
#include "scene/scene.h"
#include "server/analyst.h"
#include "server/compose.h"
#include "server/http/http_server.h"
#include "server/pool.h"
#include "server/sched/scheduler.h"
#include "server/store/store.h"
#include "util/files.h"
#include "util/hash.h"

namespace yafrid {

namespace fs = std::filesystem;

namespace {

int64_t system_now_ms() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
}

HttpResponse ok_json(const json& j, int status = 200) {
    return HttpResponse::json(status, j.dump());
}

HttpResponse bad_request(const std::string& message) {
    return HttpResponse::error(400, "invalid_argument", message);
}

// Cuts a frame into work units: tiles of `workunit` pixels grown by `overlap`, or one unit per
// frame when workunit is 0 or covers the frame (coarse-grained, for animations).
std::vector<UnitRecord> make_units(const std::string& project_id, const ProjectSettings& s) {
    std::vector<UnitRecord> units;
    for (int frame = s.frame_first; frame <= s.frame_last; ++frame) {
        int size = s.workunit;
        if (size <= 0 || (size >= s.width && size >= s.height)) {
            UnitRecord u;
            u.project_id = project_id;
            u.frame = frame;
            u.region = u.core = Region{0, 0, s.width, s.height};
            units.push_back(u);
            continue;
        }
        for (int y = 0; y < s.height; y += size) {
            for (int x = 0; x < s.width; x += size) {
                UnitRecord u;
                u.project_id = project_id;
                u.frame = frame;
                u.core = Region{x, y, std::min(x + size, s.width), std::min(y + size, s.height)};
                u.region =
                    Region{std::max(u.core.x0 - s.overlap, 0), std::max(u.core.y0 - s.overlap, 0),
                           std::min(u.core.x1 + s.overlap, s.width),
                           std::min(u.core.y1 + s.overlap, s.height)};
                units.push_back(u);
            }
        }
    }
    return units;
}

// A client's own task plan (MAgArRO's partition and per-task parameters): each task's core
// rectangle, the region it renders (core plus blend band) and its light samples and depth. The
// cores must tile the frame exactly; the plan applies to every frame of the project.
Result<std::vector<UnitRecord>> units_from_plan(const std::string& project_id,
                                                const ProjectSettings& s, const json& plan) {
    if (!plan.is_array() || plan.empty() || plan.size() > 100000) {
        return make_error(ErrorCode::kInvalidArgument, "units: expected 1 to 100000 tasks");
    }
    std::vector<uint8_t> covered(size_t(s.width) * s.height, 0);
    std::vector<UnitRecord> tasks;
    for (size_t i = 0; i < plan.size(); ++i) {
        std::string where = fmt::format("units[{}]", i);
        const json& t = plan[i];
        if (!t.is_object() || !t.contains("core"))
            return make_error(ErrorCode::kInvalidArgument, "{}: expected {{\"core\", \"region\"}}",
                              where);
        auto core = region_from_json(t["core"], where + ".core");
        if (!core.ok()) return core.error();
        auto region = region_from_json(t.value("region", t["core"]), where + ".region");
        if (!region.ok()) return region.error();
        if (core->x1 > s.width || core->y1 > s.height || region->x1 > s.width ||
            region->y1 > s.height)
            return make_error(ErrorCode::kInvalidArgument, "{}: outside the {}x{} frame", where,
                              s.width, s.height);
        if (core->x0 < region->x0 || core->y0 < region->y0 || core->x1 > region->x1 ||
            core->y1 > region->y1)
            return make_error(ErrorCode::kInvalidArgument,
                              "{}: the core must lie inside the region", where);
        for (int y = core->y0; y < core->y1; ++y)
            for (int x = core->x0; x < core->x1; ++x)
                if (covered[size_t(y) * s.width + x]++)
                    return make_error(ErrorCode::kInvalidArgument,
                                      "{}: overlaps another task's core at pixel {},{}", where, x,
                                      y);
        int ls = t.value("light_samples", s.light_samples),
            depth = t.value("max_depth", s.max_depth);
        if (ls < 0 || ls > 1024 || depth < 0 || depth > 1024)
            return make_error(ErrorCode::kInvalidArgument,
                              "{}: light_samples and max_depth must be in 0..1024", where);
        UnitRecord u;
        u.project_id = project_id;
        u.core = *core;
        u.region = *region;
        u.params_json = json{{"light_samples", ls}, {"max_depth", depth}}.dump();
        tasks.push_back(u);
    }
    for (size_t i = 0; i < covered.size(); ++i)
        if (!covered[i])
            return make_error(ErrorCode::kInvalidArgument,
                              "units: pixel {},{} is in no task's core", int(i % s.width),
                              int(i / s.width));
    std::vector<UnitRecord> units;
    for (int frame = s.frame_first; frame <= s.frame_last; ++frame)
        for (UnitRecord u : tasks) {
            u.frame = frame;
            units.push_back(std::move(u));
        }
    return units;
}

json project_json(const ProjectRecord& p, const std::vector<UnitRecord>& units,
                  const std::vector<FrameResult>& results, int64_t now_ms) {
    int done = 0, leased = 0;
    double cpu = 0;
    // The render units' span, from the first lease to the last result (after any analysis).
    int64_t render_first = 0, render_last = 0;
    double analysis_seconds = 0;
    for (const UnitRecord& u : units) {
        if (u.state == UnitState::kDone) {
            ++done;
            if (u.kind == UnitKind::kAnalysis) {
                analysis_seconds = double(u.finished_ms - u.leased_ms) / 1000.0;
                continue;
            }
            cpu += u.cpu_seconds;
            if (!render_first || u.leased_ms < render_first) render_first = u.leased_ms;
            render_last = std::max(render_last, u.finished_ms);
        }
        if (u.state == UnitState::kLeased) ++leased;
    }
    json settings = json::parse(p.settings_json, nullptr, false);
    int64_t end = p.finished_ms ? p.finished_ms : now_ms;
    double wall = p.started_ms ? double(end - p.started_ms) / 1000.0 : 0.0;
    json frames = json::array();
    for (const FrameResult& r : results)
        frames.push_back({{"frame", r.frame}, {"exr", r.exr_hash}, {"png", r.png_hash}});
    bool analyzing = !units.empty() && units.size() == 1 && units[0].kind == UnitKind::kAnalysis &&
                     !is_final(p.state);
    return json{
        {"id", p.id},
        {"name", p.name},
        {"state", project_state_name(p.state)},
        {"phase", analyzing ? "analysis" : project_state_name(p.state)},
        {"priority", p.priority},
        {"error", p.error},
        {"settings", settings},
        {"created_ms", p.created_ms},
        {"started_ms", p.started_ms},
        {"finished_ms", p.finished_ms},
        {"units_total", int(units.size())},
        {"units_done", done},
        {"units_leased", leased},
        {"cpu_seconds", cpu},
        {"wall_seconds", wall},
        {"speedup", wall > 0 ? cpu / wall : 0.0},
        {"analysis_seconds", analysis_seconds},
        {"render_wall_seconds", render_first ? double(render_last - render_first) / 1000.0 : 0.0},
        {"results", frames}};
}

json unit_json(const UnitRecord& u) {
    return json{
        {"id", u.id},
        {"frame", u.frame},
        {"region", to_json(u.region)},
        {"core", to_json(u.core)},
        {"state", unit_state_name(u.state)},
        {"attempts", u.attempts},
        {"provider_id", u.provider_id},
        {"render_seconds", u.render_seconds},
        {"cpu_seconds", u.cpu_seconds},
        {"params", json::parse(u.params_json.empty() ? "{}" : u.params_json, nullptr, false)},
        {"error", u.error},
        {"kind", unit_kind_name(u.kind)},
        {"scheduling", scheduling_name(u.scheduling)},
        {"work", u.work},
        {"leased_ms", u.leased_ms},
        {"finished_ms", u.finished_ms}};
}

}  // namespace

struct GridServer::Impl {
    ServerOptions options;
    std::unique_ptr<Store> store;
    std::unique_ptr<Pool> pool;
    std::unique_ptr<Scheduler> scheduler;
    std::unique_ptr<FuzzyTuner> tuner;  // the Analyst's rule base
    HttpServer http;
    std::unique_ptr<boost::asio::steady_timer> tick_timer;

    // Providers waiting for work (long polls).
    struct Waiter {
        std::string provider_id;
        Respond respond;
        std::shared_ptr<boost::asio::steady_timer> timer;
        std::mutex timer_mutex;  // a timer is not safe to arm and cancel from two threads at once
        std::list<std::shared_ptr<Waiter>>* list = nullptr;  // waiters or cfp_waiters
        bool done = false;
        bool offering = false;     // a thread is leasing for this waiter
        bool offer_again = false;  // work came meanwhile: that thread tries again
    };
    std::mutex waiters_mutex;
    std::list<std::shared_ptr<Waiter>> waiters;
    // Agents waiting for a call for proposals (long polls on the blackboard).
    std::list<std::shared_ptr<Waiter>> cfp_waiters;
    std::unique_ptr<boost::asio::steady_timer> round_timer;
    std::mutex round_timer_mutex;
    std::deque<int64_t> analysis_queue;  // analysis units whose result awaits the Analyst
    std::set<int64_t> analysis_pending;

    // Composition runs off the io threads.
    std::mutex compose_mutex;
    std::condition_variable compose_cv;
    std::deque<std::string> compose_queue;
    std::set<std::string> compose_pending;
    std::thread compose_thread;
    bool stopping = false;
    int port = 0;
    int64_t ticks = 0;

    explicit Impl(const ServerOptions& o)
        : options(o), http(HttpServerOptions{o.threads, size_t(1) << 30, 300}) {}

    int64_t now() const { return options.clock ? options.clock() : system_now_ms(); }

    // Identifier: the provider of a request, authenticated by its bearer token.
    Result<ProviderRecord> authenticate(const HttpRequest& req, const std::string& provider_id) {
        std::string auth = req.header("authorization");
        const std::string prefix = "Bearer ";
        if (auth.rfind(prefix, 0) != 0) {
            return make_error(ErrorCode::kPermission, "missing 'Authorization: Bearer TOKEN'");
        }
        auto p = store->get_provider(provider_id);
        if (!p.ok()) return p.error();
        if (!p->has_value()) {
            return make_error(ErrorCode::kNotFound, "unknown provider '{}': register again",
                              provider_id);
        }
        if (!secure_equal(sha256_hex(auth.substr(prefix.size())), (*p)->token_hash)) {
            return make_error(ErrorCode::kPermission, "wrong token for provider '{}'", provider_id);
        }
        return std::move(**p);
    }

    Result<WorkAssignment> assignment_for(const UnitRecord& u) {
        auto p = store->get_project(u.project_id);
        if (!p.ok()) return p.error();
        if (!p->has_value()) return make_error(ErrorCode::kNotFound, "project vanished");
        auto manifest_text = pool->get((*p)->manifest_hash);
        if (!manifest_text.ok()) return manifest_text.error();
        auto mj = parse_json(*manifest_text, "manifest");
        if (!mj.ok()) return mj.error();
        auto manifest = scene_manifest_from_json(*mj);
        if (!manifest.ok()) return manifest.error();
        auto sj = parse_json((*p)->settings_json, "settings");
        if (!sj.ok()) return sj.error();
        auto settings = project_settings_from_json(*sj);
        if (!settings.ok()) return settings.error();
        WorkAssignment w;
        w.unit_id = u.id;
        w.project_id = u.project_id;
        w.lease = u.lease;
        w.deadline_ms = u.deadline_ms;
        w.lease_seconds = options.lease_seconds;
        w.manifest_hash = (*p)->manifest_hash;
        w.manifest = std::move(manifest.value());
        w.settings = *settings;
        w.frame = u.frame;
        w.region = u.region;
        if (u.kind == UnitKind::kAnalysis) {
            w.kind = "analysis";
            w.settings = analysis_settings(*settings);
            return w;
        }
        // A planned task's own parameters (set at creation; the provider reports what it used).
        json params = json::parse(u.params_json.empty() ? "{}" : u.params_json, nullptr, false);
        if (params.is_object()) {
            w.settings.light_samples = params.value("light_samples", w.settings.light_samples);
            w.settings.max_depth = params.value("max_depth", w.settings.max_depth);
            if (params.contains("level")) {
                w.tuning = {{"complexity", params.value("complexity", 0.5)},
                            {"size", params.value("size", 0.5)},
                            {"level", params.value("level", "none")},
                            {"light_samples", params.value("user_light_samples", 1)},
                            {"max_depth", params.value("user_max_depth", 1)},
                            {"band", params.value("band", 0)}};
            }
        }
        return w;
    }

    // Tries to lease a unit to the provider; nullopt if there is none.
    Result<std::optional<WorkAssignment>> try_lease(const std::string& provider_id) {
        for (int attempt = 0; attempt < 4; ++attempt) {
            auto u = scheduler->next_unit(provider_id, random_token(16), now());
            if (!u.ok()) return u.error();
            if (!u->has_value()) return std::optional<WorkAssignment>();
            auto w = assignment_for(**u);
            if (w.ok()) return std::optional<WorkAssignment>(std::move(w.value()));
            // The project's data is unusable: fail it rather than hand out broken work.
            spdlog::error("project {}: {}", (*u)->project_id, w.error().message);
            (void)store->set_project_state((*u)->project_id, ProjectState::kFailed,
                                           w.error().message, now());
        }
        return std::optional<WorkAssignment>();
    }

    // Hands work to waiting providers (after a submit, a requeue, or a timer tick).
    // Offers a waiting provider work; false when there is none for it.
    bool offer_work(const std::shared_ptr<Waiter>& w) {
        // One offer at a time per waiter: two threads waking it must not lease two units.
        {
            std::lock_guard<std::mutex> lock(waiters_mutex);
            if (w->done) return true;
            if (w->offering) {
                w->offer_again = true;  // the thread at it tries once more before giving up
                return true;
            }
            w->offering = true;
        }
        Result<std::optional<WorkAssignment>> a = std::optional<WorkAssignment>();
        for (;;) {
            a = try_lease(w->provider_id);
            std::lock_guard<std::mutex> lock(waiters_mutex);
            if (a.ok() && !a->has_value() && w->offer_again && !w->done) {
                w->offer_again = false;
                continue;
            }
            w->offering = false;
            w->offer_again = false;
            break;
        }
        if (!a.ok()) {
            finish_waiter(w, HttpResponse::from_error(a.error()));
            return true;  // answered; others may still be served
        }
        if (!a->has_value()) return false;
        if (!finish_waiter(w, ok_json(to_json(**a)))) {
            // The waiter timed out meanwhile: hand this unit (only this one) back at once.
            (void)store->release_lease((*a)->unit_id, (*a)->lease);
            boost::asio::post(http.io(), [this] { on_units_changed(); });
        }
        return true;
    }

    void wake_waiters() {
        std::vector<std::shared_ptr<Waiter>> ws;
        {
            std::lock_guard<std::mutex> lock(waiters_mutex);
            ws.assign(waiters.begin(), waiters.end());
        }
        if (ws.empty()) return;  // no one waits: no blocklist to read
        // Once there is nothing for a provider without awards that no project blocklisted, the
        // others without awards are not asked again: nothing for a provider that does not bid
        // (the queue and the tasks no agent won) is nothing for anyone; nothing for an agent
        // (the queue) is nothing for the other agents. A blocklisted provider that gets nothing
        // says nothing of the others, and providers with awards are always asked.
        std::set<std::string> blocked;
        auto blocklist = store->blocklist();
        if (blocklist.ok())
            for (const auto& entry : *blocklist) blocked.insert(entry.second);
        bool nothing_for_plain = false, nothing_for_agents = false;
        for (auto& w : ws) {
            bool has_awards = !scheduler->awards_of(w->provider_id).empty();
            bool agent = scheduler->bids(w->provider_id);
            if (!has_awards && (nothing_for_plain || (agent && nothing_for_agents))) continue;
            if (offer_work(w) || has_awards || !blocklist.ok() || blocked.count(w->provider_id))
                continue;
            (agent ? nothing_for_agents : nothing_for_plain) = true;
        }
    }

    // Answers agents waiting on the blackboard that have a call for proposals now, and arms the
    // round's timer so that the round closes when its bid window ends.
    void notify_agents() {
        std::vector<std::shared_ptr<Waiter>> ws;
        {
            std::lock_guard<std::mutex> lock(waiters_mutex);
            ws.assign(cfp_waiters.begin(), cfp_waiters.end());
        }
        for (auto& w : ws) {
            auto r = scheduler->call_for(w->provider_id, now());
            if (r) finish_waiter(w, ok_json(round_json(*r, w->provider_id)));
        }
        arm_round_timer();
    }

    json round_json(const Blackboard::Round& r, const std::string& agent) {
        json tasks = json::array();
        for (const AuctionTask& t : r.tasks) {
            tasks.push_back(
                {{"unit_id", t.unit_id},
                 {"project_id", t.project_id},
                 {"work", t.work},
                 {"pixels", t.pixels},
                 {"offer", json::parse(t.offer.empty() ? "{}" : t.offer, nullptr, false)}});
        }
        return json{{"round", r.id},
                    {"deadline_ms", r.deadline_ms},
                    {"window_ms", std::max<int64_t>(0, r.deadline_ms - now())},
                    {"tasks", tasks},
                    {"awards", scheduler->awards_of(agent)}};
    }

    void arm_round_timer() {
        auto deadline = scheduler->round_deadline();
        if (!deadline || !round_timer) return;
        int64_t delay = std::max<int64_t>(1, *deadline - now() + 1);
        std::lock_guard<std::mutex> lock(round_timer_mutex);
        round_timer->expires_after(std::chrono::milliseconds(delay));
        round_timer->async_wait([this](const boost::system::error_code& ec) {
            if (ec) return;
            on_awards(scheduler->close_if_due(now()));
        });
    }

    // After a round closed: winners waiting for work get their award; a new round may be open.
    void on_awards(const std::vector<Award>& awards) {
        for (const Award& a : awards)
            spdlog::debug("round {}: unit {} to {} (finish in {:.2f} s)", a.round, a.unit_id,
                          a.agent, a.finish_s);
        if (!awards.empty()) wake_waiters();
        notify_agents();
    }

    // The scheduler and every waiter see a change of the store (new units, requeues, leaves).
    void on_units_changed() {
        (void)scheduler->refresh(now());
        wake_waiters();
        notify_agents();
    }

    // Parks a long poll (?wait= seconds, at most poll_seconds) in `list`: whoever finishes the
    // waiter first answers it, else 204 when its time is up. Answers 204 at once and returns null
    // when the request does not want to wait.
    std::shared_ptr<Waiter> park(std::list<std::shared_ptr<Waiter>>& list,
                                 const std::string& provider_id, HttpRequest& req,
                                 Respond respond) {
        int wait = options.poll_seconds;
        if (req.query.count("wait"))
            wait = std::clamp(std::atoi(req.query["wait"].c_str()), 0, options.poll_seconds);
        if (wait <= 0) {
            HttpResponse none;
            none.status = 204;
            respond(none);
            return nullptr;
        }
        auto w = std::make_shared<Waiter>();
        w->provider_id = provider_id;
        w->respond = std::move(respond);
        w->list = &list;
        w->timer = std::make_shared<boost::asio::steady_timer>(http.io());
        {
            std::lock_guard<std::mutex> lock(w->timer_mutex);
            w->timer->expires_after(std::chrono::seconds(wait));
            w->timer->async_wait([this, w](const boost::system::error_code& ec) {
                if (ec) return;
                HttpResponse none;
                none.status = 204;
                finish_waiter(w, none);
            });
        }
        std::lock_guard<std::mutex> lock(waiters_mutex);
        list.push_back(w);
        return w;
    }

    bool finish_waiter(const std::shared_ptr<Waiter>& w, HttpResponse r) {
        {
            std::lock_guard<std::mutex> lock(waiters_mutex);
            if (w->done) return false;
            w->done = true;
            w->list->remove(w);
        }
        {
            std::lock_guard<std::mutex> lock(w->timer_mutex);
            w->timer->cancel();
        }
        w->respond(std::move(r));
        return true;
    }

    void schedule_compose(const std::string& project_id) {
        std::lock_guard<std::mutex> lock(compose_mutex);
        if (compose_pending.insert(project_id).second) {
            compose_queue.push_back(project_id);
            compose_cv.notify_one();
        }
    }

    void compose_loop() {
        for (;;) {
            std::string id;
            {
                std::unique_lock<std::mutex> lock(compose_mutex);
                compose_cv.wait(lock, [&] {
                    return stopping || !compose_queue.empty() || !analysis_queue.empty();
                });
                if (stopping) return;
                if (!analysis_queue.empty()) {
                    int64_t unit = analysis_queue.front();
                    analysis_queue.pop_front();
                    lock.unlock();
                    run_analyst(unit);
                    std::lock_guard<std::mutex> done(compose_mutex);
                    analysis_pending.erase(unit);
                    continue;
                }
                id = compose_queue.front();
                compose_queue.pop_front();
            }
            Status st = compose_project(id);
            if (!st.ok()) {
                spdlog::error("composing project {}: {}", id, st.error().message);
                (void)store->set_project_state(id, ProjectState::kFailed,
                                               "composition failed: " + st.error().message, now());
            }
            std::lock_guard<std::mutex> lock(compose_mutex);
            compose_pending.erase(id);
        }
    }

    void schedule_analyst(int64_t unit_id) {
        std::lock_guard<std::mutex> lock(compose_mutex);
        if (!analysis_pending.insert(unit_id).second) return;
        analysis_queue.push_back(unit_id);
        compose_cv.notify_one();
    }

    // Analysis results not planned yet (a restart, or a store error in the Analyst): planned now.
    void resume_analyses() {
        auto ids = store->unplanned_analyses();
        if (ids.ok())
            for (int64_t id : *ids) schedule_analyst(id);
    }

    // The Analyst: plans a project's render units from its analysis unit's result.
    void run_analyst(int64_t unit_id) {
        auto u = store->get_unit(unit_id);
        if (!u.ok() || !u->has_value()) return;
        const UnitRecord& unit = **u;
        Status st = plan_project(unit);
        if (!st.ok()) {
            spdlog::error("project {}: the Analyst failed: {}", unit.project_id,
                          st.error().message);
            (void)store->set_project_state(unit.project_id, ProjectState::kFailed,
                                           "MAgArRO analysis: " + st.error().message, now());
            return;
        }
        boost::asio::post(http.io(), [this] { on_units_changed(); });
    }

    Status plan_project(const UnitRecord& unit) {
        auto p = store->get_project(unit.project_id);
        if (!p.ok()) return p.error();
        if (!p->has_value() || is_final((*p)->state)) return {};
        auto units = store->list_units(unit.project_id);
        if (!units.ok()) return units.error();
        if (units->size() > 1) return {};  // planned already (a restart replayed the result)
        auto sj = parse_json((*p)->settings_json, "settings");
        if (!sj.ok()) return sj.error();
        auto s = project_settings_from_json(*sj);
        if (!s.ok()) return s.error();
        auto bytes = pool->get(unit.result_hash);
        if (!bytes.ok()) return bytes.error();
        auto analysis = decode_tile(*bytes, unit.region.width(), unit.region.height());
        if (!analysis.ok()) return analysis.error();
        // The analysis provider's speed per thread turns its CPU times into benchmark work.
        double per_thread = 1.0;
        std::vector<double> speeds;
        auto providers = store->list_providers();
        if (!providers.ok()) return providers.error();
        int64_t t = now();
        for (const ProviderRecord& pr : *providers) {
            if (pr.id == unit.provider_id && pr.speed > 0)
                per_thread = pr.speed / std::max(1, pr.threads);
            bool online = !pr.left && t - pr.last_seen_ms <= int64_t(options.online_seconds) * 1000;
            if (online && pr.speed > 0) speeds.push_back(pr.speed);
        }
        auto plan = plan_from_analysis(unit.project_id, *s, *analysis, *tuner, per_thread, speeds);
        if (!plan.ok()) return plan.error();
        s->predicted_cpu_seconds = plan->predicted_cpu_seconds;
        s->predicted_wall_seconds = plan->predicted_wall_seconds;
        s->predicted_providers = int(speeds.size());
        YAFRID_TRY(store->add_units(unit.project_id, plan->units, to_json(*s).dump(), now()));
        spdlog::info(
            "project {}: the Analyst planned {} task(s); predicted {:.1f} CPU s, {:.1f} s "
            "on {} provider(s)",
            unit.project_id, plan->units.size(), plan->predicted_cpu_seconds,
            plan->predicted_wall_seconds, speeds.size());
        return {};
    }

    HttpResponse analysis_picture(const ProjectRecord& p) {
        auto units = store->list_units(p.id);
        if (!units.ok()) return HttpResponse::from_error(units.error());
        const UnitRecord* analysis = nullptr;
        for (const UnitRecord& u : *units)
            if (u.kind == UnitKind::kAnalysis) analysis = &u;
        if (!analysis)
            return HttpResponse::error(
                404, "not_found",
                fmt::format("project {} has no analysis (it was not submitted with partition "
                            "magarro)",
                            p.id));
        if (analysis->state != UnitState::kDone)
            return HttpResponse::error(409, "not_ready",
                                       fmt::format("project {}: the analysis unit is {}", p.id,
                                                   unit_state_name(analysis->state)));
        auto picture = draw_analysis(p, analysis, *units);
        if (!picture.ok()) return HttpResponse::from_error(picture.error());
        HttpResponse out;
        out.content_type = "image/png";
        out.body = std::move(picture.value());
        return out;
    }

    Result<std::string> draw_analysis(const ProjectRecord& p, const UnitRecord* analysis_unit,
                                      const std::vector<UnitRecord>& units_list) {
        const UnitRecord* analysis = analysis_unit;
        const std::vector<UnitRecord>* units = &units_list;
        auto sj = parse_json(p.settings_json, "settings");
        if (!sj.ok()) return sj.error();
        auto s = project_settings_from_json(*sj);
        if (!s.ok()) return s.error();
        auto bytes = pool->get(analysis->result_hash);
        if (!bytes.ok()) return bytes.error();
        auto image = decode_tile(*bytes, analysis->region.width(), analysis->region.height());
        if (!image.ok()) return image.error();
        ImportanceMap map(image->width(), image->height());
        for (int y = 0; y < map.height(); ++y)
            for (int x = 0; x < map.width(); ++x) map.at(x, y) = image->at(x, y).x;
        ImportanceMap frame = map.resized(s->width, s->height);
        std::vector<Zone> zones;
        for (const UnitRecord& u : *units)
            if (u.kind == UnitKind::kRender && u.frame == s->frame_first)
                zones.push_back(Zone{u.core, 0, 0});
        return encoded(draw_partition(frame, zones), ".png");
    }

    // An image as EXR (".exr") or PNG (".png") bytes. The image writers write files, so it goes
    // through a temporary file in the data folder, removed at once.
    Result<std::string> encoded(const Image& image, const std::string& ext) {
        fs::path tmp = options.data_dir / "tmp";
        std::error_code ec;
        fs::create_directories(tmp, ec);
        fs::path file = tmp / (random_token(8) + ext);
        Status written = ext == ".exr" ? write_exr(file, image) : write_png(file, image);
        auto data = written.ok() ? read_text_file(file) : Result<std::string>(written.error());
        fs::remove(file, ec);
        return data;
    }

    // Distributor::compose: blends each frame's tiles and stores EXR and PNG in the pool.
    Status compose_project(const std::string& id) {
        auto p = store->get_project(id);
        if (!p.ok()) return p.error();
        if (!p->has_value() || (*p)->state != ProjectState::kComposing) return {};
        auto sj = parse_json((*p)->settings_json, "settings");
        if (!sj.ok()) return sj.error();
        auto s = project_settings_from_json(*sj);
        if (!s.ok()) return s.error();
        auto units = store->list_units(id);
        if (!units.ok()) return units.error();
        for (int frame = s->frame_first; frame <= s->frame_last; ++frame) {
            std::vector<Image> images;
            std::vector<ComposeTile> tiles;
            images.reserve(units->size());  // no reallocation: tiles point into it
            for (const UnitRecord& u : *units) {
                if (u.frame != frame || u.kind == UnitKind::kAnalysis) continue;
                auto bytes = pool->get(u.result_hash);
                if (!bytes.ok()) return bytes.error().with_context(fmt::format("unit {}", u.id));
                auto img = decode_tile(*bytes, u.region.width(), u.region.height());
                if (!img.ok()) return img.error().with_context(fmt::format("unit {}", u.id));
                images.push_back(std::move(img.value()));
                tiles.push_back(ComposeTile{u.region, u.core, &images.back()});
            }
            Image composed = compose_frame(s->width, s->height, tiles);
            FrameResult r;
            r.frame = frame;
            for (const char* ext : {".exr", ".png"}) {
                auto data = encoded(composed, ext);
                if (!data.ok()) return data.error();
                auto h = pool->put(*data);
                if (!h.ok()) return h.error();
                (std::string(ext) == ".exr" ? r.exr_hash : r.png_hash) = *h;
            }
            YAFRID_TRY(store->set_frame_result(id, r));
        }
        auto set = store->set_project_state(id, ProjectState::kDone, "", now());
        if (!set.ok()) return set.error();
        spdlog::info("project {} done", id);
        return {};
    }

    void tick() {
        auto n = scheduler->tick(now());
        if (n.ok() && *n > 0) {
            spdlog::info("{} expired lease(s) returned to the queue", *n);
            wake_waiters();
        }
        on_awards(scheduler->close_if_due(now()));
        if (++ticks % 20 == 0) resume_analyses();  // every 10 s
        tick_timer->expires_after(std::chrono::milliseconds(500));
        tick_timer->async_wait([this](const boost::system::error_code& ec) {
            if (!ec) tick();
        });
    }

    void add_routes();
};

GridServer::GridServer() = default;
GridServer::~GridServer() { stop(); }

Result<std::unique_ptr<GridServer>> GridServer::create(const ServerOptions& options) {
    std::error_code ec;
    fs::create_directories(options.data_dir, ec);
    if (ec) {
        return make_error(ErrorCode::kIo, "cannot create data folder {}: {}",
                          options.data_dir.string(), ec.message());
    }
    std::unique_ptr<GridServer> s(new GridServer());
    s->impl_ = std::make_unique<Impl>(options);
    auto store = open_sqlite_store(options.data_dir / "store.db");
    if (!store.ok()) return store.error();
    s->impl_->store = std::move(store.value());
    s->impl_->pool = std::make_unique<Pool>(options.data_dir / "pool");
    auto tuner = options.rules.empty() ? FuzzyTuner::load_default()
                                       : FuzzyTuner::load(options.rules.string());
    if (!tuner.ok()) return tuner.error().with_context("the Analyst's rule base");
    s->impl_->tuner = std::move(tuner.value());
    SchedulerOptions so;
    so.lease_ms = int64_t(options.lease_seconds) * 1000;
    // Agents ask for proposals at least every poll and heartbeat while they render.
    so.agent_window_ms = int64_t(options.poll_seconds + 5) * 1000;
    so.board.bid_window_ms = options.bid_window_ms;
    so.board.award_timeout_ms = 2 * so.lease_ms;
    s->impl_->scheduler = std::make_unique<Scheduler>(*s->impl_->store, so);
    s->impl_->add_routes();
    return s;
}

Result<int> GridServer::start() {
    Impl& m = *impl_;
    auto port = m.http.listen(m.options.host, m.options.port);
    if (!port.ok()) return port.error();
    m.port = *port;
    m.compose_thread = std::thread([&m] { m.compose_loop(); });
    // Resume compositions interrupted by a restart.
    auto pending = m.store->projects_to_compose();
    if (pending.ok())
        for (const std::string& id : *pending) m.schedule_compose(id);
    m.tick_timer = std::make_unique<boost::asio::steady_timer>(m.http.io());
    m.round_timer = std::make_unique<boost::asio::steady_timer>(m.http.io());
    m.resume_analyses();
    m.tick();
    m.http.start();
    return m.port;
}

void GridServer::stop() {
    if (!impl_) return;
    Impl& m = *impl_;
    {
        std::lock_guard<std::mutex> lock(m.compose_mutex);
        m.stopping = true;
        m.compose_cv.notify_all();
    }
    m.http.stop();
    if (m.compose_thread.joinable()) m.compose_thread.join();
}

int GridServer::port() const { return impl_->port; }
std::vector<std::string> GridServer::routes() const { return impl_->http.routes(); }

void GridServer::Impl::add_routes() {
    const std::string api = "/api/v1";

    http.route("GET", api + "/health", [](HttpRequest&, Respond respond) {
        respond(ok_json({{"status", "ok"}}));
    });

    // Pool: blobs by hash.
    http.route("PUT", api + "/blobs/{hash}", [this](HttpRequest& req, Respond respond) {
        const std::string& hash = req.params["hash"];
        if (!is_sha256_hex(hash)) {
            return respond(
                bad_request("'" + hash + "' is not a SHA-256 hash (64 lower-case hex digits)"));
        }
        auto h = pool->put(req.body, hash);
        if (!h.ok()) return respond(HttpResponse::from_error(h.error()));
        respond(ok_json({{"hash", *h}, {"size", req.body.size()}}, 201));
    });
    http.route("GET", api + "/blobs/{hash}", [this](HttpRequest& req, Respond respond) {
        auto data = pool->get(req.params["hash"]);
        if (!data.ok()) return respond(HttpResponse::from_error(data.error()));
        HttpResponse r;
        r.content_type = "application/octet-stream";
        r.body = std::move(data.value());
        respond(std::move(r));
    });
    http.route("POST", api + "/blobs/missing", [this](HttpRequest& req, Respond respond) {
        auto j = parse_json(req.body, "request body");
        if (!j.ok()) return respond(HttpResponse::from_error(j.error()));
        if (!j->contains("hashes") || !(*j)["hashes"].is_array()) {
            return respond(bad_request("expected {\"hashes\": [...]}"));
        }
        json missing = json::array();
        for (const json& h : (*j)["hashes"]) {
            if (!h.is_string()) return respond(bad_request("hashes: expected strings"));
            if (!pool->contains(h.get<std::string>())) missing.push_back(h);
        }
        respond(ok_json({{"missing", missing}}));
    });

    // Projects.
    http.route("POST", api + "/projects", [this](HttpRequest& req, Respond respond) {
        auto j = parse_json(req.body, "request body");
        if (!j.ok()) return respond(HttpResponse::from_error(j.error()));
        if (!j->is_object() || !j->contains("scene")) {
            return respond(
                bad_request("expected {\"name\", \"scene\": {...}, \"settings\": {...}}"));
        }
        auto manifest = scene_manifest_from_json((*j)["scene"]);
        if (!manifest.ok()) return respond(HttpResponse::from_error(manifest.error()));
        auto settings = project_settings_from_json(j->value("settings", json::object()));
        if (!settings.ok()) return respond(HttpResponse::from_error(settings.error()));
        std::string name = j->contains("name") && (*j)["name"].is_string()
                               ? (*j)["name"].get<std::string>()
                               : manifest->entry;
        for (const auto& [path, hash] : manifest->files) {
            if (!pool->contains(hash)) {
                return respond(bad_request(fmt::format(
                    "scene.files['{}']: blob {} has not been uploaded (PUT /api/v1/blobs/{})", path,
                    hash, hash)));
            }
        }
        // The scene is parsed once, here, so a bad one is refused with the engine's message.
        auto mh = pool->put(to_json(*manifest).dump());
        if (!mh.ok()) return respond(HttpResponse::from_error(mh.error()));
        fs::path dir = options.data_dir / "scenes" / *mh;
        for (const auto& [path, hash] : manifest->files) {
            fs::path target = dir / path;
            std::error_code ec;
            if (fs::exists(target, ec)) continue;
            fs::create_directories(target.parent_path(), ec);
            auto data = pool->get(hash);
            if (!data.ok()) return respond(HttpResponse::from_error(data.error()));
            Status st = write_binary_file(target, data->data(), data->size());
            if (!st.ok()) return respond(HttpResponse::from_error(st.error()));
        }
        auto scene = load_scene(dir / manifest->entry);
        if (!scene.ok()) {
            std::string msg = scene.error().message;
            // Name the file as the client knows it, not our folder.
            std::string prefix = dir.string() + "/";
            for (size_t at; (at = msg.find(prefix)) != std::string::npos;)
                msg.erase(at, prefix.size());
            return respond(HttpResponse::error(422, "bad_scene", msg));
        }
        if (!settings->camera.empty()) {
            bool found = false;
            for (const CameraDesc& c : scene->cameras) found |= c.name == settings->camera;
            if (!found) {
                return respond(HttpResponse::error(
                    422, "bad_scene",
                    "settings.camera: the scene has no camera named '" + settings->camera + "'"));
            }
        }
        ProjectRecord p;
        p.id = "p-" + random_token(6);
        p.name = name;
        p.manifest_hash = *mh;
        p.settings_json = to_json(*settings).dump();
        p.priority = settings->priority;
        p.created_ms = p.updated_ms = now();
        std::vector<UnitRecord> units;
        if (j->contains("units")) {
            auto planned = units_from_plan(p.id, *settings, (*j)["units"]);
            if (!planned.ok()) return respond(HttpResponse::from_error(planned.error()));
            units = std::move(planned.value());
        } else if (settings->partition == "magarro") {
            units = {analysis_unit(p.id, *settings)};
        } else {
            units = make_units(p.id, *settings);
        }
        Status st = store->create_project(p, units);
        if (!st.ok()) return respond(HttpResponse::from_error(st.error()));
        spdlog::info("project {} '{}': {} work units", p.id, p.name, units.size());
        auto stored = store->list_units(p.id);
        respond(ok_json(project_json(p, stored.ok() ? *stored : units, {}, now()), 201));
        on_units_changed();
    });
    http.route("GET", api + "/projects", [this](HttpRequest&, Respond respond) {
        auto ps = store->list_projects();
        if (!ps.ok()) return respond(HttpResponse::from_error(ps.error()));
        json list = json::array();
        for (const ProjectRecord& p : *ps) {
            auto units = store->list_units(p.id);
            auto results = store->frame_results(p.id);
            list.push_back(project_json(p, units.ok() ? *units : std::vector<UnitRecord>{},
                                        results.ok() ? *results : std::vector<FrameResult>{},
                                        now()));
        }
        respond(ok_json({{"projects", list}}));
    });
    auto find_project = [this](const std::string& id) -> Result<ProjectRecord> {
        auto p = store->get_project(id);
        if (!p.ok()) return p.error();
        if (!p->has_value()) return make_error(ErrorCode::kNotFound, "no project '{}'", id);
        return std::move(**p);
    };
    http.route("GET", api + "/projects/{id}",
               [this, find_project](HttpRequest& req, Respond respond) {
                   auto p = find_project(req.params["id"]);
                   if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
                   auto units = store->list_units(p->id);
                   auto results = store->frame_results(p->id);
                   if (!units.ok()) return respond(HttpResponse::from_error(units.error()));
                   respond(ok_json(project_json(
                       *p, *units, results.ok() ? *results : std::vector<FrameResult>{}, now())));
               });
    http.route("GET", api + "/projects/{id}/units",
               [this, find_project](HttpRequest& req, Respond respond) {
                   auto p = find_project(req.params["id"]);
                   if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
                   auto units = store->list_units(p->id);
                   if (!units.ok()) return respond(HttpResponse::from_error(units.error()));
                   json list = json::array();
                   for (const UnitRecord& u : *units) list.push_back(unit_json(u));
                   respond(ok_json({{"units", list}}));
               });
    // The paper's Figure 5: the importance map the analysis unit measured, with the Analyst's
    // partition (the render units' cores) drawn on it, at the frame's size.
    http.route("GET", api + "/projects/{id}/analysis",
               [this, find_project](HttpRequest& req, Respond respond) {
                   auto p = find_project(req.params["id"]);
                   if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
                   respond(analysis_picture(*p));
               });
    http.route(
        "POST", api + "/projects/{id}/cancel",
        [this, find_project](HttpRequest& req, Respond respond) {
            auto p = find_project(req.params["id"]);
            if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
            if (is_final(p->state)) {
                return respond(HttpResponse::error(
                    409, "conflict",
                    fmt::format("project {} is already {}", p->id, project_state_name(p->state))));
            }
            auto c = store->cancel_project(p->id, now());
            if (!c.ok()) return respond(HttpResponse::from_error(c.error()));
            respond(ok_json({{"id", p->id}, {"state", "cancelled"}}));
        });
    http.route("DELETE", api + "/projects/{id}",
               [this, find_project](HttpRequest& req, Respond respond) {
                   auto p = find_project(req.params["id"]);
                   if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
                   if (!is_final(p->state)) (void)store->cancel_project(p->id, now());
                   auto d = store->delete_project(p->id);
                   if (!d.ok()) return respond(HttpResponse::from_error(d.error()));
                   respond(ok_json({{"id", p->id}, {"deleted", true}}));
               });
    http.route(
        "GET", api + "/projects/{id}/result",
        [this, find_project](HttpRequest& req, Respond respond) {
            auto p = find_project(req.params["id"]);
            if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
            if (p->state != ProjectState::kDone) {
                return respond(HttpResponse::error(409, "not_ready",
                                                   fmt::format("project {} is {}, not done", p->id,
                                                               project_state_name(p->state))));
            }
            std::string format = req.query.count("format") ? req.query["format"] : "png";
            if (format != "png" && format != "exr")
                return respond(bad_request("format: png or exr"));
            auto results = store->frame_results(p->id);
            if (!results.ok()) return respond(HttpResponse::from_error(results.error()));
            int frame = results->empty() ? 0 : results->front().frame;
            if (req.query.count("frame")) {
                try {
                    frame = std::stoi(req.query["frame"]);
                } catch (const std::exception&) {
                    return respond(bad_request("frame: expected an integer"));
                }
            }
            for (const FrameResult& r : *results) {
                if (r.frame != frame) continue;
                auto data = pool->get(format == "png" ? r.png_hash : r.exr_hash);
                if (!data.ok()) return respond(HttpResponse::from_error(data.error()));
                HttpResponse out;
                out.content_type = format == "png" ? "image/png" : "image/x-exr";
                out.body = std::move(data.value());
                return respond(std::move(out));
            }
            respond(HttpResponse::error(404, "not_found",
                                        fmt::format("project {} has no frame {}", p->id, frame)));
        });

    // Identifier: providers.
    http.route("POST", api + "/providers", [this](HttpRequest& req, Respond respond) {
        auto j = parse_json(req.body.empty() ? "{}" : req.body, "request body");
        if (!j.ok()) return respond(HttpResponse::from_error(j.error()));
        ProviderRecord p;
        p.id = "prov-" + random_token(6);
        p.name = j->value("name", p.id);
        p.threads = j->value("threads", 0);
        p.speed = j->value("speed", 0.0);
        p.created_ms = p.last_seen_ms = now();
        std::string token = random_token(24);
        p.token_hash = sha256_hex(token);
        Status st = store->create_provider(p);
        if (!st.ok()) return respond(HttpResponse::from_error(st.error()));
        spdlog::info("provider {} '{}' registered ({} threads)", p.id, p.name, p.threads);
        respond(ok_json({{"id", p.id}, {"token", token}, {"lease_seconds", options.lease_seconds}},
                        201));
    });
    http.route("GET", api + "/providers", [this](HttpRequest&, Respond respond) {
        auto ps = store->list_providers();
        if (!ps.ok()) return respond(HttpResponse::from_error(ps.error()));
        json list = json::array();
        int64_t t = now();
        for (const ProviderRecord& p : *ps) {
            auto unit = store->leased_unit_of(p.id);
            bool online = !p.left && t - p.last_seen_ms <= int64_t(options.online_seconds) * 1000;
            bool busy = unit.ok() && unit->has_value();
            list.push_back({{"id", p.id},
                            {"name", p.name},
                            {"state", !online ? "offline" : (busy ? "busy" : "idle")},
                            {"threads", p.threads},
                            {"speed", p.speed},
                            {"units_done", p.units_done},
                            {"units_failed", p.units_failed},
                            {"cpu_seconds", p.cpu_seconds},
                            {"last_seen_ms", p.last_seen_ms}});
        }
        respond(ok_json({{"providers", list}}));
    });
    http.route(
        "POST", api + "/providers/{id}/heartbeat", [this](HttpRequest& req, Respond respond) {
            auto p = authenticate(req, req.params["id"]);
            if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
            auto j = parse_json(req.body.empty() ? "{}" : req.body, "request body");
            if (!j.ok()) return respond(HttpResponse::from_error(j.error()));
            if (!j->is_object() || (j->contains("speed") && !(*j)["speed"].is_number()) ||
                (j->contains("unit_id") && !(*j)["unit_id"].is_number_integer()) ||
                (j->contains("lease") && !(*j)["lease"].is_string()))
                return respond(bad_request(
                    "expected {\"speed\": number, \"unit_id\": integer, \"lease\": string}"));
            (void)store->touch_provider(p->id, now(), j->value("speed", 0.0));
            scheduler->touch(p->id, now());
            json out = {{"ok", true}};
            if (j->contains("unit_id") && j->contains("lease")) {
                auto renewed = store->renew_lease((*j)["unit_id"].get<int64_t>(),
                                                  (*j)["lease"].get<std::string>(),
                                                  now() + int64_t(options.lease_seconds) * 1000);
                out["lease_valid"] = renewed.ok() && *renewed;
            }
            respond(ok_json(out));
        });
    http.route("POST", api + "/providers/{id}/leave", [this](HttpRequest& req, Respond respond) {
        auto p = authenticate(req, req.params["id"]);
        if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
        auto n = store->release_provider_units(p->id);
        (void)store->set_provider_left(p->id, true);
        // Its parked calls for proposals end first, so none of them counts it in again.
        std::vector<std::shared_ptr<Waiter>> parked;
        {
            std::lock_guard<std::mutex> lock(waiters_mutex);
            for (auto& w : cfp_waiters)
                if (w->provider_id == p->id) parked.push_back(w);
        }
        for (auto& w : parked) {
            HttpResponse none;
            none.status = 204;
            finish_waiter(w, none);
        }
        std::vector<int64_t> orphans = scheduler->unsubscribe(p->id);
        spdlog::info("provider {} left ({} award(s) auctioned again)", p->id, orphans.size());
        respond(ok_json({{"released", n.ok() ? *n : 0}, {"orphaned_awards", orphans.size()}}));
        on_units_changed();
    });
    http.route("POST", api + "/providers/{id}/work", [this](HttpRequest& req, Respond respond) {
        auto p = authenticate(req, req.params["id"]);
        if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
        (void)store->touch_provider(p->id, now(), 0);
        auto a = try_lease(p->id);
        if (!a.ok()) return respond(HttpResponse::from_error(a.error()));
        if (a->has_value()) return respond(ok_json(to_json(**a)));
        auto w = park(waiters, p->id, req, std::move(respond));
        if (!w) return;
        // Work that arrived between the first try and the registration is not missed; only this
        // waiter needs another try (the others were offered that work when it arrived).
        offer_work(w);
    });

    // MAgArRO's blackboard: agents long-poll for calls for proposals and answer with bids.
    http.route("POST", api + "/providers/{id}/cfp", [this](HttpRequest& req, Respond respond) {
        auto p = authenticate(req, req.params["id"]);
        if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
        (void)store->touch_provider(p->id, now(), 0);
        scheduler->subscribe(p->id, now());  // asking for proposals is what subscribes an agent
        if (auto r = scheduler->call_for(p->id, now())) {
            respond(ok_json(round_json(*r, p->id)));
            arm_round_timer();
            return;
        }
        auto w = park(cfp_waiters, p->id, req, std::move(respond));
        if (!w) return;
        // A round that opened between the first look and the registration is not missed.
        if (auto r = scheduler->call_for(p->id, now()))
            finish_waiter(w, ok_json(round_json(*r, p->id)));
    });
    http.route("POST", api + "/providers/{id}/bids", [this](HttpRequest& req, Respond respond) {
        auto p = authenticate(req, req.params["id"]);
        if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
        auto j = parse_json(req.body, "request body");
        if (!j.ok()) return respond(HttpResponse::from_error(j.error()));
        BidSet b;
        b.agent = p->id;
        try {
            b.round = j->at("round").get<int64_t>();
            b.ready_s = j->value("ready_s", 0.0);
            for (const json& x : j->value("bids", json::array()))
                b.bids.push_back(
                    Bid{x.at("unit_id").get<int64_t>(), x.at("duration_s").get<double>()});
        } catch (const json::exception& e) {
            return respond(bad_request(
                fmt::format("expected {{\"round\", \"ready_s\", \"bids\": [{{\"unit_id\", "
                            "\"duration_s\"}}]}}: {}",
                            e.what())));
        }
        auto awards = scheduler->bid(b, now());
        if (!awards.ok()) {
            int status = awards.error().code == ErrorCode::kNotFound ? 409 : 400;
            return respond(HttpResponse::error(status,
                                               status == 409 ? "round_closed" : "invalid_argument",
                                               awards.error().message));
        }
        respond(ok_json({{"accepted", true}, {"awards", scheduler->awards_of(p->id)}}));
        on_awards(*awards);
    });

    // Work unit results.
    http.route("PUT", api + "/units/{id}/result", [this](HttpRequest& req, Respond respond) {
        std::string provider_id = req.header("x-provider-id");
        auto p = authenticate(req, provider_id);
        if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
        int64_t unit_id = std::atoll(req.params["id"].c_str());
        auto u = store->get_unit(unit_id);
        if (!u.ok()) return respond(HttpResponse::from_error(u.error()));
        if (!u->has_value())
            return respond(HttpResponse::error(404, "not_found",
                                               fmt::format("no work unit {}", req.params["id"])));
        std::string checksum = req.header("x-checksum");
        if (!is_sha256_hex(checksum))
            return respond(bad_request("header X-Checksum: expected the SHA-256 of the body"));
        auto tile = decode_tile(req.body, (*u)->region.width(), (*u)->region.height());
        if (!tile.ok()) return respond(HttpResponse::from_error(tile.error()));
        if ((*u)->kind == UnitKind::kAnalysis) {
            // The Analyst plans from these costs: a broken provider must not spoil the plan.
            for (int y = 0; y < tile->height(); ++y)
                for (int x = 0; x < tile->width(); ++x) {
                    const Rgb& c = tile->at(x, y);
                    for (int k = 0; k < 3; ++k)
                        if (!std::isfinite(c[k]) || c[k] < 0)
                            return respond(bad_request(fmt::format(
                                "analysis result of unit {}: pixel {},{} has cost {} (expected "
                                "finite costs >= 0)",
                                unit_id, x, y, c[k])));
                }
        }
        auto h = pool->put(req.body, checksum);
        if (!h.ok()) return respond(HttpResponse::from_error(h.error()));
        double seconds = std::atof(req.header("x-render-seconds").c_str());
        double cpu = std::atof(req.header("x-cpu-seconds").c_str());
        // What the provider used, over what was planned (the plan keeps the rules' inputs).
        json params =
            json::parse((*u)->params_json.empty() ? "{}" : (*u)->params_json, nullptr, false);
        if (!params.is_object()) params = json::object();
        json used = json::parse(req.header("x-render-params"), nullptr, false);
        if (used.is_object())
            for (auto& [key, value] : used.items()) params[key] = value;
        auto c = store->complete_unit(unit_id, p->id, *h, seconds, cpu, params.dump(), now());
        if (!c.ok()) return respond(HttpResponse::from_error(c.error()));
        const char* status = c->outcome == CompleteOutcome::kAccepted ? "accepted" : "duplicate";
        respond(ok_json({{"status", status}}));
        if (c->project_ready) schedule_compose((*u)->project_id);
        if (c->analysis_ready) schedule_analyst(unit_id);
    });
    http.route("POST", api + "/units/{id}/fail", [this](HttpRequest& req, Respond respond) {
        std::string provider_id = req.header("x-provider-id");
        auto p = authenticate(req, provider_id);
        if (!p.ok()) return respond(HttpResponse::from_error(p.error()));
        auto j = parse_json(req.body, "request body");
        if (!j.ok()) return respond(HttpResponse::from_error(j.error()));
        std::string lease = j->value("lease", "");
        std::string error = j->value("error", "unknown error");
        auto f = store->fail_unit(std::atoll(req.params["id"].c_str()), p->id, lease, error, now());
        if (!f.ok()) return respond(HttpResponse::from_error(f.error()));
        const char* names[] = {"requeued", "provider_blocklisted", "project_failed", "stale"};
        spdlog::warn("unit {} failed on {}: {} ({})", req.params["id"], p->id, error,
                     names[int(*f)]);
        respond(ok_json({{"outcome", names[int(*f)]}}));
        on_units_changed();
    });

    // The blackboard as the Master sees it: agents, their awards, the open round, waiting tasks.
    http.route("GET", api + "/blackboard", [this](HttpRequest&, Respond respond) {
        Blackboard::Snapshot b = scheduler->snapshot();
        json agents = json::array();
        for (const auto& [agent, seen] : b.last_seen)
            agents.push_back(
                {{"id", agent},
                 {"last_seen_ms", seen},
                 {"awards", b.awards[agent]},
                 {"bid_in_round", std::find(b.round_bidders.begin(), b.round_bidders.end(),
                                            agent) != b.round_bidders.end()}});
        json round = nullptr;
        if (b.round) {
            json units = json::array();
            for (const AuctionTask& t : b.round->tasks) units.push_back(t.unit_id);
            round = {{"id", b.round->id}, {"deadline_ms", b.round->deadline_ms}, {"units", units}};
        }
        respond(ok_json({{"agents", agents}, {"round", round}, {"open", b.open}}));
    });

    // Statistics.
    http.route("GET", api + "/system", [this](HttpRequest&, Respond respond) {
        auto s = store->system_stats(now(), int64_t(options.online_seconds) * 1000);
        if (!s.ok()) return respond(HttpResponse::from_error(s.error()));
        respond(ok_json(
            {{"providers",
              {{"total", s->providers_total},
               {"online", s->providers_online},
               {"busy", s->providers_busy},
               {"idle", s->providers_online - s->providers_busy}}},
             {"projects",
              {{"queued", s->projects_queued},
               {"rendering", s->projects_rendering},
               {"done", s->projects_done},
               {"failed", s->projects_failed}}},
             {"queue", {{"units_queued", s->units_queued}, {"units_leased", s->units_leased}}}}));
    });
}

}  // namespace yafrid
