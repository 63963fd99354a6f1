// Fuzzes what the server does with the bytes of a request before a handler sees it: Boost.Beast's
// parser with the server's limits, then our decoding of the target (percent-escapes, query).
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <map>
#include <string>
#include <vector>

#include "net/http_server.h"

namespace http = boost::beast::http;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    http::request_parser<http::string_body> parser;
    parser.header_limit(64 * 1024);
    parser.body_limit(1 << 20);
    parser.eager(true);
    boost::beast::error_code ec;
    size_t at = 0;
    while (at < size && !parser.is_done()) {
        size_t n = parser.put(boost::asio::buffer(data + at, size - at), ec);
        if (ec == http::error::need_more) break;
        if (ec || n == 0) return 0;
        at += n;
    }
    if (!parser.is_header_done()) return 0;
    const auto& m = parser.get();
    std::string target(m.target());
    std::string path;
    std::vector<std::string> segments;
    std::map<std::string, std::string> query;
    (void)yafrid::decode_request_target(target, path, segments, query);
    return 0;
}
