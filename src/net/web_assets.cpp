// WebAssets (see web_assets.h).
#include "net/web_assets.h"

#include "util/files.h"
#include "util/hash.h"

namespace yafrid {

namespace {

constexpr size_t kMaxTotalBytes = size_t(32) << 20;

const char* media_type(const std::string& extension) {
    static const std::map<std::string, const char*> types = {
        {".html", "text/html; charset=utf-8"},
        {".js", "text/javascript; charset=utf-8"},
        {".mjs", "text/javascript; charset=utf-8"},
        {".css", "text/css; charset=utf-8"},
        {".svg", "image/svg+xml"},
        {".png", "image/png"},
        {".ico", "image/x-icon"},
        {".json", "application/json"},
        {".webmanifest", "application/manifest+json"},
        {".txt", "text/plain; charset=utf-8"},
        {".woff2", "font/woff2"},
    };
    auto it = types.find(extension);
    return it == types.end() ? nullptr : it->second;
}

bool safe_name(const std::string& name) {
    if (name.empty() || name.size() > 128 || name[0] == '.') return false;
    for (char c : name) {
        bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                  c == '.' || c == '-' || c == '_';
        if (!ok) return false;
    }
    return true;
}

}  // namespace

Result<WebAssets> WebAssets::load(const std::filesystem::path& dir) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (!fs::is_directory(dir, ec))
        return make_error(ErrorCode::kNotFound, "the web interface's folder {} is not a folder",
                          dir.string());
    WebAssets out;
    size_t total = 0;
    for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
        std::string name = e.path().filename().string();
        if (!e.is_regular_file(ec) || !safe_name(name)) continue;
        const char* type = media_type(e.path().extension().string());
        if (!type) continue;
        auto bytes = read_text_file(e.path());
        if (!bytes.ok()) return bytes.error();
        total += bytes->size();
        if (total > kMaxTotalBytes)
            return make_error(ErrorCode::kInvalidArgument,
                              "the web interface's folder {} holds more than {} MiB", dir.string(),
                              kMaxTotalBytes >> 20);
        File f{type, std::move(bytes.value()), ""};
        f.etag = fmt::format("\"{}\"", sha256_hex(f.bytes).substr(0, 32));
        out.files_.emplace(std::move(name), std::move(f));
    }
    if (ec)
        return make_error(ErrorCode::kIo, "cannot list the web interface's folder {}: {}",
                          dir.string(), ec.message());
    if (!out.has("index.html"))
        return make_error(ErrorCode::kNotFound, "the web interface's folder {} has no index.html",
                          dir.string());
    return out;
}

Result<std::filesystem::path> WebAssets::default_path() {
    auto p = shipped_path("web", "YAFRID_WEB");
    if (!p.ok()) return p.error().with_context("the web interface");
    return p;
}

void WebAssets::add_security_headers(HttpResponse& r) {
    r.headers.emplace_back("X-Content-Type-Options", "nosniff");
    r.headers.emplace_back("X-Frame-Options", "DENY");
    r.headers.emplace_back("Referrer-Policy", "no-referrer");
    r.headers.emplace_back("Content-Security-Policy",
                           "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; "
                           "script-src 'self'; connect-src 'self'; object-src 'none'; "
                           "base-uri 'none'; frame-ancestors 'none'; form-action 'self'");
}

HttpResponse WebAssets::serve(const std::string& name, const HttpRequest& request) const {
    auto it = files_.find(name);
    if (it == files_.end())
        return HttpResponse::error(404, "not_found",
                                   fmt::format("no such file of the web interface: {}", name));
    const File& f = it->second;
    HttpResponse r;
    r.content_type = f.content_type;
    r.headers.emplace_back("ETag", f.etag);
    // The browser keeps a copy but asks each time whether it is still current (a 304 is cheap),
    // so a new server version is seen at once.
    r.headers.emplace_back("Cache-Control", "no-cache");
    add_security_headers(r);
    std::string match = request.header("if-none-match");
    if (!match.empty() && (match == f.etag || match.find(f.etag) != std::string::npos)) {
        r.status = 304;
        return r;
    }
    r.body = f.bytes;
    return r;
}

}  // namespace yafrid
