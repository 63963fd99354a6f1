// The provider's page model: settings as atomics, the rest under one mutex.
#include "provider/control.h"

#include <algorithm>
#include <chrono>

namespace yafrid {

ProviderControl::ProviderControl(WorkHours hours, int threads, int max_threads, Clock clock)
    : threads_(std::clamp(threads, 1, std::max(1, max_threads))),
      max_threads_(std::max(1, max_threads)),
      clock_(std::move(clock)),
      hours_(hours) {
    if (!clock_) {
        clock_ = [] {
            return std::chrono::duration_cast<std::chrono::milliseconds>(
                       std::chrono::steady_clock::now().time_since_epoch())
                .count();
        };
    }
}

WorkHours ProviderControl::hours() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return hours_;
}

void ProviderControl::set_hours(WorkHours hours) {
    std::lock_guard<std::mutex> lock(mutex_);
    hours_ = hours;
}

Status ProviderControl::set_threads(int threads) {
    if (threads < 1 || threads > max_threads_)
        return make_error(ErrorCode::kInvalidArgument,
                          "threads must be between 1 and {} (this machine's hardware threads)",
                          max_threads_);
    threads_ = threads;
    return {};
}

bool ProviderControl::may_work(int minute_of_day) const {
    if (paused_) return false;
    std::lock_guard<std::mutex> lock(mutex_);
    return hours_.allows(minute_of_day);
}

void ProviderControl::set_identity(std::string name, std::string server) {
    std::lock_guard<std::mutex> lock(mutex_);
    name_ = std::move(name);
    server_ = std::move(server);
}

void ProviderControl::set_speed(double mpaths_per_second) {
    std::lock_guard<std::mutex> lock(mutex_);
    speed_ = mpaths_per_second;
}

void ProviderControl::state_changed(ProviderState state, const std::string& provider_id,
                                    int units_done) {
    std::lock_guard<std::mutex> lock(mutex_);
    state_ = state;
    provider_id_ = provider_id;
    units_done_ = units_done;
}

void ProviderControl::set_server_figures(ServerFigures figures) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!figures.error.empty() && on_server_) {  // keep the last figures, say why they are old
        on_server_->error = figures.error;
        return;
    }
    on_server_ = std::move(figures);
}

void ProviderControl::set_queue(std::vector<Queued> queue) {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_ = std::move(queue);
}

void ProviderControl::unit_started(const WorkAssignment& w, int spp, int light_samples,
                                   int max_depth, int threads) {
    std::lock_guard<std::mutex> lock(mutex_);
    UnitView u;
    u.unit_id = w.unit_id;
    u.project_id = w.project_id;
    u.kind = work_kind_name(w.kind);
    u.frame = w.frame;
    u.width = w.settings.width;
    u.height = w.settings.height;
    u.region = w.region.empty() ? Region{0, 0, w.settings.width, w.settings.height} : w.region;
    u.spp = spp;
    u.light_samples = light_samples;
    u.max_depth = max_depth;
    u.threads = threads;
    u.started_ms = clock_();
    u.outcome = "rendering";
    // The picture of the region's part inside the frame (a bad region is the renderer's to
    // refuse), kept at most kPreviewSize across: each block's sum of finished pixels.
    if (!previews_) {
        unit_ = std::move(u);
        return;
    }
    preview_unit_ = u.unit_id;
    ++preview_version_;
    Region in{std::max(0, u.region.x0), std::max(0, u.region.y0), std::min(u.width, u.region.x1),
              std::min(u.height, u.region.y1)};
    preview_region_ = in.empty() ? Region{} : in;
    int pw = preview_region_.width(), ph = preview_region_.height();
    block_ = std::max(1, (std::max(pw, ph) + kPreviewSize - 1) / kPreviewSize);
    blocks_w_ = pw > 0 ? (pw + block_ - 1) / block_ : 0;
    blocks_h_ = ph > 0 ? (ph + block_ - 1) / block_ : 0;
    sums_.assign(size_t(blocks_w_) * size_t(blocks_h_), Block{});
    unit_ = std::move(u);
}

void ProviderControl::tile_done(const Region& tile, const Image& image) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!unit_ || sums_.empty()) return;
    const Region& r = unit_->region;  // the image's rectangle
    if (image.width() != r.width() || image.height() != r.height()) return;
    const Region& in = preview_region_;
    for (int y = std::max(tile.y0, in.y0); y < std::min(tile.y1, in.y1); ++y) {
        for (int x = std::max(tile.x0, in.x0); x < std::min(tile.x1, in.x1); ++x) {
            const Rgb& c = image.at(x - r.x0, y - r.y0);
            Block& b = sums_[size_t((y - in.y0) / block_) * size_t(blocks_w_) +
                             size_t((x - in.x0) / block_)];
            b.sum[0] += c.x;
            b.sum[1] += c.y;
            b.sum[2] += c.z;
            ++b.filled;
        }
    }
    ++preview_version_;
}

void ProviderControl::tiles_progress(int done, int total) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!unit_) return;
    unit_->tiles_done = done;
    unit_->tiles_total = total;
}

void ProviderControl::unit_ended(const std::string& error, double cpu_seconds) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!unit_) return;
    cpu_seconds_ += std::max(0.0, cpu_seconds);
    unit_->seconds = double(clock_() - unit_->started_ms) / 1000.0;
    unit_->outcome = error.empty() ? "rendered" : "failed";
    unit_->error = error;
    if (!error.empty()) ++units_failed_;
    recent_.push_front(*unit_);
    if (recent_.size() > kRecent) recent_.pop_back();
    unit_.reset();
}

nlohmann::json ProviderControl::unit_json(const UnitView& u, int64_t now_ms) {
    nlohmann::json j = {
        {"unit_id", u.unit_id},
        {"project_id", u.project_id},
        {"kind", u.kind},
        {"frame", u.frame},
        {"width", u.width},
        {"height", u.height},
        {"region", {u.region.x0, u.region.y0, u.region.x1, u.region.y1}},
        {"spp", u.spp},
        {"light_samples", u.light_samples},
        {"max_depth", u.max_depth},
        {"threads", u.threads},
        {"tiles_done", u.tiles_done},
        {"tiles_total", u.tiles_total},
        {"seconds", u.outcome == "rendering" ? double(now_ms - u.started_ms) / 1000.0 : u.seconds},
        {"outcome", u.outcome},
    };
    if (!u.error.empty()) j["error"] = u.error;
    return j;
}

nlohmann::json ProviderControl::status(int minute_of_day) const {
    int64_t now = clock_();
    std::lock_guard<std::mutex> lock(mutex_);
    nlohmann::json recent = nlohmann::json::array();
    for (const UnitView& u : recent_) recent.push_back(unit_json(u, now));
    nlohmann::json j = {
        {"name", name_},
        {"server", server_},
        {"provider_id", provider_id_},
        {"state", provider_state_name(state_)},
        {"paused", paused_.load()},
        {"hours", hours_.all_day() ? "" : hours_.to_string()},
        {"in_hours", hours_.allows(minute_of_day)},
        {"threads", threads_.load()},
        {"max_threads", max_threads_},
        {"speed", speed_},
        {"units_done", units_done_},
        {"units_failed", units_failed_},
        {"cpu_seconds", cpu_seconds_},
        {"unit", unit_ ? unit_json(*unit_, now) : nlohmann::json(nullptr)},
        {"recent", recent},
    };
    nlohmann::json queue = nlohmann::json::array();
    for (const Queued& q : queue_)
        queue.push_back({{"unit_id", q.unit_id}, {"seconds", q.seconds}});
    j["queue"] = queue;
    if (on_server_) {
        const ServerFigures& f = *on_server_;
        j["on_server"] = {{"units_done", f.units_done},
                          {"units_failed", f.units_failed},
                          {"agreed", f.agreed},
                          {"disagreed", f.disagreed},
                          {"blocked", f.blocked},
                          {"units_today", f.units_today},
                          {"units_by_hour", f.units_by_hour},
                          {"error", f.error}};
    } else {
        j["on_server"] = nullptr;
    }
    if (preview_unit_ != 0) {
        j["preview"] = {{"unit_id", preview_unit_},
                        {"version", preview_version_},
                        {"width", blocks_w_},
                        {"height", blocks_h_}};
    } else {
        j["preview"] = nullptr;
    }
    return j;
}

Result<Image> ProviderControl::preview() const {
    std::lock_guard<std::mutex> lock(mutex_);
    if (preview_unit_ == 0 || sums_.empty())
        return make_error(ErrorCode::kNotFound, "no unit has been rendered yet");
    // Each block: the mean of its pixels, those not yet rendered a dark checker (by the block's
    // first pixel, 8-px squares at full size).
    const Region& in = preview_region_;
    Image picture(blocks_w_, blocks_h_);
    for (int by = 0; by < blocks_h_; ++by) {
        for (int bx = 0; bx < blocks_w_; ++bx) {
            int x0 = bx * block_, y0 = by * block_;
            int n = (std::min(in.width(), x0 + block_) - x0) *
                    (std::min(in.height(), y0 + block_) - y0);
            const Block& b = sums_[size_t(by) * size_t(blocks_w_) + size_t(bx)];
            float checker = ((x0 / 8) + (y0 / 8)) % 2 == 0 ? 0.01f : 0.025f;
            double rest = double(n - b.filled) * checker;
            picture.at(bx, by) = Rgb(float((b.sum[0] + rest) / n), float((b.sum[1] + rest) / n),
                                     float((b.sum[2] + rest) / n));
        }
    }
    return picture;
}

Result<std::string> ProviderControl::preview_png() const {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (png_version_ == preview_version_ && !png_.empty()) return png_;
    }
    uint64_t version = 0;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        version = preview_version_;
    }
    auto picture = preview();
    if (!picture.ok()) return picture.error();
    auto png = encode_png(*picture);
    if (!png.ok()) return png.error();
    std::lock_guard<std::mutex> lock(mutex_);
    ++png_encodes_;
    if (version >= png_version_) {  // encoded once per change, whoever asks
        png_version_ = version;
        png_ = *png;
    }
    return png;
}

Result<ProviderControl::ServerFigures> server_figures_from_json(const nlohmann::json& providers,
                                                                const nlohmann::json& history,
                                                                const std::string& machine_id,
                                                                int64_t midnight_ms,
                                                                int64_t now_ms) {
    ProviderControl::ServerFigures f;
    try {
        const nlohmann::json* me = nullptr;
        for (const nlohmann::json& p : providers.at("providers"))
            if (p.at("id").get<std::string>() == machine_id) me = &p;
        if (!me)
            return make_error(ErrorCode::kNotFound, "the server does not list machine {}",
                              machine_id);
        f.units_done = me->at("units_done").get<int>();
        f.units_failed = me->at("units_failed").get<int>();
        f.agreed = me->at("trust").at("agreed").get<int64_t>();
        f.disagreed = me->at("trust").at("disagreed").get<int64_t>();
        f.blocked = me->at("blocked").get<bool>();
        constexpr int64_t kHour = 3'600'000;
        f.units_by_hour.assign(24, 0);
        int64_t this_hour = now_ms - now_ms % kHour;
        for (const nlohmann::json& b : history.at("buckets")) {
            int64_t t = b.at("t_ms").get<int64_t>();
            int units = b.at("units_done").get<int>();
            int64_t age = (this_hour - t) / kHour;  // 0: this hour
            if (age >= 0 && age < 24) f.units_by_hour[size_t(23 - age)] += units;
            if (t >= midnight_ms - midnight_ms % kHour && t <= now_ms) f.units_today += units;
        }
    } catch (const nlohmann::json::exception& e) {
        return make_error(ErrorCode::kParse, "the server's figures of machine {}: {}", machine_id,
                          e.what());
    }
    return f;
}

}  // namespace yafrid
