// The Yafrid server: the HTTP API over the store and the pool, with the Distributor (projects →
// work units, leases, timeouts, composition), the Identifier (provider controllers) and the
// Statistics module.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "util/error.h"

namespace yafrid {

struct ServerOptions {
    std::filesystem::path data_dir;  // store.db, pool/, scenes/ live here
    std::string host = "127.0.0.1";
    int port = 8080;              // 0: any free port
    int threads = 2;              // io threads
    int lease_seconds = 30;       // a work unit returns to the queue after this without heartbeat
    int poll_seconds = 20;        // how long a provider's request for work waits for some
    int online_seconds = 60;      // a provider unseen for longer is offline
    int bid_window_ms = 250;      // how long an auction waits for agents that have not bid
    std::filesystem::path rules;  // the Analyst's rule base (.fll); empty: the shipped one
    std::function<int64_t()> clock;  // milliseconds; empty: the system clock
};

class GridServer {
  public:
    static Result<std::unique_ptr<GridServer>> create(const ServerOptions& options);
    ~GridServer();

    // Listens and serves (returns at once). Returns the bound port.
    Result<int> start();
    void stop();
    int port() const;
    std::vector<std::string> routes() const;

  private:
    GridServer();
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace yafrid
