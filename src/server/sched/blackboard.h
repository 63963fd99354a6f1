// MAgArRO's blackboard: the Master posts tasks, agents bid their expected finish time in
// contract-net auctions, and the best bid wins. Pure logic with the clock passed in, so the server
// and `yafrid simulate` run the very same auctions.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "grid/wire.h"
#include "server/store/store.h"
#include "util/error.h"

namespace yafrid {

// A task on the board: a queued work unit scheduled by auction.
struct AuctionTask {
    int64_t unit_id = 0;
    std::string project_id;
    double work = 0;       // estimated benchmark Mpaths at the planned parameters
    int pixels = 0;        // pixels the unit renders
    int priority = 0;      // the project's: higher first, then costlier first
    UnitParams params;     // what agents need to bid and tune: the planned parameters and tuning
    std::string group_id;  // the project's render group: only its members' machines may take it
};

struct Award {
    int64_t unit_id = 0;
    std::string agent;
    double finish_s = 0;  // the expected finish time that won, seconds from the round's close
    int64_t round = 0;
};

struct BlackboardOptions {
    // How long a round waits for the bids of agents that have not answered.
    int64_t bid_window_ms = 250;
    // Tasks an agent may hold won but not started. Few keep the schedule open to the bids of
    // agents that finish early (estimates are estimates); at least one keeps an agent from idling
    // between its tasks.
    int awards_ahead = 1;
    // An award not taken (leased) within this time goes back on the board: its agent is busy
    // with something that takes longer than it said, or cannot reach us.
    int64_t award_timeout_ms = 60000;
};

class Blackboard {
  public:
    struct Round {
        int64_t id = 0;
        int64_t deadline_ms = 0;
        std::vector<AuctionTask> tasks;
    };

    explicit Blackboard(BlackboardOptions options = {}) : options_(options) {}

    // Agents subscribe and leave at any time; a leaving agent's awards go back on the board
    // (returned: the orphaned units).
    void subscribe(const std::string& agent, int64_t now_ms);
    std::vector<int64_t> unsubscribe(const std::string& agent);
    // Agents not seen (subscribe() also touches) since now - window_ms leave.
    std::vector<int64_t> expire_agents(int64_t now_ms, int64_t window_ms);
    bool subscribed(const std::string& agent) const { return agents_.count(agent) > 0; }
    size_t agent_count() const { return agents_.size(); }

    // Tasks. post() ignores a task the board already holds (open, in the round, or awarded).
    void post(const AuctionTask& task);
    // The task left the board's hands (leased, done, cancelled): forget it wherever it is.
    void withdraw(int64_t unit_id);
    // The agent may not get this task (its project blocklisted it).
    void exclude(int64_t unit_id, const std::string& agent);
    // Which projects the agent's machine may render (WorkScope: public ones, its groups'). An
    // agent whose scope was never set may take public tasks only.
    void set_scope(const std::string& agent, WorkScope scope);
    bool holds(int64_t unit_id) const { return where_.count(unit_id) > 0; }
    std::vector<int64_t> held_units() const;
    size_t open_tasks() const { return open_.size(); }

    // Opens a round when none is open, tasks wait and some agent has room for an award. The round
    // offers, of the tasks some agent with room may take, those of the highest project priority
    // and, among them, the costliest first (longest-processing-time order), a few per agent.
    // Returns whether a round is open after the call.
    bool open_round(int64_t now_ms);
    const std::optional<Round>& round() const { return round_; }
    // The open round's tasks this agent may bid for, if it has room and has not bid yet.
    std::optional<Round> call_for(const std::string& agent) const;
    // Records an agent's bids for the open round. Errors name what is wrong (unknown round,
    // agent not subscribed, task not in the round, negative time).
    Status bid(const BidSet& bids);
    // Closes the open round when every subscribed agent with room (and a task it may take) has
    // bid, or the window has passed, and
    // awards its tasks: costliest first, each to the bid that finishes first counting the tasks
    // already awarded to that agent in this round. Tasks nobody won go back on the board.
    std::vector<Award> close_round_if_due(int64_t now_ms);

    // What the board holds, for statistics and the administrator.
    struct Snapshot {
        std::vector<int64_t> open;  // waiting for a round, costliest first
        std::optional<Round> round;
        std::vector<std::string> round_bidders;  // agents that have bid in the open round
        std::map<std::string, std::vector<int64_t>> awards;  // every subscribed agent's awards
        std::map<std::string, int64_t> last_seen;
    };
    Snapshot snapshot() const;

    // Awards older than award_timeout_ms go back on the board (returned: the units).
    std::vector<int64_t> expire_awards(int64_t now_ms);
    // For a provider that does not bid: the first open task it may take (`scope` and the
    // exclusions), in round order, taken off the board (so that a project is rendered even when
    // no agent bids for it).
    std::optional<AuctionTask> take_open(const std::string& provider, const WorkScope& scope);
    std::vector<std::string> agents() const;

    // The agent's oldest award, taken off the board (the caller leases it).
    std::optional<int64_t> take_award(const std::string& agent);
    std::vector<int64_t> awards_of(const std::string& agent) const;

  private:
    enum class Place { kOpen, kRound, kAwarded };
    int room_of(const std::string& agent) const;
    bool may_take(int64_t unit, const std::string& agent) const;
    bool may_take(int64_t unit, const std::string& agent, const WorkScope& scope) const;
    // Round order: higher project priority, then costlier, then lower unit id (the queue's).
    struct OpenKey {
        int priority = 0;
        double work = 0;
        int64_t unit = 0;
        bool operator<(const OpenKey& o) const {
            if (priority != o.priority) return priority > o.priority;
            if (work != o.work) return work > o.work;
            return unit < o.unit;
        }
    };
    OpenKey key_of(int64_t unit) const;  // the unit must be in tasks_
    std::vector<int64_t> open_in_order() const;
    std::vector<std::string> agents_with_room() const;

    // Blackboard Private Members
    BlackboardOptions options_;
    std::map<std::string, int64_t> agents_;  // agent -> last seen
    std::map<int64_t, AuctionTask> tasks_;   // every task the board holds
    std::map<int64_t, Place> where_;
    std::set<OpenKey> open_;  // in round order, so a round takes the first few
    std::map<int64_t, std::set<std::string>> excluded_;
    std::map<std::string, WorkScope> scopes_;             // agent -> what its machine may render
    std::map<std::string, std::vector<int64_t>> awards_;  // agent -> units won, oldest first
    std::map<int64_t, int64_t> awarded_at_;               // unit -> when it was won
    std::optional<Round> round_;
    std::map<std::string, BidSet> round_bids_;
    int64_t next_round_ = 1;
};

// The makespan of list-scheduling tasks in longest-processing-time order on providers of the
// given speeds, each task to the provider that would finish it first (what the auctions do when
// every estimate is right). For the finish-time prediction. works and speeds in the same units.
// `busy_s`, if given (one per provider), is how long each provider is still busy before it can
// start (the unit it renders now).
double predict_makespan(std::vector<double> works, const std::vector<double>& speeds,
                        double overhead_s = 0, const std::vector<double>& busy_s = {});

}  // namespace yafrid
