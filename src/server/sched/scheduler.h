// The Distributor's scheduling decisions, in one place for the server and `yafrid simulate`: which
// unit a provider gets next (an auction's award first, else the queue), the blackboard kept in
// step with the store, lease expiry. Thread-safe; the clock is passed in.
#pragma once

#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "server/sched/blackboard.h"
#include "server/store/store.h"

namespace yafrid {

struct SchedulerOptions {
    BlackboardOptions board;
    int64_t lease_ms = 30000;
    // An agent that has not asked for proposals, bid or polled for work within this window is
    // gone: its awards are orphans and are auctioned again.
    int64_t agent_window_ms = 60000;
};
// (options.board.award_timeout_ms: awards not taken in time are auctioned again.)

class Scheduler {
  public:
    Scheduler(Store& store, SchedulerOptions options) : store_(store), options_(options) {}

    // The provider's next unit, leased to it with `lease`: its oldest award that can still be
    // leased, else the queue's next unit, else (for a provider that does not bid) an auctioned
    // task no agent has won. nullopt when there is nothing for it.
    Result<std::optional<UnitRecord>> next_unit(const std::string& provider_id,
                                                const std::string& lease, int64_t now_ms);
    // Expires leases, drops silent agents and awards not taken in time, posts queued auction
    // units the board does not hold (excluding the providers their project blocklisted) and
    // withdraws those no longer queued, opens a round if it can. Returns the leases expired.
    Result<int> tick(int64_t now_ms);
    // Brings the board up to date with the store (tick without the expiry).
    Status refresh(int64_t now_ms);

    // Agents: subscribing (or any call of theirs) keeps them on the board.
    void subscribe(const std::string& agent, int64_t now_ms);
    // A sign of life (heartbeat) from a provider: keeps it on the board if it is an agent.
    void touch(const std::string& agent, int64_t now_ms);
    std::vector<int64_t> unsubscribe(const std::string& agent);
    // The call for proposals this agent should answer now, if any (opens a round if it can). Only
    // for subscribed agents: asking does not subscribe.
    std::optional<Blackboard::Round> call_for(const std::string& agent, int64_t now_ms);
    // Records bids, then closes the round if every agent with room has bid.
    Result<std::vector<Award>> bid(const BidSet& bids, int64_t now_ms);
    // Closes the round if its window has passed (or everyone bid); returns the awards.
    std::vector<Award> close_if_due(int64_t now_ms);
    // When the open round's window closes, if a round is open.
    std::optional<int64_t> round_deadline() const;
    std::vector<int64_t> awards_of(const std::string& agent) const;
    // Whether this provider takes part in the auctions (is subscribed on the board).
    bool bids(const std::string& provider) const;
    Blackboard::Snapshot snapshot() const;
    size_t agent_count() const;

  private:
    Status refresh_locked(int64_t now_ms);

    // Scheduler Private Members
    Store& store_;
    SchedulerOptions options_;
    mutable std::mutex mu_;  // guards board_
    Blackboard board_{options_.board};
};

}  // namespace yafrid
