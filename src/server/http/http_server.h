// A small asynchronous HTTP/1.1 server on Boost.Beast/Asio: a router with path parameters,
// keep-alive, body limits, and handlers that may answer later (long polls) without pinning a
// thread. Every error answer is JSON: {"error": {"code": "...", "message": "..."}}.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "util/error.h"

namespace boost::asio {
class io_context;
}

namespace yafrid {

struct HttpRequest {
    std::string method;                          // "GET", "POST", ...
    std::string target;                          // as sent: path and query
    std::string path;                            // percent-decoded path without the query
    std::map<std::string, std::string> query;    // decoded query parameters
    std::map<std::string, std::string> headers;  // names in lower case
    std::map<std::string, std::string> params;   // path parameters from the route pattern
    std::string body;
    std::string remote;  // peer address

    std::string header(const std::string& lower_name) const {
        auto it = headers.find(lower_name);
        return it == headers.end() ? "" : it->second;
    }
};

struct HttpResponse {
    int status = 200;
    std::string content_type = "application/json";
    std::string body;
    std::vector<std::pair<std::string, std::string>> headers;

    static HttpResponse json(int status, std::string body);
    // {"error": {"code": code, "message": message}}
    static HttpResponse error(int status, const std::string& code, const std::string& message);
    // Maps an Error's code to a status (invalid_argument/parse → 400, not_found → 404,
    // permission → 403, conflict → 409, unsupported → 422, others → 500).
    static HttpResponse from_error(const Error& e);
};

// Called exactly once per request; may be called from any thread, now or later.
using Respond = std::function<void(HttpResponse)>;
using Handler = std::function<void(HttpRequest& request, Respond respond)>;

struct HttpServerOptions {
    int threads = 2;                      // io threads
    size_t body_limit = size_t(1) << 30;  // bytes; larger bodies get 413
    int idle_timeout_seconds = 120;       // a silent connection is closed after this
};

class HttpServer {
  public:
    explicit HttpServer(HttpServerOptions options = {});
    ~HttpServer();
    HttpServer(const HttpServer&) = delete;
    HttpServer& operator=(const HttpServer&) = delete;

    // Pattern segments in braces are parameters: "/api/v1/projects/{id}/cancel".
    // Unknown paths answer 404, known paths with another method 405 (both JSON).
    void route(const std::string& method, const std::string& pattern, Handler handler);

    // Binds and listens; port 0 picks a free port. Returns the bound port.
    Result<int> listen(const std::string& host, int port);
    // Starts the io threads (returns at once).
    void start();
    // Stops accepting, closes connections, joins the threads. Idempotent.
    void stop();
    boost::asio::io_context& io();
    // The route patterns, as "METHOD PATTERN" (for the OpenAPI consistency test).
    std::vector<std::string> routes() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace yafrid
