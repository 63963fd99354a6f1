// JSON codecs of the wire types.
#include "grid/wire.h"

#include <cmath>
#include <cstring>

namespace yafrid {

namespace {

// Reads an optional integer field within [lo, hi].
template <typename T>
Status read_int(const json& j, const char* name, T* out, long long lo, long long hi,
                const std::string& where) {
    if (!j.contains(name)) return {};
    const json& v = j.at(name);
    if (!v.is_number_integer()) {
        return make_error(ErrorCode::kInvalidArgument, "{}.{}: expected an integer", where, name);
    }
    long long x = v.get<long long>();
    if (x < lo || x > hi) {
        return make_error(ErrorCode::kInvalidArgument, "{}.{}: must be between {} and {} (got {})",
                          where, name, lo, hi, x);
    }
    *out = static_cast<T>(x);
    return {};
}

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

bool is_hex64(const std::string& s) {
    if (s.size() != 64) return false;
    for (char c : s)
        if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    return true;
}

}  // namespace

json to_json(const ProjectSettings& s) {
    return json{{"width", s.width},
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
                {"predicted_providers", s.predicted_providers}};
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
    YAFRID_TRY(read_int(j, "width", &s.width, 1, 16384, where));
    YAFRID_TRY(read_int(j, "height", &s.height, 1, 16384, where));
    YAFRID_TRY(read_int(j, "spp", &s.spp, 1, 1 << 20, where));
    YAFRID_TRY(read_int(j, "light_samples", &s.light_samples, 0, 1024, where));
    YAFRID_TRY(read_int(j, "max_depth", &s.max_depth, 0, 1024, where));
    YAFRID_TRY(read_int(j, "seed", &s.seed, 0, 0xffffffffLL, where));
    YAFRID_TRY(read_int(j, "frame_first", &s.frame_first, 0, 1 << 24, where));
    YAFRID_TRY(read_int(j, "frame_last", &s.frame_last, 0, 1 << 24, where));
    YAFRID_TRY(read_int(j, "workunit", &s.workunit, 0, 16384, where));
    YAFRID_TRY(read_int(j, "overlap", &s.overlap, 0, 1024, where));
    YAFRID_TRY(read_int(j, "priority", &s.priority, -1000000, 1000000, where));
    if (j.contains("fps")) {
        if (!j["fps"].is_number() || !(j["fps"].get<double>() > 0)) {
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.fps: expected a positive number");
        }
        s.fps = j["fps"].get<float>();
    }
    YAFRID_TRY(read_seconds(j, "predicted_cpu_seconds", &s.predicted_cpu_seconds));
    YAFRID_TRY(read_seconds(j, "predicted_wall_seconds", &s.predicted_wall_seconds));
    YAFRID_TRY(read_int(j, "predicted_providers", &s.predicted_providers, 0, 1 << 24, where));
    if (j.contains("partition")) {
        if (!j["partition"].is_string() ||
            (j["partition"] != "uniform" && j["partition"] != "magarro")) {
            return make_error(ErrorCode::kInvalidArgument,
                              "settings.partition: expected \"uniform\" or \"magarro\"");
        }
        s.partition = j["partition"].get<std::string>();
    }
    if (j.contains("optimization")) {
        static const char* kLevels[] = {"none", "very-small", "small", "normal", "big", "very-big"};
        const json& v = j["optimization"];
        bool known = false;
        for (const char* l : kLevels) known = known || (v.is_string() && v == l);
        if (!known) {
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
    if (j.contains("camera")) {
        if (!j["camera"].is_string()) {
            return make_error(ErrorCode::kInvalidArgument, "settings.camera: expected a string");
        }
        s.camera = j["camera"].get<std::string>();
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
    for (const json& v : j)
        if (!v.is_number_integer())
            return make_error(ErrorCode::kInvalidArgument, "{}: expected integers", where);
    Region r{j[0].get<int>(), j[1].get<int>(), j[2].get<int>(), j[3].get<int>()};
    if (r.x0 < 0 || r.y0 < 0 || r.empty()) {
        return make_error(ErrorCode::kInvalidArgument, "{}: empty or negative region", where);
    }
    return r;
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
                {"kind", w.kind},
                {"tuning", w.tuning}};
}

Result<WorkAssignment> work_assignment_from_json(const json& j) {
    try {
        WorkAssignment w;
        w.unit_id = j.at("unit_id").get<int64_t>();
        w.project_id = j.at("project_id").get<std::string>();
        w.lease = j.at("lease").get<std::string>();
        w.deadline_ms = j.at("deadline_ms").get<int64_t>();
        w.lease_seconds = j.at("lease_seconds").get<int>();
        w.manifest_hash = j.at("manifest_hash").get<std::string>();
        auto m = scene_manifest_from_json(j.at("scene"));
        if (!m.ok()) return m.error();
        w.manifest = std::move(m.value());
        auto s = project_settings_from_json(j.at("settings"));
        if (!s.ok()) return s.error();
        w.settings = *s;
        w.frame = j.at("frame").get<int>();
        auto r = region_from_json(j.at("region"), "region");
        if (!r.ok()) return r.error();
        w.region = *r;
        w.kind = j.value("kind", "render");
        if (w.kind != "render" && w.kind != "analysis")
            return make_error(ErrorCode::kParse, "work assignment: kind '{}' is unknown", w.kind);
        if (j.contains("tuning")) w.tuning = j["tuning"];
        return w;
    } catch (const json::exception& e) {
        return make_error(ErrorCode::kParse, "work assignment: {}", e.what());
    }
}

Result<json> parse_json(const std::string& text, const std::string& where) {
    try {
        return json::parse(text);
    } catch (const json::parse_error& e) {
        return make_error(ErrorCode::kParse, "{}: malformed JSON: {}", where, e.what());
    }
}

std::string encode_tile(const Image& tile) {
    static_assert(sizeof(Rgb) == 12, "Rgb must be three packed floats");
    std::string out(tile.pixels().size() * sizeof(Rgb), '\0');
    std::memcpy(out.data(), tile.pixels().data(), out.size());  // x86-64 is little-endian
    return out;
}

Result<Image> decode_tile(const std::string& bytes, int width, int height) {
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

}  // namespace yafrid
