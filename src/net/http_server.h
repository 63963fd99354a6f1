// A small asynchronous HTTP/1.1 server on Boost.Beast/Asio: a router with path parameters,
// keep-alive, body limits, and handlers that may answer later (long polls) without pinning a
// thread. Every error answer is JSON: {"error": {"code": "...", "message": "..."}}.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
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
    std::string remote;   // peer address and port
    std::string address;  // peer address (what per-address limits count)

    std::string header(const std::string& lower_name) const {
        auto it = headers.find(lower_name);
        return it == headers.end() ? "" : it->second;
    }
};

// Splits a request target into its percent-decoded path, path segments and query parameters
// ('+' is a space in the query); false on a malformed escape.
bool decode_request_target(std::string_view target, std::string& path,
                           std::vector<std::string>& segments,
                           std::map<std::string, std::string>& query);

// A stream of server-sent events (text/event-stream) that a handler answers with (see
// HttpResponse::event_stream): what is sent goes out in order until the client leaves, the server
// stops or close() is called. Any thread may call it.
class EventStream {
  public:
    virtual ~EventStream() = default;
    // Queues "event: NAME" with DATA (each line of it a "data:" line); false once the stream is
    // closed, or when the client reads so slowly that too much is queued (it is closed then).
    virtual bool send(std::string_view event, std::string_view data) = 0;
    // A comment line (": TEXT"), which keeps idle connections and proxies alive.
    virtual bool comment(std::string_view text) = 0;
    // Tells the browser how long to wait before it reconnects a dropped stream.
    virtual bool retry(int milliseconds) = 0;
    virtual bool open() const = 0;
    virtual void close() = 0;
};

struct HttpResponse {
    int status = 200;
    std::string content_type = "application/json";
    std::string body;
    std::vector<std::pair<std::string, std::string>> headers;
    // Set: the answer is an event stream. Its header (status 200, `headers`, Connection: close)
    // goes out at once; then this is called, on the connection's strand, with the stream.
    std::function<void(std::shared_ptr<EventStream>)> on_stream;
    // An event-stream answer.
    static HttpResponse event_stream(std::function<void(std::shared_ptr<EventStream>)> on_open);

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

// A limit on request bodies, with the name of the setting that changes it (413 answers quote it).
struct BodyLimit {
    size_t bytes = size_t(4) << 20;
    std::string name = "max-request-bytes";
};

struct HttpServerOptions {
    int threads = 2;       // io threads
    BodyLimit body_limit;  // for routes without a limit of their own; larger bodies get 413
    // Between requests, and between two reads of a body or two writes of an answer.
    int idle_timeout_seconds = 120;
    // A request's line and header fields must all arrive within this of the connection (or the
    // previous answer), however slowly they trickle in (slowloris).
    int header_timeout_seconds = 30;
    // A body must arrive at this average rate (bytes/s) once it has taken more than
    // body_grace_seconds, or the connection is answered 408 and closed.
    size_t min_body_rate = 4096;
    int body_grace_seconds = 10;
    // An event stream whose client lets more than this wait unread is closed.
    size_t max_stream_backlog = size_t(1) << 20;
    // Open connections in all and per peer address; more are answered 503 and closed.
    int max_connections = 4096;
    int max_connections_per_address = 256;
};

// TLS for the server: a PEM certificate chain and its private key. TLS 1.2 and 1.3 only.
struct TlsFiles {
    std::string cert_chain;
    std::string private_key;
};

class HttpServer {
  public:
    explicit HttpServer(HttpServerOptions options = {});
    ~HttpServer();
    HttpServer(const HttpServer&) = delete;
    HttpServer& operator=(const HttpServer&) = delete;

    // Pattern segments in braces are parameters: "/api/v1/projects/{id}/cancel".
    // Unknown paths answer 404, known paths with another method 405 (both JSON).
    // A route may take larger (or smaller) bodies than the server's default limit.
    void route(const std::string& method, const std::string& pattern, Handler handler,
               std::optional<BodyLimit> body_limit = std::nullopt);

    // Serves HTTPS instead of HTTP (before listen). Errors name the file that is wrong.
    Status use_tls(const TlsFiles& files);
    bool tls() const;

    // Binds and listens; port 0 picks a free port. Returns the bound port. The first listen
    // raises the process's soft limit on open descriptors towards the hard one, so that
    // max_connections connections and kReservedDescriptors of the process's own fit; where the
    // hard limit is lower, max_connections is lowered to what fits, with a warning.
    Result<int> listen(const std::string& host, int port);
    // Connections the server takes in all (max_connections, or less after listen lowered it).
    int max_connections() const;
    // Descriptors kept for the database, the file pool, logs and the process's own clients.
    static constexpr int kReservedDescriptors = 256;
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
