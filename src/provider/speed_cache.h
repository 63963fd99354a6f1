// The provider's measured speed, kept between runs as volunteer-computing clients keep their CPU
// benchmarks: a machine that starts a provider again within a day does not spend its start-up
// measuring itself again. A JSON file of {KEY: {"mpaths_per_second": X, "measured_ms": T}}, the key
// naming the build, the thread count and the host, so that a new build or another thread count
// measures anew.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "util/error.h"

namespace yafrid {

class SpeedCache {
  public:
    explicit SpeedCache(std::filesystem::path file) : file_(std::move(file)) {}
    // $XDG_CACHE_HOME/yafrid/provider-speed.json, else ~/.cache/yafrid/provider-speed.json.
    static std::filesystem::path default_path();

    // The speed kept for `key` if it was measured at most max_age_ms before now_ms (and not in
    // the future); none for a missing, unreadable or malformed file.
    std::optional<double> get(const std::string& key, int64_t now_ms, int64_t max_age_ms) const;
    // Keeps `speed` for `key` (the file's other keys stay), written whole to a temporary file and
    // renamed over the old one, so that providers starting together never read half a file.
    Status put(const std::string& key, double speed, int64_t now_ms) const;
    const std::filesystem::path& file() const { return file_; }

  private:
    std::filesystem::path file_;
};

}  // namespace yafrid
