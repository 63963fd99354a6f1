// The provider's visual mode: the page model (pause, hours, threads, the unit's preview) and its
// loopback HTTP server (who may read it, who may change it) over real sockets.
#include "provider/control.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "fakes.h"
#include "grid/http_client.h"
#include "provider/ui_server.h"

namespace yafrid {
namespace {

using json = nlohmann::json;

WorkAssignment frame_unit(int64_t id, Region region) {
    WorkAssignment w = unit(id);
    w.project_id = "p-1";
    w.settings.width = 64;
    w.settings.height = 48;
    w.region = region;
    return w;
}

TEST(ProviderControlTest, PauseAndHoursCloseOneGate) {
    WorkHours night = *WorkHours::parse("22-7");
    ProviderControl c(night, 2, 4);
    EXPECT_TRUE(c.may_work(23 * 60));
    EXPECT_FALSE(c.may_work(12 * 60));
    c.set_paused(true);
    EXPECT_TRUE(c.pause_flag());
    EXPECT_FALSE(c.may_work(23 * 60));
    c.set_paused(false);
    c.set_hours(WorkHours{});
    EXPECT_TRUE(c.may_work(12 * 60));
    EXPECT_TRUE(c.set_threads(4).ok());
    EXPECT_EQ(c.threads(), 4);
    auto bad = c.set_threads(5);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("between 1 and 4"), std::string::npos);
    EXPECT_FALSE(c.set_threads(0).ok());
    EXPECT_EQ(c.threads(), 4);
}

// The preview holds the finished tiles' pixels and a checker pattern elsewhere; the status
// counts the tiles and, once the unit ends, lists it with its outcome.
TEST(ProviderControlTest, PreviewShowsFinishedTilesAndStatusFollowsTheUnit) {
    int64_t now = 1000;
    ProviderControl c(WorkHours{}, 1, 2, [&] { return now; });
    EXPECT_FALSE(c.preview_png().ok());  // nothing rendered yet
    EXPECT_TRUE(c.status(0)["preview"].is_null());
    Region region{16, 8, 48, 40};
    c.unit_started(frame_unit(9, region), 8, 2, 5, 1);
    Image image(region.width(), region.height());
    for (Rgb& p : image.pixels()) p = Rgb(1.0f);  // white where finished
    c.tile_done(Region{16, 8, 32, 24}, image);
    c.tiles_progress(1, 4);
    now = 3500;
    json s = c.status(0);
    ASSERT_TRUE(s["unit"].is_object()) << s.dump();
    EXPECT_EQ(s["unit"]["unit_id"], 9);
    EXPECT_EQ(s["unit"]["region"], json({16, 8, 48, 40}));
    EXPECT_EQ(s["unit"]["spp"], 8);
    EXPECT_EQ(s["unit"]["tiles_done"], 1);
    EXPECT_EQ(s["unit"]["tiles_total"], 4);
    EXPECT_DOUBLE_EQ(s["unit"]["seconds"].get<double>(), 2.5);
    EXPECT_EQ(s["preview"]["width"], 32);
    auto picture = c.preview();
    ASSERT_TRUE(picture.ok());
    ASSERT_EQ(picture->width(), 32);
    ASSERT_EQ(picture->height(), 32);
    EXPECT_EQ(picture->at(3, 3).x, 1.0f);    // finished: the tile's white
    EXPECT_EQ(picture->at(15, 15).x, 1.0f);  // the tile's last pixel
    EXPECT_LT(picture->at(16, 3).x, 0.05f);  // not yet: dark checker
    EXPECT_LT(picture->at(3, 16).x, 0.05f);
    EXPECT_NE(picture->at(0, 16).x, picture->at(8, 16).x);  // a checker, not a flat fill
    c.unit_ended("", 1.5);
    s = c.status(0);
    EXPECT_TRUE(s["unit"].is_null());
    ASSERT_EQ(s["recent"].size(), 1u);
    EXPECT_EQ(s["recent"][0]["outcome"], "rendered");
    EXPECT_DOUBLE_EQ(s["cpu_seconds"].get<double>(), 1.5);
    c.unit_started(frame_unit(10, region), 8, 2, 5, 1);
    c.unit_ended("render cancelled", 0.25);
    s = c.status(0);
    EXPECT_EQ(s["units_failed"], 1);
    EXPECT_EQ(s["recent"][0]["outcome"], "failed");
    EXPECT_EQ(s["recent"][0]["error"], "render cancelled");
    EXPECT_EQ(s["recent"][1]["unit_id"], 9);
}

// The machine's figures on the server: its record among the account's machines, and its last
// day by hour (the hour now is the last of 24; today counts from the hour of local midnight).
TEST(ProviderControlTest, ServerFiguresComeFromTheMachinesRecordAndItsHistory) {
    const int64_t hour = 3'600'000;
    int64_t now = 100 * hour + 1234, midnight = 90 * hour;
    json providers = {{"providers",
                       {{{"id", "prov-other"}, {"units_done", 99}},
                        {{"id", "prov-me"},
                         {"units_done", 12},
                         {"units_failed", 1},
                         {"trust", {{"agreed", 5}, {"disagreed", 0}}},
                         {"blocked", false}}}}};
    json history = {{"buckets",
                     {{{"t_ms", 100 * hour}, {"units_done", 3}},
                      {{"t_ms", 95 * hour}, {"units_done", 4}},
                      {{"t_ms", 85 * hour}, {"units_done", 5}},
                      {{"t_ms", 70 * hour}, {"units_done", 6}}}}};  // over a day ago
    auto f = server_figures_from_json(providers, history, "prov-me", midnight, now);
    ASSERT_TRUE(f.ok()) << f.error().message;
    EXPECT_EQ(f->units_done, 12);
    EXPECT_EQ(f->agreed, 5);
    EXPECT_EQ(f->units_today, 7);
    ASSERT_EQ(f->units_by_hour.size(), 24u);
    EXPECT_EQ(f->units_by_hour[23], 3);
    EXPECT_EQ(f->units_by_hour[18], 4);
    EXPECT_EQ(f->units_by_hour[8], 5);
    auto missing = server_figures_from_json(providers, history, "prov-gone", midnight, now);
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.error().message.find("prov-gone"), std::string::npos);
    json broken = providers;
    broken["providers"][1]["trust"] = "high";
    EXPECT_FALSE(server_figures_from_json(broken, history, "prov-me", midnight, now).ok());

    ProviderControl c(WorkHours{}, 1, 1);
    EXPECT_TRUE(c.status(0)["on_server"].is_null());
    c.set_server_figures(*f);
    c.set_queue({{41, 2.5}});
    ProviderControl::ServerFigures failed;
    failed.error = "HTTP 503";
    c.set_server_figures(failed);  // the last good figures stay, with why they are old
    json s = c.status(0);
    EXPECT_EQ(s["on_server"]["units_done"], 12);
    EXPECT_EQ(s["on_server"]["error"], "HTTP 503");
    EXPECT_EQ(s["queue"], json::parse(R"([{"unit_id": 41, "seconds": 2.5}])"));
}

// A whole frame is shown smaller: block means, at most 512 pixels across; the PNG is encoded
// once per change.
TEST(ProviderControlTest, ALargeUnitsPreviewIsShownSmaller) {
    ProviderControl c(WorkHours{}, 1, 1);
    WorkAssignment w = frame_unit(4, Region{0, 0, 1500, 600});
    w.settings.width = 1500;
    w.settings.height = 600;
    c.unit_started(w, 1, 1, 1, 1);
    Image frame(1500, 600);
    for (Rgb& p : frame.pixels()) p = Rgb(0.5f);
    c.tile_done(Region{0, 0, 1500, 300}, frame);  // the top half
    auto picture = c.preview();
    ASSERT_TRUE(picture.ok());
    EXPECT_EQ(picture->width(), 500);  // blocks of 3 x 3
    EXPECT_EQ(picture->height(), 200);
    EXPECT_FLOAT_EQ(picture->at(10, 10).x, 0.5f);
    EXPECT_LT(picture->at(10, 150).x, 0.05f);
    auto first = c.preview_png(), again = c.preview_png();
    ASSERT_TRUE(first.ok() && again.ok());
    EXPECT_EQ(*first, *again);
    EXPECT_EQ(c.png_encodes(), 1);  // the second came from the cache
    c.tile_done(Region{0, 300, 1500, 600}, frame);
    auto changed = c.preview_png();
    ASSERT_TRUE(changed.ok());
    EXPECT_NE(*changed, *first);
    EXPECT_EQ(c.png_encodes(), 2);
    // A region beyond the frame (the renderer refuses it) gets a picture of its part inside.
    WorkAssignment wide = frame_unit(5, Region{1400, 0, 1 << 24, 1 << 24});
    wide.settings.width = 1500;
    wide.settings.height = 600;
    c.unit_started(wide, 1, 1, 1, 1);
    auto part = c.preview();
    ASSERT_TRUE(part.ok());
    EXPECT_EQ(part->width(), 50);  // 100 x 600 inside, in blocks of 2
    EXPECT_EQ(part->height(), 300);
    // Without its page a provider keeps no picture.
    ProviderControl headless(WorkHours{}, 1, 1);
    headless.set_previews(false);
    headless.unit_started(w, 1, 1, 1, 1);
    headless.tile_done(Region{0, 0, 1500, 300}, frame);
    EXPECT_FALSE(headless.preview().ok());
    EXPECT_EQ(headless.status(0)["unit"]["unit_id"], 4);
}

TEST(ProviderUiAddressTest, AcceptsLoopbackOnly) {
    auto d = parse_ui_address("");
    ASSERT_TRUE(d.ok());
    EXPECT_EQ(d->host, "127.0.0.1");
    EXPECT_EQ(d->port, 8090);
    auto any = parse_ui_address(":0");
    ASSERT_TRUE(any.ok());
    EXPECT_EQ(any->port, 0);
    auto six = parse_ui_address("[::1]:9000");
    ASSERT_TRUE(six.ok());
    EXPECT_EQ(six->host, "::1");
    EXPECT_EQ(parse_ui_address("localhost:7")->host, "127.0.0.1");
    EXPECT_EQ(parse_ui_address("8091")->port, 8091);
    for (const char* bad : {"0.0.0.0:8090", "192.168.1.2:80", "example.com:80", "[::]:80"}) {
        auto r = parse_ui_address(bad);
        ASSERT_FALSE(r.ok()) << bad;
        EXPECT_NE(r.error().message.find("loopback only"), std::string::npos) << bad;
    }
    for (const char* bad : {"127.0.0.1:x", "127.0.0.1:70000", "[::1]9000", "[::1"}) {
        EXPECT_FALSE(parse_ui_address(bad).ok()) << bad;
    }
}

class ProviderUiTest : public ::testing::Test {
  protected:
    void SetUp() override {
        auto ui = ProviderUi::start(control_, UiAddress{"127.0.0.1", 0},
                                    std::string(YAFRID_SOURCE_DIR) + "/web");
        ASSERT_TRUE(ui.ok()) << ui.error().message;
        ui_ = std::move(ui.value());
        client_ = std::make_unique<HttpClient>("http://127.0.0.1:" + std::to_string(ui_->port()));
    }
    ClientResponse post(const std::string& path, const std::string& body,
                        std::map<std::string, std::string> headers = {{"X-Yafrid-Ui", "1"}}) {
        auto r = client_->request("POST", path, body, "application/json", headers);
        EXPECT_TRUE(r.ok()) << r.error().message;
        return r.ok() ? *r : ClientResponse{};
    }
    ClientResponse get(const std::string& path, std::map<std::string, std::string> headers = {}) {
        auto r = client_->request("GET", path, "", "", headers);
        EXPECT_TRUE(r.ok()) << r.error().message;
        return r.ok() ? *r : ClientResponse{};
    }

    ProviderControl control_{WorkHours{}, 1, 2};
    std::unique_ptr<ProviderUi> ui_;
    std::unique_ptr<HttpClient> client_;
};

TEST_F(ProviderUiTest, ServesItsPageAndStatusOnlyToLoopbackNames) {
    auto page = get("/");
    EXPECT_EQ(page.status, 200);
    EXPECT_NE(page.body.find("provider.js"), std::string::npos);
    EXPECT_NE(page.headers["content-security-policy"].find("'self'"), std::string::npos);
    EXPECT_EQ(get("/app/provider.js").status, 200);
    EXPECT_EQ(get("/app/style.css").status, 200);
    EXPECT_EQ(get("/app/app.js").status, 404);  // the server's pages are not served here
    EXPECT_EQ(get("/app/..%2fCMakeLists.txt").status, 404);
    auto status = get("/api/status");
    ASSERT_EQ(status.status, 200);
    json j = json::parse(status.body);
    EXPECT_EQ(j["paused"], false);
    EXPECT_EQ(j["threads"], 1);
    EXPECT_EQ(get("/api/preview.png").status, 404);  // no unit yet
    std::string port = std::to_string(ui_->port());
    EXPECT_EQ(get("/api/status", {{"Host", "localhost:" + port}}).status, 200);
    // A name that resolves to loopback by rebinding is still another site's name.
    auto rebound = get("/api/status", {{"Host", "attacker.example:" + port}});
    EXPECT_EQ(rebound.status, 403);
    EXPECT_NE(rebound.body.find("loopback name"), std::string::npos);
    EXPECT_EQ(get("/", {{"Host", "127.0.0.1:1"}}).status, 403);
}

TEST_F(ProviderUiTest, ChangesNeedItsHeaderAndItsOrigin) {
    auto bare = post("/api/pause", "", {});
    EXPECT_EQ(bare.status, 403);
    EXPECT_NE(bare.body.find("X-Yafrid-Ui"), std::string::npos);
    EXPECT_FALSE(control_.paused());
    auto foreign =
        post("/api/pause", "", {{"X-Yafrid-Ui", "1"}, {"Origin", "http://attacker.example"}});
    EXPECT_EQ(foreign.status, 403);
    EXPECT_FALSE(control_.paused());
    std::string self = "http://127.0.0.1:" + std::to_string(ui_->port());
    auto paused = post("/api/pause", "", {{"X-Yafrid-Ui", "1"}, {"Origin", self}});
    ASSERT_EQ(paused.status, 200);
    EXPECT_EQ(json::parse(paused.body)["paused"], true);
    EXPECT_TRUE(control_.paused());
    EXPECT_EQ(post("/api/resume", "").status, 200);
    EXPECT_FALSE(control_.paused());
    EXPECT_EQ(get("/api/pause").status, 405);
}

TEST_F(ProviderUiTest, SettingsChangeAllOrNothingAndSayWhatIsWrong) {
    auto ok = post("/api/settings", R"({"threads": 2, "hours": "22-7"})");
    ASSERT_EQ(ok.status, 200) << ok.body;
    EXPECT_EQ(control_.threads(), 2);
    EXPECT_EQ(control_.hours().to_string(), "22:00-07:00");
    EXPECT_EQ(json::parse(ok.body)["hours"], "22:00-07:00");
    struct Case {
        const char* body;
        const char* says;
    };
    for (const Case& c : {Case{R"({"threads": 3})", "settings.threads"},
                          Case{R"({"threads": 1, "hours": "25-7"})", "settings.hours"},
                          Case{R"({"threads": "1"})", "settings.threads"},
                          Case{R"({"hours": 7})", "settings.hours"}, Case{"[1]", "expected"},
                          Case{"{", "settings"}}) {
        auto r = post("/api/settings", c.body);
        EXPECT_EQ(r.status, 400) << c.body;
        EXPECT_NE(r.body.find(c.says), std::string::npos) << c.body << ": " << r.body;
    }
    EXPECT_EQ(control_.threads(), 2);  // nothing changed
    EXPECT_EQ(control_.hours().to_string(), "22:00-07:00");
    EXPECT_EQ(post("/api/settings", std::string(8192, ' ')).status, 413);
    auto all_day = post("/api/settings", R"({"hours": ""})");
    ASSERT_EQ(all_day.status, 200);
    EXPECT_TRUE(control_.hours().all_day());
}

TEST_F(ProviderUiTest, ThePreviewIsThePngOfTheUnitInHand) {
    Region region{0, 0, 16, 16};
    control_.unit_started(frame_unit(3, region), 4, 1, 4, 1);
    Image image(16, 16);
    for (Rgb& p : image.pixels()) p = Rgb(0.5f);
    control_.tile_done(region, image);
    auto png = get("/api/preview.png");
    ASSERT_EQ(png.status, 200);
    EXPECT_EQ(png.headers["content-type"], "image/png");
    EXPECT_EQ(png.headers["cache-control"], "no-store");
    // A PNG of the region's size: the signature, then IHDR's width and height (big-endian).
    ASSERT_GT(png.body.size(), 24u);
    EXPECT_EQ(png.body.substr(1, 3), "PNG");
    EXPECT_EQ(uint8_t(png.body[19]), 16);
    EXPECT_EQ(uint8_t(png.body[23]), 16);
}

}  // namespace
}  // namespace yafrid
