// The contract-net blackboard (see blackboard.h).
#include "server/sched/blackboard.h"

#include <algorithm>
#include <cmath>

namespace yafrid {

void Blackboard::subscribe(const std::string& agent, int64_t now_ms) { agents_[agent] = now_ms; }

std::vector<int64_t> Blackboard::unsubscribe(const std::string& agent) {
    std::vector<int64_t> orphans;
    agents_.erase(agent);
    scopes_.erase(agent);
    round_bids_.erase(agent);
    auto it = awards_.find(agent);
    if (it != awards_.end()) {
        for (int64_t unit : it->second) {
            where_[unit] = Place::kOpen;
            open_.insert(key_of(unit));
            awarded_at_.erase(unit);
            orphans.push_back(unit);
        }
        awards_.erase(it);
    }
    return orphans;
}

std::vector<int64_t> Blackboard::expire_agents(int64_t now_ms, int64_t window_ms) {
    std::vector<std::string> gone;
    for (const auto& [agent, seen] : agents_)
        if (seen < now_ms - window_ms) gone.push_back(agent);
    std::vector<int64_t> orphans;
    for (const std::string& agent : gone) {
        std::vector<int64_t> o = unsubscribe(agent);
        orphans.insert(orphans.end(), o.begin(), o.end());
    }
    return orphans;
}

void Blackboard::post(const AuctionTask& task) {
    if (where_.count(task.unit_id)) return;
    tasks_[task.unit_id] = task;
    where_[task.unit_id] = Place::kOpen;
    open_.insert(key_of(task.unit_id));
}

void Blackboard::withdraw(int64_t unit_id) {
    auto it = where_.find(unit_id);
    if (it == where_.end()) return;
    if (it->second == Place::kAwarded) {
        for (auto& [agent, units] : awards_)
            units.erase(std::remove(units.begin(), units.end(), unit_id), units.end());
        awarded_at_.erase(unit_id);
    }
    if (it->second == Place::kRound && round_) {
        auto& ts = round_->tasks;
        ts.erase(std::remove_if(ts.begin(), ts.end(),
                                [&](const AuctionTask& t) { return t.unit_id == unit_id; }),
                 ts.end());
    }
    open_.erase(key_of(unit_id));
    excluded_.erase(unit_id);
    tasks_.erase(unit_id);
    where_.erase(it);
}

void Blackboard::exclude(int64_t unit_id, const std::string& agent) {
    if (where_.count(unit_id)) excluded_[unit_id].insert(agent);
}

std::vector<int64_t> Blackboard::held_units() const {
    std::vector<int64_t> units;
    for (const auto& [unit, place] : where_) units.push_back(unit);
    return units;
}

int Blackboard::room_of(const std::string& agent) const {
    auto it = awards_.find(agent);
    int held = it == awards_.end() ? 0 : int(it->second.size());
    return std::max(0, options_.awards_ahead - held);
}

void Blackboard::set_scope(const std::string& agent, WorkScope scope) {
    if (!agents_.count(agent)) return;
    scopes_[agent] = std::move(scope);
    // Awards of projects the machine may no longer render (it left the group) go back.
    auto it = awards_.find(agent);
    if (it == awards_.end()) return;
    std::vector<int64_t> kept;
    for (int64_t unit : it->second) {
        if (may_take(unit, agent)) {
            kept.push_back(unit);
            continue;
        }
        where_[unit] = Place::kOpen;
        open_.insert(key_of(unit));
        awarded_at_.erase(unit);
    }
    it->second = std::move(kept);
}

std::vector<std::string> Blackboard::agents() const {
    std::vector<std::string> out;
    for (const auto& [agent, seen] : agents_) out.push_back(agent);
    return out;
}

bool Blackboard::may_take(int64_t unit, const std::string& agent) const {
    static const WorkScope kPublicOnly;
    auto scope = scopes_.find(agent);
    return may_take(unit, agent, scope == scopes_.end() ? kPublicOnly : scope->second);
}

bool Blackboard::may_take(int64_t unit, const std::string& agent, const WorkScope& scope) const {
    auto task = tasks_.find(unit);
    if (task == tasks_.end() || !scope.allows(task->second.group_id)) return false;
    auto ex = excluded_.find(unit);
    return ex == excluded_.end() || !ex->second.count(agent);
}

Blackboard::OpenKey Blackboard::key_of(int64_t unit) const {
    const AuctionTask& t = tasks_.at(unit);
    return OpenKey{t.priority, t.work, unit};
}

std::vector<int64_t> Blackboard::open_in_order() const {
    std::vector<int64_t> order;
    for (const OpenKey& k : open_) order.push_back(k.unit);
    return order;
}

std::vector<std::string> Blackboard::agents_with_room() const {
    std::vector<std::string> out;
    for (const auto& [agent, seen] : agents_)
        if (room_of(agent) > 0) out.push_back(agent);
    return out;
}

bool Blackboard::open_round(int64_t now_ms) {
    if (round_) return true;
    if (open_.empty()) return false;
    std::vector<std::string> bidders = agents_with_room();
    if (bidders.empty()) return false;
    size_t room = 0;
    for (const std::string& a : bidders) room += size_t(room_of(a));
    // A few tasks per free place: enough for the bids to spread the costly ones, few enough that
    // the cheap tail stays on the board for whoever frees up first.
    size_t count = std::max<size_t>(4, 2 * room);
    // Only tasks some agent with room may take: a project that blocklisted every bidder must not
    // fill the rounds and starve the others.
    std::vector<int64_t> order;
    for (const OpenKey& k : open_) {
        if (order.size() >= count) break;
        bool someone = false;
        for (const std::string& a : bidders) someone = someone || may_take(k.unit, a);
        if (someone) order.push_back(k.unit);
    }
    if (order.empty()) return false;
    Round r;
    r.id = next_round_++;
    r.deadline_ms = now_ms + options_.bid_window_ms;
    for (int64_t unit : order) {
        r.tasks.push_back(tasks_.at(unit));
        open_.erase(key_of(unit));
        where_[unit] = Place::kRound;
    }
    round_ = std::move(r);
    round_bids_.clear();
    return true;
}

std::optional<Blackboard::Round> Blackboard::call_for(const std::string& agent) const {
    if (!round_ || !agents_.count(agent) || round_bids_.count(agent) || room_of(agent) <= 0)
        return std::nullopt;
    Round r;
    r.id = round_->id;
    r.deadline_ms = round_->deadline_ms;
    for (const AuctionTask& t : round_->tasks)
        if (may_take(t.unit_id, agent)) r.tasks.push_back(t);
    if (r.tasks.empty()) return std::nullopt;
    return r;
}

Status Blackboard::bid(const BidSet& bids) {
    if (!agents_.count(bids.agent))
        return make_error(ErrorCode::kInvalidArgument, "agent '{}' has not subscribed", bids.agent);
    if (!round_ || round_->id != bids.round)
        return make_error(ErrorCode::kNotFound, "round {} is not open (late bids lose)",
                          bids.round);
    if (!std::isfinite(bids.ready_s) || bids.ready_s < 0)
        return make_error(ErrorCode::kInvalidArgument, "ready_s: expected seconds >= 0");
    std::set<int64_t> in_round;
    for (const AuctionTask& t : round_->tasks) in_round.insert(t.unit_id);
    for (size_t i = 0; i < bids.bids.size(); ++i) {
        const Bid& b = bids.bids[i];
        if (!in_round.count(b.unit_id))
            return make_error(ErrorCode::kInvalidArgument, "bids[{}]: unit {} is not in round {}",
                              i, b.unit_id, bids.round);
        if (!std::isfinite(b.duration_s) || b.duration_s < 0)
            return make_error(ErrorCode::kInvalidArgument,
                              "bids[{}].duration_s: expected seconds >= 0", i);
    }
    round_bids_[bids.agent] = bids;
    return {};
}

std::vector<Award> Blackboard::close_round_if_due(int64_t now_ms) {
    std::vector<Award> awards;
    if (!round_) return awards;
    // Every subscribed agent with room that may bid for something, including agents that
    // subscribed after the round opened: an early closing must not hand the costliest task to
    // whoever happened to answer first.
    bool everyone = true;
    for (const auto& [agent, seen] : agents_) {
        if (round_bids_.count(agent) || room_of(agent) <= 0) continue;
        bool eligible = false;
        for (const AuctionTask& t : round_->tasks)
            eligible = eligible || may_take(t.unit_id, agent);
        if (eligible) everyone = false;
    }
    if (!everyone && now_ms < round_->deadline_ms) return awards;

    // Costliest first (the round is in that order); each task to the earliest finish.
    std::map<std::string, double> extra;  // durations awarded to each agent in this round
    std::map<std::string, int> room;
    for (const auto& [agent, b] : round_bids_) room[agent] = room_of(agent);
    for (const AuctionTask& t : round_->tasks) {
        const std::string* best = nullptr;
        double best_finish = 0, best_duration = 0;
        for (const auto& [agent, b] : round_bids_) {
            if (room[agent] <= 0 || !agents_.count(agent) || !may_take(t.unit_id, agent)) continue;
            for (const Bid& bid : b.bids) {
                if (bid.unit_id != t.unit_id) continue;
                double finish = b.ready_s + extra[agent] + bid.duration_s;
                // Ties go to the agent first in name order (the map's order): deterministic.
                if (!best || finish < best_finish) {
                    best = &agent;
                    best_finish = finish;
                    best_duration = bid.duration_s;
                }
            }
        }
        if (!best) {
            where_[t.unit_id] = Place::kOpen;  // unawarded: auctioned again
            open_.insert(key_of(t.unit_id));
            continue;
        }
        extra[*best] += best_duration;
        --room[*best];
        where_[t.unit_id] = Place::kAwarded;
        awards_[*best].push_back(t.unit_id);
        awarded_at_[t.unit_id] = now_ms;
        awards.push_back(Award{t.unit_id, *best, best_finish, round_->id});
    }
    round_.reset();
    round_bids_.clear();
    return awards;
}

std::vector<int64_t> Blackboard::expire_awards(int64_t now_ms) {
    std::vector<int64_t> expired;
    for (const auto& [unit, at] : awarded_at_)
        if (at < now_ms - options_.award_timeout_ms) expired.push_back(unit);
    for (int64_t unit : expired) {
        for (auto& [agent, units] : awards_)
            units.erase(std::remove(units.begin(), units.end(), unit), units.end());
        awarded_at_.erase(unit);
        where_[unit] = Place::kOpen;
        open_.insert(key_of(unit));
    }
    return expired;
}

std::optional<AuctionTask> Blackboard::take_open(const std::string& provider,
                                                 const WorkScope& scope) {
    for (auto it = open_.begin(); it != open_.end(); ++it) {
        if (!may_take(it->unit, provider, scope)) continue;
        int64_t unit = it->unit;
        AuctionTask t = tasks_.at(unit);
        open_.erase(it);  // the loop ends here
        excluded_.erase(unit);
        tasks_.erase(unit);
        where_.erase(unit);
        return t;
    }
    return std::nullopt;
}

Blackboard::Snapshot Blackboard::snapshot() const {
    Snapshot snap;
    snap.open = open_in_order();
    snap.round = round_;
    for (const auto& [agent, bids] : round_bids_) snap.round_bidders.push_back(agent);
    for (const auto& [agent, seen] : agents_) {
        snap.last_seen[agent] = seen;
        snap.awards[agent] = awards_of(agent);
    }
    return snap;
}

std::optional<int64_t> Blackboard::take_award(const std::string& agent) {
    auto it = awards_.find(agent);
    if (it == awards_.end() || it->second.empty()) return std::nullopt;
    int64_t unit = it->second.front();
    it->second.erase(it->second.begin());
    awarded_at_.erase(unit);
    excluded_.erase(unit);
    tasks_.erase(unit);
    where_.erase(unit);
    return unit;
}

std::vector<int64_t> Blackboard::awards_of(const std::string& agent) const {
    auto it = awards_.find(agent);
    return it == awards_.end() ? std::vector<int64_t>{} : it->second;
}

double predict_makespan(std::vector<double> works, const std::vector<double>& speeds,
                        double overhead_s, const std::vector<double>& busy_s) {
    if (speeds.empty()) return 0;
    std::sort(works.begin(), works.end(), std::greater<double>());
    std::vector<double> ready(speeds.size(), 0.0);
    for (size_t i = 0; i < ready.size() && i < busy_s.size(); ++i)
        ready[i] = std::max(0.0, busy_s[i]);
    for (double w : works) {
        size_t best = 0;
        double best_finish = 0;
        for (size_t i = 0; i < speeds.size(); ++i) {
            double finish = ready[i] + overhead_s + (speeds[i] > 0 ? w / speeds[i] : 1e30);
            if (i == 0 || finish < best_finish) {
                best = i;
                best_finish = finish;
            }
        }
        ready[best] = best_finish;
    }
    return *std::max_element(ready.begin(), ready.end());
}

}  // namespace yafrid
