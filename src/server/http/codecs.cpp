// JSON codecs of the server's types (see codecs.h).
#include "server/http/codecs.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "grid/field_reader.h"
#include "util/hash.h"
#include "util/parse.h"

namespace yafrid {

namespace {

constexpr size_t kMaxText = 64 * 1024;  // names, errors, leases

}  // namespace

json to_json(const UnitRecord& u) {
    return json{{"id", u.id},
                {"frame", u.frame},
                {"region", to_json(u.region)},
                {"core", to_json(u.core)},
                {"state", unit_state_name(u.state)},
                {"attempts", u.attempts},
                {"provider_id", u.provider_id},
                {"render_seconds", u.render_seconds},
                {"cpu_seconds", u.cpu_seconds},
                {"params", to_json(u.params)},
                {"used", u.used ? to_json(*u.used) : json()},
                {"error", u.error},
                {"kind", unit_kind_name(u.kind)},
                {"scheduling", scheduling_name(u.scheduling)},
                {"work", u.work},
                {"leased_ms", u.leased_ms},
                {"finished_ms", u.finished_ms}};
}

json to_json(const ProjectStatus& status) {
    const ProjectRecord& p = status.project;
    const UnitSummary& u = status.summary;
    json settings = json::parse(p.settings_json, nullptr, false);
    int64_t end = p.finished_ms ? p.finished_ms : status.now_ms;
    double wall = p.started_ms ? double(end - p.started_ms) / 1000.0 : 0.0;
    json frames = json::array();
    for (const FrameResult& r : status.results)
        frames.push_back({{"frame", r.frame}, {"exr", r.exr_hash}, {"png", r.png_hash}});
    // MAgArRO's analysis, until the Analyst has planned the render units.
    bool analyzing = u.has_analysis && !u.has_render && !is_final(p.state);
    json out{{"id", p.id},
             {"name", p.name},
             {"state", project_state_name(p.state)},
             {"phase", analyzing ? "analysis" : project_state_name(p.state)},
             {"priority", p.priority},
             {"group", p.group_id},
             {"error", p.error},
             {"settings", settings},
             {"created_ms", p.created_ms},
             {"started_ms", p.started_ms},
             {"finished_ms", p.finished_ms},
             {"units_total", u.total},
             {"units_done", u.done},
             {"units_leased", u.leased},
             {"units_pending", u.pending},
             {"cpu_seconds", u.cpu_seconds},
             {"wall_seconds", wall},
             {"speedup", wall > 0 ? u.cpu_seconds / wall : 0.0},
             {"analysis_seconds", u.analysis_seconds},
             {"analysis_cpu_seconds", u.analysis_cpu_seconds},
             {"photon_seconds", u.photon_seconds},
             {"render_wall_seconds",
              u.render_first_ms ? double(u.render_last_ms - u.render_first_ms) / 1000.0 : 0.0},
             {"results", frames}};
    if (!status.warnings.empty()) out["warnings"] = status.warnings;
    return out;
}

json to_json(const ProviderStatus& s) {
    const ProviderRecord& p = s.record;
    return json{{"id", p.id},
                {"name", p.name},
                {"state", s.state},
                {"threads", p.threads},
                {"speed", p.speed},
                {"units_done", p.units_done},
                {"units_failed", p.units_failed},
                {"cpu_seconds", p.cpu_seconds},
                {"last_seen_ms", p.last_seen_ms},
                {"build", p.build},
                {"trust", {{"agreed", p.agreed}, {"disagreed", p.disagreed}}},
                {"blocked", p.blocked},
                {"rendering",
                 s.unit_id ? json{{"unit_id", *s.unit_id}, {"project_id", s.project_id}} : json()}};
}

json to_json(const SystemStats& s) {
    return json{{"providers",
                 {{"total", s.providers_total},
                  {"online", s.providers_online},
                  {"busy", s.providers_busy},
                  {"idle", s.providers_online - s.providers_busy}}},
                {"projects",
                 {{"queued", s.projects_queued},
                  {"rendering", s.projects_rendering},
                  {"done", s.projects_done},
                  {"failed", s.projects_failed}}},
                {"queue", {{"units_queued", s.units_queued}, {"units_leased", s.units_leased}}},
                {"validation",
                 {{"units_checked", s.units_validated}, {"disagreements", s.validation_failures}}}};
}

json to_json(const StatsSample& s) {
    return json{{"t_ms", s.t_ms},
                {"providers_online", s.providers_online},
                {"providers_busy", s.providers_busy},
                {"projects_queued", s.projects_queued},
                {"projects_rendering", s.projects_rendering},
                {"units_queued", s.units_queued},
                {"units_leased", s.units_leased},
                {"units_done", s.units_done},
                {"lease_expiries", s.lease_expiries},
                {"validation_failures", s.validation_failures}};
}

json to_json(const Blackboard::Snapshot& b) {
    json agents = json::array();
    for (const auto& [agent, seen] : b.last_seen) {
        auto awards = b.awards.find(agent);
        agents.push_back(
            {{"id", agent},
             {"last_seen_ms", seen},
             {"awards", awards == b.awards.end() ? std::vector<int64_t>{} : awards->second},
             {"bid_in_round", std::find(b.round_bidders.begin(), b.round_bidders.end(), agent) !=
                                  b.round_bidders.end()}});
    }
    json round = nullptr;
    if (b.round) {
        json units = json::array();
        for (const AuctionTask& t : b.round->tasks) units.push_back(t.unit_id);
        round = {{"id", b.round->id}, {"deadline_ms", b.round->deadline_ms}, {"units", units}};
    }
    return json{{"agents", agents}, {"round", round}, {"open", b.open}};
}

Result<ProjectRequest> project_request_from_json(const json& j) {
    if (!j.is_object() || !j.contains("scene"))
        return make_error(ErrorCode::kInvalidArgument,
                          "expected {{\"name\", \"scene\": {{...}}, \"settings\": {{...}}}}");
    ProjectRequest r;
    YAFRID_TRY(FieldReader(j, "project").string("name", &r.name, 256, false));
    YAFRID_TRY(FieldReader(j, "project").string("group", &r.group_id, 64, false));
    auto manifest = scene_manifest_from_json(j["scene"]);
    if (!manifest.ok()) return manifest.error();
    r.scene = std::move(manifest.value());
    auto settings =
        project_settings_from_json(j.contains("settings") ? j["settings"] : json::object());
    if (!settings.ok()) return settings.error();
    r.settings = *settings;
    if (!j.contains("units")) return r;
    const json& plan = j["units"];
    if (!plan.is_array() || plan.empty() || plan.size() > 100000)
        return make_error(ErrorCode::kInvalidArgument, "units: expected 1 to 100000 tasks");
    for (size_t i = 0; i < plan.size(); ++i) {
        std::string where = fmt::format("units[{}]", i);
        const json& t = plan[i];
        if (!t.is_object() || !t.contains("core"))
            return make_error(ErrorCode::kInvalidArgument, "{}: expected {{\"core\", \"region\"}}",
                              where);
        ClientTask task;
        auto core = region_from_json(t["core"], where + ".core");
        if (!core.ok()) return core.error();
        auto region =
            region_from_json(t.contains("region") ? t["region"] : t["core"], where + ".region");
        if (!region.ok()) return region.error();
        task.core = *core;
        task.region = *region;
        FieldReader fields(t, where);
        YAFRID_TRY(fields.integer("light_samples", &task.light_samples, 0, 1024));
        YAFRID_TRY(fields.integer("max_depth", &task.max_depth, 0, 1024));
        r.plan.push_back(task);
    }
    return r;
}

Result<FailureReport> failure_report_from_json(const json& j) {
    if (!j.is_object())
        return make_error(ErrorCode::kInvalidArgument,
                          "expected {{\"lease\": string, \"error\": string}}");
    FailureReport f;
    FieldReader r(j, "failure");
    YAFRID_TRY(r.string("lease", &f.lease, 256, true));
    f.error = "unknown error";
    YAFRID_TRY(r.string("error", &f.error, kMaxText, false));
    return f;
}

json to_json(const UserRecord& u) {
    return {{"id", u.id},
            {"name", u.name},
            {"role", role_name(u.role)},
            {"disabled", u.disabled},
            {"has_password", !u.password_hash.empty()},
            {"public_work", u.public_work},
            {"created_ms", u.created_ms}};
}

json to_json(const TokenRecord& t) {
    return {{"id", t.id},
            {"label", t.label},
            {"session", t.session},
            {"created_ms", t.created_ms},
            {"expires_ms", t.expires_ms}};
}

namespace {

Status read_role(const json& j, const char* where, std::optional<Role>* out) {
    if (!j.contains("role")) return {};
    const json& v = j["role"];
    std::optional<Role> r = v.is_string() ? parse_role(v.get<std::string>()) : std::nullopt;
    if (!r)
        return make_error(ErrorCode::kInvalidArgument,
                          "{}.role: expected \"client\", \"provider\" or \"administrator\"", where);
    *out = r;
    return {};
}

}  // namespace

Result<LoginRequest> login_request_from_json(const json& j) {
    FieldReader r(j, "login");
    YAFRID_TRY(r.object());
    LoginRequest out;
    YAFRID_TRY(r.string("name", &out.name, 64, true));
    YAFRID_TRY(r.string("password", &out.password, 1024, true));
    YAFRID_TRY(r.string("label", &out.label, 200, false));
    std::optional<bool> session;
    YAFRID_TRY(r.boolean("session", &session, false));
    out.session = session.value_or(false);
    return out;
}

Result<TokenRequest> token_request_from_json(const json& j) {
    FieldReader r(j, "token");
    YAFRID_TRY(r.object());
    TokenRequest out;
    YAFRID_TRY(r.string("label", &out.label, 200, false));
    YAFRID_TRY(r.integer("days", &out.days, 1, 3650, false));
    return out;
}

Result<NewUser> new_user_from_json(const json& j) {
    FieldReader r(j, "user");
    YAFRID_TRY(r.object());
    NewUser out;
    YAFRID_TRY(r.string("name", &out.name, 64, true));
    YAFRID_TRY(r.string("password", &out.password, 1024, false));
    if (!r.has("role"))
        return make_error(ErrorCode::kInvalidArgument,
                          "user.role: required (client, provider or administrator)");
    std::optional<Role> role;
    YAFRID_TRY(read_role(j, "user", &role));
    out.role = *role;
    return out;
}

Result<Accounts::Change> user_change_from_json(const json& j) {
    FieldReader r(j, "user");
    YAFRID_TRY(r.object());
    Accounts::Change out;
    YAFRID_TRY(read_role(j, "user", &out.role));
    YAFRID_TRY(r.boolean("disabled", &out.disabled, false));
    if (r.has("password")) {
        std::string p;
        YAFRID_TRY(r.string("password", &p, 1024, true));
        out.password = p;
    }
    return out;
}

json to_json(const GroupRecord& g) {
    return {{"id", g.id}, {"name", g.name}, {"owner_id", g.owner_id}, {"created_ms", g.created_ms}};
}

json to_json(const GroupMember& m) {
    return {{"user_id", m.user_id},
            {"name", m.user_name},
            {"role", role_name(m.role)},
            {"state", member_state_name(m.state)}};
}

Result<std::vector<UnitUpload>> result_batch_from_body(const std::string& provider_id,
                                                       const std::string& body) {
    const size_t eol = body.find('\n');
    if (eol == std::string::npos)
        return make_error(ErrorCode::kInvalidArgument,
                          "body: expected a line of JSON ({{\"results\": [...]}}) and a newline "
                          "before the results' bytes");
    auto j = parse_json(body.substr(0, eol), "body's first line");
    if (!j.ok()) return j.error();
    if (!j->is_object() || !j->contains("results") || !(*j)["results"].is_array())
        return make_error(ErrorCode::kInvalidArgument,
                          "body's first line: expected an object with an array \"results\"");
    const json& list = (*j)["results"];
    if (list.empty() || list.size() > size_t(kMaxResultBatch))
        return make_error(ErrorCode::kInvalidArgument, "results: expected 1 to {} results, got {}",
                          kMaxResultBatch, list.size());
    std::vector<UnitUpload> out;
    size_t at = eol + 1;
    std::set<int64_t> seen;
    for (size_t i = 0; i < list.size(); ++i) {
        const json& r = list[i];
        const std::string where = fmt::format("results[{}]", i);
        if (!r.is_object())
            return make_error(ErrorCode::kInvalidArgument, "{}: expected an object", where);
        auto number = [&](const char* key, double lo, double hi,
                          bool required) -> Result<std::optional<double>> {
            if (!r.contains(key)) {
                if (required)
                    return make_error(ErrorCode::kInvalidArgument, "{}.{}: missing", where, key);
                return std::optional<double>();
            }
            const json& v = r[key];
            if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < lo ||
                v.get<double>() > hi)
                return make_error(ErrorCode::kInvalidArgument,
                                  "{}.{}: expected a number from {} to {}", where, key, lo, hi);
            return std::optional<double>(v.get<double>());
        };
        auto unit = number("unit", 1, double(int64_t(1) << 53), true);
        if (!unit.ok()) return unit.error();
        auto size = number("size", 0, double(body.size()), true);
        if (!size.ok()) return size.error();
        if (**unit != std::floor(**unit) || **size != std::floor(**size))
            return make_error(ErrorCode::kInvalidArgument,
                              "{}: unit and size must be whole numbers", where);
        UnitUpload u;
        u.provider_id = provider_id;
        u.unit_id = int64_t(**unit);
        if (!seen.insert(u.unit_id).second)
            return make_error(ErrorCode::kInvalidArgument, "{}.unit: unit {} is in the batch twice",
                              where, u.unit_id);
        if (!r.contains("checksum") || !r["checksum"].is_string() ||
            !is_sha256_hex(r["checksum"].get<std::string>()))
            return make_error(ErrorCode::kInvalidArgument,
                              "{}.checksum: expected the SHA-256 of the result's bytes (64 "
                              "lower-case hex digits)",
                              where);
        u.checksum = r["checksum"].get<std::string>();
        for (auto [key, out_field] : {std::pair{"render_seconds", &u.report.render_seconds},
                                      std::pair{"cpu_seconds", &u.report.cpu_seconds}}) {
            auto x = number(key, 0, kMaxReportedSeconds, false);
            if (!x.ok()) return x.error();
            if (*x) *out_field = **x;
        }
        if (r.contains("photon_map")) {
            if (!r["photon_map"].is_string() || !is_sha256_hex(r["photon_map"].get<std::string>()))
                return make_error(ErrorCode::kInvalidArgument,
                                  "{}.photon_map: expected the SHA-256 of a photon map (64 "
                                  "lower-case hex digits)",
                                  where);
            u.report.photon_map = r["photon_map"].get<std::string>();
        }
        if (r.contains("render_params")) {
            auto used = used_params_from_json(r["render_params"], where + ".render_params");
            if (!used.ok()) return used.error();
            u.report.used = *used;
        }
        const size_t n = size_t(**size);
        if (n > body.size() - at)
            return make_error(ErrorCode::kInvalidArgument,
                              "{}.size: {} bytes, but only {} are left in the body", where, n,
                              body.size() - at);
        u.bytes = body.substr(at, n);
        at += n;
        out.push_back(std::move(u));
    }
    if (at != body.size())
        return make_error(ErrorCode::kInvalidArgument,
                          "body: {} bytes follow the results' {} (their sizes must add up to the "
                          "bytes after the first line)",
                          body.size() - at, at - eol - 1);
    return out;
}

}  // namespace yafrid
