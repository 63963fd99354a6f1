// The Distributor's scheduling side: leases, long polls, auctions, results, timers (see
// distributor.h). Projects are in distributor_projects.cpp, the Analyst and composition in
// distributor_jobs.cpp.
#include "server/distributor.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>

#include "core/photon_data.h"
#include "server/analyst.h"
#include "util/files.h"
#include "util/hash.h"

namespace yafrid {

SchedulerOptions scheduler_options(const DistributorSettings& s) {
    SchedulerOptions so;
    so.lease_ms = int64_t(s.lease_seconds) * 1000;
    // Agents ask for proposals at least every poll and heartbeat while they render.
    so.agent_window_ms = int64_t(s.poll_seconds + 5) * 1000;
    so.board.bid_window_ms = s.bid_window_ms;
    so.board.award_timeout_ms = 2 * so.lease_ms;
    return so;
}

// A parked request: for work (on_work) or for a call for proposals (on_call).
struct Distributor::Waiter {
    std::string provider_id;
    int64_t deadline_ms = 0;
    WorkCallback on_work;
    CallCallback on_call;
    std::list<std::shared_ptr<Waiter>>* list = nullptr;  // work_waiters_ or call_waiters_
    bool done = false;
    bool offering = false;     // a thread is leasing for this waiter
    bool offer_again = false;  // work came meanwhile: that thread tries again
};

Distributor::Distributor(DistributorContext context, DistributorSettings settings)
    : context_(std::move(context)),
      settings_(settings),
      identifier_(context_.store, context_.clock, context_.token, settings.registrations_per_hour,
                  settings.min_provider_version, settings.max_convicted_machines),
      statistics_(context_.store, context_.clock, int64_t(settings.online_seconds) * 1000),
      scheduler_(context_.store, scheduler_options(settings)) {}

void Distributor::hear_other_servers() {
    // Another server on the same database (PostgreSQL) handed out work, took results or made
    // projects: the waiting providers, the auctions and the live pages here see it at once. Not
    // in the constructor: the listening thread calls context_.changed, whose owner (the server's
    // composition root) may still be building what it reaches.
    context_.store.on_external_change([this] { on_units_changed(); });
}

Distributor::~Distributor() {
    context_.store.on_external_change(nullptr);
    stop();
}

Result<ProjectSettings> settings_of(const ProjectRecord& p) {
    auto sj = parse_json(p.settings_json, "settings");
    if (!sj.ok()) return sj.error();
    return project_settings_from_json(*sj);
}

// Distributor Leases

Result<WorkAssignment> Distributor::assignment_for(const UnitRecord& u) {
    auto p = context_.store.get_project(u.project_id);
    if (!p.ok()) return p.error();
    if (!p->has_value()) return make_error(ErrorCode::kNotFound, "project vanished");
    auto manifest = manifest_of((*p)->manifest_hash);
    if (!manifest.ok()) return manifest.error();
    auto settings = settings_of(**p);
    if (!settings.ok()) return settings.error();
    WorkAssignment w;
    w.unit_id = u.id;
    w.project_id = u.project_id;
    w.lease = u.lease;
    w.deadline_ms = u.deadline_ms;
    w.lease_seconds = settings_.lease_seconds;
    w.manifest_hash = (*p)->manifest_hash;
    w.manifest = **manifest;
    w.settings = *settings;
    w.frame = u.frame;
    w.region = u.region;
    if (u.kind == UnitKind::kAnalysis) {
        w.kind = WorkKind::kAnalysis;
        w.settings = analysis_settings(*settings);
        return w;
    }
    if (u.kind == UnitKind::kPhotons) {
        w.kind = WorkKind::kPhotons;  // the project's own settings: every tile's map
        return w;
    }
    if (settings->photons > 0) {
        // The frame's map, made by its photon unit (leased only once that is done).
        auto photons = context_.store.photon_unit(u.project_id, u.frame);
        if (!photons.ok()) return photons.error();
        if (!photons->has_value() || (*photons)->state != UnitState::kDone ||
            (*photons)->result_hash.empty())
            return make_error(ErrorCode::kInternal,
                              "unit {}: frame {} has photons but no photon map is made", u.id,
                              u.frame);
        w.photon_map = (*photons)->result_hash;
    }
    // A planned task's own parameters (set at creation; the provider reports what it used).
    if (u.params.light_samples) w.settings.light_samples = *u.params.light_samples;
    if (u.params.max_depth) w.settings.max_depth = *u.params.max_depth;
    if (u.params.spp) w.settings.spp = *u.params.spp;
    w.tuning = u.params.tuning;
    w.edge_sums = hands_in_edge_sums(*settings, u.region, u.core, u.params);
    return w;
}

void Distributor::set_failed(const std::string& project_id, const std::string& why) {
    auto set = context_.store.set_project_state(project_id, ProjectState::kFailed, why, now());
    if (!set.ok())
        spdlog::error("project {}: could not record its failure ({}): {}", project_id, why,
                      set.error().message);
    notify_changed();
}

Result<std::optional<WorkAssignment>> Distributor::try_lease(const std::string& provider_id) {
    for (int attempt = 0; attempt < 4; ++attempt) {
        auto u = scheduler_.next_unit(provider_id, context_.token(16), now());
        if (!u.ok()) return u.error();
        if (!u->has_value()) return std::optional<WorkAssignment>();
        auto w = assignment_for(**u);
        if (w.ok()) {
            after_lease(**u, provider_id);
            return std::optional<WorkAssignment>(std::move(w.value()));
        }
        // The project's data is unusable: fail it rather than hand out broken work.
        spdlog::error("project {}: {}", (*u)->project_id, w.error().message);
        set_failed((*u)->project_id, w.error().message);
    }
    return std::optional<WorkAssignment>();
}

void Distributor::after_lease(const UnitRecord& u, const std::string& provider_id) {
    ++leases_;
    notify_changed();  // a unit is leased: the web interface shows who renders it
    // An agent that leased an award has room for another: an open round counts on its bid, so
    // its parked call must hear of the round now, not at the next one.
    if (u.scheduling == Scheduling::kAuction) notify_agent(provider_id);
}

Result<std::vector<WorkAssignment>> Distributor::lease_several(const std::string& provider_id,
                                                               int count) {
    std::vector<WorkAssignment> out;
    if (count <= 0) return out;
    auto first = try_lease(provider_id);
    if (!first.ok()) return first.error();
    if (!first->has_value()) return out;
    out.push_back(std::move(**first));
    lease_queued(provider_id, count - 1, out);
    return out;
}

void Distributor::lease_queued(const std::string& provider_id, int count,
                               std::vector<WorkAssignment>& out) {
    if (count <= 0) return;
    // From the queue, by the store alone, in one transaction (the Scheduler's board is not
    // touched: its own lock is taken before the store's elsewhere).
    std::vector<std::string> leases;
    for (int i = 0; i < count; ++i) leases.push_back(context_.token(16));
    auto units = context_.store.lease_next_units(provider_id, leases, now(),
                                                 int64_t(settings_.lease_seconds) * 1000);
    if (!units.ok()) {
        // What the caller holds stands; these were not leased (their transaction wrote nothing).
        spdlog::warn("provider {}: {} more unit(s) not leased: {}", provider_id, count,
                     units.error().message);
        return;
    }
    for (const UnitRecord& u : *units) {
        auto w = assignment_for(u);
        if (!w.ok()) {
            // As try_lease does: broken project data fails the project rather than go out.
            spdlog::error("project {}: {}", u.project_id, w.error().message);
            (void)context_.store.release_lease(u.id, u.lease);
            set_failed(u.project_id, w.error().message);
            continue;
        }
        after_lease(u, provider_id);
        out.push_back(std::move(*w));
    }
}

// Distributor Waiting Providers

std::shared_ptr<Distributor::Waiter> Distributor::park(std::list<std::shared_ptr<Waiter>>& list,
                                                       const std::string& provider_id,
                                                       int64_t wait_ms, WorkCallback on_work,
                                                       CallCallback on_call) {
    auto w = std::make_shared<Waiter>();
    w->provider_id = provider_id;
    w->deadline_ms = now() + std::min<int64_t>(wait_ms, int64_t(settings_.poll_seconds) * 1000);
    w->on_work = std::move(on_work);
    w->on_call = std::move(on_call);
    w->list = &list;
    {
        std::lock_guard<std::mutex> lock(waiters_mutex_);
        list.push_back(w);
    }
    waiters_cv_.notify_all();
    if (context_.wake_at) context_.wake_at(w->deadline_ms);
    return w;
}

bool Distributor::finish(const std::shared_ptr<Waiter>& w,
                         Result<std::optional<WorkAssignment>> work,
                         std::optional<CallForProposals> call) {
    {
        std::lock_guard<std::mutex> lock(waiters_mutex_);
        if (w->done) return false;
        w->done = true;
        w->list->remove(w);
    }
    if (w->on_work) w->on_work(std::move(work));
    if (w->on_call) w->on_call(std::move(call));
    return true;
}

bool Distributor::offer_work(const std::shared_ptr<Waiter>& w) {
    // One offer at a time per waiter: two threads waking it must not lease two units.
    {
        std::lock_guard<std::mutex> lock(waiters_mutex_);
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
        std::lock_guard<std::mutex> lock(waiters_mutex_);
        if (a.ok() && !a->has_value() && w->offer_again && !w->done) {
            w->offer_again = false;
            continue;
        }
        w->offering = false;
        w->offer_again = false;
        break;
    }
    if (a.ok() && !a->has_value()) return false;
    std::optional<int64_t> unit;
    std::string lease;
    if (a.ok()) {
        unit = (*a)->unit_id;
        lease = (*a)->lease;
    }
    if (!finish(w, std::move(a), std::nullopt) && unit) {
        // The wait ended meanwhile: hand this unit (only this one) back at once.
        auto released = context_.store.release_lease(*unit, lease);
        if (!released.ok())
            spdlog::error("unit {}: could not hand back a lease nobody took: {}", *unit,
                          released.error().message);
        on_units_changed();
    }
    return true;  // answered (with work or an error); others may still be served
}

void Distributor::wake_waiters() {
    std::vector<std::shared_ptr<Waiter>> ws;
    {
        std::lock_guard<std::mutex> lock(waiters_mutex_);
        ws.assign(work_waiters_.begin(), work_waiters_.end());
    }
    if (ws.empty()) return;  // no one waits: no blocklist to read
    // Once there is nothing for a provider without awards that no project blocklisted, the
    // others without awards are not asked again: nothing for a provider that does not bid (the
    // queue and the tasks no agent won) is nothing for anyone; nothing for an agent (the queue) is
    // nothing for the other agents. A blocklisted provider that gets nothing says nothing of the
    // others, and providers with awards are always asked.
    std::set<std::string> blocked;
    auto blocklist = context_.store.blocklist();
    if (blocklist.ok())
        for (const auto& entry : *blocklist) blocked.insert(entry.second);
    bool nothing_for_plain = false, nothing_for_agents = false;
    for (auto& w : ws) {
        bool has_awards = !scheduler_.awards_of(w->provider_id).empty();
        bool agent = scheduler_.bids(w->provider_id);
        if (!has_awards && (nothing_for_plain || (agent && nothing_for_agents))) continue;
        if (offer_work(w) || has_awards || !blocklist.ok() || blocked.count(w->provider_id))
            continue;
        (agent ? nothing_for_agents : nothing_for_plain) = true;
    }
}

CallForProposals Distributor::call_for_proposals(const Blackboard::Round& r,
                                                 const std::string& agent) {
    CallForProposals c;
    c.round = r.id;
    c.deadline_ms = r.deadline_ms;
    c.window_ms = std::max<int64_t>(0, r.deadline_ms - now());
    for (const AuctionTask& t : r.tasks)
        c.tasks.push_back(OfferedTask{t.unit_id, t.project_id, t.work, t.pixels, t.params});
    c.awards = scheduler_.awards_of(agent);
    return c;
}

void Distributor::notify_agents() {
    std::vector<std::shared_ptr<Waiter>> ws;
    {
        std::lock_guard<std::mutex> lock(waiters_mutex_);
        ws.assign(call_waiters_.begin(), call_waiters_.end());
    }
    for (auto& w : ws) {
        auto r = scheduler_.call_for(w->provider_id, now());
        if (r) finish(w, std::optional<WorkAssignment>(), call_for_proposals(*r, w->provider_id));
    }
    // The round closes when its window ends, if not all agents bid before.
    auto deadline = scheduler_.round_deadline();
    if (deadline && context_.wake_at) context_.wake_at(*deadline + 1);
}

void Distributor::notify_agent(const std::string& agent) {
    std::shared_ptr<Waiter> w;
    {
        std::lock_guard<std::mutex> lock(waiters_mutex_);
        for (const auto& c : call_waiters_)
            if (c->provider_id == agent) w = c;
    }
    if (!w) return;
    if (auto r = scheduler_.call_for(agent, now()))
        finish(w, std::optional<WorkAssignment>(), call_for_proposals(*r, agent));
}

void Distributor::on_awards(const std::vector<Award>& awards) {
    for (const Award& a : awards)
        spdlog::debug("round {}: unit {} to {} (finish in {:.2f} s)", a.round, a.unit_id, a.agent,
                      a.finish_s);
    if (!awards.empty()) wake_waiters();
    notify_agents();
}

void Distributor::notify_changed() {
    if (context_.changed) context_.changed();
}

void Distributor::on_units_changed() {
    notify_changed();
    auto refreshed = scheduler_.refresh(now());
    if (!refreshed.ok())
        spdlog::error("the blackboard could not read the queue: {}", refreshed.error().message);
    wake_waiters();
    notify_agents();
}

void Distributor::end_waits_of(const std::string& provider_id) {
    std::vector<std::shared_ptr<Waiter>> parked;
    {
        std::lock_guard<std::mutex> lock(waiters_mutex_);
        for (auto* list : {&work_waiters_, &call_waiters_})
            for (auto& w : *list)
                if (w->provider_id == provider_id) parked.push_back(w);
    }
    for (auto& w : parked) finish(w, std::optional<WorkAssignment>(), std::nullopt);
}

size_t Distributor::waiting() const {
    std::lock_guard<std::mutex> lock(waiters_mutex_);
    return work_waiters_.size() + call_waiters_.size();
}

void Distributor::wait_for_waiting(size_t n) {
    std::unique_lock<std::mutex> lock(waiters_mutex_);
    waiters_cv_.wait(lock, [&] { return work_waiters_.size() + call_waiters_.size() >= n; });
}

// Distributor Provider Calls

Result<Credentials> Distributor::register_provider(const ProviderRegistration& registration,
                                                   const std::string& owner_id,
                                                   const std::string& address) {
    auto c = identifier_.register_provider(registration, owner_id, address);
    if (c.ok() && registration.bids) scheduler_.subscribe(c->id, now());
    return c;
}

Result<std::string> Distributor::scene_blob(const std::string& provider_id,
                                            const std::string& hash) {
    auto unit = context_.store.leased_unit_of(provider_id);
    if (!unit.ok()) return unit.error();
    const Error refused(
        ErrorCode::kNotFound,
        fmt::format("blob {}: not a file of the scene of a unit this provider holds", hash));
    if (!unit->has_value()) return refused;
    auto u = context_.store.get_unit(**unit);
    if (!u.ok()) return u.error();
    if (!u->has_value()) return refused;
    auto w = assignment_for(**u);
    if (!w.ok()) return refused;  // its project is gone, or its manifest cannot be read
    std::vector<std::string> paths;
    for (const auto& [path, h] : w->manifest.files)
        if (h == hash) paths.push_back(path);
    if (paths.empty() && w->manifest_hash != hash && w->photon_map != hash) return refused;
    auto data = context_.pool.get(hash);
    if (!data.ok() && paths.empty() && hash == w->photon_map) {
        // The frame's photon map is lost or corrupt: its unit makes it again (the same bytes),
        // and the frame's tiles wait for it.
        spdlog::error("project {}: the photon map of frame {} is lost ({}); it is made again",
                      w->project_id, w->frame, data.error().message);
        auto photons = context_.store.photon_unit(w->project_id, w->frame);
        if (photons.ok() && photons->has_value()) {
            auto n = context_.store.requeue_units(w->project_id, {(*photons)->id}, now());
            if (!n.ok()) return n.error();
            on_units_changed();
        }
        return make_error(ErrorCode::kNotFound,
                          "blob {}: the photon map of frame {} is lost and being made again", hash,
                          w->frame);
    }
    if (data.ok() || data.error().code != ErrorCode::kInternal) return data;
    // Corrupt on disk (and moved aside): the unpacked scene holds a copy of every file.
    spdlog::error("{}", data.error().message);
    for (const std::string& path : paths) {
        auto copy = read_text_file(context_.scenes_dir / w->manifest_hash / path);
        if (!copy.ok() || sha256_hex(*copy) != hash) continue;
        auto put = context_.pool.put(*copy, hash);
        if (!put.ok()) return put.error();
        spdlog::warn("blob {} restored from the unpacked scene's '{}'", hash, path);
        return std::move(copy.value());
    }
    std::string what = paths.empty() ? "its scene's manifest" : "scene file '" + paths[0] + "'";
    set_failed(w->project_id, fmt::format("{} ({}) is corrupt on the server's disk and no good "
                                          "copy is left: submit the project again",
                                          what, hash));
    return make_error(ErrorCode::kInternal,
                      "blob {} is corrupt on the server and cannot be restored; its project has "
                      "failed",
                      hash);
}

Status Distributor::touch_sign(const std::string& provider_id) {
    const int64_t t = now();
    {
        std::lock_guard<std::mutex> lock(touched_mutex_);
        auto it = touched_ms_.find(provider_id);
        if (it != touched_ms_.end() && t >= it->second && t - it->second < kTouchEveryMs) return {};
        if (touched_ms_.size() >= 100000) touched_ms_.clear();  // machines come and go
        touched_ms_[provider_id] = t;
    }
    auto touched = context_.store.touch_provider(provider_id, t, 0);
    if (!touched.ok()) {
        std::lock_guard<std::mutex> lock(touched_mutex_);
        touched_ms_.erase(provider_id);  // written next time
        return touched.error();
    }
    return {};
}

void Distributor::request_work(const std::string& provider_id, int64_t wait_ms, WorkCallback done) {
    if (Status touched = touch_sign(provider_id); !touched.ok()) return done(touched.error());
    auto a = try_lease(provider_id);
    if (!a.ok() || a->has_value() || wait_ms <= 0) return done(std::move(a));
    auto w = park(work_waiters_, provider_id, wait_ms, std::move(done), nullptr);
    // Work that arrived between the first try and the registration is not missed; only this
    // waiter needs another try (the others were offered that work when it arrived).
    offer_work(w);
}

void Distributor::request_call(const std::string& agent, int64_t wait_ms, CallCallback done) {
    if (Status touched = touch_sign(agent); !touched.ok())
        spdlog::warn("provider {}: {}", agent, touched.error().message);
    scheduler_.subscribe(agent, now());  // asking for proposals is what subscribes an agent
    if (auto r = scheduler_.call_for(agent, now())) {
        done(call_for_proposals(*r, agent));
        notify_agents();  // the round may have opened now: the others hear of it, its timer runs
        return;
    }
    if (wait_ms <= 0) return done(std::nullopt);
    auto w = park(call_waiters_, agent, wait_ms, nullptr, std::move(done));
    // A round that opened between the first look and the registration is not missed.
    if (auto r = scheduler_.call_for(agent, now()))
        finish(w, std::optional<WorkAssignment>(), call_for_proposals(*r, agent));
}

Result<std::vector<int64_t>> Distributor::bid(const BidSet& bids) {
    auto awards = scheduler_.bid(bids, now());
    if (!awards.ok()) {
        if (awards.error().code == ErrorCode::kNotFound)
            return Error(ErrorCode::kConflict, awards.error().message);
        return awards.error();
    }
    on_awards(*awards);
    return scheduler_.awards_of(bids.agent);
}

Result<std::optional<bool>> Distributor::heartbeat(const Heartbeat& beat) {
    YAFRID_TRY(context_.store.touch_provider(beat.provider_id, now(), beat.speed));
    scheduler_.touch(beat.provider_id, now());
    if (!beat.unit_id) return std::optional<bool>();
    auto renewed = context_.store.renew_lease(*beat.unit_id, beat.lease,
                                              now() + int64_t(settings_.lease_seconds) * 1000);
    if (!renewed.ok()) return renewed.error();
    return std::optional<bool>(*renewed);
}

Result<LeaveOutcome> Distributor::leave(const std::string& provider_id) {
    auto released = context_.store.release_provider_units(provider_id);
    if (!released.ok()) return released.error();
    YAFRID_TRY(context_.store.set_provider_left(provider_id, true));
    {
        std::lock_guard<std::mutex> lock(touched_mutex_);
        touched_ms_.erase(provider_id);  // its next request for work clears `left` at once
    }
    // Its parked requests end first, so none of them counts it in again.
    end_waits_of(provider_id);
    LeaveOutcome out;
    out.released = *released;
    out.orphaned_awards = scheduler_.unsubscribe(provider_id).size();
    spdlog::info("provider {} left ({} award(s) auctioned again)", provider_id,
                 out.orphaned_awards);
    on_units_changed();
    return out;
}

Status Distributor::unblock_provider(const std::string& provider_id) {
    auto p = context_.store.get_provider(provider_id);
    if (!p.ok()) return p.error();
    if (!p->has_value()) return make_error(ErrorCode::kNotFound, "no provider '{}'", provider_id);
    auto cleared = context_.store.unblock_provider(provider_id);
    if (!cleared.ok()) return cleared.error();
    if (!*cleared)
        return make_error(ErrorCode::kConflict, "provider '{}' is not blocked", provider_id);
    spdlog::info(
        "provider {} '{}' unblocked by an administrator; it is checked on every unit again",
        provider_id, (*p)->name);
    on_units_changed();
    return {};
}

Result<CompleteOutcome> Distributor::submit_result(const UnitUpload& upload) {
    auto checked = check_result(upload);
    if (!checked.ok()) return checked.error();
    bool photons = false;
    auto c = record_result(checked->provider_id, checked->unit_id, checked->result_hash,
                           checked->report, checked->agreement, photons, &checked->unit);
    if (!c.ok()) return c.error();
    return after_record(*c, checked->unit_id, photons);
}

Result<BatchOutcome> Distributor::submit_results(const std::vector<UnitUpload>& uploads, int next) {
    BatchOutcome out;
    std::vector<Result<CheckedResult>> checked;
    checked.reserve(uploads.size());
    for (const UnitUpload& upload : uploads) checked.push_back(check_result(upload));
    std::vector<std::optional<Result<CompleteResult>>> recorded(uploads.size());
    std::vector<char> photons(uploads.size(), 0);
    Status batch = context_.store.batch([&]() -> Status {
        for (size_t i = 0; i < uploads.size(); ++i) {
            if (!checked[i].ok()) continue;
            const CheckedResult& c = *checked[i];
            bool made_map = false;
            recorded[i] = record_result(c.provider_id, c.unit_id, c.result_hash, c.report,
                                        c.agreement, made_map, &c.unit);
            photons[i] = made_map;
        }
        return {};
    });
    for (size_t i = 0; i < uploads.size(); ++i) {
        if (!checked[i].ok()) {
            out.results.push_back(checked[i].error());
        } else if (!batch.ok()) {
            out.results.push_back(batch.error());
        } else if (!recorded[i]->ok()) {
            out.results.push_back(recorded[i]->error());
        } else {
            out.results.push_back(after_record(**recorded[i], uploads[i].unit_id, photons[i]));
        }
    }
    if (!batch.ok() || next <= 0 || uploads.empty()) return out;
    const std::string& provider_id = uploads.front().provider_id;
    if (Status touched = touch_sign(provider_id); !touched.ok()) {
        spdlog::warn("provider {}: no next units with its results: {}", provider_id,
                     touched.error().message);
        return out;
    }
    auto leased = lease_several(provider_id, next);
    if (!leased.ok()) {
        spdlog::warn("provider {}: no next units with its results: {}", provider_id,
                     leased.error().message);
        return out;
    }
    out.next = std::move(*leased);
    return out;
}

Result<Distributor::CheckedResult> Distributor::check_result(const UnitUpload& upload) {
    auto u = context_.store.get_unit(upload.unit_id);
    if (!u.ok()) return u.error();
    if (!u->has_value()) return make_error(ErrorCode::kNotFound, "no work unit {}", upload.unit_id);
    if (!is_sha256_hex(upload.checksum))
        return make_error(ErrorCode::kInvalidArgument,
                          "checksum: expected the SHA-256 of the result (64 lower-case hex "
                          "digits)");
    // Only a provider the unit was leased to may deliver it (its lease may have run out: a late
    // copy of a deterministic tile is as good as a fresh one). Anyone else's result for it, or
    // for a unit never leased, is refused.
    if ((*u)->provider_id != upload.provider_id) {
        auto leased = context_.store.was_leased_to(upload.unit_id, upload.provider_id);
        if (!leased.ok()) return leased.error();
        if (!*leased)
            return make_error(ErrorCode::kConflict, "work unit {} is not leased to provider {}",
                              upload.unit_id, upload.provider_id);
    }
    if ((*u)->kind == UnitKind::kPhotons || (*u)->kind == UnitKind::kRender) {
        Status fits = check_photons(**u, upload);
        if (!fits.ok()) return fits.error();
    }
    if ((*u)->kind == UnitKind::kPhotons) {
        auto h = context_.pool.put(upload.bytes, upload.checksum);
        if (!h.ok()) return h.error();
        return CheckedResult{upload.provider_id, upload.unit_id, *h, upload.report, "", **u};
    }
    const UnitRecord& unit = **u;
    Result<Image> tile = Image();
    if (unit.kind == UnitKind::kRender) {
        // A splatted tile may hand in edge sums after its pixels (wire.h: hands_in_edge_sums):
        // both are checked against its place in the frame.
        auto fixed = fixed_settings(unit.project_id);
        if (!fixed.ok()) return fixed.error();
        auto result =
            decode_tile_result(upload.bytes, unit.region, fixed->width, fixed->height,
                               hands_in_edge_sums(*fixed, unit.region, unit.core, unit.params));
        if (!result.ok())
            return result.error().with_context(fmt::format("result of unit {}", unit.id));
        tile = std::move(result->pixels);
    } else {
        tile = decode_tile(upload.bytes, unit.region.width(), unit.region.height());
    }
    if (!tile.ok()) return tile.error();
    if ((*u)->kind == UnitKind::kRender) {
        // Light is finite: a NaN or an infinity would spread through the blend into the image.
        for (int y = 0; y < tile->height(); ++y)
            for (int x = 0; x < tile->width(); ++x) {
                const Rgb& c = tile->at(x, y);
                for (int k = 0; k < 3; ++k)
                    if (!std::isfinite(c[k]))
                        return make_error(ErrorCode::kInvalidArgument,
                                          "result of unit {}: pixel {},{} is {} (expected finite "
                                          "values)",
                                          upload.unit_id, x, y, c[k]);
            }
    } else {
        // The Analyst plans from these costs: a broken provider must not spoil the plan.
        for (int y = 0; y < tile->height(); ++y)
            for (int x = 0; x < tile->width(); ++x) {
                const Rgb& c = tile->at(x, y);
                for (int k = 0; k < 3; ++k)
                    if (!std::isfinite(c[k]) || c[k] < 0)
                        return make_error(ErrorCode::kInvalidArgument,
                                          "analysis result of unit {}: pixel {},{} has cost {} "
                                          "(expected finite costs >= 0)",
                                          upload.unit_id, x, y, c[k]);
            }
    }
    auto h = context_.pool.put(upload.bytes, upload.checksum);
    if (!h.ok()) return h.error();
    std::string agreement;
    if ((*u)->kind == UnitKind::kAnalysis) {
        auto key = analysis_agreement(**u, upload.provider_id, *tile, *h);
        if (!key.ok()) return key.error();
        agreement = *key;
    }
    return CheckedResult{upload.provider_id, upload.unit_id, *h, upload.report, agreement, **u};
}

Result<std::shared_ptr<const SceneManifest>> Distributor::manifest_of(const std::string& hash) {
    if (auto cached = manifests_.find(hash)) return *cached;
    auto text = context_.pool.get(hash);
    if (!text.ok()) return text.error();
    auto mj = parse_json(*text, "manifest");
    if (!mj.ok()) return mj.error();
    auto manifest = scene_manifest_from_json(*mj);
    if (!manifest.ok()) return manifest.error();
    auto shared = std::make_shared<const SceneManifest>(std::move(*manifest));
    manifests_.put(hash, shared);
    return shared;
}

Result<ProjectSettings> Distributor::fixed_settings(const std::string& project_id) {
    if (auto cached = fixed_settings_.find(project_id)) return *cached;
    auto p = context_.store.get_project(project_id);
    if (!p.ok()) return p.error();
    if (!p->has_value()) return make_error(ErrorCode::kNotFound, "project {} is gone", project_id);
    auto s = settings_of(**p);
    if (!s.ok()) return s.error();
    fixed_settings_.put(project_id, *s);
    return *s;
}

// A photon unit's upload must be a photon map of its frame, made with the project's settings; a
// render unit of a frame with photons must have used the frame's map as it is now (not one found
// wrong and replaced while the tile was rendered).
Status Distributor::check_photons(const UnitRecord& unit, const UnitUpload& upload) {
    if (unit.kind == UnitKind::kRender) {
        // A frame has photons exactly when it has a photon unit, made with the project when its
        // settings ask for photons (fixed at creation): no lookup for a project without them.
        auto fixed = fixed_settings(unit.project_id);
        if (!fixed.ok()) return fixed.error();
        if (fixed->photons <= 0) return {};
        auto photons = context_.store.photon_unit(unit.project_id, unit.frame);
        if (!photons.ok()) return photons.error();
        if (!photons->has_value()) return {};
        const std::string& now_map = (*photons)->result_hash;
        if (upload.report.photon_map == now_map && !now_map.empty()) return {};
        return make_error(ErrorCode::kConflict,
                          "result of unit {}: rendered with photon map '{}', but frame {}'s map "
                          "is '{}' (header X-Photon-Map; a map found wrong is made again, and its "
                          "tiles with it)",
                          unit.id, upload.report.photon_map, unit.frame,
                          now_map.empty() ? "not made yet" : now_map);
    }
    auto p = context_.store.get_project(unit.project_id);
    if (!p.ok()) return p.error();
    if (!p->has_value())
        return make_error(ErrorCode::kNotFound, "project {} is gone", unit.project_id);
    auto s = settings_of(**p);
    if (!s.ok()) return s.error();
    auto map = decode_photon_map(upload.bytes);
    if (!map.ok())
        return map.error().with_context(fmt::format("result of photon unit {}", unit.id));
    PhotonMapSettings expected;
    expected.photons = s->photons;
    expected.radius = float(s->photon_radius);
    expected.seed = s->seed;
    expected.frame = unit.frame;
    expected.max_depth = s->max_depth;
    const PhotonMapSettings& got = map->settings;
    if (!(got == expected))
        return make_error(ErrorCode::kInvalidArgument,
                          "result of photon unit {}: a map of {} photons, radius {}, seed {}, "
                          "frame {}, depth {}; the project asks for {}, {}, {}, {}, {}",
                          unit.id, got.photons, got.radius, got.seed, got.frame, got.max_depth,
                          expected.photons, expected.radius, expected.seed, expected.frame,
                          expected.max_depth);
    return {};
}

// An analysis result's agreement key: "EXACT|SOFT", EXACT the SHA-256 of its computed channels
// (rays and variance, the same bits on every machine), SOFT the hash of the first earlier result
// with the same EXACT whose measured times agree within the tolerance, else its own hash.
Result<std::string> Distributor::analysis_agreement(const UnitRecord& unit,
                                                    const std::string& provider_id,
                                                    const Image& result,
                                                    const std::string& result_hash) {
    std::string exact;
    exact.reserve(result.pixels().size() * 2 * sizeof(float));
    for (const Rgb& p : result.pixels()) {
        exact.append(reinterpret_cast<const char*>(&p.y), sizeof(float));
        exact.append(reinterpret_cast<const char*>(&p.z), sizeof(float));
    }
    const std::string exact_hash = sha256_hex(exact);
    auto earlier = context_.store.unit_results(unit.id);
    if (!earlier.ok()) return earlier.error();
    for (const UnitResult& r : *earlier) {
        if (r.provider_id == provider_id) continue;
        const std::string key = r.agreement.empty() ? r.result_hash : r.agreement;
        const size_t bar = key.find('|');
        if (bar == std::string::npos || key.substr(0, bar) != exact_hash) continue;
        auto bytes = context_.pool.get(r.result_hash);
        if (!bytes.ok()) {
            // Not compared: this result then stands on its own, and a third provider decides.
            spdlog::error("unit {}: the analysis result of {} cannot be read to compare with: {}",
                          unit.id, r.provider_id, bytes.error().message);
            continue;
        }
        auto other = decode_tile(*bytes, unit.region.width(), unit.region.height());
        if (!other.ok()) continue;
        AnalysisComparison c = compare_analyses(result, *other, settings_.analysis_tolerance);
        if (c.agree()) return exact_hash + key.substr(bar);
        spdlog::warn("unit {}: the analysis of {} and that of {} disagree: {}", unit.id,
                     provider_id, r.provider_id, c.disagreement);
    }
    return exact_hash + "|" + result_hash;
}

// Whether this result should be checked against another provider's copy: always until the
// provider has validate_first agreeing results, then for validate_fraction of its units (chosen
// by the unit's lease token, which the provider cannot choose), and only when another provider
// of the same build is online to make the copy. A photon map is always checked: every tile of its
// frame is made with it.
Result<int> Distributor::copies_for(const std::string& provider_id, int64_t unit_id,
                                    const std::string& lease) {
    if (settings_.validate_first <= 0 && settings_.validate_fraction <= 0) return 1;
    auto me = context_.store.get_provider(provider_id);
    if (!me.ok()) return me.error();
    if (!me->has_value()) return 1;
    auto u = context_.store.get_unit(unit_id);
    if (!u.ok()) return u.error();
    bool check = (*me)->agreed < settings_.validate_first ||
                 (u->has_value() && (*u)->kind == UnitKind::kPhotons);
    if (!check && settings_.validate_fraction > 0) {
        std::string h = sha256_hex(fmt::format("{}/{}", unit_id, lease));
        double u = double(std::stoull(h.substr(0, 8), nullptr, 16)) / 4294967296.0;
        check = u < settings_.validate_fraction;
    }
    if (!check) return 1;
    // The copy must come from a machine that may render the project (its group's, if any).
    std::string group;
    if (u->has_value()) {
        auto p = context_.store.get_project((*u)->project_id);
        if (!p.ok()) return p.error();
        if (p->has_value()) group = (*p)->group_id;
    }
    auto all = context_.store.list_providers();
    if (!all.ok()) return all.error();
    // Heard from within a lease (heartbeats come three times a lease): one that was killed does
    // not hold a copy up.
    int64_t online_after = now() - int64_t(settings_.lease_seconds) * 1000;
    for (const ProviderRecord& p : *all) {
        if (p.id == provider_id || p.blocked || p.left || p.build != (*me)->build ||
            p.last_seen_ms < online_after)
            continue;
        auto scope = context_.store.work_scope_of(p.id);
        if (!scope.ok()) return scope.error();
        if (scope->allows(group)) return 2;
    }
    return 1;
}

Result<CompleteOutcome> Distributor::complete(const std::string& provider_id, int64_t unit_id,
                                              const std::string& result_hash,
                                              const RenderReport& report,
                                              const std::string& agreement) {
    bool photons = false;
    auto c = record_result(provider_id, unit_id, result_hash, report, agreement, photons);
    if (!c.ok()) return c.error();
    return after_record(*c, unit_id, photons);
}

Result<CompleteResult> Distributor::record_result(const std::string& provider_id, int64_t unit_id,
                                                  const std::string& result_hash,
                                                  const RenderReport& report,
                                                  const std::string& agreement, bool& photons,
                                                  const UnitRecord* known) {
    int copies = 1;
    photons = false;  // a frame's map: its tiles may be leased once it is done
    std::optional<UnitRecord> read;
    if (known == nullptr) {
        if (auto u = context_.store.get_unit(unit_id); u.ok() && u->has_value()) read = **u;
        if (read) known = &*read;
    }
    if (known != nullptr) {
        photons = known->kind == UnitKind::kPhotons;
        if (known->attempts > 0) {
            auto c = copies_for(provider_id, unit_id, known->lease);
            if (!c.ok()) return c.error();
            copies = *c;
        }
    }
    auto c = context_.store.complete_unit(unit_id, provider_id, result_hash, report, now(), copies,
                                          agreement);
    if (!c.ok()) return c.error();
    if (c->outcome == CompleteOutcome::kUnknownUnit)
        return make_error(ErrorCode::kNotFound, "no work unit {}", unit_id);
    return c;
}

CompleteOutcome Distributor::after_record(const CompleteResult& c, int64_t unit_id, bool photons) {
    ++(c.outcome == CompleteOutcome::kAccepted    ? accepted_
       : c.outcome == CompleteOutcome::kDuplicate ? duplicates_
                                                  : awaiting_copy_);
    for (const std::string& liar : c.liars)
        spdlog::error(
            "provider {} delivered a result that other providers' copies contradict: it is "
            "blocklisted, and {} unit(s) go back to the queue (those it rendered alone, and "
            "the tiles made with a photon map of its)",
            liar, c.units_reset);
    for (const std::string& p : c.outvoted)
        spdlog::warn(
            "provider {}: its analysis of unit {} was outvoted on its measured times (not "
            "blamed: times are not reproducible)",
            p, unit_id);
    if (c.outcome == CompleteOutcome::kAwaitingCopy || !c.liars.empty() ||
        (photons && c.outcome == CompleteOutcome::kAccepted))
        on_units_changed();
    else
        notify_changed();
    if (c.project_ready) schedule_compose(c.project_id);
    if (c.analysis_ready) schedule_analyst(unit_id);
    return c.outcome;
}

Result<FailOutcome> Distributor::fail(const std::string& provider_id, int64_t unit_id,
                                      const std::string& lease, const std::string& error) {
    auto f =
        context_.store.fail_unit(unit_id, provider_id, lease, error, settings_.failures, now());
    if (!f.ok()) return f.error();
    if (*f != FailOutcome::kStale) ++failures_;
    const char* names[] = {"requeued", "provider blocklisted", "project failed", "stale"};
    spdlog::warn("unit {} failed on {}: {} ({})", unit_id, provider_id, error, names[int(*f)]);
    on_units_changed();
    return *f;
}

// Distributor Timers

int64_t Distributor::tick() {
    std::lock_guard<std::mutex> ticking(tick_mutex_);
    int64_t t = now();
    if (t >= next_expiry_ms_) {
        next_expiry_ms_ = t + settings_.tick_ms;
        auto n = scheduler_.tick(t);
        if (!n.ok()) {
            spdlog::error("lease expiry: {}", n.error().message);
        } else if (*n > 0) {
            spdlog::info("{} expired lease(s) returned to the queue", *n);
            expiries_since_sample_ += *n;
            expiries_ += *n;
            notify_changed();
            wake_waiters();
        }
        // Units whose validation copy no second provider came for are taken as they are.
        int64_t wait = settings_.validation_wait_ms > 0 ? settings_.validation_wait_ms
                                                        : int64_t(settings_.lease_seconds) * 2000;
        auto settled = context_.store.settle_waiting_units(t - wait, t);
        if (!settled.ok()) {
            spdlog::error("validation: {}", settled.error().message);
        } else {
            for (const std::string& project : *settled) schedule_compose(project);
        }
    }
    on_awards(scheduler_.close_if_due(t));
    if (t >= next_replan_ms_) {
        next_replan_ms_ = t + kReplanMs;
        replan_deadlines(t);
    }
    if (settings_.stats_interval_ms > 0 && t >= next_stats_ms_) {
        Status st = next_stats_ms_ > 0
                        ? statistics_.sample(t, expiries_since_sample_, settings_.stats_keep_ms)
                        : statistics_.begin_sampling(t);
        if (!st.ok())
            spdlog::error("statistics: could not keep a sample: {}", st.error().message);
        else
            expiries_since_sample_ = 0;
        next_stats_ms_ = t + settings_.stats_interval_ms;
    }
    if (settings_.gc_interval_ms > 0 && t >= next_gc_ms_) {
        if (next_gc_ms_ > 0) schedule_gc();
        next_gc_ms_ = t + settings_.gc_interval_ms;
    }
    if (t >= next_analysis_retry_ms_) {
        if (next_analysis_retry_ms_ > 0) resume_analyses();
        next_analysis_retry_ms_ = t + settings_.analysis_retry_ms;
    }
    // Waits that ran out end empty.
    std::vector<std::shared_ptr<Waiter>> due;
    int64_t next = std::min(next_expiry_ms_, next_analysis_retry_ms_);
    if (settings_.stats_interval_ms > 0) next = std::min(next, next_stats_ms_);
    {
        std::lock_guard<std::mutex> lock(waiters_mutex_);
        for (auto* list : {&work_waiters_, &call_waiters_})
            for (auto& w : *list) {
                if (w->deadline_ms <= t)
                    due.push_back(w);
                else
                    next = std::min(next, w->deadline_ms);
            }
    }
    for (auto& w : due) finish(w, std::optional<WorkAssignment>(), std::nullopt);
    if (auto deadline = scheduler_.round_deadline()) next = std::min(next, *deadline + 1);
    return next;
}

}  // namespace yafrid
