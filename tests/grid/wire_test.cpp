// The wire types' codecs: one per type, strict on what comes in, lossless on the way out.
#include "grid/wire.h"

#include <gtest/gtest.h>

namespace yafrid {
namespace {

WorkAssignment assignment() {
    WorkAssignment w;
    w.unit_id = 12;
    w.project_id = "p-1";
    w.lease = "l";
    w.manifest_hash = std::string(64, 'a');
    w.manifest = SceneManifest{"a.obj", {{"a.obj", std::string(64, 'b')}}};
    w.region = Region{0, 0, 8, 8};
    return w;
}

TEST(WireTest, WorkAssignmentRoundTripsWithItsKindAndTuning) {
    WorkAssignment w = assignment();
    w.kind = WorkKind::kAnalysis;
    TaskTuning t;
    t.level = "big";
    t.complexity = 0.25;
    t.band = 3;
    w.tuning = t;
    auto back = work_assignment_from_json(to_json(w));
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->kind, WorkKind::kAnalysis);
    ASSERT_TRUE(back->tuning);
    EXPECT_EQ(*back->tuning, t);
}

TEST(WireTest, AViewRoundTripsAndABadOneNamesItsField) {
    ProjectSettings s;
    s.view = CameraView{Vec3f(1, 2, 3), Vec3f(0, 0.5f, 0), Vec3f(0, 0, 1), 55};
    auto back = project_settings_from_json(to_json(s));
    ASSERT_TRUE(back.ok()) << back.error().message;
    ASSERT_TRUE(back->view.has_value());
    EXPECT_TRUE(*back->view == *s.view);
    EXPECT_FALSE(project_settings_from_json(to_json(ProjectSettings{}))->view.has_value());

    auto message = [](const json& j) {
        auto r = project_settings_from_json(j);
        return r.ok() ? std::string("<ok>") : r.error().message;
    };
    EXPECT_EQ(message({{"view", {{"from", {0, 0, 1}}}}}), "settings.view.at: missing");
    EXPECT_EQ(message({{"view", {{"from", {0, 0}}, {"at", {0, 0, 0}}}}}),
              "settings.view.from: expected 3 numbers");
    EXPECT_EQ(message({{"view", {{"from", {0, 0, 1}}, {"at", {0, 0, 1}}}}}),
              "settings.view: look-from and look-at are the same point");
    EXPECT_EQ(message({{"view", {{"from", {0, 0, 1}}, {"at", {0, 0, 0}}, {"fov", 180}}}}),
              "settings.view: fov 180 must be between 0 and 180 degrees");
    EXPECT_EQ(message({{"camera", "main"}, {"view", {{"from", {0, 0, 1}}, {"at", {0, 0, 0}}}}}),
              "settings: give either a camera or a view, not both");
}

TEST(WireTest, PhotonSettingsRoundTripAndBadOnesNameTheirField) {
    ProjectSettings s;
    s.photons = 200000;
    s.photon_radius = 0.025;
    auto back = project_settings_from_json(to_json(s));
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->photons, 200000);
    EXPECT_EQ(back->photon_radius, 0.025);
    auto message = [](const json& j) {
        auto r = project_settings_from_json(j);
        return r.ok() ? std::string("<ok>") : r.error().message;
    };
    EXPECT_NE(message({{"photons", -1}}).find("settings.photons"), std::string::npos);
    EXPECT_NE(message({{"photons", 200000000}}).find("settings.photons"), std::string::npos);
    EXPECT_NE(message({{"photon_radius", -0.5}}).find("settings.photon_radius"), std::string::npos);
    EXPECT_NE(message({{"photon_radius", "big"}}).find("settings.photon_radius"),
              std::string::npos);
}

// The pixel filter: splat unless the settings say otherwise; anything but its two names is refused.
TEST(WireTest, PixelFilterRoundTripsAndABadOneNamesItsField) {
    EXPECT_EQ(ProjectSettings().pixel_filter, PixelFilter::kSplat);
    EXPECT_EQ(to_json(ProjectSettings())["pixel_filter"], "splat");
    for (PixelFilter f : {PixelFilter::kSplat, PixelFilter::kImportance}) {
        ProjectSettings s;
        s.pixel_filter = f;
        auto back = project_settings_from_json(to_json(s));
        ASSERT_TRUE(back.ok()) << back.error().message;
        EXPECT_EQ(back->pixel_filter, f);
    }
    auto missing = project_settings_from_json(json::object());
    ASSERT_TRUE(missing.ok());
    EXPECT_EQ(missing->pixel_filter, PixelFilter::kSplat);
    for (const json& bad : {json("gaussian"), json(1), json(nullptr)}) {
        auto r = project_settings_from_json({{"pixel_filter", bad}});
        ASSERT_FALSE(r.ok()) << bad;
        EXPECT_EQ(r.error().message, "settings.pixel_filter: expected \"splat\" or \"importance\"");
    }
}

// Edge sums: asked for by default, carried by the settings, the unit's parameters and the work
// assignment; which units hand them in; and a result that does not fit its unit is refused,
// naming what is wrong.
TEST(WireTest, EdgeSumsRoundTripAndAResultThatDoesNotFitIsRefused) {
    EXPECT_TRUE(ProjectSettings().edge_sums);
    auto missing = project_settings_from_json(json::object());
    ASSERT_TRUE(missing.ok());
    EXPECT_TRUE(missing->edge_sums);
    ProjectSettings off;
    off.edge_sums = false;
    auto back = project_settings_from_json(to_json(off));
    ASSERT_TRUE(back.ok());
    EXPECT_FALSE(back->edge_sums);
    auto bad = project_settings_from_json({{"edge_sums", "yes"}});
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("edge_sums"), std::string::npos) << bad.error().message;

    UnitParams ring;
    ring.trace_ring = true;
    EXPECT_EQ(to_json(ring)["trace_ring"], true);
    EXPECT_FALSE(to_json(UnitParams()).contains("trace_ring"));
    auto params = unit_params_from_json(to_json(ring), "params");
    ASSERT_TRUE(params.ok());
    EXPECT_TRUE(params->trace_ring);
    auto bad_ring = unit_params_from_json({{"trace_ring", 1}}, "params");
    ASSERT_FALSE(bad_ring.ok());
    EXPECT_NE(bad_ring.error().message.find("trace_ring"), std::string::npos)
        << bad_ring.error().message;

    // Splatted tiles without a band, in a frame without bands, that are not the whole frame.
    ProjectSettings s;
    s.width = 64;
    s.height = 32;
    const Region tile{16, 0, 32, 16};
    EXPECT_TRUE(hands_in_edge_sums(s, tile, tile, {}));
    EXPECT_FALSE(hands_in_edge_sums(s, Region{14, 0, 34, 18}, tile, {}));
    EXPECT_FALSE(hands_in_edge_sums(s, tile, tile, ring));
    EXPECT_FALSE(hands_in_edge_sums(s, Region{0, 0, 64, 32}, Region{0, 0, 64, 32}, {}));
    EXPECT_FALSE(hands_in_edge_sums(off, tile, tile, {}));
    ProjectSettings importance = s;
    importance.pixel_filter = PixelFilter::kImportance;
    EXPECT_FALSE(hands_in_edge_sums(importance, tile, tile, {}));

    WorkAssignment w = assignment();
    w.region = tile;
    w.edge_sums = true;
    auto wb = work_assignment_from_json(to_json(w));
    ASSERT_TRUE(wb.ok()) << wb.error().message;
    EXPECT_TRUE(wb->edge_sums);
    json old_server = to_json(w);
    old_server.erase("edge_sums");
    auto ob = work_assignment_from_json(old_server);
    ASSERT_TRUE(ob.ok());
    EXPECT_FALSE(ob->edge_sums);
    json bad_server = to_json(w);
    bad_server["edge_sums"] = "yes";
    auto bb = work_assignment_from_json(bad_server);
    ASSERT_FALSE(bb.ok());
    EXPECT_NE(bb.error().message.find("edge_sums"), std::string::npos) << bb.error().message;

    Image pixels(tile.width(), tile.height());
    pixels.at(3, 4) = Rgb(0.5f, 0.25f, 1.0f);
    EdgeSums edges(tile, s.width, s.height);
    edges.values()[7].v[2] = 12345;
    const std::string bytes = encode_tile_result(pixels, &edges);
    auto result = decode_tile_result(bytes, tile, s.width, s.height, true);
    ASSERT_TRUE(result.ok()) << result.error().message;
    EXPECT_TRUE(result->pixels.pixels() == pixels.pixels());
    EXPECT_TRUE(result->edges.values() == edges.values());
    // A provider that traced the ring and sent pixels only, where edge sums were asked for.
    auto pixels_only = decode_tile_result(encode_tile(pixels), tile, s.width, s.height, true);
    ASSERT_FALSE(pixels_only.ok());
    EXPECT_NE(pixels_only.error().message.find("edge sums: the data ends in value 1"),
              std::string::npos)
        << pixels_only.error().message;
    auto short_bytes = decode_tile_result(bytes.substr(0, 100), tile, s.width, s.height, true);
    ASSERT_FALSE(short_bytes.ok());
    EXPECT_NE(short_bytes.error().message.find("pixels alone are 3072"), std::string::npos)
        << short_bytes.error().message;
    // Where pixels only were asked for, edge sums after them are too many bytes.
    EXPECT_FALSE(decode_tile_result(bytes, tile, s.width, s.height, false).ok());
}

// MAgArRO's quote and deadline settings round-trip; what a client may send wrong there is refused
// naming the field.
TEST(WireTest, QuoteAndDeadlineSettingsRoundTripAndBadOnesNameTheirField) {
    ProjectSettings s;
    s.partition = "magarro";
    s.quote = true;
    s.quotes = {LevelQuote{"none", 12.5, 6.25, 16}, LevelQuote{"very-big", 10, 5, 16}};
    s.deadline_seconds = 90;
    s.requested_spp = 64;
    s.requested_optimization = "normal";
    s.plan_seconds = 1.5;
    s.replans = 2;
    s.replan_finish_seconds = 88;
    auto back = project_settings_from_json(to_json(s));
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_TRUE(back->quote);
    ASSERT_EQ(back->quotes.size(), 2u);
    EXPECT_EQ(back->quotes[1].level, "very-big");
    EXPECT_EQ(back->quotes[0].predicted_wall_seconds, 6.25);
    EXPECT_EQ(back->deadline_seconds, 90);
    EXPECT_EQ(back->requested_optimization, "normal");
    EXPECT_EQ(back->replans, 2);
    auto message = [](json j) {
        j["partition"] = "magarro";
        auto r = project_settings_from_json(j);
        return r.ok() ? std::string("<ok>") : r.error().message;
    };
    for (const json& bad : {json{{"quote", "yes"}}, json{{"quote", 1}}})
        EXPECT_NE(message(bad).find("settings.quote"), std::string::npos) << bad.dump();
    for (const json& bad : {json{{"deadline_seconds", -5}}, json{{"deadline_seconds", "10m"}},
                            json{{"deadline_seconds", 1e300}}, json{{"deadline_seconds", nullptr}}})
        EXPECT_NE(message(bad).find("settings.deadline_seconds"), std::string::npos) << bad.dump();
    EXPECT_NE(message({{"quotes", {{{"level", "huge"}}}}}).find("settings.quotes[0].level"),
              std::string::npos);
    EXPECT_NE(message({{"quotes", json::array({1, 2})}}).find("settings.quotes[0]"),
              std::string::npos);
    EXPECT_NE(message({{"quotes",
                        json::array({json::object(), json::object(), json::object(), json::object(),
                                     json::object(), json::object(), json::object()})}})
                  .find("at most 6"),
              std::string::npos);
    EXPECT_NE(message({{"quotes",
                        {{{"level", "none"},
                          {"predicted_cpu_seconds", -1},
                          {"predicted_wall_seconds", 0},
                          {"tasks", 1}}}}})
                  .find("settings.quotes[0].predicted_cpu_seconds"),
              std::string::npos);
    EXPECT_NE(message({{"requested_optimization", "max"}}).find("settings.requested_optimization"),
              std::string::npos);
    EXPECT_NE(message({{"replans", -1}}).find("settings.replans"), std::string::npos);
    EXPECT_NE(message({{"plan_seconds", "soon"}}).find("settings.plan_seconds"), std::string::npos);
}

// A photon unit, and a render unit naming its frame's photon map by hash (anything else there is
// refused, naming the field: the provider downloads what it names).
TEST(WireTest, PhotonUnitsAndTheMapATileUsesRoundTrip) {
    WorkAssignment w = assignment();
    w.kind = WorkKind::kPhotons;
    auto back = work_assignment_from_json(to_json(w));
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->kind, WorkKind::kPhotons);
    EXPECT_EQ(to_json(w)["kind"], "photons");
    EXPECT_TRUE(back->photon_map.empty());
    w.kind = WorkKind::kRender;
    w.photon_map = std::string(64, 'c');
    back = work_assignment_from_json(to_json(w));
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->photon_map, w.photon_map);
    for (const json& bad : {json("../../etc/passwd"), json(std::string(64, 'C')), json(7)}) {
        json j = to_json(w);
        j["photon_map"] = bad;
        auto r = work_assignment_from_json(j);
        ASSERT_FALSE(r.ok()) << bad.dump();
        EXPECT_NE(r.error().message.find("photon_map"), std::string::npos) << r.error().message;
    }
}

TEST(WireTest, AnUnknownUnitKindIsRefused) {
    json j = to_json(assignment());
    j["kind"] = "photon-map";
    auto r = work_assignment_from_json(j);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("kind 'photon-map' is unknown"), std::string::npos);
    j.erase("kind");
    EXPECT_FALSE(work_assignment_from_json(j).ok());  // no default guessed
}

// Found by fuzz_requests (tests/fuzz/regressions): numbers beyond a type's range used to reach a
// conversion whose result is undefined (a double beyond int64, beyond float).
TEST(WireTest, NumbersBeyondTheirTypesRangeAreRefusedNotConverted) {
    json j = to_json(assignment());
    j["deadline_ms"] = 5.7e124;
    auto r = work_assignment_from_json(j);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("work assignment.deadline_ms"), std::string::npos)
        << r.error().message;
    j = to_json(assignment());
    j["unit_id"] = 1e300;
    EXPECT_FALSE(work_assignment_from_json(j).ok());
    j = to_json(assignment());
    j["region"] = {0, 0, int64_t(1) << 40, 8};
    EXPECT_FALSE(work_assignment_from_json(j).ok());
    j = to_json(assignment());
    j["settings"]["fps"] = 1e300;
    auto fps = work_assignment_from_json(j);
    ASSERT_FALSE(fps.ok());
    EXPECT_NE(fps.error().message.find("fps"), std::string::npos) << fps.error().message;
    EXPECT_TRUE(work_assignment_from_json(to_json(assignment())).ok());
}

TEST(WireTest, UnitParamsKeepOnlyWhatIsSetAndCheckTheTuning) {
    UnitParams p;
    p.light_samples = 2;
    EXPECT_EQ(to_json(p), json({{"light_samples", 2}}));
    auto back = unit_params_from_json(to_json(p), "params");
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(*back, p);
    auto bad = unit_params_from_json(json{{"max_depth", 5000}}, "units[3]");
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("units[3].max_depth"), std::string::npos);
    // MAgArRO's samples per pixel for a task: kept, and at least 1.
    p.spp = 48;
    back = unit_params_from_json(to_json(p), "params");
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(back->spp, std::optional<int>(48));
    bad = unit_params_from_json(json{{"spp", 0}}, "units[1]");
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("units[1].spp"), std::string::npos);
    json tuning = {{"tuning",
                    {{"level", "huge"},
                     {"complexity", 0.5},
                     {"size", 0.5},
                     {"user_light_samples", 1},
                     {"user_max_depth", 1}}}};
    bad = unit_params_from_json(tuning, "params");
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("params.tuning.level"), std::string::npos);
    tuning["tuning"]["level"] = "normal";
    tuning["tuning"]["complexity"] = 1.5;
    bad = unit_params_from_json(tuning, "params");
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("params.tuning.complexity"), std::string::npos);
}

TEST(WireTest, UsedParamsAndHeartbeatsAreStrict) {
    EXPECT_TRUE(used_params_from_json(to_json(UsedParams{16, 2, 8, 4}), "used").ok());
    EXPECT_FALSE(used_params_from_json(json{{"spp", 16}}, "used").ok());  // all are required
    EXPECT_FALSE(
        used_params_from_json(json{{"spp", 1.5}, {"light_samples", 1}, {"max_depth", 1}}, "used")
            .ok());
    auto h = heartbeat_from_json(json{{"speed", 2.5}, {"unit_id", 7}, {"lease", "x"}});
    ASSERT_TRUE(h.ok());
    EXPECT_EQ(h->unit_id, std::optional<int64_t>(7));
    EXPECT_FALSE(heartbeat_from_json(json{{"lease", "x"}}).ok());  // a lease without its unit
    EXPECT_FALSE(heartbeat_from_json(json::array()).ok());
}

TEST(WireTest, CallForProposalsRoundTrips) {
    CallForProposals c;
    c.round = 3;
    c.deadline_ms = 1000;
    c.window_ms = 250;
    OfferedTask t{41, "p-1", 2.5, 64, {}};
    t.params.light_samples = 1;
    c.tasks = {t};
    c.awards = {40};
    auto back = call_for_proposals_from_json(to_json(c));
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->round, 3);
    ASSERT_EQ(back->tasks.size(), 1u);
    EXPECT_EQ(back->tasks[0].unit_id, 41);
    EXPECT_EQ(back->tasks[0].params, t.params);
    EXPECT_EQ(back->awards, std::vector<int64_t>{40});
    json j = to_json(c);
    j["tasks"][0]["work"] = -1;
    EXPECT_FALSE(call_for_proposals_from_json(j).ok());
}

TEST(WireTest, BidSetsRoundTripAndOutOfRangeFieldsAreNamed) {
    BidSet b{"agent-1", 4, 2.5, {Bid{7, 1.25}, Bid{9, 0}}};
    auto back = bid_set_from_json(to_json(b), "agent-1");
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->agent, "agent-1");
    EXPECT_EQ(back->round, 4);
    EXPECT_DOUBLE_EQ(back->ready_s, 2.5);
    ASSERT_EQ(back->bids.size(), 2u);
    EXPECT_EQ(back->bids[1].unit_id, 9);
    EXPECT_DOUBLE_EQ(back->bids[0].duration_s, 1.25);
    EXPECT_FALSE(to_json(b).contains("agent"));  // the path names the agent

    auto refused = [](const char* text, const char* field) {
        auto r = bid_set_from_json(json::parse(text), "a");
        ASSERT_FALSE(r.ok()) << text;
        EXPECT_NE(r.error().message.find(field), std::string::npos) << r.error().message;
    };
    refused(R"({"ready_s": 1})", "round");
    refused(R"({"round": 0})", "round");
    refused(R"({"round": 1, "ready_s": -1})", "ready_s");
    refused(R"({"round": 1, "bids": {}})", "bids.bids");
    refused(R"({"round": 1, "bids": [{"unit_id": 1, "duration_s": -2}]})", "bids[0].duration_s");
    refused(R"({"round": 1, "bids": [{"unit_id": 1}]})", "bids[0].duration_s");
    refused(R"({"round": 1, "bids": [3]})", "bids[0]");
}

}  // namespace
}  // namespace yafrid
