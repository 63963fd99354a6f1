// The HTTP client on libcurl's easy API: one reused handle per client, so requests keep the
// connection alive.
#include "grid/http_client.h"

#include <curl/curl.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>

namespace yafrid {

namespace {

constexpr long kConnectTimeoutSeconds = 10;
constexpr size_t kErrorBodyLimit = 64 * 1024;  // what download() keeps of an error answer
constexpr size_t kMessageLimit = 300;          // what error_message_of() quotes of a raw body

void init_curl_once() {
    static std::once_flag once;
    std::call_once(once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
}

std::string lower(std::string s) {
    for (char& c : s) {
        if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
    }
    return s;
}

std::string trim(const std::string& s) {
    size_t b = s.find_first_not_of(" \t\r\n");
    if (b == std::string::npos) return "";
    size_t e = s.find_last_not_of(" \t\r\n");
    return s.substr(b, e - b + 1);
}

// Where a transfer's body goes: a string, or a file while the status is 2xx.
struct Sink {
    CURL* curl = nullptr;
    ClientResponse* response = nullptr;
    std::FILE* file = nullptr;  // null: keep the body in response->body
    int file_errno = 0;         // set when writing the file failed
};

size_t write_body(char* data, size_t size, size_t count, void* user) {
    auto* sink = static_cast<Sink*>(user);
    size_t n = size * count;
    if (sink->file) {
        long status = 0;
        curl_easy_getinfo(sink->curl, CURLINFO_RESPONSE_CODE, &status);
        if (status >= 200 && status < 300) {
            if (std::fwrite(data, 1, n, sink->file) != n) {
                sink->file_errno = errno;
                return 0;  // makes curl fail with CURLE_WRITE_ERROR
            }
            return n;
        }
        // An error answer is a message for the caller, not file content.
        size_t room = kErrorBodyLimit - std::min(kErrorBodyLimit, sink->response->body.size());
        sink->response->body.append(data, std::min(n, room));
        return n;
    }
    sink->response->body.append(data, n);
    return n;
}

size_t write_header(char* data, size_t size, size_t count, void* user) {
    auto* response = static_cast<ClientResponse*>(user);
    size_t n = size * count;
    std::string line(data, n);
    if (line.rfind("HTTP/", 0) == 0) {
        response->headers.clear();  // a new answer (after "100 Continue", say) starts afresh
        return n;
    }
    size_t colon = line.find(':');
    if (colon == std::string::npos) return n;
    std::string name = lower(trim(line.substr(0, colon)));
    std::string value = trim(line.substr(colon + 1));
    auto [it, inserted] = response->headers.emplace(name, value);
    if (!inserted) it->second += ", " + value;
    return n;
}

}  // namespace

// HttpClient Methods
bool is_loopback_host(const std::string& host) {
    if (host == "localhost" || host == "::1" || host == "[::1]") return true;
    return host.rfind("127.", 0) == 0 && host.find_first_not_of("0123456789.") == std::string::npos;
}

Status check_server_url(const std::string& url, const ClientTls& tls) {
    init_curl_once();
    CURLU* u = curl_url();
    if (!u) return make_error(ErrorCode::kInternal, "libcurl could not parse URLs");
    std::string scheme, host;
    char* part = nullptr;
    bool parsed = curl_url_set(u, CURLUPART_URL, url.c_str(), 0) == CURLUE_OK;
    if (parsed && curl_url_get(u, CURLUPART_SCHEME, &part, 0) == CURLUE_OK) {
        scheme = part;
        curl_free(part);
    }
    if (parsed && curl_url_get(u, CURLUPART_HOST, &part, 0) == CURLUE_OK) {
        host = part;
        curl_free(part);
    }
    curl_url_cleanup(u);
    if (!parsed || host.empty())
        return make_error(ErrorCode::kInvalidArgument,
                          "server URL '{}': expected https://HOST:PORT or http://HOST:PORT", url);
    if (scheme != "http" && scheme != "https")
        return make_error(ErrorCode::kInvalidArgument,
                          "server URL '{}': the scheme must be https or http, not '{}'", url,
                          scheme);
    if (scheme == "http" && !tls.insecure && !is_loopback_host(host))
        return make_error(ErrorCode::kInvalidArgument,
                          "server URL '{}': plain HTTP to another machine would send your token "
                          "in the clear; use https:// (with --ca-file for a private certificate "
                          "authority), or --insecure on a trusted network",
                          url);
    if (!tls.ca_file.empty() && !std::filesystem::is_regular_file(tls.ca_file))
        return make_error(ErrorCode::kInvalidArgument, "--ca-file {}: no such file", tls.ca_file);
    return {};
}

HttpClient::HttpClient(std::string base_url, int timeout_seconds, ClientTls tls)
    : base_url_(std::move(base_url)),
      tls_(std::move(tls)),
      url_ok_(check_server_url(base_url_, tls_)),
      timeout_seconds_(timeout_seconds) {
    init_curl_once();
    curl_ = curl_easy_init();
}

HttpClient::~HttpClient() {
    if (curl_) curl_easy_cleanup(static_cast<CURL*>(curl_));
}

namespace {

// One transfer on `curl`; the body goes to `file` if given, else into the response.
Result<ClientResponse> perform(CURL* curl, const std::string& method, const std::string& url,
                               const std::string& body, const std::string& content_type,
                               const std::map<std::string, std::string>& headers,
                               const std::string& token, int timeout_seconds, std::FILE* file,
                               const std::atomic<bool>* abort, const std::atomic<bool>* also,
                               const ClientTls& tls) {
    if (!curl) {
        return make_error(ErrorCode::kIo, "{} {}: libcurl could not create a handle", method, url);
    }
    // Reset forgets the last request's options but keeps its live connections.
    curl_easy_reset(curl);
    ClientResponse response;
    Sink sink{curl, &response, file, 0};
    curl_easy_setopt(curl, CURLOPT_URL, url.c_str());
    curl_easy_setopt(curl, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(curl, CURLOPT_CONNECTTIMEOUT, kConnectTimeoutSeconds);
    curl_easy_setopt(curl, CURLOPT_TIMEOUT, long(timeout_seconds > 0 ? timeout_seconds : 0));
    curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, write_body);
    curl_easy_setopt(curl, CURLOPT_WRITEDATA, &sink);
    curl_easy_setopt(curl, CURLOPT_HEADERFUNCTION, write_header);
    curl_easy_setopt(curl, CURLOPT_HEADERDATA, &response);
    // Only our two schemes, also after a redirect; TLS 1.2 at least, the peer always verified.
    curl_easy_setopt(curl, CURLOPT_PROTOCOLS_STR, "http,https");
    curl_easy_setopt(curl, CURLOPT_SSLVERSION, long(CURL_SSLVERSION_TLSv1_2));
    curl_easy_setopt(curl, CURLOPT_SSL_VERIFYPEER, 1L);
    curl_easy_setopt(curl, CURLOPT_SSL_VERIFYHOST, 2L);
    if (!tls.ca_file.empty()) curl_easy_setopt(curl, CURLOPT_CAINFO, tls.ca_file.c_str());
    const std::atomic<bool>* flags[2] = {abort, also};
    if (abort || also) {
        // Checked about once a second by libcurl, also while a long poll waits.
        curl_easy_setopt(curl, CURLOPT_NOPROGRESS, 0L);
        curl_easy_setopt(curl, CURLOPT_XFERINFODATA, flags);
        curl_easy_setopt(
            curl, CURLOPT_XFERINFOFUNCTION,
            +[](void* data, curl_off_t, curl_off_t, curl_off_t, curl_off_t) -> int {
                auto* f = static_cast<const std::atomic<bool>* const*>(data);
                return (f[0] && f[0]->load()) || (f[1] && f[1]->load()) ? 1 : 0;
            });
    }

    bool sends_body = !body.empty() || method == "POST" || method == "PUT" || method == "PATCH";
    if (method == "GET") {
        curl_easy_setopt(curl, CURLOPT_HTTPGET, 1L);
        sends_body = false;
    } else if (method == "HEAD") {
        curl_easy_setopt(curl, CURLOPT_NOBODY, 1L);
        sends_body = false;
    } else if (method == "POST") {
        curl_easy_setopt(curl, CURLOPT_POST, 1L);
    } else {
        curl_easy_setopt(curl, CURLOPT_CUSTOMREQUEST, method.c_str());
    }
    if (sends_body) {
        // With the size given, curl sends the bytes as they are, NULs included.
        curl_easy_setopt(curl, CURLOPT_POSTFIELDSIZE_LARGE, curl_off_t(body.size()));
        curl_easy_setopt(curl, CURLOPT_POSTFIELDS, body.data());
    }

    curl_slist* list = nullptr;
    auto add = [&list](const std::string& h) {
        if (curl_slist* l = curl_slist_append(list, h.c_str())) list = l;
    };
    if (sends_body && !content_type.empty()) add("Content-Type: " + content_type);
    add("Expect:");  // no 100-continue round trip before large bodies
    if (!token.empty()) add("Authorization: Bearer " + token);
    for (const auto& [name, value] : headers) add(name + ": " + value);
    curl_easy_setopt(curl, CURLOPT_HTTPHEADER, list);

    CURLcode rc = curl_easy_perform(curl);
    curl_easy_setopt(curl, CURLOPT_HTTPHEADER, nullptr);
    curl_slist_free_all(list);
    if (rc != CURLE_OK) {
        if (rc == CURLE_WRITE_ERROR && sink.file_errno != 0) {
            return make_error(ErrorCode::kIo, "{} {}: writing the file failed: {}", method, url,
                              std::strerror(sink.file_errno));
        }
        if (rc == CURLE_PEER_FAILED_VERIFICATION || rc == CURLE_SSL_CACERT_BADFILE) {
            return make_error(ErrorCode::kIo,
                              "{} {}: {} (the server's certificate is not trusted: give the "
                              "certificate authority's file with --ca-file)",
                              method, url, curl_easy_strerror(rc));
        }
        return make_error(ErrorCode::kIo, "{} {}: {}", method, url, curl_easy_strerror(rc));
    }
    long status = 0;
    curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &status);
    response.status = static_cast<int>(status);
    return response;
}

}  // namespace

Result<ClientResponse> HttpClient::request(const std::string& method, const std::string& path,
                                           const std::string& body, const std::string& content_type,
                                           const std::map<std::string, std::string>& headers) {
    if (!url_ok_.ok()) return url_ok_.error();
    return perform(static_cast<CURL*>(curl_), method, base_url_ + path, body, content_type, headers,
                   token_, timeout_seconds_, nullptr, abort_.flag, abort_.also, tls_);
}

Result<ClientResponse> HttpClient::download(const std::string& path, const std::string& file,
                                            const std::map<std::string, std::string>& headers) {
    if (!url_ok_.ok()) return url_ok_.error();
    std::string url = base_url_ + path;
    std::FILE* f = std::fopen(file.c_str(), "wb");
    if (!f) {
        return make_error(ErrorCode::kIo, "GET {}: cannot write '{}': {}", url, file,
                          std::strerror(errno));
    }
    auto r = perform(static_cast<CURL*>(curl_), "GET", url, "", "", headers, token_,
                     timeout_seconds_, f, abort_.flag, abort_.also, tls_);
    bool closed = std::fclose(f) == 0;
    int close_errno = errno;
    std::error_code ignored;
    if (!r.ok() || r->status < 200 || r->status >= 300) {
        std::filesystem::remove(file, ignored);
        return r;
    }
    if (!closed) {
        std::filesystem::remove(file, ignored);
        return make_error(ErrorCode::kIo, "GET {}: writing '{}' failed: {}", url, file,
                          std::strerror(close_errno));
    }
    return r;
}

std::string error_message_of(const ClientResponse& r) {
    auto j = nlohmann::json::parse(r.body, nullptr, false);
    if (j.is_object() && j.contains("error")) {
        const auto& e = j["error"];
        if (e.is_object() && e.contains("message") && e["message"].is_string()) {
            return e["message"].get<std::string>();
        }
        if (e.is_string()) return e.get<std::string>();
    }
    if (r.body.empty()) return "HTTP status " + std::to_string(r.status);
    if (r.body.size() <= kMessageLimit) return r.body;
    return r.body.substr(0, kMessageLimit) + "...";
}

}  // namespace yafrid
