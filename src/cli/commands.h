// The `yafrid` subcommands.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>

namespace yafrid::cli {

void add_render_command(CLI::App& app);
void add_grid_commands(CLI::App& app);
void add_account_commands(CLI::App& app);  // login, logout, admin
void add_compare_command(CLI::App& app);
void add_analyze_command(CLI::App& app);
void add_simulate_command(CLI::App& app);

// SIGINT/SIGTERM set the stop flag instead of killing the process.
void install_stop_signals();
const std::atomic<bool>& stop_flag();

// The exit status the chosen subcommand left.
int exit_code();
void set_exit_code(int code);

}  // namespace yafrid::cli
