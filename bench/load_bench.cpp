// A load generator for one `yafrid server`: plays many provider machines over loopback, each on a
// keep-alive connection of its own (Boost.Asio coroutines, one thread): they register, heartbeat
// every --heartbeat-seconds (the first at a random time in that period), and --workers of them
// long-poll for work and upload a small result for each unit they get, asking for their next unit
// in the upload's answer (?next=1; --separate-requests: not); with --batch N they lease N units
// at once (the work route's count=N) and return them in one request (the results route, which
// leases the next N in its answer). It stops by itself after
// --seconds and prints, per route, the answers' count, errors and p50/p99/p999 latency, the
// units leased and completed per second, and whether any unit was handed to two machines or any
// leased unit was not completed (exit status 1 on a double assignment or a duplicate result).
// Usage: bench_load --server http://127.0.0.1:PORT --token-file F [--providers N] [--workers W]
//                   [--seconds S] [--heartbeat-seconds H] [--poll-seconds P]
//                   [--separate-requests] [--batch N]
// (F: a provider or administrator account's token; the server needs --registrations-per-hour
// and --max-connections-per-address above N.)
#include <sys/resource.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "core/image.h"
#include "grid/wire.h"
#include "util/hash.h"

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using asio::awaitable;
using asio::use_awaitable;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

namespace {

struct Options {
    std::string server, token_file;
    int providers = 1000, workers = 16;
    double seconds = 30, heartbeat_seconds = 10;
    int poll_seconds = 5;
    bool separate_requests = false;  // no ?next=1: a work request for every unit
    int batch = 1;  // units a worker leases and returns at once (count=, the results route)
};

struct Route {
    std::vector<double> ms;
    int64_t errors = 0;
    std::map<int, int64_t> statuses;  // of the errors
};

struct Load {
    Options o;
    std::string host, port, account_token;
    Clock::time_point start, stop;
    std::map<std::string, Route> routes;
    int64_t leased = 0, completed = 0, registered = 0, register_failures = 0;
    int64_t next_with_upload = 0;  // units leased by an upload's answer
    // Each unit handed out, with how often, and each result the server called a duplicate:
    // with leases longer than the run, a unit handed out twice is a unit given to two machines.
    std::map<int64_t, int> handed_out;
    int64_t duplicates = 0;
    bool running = false;  // all registered: the measured run began
    std::mt19937 rng{12345};
};

struct Answer {
    int status = 0;  // 0: the connection failed
    std::string body;
};

// One request on the machine's connection (reopened if the server closed it).
awaitable<Answer> request(Load& load, beast::tcp_stream& stream, const std::string& route,
                          http::verb verb, const std::string& target, const std::string& token,
                          const std::string& body, const std::string& type = "application/json",
                          std::vector<std::pair<std::string, std::string>> headers = {}) {
    Answer a;
    const auto t0 = Clock::now();
    for (int attempt = 0; attempt < 2 && a.status == 0; ++attempt) {
        try {
            if (!stream.socket().is_open()) {
                tcp::resolver resolver(co_await asio::this_coro::executor);
                auto endpoints =
                    co_await resolver.async_resolve(load.host, load.port, use_awaitable);
                co_await stream.async_connect(endpoints, use_awaitable);
            }
            http::request<http::string_body> req{verb, target, 11};
            req.set(http::field::host, load.host);
            req.set(http::field::authorization, "Bearer " + token);
            req.set(http::field::content_type, type);
            for (const auto& [k, v] : headers) req.set(k, v);
            req.body() = body;
            req.prepare_payload();
            stream.expires_after(std::chrono::seconds(load.o.poll_seconds + 60));
            co_await http::async_write(stream, req, use_awaitable);
            beast::flat_buffer buffer;
            http::response<http::string_body> res;
            co_await http::async_read(stream, buffer, res, use_awaitable);
            a.status = int(res.result_int());
            a.body = std::move(res.body());
            if (!res.keep_alive()) stream.close();
        } catch (const std::exception&) {
            stream.close();
        }
    }
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    Route& r = load.routes[route];
    r.ms.push_back(ms);
    if (a.status < 200 || a.status >= 300) {
        ++r.errors;
        ++r.statuses[a.status];
    }
    co_return a;
}

awaitable<void> machine(Load& load, int index) {
    auto executor = co_await asio::this_coro::executor;
    beast::tcp_stream stream(executor);
    asio::steady_timer timer(executor);
    // (Arguments are made before co_await: GCC 12 miscompiles braced lists in a coroutine call.)
    json registration = json::object();
    registration["name"] = "load-" + std::to_string(index);
    registration["threads"] = 1;
    const std::string reg_body = registration.dump();
    Answer reg = co_await request(load, stream, "POST /api/v1/providers", http::verb::post,
                                  "/api/v1/providers", load.account_token, reg_body);
    if (reg.status != 201) {
        ++load.register_failures;
        co_return;
    }
    ++load.registered;
    // Every machine registers first; the measured run starts when the last one has (a farm
    // coming up at once is another load: the registrations' row of the table).
    while (load.registered + load.register_failures < load.o.providers) {
        timer.expires_after(std::chrono::milliseconds(20));
        co_await timer.async_wait(use_awaitable);
    }
    if (!load.running) {
        load.running = true;
        load.start = Clock::now();
        load.stop = load.start + std::chrono::duration_cast<Clock::duration>(
                                     std::chrono::duration<double>(load.o.seconds));
    }
    json j = json::parse(reg.body, nullptr, false);
    const std::string id = j.value("id", ""), token = j.value("token", "");
    const std::string base = "/api/v1/providers/" + id;
    const bool worker = index < load.o.workers;
    std::uniform_real_distribution<double> first(0.0, load.o.heartbeat_seconds);
    auto next_beat = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(first(load.rng)));
    std::vector<json> works;  // units in hand: leased by the work route or by the last answer
    const int batch = load.o.batch;
    // A unit's result as a provider makes it (zeros): with its edge sums after its pixels when
    // the assignment asks for them. Empty if the assignment has no usable region.
    auto result_of = [](const json& work) -> std::string {
        auto region = yafrid::region_from_json(work["region"], "region");
        if (!region.ok()) return {};
        const yafrid::Image pixels(region->width(), region->height());
        if (!work.value("edge_sums", false)) return yafrid::encode_tile(pixels);
        const json& settings = work["settings"];
        const yafrid::EdgeSums edges(*region, settings.value("width", 0),
                                     settings.value("height", 0));
        return yafrid::encode_tile_result(pixels, &edges);
    };
    while (Clock::now() < load.stop || !works.empty()) {
        if (worker && works.empty()) {
            const std::string target = base + "/work?wait=" + std::to_string(load.o.poll_seconds) +
                                       (batch > 1 ? "&count=" + std::to_string(batch) : "");
            Answer w = co_await request(load, stream, "POST /api/v1/providers/{id}/work",
                                        http::verb::post, target, token, "{}");
            if (w.status == 200) {
                json answer = json::parse(w.body, nullptr, false);
                if (batch == 1) {
                    works.push_back(std::move(answer));
                } else if (answer.is_object() && answer["units"].is_array()) {
                    for (json& u : answer["units"]) works.push_back(std::move(u));
                }
                load.leased += int64_t(works.size());
            }
        }
        // The next units come in the upload's answer, unless the run is over or
        // --separate-requests asks for the work route every time.
        const bool ask_next = !load.o.separate_requests && Clock::now() < load.stop;
        if (!works.empty() && batch == 1) {
            const json work = std::move(works.front());
            works.clear();
            const std::string tile = result_of(work);
            if (tile.empty()) continue;
            std::vector<std::pair<std::string, std::string>> headers;
            headers.emplace_back("X-Provider-Id", id);
            headers.emplace_back("X-Checksum", yafrid::sha256_hex(tile));
            const int64_t unit = work["unit_id"].get<int64_t>();
            ++load.handed_out[unit];
            const std::string target =
                "/api/v1/units/" + std::to_string(unit) + "/result" + (ask_next ? "?next=1" : "");
            Answer up = co_await request(load, stream, "PUT /api/v1/units/{id}/result",
                                         http::verb::put, target, token, tile,
                                         "application/octet-stream", std::move(headers));
            if (up.status == 200) {
                ++load.completed;
                if (up.body.find("\"duplicate\"") != std::string::npos) ++load.duplicates;
                json answer = json::parse(up.body, nullptr, false);
                if (ask_next && answer.is_object() && answer.contains("next") &&
                    answer["next"].is_object()) {
                    ++load.leased;
                    ++load.next_with_upload;
                    works.push_back(std::move(answer["next"]));
                }
            }
        } else if (!works.empty()) {
            // All of them in one request: a line of JSON, then each result's bytes.
            json entries = json::array();
            std::string bytes;
            for (const json& work : works) {
                const std::string tile = result_of(work);
                const int64_t unit = work["unit_id"].get<int64_t>();
                ++load.handed_out[unit];
                json e = json::object();
                e["unit"] = unit;
                e["size"] = tile.size();
                e["checksum"] = yafrid::sha256_hex(tile);
                entries.push_back(std::move(e));
                bytes += tile;
            }
            works.clear();
            json head = json::object();
            head["results"] = std::move(entries);
            const std::string body = head.dump() + "\n" + bytes;
            const std::string target =
                base + "/results" + (ask_next ? "?next=" + std::to_string(batch) : "");
            Answer up =
                co_await request(load, stream, "POST /api/v1/providers/{id}/results",
                                 http::verb::post, target, token, body, "application/octet-stream");
            if (up.status == 200) {
                json answer = json::parse(up.body, nullptr, false);
                if (answer.is_object() && answer["results"].is_array()) {
                    for (const json& r : answer["results"]) {
                        const std::string status = r.value("status", "");
                        if (status == "accepted" || status == "duplicate") ++load.completed;
                        if (status == "duplicate") ++load.duplicates;
                        if (status == "error") ++load.routes["result in a batch"].errors;
                    }
                }
                if (ask_next && answer.is_object() && answer["next"].is_array()) {
                    for (json& u : answer["next"]) works.push_back(std::move(u));
                    load.leased += int64_t(answer["next"].size());
                    load.next_with_upload += int64_t(answer["next"].size());
                }
            }
        }
        const bool holding = !works.empty();
        if (Clock::now() >= load.stop) {
            if (holding) continue;  // a unit leased by the last answer is completed, not left
            break;
        }
        if (Clock::now() >= next_beat || !worker) {
            if (!worker) {
                timer.expires_at(std::min(next_beat, load.stop));
                co_await timer.async_wait(use_awaitable);
                if (Clock::now() >= load.stop) break;
            }
            co_await request(load, stream, "POST /api/v1/providers/{id}/heartbeat",
                             http::verb::post, base + "/heartbeat", token, "{}");
            next_beat += std::chrono::duration_cast<Clock::duration>(
                std::chrono::duration<double>(load.o.heartbeat_seconds));
        }
    }
    // Leaving hands back anything held; a machine that does not leave would stay "online".
    co_await request(load, stream, "POST /api/v1/providers/{id}/leave", http::verb::post,
                     base + "/leave", token, "{}");
}

double percentile(std::vector<double>& v, double p) {
    if (v.empty()) return 0;
    size_t k = std::min(v.size() - 1, size_t(p * double(v.size() - 1) + 0.5));
    std::nth_element(v.begin(), v.begin() + long(k), v.end());
    return v[k];
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    CLI::App app{"Plays many provider machines against a yafrid server over loopback"};
    app.add_option("--server", o.server, "Server URL (http://HOST:PORT)")->required();
    app.add_option("--token-file", o.token_file, "A provider or administrator account's token")
        ->required();
    app.add_option("--providers", o.providers, "Machines to play")->check(CLI::Range(1, 100000));
    app.add_option("--workers", o.workers, "Of them, machines that take work")
        ->check(CLI::Range(0, 100000));
    app.add_option("--seconds", o.seconds, "How long")->check(CLI::Range(1.0, 3600.0));
    app.add_option("--heartbeat-seconds", o.heartbeat_seconds, "Each machine's heartbeat period")
        ->check(CLI::Range(0.1, 600.0));
    app.add_option("--poll-seconds", o.poll_seconds, "The workers' long-poll wait")
        ->check(CLI::Range(0, 600));
    app.add_option("--batch", o.batch,
                   "Units a worker leases and returns at once (the work route's count=, the "
                   "results route)")
        ->check(CLI::Range(1, 64));
    app.add_flag("--separate-requests", o.separate_requests,
                 "Ask the work route for every unit (no next unit in the upload's answer)");
    CLI11_PARSE(app, argc, argv);

    Load load;
    load.o = o;
    const std::string prefix = "http://";
    if (o.server.rfind(prefix, 0) != 0) {
        std::fprintf(stderr, "--server: expected http://HOST:PORT\n");
        return 2;
    }
    std::string hostport = o.server.substr(prefix.size());
    while (!hostport.empty() && hostport.back() == '/') hostport.pop_back();
    const size_t colon = hostport.rfind(':');
    load.host = hostport.substr(0, colon);
    load.port = colon == std::string::npos ? "80" : hostport.substr(colon + 1);
    std::ifstream tf(o.token_file);
    std::getline(tf, load.account_token);
    if (load.account_token.empty()) {
        std::fprintf(stderr, "--token-file %s: no token\n", o.token_file.c_str());
        return 2;
    }
    // One descriptor per machine, and some.
    rlimit nofile{};
    getrlimit(RLIMIT_NOFILE, &nofile);
    nofile.rlim_cur = nofile.rlim_max;
    setrlimit(RLIMIT_NOFILE, &nofile);
    if (rlim_t(o.providers + 64) > nofile.rlim_cur) {
        std::fprintf(stderr, "%d machines need more descriptors than the limit (%llu)\n",
                     o.providers, (unsigned long long)nofile.rlim_cur);
        return 2;
    }

    asio::io_context io(1);
    const auto began = Clock::now();
    for (int i = 0; i < o.providers; ++i) asio::co_spawn(io, machine(load, i), asio::detached);
    io.run();
    const double took = std::chrono::duration<double>(load.stop - load.start).count();
    std::printf("registering took %.1f s; then the run\n",
                std::chrono::duration<double>(load.start - began).count());

    std::printf(
        "machines %d (registered %lld, refused %lld), workers %d, %.0f s, heartbeat %.1f s\n",
        o.providers, (long long)load.registered, (long long)load.register_failures, o.workers,
        o.seconds, o.heartbeat_seconds);
    std::printf("| route | answers | errors | p50 ms | p99 ms | p999 ms | max ms |\n");
    std::printf("|---|---:|---:|---:|---:|---:|---:|\n");
    for (auto& [name, r] : load.routes) {
        std::string errors = std::to_string(r.errors);
        if (r.errors) {
            errors += " (";
            for (const auto& [status, n] : r.statuses)
                errors += std::to_string(status) + ":" + std::to_string(n) + " ";
            errors.back() = ')';
        }
        const double mx = r.ms.empty() ? 0 : *std::max_element(r.ms.begin(), r.ms.end());
        std::printf("| %s | %zu | %s | %.2f | %.2f | %.2f | %.2f |\n", name.c_str(), r.ms.size(),
                    errors.c_str(), percentile(r.ms, 0.5), percentile(r.ms, 0.99),
                    percentile(r.ms, 0.999), mx);
    }
    std::printf(
        "units leased %lld, completed %lld: %.0f completed per second over the %.1f s run\n",
        (long long)load.leased, (long long)load.completed, double(load.completed) / took, took);
    std::printf("units leased by an upload's answer: %lld\n", (long long)load.next_with_upload);
    int64_t twice = 0;
    for (const auto& [unit, n] : load.handed_out) twice += n > 1;
    std::printf(
        "units handed out twice: %lld; results refused as duplicates: %lld; units leased and "
        "not completed: %lld\n",
        (long long)twice, (long long)load.duplicates, (long long)(load.leased - load.completed));
    return twice == 0 && load.duplicates == 0 ? 0 : 1;
}
