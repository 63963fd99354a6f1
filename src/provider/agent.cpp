// The provider agent's loop.
#include "provider/agent.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <map>
#include <set>
#include <thread>

#include "core/photon_data.h"
#include "grid/http_client.h"
#include "grid/wire.h"
#include "optimize/fuzzy_tuner.h"
#include "optimize/task_plan.h"
#include "provider/benchmark.h"
#include "provider/bidder.h"
#include "provider/control.h"
#include "provider/http_port.h"
#include "provider/machine.h"
#include "provider/speed_cache.h"
#include "provider/ui_server.h"
#include "render/photon_map.h"
#include "render/render.h"
#include "scene/scene.h"
#include "util/files.h"
#include "util/hash.h"

namespace yafrid {

namespace fs = std::filesystem;

namespace {

double process_cpu_seconds() {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + double(ts.tv_nsec) * 1e-9;
}

// This engine's build: the version and the start of the binary's SHA-256. Tiles are bit-identical
// across machines for one build; another build may differ, so results are compared only within
// one (docs/validation.md).
std::string build_id() {
    static const std::string id = [] {
        std::string h = sha256_file_hex("/proc/self/exe");
        return fmt::format("yafrid {} {}", YAFRID_VERSION_STRING,
                           h.empty() ? "unknown" : h.substr(0, 16));
    }();
    return id;
}

// Sleeps up to `ms`, waking early if stop is set.
int hardware_threads() { return int(std::max(1u, std::thread::hardware_concurrency())); }

void nap(const std::atomic<bool>& stop, int ms) {
    for (int t = 0; t < ms && !stop; t += 50)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
}

class Agent : public UnitRenderer {
  public:
    Agent(const ProviderOptions& o, const std::atomic<bool>& stop)
        : o_(o),
          stop_(stop),
          control_(o.hours, o.threads > 0 ? o.threads : hardware_threads(), hardware_threads()),
          port_(o.server, o.poll_seconds, stop, o.token, o.tls, &control_.pause_flag()) {
        if (o_.name.empty()) {
            char host[256] = {0};
            gethostname(host, sizeof host - 1);
            o_.name = fmt::format("{}-{}", host, getpid());
        }
        if (o_.cache_dir.empty())
            o_.cache_dir = fs::temp_directory_path() / "yafrid-provider-cache";
    }

    int run() {
        if (!o_.rules.empty()) {
            auto tuner = FuzzyTuner::load(o_.rules);
            if (!tuner.ok()) {
                spdlog::error("--rules: {}", tuner.error().message);
                return 2;
            }
            tuner_ = std::move(tuner.value());
            if (!o_.quiet) spdlog::info("tuning tasks with the rules in {}", o_.rules);
        }
        if (o_.benchmark) speed_ = known_speed();
        control_.set_identity(o_.name, o_.server);
        control_.set_previews(o_.ui.has_value());
        control_.set_speed(speed_);
        std::unique_ptr<ProviderUi> ui;
        if (o_.ui) {
            auto address = parse_ui_address(*o_.ui);
            if (!address.ok()) {
                spdlog::error("{}", address.error().message);
                return 2;
            }
            fs::path web = o_.web_dir;
            if (web.empty()) {
                auto shipped = WebAssets::default_path();
                if (!shipped.ok()) {
                    spdlog::error("--ui: {}", shipped.error().message);
                    return 2;
                }
                web = *shipped;
            }
            auto started = ProviderUi::start(control_, *address, web);
            if (!started.ok()) {
                spdlog::error("{}", started.error().message);
                return 2;
            }
            ui = std::move(started.value());
            spdlog::info("provider page at {}", ui->url());
        }
        // The threads we really render with (0 means all), which the Analyst divides our speed
        // by to turn CPU time into work.
        int threads =
            o_.threads > 0 ? o_.threads : int(std::max(1u, std::thread::hardware_concurrency()));
        MachineOptions mo;
        mo.registration = ProviderRegistration{o_.name, threads, speed_, o_.bid, build_id()};
        mo.poll_seconds = o_.poll_seconds;
        mo.max_units = o_.max_units;
        mo.speed = speed_;
        // The working hours (of this machine's local time) and the page's pause close one gate.
        mo.may_work = [this] { return control_.may_work(local_minute_of_day(wall_clock_ms())); };
        if (!o_.hours.all_day()) spdlog::info("working hours: {} local time", o_.hours.to_string());
        auto now_ms = [] {
            return std::chrono::duration_cast<std::chrono::milliseconds>(
                       std::chrono::steady_clock::now().time_since_epoch())
                .count();
        };
        ProviderMachine machine(
            port_, *this, mo, stop_,
            [this](int ms, bool wake_on_stop) {
                if (wake_on_stop) {
                    nap(stop_, ms);
                } else {
                    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
                }
            },
            now_ms);
        machine.on_state = [this, &machine](ProviderState state) {
            control_.state_changed(state, machine.id(), machine.units_done());
        };
        machine.on_start = [this](const WorkAssignment& w) {
            if (!o_.quiet)
                spdlog::info("{} unit {} of {}: frame {}, region {}", work_kind_name(w.kind),
                             w.unit_id, w.project_id, w.frame, w.region.to_string());
        };
        BidderOptions bo;
        bo.poll_seconds = o_.poll_seconds;
        bo.speed = speed_;
        bo.may_work = mo.may_work;
        std::unique_ptr<Bidder> bidder;
        if (o_.bid) {
            bidder = std::make_unique<Bidder>(
                port_, bo, stop_,
                [this, &bidder](int ms) {
                    for (int t = 0; t < ms && !bidder->finishing(); t += 50)
                        std::this_thread::sleep_for(std::chrono::milliseconds(50));
                },
                now_ms, [this](const OfferedTask& t) { return expected_work(t); });
            machine.attach(bidder.get());
        }
        // The page's figures from the server and the agent's queue, while the page is served.
        std::atomic<bool> done{false};
        std::thread figures;
        if (ui) {
            figures = std::thread([this, &done, &bidder] {
                bool fetched = false;  // every second until the first figures, then every 5
                for (int tick = 0; !done && !stop_; ++tick) {
                    if (bidder) {
                        std::vector<ProviderControl::Queued> queue;
                        for (const Bidder::Queued& q : bidder->queue())
                            queue.push_back({q.unit_id, q.seconds});
                        control_.set_queue(std::move(queue));
                    }
                    if (!fetched || tick % 5 == 0) fetched = refresh_server_figures(&done);
                    for (int t = 0; t < 10 && !done && !stop_; ++t)
                        std::this_thread::sleep_for(std::chrono::milliseconds(100));
                }
            });
        }
        int status = machine.run();
        done = true;
        if (figures.joinable()) figures.join();
        if (ui) ui->stop();
        if (!o_.quiet && !machine.id().empty())
            spdlog::info("provider {} stopped after {} work unit(s)", machine.id(),
                         machine.units_done());
        return status;
    }

    // UnitRenderer: fetches the scene into the cache and renders the unit with all our threads.
    Result<Rendered> render(const WorkAssignment& w, const std::atomic<bool>& cancel) override {
        auto entry = fetch_scene(w);
        if (!entry.ok()) return entry.error();
        auto renderer = renderer_for(w, *entry);
        if (!renderer.ok()) return renderer.error();
        RenderSettings s;
        s.width = w.settings.width;
        s.height = w.settings.height;
        s.spp = w.settings.spp;
        s.light_samples = w.settings.light_samples;
        s.max_depth = w.settings.max_depth;
        s.photons = w.settings.photons;
        s.photon_radius = float(w.settings.photon_radius);
        s.pixel_filter = w.settings.pixel_filter;
        // A photon unit's settings are the project's; a render unit takes the frame's map.
        s.photon_depth = w.settings.max_depth;
        s.seed = w.settings.seed;
        s.frame = w.frame;
        s.threads = control_.threads();  // the page may change it; pixels do not depend on it
        if (w.kind == WorkKind::kPhotons) return make_photon_map(w, s, **renderer);
        if (!w.photon_map.empty()) {
            // The frame's map, made once by its photon unit, whatever depth MAgArRO gives
            // this task.
            auto depth = adopt_photon_map(w, **renderer);
            if (!depth.ok()) return depth.error();
            s.photon_depth = *depth;
        }
        if (auto ours = own_params(w.tuning)) {
            s.light_samples = ours->light_samples;
            s.max_depth = ours->max_depth;
        }
        control_.unit_started(w, s.spp, s.light_samples, s.max_depth, s.threads);
        double cpu0 = process_cpu_seconds();
        auto rendered = render_unit(w, s, **renderer, cancel);
        control_.unit_ended(rendered.ok() ? "" : rendered.error().message,
                            process_cpu_seconds() - cpu0);
        if (rendered.ok()) rendered->report.photon_map = w.photon_map;
        return rendered;
    }

  private:
    // A photon unit: the frame's caustic photon map, as bytes to upload. The renderer keeps it,
    // so this machine's tiles of the frame do not download it again.
    Result<Rendered> make_photon_map(const WorkAssignment& w, const RenderSettings& s,
                                     const Renderer& renderer) {
        control_.unit_started(w, 0, 0, s.photon_depth, s.threads);
        double cpu0 = process_cpu_seconds();
        auto start = std::chrono::steady_clock::now();
        auto map = renderer.photon_map(s);
        Rendered out;
        if (map.ok()) {
            out.bytes = (*map)->serialize();
            if (o_.lie == "photons") lie_photons(&out.bytes);
            out.report.render_seconds =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            out.report.cpu_seconds = process_cpu_seconds() - cpu0;
            out.report.used = UsedParams{s.spp, s.light_samples, s.photon_depth, s.threads};
            if (!o_.quiet)
                spdlog::info("photon map of frame {}: {} photons shot, {} kept, radius {:.4g}",
                             w.frame, (*map)->shot(), (*map)->size(), (*map)->radius());
            adopted_photon_map_ = sha256_hex(out.bytes);
        }
        control_.unit_ended(map.ok() ? "" : map.error().message, process_cpu_seconds() - cpu0);
        if (!map.ok()) return map.error();
        return out;
    }

    // A render unit of a frame with photons: its map in the renderer (downloaded, checked and
    // adopted unless the renderer has it already). Returns the map's depth.
    Result<int> adopt_photon_map(const WorkAssignment& w, const Renderer& renderer) {
        if (adopted_photon_map_ != w.photon_map) {
            fs::path dir = o_.cache_dir / "photons";
            std::error_code ec;
            fs::create_directories(dir, ec);
            fs::path file = dir / w.photon_map;
            YAFRID_TRY(
                download(w.photon_map, file, fmt::format("the photon map of frame {}", w.frame)));
            auto bytes = read_text_file(file);
            fs::remove(file, ec);  // kept in memory, by the renderer
            if (!bytes.ok()) return bytes.error();
            auto map = PhotonMap::deserialize(*bytes);
            if (!map.ok())
                return map.error().with_context(fmt::format("photon map {}", w.photon_map));
            YAFRID_TRY(
                renderer.use_photon_map(std::make_shared<const PhotonMap>(std::move(map.value()))));
            adopted_photon_map_ = w.photon_map;
        }
        auto map = renderer.photon_map_in_use();
        if (!map) return make_error(ErrorCode::kInternal, "the adopted photon map is gone");
        return map->settings().max_depth;
    }

    // --lie photons: a well-formed map of the same photons with twice their flux.
    static void lie_photons(std::string* bytes) {
        auto data = decode_photon_map(*bytes);
        if (!data.ok()) return;
        for (Photon& p : data->photons) p.flux *= 2.0f;
        *bytes = encode_photon_map(data->settings, data->radius, data->photons);
    }

    // The machine's record and last day on the server, for its page (every 5 s).
    bool refresh_server_figures(const std::atomic<bool>* done) {
        std::string id = port_.identity().first;
        if (id.empty()) return false;  // not registered yet
        auto providers = port_.account_get("/api/v1/providers", done);
        auto history = port_.account_get("/api/v1/providers/" + id + "/history?hours=24", done);
        auto failed = [this](const std::string& why) {
            ProviderControl::ServerFigures f;
            f.error = why;
            control_.set_server_figures(std::move(f));
            return false;
        };
        if (!providers.ok()) return failed(providers.error().message);
        if (!history.ok()) return failed(history.error().message);
        if (providers->status != 200 || history->status != 200)
            return failed(fmt::format(
                "HTTP {}", providers->status != 200 ? providers->status : history->status));
        auto p = parse_json(providers->body, "providers");
        auto h = parse_json(history->body, "history");
        if (!p.ok()) return failed(p.error().message);
        if (!h.ok()) return failed(h.error().message);
        int64_t now = wall_clock_ms();
        std::time_t t = std::time_t(now / 1000);
        std::tm local{};
        localtime_r(&t, &local);
        local.tm_hour = local.tm_min = local.tm_sec = 0;
        local.tm_isdst = -1;  // midnight may be on the other side of a change of the clocks
        int64_t midnight = int64_t(std::mktime(&local)) * 1000;
        auto figures = server_figures_from_json(*p, *h, id, midnight, now);
        if (!figures.ok()) return failed(figures.error().message);
        control_.set_server_figures(std::move(figures.value()));
        return true;
    }

    Result<Rendered> render_unit(const WorkAssignment& w, const RenderSettings& s,
                                 const Renderer& renderer, const std::atomic<bool>& cancel) {
        double cpu0 = process_cpu_seconds();
        RenderStats stats;
        Rendered out;
        // Only a provider whose page is shown follows its tiles.
        ProgressCallback progress;
        TileCallback preview;
        if (o_.ui) {
            progress = [this](int done, int total) { control_.tiles_progress(done, total); };
            preview = [this](const Region& tile, const Image& image) {
                control_.tile_done(tile, image);
            };
        }
        if (w.kind == WorkKind::kAnalysis) {
            // The analysis unit's result is the cost image, not the colours.
            auto img = renderer.render(s, w.region, &stats, progress, &cancel, &out.tile, preview);
            if (!img.ok()) return img.error();
        } else {
            // A tile with edge sums traces its own pixels only and hands in, after them, the sums
            // for its edges (wire.h: hands_in_edge_sums).
            EdgeSums edges;
            auto img = renderer.render(s, w.region, &stats, progress, &cancel, nullptr, preview,
                                       w.edge_sums ? &edges : nullptr);
            if (!img.ok()) return img.error();
            out.tile = std::move(img.value());
            if (!o_.lie.empty()) lie(w, &out.tile, &edges);
            if (w.edge_sums) out.bytes = encode_tile_result(out.tile, &edges);
        }
        out.report.render_seconds = stats.seconds;
        out.report.cpu_seconds = process_cpu_seconds() - cpu0;
        out.report.used = UsedParams{s.spp, s.light_samples, s.max_depth, s.threads};
        return out;
    }

    // A liar's result (validation tests): what a broken or malicious provider could send.
    void lie(const WorkAssignment& w, Image* tile, EdgeSums* edges) {
        if (o_.lie == "black") {
            for (Rgb& c : tile->pixels()) c = Rgb(0.0f);
            for (FixedPixel& p : edges->values()) p.v[0] = p.v[1] = p.v[2] = 0;
        } else if (o_.lie == "ulp") {
            float& v = tile->pixels()[0].x;
            v = std::nextafter(v, 1e30f);
        } else if (o_.lie == "swap") {
            // Another unit's tile of this size, once it has one (its first such tile is true).
            std::string key = fmt::format("{}x{}", tile->width(), tile->height());
            auto it = swap_tiles_.find(key);
            if (it == swap_tiles_.end() || it->second.first == w.unit_id) {
                swap_tiles_[key] = {w.unit_id, *tile};
            } else {
                *tile = it->second.second;
            }
        }
    }

    // The work (benchmark Mpaths) this agent expects an offered task to be, at its parameters.
    double expected_work(const OfferedTask& task) const {
        double work = task.work;
        const std::optional<TaskTuning>& tuning = task.params.tuning;
        if (tuner_ && tuning) {
            // Our own rules may choose other parameters than the Analyst's: the estimate moves
            // by the same cost model, from the planned parameters to ours.
            TaskParams user{tuning->user_light_samples, tuning->user_max_depth};
            TaskParams planned{task.params.light_samples.value_or(user.light_samples),
                               task.params.max_depth.value_or(user.max_depth)};
            TaskParams ours = own_params(tuning).value_or(planned);
            double to_planned = cost_factor(tuning->rays_per_path, user, planned);
            if (to_planned > 0) work *= cost_factor(tuning->rays_per_path, user, ours) / to_planned;
        }
        return work;
    }

    // The parameters our rule base gives a task (nullopt without our own rules or tuning data).
    std::optional<TaskParams> own_params(const std::optional<TaskTuning>& tuning) const {
        // Our rules may only change a task whose blend band can hide the seam with neighbours.
        if (!tuner_ || !tuning || tuning->band <= 0) return std::nullopt;
        auto level = parse_optimization_level(tuning->level);
        if (!level.ok()) return std::nullopt;
        TaskParams user{tuning->user_light_samples, tuning->user_max_depth};
        return tuner_->tune(tuning->complexity, tuning->size, *level, user);
    }

    // Million paths per second on this machine (provider/benchmark.h).
    double benchmark() { return benchmark_speed(o_.threads); }

    // The speed measured on this machine within the last day by this build with these threads,
    // else a new measurement (kept for the next start).
    double known_speed() {
        constexpr int64_t kDay = 24 * 3'600'000;
        char host[256] = {0};
        gethostname(host, sizeof host - 1);
        int threads = o_.threads > 0 ? o_.threads : hardware_threads();
        std::string key = fmt::format("{} threads {} host {}", build_id(), threads, host);
        SpeedCache cache(o_.speed_file.empty() ? SpeedCache::default_path() : o_.speed_file);
        int64_t now = wall_clock_ms();
        if (!o_.fresh_benchmark) {
            if (auto kept = cache.get(key, now, kDay)) {
                if (!o_.quiet)
                    spdlog::info(
                        "speed {:.2f} Mpaths/s, measured within the last day ({}; "
                        "--benchmark measures it again)",
                        *kept, cache.file().string());
                return *kept;
            }
        }
        double speed = benchmark();
        if (speed > 0) {
            Status kept = cache.put(key, speed, now);
            if (!kept.ok()) spdlog::warn("the speed is not kept: {}", kept.error().message);
        }
        return speed;
    }

    // Downloads the scene's files into the cache (by manifest hash); returns the entry path.
    Result<fs::path> fetch_scene(const WorkAssignment& w) {
        fs::path dir = o_.cache_dir / w.manifest_hash;
        std::error_code ec;
        // Files checked once in this process are not hashed again for every work unit.
        if (verified_.count(w.manifest_hash) && fs::is_directory(dir, ec)) {
            return dir / w.manifest.entry;
        }
        std::map<std::string, fs::path> have;  // hash -> a file of this scene that holds it
        for (const auto& [path, hash] : w.manifest.files) {
            fs::path target = dir / path;
            if (fs::exists(target, ec) && sha256_file_hex(target.string()) == hash) {
                have.emplace(hash, target);
                continue;
            }
            fs::create_directories(target.parent_path(), ec);
            // A blob listed under several names is downloaded once and linked under the others.
            if (auto it = have.find(hash); it != have.end()) {
                fs::remove(target, ec);
                fs::create_hard_link(it->second, target, ec);
                if (!ec) continue;
            }
            have.emplace(hash, target);
            YAFRID_TRY(download(hash, target, fmt::format("scene file '{}'", path)));
        }
        fs::last_write_time(dir, fs::file_time_type::clock::now(), ec);  // for LRU eviction
        evict_cache(w.manifest_hash);
        verified_.insert(w.manifest_hash);
        return dir / w.manifest.entry;
    }

    // Downloads blob `hash` into `file` and checks its hash, trying again with back-off (six tries
    // in all, fewer when asked to stop); `what` names it in the error.
    Status download(const std::string& hash, const fs::path& file, const std::string& what) {
        std::error_code ec;
        for (int attempt = 0;; ++attempt) {
            auto r = port_.download_blob(hash, file.string());
            if (r.ok() && r->status == 200 && sha256_file_hex(file.string()) == hash) return {};
            fs::remove(file, ec);
            if (stop_ || attempt >= 5) {
                std::string why = r.ok() ? fmt::format("HTTP {}", r->status) : r.error().message;
                return make_error(ErrorCode::kIo, "cannot download {} ({}): {}", what, hash, why);
            }
            nap(stop_, 500 << attempt);
        }
    }

    // Keeps the cache under its size bound by removing the least recently used scenes.
    void evict_cache(const std::string& keep) {
        std::error_code ec;
        struct Entry {
            fs::path path;
            fs::file_time_type time;
            uint64_t bytes;
        };
        std::vector<Entry> entries;
        uint64_t total = 0;
        for (const auto& d : fs::directory_iterator(o_.cache_dir, ec)) {
            if (!d.is_directory()) continue;
            uint64_t bytes = 0;
            for (const auto& f : fs::recursive_directory_iterator(d.path(), ec))
                if (f.is_regular_file()) bytes += f.file_size();
            entries.push_back({d.path(), fs::last_write_time(d.path(), ec), bytes});
            total += bytes;
        }
        std::sort(entries.begin(), entries.end(),
                  [](const Entry& a, const Entry& b) { return a.time < b.time; });
        for (const Entry& e : entries) {
            if (total <= o_.cache_bytes) break;
            if (e.path.filename() == keep) continue;
            fs::remove_all(e.path, ec);
            verified_.erase(e.path.filename().string());
            total -= e.bytes;
        }
    }

    Result<Renderer*> renderer_for(const WorkAssignment& w, const fs::path& entry) {
        std::string key = fmt::format("{}/{}/{}/{}/{}", w.manifest_hash, w.frame, w.settings.fps,
                                      w.settings.camera,
                                      w.settings.view ? to_json(w.settings)["view"].dump() : "");
        if (renderer_ && renderer_key_ == key) return renderer_.get();
        renderer_.reset();
        adopted_photon_map_.clear();  // it was the old renderer's
        auto scene = load_scene(entry);
        if (!scene.ok()) return scene.error();
        SceneOptions so;
        so.time = float(w.frame) / w.settings.fps;
        so.camera = w.settings.camera;
        so.view = w.settings.view;
        so.threads = o_.threads;
        auto r = Renderer::create(*scene, so);
        if (!r.ok()) return r.error();
        renderer_ = std::move(r.value());
        renderer_key_ = key;
        return renderer_.get();
    }

    ProviderOptions o_;
    const std::atomic<bool>& stop_;
    ProviderControl control_;  // before port_, which aborts its long poll on a pause
    HttpGridPort port_;
    double speed_ = 0;
    std::unique_ptr<Renderer> renderer_;
    std::string renderer_key_;
    std::string adopted_photon_map_;     // the SHA-256 of the photon map renderer_ holds
    std::set<std::string> verified_;     // manifests whose files were checked against their hashes
    std::unique_ptr<FuzzyTuner> tuner_;  // our own rules (--rules), or null
    std::map<std::string, std::pair<int64_t, Image>> swap_tiles_;  // --lie swap
};

}  // namespace

int run_provider(const ProviderOptions& options, const std::atomic<bool>& stop) {
    Agent agent(options, stop);
    return agent.run();
}

}  // namespace yafrid
