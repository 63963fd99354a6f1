// Client side of the grid for the CLI.
#include "cli/grid_client.h"

#include <cctype>
#include <chrono>
#include <filesystem>
#include <thread>

#include "cli/credentials.h"
#include "optimize/task_plan.h"
#include "render/render.h"
#include "scene/dependencies.h"
#include "scene/scene.h"
#include "util/files.h"
#include "util/hash.h"
#include "util/parse.h"
#include "util/progress.h"

namespace yafrid::cli {

namespace fs = std::filesystem;

void add_server_flags(CLI::App* cmd, ServerFlags* f) {
    cmd->add_option("--server", f->url, "Server URL");
    cmd->add_option("--token-file", f->token_file,
                    "File holding your API token (default: $YAFRID_TOKEN_FILE, or the token "
                    "`yafrid login` saved for this server)");
    add_tls_flags(cmd, &f->tls);
}

void add_tls_flags(CLI::App* cmd, ClientTls* tls) {
    cmd->add_option("--ca-file", tls->ca_file,
                    "HTTPS: trust the certificate authorities in this PEM file (default: the "
                    "system's)");
    cmd->add_flag("--insecure", tls->insecure,
                  "Allow plain HTTP to a server that is not on this machine");
}

Result<std::unique_ptr<HttpClient>> connect(const ServerFlags& f, int timeout_seconds) {
    if (auto st = check_server_url(f.url, f.tls); !st.ok()) return st.error();
    auto token = find_token(f.url, f.token_file);
    if (!token.ok()) return token.error();
    if (token->empty())
        return make_error(ErrorCode::kUnauthenticated,
                          "no API token for {}: sign in with `yafrid login --server {}`, or give "
                          "--token-file",
                          f.url, f.url);
    if (auto st = check_server_url(f.url, f.tls); !st.ok()) return st.error();
    auto c = std::make_unique<HttpClient>(f.url, timeout_seconds, f.tls);
    c->set_bearer_token(*token);
    return c;
}

namespace {

// Only the names: the transformer alone would take the filters' numbers too.
template <typename T>
CLI::Option* pixel_filter_option(CLI::App* cmd, T* out, const std::string& help) {
    std::map<std::string, PixelFilter> names;
    for (PixelFilter f : {PixelFilter::kSplat, PixelFilter::kImportance})
        names[pixel_filter_name(f)] = f;
    return cmd->add_option("--pixel-filter", *out, help)
        ->transform(CLI::CheckedTransformer(names))
        ->transform(CLI::IsMember(names));  // a transform goes first: this one before the other
}

}  // namespace

CLI::Option* add_pixel_filter_option(CLI::App* cmd, PixelFilter* out, const std::string& help) {
    return pixel_filter_option(cmd, out, help);
}

CLI::Option* add_pixel_filter_option(CLI::App* cmd, std::optional<PixelFilter>* out,
                                     const std::string& help) {
    return pixel_filter_option(cmd, out, help);
}

void add_settings_flags(CLI::App* cmd, SettingsFlags* f) {
    ProjectSettings& s = f->settings;
    cmd->add_option("--width", s.width, "Image width in pixels")->check(CLI::Range(1, 16384));
    cmd->add_option("--height", s.height, "Image height in pixels")->check(CLI::Range(1, 16384));
    cmd->add_option("--spp", s.spp, "Samples per pixel")->check(CLI::Range(1, 1 << 20));
    cmd->add_option("--light-samples", s.light_samples, "Light samples per shading point")
        ->check(CLI::Range(0, 1024));
    cmd->add_option("--max-depth", s.max_depth, "Maximum bounces")->check(CLI::Range(0, 1024));
    cmd->add_option("--photons", s.photons, "Caustic photons shot per frame (0: none; e.g. 200000)")
        ->check(CLI::Range(0, 100'000'000));
    cmd->add_option("--photon-radius", s.photon_radius,
                    "Radius of the photon density estimate, scene units (0: automatic)")
        ->check(CLI::Range(0.0, 1e30));
    add_pixel_filter_option(
        cmd, &s.pixel_filter,
        "How samples become pixels: splat (each sample counts in the 3x3 pixels "
        "around it: less noise) or importance (each in its own pixel: independent noise)");
    cmd->add_option_function<std::string>(
           "--tile-edges", [&s](const std::string& v) { s.edge_sums = v == "sums"; },
           "How splatted tiles make the pixels they share: sums (each traces its own pixels and "
           "hands in the sums of its edges; default) or ring (each traces the ring of one pixel "
           "around it too). The same pixels either way")
        ->check(CLI::IsMember({"sums", "ring"}));
    cmd->add_option("--seed", s.seed, "Sampling seed");
    cmd->add_option("--frames", f->frames, "Frame or range of frames: N or A-B");
    cmd->add_option("--fps", s.fps, "Frames per second, for animation time");
    cmd->add_option("--workunit", f->workunit,
                    "Work unit: tile size in pixels, or 'frame' for whole frames");
    cmd->add_option("--overlap", s.overlap, "Overlap band between tiles, in pixels")
        ->check(CLI::Range(0, 1024));
    cmd->add_option("--priority", s.priority, "Priority (higher first)");
    cmd->add_option("--camera", s.camera,
                    "Camera name, or #N for the scene's Nth camera (default: the first)");
    cmd->add_option("--look-from", f->look_from,
                    "View from this point X,Y,Z (with --look-at) instead of the scene's camera");
    cmd->add_option("--look-at", f->look_at, "Point X,Y,Z the view looks at");
    cmd->add_option("--up", f->up, "Up direction X,Y,Z of the view (default 0,1,0)");
    cmd->add_option("--fov", f->fov, "Vertical field of view of the view, degrees (default 40)");
    cmd->add_flag("--strict", f->strict,
                  "Refuse a scene with a missing OBJ material library, texture or material "
                  "(else a warning)");
    cmd->add_option("--partition", f->partition,
                    "uniform (tiles of --workunit) or magarro (importance map, 3-level partition)");
    cmd->add_option("--optimization", f->optimization,
                    "MAgArRO level: none, very-small, small, normal, big, very-big");
    cmd->add_option("--deadline", f->deadline,
                    "MAgArRO: the best image that finishes this long after submission (90, 90s, "
                    "5m, 1h30m): the Analyst chooses the level and samples per pixel");
}

namespace {
// "X,Y,Z" as three finite numbers; errors name the flag.
Result<Vec3f> parse_point(const std::string& text, const char* flag) {
    Vec3f out;
    size_t start = 0;
    for (int i = 0; i < 3; ++i) {
        size_t comma = text.find(',', start);
        if ((i < 2) != (comma != std::string::npos)) {
            return make_error(ErrorCode::kInvalidArgument, "{} '{}': expected X,Y,Z", flag, text);
        }
        std::string part = text.substr(start, i < 2 ? comma - start : std::string::npos);
        auto v = parse_number(part, flag, -1e30, 1e30);
        if (!v)
            return make_error(ErrorCode::kInvalidArgument, "{} '{}': expected X,Y,Z", flag, text);
        out[i] = float(*v);
        start = comma + 1;
    }
    return out;
}

Status finish_view(SettingsFlags* f) {
    const bool any = !f->look_from.empty() || !f->look_at.empty() || !f->up.empty() || f->fov != 0;
    if (!any) return {};
    if (f->look_from.empty() || f->look_at.empty()) {
        return make_error(ErrorCode::kInvalidArgument,
                          "--look-from and --look-at go together (--up and --fov need them)");
    }
    if (!f->settings.camera.empty()) {
        return make_error(ErrorCode::kInvalidArgument,
                          "--camera and --look-from/--look-at: give one or the other");
    }
    CameraView view;
    auto from = parse_point(f->look_from, "--look-from");
    if (!from) return from.error();
    auto at = parse_point(f->look_at, "--look-at");
    if (!at) return at.error();
    view.from = *from;
    view.at = *at;
    if (!f->up.empty()) {
        auto up = parse_point(f->up, "--up");
        if (!up) return up.error();
        view.up = *up;
    }
    if (f->fov != 0) view.fov_degrees = f->fov;
    if (auto st = validate_view(view); !st.ok()) return st.error();
    f->settings.view = view;
    return {};
}
}  // namespace

Status finish_settings(SettingsFlags* f) {
    ProjectSettings& s = f->settings;
    if (!f->frames.empty()) {
        int a = 0, b = 0;
        char extra = 0;
        if (std::sscanf(f->frames.c_str(), "%d-%d%c", &a, &b, &extra) == 2) {
        } else if (std::sscanf(f->frames.c_str(), "%d%c", &a, &extra) == 1) {
            b = a;
        } else {
            return make_error(ErrorCode::kInvalidArgument, "--frames '{}': expected N or A-B",
                              f->frames);
        }
        if (a < 0 || b < a) {
            return make_error(ErrorCode::kInvalidArgument, "--frames '{}': need 0 <= A <= B",
                              f->frames);
        }
        s.frame_first = a;
        s.frame_last = b;
    }
    YAFRID_TRY(finish_view(f));
    if (!f->deadline.empty()) {
        auto d = parse_duration(f->deadline, "--deadline");
        if (!d.ok()) return d.error();
        if (!(*d > 0))
            return make_error(ErrorCode::kInvalidArgument, "--deadline: must be positive");
        s.deadline_seconds = *d;
        f->partition = "magarro";
    }
    if (f->workunit == "auto") f->partition = "magarro";
    if (f->partition != "uniform" && f->partition != "magarro") {
        return make_error(ErrorCode::kInvalidArgument, "--partition '{}': uniform or magarro",
                          f->partition);
    }
    auto level = parse_optimization_level(f->optimization);
    if (!level.ok()) return level.error().with_context("--optimization");
    if (*level != OptimizationLevel::kNone && f->partition != "magarro") {
        return make_error(ErrorCode::kInvalidArgument,
                          "--optimization {} needs --partition magarro (or --workunit auto)",
                          f->optimization);
    }
    if (!f->workunit.empty() && f->workunit != "auto") {
        if (f->workunit == "frame") {
            s.workunit = 0;
        } else {
            char extra = 0;
            int px = 0;
            if (std::sscanf(f->workunit.c_str(), "%d%c", &px, &extra) != 1 || px < 8) {
                return make_error(
                    ErrorCode::kInvalidArgument,
                    "--workunit '{}': expected a tile size of at least 8 pixels, or 'frame'",
                    f->workunit);
            }
            s.workunit = px;
        }
    }
    s.partition = f->partition;
    s.optimization = f->optimization;
    auto checked = project_settings_from_json(to_json(s));
    if (!checked.ok()) return checked.error();
    return {};
}

namespace {
// A query parameter's value: unreserved characters as they are, every other byte %XX.
std::string percent_encode(const std::string& s) {
    std::string out;
    for (unsigned char c : s) {
        if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~')
            out += char(c);
        else
            out += fmt::format("%{:02X}", c);
    }
    return out;
}

Result<json> json_response(const Result<ClientResponse>& r, int expected, const std::string& what) {
    if (!r.ok()) return r.error();
    if (r->status != expected) {
        return make_error(r->status == 404 ? ErrorCode::kNotFound : ErrorCode::kInvalidArgument,
                          "{}: HTTP {}: {}", what, r->status, error_message_of(*r));
    }
    return parse_json(r->body, what);
}
}  // namespace

Result<json> submit_project(HttpClient& client, const std::string& scene_path,
                            const SettingsFlags& flags, const std::string& name) {
    const ProjectSettings& settings = flags.settings;
    fs::path scene(scene_path);
    std::error_code ec;
    if (!fs::is_regular_file(scene, ec)) {
        return make_error(ErrorCode::kNotFound, "{}: no such scene file", scene_path);
    }
    if (flags.strict) {
        // The server reads the scene leniently; --strict refuses it here, before any upload.
        auto loaded = load_scene(scene, LoadOptions{true});
        if (!loaded.ok()) return loaded.error();
    }
    auto deps = scene_dependencies(scene);
    if (!deps.ok()) return deps.error();
    fs::path root = scene.parent_path().empty() ? fs::path(".") : scene.parent_path();
    std::vector<std::string> files = *deps;
    files.push_back(scene.filename().string());
    SceneManifest manifest;
    manifest.entry = scene.filename().string();
    std::map<std::string, std::string> data_by_hash;
    for (const std::string& f : files) {
        auto data = read_text_file(root / f);
        if (!data.ok()) return data.error();
        std::string h = sha256_hex(*data);
        manifest.files[f] = h;
        data_by_hash[h] = std::move(data.value());
    }
    json hashes = json::array();
    for (const auto& [h, d] : data_by_hash) hashes.push_back(h);
    auto missing =
        json_response(client.post_json("/api/v1/blobs/missing", json{{"hashes", hashes}}.dump()),
                      200, "checking uploads");
    if (!missing.ok()) return missing.error();
    for (const json& h : (*missing)["missing"]) {
        const std::string& hash = h.get_ref<const std::string&>();
        auto r = client.request("PUT", "/api/v1/blobs/" + hash, data_by_hash[hash],
                                "application/octet-stream");
        auto j = json_response(r, 201, "uploading " + hash);
        if (!j.ok()) return j.error();
    }
    json body = {{"name", name.empty() ? manifest.entry : name},
                 {"scene", to_json(manifest)},
                 {"settings", to_json(settings)}};
    // MAgArRO: the server's Analyst has a provider run the analysis unit, partitions the frame
    // from its result and auctions the tasks.
    if (!flags.group.empty()) body["group"] = flags.group;
    body["settings"]["partition"] = flags.partition;
    body["settings"]["optimization"] = flags.optimization;
    auto made = json_response(client.post_json("/api/v1/projects", body.dump()), 201,
                              "submitting " + scene_path);
    // What the server's importer skipped goes to stderr (the id alone to stdout).
    if (made.ok() && made->contains("warnings") && (*made)["warnings"].is_array())
        for (const json& w : (*made)["warnings"])
            if (w.is_string())
                fmt::print(stderr, "warning: {}\n", terminal_safe(w.get<std::string>()));
    return made;
}

Result<json> get_project(HttpClient& client, const std::string& id) {
    return json_response(client.get("/api/v1/projects/" + id), 200, "project " + id);
}

Result<json> get_all_pages(HttpClient& client, const std::string& path, const std::string& key,
                           const std::string& what) {
    json all = json::array();
    std::string after;
    const char sep = path.find('?') == std::string::npos ? '?' : '&';
    for (;;) {
        std::string at = after.empty() ? path : fmt::format("{}{}after={}", path, sep, after);
        auto page = json_response(client.get(at), 200, what);
        if (!page.ok()) return page.error();
        if (!page->contains(key) || !(*page)[key].is_array())
            return make_error(ErrorCode::kIo, "{}: the answer has no '{}' list", what, key);
        for (json& u : (*page)[key]) all.push_back(std::move(u));
        if (!page->contains("next_after")) break;
        const json& next = (*page)["next_after"];
        after = next.is_string() ? percent_encode(next.get<std::string>()) : next.dump();
    }
    return json{{key, std::move(all)}};
}

Result<json> get_units(HttpClient& client, const std::string& id) {
    return get_all_pages(client, fmt::format("/api/v1/projects/{}/units", id), "units",
                         "units of project " + id);
}

Status fetch_result(HttpClient& client, const std::string& id, const std::string& out, int frame) {
    std::string ext = fs::path(out).extension().string();
    std::string format = ext == ".exr" ? "exr" : (ext == ".png" ? "png" : "");
    if (format.empty()) {
        return make_error(ErrorCode::kInvalidArgument, "{}: output must end in .png or .exr", out);
    }
    std::string path = fmt::format("/api/v1/projects/{}/result?format={}", id, format);
    if (frame >= 0) path += fmt::format("&frame={}", frame);
    auto r = client.download(path, out);
    if (!r.ok()) return r.error();
    if (r->status != 200) {
        std::error_code ec;
        fs::remove(out, ec);
        return make_error(ErrorCode::kInvalidArgument, "fetching {}: HTTP {}", id, r->status);
    }
    return {};
}

Status fetch_analysis(HttpClient& client, const std::string& id, const std::string& out) {
    if (fs::path(out).extension() != ".png")
        return make_error(ErrorCode::kInvalidArgument, "{}: the analysis picture is a .png", out);
    auto r = client.download("/api/v1/projects/" + id + "/analysis", out);
    if (!r.ok()) return r.error();
    if (r->status != 200) {
        // The body (the server's JSON error) went to the file: say what it says.
        auto body = read_text_file(out);
        std::error_code ec;
        fs::remove(out, ec);
        ClientResponse answer;
        answer.body = body.ok() ? *body : "";
        return make_error(r->status == 404 ? ErrorCode::kNotFound : ErrorCode::kInvalidArgument,
                          "analysis of {}: HTTP {}: {}", id, r->status, error_message_of(answer));
    }
    return {};
}

std::string progress_line(const json& p) {
    int total = p.value("units_total", 0), done = p.value("units_done", 0);
    std::string state = p.value("state", "?");
    if (p.value("phase", "") == "analysis") state = "analysing";  // MAgArRO's analysis unit
    constexpr int kWidth = 30;
    int filled = total > 0 ? done * kWidth / total : 0;
    std::string bar(size_t(filled), '#');
    bar.resize(kWidth, '-');
    double wall = p.value("wall_seconds", 0.0);
    std::string eta = "?";
    if (done > 0 && done < total) eta = format_duration(wall / done * (total - done));
    if (done == total) eta = "0s";
    return fmt::format("{} [{}] {}/{} work units  elapsed {}  eta {}", state, bar, done, total,
                       format_duration(wall), eta);
}

std::string prediction_line(const json& p) {
    json settings = p.value("settings", json::object());
    if (!settings.is_object()) return "";
    double cpu = settings.value("predicted_cpu_seconds", 0.0);
    double wall = settings.value("predicted_wall_seconds", 0.0);
    int providers = settings.value("predicted_providers", 0);
    if (!(cpu > 0)) return "";
    bool done = p.value("state", "") == "done";
    double measured_cpu = p.value("cpu_seconds", 0.0);
    double measured_wall = p.value("render_wall_seconds", 0.0);
    std::string line = fmt::format("predicted {:.1f} CPU s", cpu);
    if (done && measured_cpu > 0)
        line += fmt::format(", measured {:.1f} CPU s (error {:+.1f} %)", measured_cpu,
                            (cpu / measured_cpu - 1) * 100);
    if (wall > 0) {
        line += fmt::format("; finish {:.1f} s after the plan on {} provider(s)", wall, providers);
        if (done && measured_wall > 0)
            line += fmt::format(", measured {:.1f} s (error {:+.1f} %)", measured_wall,
                                (wall / measured_wall - 1) * 100);
    }
    // What the analysis unit cost beside the render it planned (MAgArRO's goal: 3 % at most).
    const double analysis_cpu = p.value("analysis_cpu_seconds", 0.0);
    if (done && analysis_cpu > 0 && measured_cpu > 0)
        line += fmt::format("; analysis {:.2f} CPU s ({:.1f} % of the render)", analysis_cpu,
                            100 * analysis_cpu / measured_cpu);
    // The deadline mode: what the Analyst chose, and whether it is (or was) on time.
    const double deadline = settings.value("deadline_seconds", 0.0);
    if (deadline > 0 && settings.value("requested_spp", 0) > 0) {
        const double finish = settings.value("plan_seconds", 0.0) + wall;
        line += fmt::format(
            "\ndeadline {:.1f} s after submission: level {} at {} spp (asked: {}, {} spp); "
            "predicted finish {:.1f} s, {}",
            deadline, terminal_safe(settings.value("optimization", std::string("?"))),
            settings.value("spp", 0),
            terminal_safe(settings.value("requested_optimization", std::string("?"))),
            settings.value("requested_spp", 0), finish,
            finish <= deadline ? "on time" : fmt::format("{:.1f} s late", finish - deadline));
        if (const int replans = settings.value("replans", 0); replans > 0) {
            const double again = settings.value("replan_finish_seconds", 0.0);
            line += fmt::format(
                "; re-planned {} time(s) as providers came and went: predicted "
                "finish {:.1f} s, {}",
                replans, again,
                again <= deadline ? "on time" : fmt::format("{:.1f} s late", again - deadline));
        }
        const int64_t created = p.value("created_ms", int64_t(0)),
                      finished = p.value("finished_ms", int64_t(0));
        if (done && finished > created) {
            const double took = double(finished - created) / 1000.0;
            line += fmt::format(
                "; finished {:.1f} s after submission, {}", took,
                took <= deadline ? "on time" : fmt::format("{:.2f} s late", took - deadline));
        }
    }
    return line;
}

Result<json> wait_for_quote(HttpClient& client, const std::string& id,
                            const std::atomic<bool>& stop) {
    bool said_waiting = false;
    for (;;) {
        auto p = get_project(client, id);
        if (!p.ok()) return p.error();
        const std::string state = p->value("state", "");
        if (state == "quoted") return p;
        if (state == "failed" || state == "cancelled" || state == "done")
            return make_error(ErrorCode::kInvalidArgument, "project {} {} before its quote: {}", id,
                              state, terminal_safe(p->value("error", std::string())));
        if (!said_waiting) {
            fmt::print(stderr, "waiting for a provider to run the analysis unit of {}\n", id);
            said_waiting = true;
        }
        if (stop) return make_error(ErrorCode::kInvalidArgument, "stopped before the quote");
        std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
}

std::string quote_table(const json& p) {
    json settings = p.value("settings", json::object());
    json quotes = settings.is_object() ? settings.value("quotes", json::array()) : json::array();
    int providers = settings.is_object() ? settings.value("predicted_providers", 0) : 0;
    std::string out =
        fmt::format("{:<11} {:>12} {:>12} {:>7}\n", "LEVEL", "CPU s", "FINISH s", "TASKS");
    for (const json& q : quotes) {
        if (!q.is_object()) continue;
        double wall = q.value("predicted_wall_seconds", 0.0);
        out += fmt::format(
            "{:<11} {:>12.1f} {:>12} {:>7}\n", terminal_safe(q.value("level", std::string("?"))),
            q.value("predicted_cpu_seconds", 0.0),
            wall > 0 ? fmt::format("{:.1f}", wall) : std::string("-"), q.value("tasks", 0));
    }
    out += fmt::format(
        "finish: seconds from the plan to the last task on the {} provider(s) online; tasks: per "
        "frame\n",
        providers);
    return out;
}

}  // namespace yafrid::cli
