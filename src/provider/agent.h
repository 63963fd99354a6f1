// The provider agent: connects out to a server (so it works behind NAT), registers, measures its
// speed, asks for work, caches scenes by hash, renders, uploads, heartbeats; retries with backoff
// when the server is away and keeps a finished tile until it is accepted.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "grid/http_client.h"
#include "provider/work_hours.h"

namespace yafrid {

struct ProviderOptions {
    std::string server = "http://127.0.0.1:8080";
    std::string token;                // a provider account's API token (it registers this machine)
    std::string name;                 // default: host name and pid
    int threads = 0;                  // 0: all
    std::filesystem::path cache_dir;  // scenes by hash; default: a folder under /tmp
    uint64_t cache_bytes = uint64_t(4) << 30;  // oldest scenes are evicted above this
    int poll_seconds = 20;
    bool benchmark = true;  // know the speed at start (tests turn it off)
    // The speed measured within the last day is kept here (provider/speed_cache.h; empty: the
    // user's cache folder) and used again; fresh_benchmark measures anew all the same.
    std::filesystem::path speed_file;
    bool fresh_benchmark = false;
    bool quiet = false;
    int max_units = 0;  // stop after this many units (0: no limit)
    // MAgArRO: the agent's own rule base (a FuzzyLite Language file); empty: use the parameters
    // the server's Analyst chose with the shipped rules.
    std::string rules;
    bool bid = true;  // take part in auctions (subscribe to the blackboard)
    WorkHours hours;  // when to take work (local time); all day by default
    // For validation tests only: deliver wrong results on purpose ("black": black tiles, "ulp":
    // one channel of one pixel one ulp off, "swap": the tile of another unit of its size,
    // "photons": photon maps with twice the flux, well formed).
    std::string lie;
    ClientTls tls;  // how the server's certificate is checked
    // The visual mode (provider/ui_server.h): the page's address ("" for 127.0.0.1:8090), unset
    // for none, and the folder of its files (empty: the shipped web folder).
    std::optional<std::string> ui;
    std::filesystem::path web_dir;
};

// Runs until `stop` becomes true (finishing or handing back the current unit first) and
// returns the process exit status (2 for a rule file fuzzylite refuses, with its message).
int run_provider(const ProviderOptions& options, const std::atomic<bool>& stop);

}  // namespace yafrid
