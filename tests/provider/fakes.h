// A scripted fake of the server (GridPort) and of the renderer for the provider's state machine
// tests: each test queues the answers; the fakes record what the provider sent.
#pragma once

#include <deque>
#include <mutex>
#include <thread>

#include "provider/machine.h"

namespace yafrid {

using Registered = GridPort::Registered;

// A server whose answers each test scripts; it records what the provider sent.
class FakeServer : public GridPort {
  public:
    std::deque<Result<PortReply>> work_answers;  // 200 hands out the next unit in `units`
    std::deque<WorkAssignment> units;
    std::deque<Result<PortReply>> upload_answers;  // empty: 200
    std::deque<Result<PortReply>> failure_answers;
    std::optional<bool> lease_valid = true;  // what heartbeats answer
    int registrations = 0, heartbeats = 0, leaves = 0;
    std::vector<std::pair<int64_t, std::string>> uploads;   // unit, tile bytes
    std::vector<std::pair<int64_t, std::string>> failures;  // unit, error

    Result<std::pair<PortReply, std::optional<Registered>>> register_provider(
        const ProviderRegistration&) override {
        ++registrations;
        return std::make_pair(PortReply{201, ""},
                              std::optional<Registered>(Registered{"prov-1", 30}));
    }
    std::function<void()> before_work;  // runs at each request for work, before it answers
    Result<std::pair<PortReply, std::optional<WorkAssignment>>> request_work(int) override {
        if (before_work) before_work();
        if (work_answers.empty()) return std::make_pair(PortReply{204, ""}, no_work());
        auto a = work_answers.front();
        work_answers.pop_front();
        if (!a.ok()) return a.error();
        if (a->status != 200 || units.empty()) return std::make_pair(*a, no_work());
        WorkAssignment w = units.front();
        units.pop_front();
        return std::make_pair(*a, std::optional<WorkAssignment>(w));
    }
    // With next_with_uploads, a 2xx upload that asks for the next unit gets the next of `units`
    // (as a server of 0.3.1 does); without, uploads answer as an older server (no next).
    bool next_with_uploads = false;
    std::function<void()> before_upload;  // runs at each upload, before it answers
    std::vector<bool> uploads_wanting_next;
    Result<std::pair<PortReply, std::optional<WorkAssignment>>> upload(const WorkAssignment& w,
                                                                       const std::string& tile,
                                                                       const RenderReport&,
                                                                       bool want_next) override {
        if (before_upload) before_upload();
        uploads.emplace_back(w.unit_id, tile);
        uploads_wanting_next.push_back(want_next);
        auto a = next(upload_answers);
        if (!a.ok()) return a.error();
        if (!want_next || !next_with_uploads || a->status / 100 != 2 || units.empty())
            return std::make_pair(*a, no_work());
        WorkAssignment n = units.front();
        units.pop_front();
        return std::make_pair(*a, std::optional<WorkAssignment>(n));
    }
    Result<PortReply> report_failure(const WorkAssignment& w, const std::string& error) override {
        failures.emplace_back(w.unit_id, error);
        return next(failure_answers);
    }
    Result<std::optional<bool>> heartbeat(const WorkAssignment&, double) override {
        std::lock_guard<std::mutex> lock(mu);
        ++heartbeats;
        return lease_valid;
    }
    Result<PortReply> leave() override {
        ++leaves;
        return PortReply{200, ""};
    }
    // The bidder's side: scripted calls (a 200 answer hands out the next call in `calls`; none
    // left: 204) and the bid sets it received.
    std::deque<Result<PortReply>> call_answers;
    std::deque<CallForProposals> calls;
    std::deque<Result<PortReply>> bid_answers;  // empty: 200
    std::vector<BidSet> bids;
    int call_requests = 0;
    Result<std::pair<PortReply, std::optional<CallForProposals>>> request_call(
        int, const std::atomic<bool>&) override {
        std::lock_guard<std::mutex> lock(mu);
        ++call_requests;
        if (call_answers.empty())
            return std::make_pair(PortReply{204, ""}, std::optional<CallForProposals>());
        auto a = call_answers.front();
        call_answers.pop_front();
        if (!a.ok()) return a.error();
        if (a->status != 200 || calls.empty())
            return std::make_pair(*a, std::optional<CallForProposals>());
        CallForProposals c = calls.front();
        calls.pop_front();
        return std::make_pair(*a, std::optional<CallForProposals>(c));
    }
    Result<PortReply> send_bids(const BidSet& b) override {
        std::lock_guard<std::mutex> lock(mu);
        bids.push_back(b);
        return next(bid_answers);
    }
    std::mutex mu;

  private:
    static std::optional<WorkAssignment> no_work() { return std::nullopt; }
    static Result<PortReply> next(std::deque<Result<PortReply>>& q) {
        if (q.empty()) return PortReply{200, ""};
        auto a = q.front();
        q.pop_front();
        return a;
    }
};

// Renders a 2x2 tile of the unit's id at once; or fails; or waits for its cancel flag.
class FakeRenderer : public UnitRenderer {
  public:
    enum Mode { kRender, kFail, kUntilCancelled } mode = kRender;
    std::function<bool()> until;  // kRender: renders until this holds (or it is cancelled)
    int renders = 0;
    Result<Rendered> render(const WorkAssignment& w, const std::atomic<bool>& cancel) override {
        ++renders;
        if (mode == kFail) return make_error(ErrorCode::kParse, "scene.gltf: line 3: broken");
        if (mode == kRender && until) {
            for (int i = 0; i < 100000 && !cancel && !until(); ++i)
                std::this_thread::sleep_for(std::chrono::microseconds(100));
            if (cancel) return make_error(ErrorCode::kInternal, "cancelled");
        }
        if (mode == kUntilCancelled) {
            // The machine's heartbeat thread sets the flag when the server says the lease is
            // gone; a bound keeps a broken machine from hanging the test.
            for (int i = 0; i < 100000 && !cancel; ++i)
                std::this_thread::sleep_for(std::chrono::microseconds(100));
            if (cancel) return make_error(ErrorCode::kInternal, "cancelled");
        }
        Rendered r;
        r.tile = Image(2, 2);
        for (Rgb& c : r.tile.pixels()) c = Rgb(float(w.unit_id));
        r.report.render_seconds = 1.5;
        return r;
    }
};

inline WorkAssignment unit(int64_t id) {
    WorkAssignment w;
    w.unit_id = id;
    w.lease = fmt::format("lease-{}", id);
    w.region = Region{0, 0, 2, 2};
    return w;
}

}  // namespace yafrid
