// The Distributor's scheduling decisions (see scheduler.h).
#include "server/sched/scheduler.h"

#include <map>
#include <set>

namespace yafrid {

Result<std::optional<UnitRecord>> Scheduler::next_unit(const std::string& provider_id,
                                                       const std::string& lease, int64_t now_ms) {
    for (;;) {
        std::optional<int64_t> award;
        {
            std::lock_guard<std::mutex> lock(mu_);
            if (board_.subscribed(provider_id)) board_.subscribe(provider_id, now_ms);
            award = board_.take_award(provider_id);
        }
        if (!award) break;
        auto u = store_.lease_unit(*award, provider_id, lease, now_ms, options_.lease_ms);
        if (!u.ok()) return u.error();
        if (u->has_value()) return u;
        // Cancelled, failed, or taken meanwhile, or the project blocklisted this agent: next.
    }
    auto queued = store_.lease_next_unit(provider_id, lease, now_ms, options_.lease_ms);
    if (!queued.ok() || queued->has_value()) return queued;
    // A provider that does not bid takes what the agents have not won (of the projects it may
    // render), so that an auctioned project is rendered even when no agent takes part.
    std::optional<WorkScope> scope;
    for (;;) {
        std::optional<AuctionTask> open;
        {
            std::lock_guard<std::mutex> lock(mu_);
            if (board_.subscribed(provider_id)) break;
        }
        if (!scope) {
            auto s = store_.work_scope_of(provider_id);
            if (!s.ok()) return s.error();
            scope = std::move(*s);
        }
        {
            std::lock_guard<std::mutex> lock(mu_);
            if (board_.subscribed(provider_id)) break;
            open = board_.take_open(provider_id, *scope);
        }
        if (!open) break;
        auto u = store_.lease_unit(open->unit_id, provider_id, lease, now_ms, options_.lease_ms);
        if (!u.ok() || u->has_value()) return u;
    }
    return std::optional<UnitRecord>();
}

Result<int> Scheduler::tick(int64_t now_ms) {
    auto n = store_.expire_leases(now_ms);
    if (!n.ok()) return n.error();
    YAFRID_TRY(refresh(now_ms));
    return *n;
}

Status Scheduler::refresh(int64_t now_ms) {
    // Group memberships, opt-outs and blocks change: each agent's scope is read again, from the
    // store, without holding the board (the agents asking for work meanwhile need it).
    std::vector<std::string> agents;
    {
        std::lock_guard<std::mutex> lock(mu_);
        agents = board_.agents();
    }
    std::vector<std::pair<std::string, WorkScope>> scopes;
    for (const std::string& agent : agents) {
        auto scope = store_.work_scope_of(agent);
        if (!scope.ok()) return scope.error();
        scopes.emplace_back(agent, std::move(*scope));
    }
    std::lock_guard<std::mutex> lock(mu_);
    for (auto& [agent, scope] : scopes) board_.set_scope(agent, std::move(scope));
    return refresh_locked(now_ms);
}

Status Scheduler::refresh_locked(int64_t now_ms) {
    (void)board_.expire_agents(now_ms, options_.agent_window_ms);
    (void)board_.expire_awards(now_ms);
    auto queued = store_.queued_auction_units();
    if (!queued.ok()) return queued.error();
    auto blocklist = store_.blocklist();
    if (!blocklist.ok()) return blocklist.error();
    std::map<std::string, std::vector<std::string>> blocked;  // project -> providers
    for (const auto& [project, provider] : *blocklist) blocked[project].push_back(provider);
    struct ProjectFacts {
        int priority = 0;
        std::string group_id;
    };
    std::map<std::string, ProjectFacts> projects;
    std::set<int64_t> still;
    for (const UnitRecord& u : *queued) {
        still.insert(u.id);
        if (!board_.holds(u.id)) {
            if (!projects.count(u.project_id)) {
                auto p = store_.get_project(u.project_id);
                if (!p.ok()) return p.error();
                if (!p->has_value()) continue;  // deleted meanwhile
                projects[u.project_id] = {(*p)->priority, (*p)->group_id};
            }
            const ProjectFacts& facts = projects[u.project_id];
            AuctionTask t;
            t.unit_id = u.id;
            t.project_id = u.project_id;
            t.work = u.work;
            t.pixels = u.region.width() * u.region.height();
            t.priority = facts.priority;
            t.group_id = facts.group_id;
            t.params = u.params;
            board_.post(t);
        }
        // Providers the project blocklisted neither get the task offered nor win it.
        auto b = blocked.find(u.project_id);
        if (b != blocked.end())
            for (const std::string& provider : b->second) board_.exclude(u.id, provider);
    }
    for (int64_t unit : board_.held_units())
        if (!still.count(unit)) board_.withdraw(unit);
    (void)board_.open_round(now_ms);
    return {};
}

void Scheduler::subscribe(const std::string& agent, int64_t now_ms) {
    auto scope = store_.work_scope_of(agent);
    std::lock_guard<std::mutex> lock(mu_);
    board_.subscribe(agent, now_ms);
    // Until the store answers (an error here), the agent may take public tasks only, and the
    // lease's own check still applies.
    if (scope.ok()) board_.set_scope(agent, std::move(*scope));
}

void Scheduler::touch(const std::string& agent, int64_t now_ms) {
    std::lock_guard<std::mutex> lock(mu_);
    if (board_.subscribed(agent)) board_.subscribe(agent, now_ms);
}

std::vector<int64_t> Scheduler::unsubscribe(const std::string& agent) {
    std::lock_guard<std::mutex> lock(mu_);
    return board_.unsubscribe(agent);
}

bool Scheduler::bids(const std::string& provider) const {
    std::lock_guard<std::mutex> lock(mu_);
    return board_.subscribed(provider);
}

std::optional<Blackboard::Round> Scheduler::call_for(const std::string& agent, int64_t now_ms) {
    std::lock_guard<std::mutex> lock(mu_);
    (void)board_.open_round(now_ms);
    return board_.call_for(agent);
}

Result<std::vector<Award>> Scheduler::bid(const BidSet& bids, int64_t now_ms) {
    // An agent that had gone silent (and left the board) comes back with its scope.
    std::optional<WorkScope> scope;
    if (!this->bids(bids.agent)) {
        auto s = store_.work_scope_of(bids.agent);
        if (s.ok()) scope = std::move(*s);
    }
    std::lock_guard<std::mutex> lock(mu_);
    board_.subscribe(bids.agent, now_ms);
    if (scope) board_.set_scope(bids.agent, std::move(*scope));
    YAFRID_TRY(board_.bid(bids));
    std::vector<Award> awards = board_.close_round_if_due(now_ms);
    (void)board_.open_round(now_ms);
    return awards;
}

std::vector<Award> Scheduler::close_if_due(int64_t now_ms) {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<Award> awards = board_.close_round_if_due(now_ms);
    (void)board_.open_round(now_ms);
    return awards;
}

std::optional<int64_t> Scheduler::round_deadline() const {
    std::lock_guard<std::mutex> lock(mu_);
    if (!board_.round()) return std::nullopt;
    return board_.round()->deadline_ms;
}

std::vector<int64_t> Scheduler::awards_of(const std::string& agent) const {
    std::lock_guard<std::mutex> lock(mu_);
    return board_.awards_of(agent);
}

Blackboard::Snapshot Scheduler::snapshot() const {
    std::lock_guard<std::mutex> lock(mu_);
    return board_.snapshot();
}

size_t Scheduler::agent_count() const {
    std::lock_guard<std::mutex> lock(mu_);
    return board_.agent_count();
}

}  // namespace yafrid
