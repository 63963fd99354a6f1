// `yafrid analyze`: the Analyst's fast pre-render. Renders the frame at a fraction of its
// resolution with few samples and records the cost of every pixel (microseconds of render time)
// — the importance map — as EXR (R microseconds, G rays, B relative luminance variance) and as a
// picture.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "cli/commands.h"
#include "core/image.h"
#include "optimize/importance_map.h"
#include "optimize/partition.h"
#include "render/render.h"
#include "scene/scene.h"

namespace yafrid::cli {

void add_analyze_command(CLI::App& app) {
    struct Options {
        std::string scene, png, exr, camera;
        int width = 512, height = 512, spp = 4, max_depth = 8, light_samples = 1, frame = 0,
            threads = 0;
        float scale = 0.25f, fps = 24;
        int levels = 0;  // 0: no partition drawn
        int tasks = 0;
    };
    auto o = std::make_shared<Options>();
    CLI::App* cmd =
        app.add_subcommand("analyze", "Build a scene's importance map (cost per pixel)");
    cmd->add_option("scene", o->scene, "Scene file")->required();
    cmd->add_option("-o,--output", o->png, "Picture of the map (PNG)");
    cmd->add_option("--exr", o->exr,
                    "The map as EXR: R microseconds, G rays, B relative luminance variance");
    cmd->add_option("--width", o->width, "Frame width (the map is scaled from it)")
        ->check(CLI::Range(1, 16384));
    cmd->add_option("--height", o->height, "Frame height")->check(CLI::Range(1, 16384));
    cmd->add_option("--scale", o->scale, "Map resolution as a fraction of the frame's")
        ->check(CLI::Range(0.01, 1.0));
    cmd->add_option("--spp", o->spp, "Samples per pixel of the pre-render")
        ->check(CLI::Range(1, 4096));
    cmd->add_option("--max-depth", o->max_depth, "Maximum bounces")->check(CLI::Range(0, 1024));
    cmd->add_option("--light-samples", o->light_samples, "Light samples per shading point")
        ->check(CLI::Range(0, 1024));
    cmd->add_option("--frame", o->frame, "Animation frame")->check(CLI::Range(0, 1 << 24));
    cmd->add_option("--fps", o->fps, "Frames per second");
    cmd->add_option("--camera", o->camera, "Camera name");
    cmd->add_option("--threads", o->threads, "Threads (0: all)")->check(CLI::Range(0, 4096));
    cmd->add_option("--partition", o->levels,
                    "Partition the map in 1, 2 or 3 levels and draw the zones (Figure 5)")
        ->check(CLI::Range(0, 3));
    cmd->add_option("--tasks", o->tasks, "Level 3 aims at this many tasks (0: from the map)")
        ->check(CLI::Range(0, 100000));
    cmd->callback([o] {
        auto fail = [](const Error& e) {
            fmt::print(stderr, "yafrid analyze: error: {}\n", e.message);
            return set_exit_code(1);
        };
        if (o->png.empty() && o->exr.empty())
            return fail(Error(ErrorCode::kInvalidArgument,
                              "give an output: -o MAP.png and/or --exr MAP.exr"));
        auto scene = load_scene(o->scene);
        if (!scene.ok()) return fail(scene.error());
        SceneOptions so;
        so.time = float(o->frame) / o->fps;
        so.camera = o->camera;
        so.threads = o->threads;
        auto renderer = Renderer::create(*scene, so);
        if (!renderer.ok()) return fail(renderer.error());
        RenderSettings s;
        s.width = std::max(1, int(std::lround(o->width * o->scale)));
        s.height = std::max(1, int(std::lround(o->height * o->scale)));
        s.spp = o->spp;
        s.max_depth = o->max_depth;
        s.light_samples = o->light_samples;
        s.frame = o->frame;
        s.threads = o->threads;
        Image analysis;
        RenderStats stats;
        auto image = (*renderer)->render(s, {}, &stats, {}, nullptr, &analysis);
        if (!image.ok()) return fail(image.error());
        if (!o->exr.empty()) {
            Status st = write_exr(o->exr, analysis);
            if (!st.ok()) return fail(st.error());
        }
        ImportanceMap map(analysis.width(), analysis.height());
        for (int y = 0; y < map.height(); ++y)
            for (int x = 0; x < map.width(); ++x) map.at(x, y) = analysis.at(x, y).x;
        std::vector<Zone> zones;
        if (o->levels > 0) {
            PartitionOptions po;
            po.target_tasks = o->tasks;
            zones = partition(map, po, o->levels);
            fmt::print("partition ({} levels): {} zones, cost imbalance (max / mean) {:.2f}\n",
                       o->levels, zones.size(), cost_imbalance(zones));
        }
        if (!o->png.empty() && o->levels > 0) {
            Status st = write_png(o->png, draw_partition(map, zones));
            if (!st.ok()) return fail(st.error());
        } else if (!o->png.empty()) {
            // Cost per pixel as grey, normalised to the most expensive pixel (sqrt tone so cheap
            // areas stay visible).
            float hi = 0;
            for (const Rgb& p : analysis.pixels()) hi = std::max(hi, p.x);
            Image picture(analysis.width(), analysis.height());
            for (size_t i = 0; i < analysis.pixels().size(); ++i) {
                float v = hi > 0 ? std::sqrt(analysis.pixels()[i].x / hi) : 0.0f;
                picture.pixels()[i] = Rgb(srgb_to_linear(v));
            }
            Status st = write_png(o->png, picture);
            if (!st.ok()) return fail(st.error());
        }
        double total = 0;
        for (const Rgb& p : analysis.pixels()) total += p.y;
        fmt::print(
            "analysed {}x{} at {} spp in {:.2f} s: {:.0f} rays, {:.1f} rays per frame pixel per "
            "sample\n",
            s.width, s.height, s.spp, stats.seconds, total,
            total / (double(s.width) * s.height * s.spp));
        set_exit_code(0);
    });
}

}  // namespace yafrid::cli
