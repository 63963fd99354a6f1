// JSON codecs of the wire types.
#include "grid/wire.h"

#include <cmath>
#include <cstring>

#include "grid/field_reader.h"
#include "util/hash.h"
#include "util/parse.h"

namespace yafrid {

namespace {

bool safe_relative_path(const std::string& p) {
    if (p.empty() || p.front() == '/' || p.find('\\') != std::string::npos ||
        p.find('\0') != std::string::npos)
        return false;
    size_t start = 0;
    while (start <= p.size()) {
        size_t end = p.find('/', start);
        if (end == std::string::npos) end = p.size();
        std::string part = p.substr(start, end - start);
        if (part.empty() || part == "." || part == "..") return false;
        start = end + 1;
    }
    return true;
}

// MAgArRO's optimization levels as the wire names them.
bool is_level(const std::string& s) {
    static const char* kLevels[] = {"none", "very-small", "small", "normal", "big", "very-big"};
    for (const char* l : kLevels)
        if (s == l) return true;
    return false;
}

bool is_hex64(const std::string& s) {
    if (s.size() != 64) return false;
    for (char c : s)
        if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    return true;
}

}  // namespace

json to_json(const ProjectSettings& s) {
    json j{{"width", s.width},
           {"height", s.height},
           {"spp", s.spp},
           {"light_samples", s.light_samples},
           {"max_depth", s.max_depth},
           {"seed", s.seed},
           {"frame_first", s.frame_first},
           {"frame_last", s.frame_last},
           {"fps", s.fps},
           {"workunit", s.workunit},
           {"overlap", s.overlap},
           {"priority", s.priority},
           {"camera", s.camera},
           {"predicted_cpu_seconds", s.predicted_cpu_seconds},
           {"partition", s.partition},
           {"optimization", s.optimization},
           {"predicted_wall_seconds", s.predicted_wall_seconds},
           {"predicted_providers", s.predicted_providers},
           {"photons", s.photons},
           {"photon_radius", s.photon_radius},
           {"pixel_filter", pixel_filter_name(s.pixel_filter)},
           {"edge_sums", s.edge_sums},
           {"quote", s.quote},
           {"deadline_seconds", s.deadline_seconds}};
    if (s.requested_spp > 0) {
        j["requested_spp"] = s.requested_spp;
        j["requested_optimization"] = s.requested_optimization;
        j["plan_seconds"] = s.plan_seconds;
        j["replans"] = s.replans;
        j["replan_finish_seconds"] = s.replan_finish_seconds;
    }
    if (!s.quotes.empty()) {
        json quotes = json::array();
        for (const LevelQuote& q : s.quotes)
            quotes.push_back({{"level", q.level},
                              {"predicted_cpu_seconds", q.predicted_cpu_seconds},
                              {"predicted_wall_seconds", q.predicted_wall_seconds},
                              {"tasks", q.tasks}});
        j["quotes"] = std::move(quotes);
    }
    if (s.view) {
        auto v3 = [](const Vec3f& v) { return json::array({v.x, v.y, v.z}); };
        j["view"] = {{"from", v3(s.view->from)},
                     {"at", v3(s.view->at)},
                     {"up", v3(s.view->up)},
                     {"fov", s.view->fov_degrees}};
    }
    return j;
}

namespace {
// A non-negative, finite number of seconds, if present.
Status read_seconds(const json& j, const char* name, double* out) {
    if (!j.contains(name)) return {};
    const json& v = j[name];
    if (!v.is_number() || !(v.get<double>() >= 0) || !std::isfinite(v.get<double>())) {
        return make_error(ErrorCode::kInvalidArgument,
                          "settings.{}: expected a non-negative number", name);
    }
    *out = v.get<double>();
    return {};
}
}  // namespace

Result<ProjectSettings> project_settings_from_json(const json& j) {
    const std::string where = "settings";
    if (!j.is_object())
        return make_error(ErrorCode::kInvalidArgument, "settings: expected an object");
    ProjectSettings s;
    FieldReader r(j, where);
    YAFRID_TRY(r.integer("width", &s.width, 1, 16384, false));
    YAFRID_TRY(r.integer("height", &s.height, 1, 16384, false));
    YAFRID_TRY(r.integer("spp", &s.spp, 1, 1 << 20, false));
    YAFRID_TRY(r.integer("light_samples", &s.light_samples, 0, 1024, false));
    YAFRID_TRY(r.integer("max_depth", &s.max_depth, 0, 1024, false));
    YAFRID_TRY(r.integer("seed", &s.seed, 0, 0xffffffffLL, false));
    YAFRID_TRY(r.integer("frame_first", &s.frame_first, 0, 1 << 24, false));
    YAFRID_TRY(r.integer("frame_last", &s.frame_last, 0, 1 << 24, false));
    YAFRID_TRY(r.integer("workunit", &s.workunit, 0, 16384, false));
    YAFRID_TRY(r.integer("overlap", &s.overlap, 0, 1024, false));
    YAFRID_TRY(r.integer("priority", &s.priority, -1000000, 1000000, false));
    if (j.contains("fps")) {
        // Read as a double and bounded first: a double beyond float's range converts to UB.
        double fps = 0;
        YAFRID_TRY(r.number("fps", &fps, 0, 1000, true));
        if (!(fps > 0))
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.fps: expected a positive number");
        s.fps = float(fps);
    }
    YAFRID_TRY(read_seconds(j, "predicted_cpu_seconds", &s.predicted_cpu_seconds));
    YAFRID_TRY(read_seconds(j, "predicted_wall_seconds", &s.predicted_wall_seconds));
    YAFRID_TRY(r.integer("predicted_providers", &s.predicted_providers, 0, 1 << 24, false));
    YAFRID_TRY(r.integer("photons", &s.photons, 0, 100'000'000, false));
    YAFRID_TRY(read_seconds(j, "photon_radius", &s.photon_radius));  // finite, non-negative
    if (j.contains("pixel_filter")) {
        const json& v = j["pixel_filter"];
        std::optional<PixelFilter> f;
        if (v.is_string()) f = parse_pixel_filter(v.get<std::string>());
        if (!f)
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.pixel_filter: expected \"splat\" or \"importance\"");
        s.pixel_filter = *f;
    }
    std::optional<bool> edge_sums;
    YAFRID_TRY(r.boolean("edge_sums", &edge_sums, false));
    s.edge_sums = edge_sums.value_or(true);
    if (j.contains("partition")) {
        if (!j["partition"].is_string() ||
            (j["partition"] != "uniform" && j["partition"] != "magarro")) {
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.partition: expected \"uniform\" or \"magarro\"");
        }
        s.partition = j["partition"].get<std::string>();
    }
    if (j.contains("optimization")) {
        const json& v = j["optimization"];
        if (!v.is_string() || !is_level(v.get<std::string>())) {
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.optimization: expected none, very-small, small, normal, "
                              "big or very-big");
        }
        s.optimization = v.get<std::string>();
        if (s.optimization != "none" && s.partition != "magarro") {
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.optimization {} needs settings.partition \"magarro\"",
                              s.optimization);
        }
    }
    YAFRID_TRY(r.number("deadline_seconds", &s.deadline_seconds, 0, 1e9, false));
    if (s.deadline_seconds > 0 && s.partition != "magarro")
        return make_error(ErrorCode::kInvalidArgument,
                          "settings.deadline_seconds needs settings.partition \"magarro\" (MAgArRO "
                          "plans the render to the deadline)");
    YAFRID_TRY(r.integer("requested_spp", &s.requested_spp, 0, 1 << 20, false));
    if (r.has("requested_optimization")) {
        const json& v = j["requested_optimization"];
        if (!v.is_string() || !is_level(v.get<std::string>()))
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.requested_optimization: expected an optimization level");
        s.requested_optimization = v.get<std::string>();
    }
    YAFRID_TRY(read_seconds(j, "plan_seconds", &s.plan_seconds));
    YAFRID_TRY(r.integer("replans", &s.replans, 0, 1 << 30, false));
    YAFRID_TRY(read_seconds(j, "replan_finish_seconds", &s.replan_finish_seconds));
    std::optional<bool> quote;
    YAFRID_TRY(r.boolean("quote", &quote, false));
    s.quote = quote.value_or(false);
    if (s.quote && s.partition != "magarro")
        return make_error(ErrorCode::kInvalidArgument,
                          "settings.quote needs settings.partition \"magarro\" (the quote is "
                          "MAgArRO's prediction from its analysis unit)");
    if (j.contains("quotes")) {
        const json& qs = j["quotes"];
        if (!qs.is_array() || qs.size() > 6)
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.quotes: expected an array of at most 6 levels");
        for (size_t i = 0; i < qs.size(); ++i) {
            FieldReader qr(qs[i], fmt::format("settings.quotes[{}]", i));
            YAFRID_TRY(qr.object());
            LevelQuote q;
            YAFRID_TRY(qr.string("level", &q.level, 32, true));
            if (!is_level(q.level))
                return make_error(ErrorCode::kInvalidArgument,
                                  "settings.quotes[{}].level: '{}' is not an optimization level", i,
                                  q.level);
            YAFRID_TRY(qr.number("predicted_cpu_seconds", &q.predicted_cpu_seconds, 0, 1e15, true));
            YAFRID_TRY(
                qr.number("predicted_wall_seconds", &q.predicted_wall_seconds, 0, 1e15, true));
            YAFRID_TRY(qr.integer("tasks", &q.tasks, 0, 1 << 24, true));
            s.quotes.push_back(std::move(q));
        }
    }
    if (j.contains("camera")) {
        if (!j["camera"].is_string()) {
            return make_error(ErrorCode::kInvalidArgument, "settings.camera: expected a string");
        }
        s.camera = j["camera"].get<std::string>();
    }
    if (j.contains("view")) {
        const json& v = j["view"];
        if (!v.is_object())
            return make_error(ErrorCode::kInvalidArgument, "settings.view: expected an object");
        CameraView view;
        auto point = [&](const char* key, Vec3f* out, bool required) -> Status {
            if (!v.contains(key)) {
                if (!required) return {};
                return make_error(ErrorCode::kInvalidArgument, "settings.view.{}: missing", key);
            }
            const json& a = v[key];
            bool ok = a.is_array() && a.size() == 3;
            for (size_t i = 0; ok && i < 3; ++i) ok = a[i].is_number();
            if (!ok)
                return make_error(ErrorCode::kInvalidArgument,
                                  "settings.view.{}: expected 3 numbers", key);
            for (int i = 0; i < 3; ++i) {
                double d = a[size_t(i)].get<double>();
                if (!(std::abs(d) <= 1e30))
                    return make_error(ErrorCode::kInvalidArgument,
                                      "settings.view.{}: coordinates must be finite", key);
                (*out)[i] = float(d);
            }
            return {};
        };
        YAFRID_TRY(point("from", &view.from, true));
        YAFRID_TRY(point("at", &view.at, true));
        YAFRID_TRY(point("up", &view.up, false));
        if (v.contains("fov")) {
            if (!v["fov"].is_number() || !(std::abs(v["fov"].get<double>()) < 1e30))
                return make_error(ErrorCode::kInvalidArgument,
                                  "settings.view.fov: expected a number of degrees");
            view.fov_degrees = float(v["fov"].get<double>());
        }
        if (auto st = validate_view(view); !st.ok())
            return make_error(ErrorCode::kInvalidArgument, "settings.{}", st.error().message);
        if (!s.camera.empty())
            return make_error(ErrorCode::kInvalidArgument,
                              "settings: give either a camera or a view, not both");
        s.view = view;
    }
    if (s.frame_last < s.frame_first) {
        return make_error(ErrorCode::kInvalidArgument,
                          "settings.frame_last ({}) is before settings.frame_first ({})",
                          s.frame_last, s.frame_first);
    }
    if (s.frame_last - s.frame_first >= 100000) {
        return make_error(ErrorCode::kInvalidArgument, "settings: at most 100000 frames");
    }
    if (s.workunit > 0 && s.workunit < 8) {
        return make_error(ErrorCode::kInvalidArgument,
                          "settings.workunit: tiles must be at least 8 pixels (or 0 for frames)");
    }
    return s;
}

json to_json(const SceneManifest& m) { return json{{"entry", m.entry}, {"files", m.files}}; }

Result<SceneManifest> scene_manifest_from_json(const json& j) {
    if (!j.is_object() || !j.contains("entry") || !j["entry"].is_string() || !j.contains("files") ||
        !j["files"].is_object()) {
        return make_error(
            ErrorCode::kInvalidArgument,
            "scene: expected {{\"entry\": \"file\", \"files\": {{\"path\": \"sha256\"}}}}");
    }
    SceneManifest m;
    m.entry = j["entry"].get<std::string>();
    for (auto it = j["files"].begin(); it != j["files"].end(); ++it) {
        if (!safe_relative_path(it.key())) {
            return make_error(ErrorCode::kInvalidArgument,
                              "scene.files: '{}' is not a plain relative path", it.key());
        }
        if (!it.value().is_string() || !is_hex64(it.value().get<std::string>())) {
            return make_error(ErrorCode::kInvalidArgument,
                              "scene.files['{}']: expected a SHA-256 hash (64 hex digits)",
                              it.key());
        }
        m.files[it.key()] = it.value().get<std::string>();
    }
    if (!m.files.count(m.entry)) {
        return make_error(ErrorCode::kInvalidArgument, "scene.entry '{}' is not among scene.files",
                          m.entry);
    }
    if (m.files.size() > 10000) {
        return make_error(ErrorCode::kInvalidArgument, "scene: at most 10000 files");
    }
    return m;
}

json to_json(const Region& r) { return json::array({r.x0, r.y0, r.x1, r.y1}); }

Result<Region> region_from_json(const json& j, const std::string& where) {
    if (!j.is_array() || j.size() != 4) {
        return make_error(ErrorCode::kInvalidArgument, "{}: expected [x0, y0, x1, y1]", where);
    }
    constexpr int64_t kMaxCoordinate = int64_t(1) << 24;  // frames are at most 16384 wide
    for (const json& v : j)
        if (!v.is_number_integer() || (v.is_number_unsigned() && v.get<uint64_t>() > 1u << 24) ||
            v.get<int64_t>() < 0 || v.get<int64_t>() > kMaxCoordinate)
            return make_error(ErrorCode::kInvalidArgument, "{}: expected integers from 0 to {}",
                              where, kMaxCoordinate);
    Region r{j[0].get<int>(), j[1].get<int>(), j[2].get<int>(), j[3].get<int>()};
    if (r.x0 < 0 || r.y0 < 0 || r.empty()) {
        return make_error(ErrorCode::kInvalidArgument, "{}: empty or negative region", where);
    }
    return r;
}

namespace {

constexpr int kMaxParam = 1024;   // light samples, depth
constexpr int kMaxSpp = 1 << 20;  // as a project's
constexpr int64_t kMaxId = int64_t(1) << 53;

json tuning_json(const TaskTuning& t) {
    return json{{"level", t.level},
                {"complexity", t.complexity},
                {"size", t.size},
                {"neighbours", t.neighbours},
                {"user_light_samples", t.user_light_samples},
                {"user_max_depth", t.user_max_depth},
                {"band", t.band},
                {"rays_per_path", t.rays_per_path},
                {"predicted_cpu_seconds", t.predicted_cpu_seconds}};
}

Result<TaskTuning> tuning_from_json(const json& j, const std::string& where) {
    FieldReader r(j, where);
    YAFRID_TRY(r.object());
    TaskTuning t;
    YAFRID_TRY(r.string("level", &t.level, 32, true));
    if (!is_level(t.level))
        return make_error(ErrorCode::kInvalidArgument,
                          "{}.level: '{}' is not an optimization level", where, t.level);
    YAFRID_TRY(r.number("complexity", &t.complexity, 0, 1, true));
    YAFRID_TRY(r.number("size", &t.size, 0, 1, true));
    YAFRID_TRY(r.number("neighbours", &t.neighbours, 0, 1, false));
    YAFRID_TRY(r.integer("user_light_samples", &t.user_light_samples, 0, kMaxParam, true));
    YAFRID_TRY(r.integer("user_max_depth", &t.user_max_depth, 0, kMaxParam, true));
    YAFRID_TRY(r.integer("band", &t.band, 0, 16384, false));
    YAFRID_TRY(r.number("rays_per_path", &t.rays_per_path, 0, 1e9, false));
    YAFRID_TRY(r.number("predicted_cpu_seconds", &t.predicted_cpu_seconds, 0, 1e12, false));
    return t;
}

}  // namespace

const char* work_kind_name(WorkKind k) {
    switch (k) {
        case WorkKind::kAnalysis:
            return "analysis";
        case WorkKind::kPhotons:
            return "photons";
        case WorkKind::kRender:
            break;
    }
    return "render";
}

std::optional<WorkKind> parse_work_kind(const std::string& s) {
    if (s == "render") return WorkKind::kRender;
    if (s == "analysis") return WorkKind::kAnalysis;
    if (s == "photons") return WorkKind::kPhotons;
    return std::nullopt;
}

bool operator==(const TaskTuning& a, const TaskTuning& b) {
    return tuning_json(a) == tuning_json(b);
}

json to_json(const UnitParams& p) {
    json j = json::object();
    if (p.light_samples) j["light_samples"] = *p.light_samples;
    if (p.max_depth) j["max_depth"] = *p.max_depth;
    if (p.spp) j["spp"] = *p.spp;
    if (p.tuning) j["tuning"] = tuning_json(*p.tuning);
    if (p.trace_ring) j["trace_ring"] = true;
    return j;
}

Result<UnitParams> unit_params_from_json(const json& j, const std::string& where) {
    FieldReader r(j, where);
    YAFRID_TRY(r.object());
    UnitParams p;
    YAFRID_TRY(r.integer("light_samples", &p.light_samples, 0, kMaxParam));
    YAFRID_TRY(r.integer("max_depth", &p.max_depth, 0, kMaxParam));
    YAFRID_TRY(r.integer("spp", &p.spp, 1, kMaxSpp));
    if (r.has("tuning") && !r.at("tuning").is_null()) {
        auto t = tuning_from_json(r.at("tuning"), r.where("tuning"));
        if (!t.ok()) return t.error();
        p.tuning = *t;
    }
    std::optional<bool> ring;
    YAFRID_TRY(r.boolean("trace_ring", &ring, false));
    p.trace_ring = ring.value_or(false);
    return p;
}

json to_json(const UsedParams& p) {
    return json{{"spp", p.spp},
                {"light_samples", p.light_samples},
                {"max_depth", p.max_depth},
                {"threads", p.threads}};
}

Result<UsedParams> used_params_from_json(const json& j, const std::string& where) {
    FieldReader r(j, where);
    YAFRID_TRY(r.object());
    UsedParams p;
    YAFRID_TRY(r.integer("spp", &p.spp, 1, 1 << 20, true));
    YAFRID_TRY(r.integer("light_samples", &p.light_samples, 0, kMaxParam, true));
    YAFRID_TRY(r.integer("max_depth", &p.max_depth, 0, kMaxParam, true));
    YAFRID_TRY(r.integer("threads", &p.threads, 0, 1 << 16, false));
    return p;
}

json to_json(const ProviderRegistration& r) {
    return json{{"name", r.name},
                {"threads", r.threads},
                {"speed", r.speed},
                {"bids", r.bids},
                {"build", r.build}};
}

Result<ProviderRegistration> provider_registration_from_json(const json& j) {
    FieldReader r(j, "provider");
    YAFRID_TRY(r.object());
    ProviderRegistration p;
    YAFRID_TRY(r.string("name", &p.name, 128, false));
    YAFRID_TRY(r.string("build", &p.build, 128, false));
    YAFRID_TRY(r.integer("threads", &p.threads, 0, 1 << 16, false));
    YAFRID_TRY(r.number("speed", &p.speed, 0, 1e9, false));
    std::optional<bool> bids;
    YAFRID_TRY(r.boolean("bids", &bids, false));
    p.bids = bids.value_or(false);
    return p;
}

json to_json(const Heartbeat& h) {
    json j = {{"speed", h.speed}};
    if (h.unit_id) {
        j["unit_id"] = *h.unit_id;
        j["lease"] = h.lease;
    }
    return j;
}

Result<Heartbeat> heartbeat_from_json(const json& j) {
    FieldReader r(j, "heartbeat");
    YAFRID_TRY(r.object());
    Heartbeat h;
    YAFRID_TRY(r.number("speed", &h.speed, 0, 1e9, false));
    if (r.has("unit_id") || r.has("lease")) {
        int64_t unit = 0;
        YAFRID_TRY(r.integer("unit_id", &unit, 1, kMaxId, true));
        YAFRID_TRY(r.string("lease", &h.lease, 256, true));
        h.unit_id = unit;
    }
    return h;
}

json to_json(const CallForProposals& c) {
    json tasks = json::array();
    for (const OfferedTask& t : c.tasks)
        tasks.push_back({{"unit_id", t.unit_id},
                         {"project_id", t.project_id},
                         {"work", t.work},
                         {"pixels", t.pixels},
                         {"params", to_json(t.params)}});
    return json{{"round", c.round},
                {"deadline_ms", c.deadline_ms},
                {"window_ms", c.window_ms},
                {"tasks", tasks},
                {"awards", c.awards}};
}

Result<CallForProposals> call_for_proposals_from_json(const json& j) {
    FieldReader r(j, "call for proposals");
    YAFRID_TRY(r.object());
    CallForProposals c;
    YAFRID_TRY(r.integer("round", &c.round, 1, kMaxId, true));
    YAFRID_TRY(r.integer("deadline_ms", &c.deadline_ms, 0, INT64_MAX, false));
    YAFRID_TRY(r.integer("window_ms", &c.window_ms, 0, INT64_MAX, false));
    if (!r.has("tasks") || !r.at("tasks").is_array())
        return make_error(ErrorCode::kInvalidArgument,
                          "call for proposals.tasks: expected an array");
    for (size_t i = 0; i < r.at("tasks").size(); ++i) {
        std::string where = fmt::format("call for proposals.tasks[{}]", i);
        FieldReader t(r.at("tasks")[i], where);
        YAFRID_TRY(t.object());
        OfferedTask o;
        YAFRID_TRY(t.integer("unit_id", &o.unit_id, 1, kMaxId, true));
        YAFRID_TRY(t.string("project_id", &o.project_id, 256, true));
        YAFRID_TRY(t.number("work", &o.work, 0, 1e15, true));
        YAFRID_TRY(t.integer("pixels", &o.pixels, 0, INT32_MAX, false));
        if (t.has("params")) {
            auto p = unit_params_from_json(t.at("params"), where + ".params");
            if (!p.ok()) return p.error();
            o.params = *p;
        }
        c.tasks.push_back(std::move(o));
    }
    if (r.has("awards")) {
        if (!r.at("awards").is_array())
            return make_error(ErrorCode::kInvalidArgument,
                              "call for proposals.awards: expected an array of unit ids");
        for (const json& a : r.at("awards")) {
            if (!a.is_number_integer())
                return make_error(ErrorCode::kInvalidArgument,
                                  "call for proposals.awards: expected unit ids");
            c.awards.push_back(a.get<int64_t>());
        }
    }
    return c;
}

json to_json(const BidSet& b) {
    json bids = json::array();
    for (const Bid& x : b.bids)
        bids.push_back({{"unit_id", x.unit_id}, {"duration_s", x.duration_s}});
    return {{"round", b.round}, {"ready_s", b.ready_s}, {"bids", bids}};
}

Result<BidSet> bid_set_from_json(const json& j, const std::string& agent) {
    FieldReader r(j, "bids");
    YAFRID_TRY(r.object());
    BidSet b;
    b.agent = agent;
    YAFRID_TRY(r.integer("round", &b.round, 1, kMaxId, true));
    YAFRID_TRY(r.number("ready_s", &b.ready_s, 0, 1e12, false));
    if (!r.has("bids")) return b;
    if (!r.at("bids").is_array() || r.at("bids").size() > 100000)
        return make_error(ErrorCode::kInvalidArgument,
                          "bids.bids: expected an array of at most 100000 {{\"unit_id\", "
                          "\"duration_s\"}}");
    for (size_t i = 0; i < r.at("bids").size(); ++i) {
        FieldReader x(r.at("bids")[i], fmt::format("bids[{}]", i));
        YAFRID_TRY(x.object());
        Bid bid;
        YAFRID_TRY(x.integer("unit_id", &bid.unit_id, 1, kMaxId, true));
        YAFRID_TRY(x.number("duration_s", &bid.duration_s, 0, 1e12, true));
        b.bids.push_back(bid);
    }
    return b;
}

json to_json(const WorkAssignment& w) {
    return json{{"unit_id", w.unit_id},
                {"project_id", w.project_id},
                {"lease", w.lease},
                {"deadline_ms", w.deadline_ms},
                {"lease_seconds", w.lease_seconds},
                {"manifest_hash", w.manifest_hash},
                {"scene", to_json(w.manifest)},
                {"settings", to_json(w.settings)},
                {"frame", w.frame},
                {"region", to_json(w.region)},
                {"kind", work_kind_name(w.kind)},
                {"tuning", w.tuning ? tuning_json(*w.tuning) : json()},
                {"photon_map", w.photon_map},
                {"edge_sums", w.edge_sums}};
}

Result<WorkAssignment> work_assignment_from_json(const json& j) {
    try {
        // The server's answer, read as strictly as a request: a number out of range must not
        // reach a conversion (a double beyond int64 converts to UB).
        WorkAssignment w;
        FieldReader r(j, "work assignment");
        YAFRID_TRY(r.object());
        YAFRID_TRY(r.integer("unit_id", &w.unit_id, 1, INT64_MAX, true));
        YAFRID_TRY(r.string("project_id", &w.project_id, 256, true));
        YAFRID_TRY(r.string("lease", &w.lease, 256, true));
        YAFRID_TRY(r.integer("deadline_ms", &w.deadline_ms, 0, INT64_MAX, true));
        YAFRID_TRY(r.integer("lease_seconds", &w.lease_seconds, 0, 86400 * 365, true));
        YAFRID_TRY(r.string("manifest_hash", &w.manifest_hash, 64, true));
        auto m = scene_manifest_from_json(j.at("scene"));
        if (!m.ok()) return m.error();
        w.manifest = std::move(m.value());
        auto s = project_settings_from_json(j.at("settings"));
        if (!s.ok()) return s.error();
        w.settings = *s;
        YAFRID_TRY(r.integer("frame", &w.frame, 0, 1 << 24, true));
        auto region = region_from_json(j.at("region"), "region");
        if (!region.ok()) return region.error();
        w.region = *region;
        std::string kind;
        YAFRID_TRY(r.string("kind", &kind, 64, true));
        auto k = parse_work_kind(kind);
        if (!k) return make_error(ErrorCode::kParse, "work assignment: kind '{}' is unknown", kind);
        w.kind = *k;
        if (j.contains("tuning") && !j["tuning"].is_null()) {
            auto t = tuning_from_json(j["tuning"], "work assignment.tuning");
            if (!t.ok()) return t.error();
            w.tuning = *t;
        }
        YAFRID_TRY(r.string("photon_map", &w.photon_map, 64, false));
        if (!w.photon_map.empty() && !is_sha256_hex(w.photon_map))
            return make_error(ErrorCode::kParse,
                              "work assignment.photon_map: expected a SHA-256 (64 lower-case hex "
                              "digits)");
        std::optional<bool> edge_sums;
        YAFRID_TRY(r.boolean("edge_sums", &edge_sums, false));
        w.edge_sums = edge_sums.value_or(false);
        return w;
    } catch (const json::exception& e) {
        return make_error(ErrorCode::kParse, "work assignment: {}", e.what());
    }
}

Result<json> parse_json(const std::string& text, const std::string& where) {
    constexpr int kMaxDepth = 64;  // ours nest 4 deep; the parser and its tree's destructor recurse
    if (int depth = json_nesting_depth(text); depth > kMaxDepth)
        return make_error(ErrorCode::kParse, "{}: JSON nested {} levels deep (at most {})", where,
                          depth, kMaxDepth);
    try {
        return json::parse(text);
    } catch (const json::exception& e) {  // a syntax error, or a number out of range
        return make_error(ErrorCode::kParse, "{}: malformed JSON: {}", where, e.what());
    }
}

std::string encode_tile(const Image& tile) {
    static_assert(sizeof(Rgb) == 12, "Rgb must be three packed floats");
    std::string out(tile.pixels().size() * sizeof(Rgb), '\0');
    std::memcpy(out.data(), tile.pixels().data(), out.size());  // x86-64 is little-endian
    return out;
}

Result<Image> decode_tile(std::string_view bytes, int width, int height) {
    size_t expected = size_t(width) * size_t(height) * sizeof(Rgb);
    if (bytes.size() != expected) {
        return make_error(ErrorCode::kInvalidArgument,
                          "tile: {} bytes, but a {}x{} RGB float tile has {}", bytes.size(), width,
                          height, expected);
    }
    Image img(width, height);
    std::memcpy(img.pixels().data(), bytes.data(), expected);
    return img;
}

bool hands_in_edge_sums(const ProjectSettings& s, const Region& region, const Region& core,
                        const UnitParams& params) {
    return s.edge_sums && s.pixel_filter == PixelFilter::kSplat && !params.trace_ring &&
           region == core && !(region == Region{0, 0, s.width, s.height});
}

std::string encode_tile_result(const Image& tile, const EdgeSums* edges) {
    std::string out = encode_tile(tile);
    if (edges) out += encode_edge_sums(*edges);
    return out;
}

Result<TileResult> decode_tile_result(const std::string& bytes, const Region& region,
                                      int frame_width, int frame_height, bool edge_sums) {
    if (!edge_sums) {
        auto pixels = decode_tile(bytes, region.width(), region.height());
        if (!pixels.ok()) return pixels.error();
        return TileResult{std::move(pixels.value()), {}};
    }
    const size_t pixel_bytes = size_t(region.area()) * sizeof(Rgb);
    if (bytes.size() < pixel_bytes)
        return make_error(ErrorCode::kInvalidArgument,
                          "tile: {} bytes, but a {}x{} tile's pixels alone are {} (then its edge "
                          "sums)",
                          bytes.size(), region.width(), region.height(), pixel_bytes);
    const std::string_view all(bytes);
    auto pixels = decode_tile(all.substr(0, pixel_bytes), region.width(), region.height());
    if (!pixels.ok()) return pixels.error();
    auto edges = decode_edge_sums(all.substr(pixel_bytes), region, frame_width, frame_height);
    if (!edges.ok())
        return edges.error().with_context(
            fmt::format("tile {} (after its {} bytes of pixels)", region.to_string(), pixel_bytes));
    return TileResult{std::move(pixels.value()), std::move(edges.value())};
}

}  // namespace yafrid
