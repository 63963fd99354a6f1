// The Yafrid server: the composition root that wires the store, the pool, the Distributor (with
// the Identifier and Statistics) and the HTTP routes together, and runs the Distributor's timers
// and background jobs.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "net/http_server.h"
#include "server/accounts.h"
#include "server/distributor.h"
#include "server/http/live_updates.h"
#include "server/http/route_table.h"
#include "util/error.h"

namespace yafrid {

// The server's HTTP defaults: idle connections are closed after 300 s (long polls do not count).
HttpServerOptions default_http_options();

struct ServerOptions {
    std::filesystem::path data_dir;  // store.db, pool/, scenes/ live here
    // The database: a postgresql:// URI (several servers may share it, with one pool folder), or
    // a SQLite file; empty: SQLite at data_dir/store.db.
    std::string database;
    std::string host = "127.0.0.1";
    int port = 8080;  // 0: any free port
    int threads = 2;  // io threads
    // Network limits: request bodies (JSON), uploads (scene files, results), connections, slow
    // clients (its `threads` is ignored: `threads` above counts).
    HttpServerOptions http = default_http_options();
    size_t max_upload_bytes = size_t(1) << 30;
    // HTTPS with this certificate and key; without them plain HTTP, which listens only on a
    // loopback address unless `insecure`.
    TlsFiles tls;
    bool insecure = false;
    DistributorSettings distributor;  // leases, polls, auctions, failure thresholds
    AccountSettings accounts;         // token and session lifetimes, password rules
    std::filesystem::path rules;      // the Analyst's rule base (.fll); empty: the shipped one
    // The web interface's files; empty: the shipped ones (the server runs without them, saying
    // so, if they are not installed).
    std::filesystem::path web;
    LiveSettings live;               // the web interface's live updates
    std::function<int64_t()> clock;  // milliseconds; empty: the system clock
    // Run the Distributor's timers (false: the caller ticks it, as a replay on virtual time does).
    bool timers = true;
    // Where new projects' scenes are unpacked and parsed, off the io threads; empty: the server's
    // own intake thread (tests pass their own, to hold a submission).
    std::function<void(std::function<void()>)> intake;
};

class GridServer {
  public:
    static Result<std::unique_ptr<GridServer>> create(const ServerOptions& options);
    ~GridServer();

    // Listens and serves (returns at once). Returns the bound port.
    Result<int> start();
    void stop();
    int port() const;
    bool tls() const;  // HTTPS
    // Every route with who may call it.
    const RouteTable& route_table() const;
    // The Distributor behind the routes (tests tick it and wait for its jobs).
    Distributor& distributor();
    // Users and tokens (the local render's throw-away administrator, tests).
    Accounts& accounts();

  private:
    GridServer();
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace yafrid
