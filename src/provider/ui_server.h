// The provider's visual mode: `yafrid provider --ui [ADDRESS]` serves a page on loopback that
// shows the unit being rendered as its tiles finish, the provider's state and figures, and lets
// the user pause, resume, and set the threads and working hours while it runs.
//
// It answers only on loopback and only to loopback names (the Host header: a page from another
// site cannot reach it by rebinding a name of its own), and changes are POSTs that must carry
// the X-Yafrid-Ui header, which no cross-site form can send and no cross-site script may without
// a CORS preflight it never answers.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "net/http_server.h"
#include "net/web_assets.h"
#include "provider/control.h"
#include "util/error.h"

namespace yafrid {

// "PORT", "HOST:PORT" or "[HOST]:PORT" with HOST one of 127.0.0.1, ::1 and localhost (empty:
// 127.0.0.1:8090). Errors say what is wrong, and why only loopback.
struct UiAddress {
    std::string host = "127.0.0.1";
    int port = 8090;
};
Result<UiAddress> parse_ui_address(const std::string& text);

class ProviderUi {
  public:
    // Serves `control` at `address` with the pages of `web_dir` (provider.html and the files it
    // uses). Errors name the address or the folder.
    static Result<std::unique_ptr<ProviderUi>> start(ProviderControl& control,
                                                     const UiAddress& address,
                                                     const std::filesystem::path& web_dir);
    ~ProviderUi();
    int port() const { return port_; }
    std::string url() const;
    void stop();

  private:
    ProviderUi(ProviderControl& control, WebAssets assets, std::string host)
        : control_(control), assets_(std::move(assets)), host_(std::move(host)) {}
    void add_routes();
    // Whether `request` may be served: a loopback Host naming our port, and for changes the
    // X-Yafrid-Ui header and (if sent) our own Origin. Otherwise the 403 to send.
    std::optional<HttpResponse> refuse(const HttpRequest& request, bool change) const;

    ProviderControl& control_;
    WebAssets assets_;
    std::string host_;
    int port_ = 0;
    HttpServer server_;
};

}  // namespace yafrid
