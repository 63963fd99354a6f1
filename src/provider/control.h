// What the provider's own page (`yafrid provider --ui`, the paper's visual mode) shows and
// changes while the provider runs: its state, the unit it renders with the pixels that have
// finished so far, the units before it, and the settings a user may change at any time (pause,
// working hours, threads). Thread-safe: the machine's thread, the renderer's threads and the
// page's requests all call it.
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <string>

#include "core/image.h"
#include "grid/wire.h"
#include "provider/machine.h"
#include "provider/work_hours.h"
#include "util/error.h"

namespace yafrid {

class ProviderControl {
  public:
    using Clock = std::function<int64_t()>;  // milliseconds, for elapsed times
    ProviderControl(WorkHours hours, int threads, int max_threads, Clock clock = {});

    // The settings. A pause lets the unit in hand finish (and upload) and takes no more; the
    // flag is what aborts the long poll for work (HttpGridPort's `pause`).
    void set_paused(bool paused) { paused_ = paused; }
    bool paused() const { return paused_; }
    const std::atomic<bool>& pause_flag() const { return paused_; }
    WorkHours hours() const;
    void set_hours(WorkHours hours);
    int threads() const { return threads_; }
    int max_threads() const { return max_threads_; }
    // 1..max_threads; the next unit renders with them (pixels do not depend on the count).
    Status set_threads(int threads);
    // Not paused, and inside the working hours at minute `minute_of_day` (local time).
    bool may_work(int minute_of_day) const;

    // Whether units keep a picture (only a provider with its page shown needs one).
    void set_previews(bool on) {
        std::lock_guard<std::mutex> lock(mutex_);
        previews_ = on;
    }
    // What the provider tells it.
    void set_identity(std::string name, std::string server);
    void set_speed(double mpaths_per_second);
    void state_changed(ProviderState state, const std::string& provider_id, int units_done);
    void unit_started(const WorkAssignment& w, int spp, int light_samples, int max_depth,
                      int threads);
    // The machine's figures on the server (its record and its last day by hour), fetched now and
    // then with the provider account's token; `error` says why the last fetch failed.
    struct ServerFigures {
        int units_done = 0, units_failed = 0;
        int64_t agreed = 0, disagreed = 0;  // validation: results that matched another's, not
        bool blocked = false;
        int units_today = 0;             // since local midnight
        std::vector<int> units_by_hour;  // the last 24 hours, oldest first
        std::string error;
    };
    void set_server_figures(ServerFigures figures);
    // The tasks the agent has won and not started (Bidder::queue).
    struct Queued {
        int64_t unit_id = 0;
        double seconds = 0;
    };
    void set_queue(std::vector<Queued> queue);
    // A tile of the unit in hand has finished (TileCallback: `image` is the unit's region), and
    // how many of its tiles have (ProgressCallback).
    void tile_done(const Region& tile, const Image& image);
    void tiles_progress(int done, int total);
    // The unit in hand has rendered (error empty) or failed; cpu_seconds is its CPU time.
    void unit_ended(const std::string& error, double cpu_seconds);

    // The page's view: {name, server, provider_id, state, paused, hours, in_hours, threads,
    // max_threads, speed, units_done, units_failed, cpu_seconds, unit (null when idle),
    // preview (the last unit's picture: {unit_id, version, width, height} or null), recent,
    // queue [{unit_id, seconds}], on_server (ServerFigures, or null before the first fetch)}.
    nlohmann::json status(int minute_of_day) const;
    // The unit's picture as it renders: finished pixels as rendered, the others a dark checker
    // pattern (linear; as an sRGB PNG, encoded once per change), at most kPreviewSize pixels
    // across (larger regions are shown as block means). Not found before the first unit.
    static constexpr int kPreviewSize = 512;
    Result<Image> preview() const;
    Result<std::string> preview_png() const;
    int png_encodes() const {  // how often preview_png encoded (tests)
        std::lock_guard<std::mutex> lock(mutex_);
        return png_encodes_;
    }

  private:
    struct UnitView {
        int64_t unit_id = 0;
        std::string project_id, kind;
        int frame = 0, width = 0, height = 0;  // the frame's size
        Region region;
        int spp = 0, light_samples = 0, max_depth = 0, threads = 0;
        int tiles_done = 0, tiles_total = 0;
        int64_t started_ms = 0;
        double seconds = 0;   // wall time, once ended
        std::string outcome;  // "rendering", "rendered", "failed"
        std::string error;
    };
    static nlohmann::json unit_json(const UnitView& u, int64_t now_ms);

    std::atomic<bool> paused_{false};
    std::atomic<int> threads_;
    const int max_threads_;
    Clock clock_;
    mutable std::mutex mutex_;  // guards what follows
    WorkHours hours_;
    std::string name_, server_, provider_id_;
    ProviderState state_ = ProviderState::kRegistering;
    double speed_ = 0, cpu_seconds_ = 0;
    int units_done_ = 0, units_failed_ = 0;
    std::optional<UnitView> unit_;  // the unit in hand
    std::deque<UnitView> recent_;   // newest first, at most kRecent
    std::optional<ServerFigures> on_server_;
    std::vector<Queued> queue_;
    static constexpr size_t kRecent = 20;
    // The last unit's picture: its region inside the frame, in blocks of block_ x block_ pixels.
    struct Block {
        double sum[3] = {0, 0, 0};  // of the finished pixels
        int filled = 0;
    };
    bool previews_ = true;
    Region preview_region_;
    int block_ = 1, blocks_w_ = 0, blocks_h_ = 0;
    std::vector<Block> sums_;
    int64_t preview_unit_ = 0;
    uint64_t preview_version_ = 0;
    mutable uint64_t png_version_ = 0;  // of png_, the last preview encoded
    mutable std::string png_;
    mutable int png_encodes_ = 0;
};

// The machine `machine_id`'s figures from the server's answers to GET /api/v1/providers and
// GET /api/v1/providers/{id}/history?hours=24 (units by hour), with `midnight_ms` the start of
// the local day and `now_ms` the time now (both epoch milliseconds). Errors name the field.
Result<ProviderControl::ServerFigures> server_figures_from_json(const nlohmann::json& providers,
                                                                const nlohmann::json& history,
                                                                const std::string& machine_id,
                                                                int64_t midnight_ms,
                                                                int64_t now_ms);

}  // namespace yafrid
