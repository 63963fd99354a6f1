// The provider's work cycle as an explicit state machine: registering, idle (asking for work),
// rendering (with heartbeats), uploading, reporting a failure, backing off, leaving. The server is
// behind GridPort and the renderer behind UnitRenderer, so the machine is tested against a fake
// server (tests/provider/); naps go through an injected function, so tests do not sleep.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/image.h"
#include "grid/wire.h"
#include "util/error.h"

namespace yafrid {

class Bidder;

// An HTTP answer as the machine needs it: the status and the server's error message.
struct PortReply {
    int status = 0;
    std::string message;
};

// The server as a provider sees it. Transport failures (no connection, a timeout) are Errors;
// answers of any status are PortReplies. Thread-safe: heartbeat() is called while the machine's
// thread renders.
class GridPort {
  public:
    virtual ~GridPort() = default;
    struct Registered {
        std::string id;
        int lease_seconds = 30;
    };
    // 201: registered (the port keeps the id and token for the calls that follow).
    virtual Result<std::pair<PortReply, std::optional<Registered>>> register_provider(
        const ProviderRegistration& registration) = 0;
    // 200 with work, 204 without (after up to wait_s seconds), 403/404 when the server does not
    // know this provider.
    virtual Result<std::pair<PortReply, std::optional<WorkAssignment>>> request_work(
        int wait_s) = 0;
    // A result. With `want_next`, a 2xx answer may carry the machine's next unit, already leased
    // to it (one request a unit instead of two); nullopt: none now (or a server from before
    // 0.3.1, which ignores the question), so the machine asks for work as usual.
    virtual Result<std::pair<PortReply, std::optional<WorkAssignment>>> upload(
        const WorkAssignment& w, const std::string& tile, const RenderReport& report,
        bool want_next) = 0;
    virtual Result<PortReply> report_failure(const WorkAssignment& w, const std::string& error) = 0;
    // Whether the lease on w is still ours (nullopt: the server did not say).
    virtual Result<std::optional<bool>> heartbeat(const WorkAssignment& w, double speed) = 0;
    virtual Result<PortReply> leave() = 0;
    // MAgArRO's contract net (providers that bid): 200 with a call for proposals, 204 without
    // (after up to wait_s seconds, or sooner once `abort` is set); a bid set answers one call
    // (409: its round has closed). Called from the bidder's thread.
    virtual Result<std::pair<PortReply, std::optional<CallForProposals>>> request_call(
        int wait_s, const std::atomic<bool>& abort) = 0;
    virtual Result<PortReply> send_bids(const BidSet& bids) = 0;
};

// What renders a unit on this machine: the tile (or the analysis cost image) and what it measured.
class UnitRenderer {
  public:
    virtual ~UnitRenderer() = default;
    struct Rendered {
        Image tile;
        RenderReport report;
        std::string bytes;  // uploaded instead of the tile when set (a photon map)
    };
    // Stops early with an error when `cancel` becomes true.
    virtual Result<Rendered> render(const WorkAssignment& w, const std::atomic<bool>& cancel) = 0;
};

enum class ProviderState {
    kRegistering,
    kIdle,       // asking for work
    kRendering,  // with heartbeats
    kUploading,
    kReportingFailure,
    kBackingOff,  // the server was away or answered 5xx: wait, then try the same step again
    kLeaving,
    kStopped,
};
const char* provider_state_name(ProviderState s);

struct MachineOptions {
    ProviderRegistration registration;
    int poll_seconds = 20;
    int max_units = 0;     // stop after this many units (0: no limit)
    int heartbeat_ms = 0;  // 0: a third of the lease, at least 500 ms
    double speed = 0;      // sent with heartbeats
    int first_backoff_ms = 250, max_backoff_ms = 5000;
    int upload_tries_after_stop = 24;  // a finished tile is kept for about two minutes after a stop
    int failure_report_tries = 20;
    // Whether the machine may take work now (its working hours, a pause); empty: always. While
    // not, it asks for nothing and checks again every gate_check_ms; a long poll for work that
    // fails while the gate is closed (a pause aborts it) is not the server's fault.
    std::function<bool()> may_work;
    int gate_check_ms = 1000;
};

class ProviderMachine {
  public:
    // Sleeps `ms`; when wake_on_stop, it returns early once stop is set (a finished tile's upload
    // keeps its back-off after a stop).
    using Nap = std::function<void(int ms, bool wake_on_stop)>;
    using Clock = std::function<int64_t()>;  // milliseconds
    ProviderMachine(GridPort& port, UnitRenderer& renderer, MachineOptions options,
                    const std::atomic<bool>& stop, Nap nap, Clock clock);

    // Runs one step and returns the state it leads to.
    ProviderState step();
    // Steps until kStopped, with the attached bidder (if any) in a thread of its own beside the
    // work cycle; returns the exit status (0; 1 if it never registered).
    int run();
    // The bidding region (provider/bidder.h): told when we register and when units start and
    // end, and run by run().
    void attach(Bidder* bidder) { bidder_ = bidder; }

    ProviderState state() const { return state_; }
    const std::string& id() const { return id_; }
    int units_done() const { return units_done_; }
    const std::vector<ProviderState>& history() const { return history_; }

    // Told when a unit starts (for the log), and of every change of state (on the machine's
    // thread, after the change: state(), id() and units_done() are current).
    std::function<void(const WorkAssignment&)> on_start;
    std::function<void(ProviderState)> on_state;

  private:
    ProviderState back_off(ProviderState retry);
    ProviderState registering();
    // Whether another unit would be taken now (not stopping, under --max-units, may work).
    bool takes_more() const;
    ProviderState idle();
    ProviderState rendering();
    ProviderState uploading();
    ProviderState reporting_failure();

    // ProviderMachine Private Members
    GridPort& port_;
    UnitRenderer& renderer_;
    MachineOptions o_;
    const std::atomic<bool>& stop_;
    Nap nap_;
    Clock clock_;
    ProviderState state_ = ProviderState::kRegistering;
    ProviderState retry_ = ProviderState::kRegistering;  // what kBackingOff goes back to
    std::vector<ProviderState> history_;
    std::string id_;
    int lease_seconds_ = 30;
    int backoff_ms_ = 0;
    bool working_hours_ = true;  // as last seen (its changes are logged)
    int attempts_ = 0;           // of the step being retried
    int units_done_ = 0, units_taken_ = 0;
    std::optional<WorkAssignment> work_;
    std::optional<UnitRenderer::Rendered> rendered_;
    std::string failure_;  // why the render failed
    bool registered_once_ = false;
    Bidder* bidder_ = nullptr;
};

}  // namespace yafrid
