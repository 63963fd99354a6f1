// `yafrid simulate`: replays a finished project's measured per-task costs on N virtual providers
// with the server's real scheduler (src/sim), optionally cutting the frame again, and prints a
// table of simulated (and, for the measured setup, measured) times.
#include <fmt/format.h>

#include <sstream>

#include "cli/commands.h"
#include "cli/grid_client.h"
#include "grid/http_client.h"
#include "grid/wire.h"
#include "optimize/partition.h"
#include "sim/simulate.h"
#include "util/files.h"

namespace yafrid::cli {

namespace {

struct SimulateFlags {
    std::string trace_file, project, save_trace;
    ServerFlags server;     // with --project
    std::string providers;  // "1,2,4": provider counts to simulate
    std::string speeds;     // "1.2,0.6": one provider of each speed
    double speed = 0;       // each virtual provider's speed (0: the trace's median)
    int workunit = -1;      // re-cut in uniform tiles of this size (0: whole frames)
    int overlap = 0;
    int levels = -1;  // re-cut with MAgArRO's partition at this level (1..3)
    std::optional<PixelFilter> pixel_filter;  // of the re-cut tasks (default: the trace's)
    std::string tile_edges;  // of the re-cut tasks: "sums" or "ring" (default: the trace's)
    std::string scheduling = "trace";  // trace | queue | auction
    double latency_ms = 0.5, bandwidth_mbps = 1000, overhead_ms = -1, setup_ms = -1, scene_mb = 0;
    std::vector<std::string> fails, joins;
    std::string deadlines;  // "0.5,1,2": MAgArRO's deadline mode at these fractions of T0
    bool json_out = false;
};

int fail(const Error& e) {
    fmt::print(stderr, "yafrid simulate: error: {}\n", e.message);
    return 2;
}

Result<std::vector<double>> parse_numbers(const std::string& text, const std::string& flag) {
    std::vector<double> out;
    std::stringstream ss(text);
    std::string item;
    while (std::getline(ss, item, ',')) {
        char* end = nullptr;
        double v = std::strtod(item.c_str(), &end);
        if (item.empty() || *end != '\0' || !(v > 0))
            return make_error(ErrorCode::kInvalidArgument,
                              "{} '{}': expected positive numbers "
                              "separated by commas",
                              flag, text);
        out.push_back(v);
    }
    if (out.empty()) return make_error(ErrorCode::kInvalidArgument, "{}: empty", flag);
    return out;
}

// "T:K" pairs (seconds, a count or a provider number).
Result<std::pair<double, int>> parse_event(const std::string& text, const std::string& flag) {
    double t = 0;
    int k = 0;
    char extra = 0;
    if (std::sscanf(text.c_str(), "%lf:%d%c", &t, &k, &extra) != 2 || t < 0 || k < 1)
        return make_error(ErrorCode::kInvalidArgument, "{} '{}': expected SECONDS:N", flag, text);
    return std::make_pair(t, k);
}

Result<json> fetch_json(HttpClient& client, const std::string& path) {
    auto r = client.get(path);
    if (!r.ok()) return r.error();
    if (r->status != 200)
        return make_error(ErrorCode::kNotFound, "GET {}: HTTP {}: {}", path, r->status,
                          error_message_of(*r));
    return parse_json(r->body, path);
}

int run_simulate(const SimulateFlags& f) {
    json trace_json;
    if (!f.trace_file.empty()) {
        auto text = read_text_file(f.trace_file);
        if (!text.ok()) return fail(text.error());
        auto j = parse_json(*text, f.trace_file);
        if (!j.ok()) return fail(j.error());
        trace_json = *j;
    } else {
        if (f.project.empty())
            return fail(Error(ErrorCode::kInvalidArgument,
                              "give --trace FILE, or --server URL and --project ID"));
        auto connected = connect(f.server, 30);
        if (!connected.ok()) return fail(connected.error());
        HttpClient& client = **connected;
        auto p = fetch_json(client, "/api/v1/projects/" + f.project);
        auto u = get_units(client, f.project);
        auto pr = get_all_pages(client, "/api/v1/providers", "providers", "providers");
        for (auto* r : {&p, &u, &pr})
            if (!r->ok()) return fail(r->error());
        trace_json = {{"project", *p}, {"units", *u}, {"providers", *pr}};
        if (!f.save_trace.empty()) {
            std::string text = trace_json.dump();
            Status st = write_binary_file(f.save_trace, text.data(), text.size());
            if (!st.ok()) return fail(st.error());
        }
    }
    if (!trace_json.contains("project") || !trace_json.contains("units") ||
        !trace_json.contains("providers"))
        return fail(Error(ErrorCode::kInvalidArgument,
                          "trace: expected {\"project\", \"units\", \"providers\"}"));
    auto trace =
        trace_from_json(trace_json["project"], trace_json["units"], trace_json["providers"]);
    if (!trace.ok()) return fail(trace.error());
    const ProjectSettings& s = trace->settings;
    int frames = s.frame_last - s.frame_first + 1;
    const PixelFilter filter = f.pixel_filter.value_or(s.pixel_filter);
    const bool edge_sums = f.tile_edges.empty() ? s.edge_sums : f.tile_edges == "sums";

    // The tasks: the measured ones, or the frame cut again from their cost density.
    std::vector<SimTask> tasks = trace->tasks;
    std::string cut = "as measured";
    if (f.workunit >= 0 && f.levels >= 0)
        return fail(
            Error(ErrorCode::kInvalidArgument, "--workunit and --levels exclude each other"));
    if (f.workunit >= 0) {
        tasks = uniform_tasks(cost_density(*trace), f.workunit, f.overlap, frames,
                              traces_ring(filter, edge_sums, f.overlap > 0));
        cut = f.workunit == 0 ? "whole frames" : fmt::format("uniform {} px", f.workunit);
    } else if (f.levels >= 0) {
        if (f.levels < 1 || f.levels > 3)
            return fail(Error(ErrorCode::kInvalidArgument, "--levels: 1, 2 or 3"));
        tasks = partition_tasks(cost_density(*trace), f.levels, frames,
                                traces_ring(filter, edge_sums, false));
        cut = fmt::format("MAgArRO partition, level {}", f.levels);
        if (f.levels == 3)
            cut += fmt::format(", at least {} zones per provider", kTasksPerProvider);
        cut += fmt::format(", cut into at least {} pieces per provider", kPiecesPerProvider);
    }

    SimOptions o;
    if (f.scheduling == "trace")
        o.auction = s.partition == "magarro";
    else if (f.scheduling == "auction" || f.scheduling == "queue")
        o.auction = f.scheduling == "auction";
    else
        return fail(Error(ErrorCode::kInvalidArgument, "--scheduling: trace, queue or auction"));
    o.latency_s = f.latency_ms / 1000.0;
    o.bandwidth_bytes_s = f.bandwidth_mbps * 1e6 / 8.0;
    o.scene_bytes = f.scene_mb * 1e6;
    o.unit_overhead_s = f.overhead_ms >= 0 ? f.overhead_ms / 1000.0 : trace->unit_overhead_s;
    o.scene_setup_s = f.setup_ms >= 0 ? f.setup_ms / 1000.0 : trace->scene_setup_s;

    // The provider sets to simulate: the trace's own, given speeds, or N of one speed.
    std::vector<std::vector<double>> sets;
    bool as_measured = f.providers.empty() && f.speeds.empty();
    std::vector<double> sorted = trace->speeds;
    std::sort(sorted.begin(), sorted.end());
    double each = f.speed > 0 ? f.speed : sorted[sorted.size() / 2];
    if (!f.speeds.empty()) {
        auto sp = parse_numbers(f.speeds, "--speeds");
        if (!sp.ok()) return fail(sp.error());
        sets.push_back(*sp);
    } else if (!f.providers.empty()) {
        auto counts = parse_numbers(f.providers, "--providers");
        if (!counts.ok()) return fail(counts.error());
        for (double n : *counts) sets.push_back(std::vector<double>(size_t(n), each));
    } else {
        sets.push_back(trace->speeds);
    }

    std::vector<double> fractions;
    if (!f.deadlines.empty()) {
        auto fr = parse_numbers(f.deadlines, "--deadline-fractions");
        if (!fr.ok()) return fail(fr.error());
        fractions = *fr;
    }
    json rows = json::array();
    if (!f.json_out && !fractions.empty()) {
        fmt::print(
            "# {}; {}; per-unit overhead {:.1f} ms, scene setup {:.0f} ms per "
            "provider; latency {:.2f} ms; deadlines as fractions of T0, the predicted finish at "
            "the trace's {} spp\n",
            cut, o.auction ? "auctions" : "queue", o.unit_overhead_s * 1000.0,
            o.scene_setup_s * 1000.0, f.latency_ms, s.spp);
        fmt::print(
            "| providers | tasks | T0 (s) | fraction | deadline (s) | spp | predicted (s) | "
            "simulated (s) | simulated / deadline |\n");
        fmt::print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    } else if (!f.json_out) {
        fmt::print(
            "# {} task(s), {}; {}; per-unit overhead {:.1f} ms, scene setup {:.0f} ms per "
            "provider{}; latency {:.2f} ms\n",
            tasks.size(), cut, o.auction ? "auctions" : "queue", o.unit_overhead_s * 1000.0,
            o.scene_setup_s * 1000.0, f.overhead_ms >= 0 ? "" : " (measured)", f.latency_ms);
        fmt::print(
            "| providers | tasks | simulated (s) | measured (s) | error | leases | units per "
            "provider |\n");
        fmt::print("|---:|---:|---:|---:|---:|---:|---|\n");
    }
    for (const std::vector<double>& speeds : sets) {
        std::vector<SimProvider> providers;
        for (size_t i = 0; i < speeds.size(); ++i)
            providers.push_back(SimProvider{fmt::format("sim-{}", i + 1), speeds[i]});
        // In a MAgArRO project one provider ran the analysis and has the scene loaded already.
        if (trace->had_analysis) {
            int k = as_measured && trace->analysis_provider >= 0 ? trace->analysis_provider : 0;
            providers[size_t(k)].has_scene = true;
        }
        for (const std::string& e : f.fails) {
            auto ev = parse_event(e, "--fail");
            if (!ev.ok()) return fail(ev.error());
            if (size_t(ev->second) > providers.size())
                return fail(make_error(ErrorCode::kInvalidArgument,
                                       "--fail {}: there are only {} provider(s)", e,
                                       providers.size()));
            providers[size_t(ev->second - 1)].fail_s = ev->first;
        }
        const size_t online = providers.size();
        for (const std::string& e : f.joins) {
            auto ev = parse_event(e, "--join");
            if (!ev.ok()) return fail(ev.error());
            for (int k = 0; k < ev->second; ++k) {
                SimProvider p{fmt::format("sim-join-{}", providers.size() + 1), each};
                p.join_s = ev->first;
                providers.push_back(p);
            }
        }
        // The partition is cut for the providers online, as the Analyst does (those who join
        // later are not known when it plans).
        if (f.levels >= 1)
            tasks = partition_tasks(cost_density(*trace), f.levels, frames,
                                    traces_ring(filter, edge_sums, false), int(online));
        if (!fractions.empty()) {
            const double t0 = predicted_finish(tasks, providers);
            for (double fraction : fractions) {
                auto d = simulate_deadline(tasks, std::max(1, s.spp), providers, o, fraction * t0);
                if (!d.ok()) return fail(d.error());
                const double late = d->run.finished_s / (fraction * t0);
                rows.push_back({{"providers", providers.size()},
                                {"tasks", tasks.size()},
                                {"t0_s", t0},
                                {"fraction", fraction},
                                {"deadline_s", fraction * t0},
                                {"spp", d->spp},
                                {"on_time_predicted", d->on_time},
                                {"predicted_s", d->predicted_s},
                                {"simulated_s", d->run.finished_s},
                                {"simulated_over_deadline", late}});
                if (!f.json_out)
                    fmt::print(
                        "| {} | {} | {:.2f} | {} | {:.2f} | {} | {:.2f} | {:.2f} | {:.3f} |\n",
                        providers.size(), tasks.size(), t0, fraction, fraction * t0, d->spp,
                        d->predicted_s, d->run.finished_s, late);
            }
            continue;
        }
        auto r = simulate(tasks, providers, o);
        if (!r.ok()) return fail(r.error());
        double measured = as_measured && cut == "as measured" ? trace->measured_makespan_s : 0;
        std::string per;
        for (const SimProviderResult& p : r->providers) per += fmt::format("{} ", p.units);
        json row = {{"providers", providers.size()}, {"simulated_s", r->makespan_s},
                    {"leases", r->leases},           {"units", r->units},
                    {"tasks", tasks.size()},         {"rounds", r->rounds}};
        if (measured > 0) row["measured_s"] = measured;
        rows.push_back(row);
        if (!f.json_out)
            fmt::print(
                "| {} | {} | {:.2f} | {} | {} | {} | {}|\n", providers.size(), tasks.size(),
                r->makespan_s, measured > 0 ? fmt::format("{:.2f}", measured) : "",
                measured > 0 ? fmt::format("{:+.1f} %", (r->makespan_s / measured - 1) * 100) : "",
                r->leases, per);
    }
    if (f.json_out) fmt::print("{}\n", json{{"tasks", tasks.size()}, {"runs", rows}}.dump());
    return 0;
}

}  // namespace

void add_simulate_command(CLI::App& app) {
    auto f = std::make_shared<SimulateFlags>();
    CLI::App* cmd = app.add_subcommand(
        "simulate", "Replay a project's measured task costs on virtual providers (real scheduler)");
    cmd->add_option("--trace", f->trace_file, "A saved trace (JSON from --save-trace)");
    add_server_flags(cmd, &f->server);  // with --project
    cmd->add_option("--project", f->project, "A finished project to learn costs from");
    cmd->add_option("--save-trace", f->save_trace, "Save the project's trace to this file");
    cmd->add_option("--providers", f->providers, "Provider counts to simulate, e.g. 1,2,4,8");
    cmd->add_option("--speed", f->speed, "Each virtual provider's speed (default: the trace's)");
    cmd->add_option("--speeds", f->speeds, "One provider per speed, e.g. 1.2,1.2,0.6");
    cmd->add_option("--workunit", f->workunit,
                    "Cut the frame again in tiles of this size (0: whole frames)");
    cmd->add_option("--overlap", f->overlap, "Overlap band of the new tiles");
    cmd->add_option("--levels", f->levels, "Cut the frame again with MAgArRO's partition (1-3)");
    add_pixel_filter_option(
        cmd, &f->pixel_filter,
        "Pixel filter of the tasks cut again: splat (into the 3 x 3 pixels around "
        "each sample) or importance (default: the trace's)");
    cmd->add_option("--tile-edges", f->tile_edges,
                    "How splatted tasks cut again make their edge pixels: sums (they hand in "
                    "edge sums) or ring (they trace a ring of one pixel more; default: the "
                    "trace's)")
        ->check(CLI::IsMember({"sums", "ring"}));
    cmd->add_option("--scheduling", f->scheduling, "trace (as the project), queue or auction");
    cmd->add_option("--latency-ms", f->latency_ms, "One-way network latency");
    cmd->add_option("--bandwidth-mbps", f->bandwidth_mbps, "Network bandwidth");
    cmd->add_option("--scene-mb", f->scene_mb, "Scene size each provider downloads once");
    cmd->add_option("--overhead-ms", f->overhead_ms,
                    "Per-unit time besides rendering (default: measured from the trace)");
    cmd->add_option("--setup-ms", f->setup_ms,
                    "Each provider's scene setup before its first unit (default: measured)");
    cmd->add_option("--fail", f->fails, "SECONDS:K: provider K is killed at that time");
    cmd->add_option("--join", f->joins, "SECONDS:N: N more providers join at that time");
    cmd->add_option("--deadline-fractions", f->deadlines,
                    "MAgArRO's deadline mode: for each fraction F (e.g. 0.5,1,2) the samples per "
                    "pixel that the Analyst would plan to finish by F x T0 (T0: the predicted "
                    "finish at the trace's samples), simulated against that deadline");
    cmd->add_flag("--json", f->json_out, "Print JSON instead of a table");
    cmd->callback([f] { set_exit_code(run_simulate(*f)); });
}

}  // namespace yafrid::cli
