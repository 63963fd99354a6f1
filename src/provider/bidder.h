// MAgArRO's contract net on the provider's side: the second region of the provider's state
// machine, which runs beside the work cycle (an agent bids for the next tasks while it renders).
// It waits for calls for proposals, bids for each task offered its expected seconds (the task's
// work, as the agent's own rules would render it, over its calibrated speed) and says how soon it
// could start (its backlog: the rest of the task in hand plus the tasks it has won). Like the work
// cycle it talks to the server through GridPort and naps through an injected function, so it is
// tested against a fake server without sleeping.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <vector>

#include "grid/bid_model.h"
#include "grid/wire.h"
#include "provider/machine.h"

namespace yafrid {

enum class BidderState {
    kWaiting,    // for the work cycle to register (the calls need our identity)
    kListening,  // waiting for a call for proposals
    kBidding,    // answering the call in hand
    kBackingOff,
    kStopped,
};
const char* bidder_state_name(BidderState s);

struct BidderOptions {
    int poll_seconds = 20;
    double speed = 0;  // benchmark Mpaths/s (<= 0: 1, so that bids still order the tasks)
    int first_backoff_ms = 250, max_backoff_ms = 5000;
    int registration_check_ms = 100;
    // Whether the agent may bid now (its machine's working hours); empty: always. While not, it
    // asks for no calls and checks again every gate_check_ms.
    std::function<bool()> may_work;
    int gate_check_ms = 1000;
};

class Bidder {
  public:
    using Nap = std::function<void(int ms)>;  // returns early once stop or finish() is set
    using Clock = std::function<int64_t()>;   // milliseconds
    // The work (benchmark Mpaths) the agent expects an offered task to be at its own parameters;
    // empty: the task's planned work.
    using WorkOf = std::function<double(const OfferedTask&)>;
    Bidder(GridPort& port, BidderOptions options, const std::atomic<bool>& stop, Nap nap,
           Clock clock, WorkOf work_of = {});

    BidderState step();
    void run();  // steps until kStopped
    // Ends the bidding: the step in hand returns soon (a long poll is aborted), the next stops.
    void finish() { finished_ = true; }
    bool finishing() const { return finished_ || stop_; }

    // Told by the work cycle (from its thread).
    void registered() { registered_ = true; }
    void started(const WorkAssignment& w);
    void rendered(const WorkAssignment& w, bool ok, double seconds);

    BidderState state() const { return state_; }
    const std::vector<BidderState>& history() const { return history_; }
    double calibration() const;
    // The tasks this agent has won and not started (as the last call for proposals said), with
    // the seconds it expects each to take. Any thread.
    struct Queued {
        int64_t unit_id = 0;
        double seconds = 0;
    };
    std::vector<Queued> queue() const;

  private:
    BidderState back_off(BidderState retry);
    BidderState listening();
    BidderState bidding();
    BidSet answer(const CallForProposals& call);  // updates the plan

    // Bidder Private Members
    GridPort& port_;
    BidderOptions o_;
    const std::atomic<bool>& stop_;
    Nap nap_;
    Clock clock_;
    WorkOf work_of_;
    std::atomic<bool> finished_{false}, registered_{false};
    BidderState state_ = BidderState::kWaiting, retry_ = BidderState::kListening;
    std::vector<BidderState> history_;
    int backoff_ms_;
    std::optional<CallForProposals> call_;

    // The plan, shared with the work cycle's thread.
    mutable std::mutex plan_mutex_;
    std::map<int64_t, double> estimates_;  // unit -> the work we bid for (benchmark Mpaths)
    std::vector<int64_t> awards_;          // ours, as the last call said
    BidModel bid_model_;
    int64_t current_unit_ = 0;
    int64_t current_start_ms_ = 0;
    double current_work_ = 0;
};

}  // namespace yafrid
