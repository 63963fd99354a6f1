// Client side of the grid for the CLI: settings flags, scene upload, project status.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <memory>
#include <string>

#include "grid/http_client.h"
#include "grid/wire.h"

namespace yafrid::cli {

// --server and --token-file, which every command that talks to a server has.
struct ServerFlags {
    std::string url = "http://127.0.0.1:8080";
    std::string token_file;
    ClientTls tls;  // --ca-file, --insecure
};
void add_server_flags(CLI::App* cmd, ServerFlags* flags);
// --ca-file and --insecure.
void add_tls_flags(CLI::App* cmd, ClientTls* tls);
// A client for the server carrying the user's token (credentials.h says where it is looked for);
// an error that says how to sign in when there is none.
Result<std::unique_ptr<HttpClient>> connect(const ServerFlags& flags, int timeout_seconds = 60);

// The settings flags that `render` and `submit` share.
struct SettingsFlags {
    ProjectSettings settings;
    std::string frames;                 // "A-B" or "N"
    std::string workunit;               // pixels, "frame", or "auto" (= --partition magarro)
    std::string partition = "uniform";  // uniform | magarro
    std::string optimization = "none";  // none | very-small | small | normal | big | very-big
    std::string group;                  // a render group's id (submit only)
    // An explicit view: "X,Y,Z" each; fov in degrees (0: the default, 40).
    std::string look_from, look_at, up;
    float fov = 0;
    // Refuse the scene (here, before uploading) where importers would warn: an OBJ's missing
    // mtllib, texture or material.
    bool strict = false;
    std::string deadline;  // MAgArRO's deadline mode: a duration (parse_duration)
};
void add_settings_flags(CLI::App* cmd, SettingsFlags* flags);
// An option --pixel-filter that takes the filters' names (pixel_filter_name), and only those.
CLI::Option* add_pixel_filter_option(CLI::App* cmd, PixelFilter* out, const std::string& help);
CLI::Option* add_pixel_filter_option(CLI::App* cmd, std::optional<PixelFilter>* out,
                                     const std::string& help);
// Applies frames/workunit text to settings; errors name the flag.
Status finish_settings(SettingsFlags* flags);

// Uploads a scene file and its dependencies (only blobs the server lacks) and creates a project,
// asking for MAgArRO (analysis, partition, auctions) when flags.partition is magarro. Returns the
// project's JSON.
Result<json> submit_project(HttpClient& client, const std::string& scene_path,
                            const SettingsFlags& flags, const std::string& name);
Result<json> get_project(HttpClient& client, const std::string& id);
// Every unit of a project, page after page: {"units": [...]}.
Result<json> get_units(HttpClient& client, const std::string& id);
// Every page of a listing at `path` (following next_after): {key: [the items]}.
Result<json> get_all_pages(HttpClient& client, const std::string& path, const std::string& key,
                           const std::string& what);
// Downloads a frame's result to `out` (.png or .exr by extension).
Status fetch_result(HttpClient& client, const std::string& id, const std::string& out, int frame);
// Downloads the project's importance map with its partition (GET /projects/{id}/analysis).
Status fetch_analysis(HttpClient& client, const std::string& id, const std::string& out);
// "rendering [#######-----] 12/30 tiles  eta 4.1s"
std::string progress_line(const json& project);
// "predicted 12.3 CPU s, measured 11.8 CPU s (error +4.2 %); finish 6.1 s after the plan on 2
// provider(s), measured ...", or "" without a prediction.
std::string prediction_line(const json& project);
// A quote-only project (submit --quote): waits until its Analyst has quoted it (or it failed, or
// `stop` is set) and returns the project.
Result<json> wait_for_quote(HttpClient& client, const std::string& id,
                            const std::atomic<bool>& stop);
// The quote as a table: each level's predicted CPU seconds, finish time and tasks per frame.
std::string quote_table(const json& project);

}  // namespace yafrid::cli
