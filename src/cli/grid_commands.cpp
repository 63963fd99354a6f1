// `yafrid server`, `provider`, `submit`, `status`, `fetch`, `projects`, `providers`, `cancel`.
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <thread>

#include "cli/commands.h"
#include "cli/credentials.h"
#include "cli/grid_client.h"
#include "optimize/fuzzy_tuner.h"
#include "provider/agent.h"
#include "provider/ui_server.h"
#include "server/grid_server.h"
#include "util/files.h"
#include "util/parse.h"
#include "util/progress.h"

namespace yafrid::cli {

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

int fail(const std::string& cmd, const Error& e) {
    fmt::print(stderr, "yafrid {}: error: {}\n", cmd, e.message);
    return 1;
}

Result<std::pair<std::string, int>> parse_listen(const std::string& s) {
    size_t colon = s.rfind(':');
    if (colon == std::string::npos) {
        return make_error(ErrorCode::kInvalidArgument, "--listen '{}': expected HOST:PORT", s);
    }
    auto port = parse_integer(s.substr(colon + 1), fmt::format("--listen '{}': port", s), 0, 65535);
    if (!port.ok()) return port.error();
    return std::make_pair(s.substr(0, colon), int(*port));
}

}  // namespace

void install_stop_signals() {
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
}
const std::atomic<bool>& stop_flag() { return g_stop; }

void add_grid_commands(CLI::App& app) {
    // server
    {
        auto listen = std::make_shared<std::string>("127.0.0.1:8080");
        auto o = std::make_shared<ServerOptions>();
        CLI::App* cmd = app.add_subcommand("server", "Run a Yafrid server");
        cmd->add_option("--listen", *listen, "HOST:PORT to listen on (port 0: any free port)");
        cmd->add_option("--data", o->data_dir, "Data folder (store.db, pool/)")->required();
        cmd->add_option("--db", o->database,
                        "Database: postgresql://USER[:PASSWORD]@HOST[:PORT]/NAME (servers "
                        "sharing one also share the --data folder), or a SQLite file (default: "
                        "DATA/store.db)");
        cmd->add_option("--threads", o->threads, "IO threads")->check(CLI::Range(1, 256));
        DistributorSettings& d = o->distributor;
        cmd->add_option("--lease-seconds", d.lease_seconds, "Work-unit lease without heartbeat")
            ->check(CLI::Range(1, 86400));
        cmd->add_option("--poll-seconds", d.poll_seconds, "Long-poll wait for providers")
            ->check(CLI::Range(0, 600));
        cmd->add_option("--online-seconds", d.online_seconds,
                        "A provider unseen for longer is offline")
            ->check(CLI::Range(1, 86400));
        cmd->add_option("--bid-window-ms", d.bid_window_ms,
                        "MAgArRO: how long an auction waits for agents' bids")
            ->check(CLI::Range(1, 60000));
        cmd->add_option("--failures-before-blocklist", d.failures.failures_before_blocklist,
                        "Failures of one provider on one project that blocklist it there")
            ->check(CLI::Range(1, 1000));
        cmd->add_option("--providers-before-project-fails",
                        d.failures.providers_before_project_fails,
                        "Distinct providers one unit may fail on before its project fails")
            ->check(CLI::Range(1, 1000));
        cmd->add_option("--validate-first", d.validate_first,
                        "Exact validation: check every unit of a provider against another "
                        "provider's copy until it has this many agreeing results")
            ->check(CLI::Range(0, 1000000));
        cmd->add_option("--validate-fraction", d.validate_fraction,
                        "Exact validation: then check this share of its units (0-1)")
            ->check(CLI::Range(0.0, 1.0));
        cmd->add_option("--analysis-tolerance", d.analysis_tolerance,
                        "MAgArRO analysis copies agree when their measured times' distributions "
                        "differ by at most this (total-variation distance, 0-1)")
            ->check(CLI::Range(0.0, 1.0));
        cmd->add_option("--max-units-per-project", d.max_units_per_project,
                        "Refuse projects that would need more work units")
            ->check(CLI::Range(int64_t(1), int64_t(1) << 40));
        cmd->add_option("--max-paths-per-project", d.max_paths_per_project,
                        "Refuse projects of more paths (width x height x spp x frames)")
            ->check(CLI::Range(1.0, 1e18));
        cmd->add_option("--max-open-projects-per-client", d.max_open_projects_per_client,
                        "Refuse a client's project while it has this many open")
            ->check(CLI::Range(int64_t(1), int64_t(1) << 40));
        cmd->add_option("--max-queued-units-per-client", d.max_queued_units_per_client,
                        "Refuse a client's project that would leave more work units undone")
            ->check(CLI::Range(int64_t(1), int64_t(1) << 40));
        cmd->add_option("--max-scene-bytes", d.max_scene_bytes,
                        "Refuse scenes whose files together are larger")
            ->check(CLI::Range(uint64_t(1024), uint64_t(1) << 50));
        cmd->add_option("--max-convicted-machines", d.max_convicted_machines,
                        "An account with this many machines caught lying registers no more "
                        "(0: no limit)")
            ->check(CLI::Range(0, 1 << 20));
        cmd->add_option("--min-provider-version", d.min_provider_version,
                        "Refuse provider machines of an older yafrid (e.g. 0.2.0)");
        cmd->add_option("--registrations-per-hour", d.registrations_per_hour,
                        "New provider machines an hour per account and per address (0: any)")
            ->check(CLI::Range(0, 1 << 30));
        cmd->add_option("--rules", o->rules,
                        "MAgArRO: the Analyst's fuzzy rule base (.fll; default: the shipped one)");
        cmd->add_option_function<int>(
               "--stats-seconds",
               [o](int seconds) { o->distributor.stats_interval_ms = int64_t(seconds) * 1000; },
               "Keep the system's figures this often, for charts over time (0: never; default 60)")
            ->check(CLI::Range(0, 86400));
        cmd->add_option("--web", o->web,
                        "The web interface's folder (default: the shipped one, share/yafrid/web)");
        cmd->add_option("--tls-cert", o->tls.cert_chain,
                        "HTTPS: the server's certificate chain (PEM)");
        cmd->add_option("--tls-key", o->tls.private_key, "HTTPS: the certificate's key (PEM)");
        cmd->add_flag("--insecure", o->insecure,
                      "Allow plain HTTP on an address other than loopback (behind a TLS proxy)");
        HttpServerOptions& h = o->http;
        cmd->add_option("--max-request-bytes", h.body_limit.bytes, "Largest JSON request body")
            ->check(CLI::Range(size_t(1024), size_t(1) << 40));
        cmd->add_option("--max-upload-bytes", o->max_upload_bytes,
                        "Largest upload (a scene file, a result)")
            ->check(CLI::Range(size_t(1024), size_t(1) << 44));
        cmd->add_option("--max-connections", h.max_connections, "Open connections in all")
            ->check(CLI::Range(1, 1 << 20));
        cmd->add_option("--max-connections-per-address", h.max_connections_per_address,
                        "Open connections from one address")
            ->check(CLI::Range(1, 1 << 20));
        cmd->add_option("--header-timeout", h.header_timeout_seconds,
                        "Seconds a request's header may take to arrive")
            ->check(CLI::Range(1, 3600));
        cmd->add_option("--min-body-rate", h.min_body_rate,
                        "Bytes/s a request body must average after its first 10 s")
            ->check(CLI::Range(size_t(0), size_t(1) << 30));
        cmd->callback([listen, o] {
            auto hp = parse_listen(*listen);
            if (!hp.ok()) return set_exit_code(fail("server", hp.error()));
            o->host = hp->first;
            o->port = hp->second;
            if (!o->rules.empty()) {  // a bad argument: exit 2, as for the provider's --rules
                auto rules = FuzzyTuner::load(o->rules.string());
                if (!rules.ok()) {
                    fail("server", rules.error().with_context("--rules"));
                    return set_exit_code(2);
                }
            }
            auto server = GridServer::create(*o);
            if (!server.ok()) return set_exit_code(fail("server", server.error()));
            auto port = (*server)->start();
            if (!port.ok()) return set_exit_code(fail("server", port.error()));
            install_stop_signals();
            fmt::print(
                "yafrid server listening on {}://{}:{} (data in {}{}); web interface at "
                "{}://{}:{}/\n",
                (*server)->tls() ? "https" : "http", o->host, *port, o->data_dir.string(),
                o->database.empty() ? std::string()
                                    : ", database " + redacted_database(o->database),
                (*server)->tls() ? "https" : "http", o->host, *port);
            std::fflush(stdout);
            while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(100));
            (*server)->stop();
            set_exit_code(0);
        });
    }
    // provider
    {
        auto o = std::make_shared<ProviderOptions>();
        auto token_file = std::make_shared<std::string>();
        CLI::App* cmd = app.add_subcommand("provider", "Donate this machine's CPU to a server");
        cmd->add_option("--server", o->server, "Server URL")->required();
        cmd->add_option("--token-file", *token_file,
                        "File holding a provider account's API token (default: "
                        "$YAFRID_TOKEN_FILE, or the token `yafrid login` saved for this server)");
        cmd->add_option("--name", o->name, "Provider name");
        cmd->add_option("--threads", o->threads, "Render threads (0: all)")
            ->check(CLI::Range(0, 4096));
        cmd->add_option("--cache", o->cache_dir, "Scene cache folder");
        cmd->add_option("--max-units", o->max_units, "Stop after this many work units");
        cmd->add_option(
            "--rules", o->rules,
            "MAgArRO: this agent's own rule base (FuzzyLite Language) for tuning tasks");
        cmd->add_flag("!--no-bid", o->bid, "Take no part in MAgArRO auctions (queue work only)");
        auto hours = std::make_shared<std::string>();
        cmd->add_option("--hours", *hours,
                        "Take work only in these hours of local time, e.g. 22-7 (the night) or "
                        "9:30-17:00 (default: all day)");
        cmd->add_flag("--benchmark", o->fresh_benchmark,
                      "Measure this machine's speed now (by default one measured within the "
                      "last day by this build with these threads is used again)");
        cmd->add_option("--speed-file", o->speed_file,
                        "Where measured speeds are kept (default: "
                        "~/.cache/yafrid/provider-speed.json)");
        auto ui = std::make_shared<std::string>();
        cmd->add_option("--ui", *ui,
                        "Visual mode: a page on loopback showing the unit as it renders, with "
                        "pause, threads and hours (default address 127.0.0.1:8090; :0 any port)")
            ->expected(0, 1);
        cmd->add_option("--web", o->web_dir,
                        "The folder of the page's files (default: the shipped share/yafrid/web, "
                        "or $YAFRID_WEB)");
        // Hidden: the validation tests' liar (tests/e2e/grid_faults_test.sh).
        cmd->add_option("--lie", o->lie, "Deliver wrong results: black, ulp, swap or photons")
            ->check(CLI::IsMember({"black", "ulp", "swap", "photons"}))
            ->group("");
        cmd->add_flag("--quiet", o->quiet, "Log only problems");
        add_tls_flags(cmd, &o->tls);
        cmd->callback([cmd, o, token_file, hours, ui] {
            if (cmd->count("--ui") > 0) {  // a bad address is refused before anything starts
                if (auto a = parse_ui_address(*ui); !a.ok()) {
                    fail("provider", a.error());
                    return set_exit_code(2);
                }
                o->ui = *ui;
            }
            if (!hours->empty()) {  // a bad argument: exit 2, as for --rules
                auto h = WorkHours::parse(*hours);
                if (!h.ok()) {
                    fail("provider", h.error());
                    return set_exit_code(2);
                }
                o->hours = *h;
            }
            if (auto st = check_server_url(o->server, o->tls); !st.ok())
                return set_exit_code(fail("provider", st.error()));
            auto token = find_token(o->server, *token_file);
            if (!token.ok()) return set_exit_code(fail("provider", token.error()));
            if (token->empty())
                return set_exit_code(fail(
                    "provider",
                    Error(ErrorCode::kUnauthenticated,
                          fmt::format("no API token for {}: a provider machine registers with a "
                                      "provider account's token (--token-file, or `yafrid login "
                                      "--server {}`)",
                                      o->server, o->server))));
            o->token = *token;
            install_stop_signals();
            if (o->quiet) spdlog::set_level(spdlog::level::warn);
            set_exit_code(run_provider(*o, g_stop));
        });
    }
    // submit
    {
        auto server = std::make_shared<ServerFlags>();
        auto scene = std::make_shared<std::string>();
        auto name = std::make_shared<std::string>();
        auto flags = std::make_shared<SettingsFlags>();
        CLI::App* cmd = app.add_subcommand("submit", "Submit a scene as a project; prints its id");
        cmd->add_option("scene", *scene, "Scene file")->required();
        add_server_flags(cmd, server.get());
        cmd->add_option("--name", *name, "Project name");
        cmd->add_option("--group", flags->group,
                        "A render group's id: only its provider members render the project");
        add_settings_flags(cmd, flags.get());
        cmd->add_flag("--quote", flags->settings.quote,
                      "Render nothing: wait for MAgArRO's analysis unit and print the predicted "
                      "CPU time and finish time of every optimization level (MAgArRO partition)");
        cmd->callback([server, scene, name, flags] {
            if (flags->settings.quote) flags->partition = "magarro";
            Status st = finish_settings(flags.get());
            if (!st.ok()) return set_exit_code(fail("submit", st.error()));
            auto connected = connect(*server);
            if (!connected.ok()) return set_exit_code(fail("submit", connected.error()));
            HttpClient& client = **connected;
            auto p = submit_project(client, *scene, *flags, *name);
            if (!p.ok()) return set_exit_code(fail("submit", p.error()));
            const std::string id = (*p)["id"].get<std::string>();
            fmt::print("{}\n", id);
            if (!flags->settings.quote) return set_exit_code(0);
            std::fflush(stdout);
            install_stop_signals();
            auto quote = wait_for_quote(client, id, g_stop);
            if (!quote.ok()) return set_exit_code(fail("submit", quote.error()));
            fmt::print("{}", quote_table(*quote));
            set_exit_code(0);
        });
    }
    // status
    {
        auto server = std::make_shared<ServerFlags>();
        auto id = std::make_shared<std::string>();
        auto watch = std::make_shared<bool>(false);
        auto units = std::make_shared<bool>(false);
        CLI::App* cmd = app.add_subcommand("status", "A project's state and progress");
        cmd->add_option("id", *id, "Project id")->required();
        add_server_flags(cmd, server.get());
        cmd->add_flag("--watch", *watch, "Follow until the project ends");
        cmd->add_flag("--units", *units, "Also list each work unit's statistics");
        cmd->callback([server, id, watch, units] {
            auto connected = connect(*server);
            if (!connected.ok()) return set_exit_code(fail("status", connected.error()));
            HttpClient& client = **connected;
            if (*units) {
                auto p = get_project(client, *id);
                if (!p.ok()) return set_exit_code(fail("status", p.error()));
                fmt::print("{}\n", progress_line(*p));
                fmt::print("cpu {:.2f} s, wall {:.2f} s, speed-up {:.2f}\n",
                           (*p)["cpu_seconds"].get<double>(), (*p)["wall_seconds"].get<double>(),
                           (*p)["speedup"].get<double>());
                auto j = get_units(client, *id);
                if (!j.ok()) return set_exit_code(fail("status", j.error()));
                fmt::print("{:>6} {:>5} {:<20} {:<9} {:>8} {:>9} {:>8}  {}\n", "UNIT", "FRAME",
                           "REGION", "STATE", "ATTEMPTS", "RENDER s", "CPU s", "PROVIDER");
                for (const json& u : (*j)["units"]) {
                    const json& rg = u["region"];
                    fmt::print("{:>6} {:>5} {:<20} {:<9} {:>8} {:>9.3f} {:>8.3f}  {}\n",
                               u["id"].get<int64_t>(), u["frame"].get<int>(),
                               fmt::format("{},{},{},{}", rg[0].get<int>(), rg[1].get<int>(),
                                           rg[2].get<int>(), rg[3].get<int>()),
                               u["state"].get<std::string>(), u["attempts"].get<int>(),
                               u["render_seconds"].get<double>(), u["cpu_seconds"].get<double>(),
                               u["provider_id"].get<std::string>());
                }
                return set_exit_code(0);
            }
            install_stop_signals();
            bool shown_prediction = false;
            for (;;) {
                auto p = get_project(client, *id);
                if (!p.ok()) return set_exit_code(fail("status", p.error()));
                std::string state = (*p)["state"];
                bool final = state == "done" || state == "failed" || state == "cancelled" ||
                             state == "quoted";
                if (*watch && !final && isatty(STDOUT_FILENO)) {
                    fmt::print("\r{}   ", progress_line(*p));
                    std::fflush(stdout);
                } else {
                    fmt::print("{}\n", progress_line(*p));
                }
                bool tty_line = *watch && isatty(STDOUT_FILENO);
                if (state == "quoted") {
                    if (tty_line) fmt::print("\n");
                    fmt::print("{}", quote_table(*p));
                    return set_exit_code(0);
                }
                if (state == "failed") {
                    if (tty_line) fmt::print("\n");
                    fmt::print("error: {}\n", terminal_safe((*p)["error"].get<std::string>()));
                    tty_line = false;
                }
                // MAgArRO's prediction as soon as the Analyst has made it, and with its errors
                // at the end.
                std::string prediction = prediction_line(*p);
                if (!prediction.empty() && (!*watch || final || !shown_prediction)) {
                    if (tty_line) fmt::print("\n");
                    fmt::print("{}\n", prediction);
                    shown_prediction = true;
                    tty_line = false;
                }
                if (!*watch || final || g_stop) {
                    if (tty_line && final) fmt::print("\n");
                    return set_exit_code(state == "failed" ? 2 : 0);
                }
                std::this_thread::sleep_for(std::chrono::milliseconds(500));
            }
        });
    }
    // fetch
    {
        auto server = std::make_shared<ServerFlags>();
        auto id = std::make_shared<std::string>();
        auto out = std::make_shared<std::string>();
        auto frame = std::make_shared<int>(-1);
        auto analysis = std::make_shared<bool>(false);
        CLI::App* cmd = app.add_subcommand("fetch", "Download a finished project's image");
        cmd->add_option("id", *id, "Project id")->required();
        cmd->add_option("-o,--output", *out, "OUT.png or OUT.exr")->required();
        cmd->add_option("--frame", *frame, "Frame (default: the first)");
        cmd->add_flag("--analysis", *analysis,
                      "MAgArRO: the importance map with the partition drawn on it (PNG)");
        add_server_flags(cmd, server.get());
        cmd->callback([server, id, out, frame, analysis] {
            auto connected = connect(*server);
            if (!connected.ok()) return set_exit_code(fail("fetch", connected.error()));
            HttpClient& client = **connected;
            Status st = prepare_output(*out);
            if (st.ok())
                st = *analysis ? fetch_analysis(client, *id, *out)
                               : fetch_result(client, *id, *out, *frame);
            if (!st.ok()) return set_exit_code(fail("fetch", st.error()));
            fmt::print("{}\n", *out);
            set_exit_code(0);
        });
    }
    // projects, providers
    {
        auto server = std::make_shared<ServerFlags>();
        CLI::App* cmd = app.add_subcommand("projects", "List projects");
        add_server_flags(cmd, server.get());
        cmd->callback([server] {
            auto connected = connect(*server);
            if (!connected.ok()) return set_exit_code(fail("projects", connected.error()));
            HttpClient& client = **connected;
            auto j = get_all_pages(client, "/api/v1/projects", "projects", "projects");
            if (!j.ok()) return set_exit_code(fail("projects", j.error()));
            fmt::print("{:<16} {:<10} {:>11} {:>9} {:>9}  {}\n", "ID", "STATE", "UNITS", "CPU s",
                       "WALL s", "NAME");
            for (const json& p : (*j)["projects"]) {
                fmt::print("{:<16} {:<10} {:>5}/{:<5} {:>9.1f} {:>9.1f}  {}\n",
                           p["id"].get<std::string>(), p["state"].get<std::string>(),
                           p["units_done"].get<int64_t>(), p["units_total"].get<int64_t>(),
                           p["cpu_seconds"].get<double>(), p["wall_seconds"].get<double>(),
                           terminal_safe(p["name"].get<std::string>()));
            }
            set_exit_code(0);
        });
    }
    {
        auto server = std::make_shared<ServerFlags>();
        CLI::App* cmd = app.add_subcommand("providers", "List providers and their figures");
        add_server_flags(cmd, server.get());
        cmd->callback([server] {
            auto connected = connect(*server);
            if (!connected.ok()) return set_exit_code(fail("providers", connected.error()));
            HttpClient& client = **connected;
            auto j = get_all_pages(client, "/api/v1/providers", "providers", "providers");
            if (!j.ok()) return set_exit_code(fail("providers", j.error()));
            fmt::print("{:<16} {:<8} {:>7} {:>9} {:>6} {:>7} {:>9} {:>9}  {}\n", "ID", "STATE",
                       "THREADS", "MPATHS/S", "DONE", "FAILED", "CPU s", "AGREED", "NAME");
            for (const json& p : (*j)["providers"]) {
                fmt::print("{:<16} {:<8} {:>7} {:>9.2f} {:>6} {:>7} {:>9.1f} {:>5}/{:<3}  {}\n",
                           p["id"].get<std::string>(), p["state"].get<std::string>(),
                           p["threads"].get<int>(), p["speed"].get<double>(),
                           p["units_done"].get<int64_t>(), p["units_failed"].get<int64_t>(),
                           p["cpu_seconds"].get<double>(), p["trust"]["agreed"].get<int64_t>(),
                           p["trust"]["disagreed"].get<int64_t>(),
                           terminal_safe(p["name"].get<std::string>()));
            }
            set_exit_code(0);
        });
    }
    // system
    {
        auto server = std::make_shared<ServerFlags>();
        CLI::App* cmd =
            app.add_subcommand("system", "System statistics: providers by state, queue");
        add_server_flags(cmd, server.get());
        cmd->callback([server] {
            auto connected = connect(*server);
            if (!connected.ok()) return set_exit_code(fail("system", connected.error()));
            HttpClient& client = **connected;
            auto r = client.get("/api/v1/system");
            if (!r.ok()) return set_exit_code(fail("system", r.error()));
            auto j = parse_json(r->body, "system");
            if (!j.ok() || r->status != 200)
                return set_exit_code(fail("system", Error(ErrorCode::kIo, error_message_of(*r))));
            const json &p = (*j)["providers"], &q = (*j)["projects"], &u = (*j)["queue"];
            fmt::print("providers: {} online ({} busy, {} idle), {} known\n",
                       p["online"].get<int>(), p["busy"].get<int>(), p["idle"].get<int>(),
                       p["total"].get<int>());
            fmt::print("projects:  {} queued, {} rendering, {} done, {} failed\n",
                       q["queued"].get<int>(), q["rendering"].get<int>(), q["done"].get<int>(),
                       q["failed"].get<int>());
            fmt::print("queue:     {} work units waiting, {} leased\n",
                       u["units_queued"].get<int>(), u["units_leased"].get<int>());
            fmt::print("validation: {} work units checked, {} disagreements\n",
                       (*j)["validation"]["units_checked"].get<int64_t>(),
                       (*j)["validation"]["disagreements"].get<int64_t>());
            set_exit_code(0);
        });
    }
    // groups
    {
        auto server = std::make_shared<ServerFlags>();
        auto action = std::make_shared<std::string>();
        auto target = std::make_shared<std::string>();
        auto user = std::make_shared<std::string>();
        CLI::App* cmd = app.add_subcommand(
            "group",
            "Render groups: list | create NAME | invite ID USER | approve ID USER | remove ID "
            "USER | join ID | leave ID");
        cmd->add_option("action", *action, "list, create, invite, approve, remove, join, leave")
            ->check(
                CLI::IsMember({"list", "create", "invite", "approve", "remove", "join", "leave"}));
        cmd->add_option("target", *target, "The group's id (its name for create)");
        cmd->add_option("user", *user, "A user's name (invite, approve, remove)");
        add_server_flags(cmd, server.get());
        cmd->callback([server, action, target, user] {
            auto connected = connect(*server);
            if (!connected.ok()) return set_exit_code(fail("group", connected.error()));
            HttpClient& client = **connected;
            bool needs_user = *action == "invite" || *action == "approve" || *action == "remove";
            if ((*action != "list" && target->empty()) || (needs_user && user->empty()))
                return set_exit_code(
                    fail("group", Error(ErrorCode::kInvalidArgument,
                                        fmt::format("group {}: give the group{}", *action,
                                                    needs_user ? " and the user" : ""))));
            Result<ClientResponse> r =
                *action == "list" ? client.get("/api/v1/groups")
                : *action == "create"
                    ? client.post_json("/api/v1/groups", json{{"name", *target}}.dump())
                    : client.post_json("/api/v1/groups/" + *target + "/" + *action,
                                       needs_user ? json{{"user", *user}}.dump() : "{}");
            if (!r.ok()) return set_exit_code(fail("group", r.error()));
            if (r->status / 100 != 2)
                return set_exit_code(fail(
                    "group", Error(ErrorCode::kInvalidArgument,
                                   fmt::format("HTTP {}: {}", r->status, error_message_of(*r)))));
            auto j = parse_json(r->body, "group");
            if (!j.ok()) return set_exit_code(fail("group", j.error()));
            if (*action == "list") {
                for (const json& g : (*j)["groups"]) {
                    fmt::print("{}  {}\n", g["id"].get<std::string>(),
                               terminal_safe(g["name"].get<std::string>()));
                    for (const json& m : g["members"])
                        fmt::print("    {:<24} {:<14} {}\n",
                                   terminal_safe(m["name"].get<std::string>()),
                                   m["role"].get<std::string>(), m["state"].get<std::string>());
                }
            } else if (*action == "create") {
                fmt::print("{}\n", (*j)["id"].get<std::string>());
            } else {
                fmt::print("{}\n", j->contains("state") ? (*j)["state"].get<std::string>() : "ok");
            }
            set_exit_code(0);
        });
    }
    // cancel
    {
        auto server = std::make_shared<ServerFlags>();
        auto id = std::make_shared<std::string>();
        CLI::App* cmd = app.add_subcommand("cancel", "Cancel a project");
        cmd->add_option("id", *id, "Project id")->required();
        add_server_flags(cmd, server.get());
        cmd->callback([server, id] {
            auto connected = connect(*server);
            if (!connected.ok()) return set_exit_code(fail("cancel", connected.error()));
            HttpClient& client = **connected;
            auto r = client.request("POST", "/api/v1/projects/" + *id + "/cancel", "{}");
            if (!r.ok()) return set_exit_code(fail("cancel", r.error()));
            if (r->status != 200)
                return set_exit_code(fail(
                    "cancel", Error(ErrorCode::kInvalidArgument,
                                    fmt::format("HTTP {}: {}", r->status, error_message_of(*r)))));
            fmt::print("cancelled\n");
            set_exit_code(0);
        });
    }
}

}  // namespace yafrid::cli
