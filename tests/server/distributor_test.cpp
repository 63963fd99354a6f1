// The Distributor on virtual time, without HTTP: leases expire, waits end and auction rounds close
// when the clock says so and tick() runs, never by sleeping.
#include "server/distributor.h"

#include <gtest/gtest.h>

#include <set>

#include "core/photon_data.h"
#include "server/http/routes.h"
#include "test_postgres.h"
#include "test_tiles.h"
#include "util/hash.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

// Each test runs on SQLite and on PostgreSQL (tests/server/test_postgres.h).
class DistributorTest : public ::testing::TestWithParam<test::StoreBackend> {
  protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("yafrid-distributor-test-" + random_token(6));
        fs::create_directories(dir_);
        test::TestPostgres* pg = nullptr;
        if (GetParam() == test::StoreBackend::kPostgres) YAFRID_REQUIRE_POSTGRES(pg);
        auto store =
            pg ? open_postgres_store(pg->fresh_database()) : open_sqlite_store(dir_ / "store.db");
        ASSERT_TRUE(store.ok()) << store.error().message;
        store_ = std::move(store.value());
        pool_ = std::make_unique<Pool>(dir_ / "pool");
        auto tuner = FuzzyTuner::load_default();
        ASSERT_TRUE(tuner.ok());
        tuner_ = std::move(tuner.value());
        make({});
    }
    void TearDown() override {
        distributor_.reset();
        std::error_code ec;
        fs::remove_all(dir_, ec);
    }
    void make(DistributorSettings settings) {
        distributor_.reset();
        if (!validating_) {  // validation copies only in the tests about them
            settings.validate_first = 0;
            settings.validate_fraction = 0;
        }
        DistributorContext c{*store_,
                             *pool_,
                             dir_ / "scenes",
                             *tuner_,
                             [this] { return now_; },
                             [this](size_t) { return fmt::format("t{}", ++tokens_); },
                             [this](int64_t at) { wakes_.push_back(at); },
                             nullptr};
        distributor_ = std::make_unique<Distributor>(c, settings);
    }
    Distributor& d() { return *distributor_; }
    bool validating_ = false;

    // A project of `n` 8x8 units (queue or auction), with its scene in the pool.
    // Validation copies for the first `first` results of each provider, then none.
    void make_validating(int first) {
        validating_ = true;
        DistributorSettings s;
        s.validate_first = first;
        s.validate_fraction = 0;
        make(s);
    }
    // A project record whose scene (one triangle) is in the pool.
    ProjectRecord project_record() {
        auto obj = pool_->put("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        EXPECT_TRUE(obj.ok());
        SceneManifest m{"tri.obj", {{"tri.obj", *obj}}};
        auto manifest = pool_->put(to_json(m).dump());
        EXPECT_TRUE(manifest.ok());
        ProjectRecord p;
        p.id = fmt::format("p{}", ++projects_);
        p.name = p.id;
        p.manifest_hash = *manifest;
        p.settings_json = to_json(ProjectSettings{}).dump();
        return p;
    }
    std::string project(int n, Scheduling scheduling = Scheduling::kQueue, int priority = 0,
                        const std::string& group = "") {
        ProjectRecord p = project_record();
        p.priority = priority;
        p.group_id = group;
        std::vector<UnitRecord> units;
        for (int i = 0; i < n; ++i) {
            UnitRecord u;
            u.region = u.core = Region{8 * i, 0, 8 * i + 8, 8};
            u.scheduling = scheduling;
            u.work = double(n - i);  // the first costs most
            units.push_back(u);
        }
        EXPECT_TRUE(d().add_project(p, units).ok());
        return p.id;
    }
    // A project with photons (1000 per frame): a photon unit for frame 0, then `n` 8x8 tiles.
    std::string photon_project(int n) {
        ProjectRecord p = project_record();
        p.settings_json = to_json(photon_settings()).dump();
        std::vector<UnitRecord> units(1);
        units[0].region = units[0].core = Region{0, 0, 8 * n, 8};
        units[0].kind = UnitKind::kPhotons;
        for (int i = 0; i < n; ++i) {
            UnitRecord u;
            u.region = u.core = Region{8 * i, 0, 8 * i + 8, 8};
            units.push_back(u);
        }
        EXPECT_TRUE(d().add_project(p, units).ok());
        return p.id;
    }
    static ProjectSettings photon_settings() {
        ProjectSettings s;
        s.photons = 1000;
        s.seed = 5;
        return s;
    }
    // Well-formed map bytes for frame 0 of photon_settings() (`flux` tells maps apart).
    static std::string photon_map_bytes(float flux, int photons = 1000) {
        PhotonMapSettings ps;
        ps.photons = photons;
        ps.seed = 5;
        ps.max_depth = ProjectSettings{}.max_depth;
        Photon ph{Vec3f(0.0f), Vec3f(0, 1, 0), Vec3f(0, 1, 0), Rgb(flux)};
        return encode_photon_map(ps, 0.05f, {ph, ph});
    }
    // A deadline project the Analyst has planned at 16 spp for 100 s from now: 8 units of 10 s
    // each on a provider of speed 1 (80 s of work in all). Returns its id.
    std::string planned_deadline_project(const std::string& group = "") {
        ProjectRecord p = project_record();
        p.group_id = group;
        ProjectSettings s;
        s.partition = "magarro";
        s.spp = 16;
        s.deadline_seconds = 100;
        s.requested_spp = 16;  // the Analyst's plan (at 16 spp)
        s.requested_optimization = "none";
        p.settings_json = to_json(s).dump();
        p.created_ms = now_;
        std::vector<UnitRecord> units;
        for (int i = 0; i < 8; ++i) {
            UnitRecord u;
            u.region = u.core = Region{8 * i, 0, 8 * i + 8, 8};
            u.work = 10;
            units.push_back(u);
        }
        EXPECT_TRUE(d().add_project(p, units).ok());
        return p.id;
    }
    // A provider account named `name` (its id: "u-NAME").
    std::string provider_account(const std::string& name) {
        UserRecord u;
        u.id = "u-" + name;
        u.name = name;
        u.role = Role::kProvider;
        EXPECT_TRUE(store_->create_user(u).ok());
        return u.id;
    }
    std::string provider(const std::string& name, bool bids = false,
                         const std::string& owner = "") {
        auto c = d().register_provider(ProviderRegistration{name, 1, 1.0, bids, ""}, owner);
        EXPECT_TRUE(c.ok());
        return c.ok() ? c->id : "";
    }
    // Asks for work; the answer lands in *out when it comes (now or later).
    struct Answer {
        bool answered = false;
        std::optional<WorkAssignment> work;
    };
    std::shared_ptr<Answer> ask(const std::string& provider, int64_t wait_ms = 0) {
        auto a = std::make_shared<Answer>();
        d().request_work(provider, wait_ms, [a](Result<std::optional<WorkAssignment>> w) {
            EXPECT_TRUE(w.ok()) << w.error().message;
            a->answered = true;
            if (w.ok()) a->work = *w;
        });
        return a;
    }
    void advance(int64_t ms) {
        now_ += ms;
        d().tick();
    }

    fs::path dir_;
    std::unique_ptr<Store> store_;
    std::unique_ptr<Pool> pool_;
    std::unique_ptr<FuzzyTuner> tuner_;
    std::unique_ptr<Distributor> distributor_;
    int64_t now_ = 1'000'000;
    int64_t tokens_ = 0;
    int projects_ = 0;
    std::vector<int64_t> wakes_;
};

TEST_P(DistributorTest, SchedulerOptionsComeFromTheSettingsInOnePlace) {
    DistributorSettings s;
    s.lease_seconds = 7;
    s.poll_seconds = 3;
    s.bid_window_ms = 90;
    SchedulerOptions o = scheduler_options(s);
    EXPECT_EQ(o.lease_ms, 7000);
    EXPECT_EQ(o.board.award_timeout_ms, 14000);  // two leases
    EXPECT_EQ(o.agent_window_ms, 8000);          // a poll and 5 s
    EXPECT_EQ(o.board.bid_window_ms, 90);
}

// Long polls end at random moments in the last quarter of their wait (machines that began
// waiting together do not all come back at once); a poll is never longer than --poll-seconds.
TEST_P(DistributorTest, LongPollWaitsAreSpreadOverTheLastQuarter) {
    DistributorSettings s;
    s.poll_seconds = 8;
    make(s);
    HttpRequest req;
    for (const char* asked : {"8", "3600"}) {  // more than --poll-seconds is cut to it
        req.query["wait"] = asked;
        std::set<int64_t> waits;
        for (int i = 0; i < 400; ++i) {
            auto ms = wait_ms_of(req, d());
            ASSERT_TRUE(ms.ok());
            waits.insert(*ms);
        }
        EXPECT_GE(*waits.begin(), 6000) << asked;
        EXPECT_LE(*waits.rbegin(), 8000) << asked;
        // Spread over the quarter, not a few values: 400 draws of 2,001 give ~360 distinct ones.
        EXPECT_GT(waits.size(), 200u) << asked;
        EXPECT_LT(*waits.begin(), 6200) << asked;
        EXPECT_GT(*waits.rbegin(), 7800) << asked;
    }
    req.query["wait"] = "0";
    EXPECT_EQ(*wait_ms_of(req, d()), 0);
    req.query["wait"] = "-1";
    EXPECT_FALSE(wait_ms_of(req, d()).ok());
}

TEST_P(DistributorTest, ExpiredLeaseIsReassignedWhenTheTimerRuns) {
    project(1);
    std::string a = provider("a"), b = provider("b");
    auto first = ask(a);
    ASSERT_TRUE(first->work);
    advance(29'999);  // within the lease
    EXPECT_FALSE(ask(b)->work);
    now_ += 2;  // past the lease, but no timer ran yet: the unit is still a's
    EXPECT_FALSE(ask(b)->work);
    advance(500);  // leases are checked every tick_ms
    auto second = ask(b);
    ASSERT_TRUE(second->work);
    EXPECT_EQ(second->work->unit_id, first->work->unit_id);
    EXPECT_NE(second->work->lease, first->work->lease);
}

TEST_P(DistributorTest, HeartbeatsKeepTheLeaseAcrossTimers) {
    project(1);
    std::string a = provider("a"), b = provider("b");
    auto held = ask(a);
    ASSERT_TRUE(held->work);
    for (int i = 0; i < 5; ++i) {
        advance(20'000);
        Heartbeat beat{a, 0, held->work->unit_id, held->work->lease};
        auto valid = d().heartbeat(beat);
        ASSERT_TRUE(valid.ok());
        EXPECT_EQ(*valid, std::optional<bool>(true));
    }
    EXPECT_FALSE(ask(b)->work);
    advance(30'001);  // silent for longer than the lease
    EXPECT_TRUE(ask(b)->work);
    Heartbeat late{a, 0, held->work->unit_id, held->work->lease};
    EXPECT_EQ(*d().heartbeat(late), std::optional<bool>(false));  // told to stop
}

TEST_P(DistributorTest, AWaitEndsEmptyAtItsDeadlineAndNotBefore) {
    std::string a = provider("a");
    auto waiting = ask(a, 2000);
    EXPECT_FALSE(waiting->answered);
    EXPECT_EQ(d().waiting(), 1u);
    ASSERT_FALSE(wakes_.empty());
    EXPECT_EQ(wakes_.back(), now_ + 2000);  // the timer is asked for the deadline
    advance(1999);
    EXPECT_FALSE(waiting->answered);
    advance(1);
    EXPECT_TRUE(waiting->answered);
    EXPECT_FALSE(waiting->work);
    EXPECT_EQ(d().waiting(), 0u);
}

TEST_P(DistributorTest, AWaitIsNeverLongerThanThePoll) {
    DistributorSettings s;
    s.poll_seconds = 3;
    make(s);
    auto waiting = ask(provider("a"), 3'600'000);
    advance(3000);
    EXPECT_TRUE(waiting->answered);
}

TEST_P(DistributorTest, AWaitingProviderGetsNewWorkAtOnce) {
    std::string a = provider("a");
    auto waiting = ask(a, 20'000);
    EXPECT_FALSE(waiting->answered);
    project(1);  // no time passes
    EXPECT_TRUE(waiting->answered);
    ASSERT_TRUE(waiting->work);
    EXPECT_EQ(waiting->work->kind, WorkKind::kRender);
}

TEST_P(DistributorTest, LeavingEndsTheProvidersWaitsAndHandsBackItsLease) {
    project(2);
    std::string a = provider("a"), b = provider("b");
    auto held = ask(a);
    ASSERT_TRUE(held->work);
    auto waiting = ask(a, 20'000);  // its second request: nothing left but the other unit...
    ASSERT_TRUE(waiting->work);
    auto parked = ask(a, 20'000);
    EXPECT_FALSE(parked->answered);
    auto left = d().leave(a);
    ASSERT_TRUE(left.ok());
    EXPECT_EQ(left->released, 2);
    EXPECT_TRUE(parked->answered);
    EXPECT_FALSE(parked->work);
    EXPECT_TRUE(ask(b)->work);
    EXPECT_TRUE(ask(b)->work);
}

TEST_P(DistributorTest, RequestsForWorkKeepAMachineSeenAndAReturnAfterLeavingCountsAtOnce) {
    std::string a = provider("a");
    auto seen = [&] {
        auto p = store_->get_provider(a);
        EXPECT_TRUE(p.ok() && p->has_value());
        return p.ok() && p->has_value() ? **p : ProviderRecord{};
    };
    EXPECT_FALSE(ask(a)->work);
    EXPECT_EQ(seen().last_seen_ms, now_);
    const int64_t first = now_;
    now_ += 400;  // within a second: not written again (a busy machine asks thousands of times)
    EXPECT_FALSE(ask(a)->work);
    EXPECT_EQ(seen().last_seen_ms, first);
    now_ += 700;  // 1.1 s after the first: written
    EXPECT_FALSE(ask(a)->work);
    EXPECT_EQ(seen().last_seen_ms, now_);
    // It leaves and comes back at once: the request clears `left` without waiting the second.
    ASSERT_TRUE(d().leave(a).ok());
    EXPECT_TRUE(seen().left);
    now_ += 10;
    EXPECT_FALSE(ask(a)->work);
    EXPECT_FALSE(seen().left);
    EXPECT_EQ(seen().last_seen_ms, now_);
}

TEST_P(DistributorTest, FailureThresholdsAreTheDistributorsPolicy) {
    DistributorSettings s;
    s.failures.failures_before_blocklist = 1;
    s.failures.providers_before_project_fails = 2;
    make(s);
    std::string id = project(1);
    std::string a = provider("a"), b = provider("b");
    auto w = ask(a);
    ASSERT_TRUE(w->work);
    auto f = d().fail(a, w->work->unit_id, w->work->lease, "out of memory");
    ASSERT_TRUE(f.ok());
    EXPECT_EQ(*f, FailOutcome::kProviderBlocklisted);  // the first failure, with this policy
    EXPECT_FALSE(ask(a)->work);
    auto w2 = ask(b);
    ASSERT_TRUE(w2->work);
    EXPECT_EQ(*d().fail(b, w2->work->unit_id, w2->work->lease, "disk full"),
              FailOutcome::kProjectFailed);  // two providers
    auto p = d().project(id);
    ASSERT_TRUE(p.ok());
    EXPECT_EQ(p->project.state, ProjectState::kFailed);
    EXPECT_NE(p->project.error.find("disk full"), std::string::npos);
}

TEST_P(DistributorTest, AuctionRoundClosesWhenItsWindowEndsOnTheClock) {
    std::string fast = provider("fast", true), slow = provider("slow", true);
    project(2, Scheduling::kAuction);
    std::optional<CallForProposals> call;
    d().request_call(fast, 0, [&](std::optional<CallForProposals> c) { call = c; });
    ASSERT_TRUE(call);
    ASSERT_EQ(call->tasks.size(), 2u);
    EXPECT_EQ(call->window_ms, 250);
    EXPECT_GT(call->tasks[0].work, call->tasks[1].work);  // the costliest first
    BidSet b{fast, call->round, 0, {}};
    for (const OfferedTask& t : call->tasks) b.bids.push_back(Bid{t.unit_id, t.work / 4});
    auto awards = d().bid(b);
    ASSERT_TRUE(awards.ok()) << awards.error().message;
    EXPECT_TRUE(awards->empty());  // slow has not bid: the round waits for it
    ASSERT_FALSE(wakes_.empty());
    EXPECT_EQ(wakes_.back(), call->deadline_ms + 1);  // the timer is asked for the round's end
    advance(249);
    EXPECT_TRUE(d().scheduler().awards_of(fast).empty());
    advance(2);
    auto won = d().scheduler().awards_of(fast);
    ASSERT_EQ(won.size(), 1u);  // one award ahead at most
    EXPECT_EQ(won[0], call->tasks[0].unit_id);
    // The winner's next request for work is its award; the other agent has none yet.
    auto w = ask(fast);
    ASSERT_TRUE(w->work);
    EXPECT_EQ(w->work->unit_id, call->tasks[0].unit_id);
    EXPECT_FALSE(ask(slow)->work);
    // A late bid for the closed round is a conflict, not a malformed request.
    auto late = d().bid(BidSet{slow, call->round, 0, {}});
    ASSERT_FALSE(late.ok());
    EXPECT_EQ(late.error().code, ErrorCode::kConflict);
}

// An agent that leases its award has room for another: a round open at that moment counts on
// its bid, so its parked call hears of the round at once. (Before, it heard only at the next
// round, and the open one waited out its bid window for it: with tasks of milliseconds the
// rounds, not the work, set the pace.)
TEST_P(DistributorTest, AnAgentThatLeasesItsAwardIsCalledToTheOpenRoundAtOnce) {
    std::string a = provider("a", true);
    project(6, Scheduling::kAuction);
    std::optional<CallForProposals> first;
    d().request_call(a, 0, [&](std::optional<CallForProposals> c) { first = c; });
    ASSERT_TRUE(first);
    BidSet b{a, first->round, 0, {}};
    for (const OfferedTask& t : first->tasks) b.bids.push_back(Bid{t.unit_id, t.work});
    ASSERT_TRUE(d().bid(b).ok());  // alone: the round closes, one award ahead
    ASSERT_EQ(d().scheduler().awards_of(a).size(), 1u);
    // A second agent's call opens the next round; a's call waits, parked: it has no room.
    std::string c = provider("c", true);
    std::optional<CallForProposals> second, parked;
    d().request_call(c, 0, [&](std::optional<CallForProposals> x) { second = x; });
    ASSERT_TRUE(second);
    d().request_call(a, 10000, [&](std::optional<CallForProposals> x) { parked = x; });
    EXPECT_FALSE(parked);
    // a leases its award: its call gets the open round now, long before the window ends.
    ASSERT_TRUE(ask(a)->work);
    ASSERT_TRUE(parked) << "the round would wait its whole window for a's bid";
    EXPECT_EQ(parked->round, second->round);
}

TEST_P(DistributorTest, AnAgentRegisteredToBidNeverTakesAnUnwonTask) {
    std::string agent = provider("agent", true), plain = provider("plain");
    project(1, Scheduling::kAuction);
    EXPECT_FALSE(ask(agent)->work);  // it must win the task first
    EXPECT_FALSE(ask(plain)->work);  // the task is offered in the open round
    advance(251);  // the round closes without a bid, and the next one offers the task again
    EXPECT_FALSE(ask(plain)->work);
    // The agent has not asked, bid or beaten for longer than its window (a poll and 5 s): it is
    // gone, no round holds the task, and one that does not bid takes what nobody won.
    advance(25'000);
    EXPECT_TRUE(ask(plain)->work);
}

// A group's project is auctioned among its members' agents only: no other agent is called for
// its tasks or wins them, no machine outside takes them unwon, and a member that leaves the group
// hands back what it had won.
TEST_P(DistributorTest, AGroupsAuctionedTasksGoOnlyToItsMembersMachines) {
    auto user = [&](const std::string& name) { return provider_account(name); };
    std::string member_user = user("member"), outsider_user = user("outsider");
    std::string owner = user("owner");
    Status made = store_->create_group(GroupRecord{"g1", "studio", owner, now_});
    ASSERT_TRUE(made.ok()) << made.error().message;
    ASSERT_TRUE(store_->set_member("g1", member_user, MemberState::kActive).ok());
    std::string member = provider("member", true, member_user);
    std::string outsider = provider("outsider", true, outsider_user);
    std::string plain = provider("plain", false, outsider_user);
    project(3, Scheduling::kAuction, 0, "g1");

    std::optional<CallForProposals> outsider_call, member_call;
    d().request_call(outsider, 0, [&](std::optional<CallForProposals> c) { outsider_call = c; });
    EXPECT_FALSE(outsider_call) << "an agent outside the group is called for its tasks";
    d().request_call(member, 0, [&](std::optional<CallForProposals> c) { member_call = c; });
    ASSERT_TRUE(member_call);
    ASSERT_EQ(member_call->tasks.size(), 3u);
    // The outsider has nothing it may bid for, so the member's bids close the round at once.
    BidSet b{member, member_call->round, 0, {}};
    for (const OfferedTask& t : member_call->tasks) b.bids.push_back(Bid{t.unit_id, t.work});
    auto awards = d().bid(b);
    ASSERT_TRUE(awards.ok()) << awards.error().message;
    ASSERT_EQ(awards->size(), 1u);  // one award ahead
    EXPECT_FALSE(ask(outsider)->work);
    EXPECT_FALSE(ask(plain)->work) << "a machine outside the group took an unwon task";
    // The store refuses the lease too, whoever asks for it.
    auto direct = store_->lease_unit(member_call->tasks[1].unit_id, plain, "x", now_, 30000);
    ASSERT_TRUE(direct.ok());
    EXPECT_FALSE(direct->has_value());
    auto w = ask(member);
    ASSERT_TRUE(w->work);
    EXPECT_EQ(w->work->unit_id, (*awards)[0]);

    // The member wins a second task, then its account leaves the group: the award goes back, and
    // nobody outside is offered it.
    advance(251);
    member_call.reset();
    d().request_call(member, 0, [&](std::optional<CallForProposals> c) { member_call = c; });
    ASSERT_TRUE(member_call);
    b = BidSet{member, member_call->round, 0, {}};
    for (const OfferedTask& t : member_call->tasks) b.bids.push_back(Bid{t.unit_id, t.work});
    ASSERT_TRUE(d().bid(b).ok());
    ASSERT_EQ(d().scheduler().awards_of(member).size(), 1u);
    ASSERT_TRUE(store_->remove_member("g1", member_user).ok());
    advance(d().settings().tick_ms);  // the scheduler reads memberships again each tick
    EXPECT_TRUE(d().scheduler().awards_of(member).empty());
    EXPECT_EQ(d().scheduler().snapshot().open.size(), 2u);
    EXPECT_FALSE(ask(plain)->work);
    outsider_call.reset();
    d().request_call(outsider, 0, [&](std::optional<CallForProposals> c) { outsider_call = c; });
    EXPECT_FALSE(outsider_call);
}

TEST_P(DistributorTest, ResultsAreCheckedBeforeAnythingIsStored) {
    project(1);
    std::string a = provider("a");
    auto w = ask(a);
    ASSERT_TRUE(w->work);
    Image tile(8, 8);
    std::string bytes = test::result_bytes(tile, *w->work);
    UnitUpload wrong_size{a, w->work->unit_id, "short", sha256_hex("short"), {}};
    auto r = d().submit_result(wrong_size);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find(w->work->edge_sums ? "pixels alone are" : "RGB float tile"),
              std::string::npos)
        << r.error().message;
    UnitUpload unknown{a, 424242, bytes, sha256_hex(bytes), {}};
    r = d().submit_result(unknown);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
    UnitUpload good{a, w->work->unit_id, bytes, sha256_hex(bytes), {}};
    r = d().submit_result(good);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(*r, CompleteOutcome::kAccepted);
    EXPECT_EQ(*d().submit_result(good), CompleteOutcome::kDuplicate);
    // The project is composed by the job queue, run here on this thread.
    d().run_pending();
    auto png = d().result("p1", std::nullopt, "png");
    ASSERT_TRUE(png.ok()) << png.error().message;
    EXPECT_EQ(png->bytes.substr(1, 3), "PNG");
}

// Exact validation

// A unit's result from a provider not yet trusted waits for another provider's copy (never its
// own); equal hashes finish the unit and count for both.
TEST_P(DistributorTest, AValidationCopyGoesToAnotherProviderAndAgreementFinishesTheUnit) {
    make_validating(1);
    std::string p = project(1);
    std::string a = provider("a"), b = provider("b");
    auto wa = ask(a);
    ASSERT_TRUE(wa->work);
    int64_t unit = wa->work->unit_id;
    const std::string h(64, '1');
    auto first = d().complete(a, unit, h, RenderReport{});
    ASSERT_TRUE(first.ok());
    EXPECT_EQ(*first, CompleteOutcome::kAwaitingCopy);
    EXPECT_FALSE(ask(a)->work);  // not its own copy
    auto wb = ask(b);
    ASSERT_TRUE(wb->work);
    EXPECT_EQ(wb->work->unit_id, unit);
    EXPECT_EQ(*d().complete(b, unit, h, RenderReport{}), CompleteOutcome::kAccepted);
    EXPECT_EQ(d().project(p)->project.state, ProjectState::kComposing);
    for (const std::string& id : {a, b}) EXPECT_EQ((*store_->get_provider(id))->agreed, 1);
    auto stats = d().statistics().system();
    EXPECT_EQ(stats->units_validated, 1);
    EXPECT_EQ(stats->validation_failures, 0);
}

// MAgArRO's analysis units are validated too: their computed channels (rays, variance) bit for
// bit, their measured times by tolerance. A slower machine's honest copy agrees; a copy with other
// rays is proven wrong (a third provider decides) and blocklists its provider; a copy whose times
// were made up is outvoted, but its provider, not proven wrong, is not blocklisted.
TEST_P(DistributorTest, AnalysisUnitsAreValidatedTheirTimesByTolerance) {
    make_validating(5);
    auto analysis_project = [&] {
        ProjectRecord p = project_record();
        UnitRecord u;
        u.region = u.core = Region{0, 0, 16, 16};
        u.kind = UnitKind::kAnalysis;
        EXPECT_TRUE(d().add_project(p, {u}).ok());
        return p.id;
    };
    // Costs: the left half four times the right's; rays and variance computed from the pixel.
    Image honest(16, 16);
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x)
            honest.at(x, y) = Rgb(x < 8 ? 40.0f + float(y % 3) : 10.0f, float(x + y), 0.5f * x);
    Image slower = honest;  // the same work on a machine 2.5 times slower, with some noise
    for (int i = 0; auto& p : slower.pixels()) p.x = p.x * 2.5f + float(i++ % 5);
    Image other_rays = honest;
    other_rays.at(3, 4).y += 1;
    Image made_up = honest;  // flattened: every pixel the mean cost
    for (auto& p : made_up.pixels()) p.x = 25.0f;
    auto upload = [&](const std::string& provider, const Image& result) {
        auto w = ask(provider);
        EXPECT_TRUE(w->work);
        if (!w->work) return CompleteOutcome::kUnknownUnit;
        EXPECT_EQ(w->work->kind, WorkKind::kAnalysis);
        std::string bytes = encode_tile(result);
        auto r =
            d().submit_result(UnitUpload{provider, w->work->unit_id, bytes, sha256_hex(bytes), {}});
        EXPECT_TRUE(r.ok()) << r.error().message;
        return r.ok() ? *r : CompleteOutcome::kUnknownUnit;
    };
    std::string a = provider("a"), b = provider("b"), wrong = provider("wrong"),
                dreamer = provider("dreamer");

    std::string first = analysis_project();
    EXPECT_EQ(upload(a, honest), CompleteOutcome::kAwaitingCopy);
    EXPECT_EQ(upload(b, slower), CompleteOutcome::kAccepted);
    EXPECT_EQ((*store_->get_provider(a))->agreed, 1);
    EXPECT_EQ((*store_->get_provider(b))->agreed, 1);
    EXPECT_EQ(d().project(first)->units[0].state, UnitState::kDone);

    analysis_project();
    EXPECT_EQ(upload(wrong, other_rays), CompleteOutcome::kAwaitingCopy);
    EXPECT_EQ(upload(a, honest), CompleteOutcome::kAwaitingCopy);  // one against one
    EXPECT_EQ(upload(b, slower), CompleteOutcome::kAccepted);
    EXPECT_TRUE((*store_->get_provider(wrong))->blocked);

    std::string third = analysis_project();
    EXPECT_EQ(upload(dreamer, made_up), CompleteOutcome::kAwaitingCopy);
    EXPECT_EQ(upload(a, honest), CompleteOutcome::kAwaitingCopy);
    EXPECT_EQ(upload(b, slower), CompleteOutcome::kAccepted);
    auto d_record = *store_->get_provider(dreamer);
    EXPECT_FALSE(d_record->blocked);
    EXPECT_EQ(d_record->disagreed, 0);
    EXPECT_EQ(d_record->agreed, 0);
    // The unit's result is one of the agreeing two, not the made-up one.
    auto unit = d().project(third)->units[0];
    std::string made_up_bytes = encode_tile(made_up);
    EXPECT_NE(unit.result_hash, sha256_hex(made_up_bytes));

    // Three copies whose times all disagree (and whose computed channels agree): too noisy to
    // decide, the first is taken (here all came at the same clock), no one is blamed, and the unit
    // does not wait for ever.
    Image moved = honest;
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x) moved.at(x, y).x = honest.at(15 - x, y).x;
    std::string mover = provider("mover");
    std::string fourth = analysis_project();
    EXPECT_EQ(upload(dreamer, made_up), CompleteOutcome::kAwaitingCopy);
    EXPECT_EQ(upload(a, honest), CompleteOutcome::kAwaitingCopy);
    EXPECT_EQ(upload(mover, moved), CompleteOutcome::kAccepted);
    const std::string taken = d().project(fourth)->units[0].result_hash;
    EXPECT_TRUE(taken == sha256_hex(made_up_bytes) || taken == sha256_hex(encode_tile(honest)))
        << "the first result (by time, then provider) is taken: " << taken;
    for (const std::string& p : {dreamer, a, mover})
        EXPECT_FALSE((*store_->get_provider(p))->blocked);

    // One copy proven wrong beside two honest ones whose times differ: the exact majority
    // convicts the wrong one at once (no fourth copy is needed), and the first honest copy is
    // taken.
    std::string wrong2 = provider("wrong2"), mover2 = provider("mover2");
    std::string fifth = analysis_project();
    EXPECT_EQ(upload(a, honest), CompleteOutcome::kAwaitingCopy);
    EXPECT_EQ(upload(wrong2, other_rays), CompleteOutcome::kAwaitingCopy);
    EXPECT_EQ(upload(mover2, moved), CompleteOutcome::kAccepted);
    EXPECT_TRUE((*store_->get_provider(wrong2))->blocked);
    EXPECT_FALSE((*store_->get_provider(mover2))->blocked);
    EXPECT_EQ(d().project(fifth)->units[0].result_hash, sha256_hex(encode_tile(honest)));
}

// Two providers outvote a liar: it is blocklisted everywhere, and a result it delivered
// unchecked earlier (no one else was online then) is reset, its project back to rendering.
TEST_P(DistributorTest, ALiarOutvotedByTwoIsBlocklistedAndItsUncheckedResultsRenderedAgain) {
    make_validating(1);
    const std::string good(64, 'a'), bad(64, 'b');
    std::string early = project(1);
    auto credentials = d().register_provider(ProviderRegistration{"liar", 1, 1.0, false, ""});
    ASSERT_TRUE(credentials.ok());
    std::string liar = credentials->id;
    auto w0 = ask(liar);
    ASSERT_TRUE(w0->work);
    EXPECT_EQ(*d().complete(liar, w0->work->unit_id, bad, {}), CompleteOutcome::kAccepted);
    EXPECT_EQ(d().project(early)->project.state, ProjectState::kComposing);

    std::string a = provider("a"), b = provider("b");
    std::string p = project(1);
    auto w1 = ask(liar);
    ASSERT_TRUE(w1->work);
    int64_t unit = w1->work->unit_id;
    EXPECT_EQ(*d().complete(liar, unit, bad, {}), CompleteOutcome::kAwaitingCopy);
    ASSERT_EQ(ask(a)->work->unit_id, unit);
    // Two results that differ: neither has a majority, a third provider decides.
    EXPECT_EQ(*d().complete(a, unit, good, {}), CompleteOutcome::kAwaitingCopy);
    ASSERT_EQ(ask(b)->work->unit_id, unit);
    EXPECT_EQ(*d().complete(b, unit, good, {}), CompleteOutcome::kAccepted);

    auto done = d().project(p);
    EXPECT_EQ(done->units[0].result_hash, good);
    EXPECT_EQ(done->project.state, ProjectState::kComposing);
    auto l = *store_->get_provider(liar);
    EXPECT_TRUE(l->blocked);
    EXPECT_EQ(l->disagreed, 1);
    auto refused = d().identifier().authenticate(liar, credentials->token);
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("blocklisted"), std::string::npos);
    // The early project's unit is rendered again, by an honest provider.
    auto again = d().project(early);
    EXPECT_EQ(again->project.state, ProjectState::kRendering);
    EXPECT_EQ(again->units[0].state, UnitState::kQueued);
    EXPECT_EQ(ask(a)->work->unit_id, again->units[0].id);
    auto stats = d().statistics().system();
    EXPECT_EQ(stats->validation_failures, 1);
}

// A frame's photon unit is handed out first, and its tiles only once its map is in: a provider
// that asks meanwhile waits, and gets a tile naming the map as soon as it comes. Uploads are
// checked: a map must be well formed and made with the project's settings, a tile must name the
// frame's map as it is now.
TEST_P(DistributorTest, AFramesTilesWaitForItsPhotonMapAndNameIt) {
    std::string p = photon_project(2);
    std::string a = provider("a"), b = provider("b");
    auto wa = ask(a);
    ASSERT_TRUE(wa->work);
    EXPECT_EQ(wa->work->kind, WorkKind::kPhotons);
    EXPECT_EQ(wa->work->settings.photons, 1000);
    EXPECT_TRUE(wa->work->photon_map.empty());
    auto wb = ask(b, 30000);
    EXPECT_FALSE(wb->answered) << "a tile was handed out before its frame's photon map";

    const int64_t unit = wa->work->unit_id;
    auto refused = [&](const std::string& bytes, const std::string& says) {
        auto r = d().submit_result(UnitUpload{a, unit, bytes, sha256_hex(bytes), {}});
        if (r.ok()) return ::testing::AssertionFailure() << "accepted";
        if (r.error().message.find(says) == std::string::npos)
            return ::testing::AssertionFailure() << r.error().message;
        return ::testing::AssertionSuccess();
    };
    EXPECT_TRUE(refused(encode_tile(Image(16, 8)), "photon unit"));
    EXPECT_TRUE(refused(photon_map_bytes(1, 999), "a map of 999 photons"));
    EXPECT_FALSE(wb->answered);
    const std::string map = photon_map_bytes(1);
    auto in = d().submit_result(UnitUpload{a, unit, map, sha256_hex(map), {}});
    ASSERT_TRUE(in.ok()) << in.error().message;
    EXPECT_EQ(*in, CompleteOutcome::kAccepted);
    ASSERT_TRUE(wb->answered);
    ASSERT_TRUE(wb->work);
    EXPECT_EQ(wb->work->kind, WorkKind::kRender);
    EXPECT_EQ(wb->work->photon_map, sha256_hex(map));
    // The map is a blob the tile's provider may download; no one else may.
    EXPECT_TRUE(d().scene_blob(b, sha256_hex(map)).ok());
    std::string c = provider("c");
    EXPECT_FALSE(d().scene_blob(c, sha256_hex(map)).ok());

    const std::string tile = test::result_bytes(Image(8, 8), *wb->work);
    RenderReport other;
    other.photon_map = std::string(64, 'e');
    auto wrong = d().submit_result(UnitUpload{b, wb->work->unit_id, tile, sha256_hex(tile), other});
    ASSERT_FALSE(wrong.ok());
    EXPECT_EQ(wrong.error().code, ErrorCode::kConflict);
    EXPECT_NE(wrong.error().message.find("photon map"), std::string::npos);
    RenderReport used;
    used.photon_map = sha256_hex(map);
    auto good = d().submit_result(UnitUpload{b, wb->work->unit_id, tile, sha256_hex(tile), used});
    ASSERT_TRUE(good.ok()) << good.error().message;
    EXPECT_EQ(*good, CompleteOutcome::kAccepted);
    auto last = ask(a);
    ASSERT_TRUE(last->work);
    EXPECT_EQ(last->work->photon_map, sha256_hex(map));
    const std::string last_tile = test::result_bytes(Image(8, 8), *last->work);
    auto done = d().submit_result(
        UnitUpload{a, last->work->unit_id, last_tile, sha256_hex(last_tile), used});
    ASSERT_TRUE(done.ok()) << done.error().message;
    EXPECT_EQ(d().project(p)->project.state, ProjectState::kComposing);
    d().run_pending();
    EXPECT_EQ(d().project(p)->project.state, ProjectState::kDone);
}

// A MAgArRO project with photons: its photon unit may finish before the Analyst has planned the
// tiles; that finishes nothing (the project waits for its plan, it is not composed empty).
// The deadline mode re-plans as providers come and go: the queued tasks' samples are scaled so
// that the predicted finish on the providers online fills the time left; a unit already rendered
// or being rendered keeps its samples.
TEST_P(DistributorTest, ADeadlineIsReplannedAsProvidersComeAndGo) {
    const std::string id = planned_deadline_project();
    ASSERT_FALSE(HasFailure());
    auto spp_of = [&](size_t i) {
        auto u = d().project(id)->units[i];
        return u.params.spp.value_or(16);
    };
    // No provider: nothing to predict on, the plan stays.
    advance(3000);
    EXPECT_EQ(spp_of(0), 16);
    // One provider of speed 1: 80 s of work in the 97 s left is within the plan's band (85 %).
    std::string a = provider("a");
    advance(3000);
    EXPECT_EQ(spp_of(0), 16);
    // It takes a unit; a second provider comes: 7 queued units on two providers plus the one
    // being rendered leave time for about twice the samples.
    auto wa = ask(a);
    ASSERT_TRUE(wa->work);
    std::string b = provider("b");
    advance(3000);
    const auto planned = d().project(id);
    int doubled = 0;
    for (const UnitRecord& u : planned->units) {
        if (u.id == wa->work->unit_id) {
            EXPECT_FALSE(u.params.spp) << "the unit being rendered keeps its samples";
            continue;
        }
        EXPECT_GE(u.params.spp.value_or(16), 24) << u.core.to_string();
        EXPECT_LE(u.params.spp.value_or(16), 40) << u.core.to_string();
        EXPECT_NEAR(u.work, 10.0 * u.params.spp.value_or(16) / 16, 1e-9);
        doubled += u.params.spp.value_or(16) > 16;
    }
    EXPECT_EQ(doubled, 7);
    auto settings = project_settings_from_json(json::parse(planned->project.settings_json));
    ASSERT_TRUE(settings.ok());
    EXPECT_EQ(settings->replans, 1);
    EXPECT_LE(settings->replan_finish_seconds, 100.0);
    EXPECT_GT(settings->replan_finish_seconds, 80.0);
    // Both go silent (offline after 60 s): nothing is re-planned for no one. Then one comes back
    // with 30 s left: the queued tasks get fewer samples than they had.
    auto replans = [&] {
        auto now = project_settings_from_json(json::parse(d().project(id)->project.settings_json));
        return now.ok() ? now->replans : -1;
    };
    advance(61000);
    advance(3000);
    EXPECT_EQ(replans(), 1);
    const int before = spp_of(1);
    ASSERT_TRUE(d().heartbeat(Heartbeat{a, 0, std::nullopt, ""}).ok());
    advance(3000);
    EXPECT_LT(spp_of(1), before);
    EXPECT_EQ(replans(), 2);
}

// A render group's deadline project is re-planned on its members' machines only: the
// machines outside the group never render it, so they must not make its plan look faster.
TEST_P(DistributorTest, AGroupsDeadlineIsReplannedOnItsMembersMachinesOnly) {
    auto user = [&](const std::string& name) { return provider_account(name); };
    std::string member_user = user("member"), outsider_user = user("outsider");
    ASSERT_TRUE(store_->create_group(GroupRecord{"g1", "studio", user("owner"), now_}).ok());
    ASSERT_TRUE(store_->set_member("g1", member_user, MemberState::kActive).ok());
    const std::string id = planned_deadline_project("g1");
    ASSERT_FALSE(HasFailure());
    auto spp_of = [&](size_t i) { return d().project(id)->units[i].params.spp.value_or(16); };
    // Three machines outside the group come: the plan still fits the one member's time (none
    // is online yet, so nothing is predicted), not four machines' worth.
    for (const char* name : {"o1", "o2", "o3"}) provider(name, false, outsider_user);
    advance(3000);
    EXPECT_EQ(spp_of(0), 16) << "re-planned on machines that may not render the project";
    // The member comes: 80 s of work in the 97 s left on one machine is within the band.
    provider("member", false, member_user);
    advance(3000);
    EXPECT_EQ(spp_of(0), 16);
    // A second member machine: now there is time for about twice the samples.
    provider("member2", false, member_user);
    advance(3000);
    EXPECT_GE(spp_of(0), 24);
    EXPECT_LE(spp_of(0), 40);
}

TEST_P(DistributorTest, APhotonMapDoneBeforeThePlanFinishesNothing) {
    ProjectRecord p = project_record();
    ProjectSettings s = photon_settings();
    s.partition = "magarro";
    p.settings_json = to_json(s).dump();
    std::vector<UnitRecord> units(2);
    units[0].kind = UnitKind::kPhotons;
    units[0].region = units[0].core = Region{0, 0, 8, 8};
    units[1].kind = UnitKind::kAnalysis;
    units[1].region = units[1].core = Region{0, 0, 2, 2};
    ASSERT_TRUE(d().add_project(p, units).ok());
    std::string a = provider("a"), b = provider("b");
    auto wa = ask(a), wb = ask(b);
    ASSERT_TRUE(wa->work && wb->work);
    EXPECT_EQ(wa->work->kind, WorkKind::kPhotons);
    EXPECT_EQ(wb->work->kind, WorkKind::kAnalysis);
    EXPECT_EQ(wb->work->settings.photons, 0) << "the analysis builds no map of its own";
    const std::string map = photon_map_bytes(1);
    ASSERT_EQ(*d().submit_result(UnitUpload{a, wa->work->unit_id, map, sha256_hex(map), {}}),
              CompleteOutcome::kAccepted);
    EXPECT_EQ(d().project(p.id)->project.state, ProjectState::kRendering);
}

// A photon map is checked by a second provider's copy whenever one can make it (every tile of the
// frame depends on it). A map a liar got accepted while it was alone is found out later: the map
// and every tile of its frame, whoever rendered them, are made again.
TEST_P(DistributorTest, ALiarsPhotonMapIsMadeAgainWithEveryTileOfItsFrame) {
    make_validating(1);
    auto credentials = d().register_provider(ProviderRegistration{"liar", 1, 1.0, false, ""});
    ASSERT_TRUE(credentials.ok());
    const std::string liar = credentials->id;
    const std::string bad = photon_map_bytes(9), good = photon_map_bytes(1);
    std::string early = photon_project(1);
    auto w0 = ask(liar);
    ASSERT_TRUE(w0->work);
    ASSERT_EQ(w0->work->kind, WorkKind::kPhotons);
    // Alone, it is not checked.
    ASSERT_EQ(*d().submit_result(UnitUpload{liar, w0->work->unit_id, bad, sha256_hex(bad), {}}),
              CompleteOutcome::kAccepted);
    std::string a = provider("a"), b = provider("b");
    auto tile_of_early = ask(a);
    ASSERT_TRUE(tile_of_early->work);
    ASSERT_EQ(tile_of_early->work->photon_map, sha256_hex(bad));
    const std::string tile = test::result_bytes(Image(8, 8), *tile_of_early->work);
    RenderReport with_bad;
    with_bad.photon_map = sha256_hex(bad);
    ASSERT_EQ(*d().submit_result(
                  UnitUpload{a, tile_of_early->work->unit_id, tile, sha256_hex(tile), with_bad}),
              CompleteOutcome::kAwaitingCopy);  // a's first result
    auto copy_of_early = ask(b);
    ASSERT_TRUE(copy_of_early->work);
    ASSERT_EQ(*d().submit_result(
                  UnitUpload{b, copy_of_early->work->unit_id, tile, sha256_hex(tile), with_bad}),
              CompleteOutcome::kAccepted);
    EXPECT_EQ(d().project(early)->project.state, ProjectState::kComposing);

    // Now others are online: the liar's next map waits for copies, which outvote it.
    std::string later = photon_project(1);
    auto w1 = ask(liar);
    ASSERT_TRUE(w1->work);
    ASSERT_EQ(w1->work->kind, WorkKind::kPhotons);
    const int64_t unit = w1->work->unit_id;
    EXPECT_EQ(*d().submit_result(UnitUpload{liar, unit, bad, sha256_hex(bad), {}}),
              CompleteOutcome::kAwaitingCopy);
    EXPECT_FALSE(ask(liar)->work);  // not its own copy, and the tile waits for the map
    ASSERT_EQ(ask(a)->work->unit_id, unit);
    EXPECT_EQ(*d().submit_result(UnitUpload{a, unit, good, sha256_hex(good), {}}),
              CompleteOutcome::kAwaitingCopy);
    ASSERT_EQ(ask(b)->work->unit_id, unit);
    EXPECT_EQ(*d().submit_result(UnitUpload{b, unit, good, sha256_hex(good), {}}),
              CompleteOutcome::kAccepted);
    EXPECT_TRUE((*store_->get_provider(liar))->blocked);
    EXPECT_EQ(d().project(later)->units[0].result_hash, sha256_hex(good));

    // The early frame's map and its tile, rendered by honest providers with the liar's map, are
    // made again: the map first.
    auto again = d().project(early);
    EXPECT_EQ(again->project.state, ProjectState::kRendering);
    ASSERT_EQ(again->units.size(), 2u);
    EXPECT_EQ(again->units[0].state, UnitState::kQueued);
    EXPECT_EQ(again->units[1].state, UnitState::kQueued);
    auto redo = ask(a);
    ASSERT_TRUE(redo->work);
    EXPECT_EQ(redo->work->unit_id, again->units[0].id);
    EXPECT_EQ(redo->work->kind, WorkKind::kPhotons);
}

// When no second provider comes for a copy (the other one went away), the unit is taken with
// the result it has after two leases, instead of holding the project up.
TEST_P(DistributorTest, AUnitNoSecondProviderComesForIsTakenAfterTwoLeases) {
    validating_ = true;
    DistributorSettings s;
    s.validate_first = 1;
    s.lease_seconds = 10;
    make(s);
    std::string p = project(1);
    std::string a = provider("a");
    provider("b");  // online now, never asks
    auto w = ask(a);
    ASSERT_TRUE(w->work);
    EXPECT_EQ(*d().complete(a, w->work->unit_id, std::string(64, 'c'), {}),
              CompleteOutcome::kAwaitingCopy);
    advance(19'000);
    EXPECT_EQ(d().project(p)->units[0].state, UnitState::kQueued);
    advance(2'000);
    EXPECT_EQ(d().project(p)->units[0].state, UnitState::kDone);
    EXPECT_EQ(d().project(p)->project.state, ProjectState::kComposing);
}

// Statistics over time: every stats interval the figures of then, and what happened in the
// interval (units done, leases lost), on the injected clock.
TEST_P(DistributorTest, StatisticsKeepTheFiguresOverTimeWithWhatEachIntervalSaw) {
    DistributorSettings s;
    s.stats_interval_ms = 10'000;
    s.stats_keep_ms = 25'000;
    make(s);
    int64_t start = now_;
    d().tick();  // the first tick starts the clock of the samples
    project(3);
    std::string a = provider("a");
    auto w = ask(a);
    ASSERT_TRUE(w->work);
    Image tile(8, 8);
    std::string bytes = test::result_bytes(tile, *w->work);
    ASSERT_TRUE(d().submit_result({a, w->work->unit_id, bytes, sha256_hex(bytes), {}}).ok());
    auto lost = ask(a);  // taken, then a is silent past its lease
    ASSERT_TRUE(lost->work);
    advance(10'000);
    auto h = d().statistics().history(0, 100);
    ASSERT_TRUE(h.ok()) << h.error().message;
    ASSERT_EQ(h->size(), 1u);
    EXPECT_EQ((*h)[0].t_ms, start + 10'000);
    EXPECT_EQ((*h)[0].units_done, 1);
    EXPECT_EQ((*h)[0].units_queued, 1);
    EXPECT_EQ((*h)[0].units_leased, 1);
    EXPECT_EQ((*h)[0].projects_rendering, 1);
    EXPECT_EQ((*h)[0].lease_expiries, 0);
    for (int i = 0; i < 60; ++i) advance(500);  // the lease (30 s) runs out meanwhile
    h = d().statistics().history(0, 100);
    ASSERT_TRUE(h.ok());
    // Samples older than 25 s are forgotten; the expiry is counted in the interval it fell in,
    // once; nothing was done after the first.
    ASSERT_EQ(h->size(), 3u);
    int64_t expiries = 0, done = 0;
    for (const StatsSample& x : *h) {
        expiries += x.lease_expiries;
        done += x.units_done;
        EXPECT_GT(x.t_ms, now_ - 25'000);
    }
    EXPECT_EQ(expiries, 1);
    EXPECT_EQ(done, 0);
    EXPECT_EQ(h->back().units_queued, 2);  // the lost unit is queued again
    EXPECT_EQ(h->back().units_leased, 0);
    // The newest `limit`, oldest first.
    auto last = d().statistics().history(0, 1);
    ASSERT_TRUE(last.ok());
    ASSERT_EQ(last->size(), 1u);
    EXPECT_EQ(last->front().t_ms, h->back().t_ms);
}

// A machine's history: its units and CPU time by hour, every hour listed.
TEST_P(DistributorTest, AMachinesHistoryCountsItsUnitsByHour) {
    project(3);
    std::string a = provider("a"), b = provider("b");
    Image tile(8, 8);
    auto finish = [&](const std::string& who) {
        auto w = ask(who);
        ASSERT_TRUE(w->work);
        const std::string bytes = test::result_bytes(tile, *w->work);
        RenderReport report;
        report.cpu_seconds = 2.5;
        ASSERT_TRUE(
            d().submit_result({who, w->work->unit_id, bytes, sha256_hex(bytes), report}).ok());
    };
    int64_t since = now_;
    finish(a);
    finish(b);
    now_ += 3'600'000 + 5;  // the next hour
    finish(a);
    now_ += 3'600'000;  // an hour without work
    auto h = d().statistics().machine_history(a, since, 3'600'000);
    ASSERT_TRUE(h.ok()) << h.error().message;
    ASSERT_EQ(h->size(), 3u);
    EXPECT_EQ((*h)[0].t_ms, since);
    EXPECT_EQ((*h)[0].units_done, 1);
    EXPECT_DOUBLE_EQ((*h)[0].cpu_seconds, 2.5);
    EXPECT_EQ((*h)[1].units_done, 1);
    EXPECT_EQ((*h)[2].units_done, 0);
    auto other = d().statistics().machine_history(b, since, 3'600'000);
    ASSERT_TRUE(other.ok());
    EXPECT_EQ(other->front().units_done, 1);
}

// A deleted project is gone at once for every request, and no unit of it is leased; its units
// go a batch per job (5,000), off the request path; a server that stopped half-way goes on.
TEST_P(DistributorTest, ADeletedProjectIsGoneAtOnceAndItsUnitsGoInBatches) {
    const std::string huge = project(12'000), other = project(2);
    std::string a = provider("a");
    auto w = ask(a);
    ASSERT_TRUE(w->work);
    EXPECT_EQ(w->work->project_id, huge);
    const int64_t held = w->work->unit_id;
    ASSERT_TRUE(d().remove(huge).ok());
    EXPECT_EQ(d().project(huge).error().code, ErrorCode::kNotFound);
    EXPECT_EQ(d().remove(huge).error().code, ErrorCode::kNotFound);
    auto listed = store_->list_projects();
    ASSERT_TRUE(listed.ok());
    ASSERT_EQ(listed->size(), 1u);
    EXPECT_EQ(listed->front().id, other);
    EXPECT_EQ((*store_->get_unit(held))->state, UnitState::kFailed);  // its lease is over
    auto next = ask(a);
    ASSERT_TRUE(next->work);
    EXPECT_EQ(next->work->project_id, other);
    // One batch, as if the server stopped then: another one finds the deletion and finishes it.
    ASSERT_TRUE(*store_->delete_project_batch(huge, Distributor::kUnitsPerDeleteBatch));
    EXPECT_EQ(*store_->projects_being_deleted(), std::vector<std::string>{huge});
    make({});
    d().recover();
    d().run_pending();
    EXPECT_TRUE(store_->projects_being_deleted()->empty());
    EXPECT_FALSE(store_->get_unit(held)->has_value());
    EXPECT_TRUE(store_->list_units(huge)->empty());
    EXPECT_EQ(store_->list_units(other)->size(), 2u);
}

// A cancelled project is final at once (nothing of it is leased); its queued units are failed a
// batch per job; a server that stopped before the last one goes on.
TEST_P(DistributorTest, ACancelledProjectsQueuedUnitsAreFailedInBatches) {
    const std::string huge = project(12'000), other = project(1);
    std::string a = provider("a");
    auto w = ask(a);
    ASSERT_TRUE(w->work);
    ASSERT_TRUE(d().cancel(huge).ok());
    EXPECT_EQ(d().project(huge)->project.state, ProjectState::kCancelled);
    EXPECT_EQ((*store_->get_unit(w->work->unit_id))->state, UnitState::kFailed);
    auto next = ask(a);
    ASSERT_TRUE(next->work);
    EXPECT_EQ(next->work->project_id, other);
    EXPECT_EQ(*store_->final_projects_with_queued_units(), std::vector<std::string>{huge});
    make({});  // stopped before any batch: another server goes on
    d().recover();
    d().run_pending();
    EXPECT_TRUE(store_->final_projects_with_queued_units()->empty());
    auto units = store_->list_units(huge);
    ASSERT_TRUE(units.ok());
    ASSERT_EQ(units->size(), 12'000u);
    for (const UnitRecord& u : *units) ASSERT_EQ(u.state, UnitState::kFailed);
}

INSTANTIATE_TEST_SUITE_P(Sqlite, DistributorTest, ::testing::Values(test::StoreBackend::kSqlite));
INSTANTIATE_TEST_SUITE_P(Postgres, DistributorTest,
                         ::testing::Values(test::StoreBackend::kPostgres));

}  // namespace
}  // namespace yafrid
