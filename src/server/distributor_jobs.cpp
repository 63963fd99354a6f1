// The Distributor's background jobs: MAgArRO's Analyst plans a project from its analysis result,
// and composition blends each frame's tiles (see distributor.h). One job at a time, off the
// request threads.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <future>
#include <mutex>
#include <set>
#include <thread>

#include "server/analyst.h"
#include "server/compose.h"
#include "server/distributor.h"
#include "server/sched/blackboard.h"
#include "util/hash.h"
#include "util/parse.h"

namespace yafrid {

namespace fs = std::filesystem;

// Queues a project's job unless it is queued already.
void Distributor::enqueue(std::deque<std::string>& queue, std::set<std::string>& pending,
                          const std::string& project_id) {
    std::lock_guard<std::mutex> lock(jobs_mutex_);
    if (pending.insert(project_id).second) {
        queue.push_back(project_id);
        jobs_cv_.notify_all();
    }
}

void Distributor::schedule_compose(const std::string& project_id) {
    enqueue(compose_queue_, compose_pending_, project_id);
}

void Distributor::schedule_fill(const std::string& project_id) {
    enqueue(fill_queue_, fill_pending_, project_id);
}

void Distributor::schedule_delete(const std::string& project_id) {
    enqueue(delete_queue_, delete_pending_, project_id);
}

void Distributor::schedule_cancel(const std::string& project_id) {
    enqueue(cancel_queue_, cancel_pending_, project_id);
}

void Distributor::schedule_gc() {
    std::lock_guard<std::mutex> lock(jobs_mutex_);
    gc_pending_ = true;
    jobs_cv_.notify_all();
}

Result<Distributor::Collected> Distributor::collect_garbage() {
    std::unique_lock<std::shared_mutex> exclusive(blobs_mutex_);
    auto refs = context_.store.blob_references();
    if (!refs.ok()) return refs.error();
    std::set<std::string> keep(refs->results.begin(), refs->results.end());
    std::set<std::string> manifests;
    for (const std::string& m : refs->manifests) {
        keep.insert(m);
        manifests.insert(m);
        auto text = context_.pool.get(m);
        if (!text.ok()) {
            // A project whose manifest cannot be read: keep everything rather than guess.
            if (text.error().code != ErrorCode::kNotFound) return text.error();
            continue;
        }
        auto j = parse_json(*text, "manifest " + m);
        if (!j.ok()) return j.error();
        auto manifest = scene_manifest_from_json(*j);
        if (!manifest.ok()) return manifest.error();
        for (const auto& [path, hash] : manifest->files) keep.insert(hash);
    }
    const int64_t wall_now = std::chrono::duration_cast<std::chrono::milliseconds>(
                                 std::chrono::system_clock::now().time_since_epoch())
                                 .count();
    Collected c;
    for (const Pool::Entry& e : context_.pool.list()) {
        if (keep.count(e.hash) || e.mtime_ms > wall_now - settings_.blob_grace_ms) continue;
        if (context_.pool.remove(e.hash).ok()) {
            ++c.blobs;
            c.bytes += e.bytes;
        }
    }
    std::error_code ec;
    for (fs::directory_iterator it(context_.scenes_dir, ec), end; !ec && it != end;
         it.increment(ec)) {
        std::string name = it->path().filename().string();
        if (manifests.count(name) || !is_sha256_hex(name)) continue;
        // One being unpacked for a project not made yet (here, or by another server sharing
        // the data folder) is young: it stays as young blobs do.
        std::error_code t;
        const auto written = fs::last_write_time(it->path(), t);
        if (!t && std::chrono::duration_cast<std::chrono::milliseconds>(
                      fs::file_time_type::clock::now() - written)
                          .count() < settings_.blob_grace_ms)
            continue;
        std::error_code rm;
        fs::remove_all(it->path(), rm);
        if (!rm) ++c.scenes;
    }
    if (c.blobs > 0 || c.scenes > 0)
        spdlog::info(
            "pool: removed {} blob(s) of {} bytes and {} unpacked scene(s) no project uses",
            c.blobs, c.bytes, c.scenes);
    return c;
}

void Distributor::schedule_analyst(int64_t unit_id) {
    std::lock_guard<std::mutex> lock(jobs_mutex_);
    if (!analysis_pending_.insert(unit_id).second) return;
    analysis_queue_.push_back(unit_id);
    jobs_cv_.notify_all();
}

void Distributor::resume_analyses() {
    auto ids = context_.store.unplanned_analyses();
    if (!ids.ok()) {
        spdlog::error("looking for unplanned analyses: {}", ids.error().message);
        return;
    }
    for (int64_t id : *ids) schedule_analyst(id);
    // A huge project's batched jobs that a server stopped in (this one or another).
    auto resume = [&](const Result<std::vector<std::string>>& ids, const char* what,
                      void (Distributor::*schedule)(const std::string&)) {
        if (!ids.ok()) {
            spdlog::error("looking for {}: {}", what, ids.error().message);
            return;
        }
        for (const std::string& id : *ids) (this->*schedule)(id);
    };
    resume(context_.store.final_projects_with_queued_units(), "cancelled projects",
           &Distributor::schedule_cancel);
    resume(context_.store.projects_being_deleted(), "projects being deleted",
           &Distributor::schedule_delete);
    resume(context_.store.projects_with_pending_units(), "projects with units to add",
           &Distributor::schedule_fill);
    // A composition that another server on the database began and did not finish (it was
    // killed): composing again gives the same frames.
    auto composing = context_.store.projects_to_compose();
    if (!composing.ok()) return;
    for (const std::string& id : *composing) {
        auto p = context_.store.get_project(id);
        if (p.ok() && p->has_value() && (*p)->updated_ms < now() - kStaleComposeMs)
            schedule_compose(id);
    }
}

void Distributor::recover() {
    auto pending = context_.store.projects_to_compose();
    if (pending.ok()) {
        for (const std::string& id : *pending) schedule_compose(id);
    } else {
        spdlog::error("looking for interrupted compositions: {}", pending.error().message);
    }
    resume_analyses();
}

// Runs the next job (Analyst plans first: they let providers start; a huge project's batches
// last, one at a time, so that they hold back no composition); false if there is none.
// Called with jobs_mutex_ held; releases it while the job runs.
bool Distributor::run_one(std::unique_lock<std::mutex>& lock) {
    if (!analysis_queue_.empty()) {
        int64_t unit_id = analysis_queue_.front();
        analysis_queue_.pop_front();
        ++running_jobs_;
        lock.unlock();
        auto u = context_.store.get_unit(unit_id);
        if (!u.ok()) {
            spdlog::error("unit {}: {}", unit_id, u.error().message);
        } else if (u->has_value()) {
            Status st = plan_project(**u);
            if (!st.ok()) {
                spdlog::error("project {}: the Analyst failed: {}", (*u)->project_id,
                              st.error().message);
                set_failed((*u)->project_id, "MAgArRO analysis: " + st.error().message);
            }
            on_units_changed();
        }
        lock.lock();
        analysis_pending_.erase(unit_id);
    } else if (gc_pending_ && compose_queue_.empty()) {
        gc_pending_ = false;
        ++running_jobs_;
        lock.unlock();
        auto c = collect_garbage();
        if (!c.ok()) spdlog::error("pool garbage collection: {}", c.error().message);
        lock.lock();
    } else if (!compose_queue_.empty()) {
        std::string id = compose_queue_.front();
        compose_queue_.pop_front();
        ++running_jobs_;
        lock.unlock();
        Status st = compose_project(id);
        if (!st.ok()) {
            spdlog::error("composing project {}: {}", id, st.error().message);
            set_failed(id, "composition failed: " + st.error().message);
        }
        lock.lock();
        compose_pending_.erase(id);
    } else if (!fill_queue_.empty()) {
        run_batch(lock, fill_queue_, fill_pending_,
                  [&](const std::string& id) { return fill_project(id); });
    } else if (!delete_queue_.empty()) {
        run_batch(lock, delete_queue_, delete_pending_, [&](const std::string& id) {
            auto more = context_.store.delete_project_batch(id, kUnitsPerDeleteBatch);
            if (!more.ok()) {
                spdlog::error("deleting project {}: {}", id, more.error().message);
                return false;
            }
            if (!*more) {
                spdlog::info("project {} deleted", id);
                schedule_gc();  // its files and results, unless another project shares them
            }
            return *more;
        });
    } else if (!cancel_queue_.empty()) {
        run_batch(lock, cancel_queue_, cancel_pending_, [&](const std::string& id) {
            auto more = context_.store.fail_queued_units(id, now(), kUnitsPerDeleteBatch);
            if (!more.ok()) spdlog::error("cancelling project {}: {}", id, more.error().message);
            return more.ok() && *more;
        });
    } else {
        return false;
    }
    --running_jobs_;
    jobs_cv_.notify_all();
    return true;
}

// One batch of a huge project's job (`one` says whether more remain), then the project goes to
// the back of its queue: other jobs and requests run between. Called with jobs_mutex_ held;
// releases it while the batch runs.
template <typename F>
void Distributor::run_batch(std::unique_lock<std::mutex>& lock, std::deque<std::string>& queue,
                            std::set<std::string>& pending, F&& one) {
    std::string id = queue.front();
    queue.pop_front();
    ++running_jobs_;
    lock.unlock();
    const auto start = std::chrono::steady_clock::now();
    const bool more = one(id);
    // Half the store's time at most: the requests waiting for it go first.
    if (more) std::this_thread::sleep_for(std::chrono::steady_clock::now() - start);
    lock.lock();
    if (more && !stopping_) {
        queue.push_back(id);
    } else {
        pending.erase(id);
    }
}

void Distributor::run_pending() {
    std::unique_lock<std::mutex> lock(jobs_mutex_);
    while (run_one(lock)) {
    }
}

void Distributor::run_background() {
    std::unique_lock<std::mutex> lock(jobs_mutex_);
    for (;;) {
        jobs_cv_.wait(lock, [&] {
            return stopping_ || !compose_queue_.empty() || !analysis_queue_.empty() ||
                   !fill_queue_.empty() || !delete_queue_.empty() || !cancel_queue_.empty() ||
                   gc_pending_;
        });
        if (stopping_) return;
        run_one(lock);
    }
}

void Distributor::stop() {
    // Other servers' changes are heard no more (waits for a call under way, so not under
    // jobs_mutex_, which that call may take): what context.changed reaches may be torn down next.
    context_.store.on_external_change(nullptr);
    std::lock_guard<std::mutex> lock(jobs_mutex_);
    stopping_ = true;
    jobs_cv_.notify_all();
}

void Distributor::wait_idle() {
    std::unique_lock<std::mutex> lock(jobs_mutex_);
    jobs_cv_.wait(lock, [&] {
        return stopping_ || (compose_queue_.empty() && analysis_queue_.empty() &&
                             fill_queue_.empty() && delete_queue_.empty() &&
                             cancel_queue_.empty() && !gc_pending_ && running_jobs_ == 0);
    });
}

// The Analyst: plans a project's render units from its analysis unit's result.
Status Distributor::plan_project(const UnitRecord& unit) {
    auto p = context_.store.get_project(unit.project_id);
    if (!p.ok()) return p.error();
    if (!p->has_value() || is_final((*p)->state)) return {};
    auto units = context_.store.list_units(unit.project_id);
    if (!units.ok()) return units.error();
    for (const UnitRecord& u : *units)
        if (u.kind == UnitKind::kRender) return {};  // planned already (a restart replayed it)
    auto s = settings_of(**p);
    if (!s.ok()) return s.error();
    auto bytes = context_.pool.get(unit.result_hash);
    if (!bytes.ok()) return bytes.error();
    auto analysis = decode_tile(*bytes, unit.region.width(), unit.region.height());
    if (!analysis.ok()) return analysis.error();
    // The analysis provider's speed per thread turns its CPU times into benchmark work.
    double per_thread = 1.0;
    std::vector<double> speeds;
    auto providers = context_.store.list_providers();
    if (!providers.ok()) return providers.error();
    for (const ProviderRecord& pr : *providers)
        if (pr.id == unit.provider_id && pr.speed > 0)
            per_thread = pr.speed / std::max(1, pr.threads);
    {
        std::map<std::string, WorkScope> scopes;
        std::vector<std::string> ids;
        YAFRID_TRY(online_for_group(*providers, (*p)->group_id, &scopes, &ids, &speeds));
    }
    // The photon passes: what they took where done, else their predicted work; the first
    // frame's tiles wait for its map, made on one machine (the fastest, at best).
    double fastest = speeds.empty() ? 0 : *std::max_element(speeds.begin(), speeds.end());
    auto photon_pass_done = [&](int frame) {
        return std::find_if(units->begin(), units->end(), [&](const UnitRecord& u) {
            return u.kind == UnitKind::kPhotons && u.frame == frame && u.state == UnitState::kDone;
        });
    };
    auto with_photons = [&](AnalystPlan& plan, const ProjectSettings& ps) {
        if (ps.photons <= 0) return;
        const double work = photon_pass_work(ps);
        for (int frame = ps.frame_first; frame <= ps.frame_last; ++frame) {
            auto done = photon_pass_done(frame);
            if (done != units->end()) {
                plan.predicted_cpu_seconds += done->cpu_seconds;
                continue;
            }
            plan.predicted_cpu_seconds += work / per_thread;
            if (frame == ps.frame_first && fastest > 0 && plan.predicted_wall_seconds > 0)
                plan.predicted_wall_seconds += work / fastest;
        }
    };
    if (s->quote) {
        // A quote: every level's plan is predicted, none is stored, nothing is rendered.
        const int frames = s->frame_last - s->frame_first + 1;
        s->quotes.clear();
        for (int level = 0; level <= 5; ++level) {
            ProjectSettings q = *s;
            q.optimization = optimization_level_name(OptimizationLevel(level));
            auto plan = plan_from_analysis(unit.project_id, q, *analysis, context_.tuner,
                                           per_thread, speeds);
            if (!plan.ok()) return plan.error();
            with_photons(*plan, q);
            s->quotes.push_back(LevelQuote{q.optimization, plan->predicted_cpu_seconds,
                                           plan->predicted_wall_seconds,
                                           int(plan->units.size() / size_t(frames))});
        }
        s->predicted_providers = int(speeds.size());
        YAFRID_TRY(context_.store.add_units(unit.project_id, {}, to_json(*s).dump(), now()));
        auto set =
            context_.store.set_project_state(unit.project_id, ProjectState::kQuoted, "", now());
        if (!set.ok()) return set.error();
        spdlog::info("project {}: quoted {} levels for {} provider(s)", unit.project_id,
                     s->quotes.size(), speeds.size());
        notify_changed();
        return {};
    }
    Result<AnalystPlan> plan = AnalystPlan{};
    if (s->deadline_seconds > 0 && !speeds.empty()) {
        // The deadline mode: the level and samples that fill the time left on the providers
        // online, the first frame's photon pass (not changed by the samples) taken out first.
        const double elapsed = double(now() - (*p)->created_ms) / 1000.0;
        double fixed = 0;
        if (s->photons > 0 && fastest > 0 && photon_pass_done(s->frame_first) == units->end())
            fixed = photon_pass_work(*s) / fastest;
        auto chosen =
            plan_for_deadline(unit.project_id, *s, *analysis, context_.tuner, per_thread, speeds,
                              s->deadline_seconds - elapsed, fixed, max_spp_of(*s));
        if (!chosen.ok()) return chosen.error();
        s->requested_spp = s->spp;
        s->requested_optimization = s->optimization;
        s->spp = chosen->spp;
        s->optimization = chosen->level;
        s->plan_seconds = elapsed;
        plan = std::move(chosen->plan);
        spdlog::info("project {}: deadline {:.1f} s ({:.1f} s left): level {} at {} spp, {}",
                     unit.project_id, s->deadline_seconds, s->deadline_seconds - elapsed,
                     chosen->level, chosen->spp, chosen->on_time ? "on time" : "late even so");
    } else {
        plan =
            plan_from_analysis(unit.project_id, *s, *analysis, context_.tuner, per_thread, speeds);
    }
    if (!plan.ok()) return plan.error();
    with_photons(*plan, *s);
    s->predicted_cpu_seconds = plan->predicted_cpu_seconds;
    s->predicted_wall_seconds = plan->predicted_wall_seconds;
    s->predicted_providers = int(speeds.size());
    Status added =
        context_.store.add_units(unit.project_id, plan->units, to_json(*s).dump(), now());
    if (!added.ok() && added.error().code == ErrorCode::kConflict) {
        spdlog::info("project {}: planned already, by another server", unit.project_id);
        return {};
    }
    YAFRID_TRY(added);
    spdlog::info(
        "project {}: the Analyst planned {} task(s); predicted {:.1f} CPU s, {:.1f} s on {} "
        "provider(s)",
        unit.project_id, plan->units.size(), plan->predicted_cpu_seconds,
        plan->predicted_wall_seconds, speeds.size());
    return {};
}

Status Distributor::online_for_group(const std::vector<ProviderRecord>& providers,
                                     const std::string& group,
                                     std::map<std::string, WorkScope>* scopes,
                                     std::vector<std::string>* ids, std::vector<double>* speeds) {
    for (const ProviderRecord& pr : providers) {
        if (!statistics_.online(pr) || !(pr.speed > 0) || pr.blocked) continue;
        auto at = scopes->find(pr.id);
        if (at == scopes->end()) {
            auto scope = context_.store.work_scope_of(pr.id);
            if (!scope.ok()) return scope.error();
            at = scopes->emplace(pr.id, std::move(*scope)).first;
        }
        if (!at->second.allows(group)) continue;
        ids->push_back(pr.id);
        speeds->push_back(pr.speed);
    }
    return {};
}

int Distributor::max_spp_of(const ProjectSettings& s) const {
    const double pixels = double(s.width) * s.height * (s.frame_last - s.frame_first + 1);
    return int(std::clamp(settings_.max_paths_per_project / pixels, 1.0, double(1 << 20)));
}

void Distributor::replan_deadlines(int64_t t) {
    // Only the open projects the Analyst planned to a deadline: the others are not read.
    auto projects = context_.store.open_deadline_projects();
    if (!projects.ok()) {
        spdlog::error("deadline re-plan: {}", projects.error().message);
        return;
    }
    const std::vector<ProjectRecord>& due = *projects;
    if (due.empty()) return;
    auto providers = context_.store.list_providers();
    if (!providers.ok()) return;
    std::map<std::string, WorkScope> scopes;
    for (const ProjectRecord& p : due) {
        // Only the machines that may render this project (its render group's) count.
        std::vector<std::string> ids;
        std::vector<double> speeds;
        if (Status st = online_for_group(*providers, p.group_id, &scopes, &ids, &speeds);
            !st.ok()) {
            spdlog::warn("project {}: deadline re-plan: {}", p.id, st.error().message);
            continue;
        }
        if (speeds.empty()) continue;  // nothing to predict on: the plan stays as it is
        auto sj = parse_json(p.settings_json, "settings");
        if (!sj.ok()) continue;
        auto s = project_settings_from_json(*sj);
        if (!s.ok() || !(s->deadline_seconds > 0) || s->requested_spp <= 0) continue;
        auto units = context_.store.list_units(p.id);
        if (!units.ok()) continue;
        // The units being rendered keep their providers busy for what is left of them; the queued
        // ones are what a re-plan may change.
        std::vector<double> busy(speeds.size(), 0.0), works;
        std::vector<UnitRecord> queued;
        for (const UnitRecord& u : *units) {
            if (u.kind != UnitKind::kRender) continue;
            if (u.state == UnitState::kQueued) {
                works.push_back(u.work);
                queued.push_back(u);
            } else if (u.state == UnitState::kLeased) {
                auto at = std::find(ids.begin(), ids.end(), u.provider_id);
                if (at == ids.end()) continue;
                size_t i = size_t(at - ids.begin());
                busy[i] += std::max(0.0, u.work / speeds[i] - double(t - u.leased_ms) / 1000.0);
            }
        }
        if (queued.empty()) continue;
        const double elapsed = double(t - p.created_ms) / 1000.0;
        const double left = s->deadline_seconds - elapsed;
        auto finish = [&](double k) {
            std::vector<double> scaled = works;
            for (double& w : scaled) w *= k;
            return predict_makespan(std::move(scaled), speeds, 0, busy);
        };
        const double predicted = finish(1.0);
        // Within a band around the deadline the plan stands: estimates err by some 10 %, and a
        // re-plan for every small drift would only churn.
        if (left > 0 && predicted >= 0.85 * left && predicted <= 1.05 * left) continue;
        // The factor on the queued tasks' samples that fills the time left (bisection: the finish
        // grows with it).
        double lo = 1.0 / 64, hi = 64;
        if (finish(lo) > left) {
            hi = lo;
        } else if (finish(hi) <= left) {
            lo = hi;
        } else {
            for (int i = 0; i < 40; ++i) {
                double mid = std::sqrt(lo * hi);
                (finish(mid) <= left ? lo : hi) = mid;
            }
        }
        const double k = lo;
        const int max_spp = max_spp_of(*s);
        std::vector<UnitRecord> changed;
        std::vector<double> new_works;
        for (UnitRecord u : queued) {
            const int spp = u.params.spp.value_or(s->spp);
            const int to = int(std::clamp(std::lround(spp * k), 1L, long(max_spp)));
            const double ratio = double(to) / spp;
            if (to != spp) {
                u.params.spp = to;
                u.work *= ratio;
                if (u.params.tuning) u.params.tuning->predicted_cpu_seconds *= ratio;
                changed.push_back(u);
            }
            new_works.push_back(u.work);
        }
        if (changed.empty()) continue;
        s->replans += 1;
        s->replan_finish_seconds = elapsed + predict_makespan(new_works, speeds, 0, busy);
        auto n = context_.store.replan_units(p.id, changed, to_json(*s).dump(), t);
        if (!n.ok()) {
            spdlog::warn("project {}: deadline re-plan: {}", p.id, n.error().message);
            continue;
        }
        spdlog::info(
            "project {}: deadline re-plan on {} provider(s): {:.1f} s left, predicted {:.1f} s; "
            "{} queued task(s) at x{:.2f} the samples, predicted finish {:.1f} s after submission",
            p.id, speeds.size(), left, predicted, *n, k, s->replan_finish_seconds);
        notify_changed();
    }
}

// Distributor::compose: blends each frame's tiles and stores EXR and PNG in the pool.
Status Distributor::compose_project(const std::string& id) {
    auto p = context_.store.get_project(id);
    if (!p.ok()) return p.error();
    if (!p->has_value() || (*p)->state != ProjectState::kComposing) return {};
    auto s = settings_of(**p);
    if (!s.ok()) return s.error();
    auto units = context_.store.list_units(id);
    if (!units.ok()) return units.error();
    // Tiles whose blobs are lost (corrupt on disk, or gone) are rendered again: the project goes
    // back to rendering rather than failing. Each tile is read once; once one is lost, the
    // remaining frames are only read, to find every lost tile, not composed.
    std::vector<int64_t> lost;
    std::mutex lost_mutex;
    for (int frame = s->frame_first; frame <= s->frame_last; ++frame) {
        std::vector<const UnitRecord*> of_frame;
        std::vector<StreamedTile> tiles;
        for (const UnitRecord& u : *units) {
            if (u.frame != frame || u.kind != UnitKind::kRender) continue;
            of_frame.push_back(&u);
            tiles.push_back(
                StreamedTile{u.region, u.core, hands_in_edge_sums(*s, u.region, u.core, u.params)});
        }
        // A stand-in of the right shape for a tile that is not composed.
        auto lost_tile = [&](size_t i) {
            const Region& r = tiles[i].region;
            TileResult t{Image(r.width(), r.height()), {}};
            if (tiles[i].edge_sums) t.edges = EdgeSums(r, s->width, s->height);
            return t;
        };
        // Each tile is read from the pool when the composition reaches it (a band of rows at a
        // time), not all at once: an 8K frame of 2,000 tiles holds a few dozen.
        auto read = [&](size_t i) -> Result<TileResult> {
            const UnitRecord& u = *of_frame[i];
            auto bytes = context_.pool.get(u.result_hash);
            if (!bytes.ok()) {
                ErrorCode code = bytes.error().code;
                if (code != ErrorCode::kInternal && code != ErrorCode::kNotFound)
                    return bytes.error().with_context(fmt::format("unit {}", u.id));
                spdlog::error(
                    "project {}: the result of unit {} is lost ({}); it is rendered again", id,
                    u.id, bytes.error().message);
                std::lock_guard<std::mutex> lock(lost_mutex);
                lost.push_back(u.id);
                return lost_tile(i);  // the frame is dropped
            }
            bool composing;
            {
                std::lock_guard<std::mutex> lock(lost_mutex);
                composing = lost.empty();
            }
            if (!composing) return lost_tile(i);
            auto tile =
                decode_tile_result(*bytes, u.region, s->width, s->height, tiles[i].edge_sums);
            if (!tile.ok()) return tile.error().with_context(fmt::format("unit {}", u.id));
            return tile;
        };
        if (!lost.empty()) {
            // Only looking for every lost tile now.
            for (size_t i = 0; i < tiles.size(); ++i) {
                auto checked = read(i);
                if (!checked.ok()) return checked.error();
            }
            continue;
        }
        auto streamed = compose_frame_streamed(s->width, s->height, tiles, read);
        if (!streamed.ok()) return streamed.error();
        std::sort(lost.begin(), lost.end());
        if (!lost.empty()) continue;
        const Image& composed = *streamed;
        FrameResult r;
        r.frame = frame;
        // The two encodings (~0.1 s each for 512x512) run side by side: composition is on the
        // critical path between the last tile and the client's result.
        auto png_job = std::async(std::launch::async, [&composed] { return encode_png(composed); });
        auto exr = encode_exr(composed);
        auto png = png_job.get();
        if (!exr.ok()) return exr.error();
        if (!png.ok()) return png.error();
        auto exr_hash = context_.pool.put(*exr);
        if (!exr_hash.ok()) return exr_hash.error();
        auto png_hash = context_.pool.put(*png);
        if (!png_hash.ok()) return png_hash.error();
        r.exr_hash = *exr_hash;
        r.png_hash = *png_hash;
        YAFRID_TRY(context_.store.set_frame_result(id, r));
    }
    if (!lost.empty()) {
        auto n = context_.store.requeue_units(id, lost, now());
        if (!n.ok()) return n.error();
        on_units_changed();
        return {};
    }
    auto set = context_.store.set_project_state(id, ProjectState::kDone, "", now());
    if (!set.ok()) return set.error();
    spdlog::info("project {} done", id);
    notify_changed();
    return {};
}

}  // namespace yafrid
