// `yafrid render`: renders a scene (or a region of it) with the built-in engine.
#include <fmt/format.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <new>
#include <thread>

#include "cli/commands.h"
#include "cli/credentials.h"
#include "cli/grid_client.h"
#include "core/image.h"
#include "optimize/fuzzy_tuner.h"
#include "render/render.h"
#include "scene/importers.h"
#include "scene/scene.h"
#include "server/grid_server.h"
#include "util/files.h"
#include "util/parse.h"
#include "util/progress.h"

namespace yafrid::cli {

namespace {

int g_exit_code = 0;

struct RenderOptions {
    std::string scene;
    std::string png;
    std::string exr;
    RenderSettings settings;  // direct path; filled from `flags`
    SettingsFlags flags;
    int frame = -1;
    std::string region;
    bool direct = false;
    int providers = 2;
    int threads = 0;
    float exposure = 0;
    std::vector<float> env_color;
    std::string env_map;
    float env_intensity = 1;
    bool quiet = false;
    std::string rules;  // the local agents' own rule base
};

int fail(const Error& e) {
    fmt::print(stderr, "yafrid render: error: {}\n", e.message);
    return 1;
}

int run_render(const RenderOptions& o) {
    if (o.png.empty() && o.exr.empty()) {
        return fail(
            Error(ErrorCode::kInvalidArgument, "give an output: -o OUT.png and/or --exr OUT.exr"));
    }
    for (const std::string& out : {o.png, o.exr}) {
        if (out.empty()) continue;
        Status st = prepare_output(out);  // before the render, not after
        if (!st.ok()) return fail(st.error());
    }
    auto scene = load_scene(o.scene, LoadOptions{o.flags.strict});
    if (!scene.ok()) return fail(scene.error());
    for (const std::string& w : scene->warnings)  // a mesh name is the file's text
        fmt::print(stderr, "warning: {}\n", terminal_safe(w));
    if (!o.env_color.empty()) {
        if (o.env_color.size() != 3) {
            return fail(Error(ErrorCode::kInvalidArgument, "--env-color takes R,G,B"));
        }
        scene->environment.color = Rgb(o.env_color[0], o.env_color[1], o.env_color[2]);
        const Rgb& c = scene->environment.color;
        if (!is_finite(c) || c.x < 0 || c.y < 0 || c.z < 0)
            return fail(Error(ErrorCode::kInvalidArgument,
                              "--env-color: R,G,B must be finite and non-negative"));
    }
    if (!(o.env_intensity >= 0) || !std::isfinite(o.env_intensity))
        return fail(
            Error(ErrorCode::kInvalidArgument, "--env-intensity must be finite and non-negative"));
    if (!std::isfinite(o.exposure))
        return fail(Error(ErrorCode::kInvalidArgument, "--exposure must be finite"));
    if (!o.env_map.empty()) {
        auto tex = load_texture_file(o.env_map);
        if (!tex.ok()) return fail(tex.error().with_context("--env"));
        if (tex->texels_f.empty()) {  // 8-bit images are sRGB-encoded, not radiance
            return fail(Error(ErrorCode::kUnsupported,
                              fmt::format("--env: {} is an 8-bit image; give an HDR map (.hdr, "
                                          ".exr)",
                                          o.env_map)));
        }
        if (!tex->warning.empty()) fmt::print(stderr, "warning: {}\n", terminal_safe(tex->warning));
        scene->textures.push_back(std::move(tex.value()));
        scene->environment.texture = int(scene->textures.size()) - 1;
    }
    scene->environment.intensity = o.env_intensity;

    Region region;
    if (!o.region.empty()) {
        auto r = parse_region(o.region);
        if (!r.ok()) return fail(r.error().with_context("--region"));
        region = *r;
    }
    SceneOptions scene_options;
    scene_options.time = float(o.settings.frame) / o.flags.settings.fps;
    scene_options.camera = o.flags.settings.camera;
    scene_options.view = o.flags.settings.view;
    scene_options.threads = o.settings.threads;
    auto renderer = Renderer::create(*scene, scene_options);
    if (!renderer.ok()) return fail(renderer.error());

    ProgressBar bar("rendering", stderr, false);
    RenderStats stats;
    Result<Image> image = Error(ErrorCode::kInternal, "not rendered");
    try {
        image = (*renderer)->render(o.settings, region, &stats,
                                    [&](int done, int total) { bar.update(done, total); });
    } catch (const std::bad_alloc&) {  // an exception must not end the process unexplained
        bar.finish();
        return fail(Error(ErrorCode::kInvalidArgument,
                          fmt::format("not enough memory for a {}x{} image; render it in "
                                      "--region pieces",
                                      o.settings.width, o.settings.height)));
    }
    bar.finish();
    if (!image.ok()) return fail(image.error());
    if (!o.png.empty()) {
        Status st = write_png(o.png, *image, o.exposure);
        if (!st.ok()) return fail(st.error());
    }
    if (!o.exr.empty()) {
        Status st = write_exr(o.exr, *image);
        if (!st.ok()) return fail(st.error());
    }
    if (!o.quiet) {
        std::string outputs = o.png;
        if (!o.exr.empty()) outputs += (outputs.empty() ? "" : ", ") + o.exr;
        const Renderer& r = **renderer;
        const std::string instanced =
            r.instance_count() == 0 ? std::string()
                                    : fmt::format(" ({} stored, placed by {} instances)",
                                                  r.stored_triangle_count(), r.instance_count());
        const std::string photons =
            o.settings.photons == 0
                ? std::string()
                : fmt::format(", {} caustic photons kept of {} shot in {}", stats.photons_stored,
                              o.settings.photons, format_duration(stats.photon_seconds));
        fmt::print(
            "rendered {}x{} ({} triangles{}, {} lights{}) at {} spp in {}: {:.1f} Mrays/s, "
            "{:.2f} Mpaths/s, {} rays -> {}\n",
            image->width(), image->height(), r.triangle_count(), instanced, r.light_count(),
            photons, o.settings.spp, format_duration(stats.seconds), stats.mrays_per_second(),
            stats.mpaths_per_second(), stats.rays(), outputs);
    }
    return 0;
}

// The output path of a frame: OUT.png for one frame, OUT-0007.png for frame 7 of several.
std::string frame_path(const std::string& path, int frame, bool several) {
    if (path.empty() || !several) return path;
    std::filesystem::path p(path);
    return (p.parent_path() /
            fmt::format("{}-{:04}{}", p.stem().string(), frame, p.extension().string()))
        .string();
}

// `yafrid render` on a local grid: a server in this process (SQLite in a temporary folder,
// loopback, a free port), N provider processes, submit, progress, fetch, stop everything.
int run_local_grid(const RenderOptions& o) {
    namespace fs = std::filesystem;
    if (o.png.empty() && o.exr.empty()) {
        return fail(
            Error(ErrorCode::kInvalidArgument, "give an output: -o OUT.png and/or --exr OUT.exr"));
    }
    if (!o.region.empty()) {
        return fail(Error(ErrorCode::kInvalidArgument,
                          "--region renders one rectangle: use it with --direct"));
    }
    if (o.providers < 1)
        return fail(Error(ErrorCode::kInvalidArgument, "--providers must be at least 1"));
    {
        // Every frame's outputs can be written, before any frame is rendered.
        const ProjectSettings& s = o.flags.settings;
        bool several = s.frame_last > s.frame_first;
        for (int frame = s.frame_first; frame <= s.frame_last; ++frame)
            for (const std::string& out :
                 {frame_path(o.png, frame, several), frame_path(o.exr, frame, several)}) {
                if (out.empty()) continue;
                Status st = prepare_output(out);
                if (!st.ok()) return fail(st.error());
            }
    }
    if (!o.rules.empty()) {
        // Refused here, with fuzzylite's message, rather than by every provider.
        auto tuner = FuzzyTuner::load(o.rules);
        if (!tuner.ok()) return fail(tuner.error().with_context("--rules"));
    }
    char tmpl[] = "/tmp/yafrid-render-XXXXXX";
    if (!mkdtemp(tmpl)) return fail(Error(ErrorCode::kIo, "cannot create a temporary folder"));
    fs::path tmp(tmpl);
    struct Cleanup {
        fs::path dir;
        std::vector<pid_t> children;
        std::unique_ptr<GridServer> server;
        ~Cleanup() {
            // Providers first get the signal, then the server closes their long polls, so they
            // notice at once.
            for (pid_t pid : children) kill(pid, SIGTERM);
            if (server) server->stop();
            for (pid_t pid : children) waitpid(pid, nullptr, 0);
            std::error_code ec;
            fs::remove_all(dir, ec);
        }
    } cleanup{tmp, {}, nullptr};

    spdlog::set_level(spdlog::level::warn);  // the progress bar tells the story
    ServerOptions so;
    so.data_dir = tmp / "data";
    so.host = "127.0.0.1";
    so.port = 0;
    so.distributor.poll_seconds = 2;
    // Its providers are this machine's own processes: nothing to validate.
    so.distributor.validate_first = 0;
    so.distributor.validate_fraction = 0;
    auto server = GridServer::create(so);
    if (!server.ok()) return fail(server.error());
    cleanup.server = std::move(server.value());
    auto port = cleanup.server->start();
    if (!port.ok()) return fail(port.error());
    std::string url = fmt::format("http://127.0.0.1:{}", *port);
    // No accounts to set up: a throw-away administrator of this loopback server, whose token the
    // local providers and this client use (it dies with the temporary folder).
    auto admin = cleanup.server->accounts().create_user("local-render", Role::kAdministrator, "");
    if (!admin.ok()) return fail(admin.error());
    auto token = cleanup.server->accounts().issue_token(admin->id, "yafrid render");
    if (!token.ok()) return fail(token.error());
    std::string token_file = (tmp / "token").string();
    Status written = write_token_file(token_file, token->token);
    if (!written.ok()) return fail(written.error());

    int hw = int(std::thread::hardware_concurrency());
    int threads = o.threads > 0 ? o.threads : std::max(1, hw / o.providers);
    for (int i = 0; i < o.providers; ++i) {
        std::string name = fmt::format("local-{}", i + 1);
        std::string cache = (tmp / ("cache-" + std::to_string(i))).string();
        std::string t = std::to_string(threads);
        pid_t pid = fork();
        if (pid < 0) return fail(Error(ErrorCode::kIo, "fork failed"));
        if (pid == 0) {
            // Drop the server's sockets (the listening one above all): a child holding them
            // would keep connections to a stopped server hanging in its backlog.
            close_range(3, ~0U, 0);
            if (o.rules.empty()) {
                execl("/proc/self/exe", "yafrid", "provider", "--server", url.c_str(), "--name",
                      name.c_str(), "--threads", t.c_str(), "--cache", cache.c_str(), "--quiet",
                      "--token-file", token_file.c_str(), static_cast<char*>(nullptr));
            } else {
                execl("/proc/self/exe", "yafrid", "provider", "--server", url.c_str(), "--name",
                      name.c_str(), "--threads", t.c_str(), "--cache", cache.c_str(), "--quiet",
                      "--token-file", token_file.c_str(), "--rules", o.rules.c_str(),
                      static_cast<char*>(nullptr));
            }
            _exit(127);
        }
        cleanup.children.push_back(pid);
    }

    HttpClient client(url);
    client.set_bearer_token(token->token);
    auto project = submit_project(client, o.scene, o.flags, "");
    if (!project.ok()) return fail(project.error());
    std::string id = (*project)["id"];
    install_stop_signals();
    ProgressBar bar(
        fmt::format("rendering on {} provider{}", o.providers, o.providers > 1 ? "s" : ""), stderr,
        false);
    json p = *project;
    auto start = std::chrono::steady_clock::now();
    for (;;) {
        auto r = get_project(client, id);
        if (!r.ok()) return fail(r.error());
        p = *r;
        bar.update(p["units_done"].get<int>(), p["units_total"].get<int>());
        std::string state = p["state"];
        if (state == "done") break;
        if (state == "failed" || state == "cancelled") {
            bar.finish();
            return fail(Error(ErrorCode::kInternal,
                              fmt::format("project {} {}: {}", id, state,
                                          terminal_safe(p["error"].get<std::string>()))));
        }
        if (stop_flag()) {
            bar.finish();
            return fail(Error(ErrorCode::kInternal, "interrupted"));
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    bar.finish();
    double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const ProjectSettings& s = o.flags.settings;
    bool several = s.frame_last > s.frame_first;
    std::string outputs;
    for (int frame = s.frame_first; frame <= s.frame_last; ++frame) {
        for (const std::string& out :
             {frame_path(o.png, frame, several), frame_path(o.exr, frame, several)}) {
            if (out.empty()) continue;
            Status st = fetch_result(client, id, out, frame);
            if (!st.ok()) return fail(st.error());
            outputs += (outputs.empty() ? "" : ", ") + out;
        }
    }
    if (!o.quiet && !prediction_line(p).empty()) fmt::print("{}\n", prediction_line(p));
    if (!o.quiet) {
        fmt::print(
            "rendered {}x{} at {} spp on {} provider(s) x {} thread(s) in {}: {} work units, "
            "{:.1f} CPU s, speed-up {:.2f} -> {}\n",
            s.width, s.height, p["settings"].value("spp", s.spp), o.providers, threads,
            format_duration(seconds), p["units_total"].get<int>(), p["cpu_seconds"].get<double>(),
            p["speedup"].get<double>(), outputs);
    }
    return 0;
}

}  // namespace

int exit_code() { return g_exit_code; }
void set_exit_code(int code) { g_exit_code = code; }

void add_render_command(CLI::App& app) {
    auto o = std::make_shared<RenderOptions>();
    CLI::App* cmd = app.add_subcommand(
        "render", "Render a scene (glTF 2.0, OBJ, PLY) on a local grid, or directly with --direct");
    cmd->add_option("scene", o->scene, "Scene file (.gltf, .glb, .obj, .ply)")->required();
    cmd->add_option("-o,--output", o->png, "Output PNG (8-bit sRGB), or EXR if it ends in .exr");
    cmd->add_option("--exr", o->exr, "Output OpenEXR (linear float)");
    add_settings_flags(cmd, &o->flags);
    cmd->add_flag("--direct", o->direct, "Render in this process with the engine, no grid");
    cmd->add_option("--providers", o->providers, "Local providers to start (grid mode)")
        ->check(CLI::Range(1, 256));
    cmd->add_option("--threads", o->threads,
                    "Threads (direct: in all, 0 = all; grid: per provider, 0 = cores / providers)")
        ->check(CLI::Range(0, 4096));
    cmd->add_option("--region", o->region, "Render only X0,Y0,X1,Y1 (pixels, half-open; --direct)");
    cmd->add_option("--frame", o->frame, "Animation frame (same as --frames N)")
        ->check(CLI::Range(0, 1 << 24));
    cmd->add_option("--exposure", o->exposure, "PNG exposure in stops (--direct)");
    cmd->add_option("--env-color", o->env_color, "Constant environment radiance R,G,B (--direct)")
        ->delimiter(',');
    cmd->add_option("--env", o->env_map, "Equirectangular environment map .hdr/.exr (--direct)");
    cmd->add_option("--env-intensity", o->env_intensity, "Environment scale (--direct)");
    cmd->add_option("--rules", o->rules,
                    "MAgArRO: the local agents' own rule base (FuzzyLite Language)");
    cmd->add_flag("-q,--quiet", o->quiet, "No summary line");
    cmd->callback([o] {
        // -o NAME.exr means an EXR: writing PNG bytes under that name would only confuse.
        auto ends_with_exr = [](std::string name) {
            std::transform(name.begin(), name.end(), name.begin(),
                           [](unsigned char c) { return char(std::tolower(c)); });
            return name.size() > 4 && name.compare(name.size() - 4, 4, ".exr") == 0;
        };
        if (o->exr.empty() && ends_with_exr(o->png)) std::swap(o->exr, o->png);
        if (o->frame >= 0) o->flags.frames = std::to_string(o->frame);
        Status st = finish_settings(&o->flags);
        if (!st.ok()) return set_exit_code(fail(st.error()));
        const ProjectSettings& s = o->flags.settings;
        if (!o->direct) return set_exit_code(run_local_grid(*o));
        if (o->flags.partition != "uniform") {
            return set_exit_code(
                fail(Error(ErrorCode::kInvalidArgument,
                           "--partition magarro runs on the grid: drop --direct")));
        }
        if (s.frame_last != s.frame_first) {
            return set_exit_code(fail(
                Error(ErrorCode::kInvalidArgument, "--direct renders one frame: use --frame N")));
        }
        o->settings.width = s.width;
        o->settings.height = s.height;
        o->settings.spp = s.spp;
        o->settings.light_samples = s.light_samples;
        o->settings.max_depth = s.max_depth;
        o->settings.photons = s.photons;
        o->settings.photon_radius = float(s.photon_radius);
        o->settings.pixel_filter = s.pixel_filter;
        o->settings.seed = s.seed;
        o->settings.frame = s.frame_first;
        o->settings.threads = o->threads;
        set_exit_code(run_render(*o));
    });
}

}  // namespace yafrid::cli
