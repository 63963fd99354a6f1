// `yafrid`: the command line. Subcommands are registered from their own files.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include "cli/commands.h"

int main(int argc, char** argv) {
    // spdlog's registry is created on first use. Created here, before any thread starts: made
    // lazily inside libspdlog by two server threads at once, ThreadSanitizer cannot see the guard
    // and reports a race (it killed grid_faults_test's server twice).
    spdlog::default_logger_raw();
    CLI::App app{"Yafrid: a distributed render grid with its own path tracer"};
    app.require_subcommand(1);
    app.set_version_flag("--version", "yafrid 0.3.1");
    yafrid::cli::add_render_command(app);
    yafrid::cli::add_grid_commands(app);
    yafrid::cli::add_account_commands(app);
    yafrid::cli::add_compare_command(app);
    yafrid::cli::add_analyze_command(app);
    yafrid::cli::add_simulate_command(app);
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e);
    }
    return yafrid::cli::exit_code();
}
