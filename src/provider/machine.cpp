// The provider's state machine (see machine.h).
#include "provider/machine.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "provider/bidder.h"

namespace yafrid {

const char* provider_state_name(ProviderState s) {
    switch (s) {
        case ProviderState::kRegistering:
            return "registering";
        case ProviderState::kIdle:
            return "idle";
        case ProviderState::kRendering:
            return "rendering";
        case ProviderState::kUploading:
            return "uploading";
        case ProviderState::kReportingFailure:
            return "reporting failure";
        case ProviderState::kBackingOff:
            return "backing off";
        case ProviderState::kLeaving:
            return "leaving";
        case ProviderState::kStopped:
            return "stopped";
    }
    return "unknown";
}

ProviderMachine::ProviderMachine(GridPort& port, UnitRenderer& renderer, MachineOptions options,
                                 const std::atomic<bool>& stop, Nap nap, Clock clock)
    : port_(port),
      renderer_(renderer),
      o_(std::move(options)),
      stop_(stop),
      nap_(std::move(nap)),
      clock_(std::move(clock)),
      backoff_ms_(o_.first_backoff_ms) {}

int ProviderMachine::run() {
    std::thread bidding;
    if (bidder_) bidding = std::thread([this] { bidder_->run(); });
    while (state_ != ProviderState::kStopped) step();
    if (bidder_) {
        bidder_->finish();
        bidding.join();
    }
    return registered_once_ ? 0 : (stop_ ? 0 : 1);
}

ProviderState ProviderMachine::step() {
    ProviderState next = ProviderState::kStopped;
    switch (state_) {
        case ProviderState::kRegistering:
            next = registering();
            break;
        case ProviderState::kIdle:
            next = idle();
            break;
        case ProviderState::kRendering:
            next = rendering();
            break;
        case ProviderState::kUploading:
            next = uploading();
            break;
        case ProviderState::kReportingFailure:
            next = reporting_failure();
            break;
        case ProviderState::kBackingOff:
            nap_(backoff_ms_, retry_ != ProviderState::kUploading);
            backoff_ms_ = std::min(backoff_ms_ * 2, o_.max_backoff_ms);
            next = retry_;
            break;
        case ProviderState::kLeaving: {
            auto bye = port_.leave();  // once: the server hands our leases back anyway
            if (!bye.ok()) spdlog::info("leaving: {}", bye.error().message);  // leases expire
            next = ProviderState::kStopped;
            break;
        }
        case ProviderState::kStopped:
            return state_;
    }
    if (next != ProviderState::kBackingOff && next != state_ &&
        state_ != ProviderState::kBackingOff)
        attempts_ = 0;
    bool changed = next != state_;
    state_ = next;
    history_.push_back(next);
    if (changed && on_state) on_state(next);
    return next;
}

ProviderState ProviderMachine::back_off(ProviderState retry) {
    retry_ = retry;
    ++attempts_;
    return ProviderState::kBackingOff;
}

ProviderState ProviderMachine::registering() {
    if (stop_) return ProviderState::kStopped;
    auto r = port_.register_provider(o_.registration);
    if (r.ok() && r->second) {
        id_ = r->second->id;
        lease_seconds_ = r->second->lease_seconds;
        registered_once_ = true;
        if (bidder_) bidder_->registered();
        backoff_ms_ = o_.first_backoff_ms;
        return ProviderState::kIdle;
    }
    spdlog::warn(
        "cannot register: {}; retrying in {} ms",
        r.ok() ? fmt::format("HTTP {}: {}", r->first.status, r->first.message) : r.error().message,
        backoff_ms_);
    return back_off(ProviderState::kRegistering);
}

bool ProviderMachine::takes_more() const {
    return !stop_ && (o_.max_units <= 0 || units_taken_ < o_.max_units) &&
           (!o_.may_work || o_.may_work());
}

ProviderState ProviderMachine::idle() {
    if (stop_ || (o_.max_units > 0 && units_taken_ >= o_.max_units)) return ProviderState::kLeaving;
    bool may = !o_.may_work || o_.may_work();
    if (may != working_hours_) {
        spdlog::info(may ? "taking work" : "outside the working hours (or paused): no work");
        working_hours_ = may;
    }
    if (!may) {
        nap_(o_.gate_check_ms, true);
        return ProviderState::kIdle;
    }
    int64_t asked = clock_();
    auto r = port_.request_work(o_.poll_seconds);
    if (!r.ok()) {
        if (stop_) return ProviderState::kLeaving;  // the server went away because all stops
        // A pause (provider/control.h) gives up the long poll: the gate above waits.
        if (o_.may_work && !o_.may_work()) return ProviderState::kIdle;
        spdlog::warn("server unreachable ({}); retrying in {} ms", r.error().message, backoff_ms_);
        return back_off(ProviderState::kIdle);
    }
    backoff_ms_ = o_.first_backoff_ms;
    const PortReply& reply = r->first;
    if (reply.status == 200 && r->second) {
        work_ = std::move(r->second);
        ++units_taken_;
        return ProviderState::kRendering;
    }
    if (reply.status == 204) {
        // A server that does not hold long polls (--poll-seconds 0) answers at once.
        if (clock_() - asked < 100) nap_(500, true);
        return ProviderState::kIdle;
    }
    if (reply.status == 403 || reply.status == 404) {
        // The server forgot us (a new database): register again.
        spdlog::warn("the server does not know this provider: {}", reply.message);
        return ProviderState::kRegistering;
    }
    spdlog::warn("asking for work: HTTP {}: {}", reply.status, reply.message);
    nap_(1000, true);
    return ProviderState::kIdle;
}

ProviderState ProviderMachine::rendering() {
    const WorkAssignment& w = *work_;
    if (on_start) on_start(w);
    if (bidder_) bidder_->started(w);
    // Heartbeats keep the lease while we render; a lease the server says we lost stops the
    // render (the unit went to someone else, or its project was cancelled).
    std::atomic<bool> cancel{false}, lease_lost{false};
    std::mutex m;
    std::condition_variable cv;
    bool done = false;
    int period_ms =
        o_.heartbeat_ms > 0 ? o_.heartbeat_ms : std::max(500, lease_seconds_ * 1000 / 3);
    std::thread heartbeat([&] {
        std::unique_lock<std::mutex> lock(m);
        while (!cv.wait_for(lock, std::chrono::milliseconds(period_ms), [&] { return done; })) {
            lock.unlock();
            auto valid = port_.heartbeat(w, o_.speed);
            if (valid.ok() && *valid == std::optional<bool>(false)) {
                lease_lost = true;
                cancel = true;
            }
            lock.lock();
        }
    });
    auto rendered = renderer_.render(w, cancel);
    {
        std::lock_guard<std::mutex> lock(m);
        done = true;
    }
    cv.notify_all();
    heartbeat.join();
    if (bidder_)
        bidder_->rendered(w, rendered.ok(), rendered.ok() ? rendered->report.render_seconds : 0.0);
    if (lease_lost) {
        spdlog::warn("unit {}: the server says our lease is gone; dropped", w.unit_id);
        work_.reset();
        return ProviderState::kIdle;
    }
    if (!rendered.ok()) {
        spdlog::error("unit {} failed: {}", w.unit_id, rendered.error().message);
        failure_ = rendered.error().message;
        return ProviderState::kReportingFailure;
    }
    rendered_ = std::move(rendered.value());
    return ProviderState::kUploading;
}

// Uploads until accepted (or refused for good); a finished tile is never dropped because the
// server is briefly away, not even when asked to stop (for a while).
ProviderState ProviderMachine::uploading() {
    const WorkAssignment& w = *work_;
    std::string bytes = rendered_->bytes.empty() ? encode_tile(rendered_->tile) : rendered_->bytes;
    auto answer = port_.upload(w, bytes, rendered_->report, takes_more());
    auto r = answer.ok() ? Result<PortReply>(answer->first) : Result<PortReply>(answer.error());
    auto done = [&] {
        work_.reset();
        rendered_.reset();
        backoff_ms_ = o_.first_backoff_ms;
        return ProviderState::kIdle;
    };
    if (r.ok() && r->status / 100 == 2) {
        ++units_done_;
        spdlog::info("unit {} uploaded ({:.2f} s)", w.unit_id, rendered_->report.render_seconds);
        std::optional<WorkAssignment> next = std::move(answer->second);
        done();
        if (!next) return ProviderState::kIdle;
        // The answer leased us the next unit. Stopped meanwhile: leaving hands it back.
        work_ = std::move(next);
        ++units_taken_;
        return stop_ ? ProviderState::kLeaving : ProviderState::kRendering;
    }
    if (r.ok() && (r->status == 400 || r->status == 404 || r->status == 409)) {
        // Refused for good: a cancelled or deleted project, or a result the server will not take.
        spdlog::error("unit {} refused: HTTP {}: {}", w.unit_id, r->status, r->message);
        return done();
    }
    if (r.ok() && r->status == 403) {
        // Our registration is gone (the server's data was reset): nothing more to do with it.
        spdlog::error("unit {}: {}", w.unit_id, r->message);
        done();
        return ProviderState::kRegistering;
    }
    if (stop_ && attempts_ >= o_.upload_tries_after_stop) {
        spdlog::error("unit {}: giving up the upload after the stop", w.unit_id);
        done();
        return ProviderState::kLeaving;
    }
    spdlog::warn("upload of unit {} failed ({}); retrying in {} ms", w.unit_id,
                 r.ok() ? fmt::format("HTTP {}", r->status) : r.error().message, backoff_ms_);
    return back_off(ProviderState::kUploading);
}

ProviderState ProviderMachine::reporting_failure() {
    auto r = port_.report_failure(*work_, failure_);
    if (r.ok() || stop_ || attempts_ + 1 >= o_.failure_report_tries) {
        work_.reset();
        backoff_ms_ = o_.first_backoff_ms;
        return ProviderState::kIdle;  // the lease runs out if the report never arrived
    }
    return back_off(ProviderState::kReportingFailure);
}

}  // namespace yafrid
