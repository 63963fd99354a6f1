// Wire types shared by the server, the providers and the CLI, with their JSON codecs. The JSON
// shapes are the ones docs/api.yaml describes.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/edge_sums.h"
#include "core/image.h"
#include "core/view.h"
#include "util/error.h"

namespace yafrid {

using json = nlohmann::json;

// What a client asks for when it submits a project.
// MAgArRO's quote for one optimization level: what the Analyst predicts its render would take, on
// the providers online when it planned, from the analysis unit alone.
struct LevelQuote {
    std::string level;                  // none, very-small, ... very-big
    double predicted_cpu_seconds = 0;   // every frame's tasks and photon passes
    double predicted_wall_seconds = 0;  // 0: no provider was online to predict it for
    int tasks = 0;                      // per frame
};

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
    int workunit = 128;              // tile size in pixels; 0 (or >= the frame) = whole frames
    int overlap = 0;                 // pixels each tile grows into its neighbours, for the blend
    int priority = 0;                // higher first
    std::string camera;              // empty: the scene's first camera; "#N": its Nth camera
    std::optional<CameraView> view;  // instead of a camera (--look-from, --look-at)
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
    // Caustics from a photon map (render/photon_map.h): photons per frame (0: none) and the
    // density estimate's radius in scene units (0: automatic).
    int photons = 0;
    double photon_radius = 0;
    // How samples become pixels: splatted into the 3 x 3 pixels around them (a ring of one pixel
    // around every unit is traced too), or importance sampled, each in its own pixel.
    PixelFilter pixel_filter = PixelFilter::kSplat;
    // Splatted tiles trace their own pixels only and hand in the sums of their samples' light at
    // their edges (core/edge_sums.h), which composition adds to their neighbours', instead of
    // tracing a ring of pixels around them too (hands_in_edge_sums). The same pixels either way;
    // false for projects from before edge sums.
    bool edge_sums = true;
    // Quote only (MAgArRO): the analysis unit runs, the Analyst predicts every optimization
    // level into `quotes`, nothing is rendered and the project ends in state "quoted".
    bool quote = false;
    std::vector<LevelQuote> quotes;  // set by the server
    // MAgArRO's deadline mode: seconds from submission (0: none). The Analyst chooses the level
    // and samples per pixel of the best image it predicts to finish by then on the providers
    // online, and writes them into optimization and spp; what the user asked for is kept in
    // requested_*, and plan_seconds is when it planned (seconds after submission).
    double deadline_seconds = 0;
    int requested_spp = 0;
    std::string requested_optimization;
    double plan_seconds = 0;
    // Re-plans of a deadline as providers came and went (the queued tasks' samples scaled to the
    // time left on the providers online), and the predicted finish after the last one (seconds
    // after submission).
    int replans = 0;
    double replan_finish_seconds = 0;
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

// What a work unit computes: pixels of the frame, MAgArRO's analysis (render `region` of the
// reduced frame and upload the per-pixel cost image: R = microseconds of CPU, G = rays,
// B = relative variance), or a frame's caustic photon map (render/photon_map.h: upload its bytes,
// which every render unit of the frame then downloads). An unknown kind on the wire is refused.
enum class WorkKind { kRender, kAnalysis, kPhotons };
const char* work_kind_name(WorkKind k);  // "render", "analysis", "photons"
std::optional<WorkKind> parse_work_kind(const std::string& s);

// MAgArRO: the fuzzy rules' inputs for a task and what the plan made of them, so that an agent
// with a rule base of its own can tune the task again and re-estimate its cost.
struct TaskTuning {
    std::string level = "none";  // the user's optimization level
    double complexity = 0.5;     // the task's complexity in the frame, [0, 1]
    double size = 0.5;           // its size in the frame, [0, 1]
    double neighbours = 0;       // its largest complexity difference to a neighbour, [0, 1]
    int user_light_samples = 1;  // the project's own parameters, before the rules
    int user_max_depth = 1;
    int band = 0;              // its blend band in pixels: an agent changes only tasks with one
    double rays_per_path = 0;  // measured by the analysis, for the cost model
    double predicted_cpu_seconds = 0;  // the Analyst's estimate at the planned parameters
};

// Declared before UnitParams, whose defaulted == needs it (clang insists).
bool operator==(const TaskTuning& a, const TaskTuning& b);

// A unit's planned render parameters: where set, they replace the project's.
struct UnitParams {
    std::optional<int> light_samples, max_depth;
    std::optional<int> spp;            // MAgArRO's samples where they are needed
    std::optional<TaskTuning> tuning;  // MAgArRO's tasks
    // A tile of a frame whose tiles are blended at seams (some have a band): it traces the ring
    // around it and hands in pixels, as every tile of such a frame must (hands_in_edge_sums).
    bool trace_ring = false;
    bool operator==(const UnitParams&) const = default;
};

json to_json(const UnitParams& p);
// Errors name `where` and the field ("units[3].light_samples: must be between 0 and 1024").
Result<UnitParams> unit_params_from_json(const json& j, const std::string& where);

// The parameters a provider rendered a unit with (statistics, and the check that an agent's own
// rules stayed within the plan).
struct UsedParams {
    int spp = 1, light_samples = 1, max_depth = 1, threads = 0;
};
json to_json(const UsedParams& p);
Result<UsedParams> used_params_from_json(const json& j, const std::string& where);

// What a provider reports with a result.
struct RenderReport {
    double render_seconds = 0;  // wall time of the render
    double cpu_seconds = 0;     // process CPU time of the render
    std::optional<UsedParams> used;
    // A render unit of a frame with photons: the SHA-256 of the photon map it used (the server
    // takes the tile only if that is the frame's map now).
    std::string photon_map;
};

// A provider's sign of life; with a unit and its lease it renews the lease.
struct Heartbeat {
    std::string provider_id;
    double speed = 0;  // benchmark Mpaths/s, 0: unchanged
    std::optional<int64_t> unit_id;
    std::string lease;
};
json to_json(const Heartbeat& h);  // without provider_id (it is in the path)
Result<Heartbeat> heartbeat_from_json(const json& j);

// A task offered in an auction: its estimated work (benchmark Mpaths) and its planned parameters.
struct OfferedTask {
    int64_t unit_id = 0;
    std::string project_id;
    double work = 0;
    int pixels = 0;
    UnitParams params;
};

// MAgArRO's call for proposals to one agent: the round's tasks it may bid for, and its awards.
struct CallForProposals {
    int64_t round = 0;
    int64_t deadline_ms = 0;  // server clock
    int64_t window_ms = 0;    // how long the round still waits for bids
    std::vector<OfferedTask> tasks;
    std::vector<int64_t> awards;  // the agent's awards not started yet
};
json to_json(const CallForProposals& c);
Result<CallForProposals> call_for_proposals_from_json(const json& j);

// An agent's offer for one task: how long it expects to take.
struct Bid {
    int64_t unit_id = 0;
    double duration_s = 0;
};

// An agent's answer to a call for proposals. ready_s is its backlog: when, from now, it could
// start a new task (the rest of its current task plus the tasks it has won but not started).
struct BidSet {
    std::string agent;  // not on the wire: the provider named by the request's path
    int64_t round = 0;
    double ready_s = 0;
    std::vector<Bid> bids;
};
json to_json(const BidSet& b);  // without the agent
Result<BidSet> bid_set_from_json(const json& j, const std::string& agent);

// A provider introducing itself to the Identifier.
struct ProviderRegistration {
    std::string name;  // empty: its id
    int threads = 0;
    double speed = 0;  // benchmark Mpaths/s (0: not measured yet)
    // It takes part in MAgArRO's auctions: it is on the blackboard from the start, so it never
    // takes an auctioned task as a provider that does not bid would.
    bool bids = false;
    // The engine build (version and a hash of the binary): results are compared for exact
    // validation only between providers of one build.
    std::string build;
};
json to_json(const ProviderRegistration& r);
Result<ProviderRegistration> provider_registration_from_json(const json& j);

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
    WorkKind kind = WorkKind::kRender;
    std::optional<TaskTuning> tuning;  // MAgArRO's tasks: the rules' inputs
    // A render unit of a frame with photons: the SHA-256 of the frame's photon map, made by its
    // photon unit (GET /api/v1/blobs/{hash}); empty otherwise.
    std::string photon_map;
    // The unit hands in edge sums with its pixels (hands_in_edge_sums, encode_tile_result).
    bool edge_sums = false;
};

json to_json(const WorkAssignment& w);
Result<WorkAssignment> work_assignment_from_json(const json& j);

json to_json(const Region& r);
Result<Region> region_from_json(const json& j, const std::string& where);

// Parses text as JSON; errors name `where` and the parser's position.
Result<json> parse_json(const std::string& text, const std::string& where);

// Float tiles on the wire: little-endian float32 RGB, row-major, top row first.
std::string encode_tile(const Image& tile);
Result<Image> decode_tile(std::string_view bytes, int width, int height);

// Whether a render unit of `region` (grown to `region` from `core` by a blend band, if any) in a
// frame of these settings traces its own pixels only and hands in edge sums with them: splatted,
// asked for by the project, no band of its own or in its frame (params.trace_ring), and not the
// whole frame (which has no neighbours to share edges with).
bool hands_in_edge_sums(const ProjectSettings& s, const Region& region, const Region& core,
                        const UnitParams& params);
// A render unit's result: its float pixels (encode_tile), then, for one with edge sums, those
// (encode_edge_sums). Decoding checks both against the unit's region in the frame.
std::string encode_tile_result(const Image& tile, const EdgeSums* edges);
Result<TileResult> decode_tile_result(const std::string& bytes, const Region& region,
                                      int frame_width, int frame_height, bool edge_sums);

}  // namespace yafrid
