// The server's routes, one file per resource, each handler short: decode and validate the request
// into a typed value, call the Distributor, encode the answer.
#pragma once

#include <functional>

#include "net/web_assets.h"
#include "server/distributor.h"
#include "server/groups.h"
#include "server/http/live_updates.h"
#include "server/http/route_table.h"
#include "server/metrics.h"

namespace yafrid {

// Health, the system figures, and (with `metrics`) the Prometheus figures at GET /metrics.
void add_system_routes(RouteTable& table, Distributor& d, Pool& pool, Metrics* metrics);
void add_blob_routes(RouteTable& table, Pool& pool, Distributor& d);  // the file pool
// Runs a job off the io threads (the server's intake thread: scenes are parsed there, so that a
// large or slow one holds no connection of anyone else's).
using Offload = std::function<void(std::function<void()>)>;

void add_project_routes(RouteTable& table, Distributor& d, Groups& groups, Offload offload,
                        LiveUpdates& live);                      // projects
void add_provider_routes(RouteTable& table, Distributor& d);     // the Identifier, work
void add_blackboard_routes(RouteTable& table, Distributor& d);   // MAgArRO's auctions
void add_unit_routes(RouteTable& table, Distributor& d);         // results and failures
void add_account_routes(RouteTable& table, Accounts& accounts);  // sign-in, tokens, users
// The web interface's pages (null: not installed) and the project list's live updates.
void add_web_routes(RouteTable& table, const WebAssets* web, LiveUpdates& live);
void add_group_routes(RouteTable& table, Groups& groups);  // render groups

// What the routes work with.
struct RouteContext {
    Distributor& distributor;
    Pool& pool;
    Accounts& accounts;
    Groups& groups;
    Offload offload;
    LiveUpdates& live;
    const WebAssets* web = nullptr;  // the web interface's files, if installed
    Metrics* metrics = nullptr;      // GET /metrics, if kept
};
// Every route of the server, in one table.
RouteTable server_routes(const RouteContext& c);
// An event stream that `live` feeds for `who` (the project, or with an empty id the project
// list), or 429 when the caller has too many open.
void open_live_stream(Call& call, LiveUpdates& live, const std::string& project_id);

// Helpers for handlers.
HttpResponse ok_json(const json& j, int status = 200);
HttpResponse no_content();
// The request body as JSON (an empty body is `{}` where `empty_is_object`).
Result<json> body_json(const HttpRequest& req, bool empty_is_object = false);
// The integer query parameter `name` in [lo, hi] (strict), or `absent` when it is not given.
Result<int64_t> query_integer(const HttpRequest& req, const std::string& name, int64_t lo,
                              int64_t hi, int64_t absent);
// ?wait= seconds (strict: an integer 0..3600; absent: the longest poll), in milliseconds, less
// a random part of up to a quarter (the jitter that spreads the polls' ends).
Result<int64_t> wait_ms_of(const HttpRequest& req, const Distributor& d);
// Answers with the value's JSON, or the error's.
template <typename T>
void reply(Call& call, const Result<T>& r, int status = 200) {
    if (!r.ok()) return call.respond(HttpResponse::from_error(r.error()));
    call.respond(ok_json(to_json(*r), status));
}

}  // namespace yafrid
