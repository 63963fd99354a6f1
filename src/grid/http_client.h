// HTTP client for providers and the CLI, on libcurl (proxies and TLS come with it).
#pragma once

#include <atomic>
#include <map>
#include <string>

#include "util/error.h"

namespace yafrid {

struct ClientResponse {
    int status = 0;
    std::string body;
    std::map<std::string, std::string> headers;  // names in lower case
};

// How a client checks the server. HTTPS always verifies the server's certificate, against the
// system's certificate authorities or `ca_file`; plain HTTP goes only to loopback addresses
// unless `insecure` (it would send tokens in the clear).
struct ClientTls {
    std::string ca_file;  // PEM file of the certificate authorities to trust
    bool insecure = false;
};

// "localhost", 127.x.y.z, ::1 (with or without brackets).
bool is_loopback_host(const std::string& host);
// Whether a client with `tls` may call `url`: an https or http URL, and http only to loopback
// unless insecure. The error says what to do instead.
Status check_server_url(const std::string& url, const ClientTls& tls);

class HttpClient {
  public:
    // `base_url` like "http://127.0.0.1:8080"; paths passed to request() are appended.
    explicit HttpClient(std::string base_url, int timeout_seconds = 60, ClientTls tls = {});
    ~HttpClient();
    HttpClient(const HttpClient&) = delete;
    HttpClient& operator=(const HttpClient&) = delete;

    void set_bearer_token(const std::string& token) { token_ = token; }
    void set_timeout(int seconds) { timeout_seconds_ = seconds; }
    // A request in flight gives up (an Error of kind kIo) soon after *flag (or *also) becomes
    // true.
    void set_abort_flag(const std::atomic<bool>* flag, const std::atomic<bool>* also = nullptr) {
        abort_ = AbortFlags{flag, also};
    }
    const std::string& base_url() const { return base_url_; }

    // Any method; a transport failure (refused, timeout, DNS) is an Error of kind kIo that names
    // the URL; an HTTP error status is a normal response.
    Result<ClientResponse> request(const std::string& method, const std::string& path,
                                   const std::string& body = "",
                                   const std::string& content_type = "application/json",
                                   const std::map<std::string, std::string>& headers = {});
    Result<ClientResponse> get(const std::string& path) { return request("GET", path); }
    Result<ClientResponse> post_json(const std::string& path, const std::string& json) {
        return request("POST", path, json);
    }
    // Downloads to a file (streamed; the file is removed on failure).
    Result<ClientResponse> download(const std::string& path, const std::string& file,
                                    const std::map<std::string, std::string>& headers = {});

  private:
    std::string base_url_;
    ClientTls tls_;
    Status url_ok_;  // check_server_url of base_url_, refused on every request
    std::string token_;
    int timeout_seconds_;
    struct AbortFlags {
        const std::atomic<bool>* flag = nullptr;
        const std::atomic<bool>* also = nullptr;
    };
    AbortFlags abort_;
    void* curl_ = nullptr;  // CURL*, reused for keep-alive
};

// The message of an error response body ({"error": {"message": ...}}), or the raw body.
std::string error_message_of(const ClientResponse& r);

}  // namespace yafrid
