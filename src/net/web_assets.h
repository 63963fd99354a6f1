// The web interface's static files (the repository's web/ folder): read once when the server
// starts, served from memory with their media type, an ETag (a 304 when the browser has them)
// and the headers that keep the pages to their own origin.
#pragma once

#include <filesystem>
#include <map>
#include <string>

#include "net/http_server.h"
#include "util/error.h"

namespace yafrid {

class WebAssets {
  public:
    // Every file of `dir` (not its subfolders) whose name is safe ([A-Za-z0-9._-], no leading
    // dot) and whose extension has a known media type; at most 32 MiB in all. Errors name the
    // folder or file.
    static Result<WebAssets> load(const std::filesystem::path& dir);
    // The web interface shipped with Yafrid (share/yafrid/web, or $YAFRID_WEB).
    static Result<std::filesystem::path> default_path();

    // The file named `name`: 200 with its bytes, 304 when If-None-Match has its ETag, 404 JSON
    // for a name that is not one of them.
    HttpResponse serve(const std::string& name, const HttpRequest& request) const;
    bool has(const std::string& name) const { return files_.count(name) > 0; }
    size_t size() const { return files_.size(); }

    // Headers every page and file of ours carries: no framing, no sniffing, scripts and
    // connections only to this origin, no referrer.
    static void add_security_headers(HttpResponse& response);

  private:
    struct File {
        std::string content_type;
        std::string bytes;
        std::string etag;
    };
    std::map<std::string, File> files_;
};

}  // namespace yafrid
