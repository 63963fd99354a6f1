// The HTTP/1.1 server: the acceptor, one session per connection on its own strand, the router,
// and the plumbing that lets a handler answer later from any thread (long polls).
#include "net/http_server.h"

#include <spdlog/spdlog.h>
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast.hpp>
#include <boost/beast/ssl.hpp>
#include <chrono>
#include <deque>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <shared_mutex>
#include <string_view>
#include <thread>
#include <type_traits>
#include <unordered_map>

#include "util/check.h"

namespace yafrid {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;

namespace {

// HTTP Server Limits
constexpr uint32_t kHeaderLimit = 64 * 1024;  // request line and header fields
// After an error answer (400, 413, 431) the connection is closed gracefully: we stop sending and
// read what the client still sends, so that closing does not reset the connection before the
// client has read the answer. These bound that drain: the time first (a slow client cannot hold
// the connection), the bytes second, high enough that a client still sending a large upload
// (8 MiB in the tests, under ThreadSanitizer) reads its answer before the reset.
constexpr size_t kDrainLimit = size_t(32) << 20;
// What a client may send on an event stream (it should send nothing) before it is cut off.
constexpr size_t kWatchLimit = size_t(1) << 20;
constexpr auto kDrainTime = std::chrono::seconds(2);
constexpr std::string_view kContinue = "HTTP/1.1 100 Continue\r\n\r\n";

// HTTP Server Helpers
int hex_value(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

// Decodes %XX escapes (and '+' as a space in query strings). False on a malformed escape.
bool percent_decode(std::string_view s, bool plus_is_space, std::string& out) {
    out.clear();
    out.reserve(s.size());
    for (size_t i = 0; i < s.size(); ++i) {
        char c = s[i];
        if (c == '%') {
            int hi = i + 1 < s.size() ? hex_value(s[i + 1]) : -1;
            int lo = i + 2 < s.size() ? hex_value(s[i + 2]) : -1;
            if (hi < 0 || lo < 0) return false;
            out.push_back(static_cast<char>(hi * 16 + lo));
            i += 2;
        } else if (c == '+' && plus_is_space) {
            out.push_back(' ');
        } else {
            out.push_back(c);
        }
    }
    return true;
}

// "/a/b/" → {"a", "b", ""}; "/" → {}.
std::vector<std::string_view> split_path(std::string_view path) {
    std::vector<std::string_view> segments;
    if (!path.empty() && path.front() == '/') path.remove_prefix(1);
    if (path.empty()) return segments;
    for (;;) {
        size_t slash = path.find('/');
        segments.push_back(path.substr(0, slash));
        if (slash == std::string_view::npos) break;
        path.remove_prefix(slash + 1);
    }
    return segments;
}

// "a=1&b=x+y&flag" → {a: "1", b: "x y", flag: ""}. False on a malformed escape.
bool parse_query(std::string_view query, std::map<std::string, std::string>& out) {
    while (!query.empty()) {
        size_t amp = query.find('&');
        std::string_view pair = query.substr(0, amp);
        query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
        if (pair.empty()) continue;
        size_t eq = pair.find('=');
        std::string key, value;
        if (!percent_decode(pair.substr(0, eq), true, key)) return false;
        if (eq != std::string_view::npos && !percent_decode(pair.substr(eq + 1), true, value)) {
            return false;
        }
        out[std::move(key)] = std::move(value);
    }
    return true;
}

std::string_view view(beast::string_view s) { return {s.data(), s.size()}; }

std::string lower(std::string_view s) {
    std::string out(s);
    for (char& c : out) {
        if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
    }
    return out;
}

struct Route {
    std::string method;
    std::string pattern;
    std::vector<std::string> segments;  // literal text, or the parameter name
    std::vector<bool> is_param;
    int literals = 0;  // more literal segments win over parameters ("/blobs/missing")
    std::optional<BodyLimit> body_limit;
    Handler handler;
};

// What stop() needs of a session, whatever its stream.
class SessionBase {
  public:
    virtual ~SessionBase() = default;
    virtual void release_io() = 0;
};

// What the sessions share with the server. Owned jointly, so that a Respond a handler still holds
// after the server is gone finds `closed` set instead of a dangling server.
struct Shared {
    HttpServerOptions options;
    std::optional<asio::ssl::context> tls;

    mutable std::shared_mutex routes_mutex;
    std::vector<std::shared_ptr<const Route>> routes;
    size_t largest_body_limit = 0;  // of the default and every route's

    std::mutex mutex;     // guards closed, sessions and the connection counts
    bool closed = false;  // set by stop(): nothing may be posted to the io_context any more
    std::unordered_map<SessionBase*, std::weak_ptr<SessionBase>> sessions;
    int connections = 0;
    std::unordered_map<std::string, int> per_address;

    // The best route for `method` (HEAD falls back to GET); else null, with the methods of the
    // routes whose pattern matched in `allowed`.
    std::shared_ptr<const Route> find_route(const std::string& method,
                                            const std::vector<std::string>& segments,
                                            std::vector<std::string>& allowed) const {
        std::shared_ptr<const Route> best;
        std::shared_lock<std::shared_mutex> lock(routes_mutex);
        for (const std::string& m : {method, std::string(method == "HEAD" ? "GET" : "")}) {
            if (m.empty() || best) break;
            for (const auto& route : routes) {
                if (route->segments.size() != segments.size()) continue;
                bool match = true;
                for (size_t i = 0; i < segments.size() && match; ++i) {
                    match = route->is_param[i] ? !segments[i].empty()
                                               : segments[i] == route->segments[i];
                }
                if (!match) continue;
                if (route->method != m) {
                    if (std::find(allowed.begin(), allowed.end(), route->method) == allowed.end()) {
                        allowed.push_back(route->method);
                    }
                    continue;
                }
                if (!best || route->literals > best->literals) best = route;
            }
        }
        if (best) allowed.clear();
        return best;
    }
};

using TlsStream = beast::ssl_stream<beast::tcp_stream>;

// An event stream's queue, shared by the handler's side (send, any thread) and the connection
// (which writes the queue out on its strand). `wake` asks the connection to write, `shut` to close.
class StreamState : public EventStream {
  public:
    explicit StreamState(size_t limit) : limit_(limit) {}

    bool send(std::string_view event, std::string_view data) override {
        // A line break in the name would start another field: such a name is a bug, not sent.
        if (event.find_first_of("\r\n") != std::string_view::npos) return false;
        std::string out = "event: " + std::string(event) + "\n";
        // Browsers end lines at CR, LF and CRLF alike: each line of the data is a data line.
        for (;;) {
            size_t nl = data.find_first_of("\r\n");
            out += "data: " + std::string(data.substr(0, nl)) + "\n";
            if (nl == std::string_view::npos) break;
            bool crlf = data[nl] == '\r' && nl + 1 < data.size() && data[nl + 1] == '\n';
            data.remove_prefix(nl + (crlf ? 2 : 1));
        }
        out += "\n";
        return enqueue(std::move(out));
    }
    bool comment(std::string_view text) override {
        if (text.find_first_of("\r\n") != std::string_view::npos) return false;
        return enqueue(": " + std::string(text) + "\n\n");
    }
    bool retry(int milliseconds) override {
        return enqueue("retry: " + std::to_string(milliseconds) + "\n\n");
    }
    bool open() const override {
        std::lock_guard<std::mutex> lock(mutex_);
        return !closed_ && !closing_;
    }
    // What is queued still goes out; then the connection closes.
    void close() override {
        bool now = false;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (closed_ || closing_) return;
            closing_ = true;
            now = !writing_;
            if (now) closed_ = true;
        }
        if (now) shut();
    }

    // The connection's side.
    bool enqueue(std::string item) {
        bool wake_writer = false, over = false;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (closed_ || closing_) return false;
            if (bytes_ + item.size() > limit_) {
                closed_ = over = true;
            } else {
                bytes_ += item.size();
                queue_.push_back(std::move(item));
                wake_writer = !writing_;
                writing_ = true;
            }
        }
        if (over) {
            spdlog::warn(
                "http: an event stream's client reads too slowly ({} bytes queued): closed",
                limit_);
            shut();
            return false;
        }
        if (wake_writer) wake();
        return true;
    }
    // The next item to write, or nullopt: the writer stops until enqueue wakes it again, or, when
    // `*finished` is set, the stream was closed and everything queued is written.
    std::optional<std::string> next(bool* finished) {
        std::lock_guard<std::mutex> lock(mutex_);
        *finished = false;
        if (queue_.empty() || closed_) {
            writing_ = false;
            if (closing_ && !closed_) closed_ = *finished = true;
            return std::nullopt;
        }
        std::string item = std::move(queue_.front());
        queue_.pop_front();
        bytes_ -= item.size();
        return item;
    }
    // True if this call closed it.
    bool mark_closed() {
        std::lock_guard<std::mutex> lock(mutex_);
        if (closed_) return false;
        closed_ = true;
        queue_.clear();
        bytes_ = 0;
        return true;
    }

    std::function<void()> wake, shut;

  private:
    mutable std::mutex mutex_;
    std::deque<std::string> queue_;
    size_t bytes_ = 0;
    size_t limit_;
    bool writing_ = false;
    bool closing_ = false;  // close() was called: no more items, the queue still goes out
    bool closed_ = false;
};

// One connection over a plain TCP stream or a TLS stream. Every member is touched only on the
// stream's strand, except deliver() (any thread, under Shared::mutex) and release_io() (stop(),
// after the io threads have ended).
template <class Stream>
class Session : public SessionBase, public std::enable_shared_from_this<Session<Stream>> {
    static constexpr bool kTls = std::is_same_v<Stream, TlsStream>;
    using Clock = std::chrono::steady_clock;

  public:
    Session(tcp::socket socket, std::shared_ptr<Shared> shared) : shared_(std::move(shared)) {
        beast::error_code ec;
        auto ep = socket.remote_endpoint(ec);
        if (!ec) {
            address_ = ep.address().to_string();
            remote_ = address_ + ":" + std::to_string(ep.port());
        }
        socket.set_option(tcp::no_delay(true), ec);  // small answers go out at once
        if constexpr (kTls) {
            stream_.emplace(std::move(socket), *shared_->tls);
        } else {
            stream_.emplace(std::move(socket));
        }
    }

    ~Session() override {
        if (stream_state_) stream_state_->mark_closed();
        std::lock_guard<std::mutex> lock(shared_->mutex);
        shared_->sessions.erase(this);
        if (!counted_) return;
        --shared_->connections;
        auto it = shared_->per_address.find(address_);
        if (it != shared_->per_address.end() && --it->second <= 0) shared_->per_address.erase(it);
    }

    // Registers with the server and counts the connection; false once it has stopped. A
    // connection over the limits is kept to be told so (503) and is not counted.
    bool enroll() {
        std::lock_guard<std::mutex> lock(shared_->mutex);
        if (shared_->closed) return false;
        shared_->sessions[this] = this->weak_from_this();
        const HttpServerOptions& o = shared_->options;
        int& mine = shared_->per_address[address_];
        if (mine >= o.max_connections_per_address) {
            refusal_ = fmt::format("too many connections from {} (the limit is {} per address)",
                                   address_, o.max_connections_per_address);
        } else if (shared_->connections >= o.max_connections) {
            refusal_ = fmt::format("too many connections (the limit is {})", o.max_connections);
        }
        if (!refusal_.empty()) {
            if (mine == 0) shared_->per_address.erase(address_);
            return true;
        }
        ++mine;
        ++shared_->connections;
        counted_ = true;
        return true;
    }

    void start() {
        asio::dispatch(stream_->get_executor(),
                       beast::bind_front_handler(&Session::begin, this->shared_from_this()));
    }

    // Called from stop() once no io thread runs: closes the socket and drops every io object, so
    // that a Session kept alive by a stashed Respond no longer refers to the io_context.
    void release_io() override {
        if (stream_state_) stream_state_->mark_closed();
        if (!stream_) return;
        beast::error_code ec;
        tcp_stream().socket().close(ec);
        stream_.reset();
    }

  private:
    beast::tcp_stream& tcp_stream() { return beast::get_lowest_layer(*stream_); }

    void begin() {
        if constexpr (kTls) {
            // The handshake counts against the first request's header time.
            tcp_stream().expires_after(
                std::chrono::seconds(shared_->options.header_timeout_seconds));
            stream_->async_handshake(
                asio::ssl::stream_base::server,
                [self = this->shared_from_this()](beast::error_code ec) {
                    if (ec) return self->tcp_stream().close();  // not TLS, or no time: drop
                    self->after_handshake();
                });
        } else {
            after_handshake();
        }
    }

    void after_handshake() {
        if (refusal_.empty()) return read_request();
        HttpResponse r = HttpResponse::error(503, "too_many_connections", refusal_);
        r.headers.emplace_back("Retry-After", "5");
        answer_and_close(std::move(r));
    }

    // HTTP Session Reading
    void read_request() {
        parser_.emplace();
        // The largest limit of any route until the header says which route this is.
        parser_->body_limit(std::uint64_t(shared_->largest_body_limit));
        parser_->header_limit(kHeaderLimit);
        continue_sent_ = false;
        limit_checked_ = false;
        body_bytes_ = 0;
        header_deadline_ =
            Clock::now() + std::chrono::seconds(shared_->options.header_timeout_seconds);
        read_some();
    }

    void read_some() {
        auto idle = std::chrono::seconds(shared_->options.idle_timeout_seconds);
        if (!parser_->is_header_done()) {
            // A fixed deadline for the whole header, however slowly it trickles in (and the idle
            // timeout for a connection that sends nothing).
            tcp_stream().expires_at(std::min(header_deadline_, Clock::now() + idle));
        } else {
            // Renewed for every read, so this is an idle timeout, not a limit on a long upload
            // (the rate check in on_read bounds a slow one).
            tcp_stream().expires_after(idle);
        }
        http::async_read_some(
            *stream_, buffer_, *parser_,
            beast::bind_front_handler(&Session::on_read, this->shared_from_this()));
    }

    void on_read(beast::error_code ec, size_t n) {
        if (ec) return on_read_error(ec);
        if (parser_->is_header_done() && !limit_checked_) {
            limit_checked_ = true;
            body_start_ = Clock::now();
            if (!apply_body_limit()) return;
        } else if (parser_->is_header_done()) {
            body_bytes_ += n;
            double seconds = std::chrono::duration<double>(Clock::now() - body_start_).count();
            const HttpServerOptions& o = shared_->options;
            if (seconds > o.body_grace_seconds && body_bytes_ < o.min_body_rate * seconds) {
                return answer_and_close(HttpResponse::error(
                    408, "request_timeout",
                    fmt::format("the request body arrives too slowly ({:.0f} bytes/s; at least "
                                "{} bytes/s are needed after the first {} s)",
                                double(body_bytes_) / seconds, o.min_body_rate,
                                o.body_grace_seconds)));
            }
        }
        if (parser_->is_done()) return handle_request();
        if (parser_->is_header_done() && !continue_sent_) {
            continue_sent_ = true;
            const auto& header = parser_->get();
            if (header.version() >= 11 &&
                beast::iequals(header[http::field::expect], "100-continue")) {
                // The body is within the limit (else apply_body_limit had answered 413).
                tcp_stream().expires_after(
                    std::chrono::seconds(shared_->options.idle_timeout_seconds));
                asio::async_write(*stream_, asio::buffer(kContinue.data(), kContinue.size()),
                                  [self = this->shared_from_this()](beast::error_code e, size_t) {
                                      if (e) return self->close();
                                      self->read_some();
                                  });
                return;
            }
        }
        read_some();
    }

    // The body limit of the route the parsed header names (the default for unknown paths), and
    // "METHOD PATTERN" of that route.
    // The target is decoded and its route found here, once: handle_request uses them.
    std::pair<BodyLimit, std::string> header_route_limit() {
        const auto& header = parser_->get();
        target_ = Target{};
        target_.decoded = decode_request_target(view(header.target()), target_.path,
                                                target_.segments, target_.query);
        if (target_.decoded) {
            target_.route = shared_->find_route(std::string(header.method_string()),
                                                target_.segments, target_.allowed);
        }
        const auto& route = target_.route;
        BodyLimit limit =
            route && route->body_limit ? *route->body_limit : shared_->options.body_limit;
        return {limit, route ? route->method + " " + route->pattern : ""};
    }

    // Once the header is in: the route's own body limit. False when it answered 413.
    bool apply_body_limit() {
        auto [limit, pattern] = header_route_limit();
        auto length = parser_->content_length();
        if (length && *length > limit.bytes) {
            answer_too_large(limit, pattern);
            return false;
        }
        // Chunked bodies count down from here as their chunks arrive.
        parser_->body_limit(std::uint64_t(limit.bytes));
        route_limit_ = limit;
        route_pattern_ = pattern;
        return true;
    }

    void answer_too_large(const BodyLimit& limit, const std::string& pattern) {
        std::string where = pattern.empty() ? "" : " for " + pattern;
        answer_and_close(HttpResponse::error(
            413, "payload_too_large",
            fmt::format("the request body is larger than the limit of {} bytes{} (the server's "
                        "--{})",
                        limit.bytes, where, limit.name)));
    }

    void on_read_error(beast::error_code ec) {
        if (ec == http::error::body_limit) {
            // Over the largest limit of all (the header names the route), or the route's own
            // limit (a chunked body, counted as it came).
            if (limit_checked_) return answer_too_large(route_limit_, route_pattern_);
            auto [limit, pattern] = header_route_limit();
            return answer_too_large(limit, pattern);
        }
        if (ec == http::error::header_limit) {
            return answer_and_close(HttpResponse::error(
                431, "header_too_large",
                fmt::format("the request header is larger than the limit of {} bytes",
                            kHeaderLimit)));
        }
        // A clean end, a timeout, a reset or a connection cut mid-message: nobody to answer.
        bool parse_error =
            &ec.category() == &http::make_error_code(http::error::bad_method).category() &&
            ec != http::error::end_of_stream && ec != http::error::partial_message;
        if (!parse_error) return close();
        answer_and_close(HttpResponse::error(
            400, "bad_request", fmt::format("malformed HTTP request: {}", ec.message())));
    }

    // HTTP Session Dispatch
    void handle_request() {
        auto message = parser_->release();
        parser_.reset();
        // Waiting for the handler is not idleness: a long poll may take minutes.
        tcp_stream().expires_never();
        keep_alive_ = message.keep_alive();
        version_ = message.version();

        request_ = HttpRequest{};
        request_.method = std::string(message.method_string());
        request_.target = std::string(message.target());
        request_.remote = remote_;
        request_.address = address_;
        for (const auto& field : message) {
            std::string name = lower(view(field.name_string()));
            auto [it, inserted] = request_.headers.emplace(name, std::string(field.value()));
            if (!inserted) it->second += ", " + std::string(field.value());  // RFC 9110 5.3
        }
        request_.body = std::move(message.body());

        // Decoded and routed when the header came (header_route_limit).
        if (!target_.decoded) {
            return respond_now(HttpResponse::error(
                400, "bad_request",
                fmt::format("malformed percent-encoding in '{}'", request_.target)));
        }
        request_.path = std::move(target_.path);
        request_.query = std::move(target_.query);
        const std::vector<std::string>& segments = target_.segments;
        const std::vector<std::string>& allowed = target_.allowed;
        auto route = target_.route;

        head_ = request_.method == "HEAD";
        if (!route) {
            if (allowed.empty()) {
                return respond_now(HttpResponse::error(
                    404, "not_found", fmt::format("no such path: {}", request_.path)));
            }
            std::string allow;
            for (const std::string& m : allowed) allow += (allow.empty() ? "" : ", ") + m;
            HttpResponse r =
                HttpResponse::error(405, "method_not_allowed",
                                    fmt::format("{} is not allowed on {} (allowed: {})",
                                                request_.method, request_.path, allow));
            r.headers.emplace_back("Allow", allow);
            return respond_now(std::move(r));
        }
        request_.params.clear();
        for (size_t i = 0; i < segments.size(); ++i) {
            if (route->is_param[i]) request_.params[route->segments[i]] = segments[i];
        }

        Respond respond = make_respond();
        try {
            route->handler(request_, respond);
        } catch (const std::exception& e) {
            spdlog::error("http: {} {}: handler threw: {}", request_.method, request_.path,
                          e.what());
            respond(HttpResponse::error(500, "internal", "the server failed on this request"));
        } catch (...) {
            spdlog::error("http: {} {}: handler threw", request_.method, request_.path);
            respond(HttpResponse::error(500, "internal", "the server failed on this request"));
        }
    }

    // A Respond that may be called from any thread, at most once to effect; it keeps the session
    // alive until then.
    Respond make_respond() {
        auto once = std::make_shared<std::atomic<bool>>(false);
        return [self = this->shared_from_this(), once](HttpResponse r) {
            if (once->exchange(true)) return;
            self->deliver(std::move(r));
        };
    }

    void deliver(HttpResponse r) {
        std::lock_guard<std::mutex> lock(shared_->mutex);
        if (shared_->closed) return;  // the server stopped: the connection is gone
        asio::post(stream_->get_executor(),
                   [self = this->shared_from_this(), r = std::move(r)]() mutable {
                       self->write_response(std::move(r), false);
                   });
    }

    // For answers the session makes itself (it is on the strand already).
    void respond_now(HttpResponse r) { write_response(std::move(r), false); }

    void answer_and_close(HttpResponse r) {
        parser_.reset();
        keep_alive_ = false;
        write_response(std::move(r), true);
    }

    // HTTP Session Writing
    void write_response(HttpResponse r, bool linger) {
        if (!stream_) return;
        int status = r.status;
        if (status < 200 || status > 999) {
            spdlog::error("http: {} {}: handler answered status {}", request_.method, request_.path,
                          status);
            r = HttpResponse::error(500, "internal",
                                    fmt::format("the handler answered status {}", status));
            status = 500;
        }
        if (r.on_stream && status == 200) return start_stream(std::move(r));
        response_.emplace();
        auto& res = *response_;
        res.version(version_);
        res.result(static_cast<unsigned>(status));
        res.set(http::field::server, "yafrid");
        if (!r.content_type.empty()) res.set(http::field::content_type, r.content_type);
        for (auto& [name, value] : r.headers) {
            // Framing is ours to set.
            std::string n = lower(name);
            if (n == "content-length" || n == "transfer-encoding" || n == "connection") continue;
            res.insert(name, value);
        }
        if (status == 204 || status == 304) r.body.clear();
        res.body() = std::move(r.body);
        close_after_ = linger || !keep_alive_;
        linger_ = linger;
        res.keep_alive(!close_after_);
        res.prepare_payload();
        if (head_) res.body().clear();  // Content-Length still says what GET would send
        serializer_.emplace(res);
        write_some();
    }

    void write_some() {
        tcp_stream().expires_after(std::chrono::seconds(shared_->options.idle_timeout_seconds));
        http::async_write_some(
            *stream_, *serializer_,
            beast::bind_front_handler(&Session::on_write, this->shared_from_this()));
    }

    void on_write(beast::error_code ec, size_t) {
        if (ec) return close();  // the client left: drop silently
        if (!serializer_->is_done()) return write_some();
        serializer_.reset();
        response_.reset();
        request_ = HttpRequest{};
        head_ = false;
        if (!close_after_) return read_request();
        if constexpr (kTls) {
            // close_notify, waiting a little for the client's (which also reads what it still
            // sends, as the drain below does for plain connections).
            tcp_stream().expires_after(kDrainTime);
            stream_->async_shutdown(
                [self = this->shared_from_this()](beast::error_code) { self->close(); });
        } else {
            if (linger_) return drain();
            beast::error_code ignored;
            tcp_stream().socket().shutdown(tcp::socket::shutdown_send, ignored);
            close();
        }
    }

    // HTTP Session Event Streams
    // The header, then whatever the stream is sent; the connection ends with the stream.
    void start_stream(HttpResponse r) {
        std::string header = fmt::format(
            "HTTP/1.1 200 OK\r\nServer: yafrid\r\nContent-Type: text/event-stream\r\n"
            "Cache-Control: no-store\r\nConnection: close\r\n");
        for (auto& [name, value] : r.headers) {
            std::string n = lower(name);
            if (n == "content-length" || n == "transfer-encoding" || n == "connection" ||
                n == "content-type" || n == "cache-control")
                continue;
            if (name.find_first_of("\r\n:") != std::string::npos ||
                value.find_first_of("\r\n") != std::string::npos)
                continue;  // never a header split by a handler's text
            header += name + ": " + value + "\r\n";
        }
        header += "\r\n";
        keep_alive_ = false;
        tcp_stream().expires_never();  // a stream is idle for as long as nothing happens
        auto state = std::make_shared<StreamState>(shared_->options.max_stream_backlog);
        std::weak_ptr<Session> weak = this->shared_from_this();
        std::shared_ptr<Shared> shared = shared_;
        auto post = [weak, shared](auto fn) {
            // Declared before the lock: if this is the session's last reference, its destructor
            // (which takes the same mutex) runs after the lock is released.
            std::shared_ptr<Session> self = weak.lock();
            if (!self) return;
            std::lock_guard<std::mutex> lock(shared->mutex);
            if (shared->closed || !self->stream_) return;
            asio::post(self->stream_->get_executor(), [self, fn] { (self.get()->*fn)(); });
        };
        state->wake = [post] { post(&Session::write_stream); };
        state->shut = [post] { post(&Session::close); };
        stream_state_ = state;
        state->enqueue(std::move(header));
        if (head_) return state->close();  // HEAD: the header alone, no stream behind it
        watch_stream();
        if (r.on_stream) r.on_stream(state);
    }

    void write_stream() {
        if (!stream_ || !stream_state_) return;
        bool finished = false;
        auto item = stream_state_->next(&finished);
        if (!item) {
            if (finished) close();
            return;
        }
        stream_item_ = std::move(*item);
        // A client that stops reading holds a write no longer than the idle timeout (the pending
        // watch read keeps its own, unlimited, timer).
        tcp_stream().expires_after(std::chrono::seconds(shared_->options.idle_timeout_seconds));
        asio::async_write(*stream_, asio::buffer(stream_item_),
                          [self = this->shared_from_this()](beast::error_code ec, size_t) {
                              if (ec) {
                                  self->stream_state_->mark_closed();
                                  return self->close();
                              }
                              self->write_stream();
                          });
    }

    // Reads (and drops) what the client sends, to see it leave.
    void watch_stream() {
        drain_buffer_.resize(4096);
        stream_->async_read_some(asio::buffer(drain_buffer_),
                                 [self = this->shared_from_this()](beast::error_code ec, size_t n) {
                                     self->drained_ += n;
                                     if (ec || self->drained_ > kWatchLimit) {
                                         self->stream_state_->mark_closed();
                                         return self->close();
                                     }
                                     self->watch_stream();
                                 });
    }

    // HTTP Session Closing
    void drain() {
        beast::error_code ignored;
        tcp_stream().socket().shutdown(tcp::socket::shutdown_send, ignored);
        tcp_stream().expires_after(kDrainTime);
        drain_buffer_.resize(16 * 1024);
        drained_ = 0;
        drain_some();
    }

    void drain_some() {
        tcp_stream().async_read_some(
            asio::buffer(drain_buffer_),
            [self = this->shared_from_this()](beast::error_code ec, size_t n) {
                self->drained_ += n;
                if (ec || self->drained_ > kDrainLimit) return self->close();
                self->drain_some();
            });
    }

    void close() {
        if (!stream_) return;
        tcp_stream().close();
    }

    std::shared_ptr<Shared> shared_;
    std::optional<Stream> stream_;  // reset by release_io()
    beast::flat_buffer buffer_;
    std::optional<http::request_parser<http::string_body>> parser_;
    std::optional<http::response<http::string_body>> response_;
    std::optional<http::response_serializer<http::string_body>> serializer_;
    HttpRequest request_;  // lives until its answer is written
    std::string address_;  // the peer's address, for the per-address limit
    std::string remote_;   // address:port, for handlers
    bool counted_ = false;
    std::string refusal_;  // why the connection is over the limits, if it is
    unsigned version_ = 11;
    bool keep_alive_ = true;
    bool close_after_ = false;
    bool linger_ = false;
    bool continue_sent_ = false;
    bool head_ = false;
    bool limit_checked_ = false;
    struct Target {
        bool decoded = false;
        std::string path;
        std::vector<std::string> segments;
        std::map<std::string, std::string> query;
        std::shared_ptr<const Route> route;
        std::vector<std::string> allowed;  // methods of matching patterns, without a route
    };
    Target target_;  // the request's, from its header
    BodyLimit route_limit_;
    std::string route_pattern_;
    Clock::time_point header_deadline_;
    Clock::time_point body_start_;
    size_t body_bytes_ = 0;
    std::vector<char> drain_buffer_;
    size_t drained_ = 0;
    std::shared_ptr<StreamState> stream_state_;  // an event stream's, once it answered with one
    std::string stream_item_;                    // being written
};

}  // namespace

// HTTP Request Targets
bool decode_request_target(std::string_view target, std::string& path,
                           std::vector<std::string>& segments,
                           std::map<std::string, std::string>& query) {
    size_t question = target.find('?');
    std::string_view raw_path = target.substr(0, question);
    std::string_view raw_query =
        question == std::string_view::npos ? std::string_view() : target.substr(question + 1);
    bool decoded = percent_decode(raw_path, false, path) && parse_query(raw_query, query);
    for (std::string_view raw : split_path(raw_path)) {
        std::string segment;
        decoded = decoded && percent_decode(raw, false, segment);
        segments.push_back(std::move(segment));
    }
    return decoded;
}

// HttpResponse Methods
HttpResponse HttpResponse::event_stream(std::function<void(std::shared_ptr<EventStream>)> on_open) {
    HttpResponse r;
    r.content_type = "text/event-stream";
    r.on_stream = std::move(on_open);
    return r;
}

HttpResponse HttpResponse::json(int status, std::string body) {
    HttpResponse r;
    r.status = status;
    r.body = std::move(body);
    return r;
}

HttpResponse HttpResponse::error(int status, const std::string& code, const std::string& message) {
    nlohmann::json j = {{"error", {{"code", code}, {"message", message}}}};
    // Messages may quote user input that is not UTF-8: replace rather than throw.
    return json(status, j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

HttpResponse HttpResponse::from_error(const Error& e) {
    int status = 500;
    switch (e.code) {
        case ErrorCode::kInvalidArgument:
        case ErrorCode::kParse:
            status = 400;
            break;
        case ErrorCode::kNotFound:
            status = 404;
            break;
        case ErrorCode::kPermission:
            status = 403;
            break;
        case ErrorCode::kUnsupported:
            status = 422;
            break;
        case ErrorCode::kConflict:
            status = 409;
            break;
        case ErrorCode::kUnauthenticated:
            status = 401;
            break;
        case ErrorCode::kExhausted:
            status = 429;
            break;
        case ErrorCode::kIo:
        case ErrorCode::kInternal:
            // The server's own trouble (its disk, its database): the details, which name paths
            // and SQL, go to its log, not to the caller.
            spdlog::error("http: answered 500: {}", e.message);
            return error(500, error_code_name(e.code),
                         "the server failed on this request (its log says why)");
    }
    return error(status, error_code_name(e.code), e.message);
}

// HttpServer Private Members
struct HttpServer::Impl {
    std::shared_ptr<Shared> shared = std::make_shared<Shared>();
    asio::io_context io;  // declared before everything that refers to it
    std::optional<tcp::acceptor> acceptor;
    std::optional<asio::steady_timer> accept_retry;
    std::optional<asio::executor_work_guard<asio::io_context::executor_type>> work;
    std::vector<std::thread> threads;
    std::mutex lifecycle_mutex;
    bool started = false;
    bool stopped = false;

    void accept() {
        acceptor->async_accept(
            asio::make_strand(io),
            [this](beast::error_code ec, tcp::socket socket) { on_accept(ec, std::move(socket)); });
    }

    void on_accept(beast::error_code ec, tcp::socket socket) {
        if (ec == asio::error::operation_aborted || !acceptor->is_open()) return;
        if (ec) {
            // Out of file descriptors, usually: wait a little rather than spin.
            spdlog::warn("http: accept failed: {} (retrying)", ec.message());
            accept_retry->expires_after(std::chrono::milliseconds(100));
            accept_retry->async_wait([this](beast::error_code e) {
                if (!e) accept();
            });
            return;
        }
        if (shared->tls) {
            auto session = std::make_shared<Session<TlsStream>>(std::move(socket), shared);
            if (session->enroll()) session->start();
        } else {
            auto session = std::make_shared<Session<beast::tcp_stream>>(std::move(socket), shared);
            if (session->enroll()) session->start();
        }
        accept();
    }

    void run() {
        // No handler of ours throws; a user's timer handler might. Log it and keep serving.
        for (;;) {
            try {
                io.run();
                return;
            } catch (const std::exception& e) {
                spdlog::error("http: an io handler threw: {}", e.what());
            } catch (...) {
                spdlog::error("http: an io handler threw");
            }
        }
    }
};

// HttpServer Methods
HttpServer::HttpServer(HttpServerOptions options) : impl_(std::make_unique<Impl>()) {
    if (options.threads < 1) options.threads = 1;
    if (options.idle_timeout_seconds < 1) options.idle_timeout_seconds = 1;
    if (options.header_timeout_seconds < 1) options.header_timeout_seconds = 1;
    if (options.max_connections < 1) options.max_connections = 1;
    if (options.max_connections_per_address < 1) options.max_connections_per_address = 1;
    impl_->shared->options = options;
    impl_->shared->largest_body_limit = options.body_limit.bytes;
}

HttpServer::~HttpServer() { stop(); }

void HttpServer::route(const std::string& method, const std::string& pattern, Handler handler,
                       std::optional<BodyLimit> body_limit) {
    auto route = std::make_shared<Route>();
    route->body_limit = std::move(body_limit);
    route->method = method;
    route->pattern = pattern;
    for (std::string_view segment : split_path(pattern)) {
        bool param = segment.size() >= 2 && segment.front() == '{' && segment.back() == '}';
        route->segments.emplace_back(param ? segment.substr(1, segment.size() - 2) : segment);
        route->is_param.push_back(param);
        route->literals += param ? 0 : 1;
    }
    route->handler = std::move(handler);
    std::unique_lock<std::shared_mutex> lock(impl_->shared->routes_mutex);
    if (route->body_limit) {
        impl_->shared->largest_body_limit =
            std::max(impl_->shared->largest_body_limit, route->body_limit->bytes);
    }
    impl_->shared->routes.push_back(std::move(route));
}

Status HttpServer::use_tls(const TlsFiles& files) {
    Impl& m = *impl_;
    std::lock_guard<std::mutex> lock(m.lifecycle_mutex);
    if (m.acceptor)
        return make_error(ErrorCode::kInvalidArgument, "TLS: the server listens already");
    asio::ssl::context ctx(asio::ssl::context::tls_server);
    // TLS 1.2 and 1.3 only.
    ctx.set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 |
                    asio::ssl::context::no_sslv3 | asio::ssl::context::no_tlsv1 |
                    asio::ssl::context::no_tlsv1_1 | asio::ssl::context::single_dh_use);
    beast::error_code ec;
    ctx.use_certificate_chain_file(files.cert_chain, ec);
    if (ec) {
        return make_error(ErrorCode::kInvalidArgument,
                          "--tls-cert {}: not a readable PEM certificate chain ({})",
                          files.cert_chain, ec.message());
    }
    ctx.use_private_key_file(files.private_key, asio::ssl::context::pem, ec);
    if (ec) {
        return make_error(ErrorCode::kInvalidArgument,
                          "--tls-key {}: not the readable PEM private key of the certificate in "
                          "{} ({})",
                          files.private_key, files.cert_chain, ec.message());
    }
    if (SSL_CTX_check_private_key(ctx.native_handle()) != 1) {
        return make_error(ErrorCode::kInvalidArgument,
                          "--tls-key {}: not the private key of the certificate in {}",
                          files.private_key, files.cert_chain);
    }
    m.shared->tls.emplace(std::move(ctx));
    return {};
}

bool HttpServer::tls() const { return impl_->shared->tls.has_value(); }

namespace {

// Raises the soft descriptor limit towards the hard one so that `wanted` fit; returns how many
// connections fit in what the limit allows.
int fit_descriptor_limit(int wanted_connections) {
    rlimit limit{};
    if (getrlimit(RLIMIT_NOFILE, &limit) != 0) return wanted_connections;
    const rlim_t wanted = rlim_t(wanted_connections) + HttpServer::kReservedDescriptors;
    if (limit.rlim_cur != RLIM_INFINITY && limit.rlim_cur < wanted) {
        rlimit raised = limit;
        raised.rlim_cur =
            limit.rlim_max == RLIM_INFINITY ? wanted : std::min(limit.rlim_max, wanted);
        if (raised.rlim_cur > limit.rlim_cur && setrlimit(RLIMIT_NOFILE, &raised) == 0) {
            spdlog::info("http: raised the limit on open descriptors from {} to {}", limit.rlim_cur,
                         raised.rlim_cur);
            limit = raised;
        }
    }
    if (limit.rlim_cur == RLIM_INFINITY || limit.rlim_cur >= wanted) return wanted_connections;
    const int fits = std::max<int>(1, int(limit.rlim_cur) - HttpServer::kReservedDescriptors);
    spdlog::warn(
        "http: the process may open {} descriptors (hard limit {}); at most {} connections are "
        "taken instead of {}, more are answered 503 (raise it with `ulimit -n` or LimitNOFILE=)",
        limit.rlim_cur,
        limit.rlim_max == RLIM_INFINITY ? std::string("none") : std::to_string(limit.rlim_max),
        fits, wanted_connections);
    return fits;
}

}  // namespace

int HttpServer::max_connections() const {
    std::lock_guard<std::mutex> lock(impl_->shared->mutex);
    return impl_->shared->options.max_connections;
}

Result<int> HttpServer::listen(const std::string& host, int port) {
    Impl& m = *impl_;
    std::lock_guard<std::mutex> lock(m.lifecycle_mutex);
    if (port < 0 || port > 65535) {
        return make_error(ErrorCode::kInvalidArgument, "listen on {}:{}: no such port", host, port);
    }
    if (m.acceptor) {
        return make_error(ErrorCode::kInvalidArgument, "listen on {}:{}: already listening", host,
                          port);
    }
    if (m.stopped) {
        return make_error(ErrorCode::kInvalidArgument, "listen on {}:{}: the server is stopped",
                          host, port);
    }
    beast::error_code ec;
    tcp::endpoint endpoint;
    auto address = asio::ip::make_address(host, ec);
    if (!ec) {
        endpoint = tcp::endpoint(address, static_cast<unsigned short>(port));
    } else {
        tcp::resolver resolver(m.io);
        auto results = resolver.resolve(host, std::to_string(port), ec);
        if (ec || results.empty()) {
            return make_error(ErrorCode::kIo, "listen on {}:{}: cannot resolve '{}': {}", host,
                              port, host, ec ? ec.message() : "no address");
        }
        endpoint = results.begin()->endpoint();
    }
    tcp::acceptor acceptor(m.io);
    if (acceptor.open(endpoint.protocol(), ec); ec) {
        return make_error(ErrorCode::kIo, "listen on {}:{}: {}", host, port, ec.message());
    }
    acceptor.set_option(asio::socket_base::reuse_address(true), ec);
    if (acceptor.bind(endpoint, ec); ec) {
        return make_error(ErrorCode::kIo, "listen on {}:{}: {} (is another server using the port?)",
                          host, port, ec.message());
    }
    if (acceptor.listen(asio::socket_base::max_listen_connections, ec); ec) {
        return make_error(ErrorCode::kIo, "listen on {}:{}: {}", host, port, ec.message());
    }
    int bound = acceptor.local_endpoint(ec).port();
    if (ec) return make_error(ErrorCode::kIo, "listen on {}:{}: {}", host, port, ec.message());
    {
        std::lock_guard<std::mutex> shared_lock(m.shared->mutex);
        HttpServerOptions& o = m.shared->options;
        o.max_connections = fit_descriptor_limit(o.max_connections);
        o.max_connections_per_address = std::min(o.max_connections_per_address, o.max_connections);
    }
    m.acceptor.emplace(std::move(acceptor));
    m.accept_retry.emplace(m.io);
    if (m.started) asio::post(m.io, [&m] { m.accept(); });
    return bound;
}

void HttpServer::start() {
    Impl& m = *impl_;
    std::lock_guard<std::mutex> lock(m.lifecycle_mutex);
    if (m.started || m.stopped) return;
    m.started = true;
    m.work.emplace(asio::make_work_guard(m.io));
    if (m.acceptor) m.accept();
    for (int i = 0; i < m.shared->options.threads; ++i) m.threads.emplace_back([&m] { m.run(); });
}

void HttpServer::stop() {
    Impl& m = *impl_;
    {
        std::lock_guard<std::mutex> lock(m.lifecycle_mutex);
        if (m.stopped) return;
        m.stopped = true;
    }
    {
        // From here on a Respond posts nothing.
        std::lock_guard<std::mutex> lock(m.shared->mutex);
        m.shared->closed = true;
    }
    m.io.stop();
    for (std::thread& t : m.threads) {
        YAFRID_CHECK(t.get_id() != std::this_thread::get_id());  // stop() from a handler
        t.join();
    }
    m.threads.clear();
    // No io thread runs now, so the io objects can be closed from here.
    beast::error_code ec;
    if (m.acceptor) m.acceptor->close(ec);
    if (m.accept_retry) m.accept_retry->cancel();
    std::vector<std::shared_ptr<SessionBase>> live;
    {
        std::lock_guard<std::mutex> lock(m.shared->mutex);
        for (auto& [ptr, weak] : m.shared->sessions) {
            if (auto s = weak.lock()) live.push_back(std::move(s));
        }
    }
    for (auto& s : live) s->release_io();
    live.clear();
    m.work.reset();
}

boost::asio::io_context& HttpServer::io() { return impl_->io; }

std::vector<std::string> HttpServer::routes() const {
    std::shared_lock<std::shared_mutex> lock(impl_->shared->routes_mutex);
    std::vector<std::string> out;
    for (const auto& r : impl_->shared->routes) out.push_back(r->method + " " + r->pattern);
    return out;
}

}  // namespace yafrid
