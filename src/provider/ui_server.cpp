// ProviderUi (see ui_server.h).
#include "provider/ui_server.h"

#include <chrono>
#include <set>

#include "grid/field_reader.h"
#include "grid/wire.h"
#include "util/parse.h"

namespace yafrid {

namespace {

// The files provider.html uses; the server's own pages are not served here.
const std::set<std::string>& page_files() {
    static const std::set<std::string> files = {"provider.html", "provider.js", "ui.js",
                                                "style.css", "icon.svg"};
    return files;
}

bool loopback_host(const std::string& host) {
    return host == "127.0.0.1" || host == "::1" || host == "localhost";
}

int minute_now() { return local_minute_of_day(wall_clock_ms()); }

HttpResponse secured(HttpResponse r) {
    WebAssets::add_security_headers(r);
    r.headers.emplace_back("Cache-Control", "no-store");
    return r;
}

}  // namespace

Result<UiAddress> parse_ui_address(const std::string& text) {
    UiAddress a;
    if (text.empty()) return a;
    std::string host, port = text;
    if (text[0] == '[') {
        size_t close = text.find(']');
        if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':')
            return make_error(ErrorCode::kInvalidArgument,
                              "--ui '{}': expected [HOST]:PORT, HOST:PORT or PORT", text);
        host = text.substr(1, close - 1);
        port = text.substr(close + 2);
    } else if (size_t colon = text.rfind(':'); colon != std::string::npos) {
        host = text.substr(0, colon);
        port = text.substr(colon + 1);
    }
    if (!host.empty()) {
        if (!loopback_host(host))
            return make_error(ErrorCode::kInvalidArgument,
                              "--ui '{}': the provider's page listens on loopback only "
                              "(127.0.0.1, ::1 or localhost); to watch another machine, forward "
                              "its port (ssh -L 8090:127.0.0.1:8090 MACHINE)",
                              text);
        a.host = host == "localhost" ? "127.0.0.1" : host;
    }
    auto p = parse_integer(port, "--ui's port", 0, 65535);
    if (!p.ok())
        return make_error(ErrorCode::kInvalidArgument,
                          "--ui '{}': the port must be a number from 0 to 65535 (0: any free port)",
                          text);
    a.port = int(*p);
    return a;
}

Result<std::unique_ptr<ProviderUi>> ProviderUi::start(ProviderControl& control,
                                                      const UiAddress& address,
                                                      const std::filesystem::path& web_dir) {
    auto assets = WebAssets::load(web_dir);
    if (!assets.ok()) return assets.error();
    if (!assets->has("provider.html") || !assets->has("provider.js"))
        return make_error(ErrorCode::kNotFound,
                          "the provider's page (provider.html, provider.js) is not in {}",
                          web_dir.string());
    std::unique_ptr<ProviderUi> ui(new ProviderUi(control, std::move(*assets), address.host));
    ui->add_routes();
    auto port = ui->server_.listen(address.host, address.port);
    if (!port.ok())
        return make_error(port.error().code, "--ui {}:{}: {}", address.host, address.port,
                          port.error().message);
    ui->port_ = *port;
    ui->server_.start();
    return ui;
}

ProviderUi::~ProviderUi() { stop(); }

void ProviderUi::stop() { server_.stop(); }

std::string ProviderUi::url() const {
    std::string host = host_.find(':') != std::string::npos ? "[" + host_ + "]" : host_;
    return "http://" + host + ":" + std::to_string(port_) + "/";
}

std::optional<HttpResponse> ProviderUi::refuse(const HttpRequest& request, bool change) const {
    std::string port = ":" + std::to_string(port_);
    std::string host = request.header("host");
    bool host_ok = false;
    for (const char* name : {"127.0.0.1", "localhost", "[::1]"})
        if (host == name + port) host_ok = true;
    if (!host_ok)
        return HttpResponse::error(403, "forbidden",
                                   "the provider's page answers only to a loopback name and its "
                                   "port (Host: 127.0.0.1" +
                                       port + ")");
    if (!change) return std::nullopt;
    if (request.header("x-yafrid-ui") != "1")
        return HttpResponse::error(403, "forbidden",
                                   "a change needs the header X-Yafrid-Ui: 1 (the page sends it)");
    std::string origin = request.header("origin");
    if (!origin.empty() && origin != "http://" + host)
        return HttpResponse::error(403, "forbidden",
                                   "a change from another origin (" + origin + ") is refused");
    return std::nullopt;
}

void ProviderUi::add_routes() {
    // The page's files come with their own headers (WebAssets: security headers, ETag,
    // no-cache); the API's answers get the security headers and no-store.
    auto get = [this](const std::string& pattern, std::function<HttpResponse(HttpRequest&)> f,
                      bool file = false) {
        server_.route("GET", pattern, [this, f, file](HttpRequest& request, Respond respond) {
            if (auto no = refuse(request, false)) return respond(secured(*no));
            respond(file ? f(request) : secured(f(request)));
        });
    };
    auto change = [this](const std::string& pattern, std::function<HttpResponse(HttpRequest&)> f) {
        server_.route(
            "POST", pattern,
            [this, f](HttpRequest& request, Respond respond) {
                if (auto no = refuse(request, true)) return respond(secured(*no));
                respond(secured(f(request)));
            },
            BodyLimit{4096, "the provider page's request limit (4 KiB)"});
    };
    get(
        "/", [this](HttpRequest& r) { return assets_.serve("provider.html", r); }, true);
    get(
        "/app/{file}",
        [this](HttpRequest& r) {
            const std::string& name = r.params["file"];
            if (!page_files().count(name))
                return secured(
                    HttpResponse::error(404, "not_found", "no such file of the provider's page"));
            return assets_.serve(name, r);
        },
        true);
    get("/api/status", [this](HttpRequest&) {
        return HttpResponse::json(200, control_.status(minute_now()).dump());
    });
    get("/api/preview.png", [this](HttpRequest&) {
        auto png = control_.preview_png();
        if (!png.ok()) return HttpResponse::from_error(png.error());
        HttpResponse r;
        r.content_type = "image/png";
        r.body = std::move(*png);
        return r;
    });
    auto state = [this] { return HttpResponse::json(200, control_.status(minute_now()).dump()); };
    change("/api/pause", [this, state](HttpRequest&) {
        control_.set_paused(true);
        return state();
    });
    change("/api/resume", [this, state](HttpRequest&) {
        control_.set_paused(false);
        return state();
    });
    // {"threads": N, "hours": "22-7" | ""}: either or both; nothing changes unless all is valid.
    change("/api/settings", [this, state](HttpRequest& r) {
        auto j = parse_json(r.body, "settings");
        if (!j.ok()) return HttpResponse::from_error(j.error());
        FieldReader f(*j, "settings");
        if (auto s = f.object(); !s.ok()) return HttpResponse::from_error(s.error());
        std::optional<int> threads;
        if (auto s = f.integer("threads", &threads, 1, control_.max_threads()); !s.ok())
            return HttpResponse::from_error(s.error());
        std::optional<WorkHours> hours;
        if (f.has("hours")) {
            std::string text;
            if (auto s = f.string("hours", &text, 32, true); !s.ok())
                return HttpResponse::from_error(s.error());
            if (text.empty() || text == "all day") {
                hours = WorkHours{};
            } else {
                auto h = WorkHours::parse(text);
                if (!h.ok()) {
                    std::string why = h.error().message;  // it quotes the --hours flag
                    if (why.rfind("--hours ", 0) == 0) why.erase(0, 8);
                    return HttpResponse::error(400, "invalid_argument", "settings.hours: " + why);
                }
                hours = *h;
            }
        }
        if (threads) (void)control_.set_threads(*threads);  // in range: checked above
        if (hours) control_.set_hours(*hours);
        return state();
    });
}

}  // namespace yafrid
