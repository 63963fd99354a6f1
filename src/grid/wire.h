// Wire types shared by the server, the providers and the CLI, with their JSON codecs. The JSON
// shapes are the ones docs/api.yaml describes.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "core/image.h"
#include "util/error.h"

namespace yafrid {

using json = nlohmann::json;

// What a client asks for when it submits a project.
struct ProjectSettings {
    int width = 512;
    int height = 512;
    int spp = 16;
    int light_samples = 1;
    int max_depth = 8;
    uint32_t seed = 0;
    int frame_first = 0;  // inclusive range of frames (animations)
    int frame_last = 0;
    float fps = 24;
    int workunit = 128;  // tile size in pixels; 0 (or >= the frame) = whole frames
    int overlap = 0;     // pixels each tile grows into its neighbours, for the blend
    int priority = 0;    // higher first
    std::string camera;  // empty: the scene's first camera
    // MAgArRO's cost prediction made before the first pixel (CPU seconds; 0: none), kept with the
    // project so its error can be shown afterwards.
    double predicted_cpu_seconds = 0;
    // MAgArRO: "uniform" tiles of `workunit` pixels, or "magarro": a provider runs an analysis
    // unit, the server's Analyst partitions the frame from it and the tasks are auctioned.
    std::string partition = "uniform";
    std::string optimization = "none";  // none, very-small, small, normal, big, very-big
    // The Analyst's finish-time prediction for the providers online when it planned (seconds
    // from the plan to the last task; 0: none) and how many there were.
    double predicted_wall_seconds = 0;
    int predicted_providers = 0;
};

json to_json(const ProjectSettings& s);
// Missing fields keep their defaults; wrong types or out-of-range values are errors naming the
// field ("settings.width: must be between 1 and 16384").
Result<ProjectSettings> project_settings_from_json(const json& j);

// A scene as uploaded: the entry file and every file it needs, by relative path and hash.
struct SceneManifest {
    std::string entry;                         // e.g. "scene.gltf"
    std::map<std::string, std::string> files;  // relative path -> sha256 (includes entry)
};

json to_json(const SceneManifest& m);
// Validates paths (relative, no "..", no absolute, no backslashes) and hashes.
Result<SceneManifest> scene_manifest_from_json(const json& j);

// A work unit as handed to a provider.
struct WorkAssignment {
    int64_t unit_id = 0;
    std::string project_id;
    std::string lease;
    int64_t deadline_ms = 0;  // server clock, informational
    int lease_seconds = 0;    // how long the lease lasts without a heartbeat
    std::string manifest_hash;
    SceneManifest manifest;
    ProjectSettings settings;  // render parameters (per unit; the optimizer may change them)
    int frame = 0;
    Region region;  // pixels to render
    // "render", or "analysis": render `region` of the (reduced) frame in `settings` and upload the
    // per-pixel cost image (R = microseconds of CPU, G = rays, B = variance) instead of colour.
    std::string kind = "render";
    // MAgArRO: the rules' inputs for this task, so an agent with its own rule base can tune it:
    // {"complexity", "size", "level", "light_samples", "max_depth" (the user's), "band" (its blend
    // band in pixels: an agent changes only tasks with one)}; null if none.
    json tuning;
};

json to_json(const WorkAssignment& w);
Result<WorkAssignment> work_assignment_from_json(const json& j);

json to_json(const Region& r);
Result<Region> region_from_json(const json& j, const std::string& where);

// Parses text as JSON; errors name `where` and the parser's position.
Result<json> parse_json(const std::string& text, const std::string& where);

// Float tiles on the wire: little-endian float32 RGB, row-major, top row first.
std::string encode_tile(const Image& tile);
Result<Image> decode_tile(const std::string& bytes, int width, int height);

}  // namespace yafrid
