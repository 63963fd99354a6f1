// The provider's bidding region (see bidder.h).
#include "provider/bidder.h"

#include <spdlog/spdlog.h>

#include <algorithm>

namespace yafrid {

const char* bidder_state_name(BidderState s) {
    switch (s) {
        case BidderState::kWaiting:
            return "waiting";
        case BidderState::kListening:
            return "listening";
        case BidderState::kBidding:
            return "bidding";
        case BidderState::kBackingOff:
            return "backing off";
        case BidderState::kStopped:
            return "stopped";
    }
    return "unknown";
}

Bidder::Bidder(GridPort& port, BidderOptions options, const std::atomic<bool>& stop, Nap nap,
               Clock clock, WorkOf work_of)
    : port_(port),
      o_(options),
      stop_(stop),
      nap_(std::move(nap)),
      clock_(std::move(clock)),
      work_of_(std::move(work_of)),
      backoff_ms_(o_.first_backoff_ms),
      bid_model_(o_.speed) {}

void Bidder::run() {
    while (state_ != BidderState::kStopped) step();
}

BidderState Bidder::step() {
    BidderState next = BidderState::kStopped;
    if (finishing()) {
        next = BidderState::kStopped;
    } else {
        switch (state_) {
            case BidderState::kWaiting:
                if (registered_) {
                    next = BidderState::kListening;
                } else {
                    nap_(o_.registration_check_ms);
                    next = BidderState::kWaiting;
                }
                break;
            case BidderState::kListening:
                next = listening();
                break;
            case BidderState::kBidding:
                next = bidding();
                break;
            case BidderState::kBackingOff:
                nap_(backoff_ms_);
                backoff_ms_ = std::min(backoff_ms_ * 2, o_.max_backoff_ms);
                next = retry_;
                break;
            case BidderState::kStopped:
                return state_;
        }
    }
    state_ = next;
    history_.push_back(next);
    return next;
}

BidderState Bidder::back_off(BidderState retry) {
    retry_ = retry;
    return BidderState::kBackingOff;
}

BidderState Bidder::listening() {
    if (o_.may_work && !o_.may_work()) {
        nap_(o_.gate_check_ms);  // no bids for tasks the machine would not take now
        return BidderState::kListening;
    }
    int64_t asked = clock_();
    auto r = port_.request_call(o_.poll_seconds, finished_);
    if (finishing()) return BidderState::kStopped;
    if (!r.ok()) return back_off(BidderState::kListening);  // the server is away
    const PortReply& reply = r->first;
    if (reply.status == 200 && r->second) {
        backoff_ms_ = o_.first_backoff_ms;
        call_ = std::move(r->second);
        return BidderState::kBidding;
    }
    if (reply.status == 204) {
        backoff_ms_ = o_.first_backoff_ms;
        // A server that does not hold long polls (--poll-seconds 0) answers at once.
        if (clock_() - asked < 100) nap_(500);
        return BidderState::kListening;
    }
    // 403/404: the server forgot us and the work cycle registers again; 5xx: it is in trouble.
    spdlog::warn("asking for calls for proposals: HTTP {}: {}", reply.status, reply.message);
    return back_off(BidderState::kListening);
}

BidderState Bidder::bidding() {
    if (o_.may_work && !o_.may_work()) {  // closed (paused) while the call was on its way
        call_.reset();
        return BidderState::kListening;
    }
    BidSet bids = answer(*call_);
    call_.reset();
    auto r = port_.send_bids(bids);
    // A call is answered once: its round closes within its window, so a bid set that did not
    // arrive is not sent again (the next call carries our awards, and the plan follows them).
    if (!r.ok()) return back_off(BidderState::kListening);
    if (r->status != 200 && r->status != 409)  // 409: the round closed before our bids came
        spdlog::warn("bids refused: HTTP {}: {}", r->status, r->message);
    return BidderState::kListening;
}

BidSet Bidder::answer(const CallForProposals& call) {
    BidSet out;
    out.round = call.round;
    std::lock_guard<std::mutex> lock(plan_mutex_);
    // Estimates of tasks we did not win are dropped; ours are kept for the backlog.
    std::map<int64_t, double> kept;
    for (int64_t a : call.awards) {
        auto it = estimates_.find(a);
        if (it != estimates_.end()) kept.insert(*it);
    }
    if (current_unit_ && estimates_.count(current_unit_))
        kept[current_unit_] = estimates_[current_unit_];
    estimates_ = std::move(kept);
    awards_ = call.awards;
    for (const OfferedTask& t : call.tasks) {
        double work = work_of_ ? work_of_(t) : t.work;
        estimates_[t.unit_id] = work;
        out.bids.push_back(Bid{t.unit_id, bid_model_.seconds(work)});
    }
    // When we could start a new task: what is left of the current one plus the tasks won and not
    // started.
    double ready = 0;
    if (current_unit_ != 0) {
        double elapsed = double(clock_() - current_start_ms_) / 1000.0;
        // A queue unit has no estimate: guess it half done (as long again as it has taken).
        ready += current_work_ > 0 ? std::max(0.0, bid_model_.seconds(current_work_) - elapsed)
                                   : elapsed;
    }
    for (int64_t a : call.awards) {
        auto it = estimates_.find(a);
        if (it != estimates_.end() && a != current_unit_) ready += bid_model_.seconds(it->second);
    }
    out.ready_s = ready;
    return out;
}

void Bidder::started(const WorkAssignment& w) {
    std::lock_guard<std::mutex> lock(plan_mutex_);
    current_unit_ = w.unit_id;
    current_start_ms_ = clock_();
    auto it = estimates_.find(w.unit_id);
    current_work_ = it == estimates_.end() ? 0.0 : it->second;
}

void Bidder::rendered(const WorkAssignment& w, bool ok, double seconds) {
    std::lock_guard<std::mutex> lock(plan_mutex_);
    // Our measured speed on real work calibrates the next bids.
    if (ok && w.kind == WorkKind::kRender) bid_model_.observe(current_work_, seconds);
    current_unit_ = 0;
    estimates_.erase(w.unit_id);
    awards_.erase(std::remove(awards_.begin(), awards_.end(), w.unit_id), awards_.end());
}

std::vector<Bidder::Queued> Bidder::queue() const {
    std::lock_guard<std::mutex> lock(plan_mutex_);
    std::vector<Queued> out;
    for (int64_t a : awards_) {
        if (a == current_unit_) continue;
        auto it = estimates_.find(a);
        out.push_back(Queued{a, it == estimates_.end() ? 0.0 : bid_model_.seconds(it->second)});
    }
    return out;
}

double Bidder::calibration() const {
    std::lock_guard<std::mutex> lock(plan_mutex_);
    return bid_model_.calibration();
}

}  // namespace yafrid
