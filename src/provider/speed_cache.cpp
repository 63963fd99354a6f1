// SpeedCache (see speed_cache.h).
#include "provider/speed_cache.h"

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "util/files.h"

namespace yafrid {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

json read_all(const fs::path& file) {
    auto text = read_text_file(file);
    if (!text.ok() || text->size() > (size_t(1) << 20)) return json::object();
    json j = json::parse(*text, nullptr, false);
    return j.is_object() ? j : json::object();
}

}  // namespace

fs::path SpeedCache::default_path() {
    const char* xdg = std::getenv("XDG_CACHE_HOME");
    if (xdg && *xdg) return fs::path(xdg) / "yafrid" / "provider-speed.json";
    const char* home = std::getenv("HOME");
    return fs::path(home && *home ? home : "/tmp") / ".cache" / "yafrid" / "provider-speed.json";
}

std::optional<double> SpeedCache::get(const std::string& key, int64_t now_ms,
                                      int64_t max_age_ms) const {
    json all = read_all(file_);
    auto it = all.find(key);
    if (it == all.end() || !it->is_object()) return std::nullopt;
    const json& e = *it;
    if (!e.contains("mpaths_per_second") || !e["mpaths_per_second"].is_number() ||
        !e.contains("measured_ms") || !e["measured_ms"].is_number_integer())
        return std::nullopt;
    double speed = e["mpaths_per_second"].get<double>();
    int64_t at = e["measured_ms"].get<int64_t>();
    if (!std::isfinite(speed) || speed <= 0 || at > now_ms || now_ms - at > max_age_ms)
        return std::nullopt;
    return speed;
}

Status SpeedCache::put(const std::string& key, double speed, int64_t now_ms) const {
    std::error_code ec;
    fs::create_directories(file_.parent_path(), ec);
    json all = read_all(file_);
    all[key] = {{"mpaths_per_second", speed}, {"measured_ms", now_ms}};
    std::string text = all.dump(2) + "\n";
    fs::path tmp = file_;
    tmp += ".tmp-" + std::to_string(getpid());
    YAFRID_TRY(write_binary_file(tmp, text.data(), text.size()));
    fs::rename(tmp, file_, ec);
    if (ec) {
        std::string why = ec.message();
        fs::remove(tmp, ec);
        return make_error(ErrorCode::kIo, "{}: cannot replace it: {}", file_.string(), why);
    }
    return {};
}

}  // namespace yafrid
