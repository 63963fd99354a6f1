// Tests of HttpServer over real loopback sockets: routing, errors, limits, long polls.
#include "net/http_server.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <atomic>
#include <boost/asio.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "grid/http_client.h"
#include "raw_socket.h"

namespace yafrid {
namespace {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
}

// A server on 127.0.0.1 with a free port, started after `add_routes` ran.
struct TestServer {
    std::unique_ptr<HttpServer> server;
    int port = 0;

    explicit TestServer(const std::function<void(HttpServer&)>& add_routes,
                        HttpServerOptions options = {}) {
        server = std::make_unique<HttpServer>(options);
        add_routes(*server);
        auto p = server->listen("127.0.0.1", 0);
        EXPECT_TRUE(p.ok()) << p.error().message;
        port = p.ok() ? *p : 0;
        server->start();
    }
    std::string url() const { return "http://127.0.0.1:" + std::to_string(port); }
};

// Raw Socket Helpers (connect_raw is in raw_socket.h)
void send_all(int fd, const std::string& s) {
    size_t sent = 0;
    while (sent < s.size()) {
        ssize_t n = ::send(fd, s.data() + sent, s.size() - sent, MSG_NOSIGNAL);
        ASSERT_GT(n, 0);
        sent += size_t(n);
    }
}

// Reads one response (Content-Length framing), keeping extra bytes in `pending`. Empty if the
// connection closed or timed out first.
std::string read_response(int fd, std::string& pending) {
    char buf[4096];
    for (;;) {
        size_t end = pending.find("\r\n\r\n");
        if (end != std::string::npos) {
            size_t length = 0;
            size_t cl = pending.find("Content-Length: ");
            if (cl != std::string::npos && cl < end) length = std::stoul(pending.substr(cl + 16));
            if (pending.size() >= end + 4 + length) {
                std::string response = pending.substr(0, end + 4 + length);
                pending.erase(0, end + 4 + length);
                return response;
            }
        }
        ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
        if (n <= 0) return "";
        pending.append(buf, size_t(n));
    }
}

std::string read_response(int fd) {
    std::string pending;
    return read_response(fd, pending);
}

// True if the peer closes the connection (rather than the read timing out).
bool closed_by_peer(int fd) {
    char buf[4096];
    for (;;) {
        ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
        if (n == 0) return true;
        if (n < 0) return errno != EAGAIN && errno != EWOULDBLOCK;
    }
}

json body_json(const ClientResponse& r) { return json::parse(r.body, nullptr, false); }

void echo_routes(HttpServer& s) {
    auto echo = [](HttpRequest& req, Respond respond) {
        json j = {{"method", req.method},
                  {"path", req.path},
                  {"params", req.params},
                  {"query", req.query},
                  {"body", req.body},
                  {"remote", req.remote},
                  {"custom", req.header("x-custom")}};
        respond(HttpResponse::json(200, j.dump()));
    };
    s.route("GET", "/api/v1/projects/{id}/files/{name}", echo);
    s.route("POST", "/api/v1/projects/{id}/files/{name}", echo);
    s.route("GET", "/api/v1/blobs/{hash}", echo);
    s.route("POST", "/api/v1/blobs/missing", echo);
    s.route("GET", "/api/v1/health",
            [](HttpRequest&, Respond respond) { respond(HttpResponse::json(200, "{}")); });
}

// HttpServer Routing Tests
TEST(HttpServerTest, RoutesWithParamsAndDecodesPathAndQuery) {
    TestServer t(echo_routes);
    HttpClient client(t.url());
    auto r = client.request("GET", "/api/v1/projects/p%201/files/a%2Fb?x=1+2&y=%41%42&flag&e=", "",
                            "", {{"X-Custom", "Value"}});
    ASSERT_TRUE(r.ok()) << r.error().message;
    ASSERT_EQ(r->status, 200) << r->body;
    json j = body_json(*r);
    EXPECT_EQ(j["method"], "GET");
    EXPECT_EQ(j["path"], "/api/v1/projects/p 1/files/a/b");
    EXPECT_EQ(j["params"]["id"], "p 1");
    EXPECT_EQ(j["params"]["name"], "a/b");  // an escaped slash stays inside its segment
    EXPECT_EQ(j["query"]["x"], "1 2");
    EXPECT_EQ(j["query"]["y"], "AB");
    EXPECT_EQ(j["query"]["flag"], "");
    EXPECT_EQ(j["query"]["e"], "");
    EXPECT_EQ(j["custom"], "Value");
    EXPECT_EQ(j["remote"].get<std::string>().rfind("127.0.0.1:", 0), 0u);
    EXPECT_EQ(r->headers["content-type"], "application/json");

    auto p = client.post_json("/api/v1/projects/7/files/scene.glb", "{\"a\":1}");
    ASSERT_TRUE(p.ok()) << p.error().message;
    EXPECT_EQ(body_json(*p)["method"], "POST");
    EXPECT_EQ(body_json(*p)["body"], "{\"a\":1}");

    EXPECT_EQ(t.server->routes().size(), 5u);
    EXPECT_EQ(t.server->routes()[0], "GET /api/v1/projects/{id}/files/{name}");
}

TEST(HttpServerTest, LiteralSegmentWinsOverParameter) {
    TestServer t(echo_routes);
    HttpClient client(t.url());
    auto r = client.post_json("/api/v1/blobs/missing", "{}");
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->status, 200);
    EXPECT_TRUE(body_json(*r)["params"].empty());
    auto g = client.get("/api/v1/blobs/missing");  // GET only matches the parameter route
    ASSERT_TRUE(g.ok()) << g.error().message;
    EXPECT_EQ(g->status, 200);
    EXPECT_EQ(body_json(*g)["params"]["hash"], "missing");
}

TEST(HttpServerTest, UnknownPathIs404Json) {
    TestServer t(echo_routes);
    HttpClient client(t.url());
    for (const char* path : {"/nope", "/api/v1/health/extra", "/api/v1/blobs/"}) {
        auto r = client.get(path);
        ASSERT_TRUE(r.ok()) << r.error().message;
        EXPECT_EQ(r->status, 404) << path;
        EXPECT_EQ(body_json(*r)["error"]["code"], "not_found") << r->body;
        EXPECT_EQ(r->headers["content-type"], "application/json");
    }
}

TEST(HttpServerTest, WrongMethodIs405WithAllow) {
    TestServer t(echo_routes);
    HttpClient client(t.url());
    auto r = client.request("DELETE", "/api/v1/projects/3/files/x");
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->status, 405);
    EXPECT_EQ(r->headers["allow"], "GET, POST");
    EXPECT_EQ(body_json(*r)["error"]["code"], "method_not_allowed");
    // The connection stays usable after an error answer.
    auto ok = client.get("/api/v1/health");
    ASSERT_TRUE(ok.ok()) << ok.error().message;
    EXPECT_EQ(ok->status, 200);
}

TEST(HttpServerTest, BodyOverTheLimitIs413) {
    HttpServerOptions options;
    options.body_limit.bytes = 1024;
    TestServer t(echo_routes, options);
    HttpClient client(t.url());
    auto at_limit = client.post_json("/api/v1/blobs/missing", std::string(1024, 'a'));
    ASSERT_TRUE(at_limit.ok()) << at_limit.error().message;
    EXPECT_EQ(at_limit->status, 200);
    auto over = client.post_json("/api/v1/blobs/missing", std::string(4096, 'a'));
    ASSERT_TRUE(over.ok()) << over.error().message;
    EXPECT_EQ(over->status, 413);
    EXPECT_EQ(body_json(*over)["error"]["code"], "payload_too_large");
    // Far over: the answer still arrives before the connection closes.
    auto far_over = client.post_json("/api/v1/blobs/missing", std::string(8 << 20, 'a'));
    ASSERT_TRUE(far_over.ok()) << far_over.error().message;
    EXPECT_EQ(far_over->status, 413);
    // A new connection works.
    auto after = client.get("/api/v1/health");
    ASSERT_TRUE(after.ok()) << after.error().message;
    EXPECT_EQ(after->status, 200);
}

TEST(HttpServerTest, ExpectContinueGets100BeforeTheBody) {
    TestServer t(echo_routes);
    int fd = connect_raw(t.port);
    send_all(fd,
             "POST /api/v1/blobs/missing HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\n"
             "Expect: 100-continue\r\n\r\n");
    char buf[64];
    ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    ASSERT_GT(n, 0);
    EXPECT_EQ(std::string(buf, size_t(n)), "HTTP/1.1 100 Continue\r\n\r\n");
    send_all(fd, "hello");
    std::string response = read_response(fd);
    EXPECT_EQ(response.rfind("HTTP/1.1 200", 0), 0u) << response;
    EXPECT_NE(response.find("\"body\":\"hello\""), std::string::npos) << response;
    ::close(fd);
}

TEST(HttpServerTest, OversizedHeaderIs431) {
    TestServer t(echo_routes);
    HttpClient client(t.url());
    auto r =
        client.request("GET", "/api/v1/health", "", "", {{"X-Big", std::string(100 * 1024, 'b')}});
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->status, 431);
    EXPECT_EQ(body_json(*r)["error"]["code"], "header_too_large");
}

TEST(HttpServerTest, MalformedRequestGets400AndClose) {
    TestServer t(echo_routes);
    int fd = connect_raw(t.port);
    send_all(fd, "this is not http\r\n\r\n");
    std::string response = read_response(fd);
    EXPECT_EQ(response.rfind("HTTP/1.1 400", 0), 0u) << response;
    EXPECT_NE(response.find("\"code\":\"bad_request\""), std::string::npos) << response;
    EXPECT_TRUE(closed_by_peer(fd));
    ::close(fd);
}

TEST(HttpServerTest, MalformedPercentEncodingGets400) {
    TestServer t(echo_routes);
    HttpClient client(t.url());
    auto r = client.get("/api/v1/blobs/ab%zz");
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->status, 400);
}

TEST(HttpServerTest, HandlerThatThrowsGives500) {
    TestServer t([](HttpServer& s) {
        s.route("GET", "/boom", [](HttpRequest&, Respond) -> void {
            throw std::runtime_error("the handler broke");
        });
    });
    HttpClient client(t.url());
    auto r = client.get("/boom");
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->status, 500);
    EXPECT_EQ(body_json(*r)["error"]["code"], "internal");
    // What went wrong inside stays in the server's log.
    EXPECT_EQ(error_message_of(*r), "the server failed on this request");
    auto again = client.get("/boom");  // the server is still serving
    ASSERT_TRUE(again.ok()) << again.error().message;
    EXPECT_EQ(again->status, 500);
}

TEST(HttpServerTest, KeepAliveServesPipelinedRequestsInOrder) {
    TestServer t(echo_routes);
    int fd = connect_raw(t.port);
    send_all(fd,
             "GET /api/v1/blobs/one HTTP/1.1\r\nHost: x\r\n\r\n"
             "GET /api/v1/blobs/two HTTP/1.1\r\nHost: x\r\n\r\n");
    std::string pending;
    std::string first = read_response(fd, pending);
    std::string second = read_response(fd, pending);
    EXPECT_NE(first.find("\"hash\":\"one\""), std::string::npos) << first;
    EXPECT_NE(second.find("\"hash\":\"two\""), std::string::npos) << second;
    ::close(fd);
}

TEST(HttpServerTest, IdleConnectionIsClosed) {
    HttpServerOptions options;
    options.idle_timeout_seconds = 1;
    TestServer t(echo_routes, options);
    int fd = connect_raw(t.port);
    auto t0 = Clock::now();
    EXPECT_TRUE(closed_by_peer(fd));
    EXPECT_LT(seconds_since(t0), 3.0);
    ::close(fd);
}

// HttpServer Event Stream Tests
// Reads until `needle` has arrived (or the connection ends or times out); returns all read.
std::string read_until(int fd, const std::string& needle, std::string so_far = "") {
    char buf[4096];
    while (so_far.find(needle) == std::string::npos) {
        ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
        if (n <= 0) break;
        so_far.append(buf, size_t(n));
    }
    return so_far;
}

// A route whose handler answers with an event stream and keeps it for the test.
struct StreamRoute {
    std::mutex mutex;
    std::condition_variable cv;
    std::shared_ptr<EventStream> stream;
    void add(HttpServer& s) {
        s.route("GET", "/events", [this](HttpRequest&, Respond respond) {
            HttpResponse r = HttpResponse::event_stream([this](std::shared_ptr<EventStream> e) {
                e->send("hello", "first line\nsecond line");
                std::lock_guard<std::mutex> lock(mutex);
                stream = std::move(e);
                cv.notify_all();
            });
            r.headers.emplace_back("X-Custom", "kept");
            r.headers.emplace_back("X-Bad\r\nInjected", "dropped");
            respond(std::move(r));
        });
    }
    // Connects and asks for the stream; returns the socket.
    int open(int port) {
        int fd = connect_raw(port);
        send_all(fd, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n");
        return fd;
    }
    std::shared_ptr<EventStream> wait() {
        std::unique_lock<std::mutex> lock(mutex);
        cv.wait_for(lock, std::chrono::seconds(5), [&] { return stream != nullptr; });
        return stream;
    }
};

TEST(HttpServerTest, AnEventStreamSendsItsHeaderThenEachEventInOrder) {
    StreamRoute route;
    TestServer t([&](HttpServer& s) { route.add(s); });
    int fd = route.open(t.port);
    auto stream = route.wait();
    ASSERT_TRUE(stream);
    std::string got = read_until(fd, "second line\n\n");
    EXPECT_EQ(got.rfind("HTTP/1.1 200 OK\r\n", 0), 0u) << got;
    EXPECT_NE(got.find("Content-Type: text/event-stream\r\n"), std::string::npos) << got;
    EXPECT_NE(got.find("Cache-Control: no-store\r\n"), std::string::npos) << got;
    EXPECT_NE(got.find("X-Custom: kept\r\n"), std::string::npos) << got;
    EXPECT_EQ(got.find("Injected"), std::string::npos) << got;
    EXPECT_EQ(got.find("Content-Length"), std::string::npos) << got;
    // A multi-line payload is one event of several data lines.
    EXPECT_NE(got.find("\r\n\r\nevent: hello\ndata: first line\ndata: second line\n\n"),
              std::string::npos)
        << got;
    // CR, LF and CRLF all end a data line, as browsers read them; a name with a line break would
    // start a field of its own, and is not sent.
    EXPECT_TRUE(stream->send("cr", "a\rb\r\nc"));
    EXPECT_FALSE(stream->send("bad\nname", "x"));
    EXPECT_FALSE(stream->comment("two\rlines"));
    got = read_until(fd, "data: c\n\n", got);
    EXPECT_NE(got.find("event: cr\ndata: a\ndata: b\ndata: c\n\n"), std::string::npos) << got;
    EXPECT_EQ(got.find("bad"), std::string::npos) << got;
    // Events from another thread arrive in order.
    std::thread other([&] {
        for (int i = 0; i < 50; ++i) EXPECT_TRUE(stream->send("n", std::to_string(i)));
        EXPECT_TRUE(stream->comment("keepalive"));
    });
    other.join();
    got = read_until(fd, ": keepalive\n\n", got);
    size_t at = 0;
    for (int i = 0; i < 50; ++i) {
        size_t next = got.find("event: n\ndata: " + std::to_string(i) + "\n\n", at);
        ASSERT_NE(next, std::string::npos) << i << " missing or out of order";
        at = next;
    }
    // close() ends the connection.
    stream->close();
    EXPECT_TRUE(closed_by_peer(fd));
    EXPECT_FALSE(stream->open());
    EXPECT_FALSE(stream->send("late", "x"));
    ::close(fd);
}

TEST(HttpServerTest, AnEventStreamClosesWhenItsClientLeaves) {
    StreamRoute route;
    TestServer t([&](HttpServer& s) { route.add(s); });
    int fd = route.open(t.port);
    auto stream = route.wait();
    ASSERT_TRUE(stream);
    read_until(fd, "second line\n\n");
    ::close(fd);
    auto t0 = Clock::now();
    while (stream->open() && seconds_since(t0) < 5)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    EXPECT_FALSE(stream->open()) << "the stream did not see its client leave";
}

TEST(HttpServerTest, AnEventStreamWhoseClientDoesNotReadIsClosedAtTheBacklogLimit) {
    HttpServerOptions options;
    options.max_stream_backlog = 64 * 1024;
    StreamRoute route;
    TestServer t([&](HttpServer& s) { route.add(s); }, options);
    int fd = connect_raw(t.port);
    int small = 4096;
    ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof(small));
    send_all(fd, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n");
    auto stream = route.wait();
    ASSERT_TRUE(stream);
    // Nobody reads: the socket buffers fill, then the queue, then the server gives up.
    std::string chunk(16 * 1024, 'x');
    bool refused = false;
    for (int i = 0; i < 10000 && !refused; ++i) refused = !stream->send("big", chunk);
    EXPECT_TRUE(refused);
    EXPECT_FALSE(stream->open());
    ::close(fd);
}

TEST(HttpServerTest, StopClosesOpenEventStreams) {
    StreamRoute route;
    auto t = std::make_unique<TestServer>([&](HttpServer& s) { route.add(s); });
    int fd = route.open(t->port);
    auto stream = route.wait();
    ASSERT_TRUE(stream);
    auto t0 = Clock::now();
    t->server->stop();
    EXPECT_LT(seconds_since(t0), 3.0);
    EXPECT_TRUE(closed_by_peer(fd));
    EXPECT_FALSE(stream->send("after", "stop"));  // nothing is posted to a stopped server
    ::close(fd);
}

// HttpServer Long Poll Tests
TEST(HttpServerTest, ALongPollParkedOnTheOnlyThreadDoesNotHoldUpOthers) {
    HttpServerOptions options;
    options.threads = 1;
    std::mutex mutex;
    std::condition_variable cv;
    std::optional<Respond> parked;
    TestServer t(
        [&](HttpServer& s) {
            s.route("GET", "/wait", [&](HttpRequest&, Respond respond) {
                std::lock_guard<std::mutex> lock(mutex);
                parked = std::move(respond);
                cv.notify_all();
            });
            s.route("GET", "/ping", [](HttpRequest&, Respond respond) {
                respond(HttpResponse::json(200, "{\"pong\":true}"));
            });
        },
        options);

    std::atomic<int> wait_status{0};
    std::thread poller([&] {
        HttpClient client(t.url());
        auto r = client.get("/wait");
        wait_status = r.ok() ? r->status : -1;
    });
    {
        std::unique_lock<std::mutex> lock(mutex);
        cv.wait(lock, [&] { return parked.has_value(); });
    }
    // The only io thread serves others while the long poll waits.
    HttpClient client(t.url());
    for (int i = 0; i < 5; ++i) {
        auto r = client.get("/ping");
        ASSERT_TRUE(r.ok()) << r.error().message;
        EXPECT_EQ(r->status, 200);
    }
    EXPECT_EQ(wait_status, 0);  // still waiting
    (*parked)(HttpResponse::json(200, "{\"work\":\"later\"}"));
    poller.join();
    EXPECT_EQ(wait_status, 200);
}

TEST(HttpServerTest, TwoHundredWaitingLongPollsOnOneThreadAreAllAnswered) {
    constexpr int kPolls = 200;
    HttpServerOptions options;
    options.threads = 1;
    std::mutex mutex;
    std::condition_variable cv;
    std::vector<Respond> waiting;
    TestServer t(
        [&](HttpServer& s) {
            s.route("GET", "/wait", [&](HttpRequest&, Respond respond) {
                std::lock_guard<std::mutex> lock(mutex);
                waiting.push_back(std::move(respond));
                cv.notify_all();
            });
        },
        options);

    auto t0 = Clock::now();
    std::vector<int> fds;
    for (int i = 0; i < kPolls; ++i) {
        int fd = connect_raw(t.port);
        send_all(fd, "GET /wait HTTP/1.1\r\nHost: x\r\n\r\n");
        fds.push_back(fd);
    }
    std::vector<Respond> all;
    {
        std::unique_lock<std::mutex> lock(mutex);
        cv.wait_for(lock, std::chrono::seconds(5), [&] { return int(waiting.size()) == kPolls; });
        all.swap(waiting);
    }
    // Every poll reached its handler while none had been answered: none pinned the thread.
    EXPECT_EQ(int(all.size()), kPolls);
    for (Respond& respond : all) respond(HttpResponse::json(200, "{\"n\":200}"));
    int answered = 0;
    for (int fd : fds) {
        std::string response = read_response(fd);
        if (response.rfind("HTTP/1.1 200", 0) == 0 &&
            response.find("{\"n\":200}") != std::string::npos) {
            ++answered;
        }
        ::close(fd);
    }
    EXPECT_EQ(answered, kPolls);
    EXPECT_LT(seconds_since(t0), 5.0);
}

TEST(HttpServerTest, RespondFromAnotherThreadWorks) {
    std::mutex mutex;
    std::condition_variable cv;
    std::vector<std::thread> threads;
    int handled = 0;
    TestServer t([&](HttpServer& s) {
        s.route("GET", "/later", [&](HttpRequest& req, Respond respond) {
            std::string id = req.query["id"];
            std::lock_guard<std::mutex> lock(mutex);
            int n = ++handled;
            // The thread answers once the handler has done all it does (it may have returned).
            threads.emplace_back([respond, id, n, &mutex, &cv, &handled] {
                {
                    std::unique_lock<std::mutex> l(mutex);
                    cv.wait(l, [&] { return handled >= n; });
                }
                respond(HttpResponse::json(200, "{\"id\":\"" + id + "\"}"));
            });
            cv.notify_all();
        });
    });
    HttpClient client(t.url());
    for (int i = 0; i < 3; ++i) {
        auto r = client.get("/later?id=" + std::to_string(i));
        ASSERT_TRUE(r.ok()) << r.error().message;
        EXPECT_EQ(r->status, 200);
        EXPECT_EQ(body_json(*r)["id"], std::to_string(i));
    }
    std::lock_guard<std::mutex> lock(mutex);
    for (auto& th : threads) th.join();
}

TEST(HttpServerTest, RespondTwiceIsHarmless) {
    TestServer t([](HttpServer& s) {
        s.route("GET", "/twice", [](HttpRequest&, Respond respond) {
            respond(HttpResponse::json(200, "{\"first\":true}"));
            respond(HttpResponse::json(500, "{\"second\":true}"));
        });
    });
    HttpClient client(t.url());
    for (int i = 0; i < 3; ++i) {  // same connection: no stray second answer in between
        auto r = client.get("/twice");
        ASSERT_TRUE(r.ok()) << r.error().message;
        EXPECT_EQ(r->status, 200);
        EXPECT_EQ(r->body, "{\"first\":true}");
    }
}

TEST(HttpServerTest, StopWithOpenConnectionsReturnsPromptly) {
    std::mutex mutex;
    std::condition_variable parked;
    std::vector<Respond> stash;  // outlives the server on purpose
    TestServer t([&](HttpServer& s) {
        s.route("GET", "/wait", [&](HttpRequest&, Respond respond) {
            std::lock_guard<std::mutex> lock(mutex);
            stash.push_back(std::move(respond));
            parked.notify_all();
        });
    });
    int idle = connect_raw(t.port);
    int polling = connect_raw(t.port);
    send_all(polling, "GET /wait HTTP/1.1\r\nHost: x\r\n\r\n");
    {
        std::unique_lock<std::mutex> lock(mutex);
        parked.wait(lock, [&] { return !stash.empty(); });
    }
    auto t0 = Clock::now();
    t.server->stop();
    EXPECT_LT(seconds_since(t0), 1.0);
    EXPECT_TRUE(closed_by_peer(idle));
    EXPECT_TRUE(closed_by_peer(polling));
    t.server->stop();  // idempotent
    t.server.reset();
    // A Respond kept past the server's life does nothing.
    std::lock_guard<std::mutex> lock(mutex);
    ASSERT_EQ(stash.size(), 1u);
    stash[0](HttpResponse::json(200, "{}"));
    stash.clear();
    ::close(idle);
    ::close(polling);
}

TEST(HttpServerTest, ListenOnAPortInUseIsAnError) {
    TestServer t(echo_routes);
    HttpServer other;
    auto r = other.listen("127.0.0.1", t.port);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, ErrorCode::kIo);
    EXPECT_NE(r.error().message.find(std::to_string(t.port)), std::string::npos);
}

// HttpServer Limit Tests
TEST(HttpServerTest, ARouteWithItsOwnLimitTakesLargerBodiesThanTheDefault) {
    HttpServerOptions options;
    options.body_limit.bytes = 1024;
    TestServer t(
        [](HttpServer& s) {
            echo_routes(s);
            s.route(
                "PUT", "/api/v1/blobs/{hash}",
                [](HttpRequest& req, Respond respond) {
                    respond(HttpResponse::json(200, json{{"size", req.body.size()}}.dump()));
                },
                BodyLimit{8192, "max-upload-bytes"});
        },
        options);
    HttpClient client(t.url());
    auto upload = client.request("PUT", "/api/v1/blobs/abc", std::string(8192, 'u'),
                                 "application/octet-stream");
    ASSERT_TRUE(upload.ok()) << upload.error().message;
    EXPECT_EQ(upload->status, 200);
    EXPECT_EQ(body_json(*upload)["size"], 8192);
    // The same size on a route without a limit of its own: the default's 413, naming it.
    auto json_body = client.post_json("/api/v1/blobs/missing", std::string(4096, 'a'));
    ASSERT_TRUE(json_body.ok()) << json_body.error().message;
    EXPECT_EQ(json_body->status, 413);
    EXPECT_NE(error_message_of(*json_body).find("--max-request-bytes"), std::string::npos)
        << error_message_of(*json_body);
    auto over = client.request("PUT", "/api/v1/blobs/abc", std::string(8193, 'u'),
                               "application/octet-stream");
    ASSERT_TRUE(over.ok()) << over.error().message;
    EXPECT_EQ(over->status, 413);
    EXPECT_NE(error_message_of(*over).find("8192 bytes for PUT /api/v1/blobs/{hash}"),
              std::string::npos)
        << error_message_of(*over);
    EXPECT_NE(error_message_of(*over).find("--max-upload-bytes"), std::string::npos);
}

TEST(HttpServerTest, AChunkedBodyOverTheRouteLimitIs413) {
    HttpServerOptions options;
    options.body_limit.bytes = 1024;
    TestServer t(echo_routes, options);
    int fd = connect_raw(t.port);
    std::string chunk(800, 'c');
    send_all(fd,
             "POST /api/v1/blobs/missing HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n"
             "\r\n320\r\n" +
                 chunk + "\r\n320\r\n" + chunk + "\r\n0\r\n\r\n");
    std::string response = read_response(fd);
    EXPECT_EQ(response.rfind("HTTP/1.1 413", 0), 0u) << response;
    ::close(fd);
}

TEST(HttpServerTest, AHeaderThatTricklesInIsCutAtTheHeaderDeadline) {
    HttpServerOptions options;
    options.header_timeout_seconds = 1;
    options.idle_timeout_seconds = 60;  // each byte comes well within the idle timeout
    TestServer t(echo_routes, options);
    int fd = connect_raw(t.port);
    const std::string header = "GET /api/v1/health HTTP/1.1\r\nHost: x\r\nX-Slow: ";
    auto t0 = Clock::now();
    bool cut = false;
    // One byte every 100 ms, for up to 10 s: a slowloris client.
    for (int i = 0; i < 100 && !cut; ++i) {
        char c = i < int(header.size()) ? header[size_t(i)] : 'a';
        cut = ::send(fd, &c, 1, MSG_NOSIGNAL) != 1;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        char buf[16];
        ssize_t n = ::recv(fd, buf, sizeof(buf), MSG_DONTWAIT);
        if (n == 0) cut = true;
    }
    EXPECT_TRUE(cut) << "the connection stayed open while the header trickled in";
    EXPECT_LT(seconds_since(t0), 5.0);
    ::close(fd);
    // Others are still served.
    HttpClient client(t.url());
    auto ok = client.get("/api/v1/health");
    ASSERT_TRUE(ok.ok()) << ok.error().message;
    EXPECT_EQ(ok->status, 200);
}

TEST(HttpServerTest, ABodyThatTricklesInIs408) {
    HttpServerOptions options;
    options.body_grace_seconds = 1;
    options.min_body_rate = 1000;
    TestServer t(echo_routes, options);
    int fd = connect_raw(t.port);
    send_all(fd,
             "POST /api/v1/blobs/missing HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n\r\n");
    std::string response;
    for (int i = 0; i < 50 && response.empty(); ++i) {  // 10 bytes every 100 ms: 100 bytes/s
        if (::send(fd, "0123456789", 10, MSG_NOSIGNAL) != 10) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        char buf[4096];
        ssize_t n = ::recv(fd, buf, sizeof(buf), MSG_DONTWAIT);
        if (n > 0) response.assign(buf, size_t(n));
    }
    EXPECT_EQ(response.rfind("HTTP/1.1 408", 0), 0u) << response;
    EXPECT_NE(response.find("too slowly"), std::string::npos) << response;
    ::close(fd);
}

TEST(HttpServerTest, ConnectionsOverThePerAddressLimitAre503) {
    HttpServerOptions options;
    options.max_connections_per_address = 2;
    TestServer t(echo_routes, options);
    int a = connect_raw(t.port);
    int b = connect_raw(t.port);
    // Both are served (and so counted) before the third comes.
    for (int fd : {a, b}) {
        send_all(fd, "GET /api/v1/health HTTP/1.1\r\nHost: x\r\n\r\n");
        EXPECT_EQ(read_response(fd).rfind("HTTP/1.1 200", 0), 0u);
    }
    int c = connect_raw(t.port);
    send_all(c, "GET /api/v1/health HTTP/1.1\r\nHost: x\r\n\r\n");
    std::string refused = read_response(c);
    EXPECT_EQ(refused.rfind("HTTP/1.1 503", 0), 0u) << refused;
    EXPECT_NE(refused.find("too many connections from 127.0.0.1"), std::string::npos) << refused;
    ::close(c);
    // A closed connection frees its place.
    ::close(a);
    std::string served;
    for (int i = 0; i < 50 && served.rfind("HTTP/1.1 200", 0) != 0; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        int d = connect_raw(t.port);
        send_all(d, "GET /api/v1/health HTTP/1.1\r\nHost: x\r\n\r\n");
        served = read_response(d);
        ::close(d);
    }
    EXPECT_EQ(served.rfind("HTTP/1.1 200", 0), 0u) << served;
    ::close(b);
}

// A soft descriptor limit under what max_connections needs is raised at listen (up to the hard
// limit), and the server keeps the connections it was asked for. (The hard limit lowering the
// cap is tested with a real process in tests/e2e/grid_faults_test.sh: lowering it here could not
// be undone.)
TEST(HttpServerTest, ListenRaisesTheSoftDescriptorLimitForItsConnections) {
    rlimit before{};
    ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &before), 0);
    const rlim_t wanted = 1000 + HttpServer::kReservedDescriptors;
    if (before.rlim_max != RLIM_INFINITY && before.rlim_max < wanted) {
        GTEST_SKIP() << "the hard descriptor limit (" << before.rlim_max << ") is under " << wanted;
    }
    rlimit low = before;
    low.rlim_cur = 300;
    ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &low), 0);
    HttpServerOptions options;
    options.max_connections = 1000;
    {
        TestServer t(echo_routes, options);
        rlimit now{};
        ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &now), 0);
        EXPECT_GE(now.rlim_cur, wanted);
        EXPECT_EQ(t.server->max_connections(), 1000);
    }
    EXPECT_EQ(setrlimit(RLIMIT_NOFILE, &before), 0);
}

// HttpServer TLS Tests
// A self-signed certificate for localhost and 127.0.0.1, made by the openssl command.
struct TestCertificate {
    std::filesystem::path dir;
    std::filesystem::path cert, key;
    bool made = false;
    TestCertificate() {
        dir = std::filesystem::temp_directory_path() /
              ("yafrid-tls-" + std::to_string(::getpid()) + "-" +
               std::to_string(Clock::now().time_since_epoch().count()));
        std::filesystem::create_directories(dir);
        cert = dir / "cert.pem";
        key = dir / "key.pem";
        std::string cmd =
            "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 "
            "-nodes -days 2 -subj /CN=localhost "
            "-addext subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout '" +
            key.string() + "' -out '" + cert.string() + "' 2>/dev/null";
        made = std::system(cmd.c_str()) == 0;
    }
    ~TestCertificate() {
        std::error_code ec;
        std::filesystem::remove_all(dir, ec);
    }
};

TEST(HttpServerTlsTest, ServesHttpsToAClientThatTrustsTheCertificate) {
    TestCertificate c;
    ASSERT_TRUE(c.made) << "openssl could not make a test certificate";
    HttpServer server;
    echo_routes(server);
    ASSERT_TRUE(server.use_tls({c.cert.string(), c.key.string()}).ok());
    EXPECT_TRUE(server.tls());
    auto port = server.listen("127.0.0.1", 0);
    ASSERT_TRUE(port.ok());
    server.start();
    std::string url = "https://127.0.0.1:" + std::to_string(*port);

    HttpClient trusting(url, 10, ClientTls{c.cert.string(), false});
    for (int i = 0; i < 3; ++i) {  // keep-alive over TLS
        auto r = trusting.post_json("/api/v1/blobs/missing", "hello");
        ASSERT_TRUE(r.ok()) << r.error().message;
        EXPECT_EQ(r->status, 200);
        EXPECT_EQ(body_json(*r)["body"], "hello");
    }
    // Without the certificate authority the client refuses the server, and says why.
    HttpClient doubting(url, 10);
    auto refused = doubting.get("/api/v1/health");
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("--ca-file"), std::string::npos)
        << refused.error().message;
    // Plain HTTP to the TLS port gets nowhere, and the server goes on.
    HttpClient plain("http://127.0.0.1:" + std::to_string(*port), 5);
    auto garbled = plain.get("/api/v1/health");
    EXPECT_TRUE(!garbled.ok() || garbled->status != 200);
    auto still = trusting.get("/api/v1/health");
    ASSERT_TRUE(still.ok()) << still.error().message;
    EXPECT_EQ(still->status, 200);
    server.stop();
}

TEST(HttpServerTlsTest, OldProtocolVersionsAreRefused) {
    TestCertificate c;
    ASSERT_TRUE(c.made);
    HttpServer server;
    echo_routes(server);
    ASSERT_TRUE(server.use_tls({c.cert.string(), c.key.string()}).ok());
    auto port = server.listen("127.0.0.1", 0);
    ASSERT_TRUE(port.ok());
    server.start();
    auto handshake = [&](const std::string& version) {
        std::string cmd = "openssl s_client -connect 127.0.0.1:" + std::to_string(*port) + " " +
                          version + " </dev/null >/dev/null 2>&1";
        return std::system(cmd.c_str()) == 0;
    };
    EXPECT_TRUE(handshake("-tls1_2"));
    EXPECT_TRUE(handshake("-tls1_3"));
    EXPECT_FALSE(handshake("-tls1_1"));
    server.stop();
}

TEST(HttpServerTlsTest, BadCertificateOrKeyFilesAreNamed) {
    TestCertificate c;
    ASSERT_TRUE(c.made);
    HttpServer server;
    auto missing = server.use_tls({(c.dir / "nope.pem").string(), c.key.string()});
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.error().message.find("--tls-cert"), std::string::npos);
    EXPECT_NE(missing.error().message.find("nope.pem"), std::string::npos);
    auto swapped = server.use_tls({c.cert.string(), c.cert.string()});
    ASSERT_FALSE(swapped.ok());
    EXPECT_NE(swapped.error().message.find("--tls-key"), std::string::npos);
    TestCertificate other;
    ASSERT_TRUE(other.made);
    auto mismatched = server.use_tls({c.cert.string(), other.key.string()});
    ASSERT_FALSE(mismatched.ok());
    EXPECT_NE(mismatched.error().message.find("--tls-key"), std::string::npos);
    EXPECT_NE(mismatched.error().message.find("key of the certificate in"), std::string::npos)
        << mismatched.error().message;
}

TEST(ClientUrlTest, PlainHttpOnlyToLoopbackUnlessInsecure) {
    EXPECT_TRUE(check_server_url("http://127.0.0.1:8080", {}).ok());
    EXPECT_TRUE(check_server_url("http://localhost:8080", {}).ok());
    EXPECT_TRUE(check_server_url("http://[::1]:8080", {}).ok());
    EXPECT_TRUE(check_server_url("https://render.example.org", {}).ok());
    auto remote = check_server_url("http://render.example.org:8080", {});
    ASSERT_FALSE(remote.ok());
    EXPECT_NE(remote.error().message.find("in the clear"), std::string::npos);
    EXPECT_TRUE(check_server_url("http://render.example.org:8080", {"", true}).ok());
    EXPECT_FALSE(check_server_url("http://127.0.0.1.example.org", {}).ok());
    EXPECT_FALSE(check_server_url("file:///etc/passwd", {}).ok());
    EXPECT_FALSE(check_server_url("not a url", {}).ok());
    EXPECT_FALSE(check_server_url("https://x.org", {"/no/such/ca.pem", false}).ok());
    // A client with a refused URL sends nothing and says why.
    HttpClient client("http://render.example.org:8080");
    auto r = client.get("/api/v1/health");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
}

// HttpResponse Tests
TEST(HttpResponseTest, FromErrorMapsCodesToStatuses) {
    EXPECT_EQ(HttpResponse::from_error(Error(ErrorCode::kInvalidArgument, "m")).status, 400);
    EXPECT_EQ(HttpResponse::from_error(Error(ErrorCode::kParse, "m")).status, 400);
    EXPECT_EQ(HttpResponse::from_error(Error(ErrorCode::kNotFound, "m")).status, 404);
    EXPECT_EQ(HttpResponse::from_error(Error(ErrorCode::kPermission, "m")).status, 403);
    EXPECT_EQ(HttpResponse::from_error(Error(ErrorCode::kUnsupported, "m")).status, 422);
    EXPECT_EQ(HttpResponse::from_error(Error(ErrorCode::kIo, "m")).status, 500);
    EXPECT_EQ(HttpResponse::from_error(Error(ErrorCode::kInternal, "m")).status, 500);
    HttpResponse r = HttpResponse::from_error(Error(ErrorCode::kNotFound, "no project 4"));
    json j = json::parse(r.body);
    EXPECT_EQ(j["error"]["code"], "not_found");
    EXPECT_EQ(j["error"]["message"], "no project 4");
    EXPECT_EQ(r.content_type, "application/json");
}

TEST(HttpResponseTest, ErrorBodyWithInvalidUtf8IsStillJson) {
    HttpResponse r = HttpResponse::error(400, "bad", std::string("file \xff\xfe"));
    EXPECT_FALSE(json::parse(r.body, nullptr, false).is_discarded());
}

}  // namespace
}  // namespace yafrid
