// Tests of the Store on SQLite and on PostgreSQL: scheduling order, leases, failures and
// blocklists, restarts, migrations and statistics. Each test uses a fresh database: a SQLite file
// in its own temporary folder, or a new database on the process's own PostgreSQL server.
#include "server/store/store.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "server/store/sql_db.h"
#include "test_postgres.h"
#include "util/hash.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

constexpr int64_t kLeaseMs = 60'000;

ProjectRecord make_project(const std::string& id, int priority, int64_t created_ms) {
    ProjectRecord p;
    p.id = id;
    p.name = "project " + id;
    p.manifest_hash = std::string(64, 'a');
    p.settings_json = R"({"width":64,"height":64})";
    p.priority = priority;
    p.created_ms = created_ms;
    p.updated_ms = created_ms;
    return p;
}

// `count` 16x16 tiles in a row, each grown by a 2-pixel overlap band.
std::vector<UnitRecord> make_units(int count, int frame = 0) {
    std::vector<UnitRecord> units;
    for (int i = 0; i < count; ++i) {
        UnitRecord u;
        u.frame = frame;
        u.core = Region{i * 16, 0, i * 16 + 16, 16};
        u.region = Region{std::max(0, i * 16 - 2), 0, i * 16 + 18, 18};
        units.push_back(u);
    }
    return units;
}

ProviderRecord make_provider(const std::string& id, int64_t now_ms) {
    ProviderRecord p;
    p.id = id;
    p.name = "provider " + id;
    p.token_hash = std::string(64, 'b');
    p.threads = 8;
    p.speed = 1.5;
    p.created_ms = now_ms;
    p.last_seen_ms = now_ms;
    return p;
}

using Backend = test::StoreBackend;

class StoreTest : public ::testing::TestWithParam<Backend> {
  protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("yafrid-store-test-" + random_token(8));
        fs::create_directories(dir_);
        if (GetParam() == Backend::kPostgres) {
            YAFRID_REQUIRE_POSTGRES(pg_);
            uri_ = pg_->fresh_database();
        }
        store_ = open();
        ASSERT_NE(store_, nullptr);
    }

    void TearDown() override {
        store_.reset();
        std::error_code ec;
        fs::remove_all(dir_, ec);
    }

    fs::path db_path() const { return dir_ / "yafrid.db"; }

    std::unique_ptr<Store> open() {
        auto store = GetParam() == Backend::kPostgres ? open_postgres_store(uri_)
                                                      : open_sqlite_store(db_path());
        EXPECT_TRUE(store.ok()) << store.error().message;
        return store.ok() ? std::move(*store) : nullptr;
    }

    // Runs SQL on the database itself, past the store (the store must be closed).
    void exec_on_database(const std::string& sql) {
        if (GetParam() == Backend::kPostgres) {
            auto db = open_postgres_db(uri_);
            ASSERT_TRUE(db.ok()) << db.error().message;
            ASSERT_TRUE((*db)->exec_script("test", sql.c_str()).ok());
        } else {
            auto db = open_sqlite_db(db_path());
            ASSERT_TRUE(db.ok()) << db.error().message;
            ASSERT_TRUE((*db)->exec_script("test", sql.c_str()).ok());
        }
    }

    void create(const ProjectRecord& p, const std::vector<UnitRecord>& units) {
        Status s = store_->create_project(p, units);
        ASSERT_TRUE(s.ok()) << s.error().message;
    }

    void add_provider(const std::string& id, int64_t now_ms = 0) {
        Status s = store_->create_provider(make_provider(id, now_ms));
        ASSERT_TRUE(s.ok()) << s.error().message;
    }

    // Leases the next unit; fails the test on a store error.
    std::optional<UnitRecord> lease(const std::string& provider, const std::string& token,
                                    int64_t now_ms = 1000, int64_t lease_ms = kLeaseMs) {
        auto unit = store_->lease_next_unit(provider, token, now_ms, lease_ms);
        EXPECT_TRUE(unit.ok()) << unit.error().message;
        return unit.ok() ? *unit : std::nullopt;
    }

    CompleteResult complete(int64_t unit_id, const std::string& provider, int64_t now_ms = 2000) {
        RenderReport report{1.25, 9.5, UsedParams{16, 2, 5, 4}, ""};
        auto r = store_->complete_unit(unit_id, provider, std::string(64, 'c'), report, now_ms);
        EXPECT_TRUE(r.ok()) << r.error().message;
        return r.ok() ? *r : CompleteResult{};
    }

    FailOutcome fail(const UnitRecord& u, const std::string& error = "out of memory") {
        auto r = store_->fail_unit(u.id, u.provider_id, u.lease, error, FailurePolicy{}, 3000);
        EXPECT_TRUE(r.ok()) << r.error().message;
        return r.ok() ? *r : FailOutcome::kStale;
    }

    ProjectRecord project(const std::string& id) {
        auto p = store_->get_project(id);
        EXPECT_TRUE(p.ok() && p->has_value());
        return p.ok() && p->has_value() ? **p : ProjectRecord{};
    }

    UnitRecord unit(int64_t id) {
        auto u = store_->get_unit(id);
        EXPECT_TRUE(u.ok() && u->has_value());
        return u.ok() && u->has_value() ? **u : UnitRecord{};
    }

    std::vector<UnitRecord> units(const std::string& project_id) {
        auto u = store_->list_units(project_id);
        EXPECT_TRUE(u.ok()) << u.error().message;
        return u.ok() ? *u : std::vector<UnitRecord>{};
    }

    ProviderRecord provider(const std::string& id) {
        auto p = store_->get_provider(id);
        EXPECT_TRUE(p.ok() && p->has_value());
        return p.ok() && p->has_value() ? **p : ProviderRecord{};
    }

    fs::path dir_;
    test::TestPostgres* pg_ = nullptr;
    std::string uri_;  // the PostgreSQL database's
    std::unique_ptr<Store> store_;
};

// What only the SQLite file format has (a file that is not a database, a folder to make).
class SqliteStoreTest : public StoreTest {};

TEST_P(StoreTest, CreatingAProjectAssignsUnitIds) {
    create(make_project("p1", 3, 100), make_units(3, 7));

    ProjectRecord p = project("p1");
    EXPECT_EQ(p.name, "project p1");
    EXPECT_EQ(p.state, ProjectState::kQueued);
    EXPECT_EQ(p.priority, 3);
    EXPECT_EQ(p.created_ms, 100);
    EXPECT_EQ(p.settings_json, R"({"width":64,"height":64})");

    std::vector<UnitRecord> list = units("p1");
    ASSERT_EQ(list.size(), 3u);
    std::vector<UnitRecord> expected = make_units(3, 7);
    for (size_t i = 0; i < list.size(); ++i) {
        EXPECT_GT(list[i].id, 0);
        if (i > 0) {
            EXPECT_GT(list[i].id, list[i - 1].id);
        }
        EXPECT_EQ(list[i].project_id, "p1");
        EXPECT_EQ(list[i].frame, 7);
        EXPECT_EQ(list[i].region, expected[i].region);
        EXPECT_EQ(list[i].core, expected[i].core);
        EXPECT_EQ(list[i].state, UnitState::kQueued);
        EXPECT_EQ(list[i].attempts, 0);
        EXPECT_TRUE(list[i].lease.empty());
    }
    EXPECT_EQ(unit(list[1].id).core, expected[1].core);

    auto missing = store_->get_unit(list.back().id + 100);
    ASSERT_TRUE(missing.ok());
    EXPECT_FALSE(missing->has_value());
    auto no_project = store_->get_project("nope");
    ASSERT_TRUE(no_project.ok());
    EXPECT_FALSE(no_project->has_value());
}

TEST_P(StoreTest, DuplicateProjectIsRefusedAndNothingIsWritten) {
    create(make_project("p1", 0, 100), make_units(2));
    Status again = store_->create_project(make_project("p1", 0, 200), make_units(5));
    ASSERT_FALSE(again.ok());
    EXPECT_EQ(again.error().code, ErrorCode::kInvalidArgument);
    EXPECT_EQ(again.error().message.rfind("store: create_project: ", 0), 0u)
        << again.error().message;
    EXPECT_EQ(units("p1").size(), 2u);
}

TEST_P(StoreTest, ABatchCommitsItsCallsTogetherAndACallThatFailsUndoesOnlyItsOwnWrites) {
    create(make_project("p1", 0, 100), make_units(4));
    add_provider("a");
    // Two units leased and one completed in one batch; a call in it that fails (a lease with no
    // token) writes nothing and does not stop the others.
    std::optional<UnitRecord> first, second;
    Status batch = store_->batch([&]() -> Status {
        first = lease("a", "lease-1");
        auto refused = store_->lease_next_unit("a", "", 1000, kLeaseMs);
        EXPECT_FALSE(refused.ok());
        second = lease("a", "lease-2");
        if (!first || !second) return make_error(ErrorCode::kInternal, "nothing to lease");
        auto done =
            store_->complete_unit(first->id, "a", std::string(64, 'c'), RenderReport{}, 2000);
        if (!done.ok()) return done.error();
        // A batch in the batch is part of it.
        return store_->batch([&]() -> Status {
            auto again =
                store_->complete_unit(first->id, "a", std::string(64, 'c'), RenderReport{}, 2000);
            if (!again.ok()) return again.error();
            EXPECT_EQ(again->outcome, CompleteOutcome::kDuplicate);  // it sees its own writes
            return Status();
        });
    });
    ASSERT_TRUE(batch.ok()) << batch.error().message;
    ASSERT_TRUE(first && second);
    EXPECT_EQ(unit(first->id).state, UnitState::kDone);
    EXPECT_EQ(unit(second->id).state, UnitState::kLeased);
    EXPECT_EQ(unit(second->id).lease, "lease-2");
    // A batch whose body fails keeps nothing it wrote, the savepoints its calls released
    // included; the store goes on.
    std::optional<UnitRecord> third;
    Status failed = store_->batch([&]() -> Status {
        third = lease("a", "lease-3");
        auto done =
            store_->complete_unit(second->id, "a", std::string(64, 'c'), RenderReport{}, 2000);
        EXPECT_TRUE(done.ok());
        return make_error(ErrorCode::kConflict, "the caller changed its mind");
    });
    ASSERT_FALSE(failed.ok());
    EXPECT_EQ(failed.error().code, ErrorCode::kConflict);
    ASSERT_TRUE(third);
    EXPECT_EQ(unit(third->id).state, UnitState::kQueued);
    EXPECT_EQ(unit(second->id).state, UnitState::kLeased);
    EXPECT_EQ(provider("a").units_done, 1);
    auto again = lease("a", "lease-4");
    ASSERT_TRUE(again);
    EXPECT_EQ(again->id, third->id);
    // What a batch committed is on disk: the store opened again sees it.
    store_.reset();
    store_ = open();
    ASSERT_NE(store_, nullptr);
    EXPECT_EQ(unit(first->id).state, UnitState::kDone);
    EXPECT_EQ(unit(second->id).state, UnitState::kLeased);
    EXPECT_EQ(unit(third->id).lease, "lease-4");
}

TEST_P(StoreTest, LeaseOrderIsPriorityThenAgeThenId) {
    create(make_project("old-low", 0, 100), make_units(2));
    create(make_project("new-high", 5, 300), make_units(2));
    create(make_project("old-high", 5, 200), make_units(2));

    std::vector<std::string> order;
    std::vector<int64_t> ids;
    for (int i = 0; i < 6; ++i) {
        auto u = lease("prov", fmt::format("lease-{}", i), 1000 + i);
        ASSERT_TRUE(u.has_value());
        order.push_back(u->project_id);
        ids.push_back(u->id);
        EXPECT_EQ(u->state, UnitState::kLeased);
        EXPECT_EQ(u->provider_id, "prov");
        EXPECT_EQ(u->lease, fmt::format("lease-{}", i));
        EXPECT_EQ(u->attempts, 1);
        EXPECT_EQ(u->deadline_ms, 1000 + i + kLeaseMs);
        EXPECT_EQ(u->leased_ms, 1000 + i);
    }
    EXPECT_EQ(order, (std::vector<std::string>{"old-high", "old-high", "new-high", "new-high",
                                               "old-low", "old-low"}));
    EXPECT_LT(ids[0], ids[1]);
    EXPECT_LT(ids[2], ids[3]);
    EXPECT_FALSE(lease("prov", "lease-x").has_value());

    // The first lease of each project starts it.
    EXPECT_EQ(project("old-high").state, ProjectState::kRendering);
    EXPECT_EQ(project("old-high").started_ms, 1000);
    EXPECT_EQ(project("new-high").started_ms, 1002);
    EXPECT_EQ(project("old-low").started_ms, 1004);
}

TEST_P(StoreTest, EqualPriorityAndAgeFallBackToUnitId) {
    create(make_project("b", 0, 100), make_units(1));
    create(make_project("a", 0, 100), make_units(1));
    EXPECT_EQ(lease("prov", "l1")->project_id, "b");
    EXPECT_EQ(lease("prov", "l2")->project_id, "a");
}

TEST_P(StoreTest, OnlyQueuedAndRenderingProjectsAreLeased) {
    create(make_project("composing", 9, 100), make_units(1));
    ASSERT_TRUE(*store_->set_project_state("composing", ProjectState::kComposing, "", 150));
    create(make_project("failed", 8, 100), make_units(1));
    ASSERT_TRUE(*store_->set_project_state("failed", ProjectState::kFailed, "broken", 150));
    create(make_project("open", 0, 100), make_units(1));
    EXPECT_EQ(lease("prov", "l1")->project_id, "open");
    EXPECT_FALSE(lease("prov", "l2").has_value());
    EXPECT_EQ(project("failed").finished_ms, 150);
    EXPECT_EQ(project("failed").error, "broken");
}

TEST_P(StoreTest, FailingTwiceOnOneProviderBlocklistsIt) {
    add_provider("bad");
    create(make_project("p", 0, 100), make_units(3));

    auto first = lease("bad", "l1");
    ASSERT_TRUE(first.has_value());
    EXPECT_EQ(fail(*first), FailOutcome::kRequeued);
    UnitRecord requeued = unit(first->id);
    EXPECT_EQ(requeued.state, UnitState::kQueued);
    EXPECT_TRUE(requeued.lease.empty());
    EXPECT_EQ(requeued.error, "out of memory");

    auto second = lease("bad", "l2");
    ASSERT_TRUE(second.has_value());
    EXPECT_EQ(second->id, first->id);
    EXPECT_EQ(second->attempts, 2);
    EXPECT_EQ(fail(*second), FailOutcome::kProviderBlocklisted);
    EXPECT_EQ(provider("bad").units_failed, 2);
    EXPECT_FALSE(lease("bad", "l3").has_value());
}

TEST_P(StoreTest, BlocklistedProviderIsSkipped) {
    create(make_project("urgent", 9, 100), make_units(2));
    create(make_project("other", 0, 200), make_units(1));
    for (const char* token : {"l1", "l2"}) {
        auto u = lease("bad", token);
        ASSERT_TRUE(u.has_value());
        ASSERT_EQ(u->project_id, "urgent");
        fail(*u);
    }
    auto skipped = lease("bad", "l3");
    ASSERT_TRUE(skipped.has_value());
    EXPECT_EQ(skipped->project_id, "other");
    auto good = lease("good", "l4");
    ASSERT_TRUE(good.has_value());
    EXPECT_EQ(good->project_id, "urgent");
}

// A machine caught with a wrong result leases nothing, whatever the project; an administrator's
// unblock lets it work again, untrusted (no agreeing results), its disagreement kept on record.
TEST_P(StoreTest, ABlockedMachineLeasesNothingUntilUnblocked) {
    create(make_project("p", 0, 100), make_units(2));
    ProviderRecord m;
    m.id = m.name = "m1";
    m.blocked = true;
    m.agreed = 7;
    m.disagreed = 1;
    ASSERT_TRUE(store_->create_provider(m).ok());
    EXPECT_FALSE(lease("m1", "l1").has_value());
    auto scope = store_->work_scope_of("m1");
    ASSERT_TRUE(scope.ok());
    EXPECT_FALSE(scope->allows(""));
    EXPECT_FALSE(store_->work_scope_of("nobody")->allows(""));

    EXPECT_EQ(store_->unblock_provider("m1").value(), true);
    EXPECT_EQ(store_->unblock_provider("m1").value(), false);  // not blocked any more
    EXPECT_EQ(store_->unblock_provider("nobody").value(), false);
    ProviderRecord after = provider("m1");
    EXPECT_FALSE(after.blocked);
    EXPECT_EQ(after.agreed, 0);
    EXPECT_EQ(after.disagreed, 1);
    EXPECT_TRUE(store_->work_scope_of("m1")->allows(""));
    EXPECT_FALSE(store_->work_scope_of("m1")->allows("some-group"));
    EXPECT_TRUE(lease("m1", "l2").has_value());
}

TEST_P(StoreTest, StaleFailureChangesNothing) {
    add_provider("p1");
    create(make_project("p", 0, 100), make_units(1));
    auto u = lease("p1", "right");
    ASSERT_TRUE(u.has_value());

    auto wrong_lease = store_->fail_unit(u->id, "p1", "wrong", "boom", FailurePolicy{}, 3000);
    ASSERT_TRUE(wrong_lease.ok());
    EXPECT_EQ(*wrong_lease, FailOutcome::kStale);
    auto wrong_provider = store_->fail_unit(u->id, "p2", "right", "boom", FailurePolicy{}, 3000);
    ASSERT_TRUE(wrong_provider.ok());
    EXPECT_EQ(*wrong_provider, FailOutcome::kStale);
    auto unknown = store_->fail_unit(u->id + 99, "p1", "right", "boom", FailurePolicy{}, 3000);
    ASSERT_TRUE(unknown.ok());
    EXPECT_EQ(*unknown, FailOutcome::kStale);

    EXPECT_EQ(unit(u->id).state, UnitState::kLeased);
    EXPECT_EQ(unit(u->id).lease, "right");
    EXPECT_EQ(provider("p1").units_failed, 0);
}

TEST_P(StoreTest, FailingOnThreeProvidersFailsTheProject) {
    create(make_project("p", 0, 100), make_units(3));
    auto other = lease("bystander", "lb");  // holds the first unit throughout
    ASSERT_TRUE(other.has_value());

    int64_t unlucky = 0;
    std::vector<FailOutcome> outcomes;
    for (const char* name : {"p1", "p2", "p3"}) {
        auto u = lease(name, std::string("lease-") + name);
        ASSERT_TRUE(u.has_value());
        if (unlucky == 0) unlucky = u->id;
        ASSERT_EQ(u->id, unlucky);  // the requeued unit is first again
        outcomes.push_back(fail(*u, std::string("crash on ") + name));
    }
    EXPECT_EQ(outcomes, (std::vector<FailOutcome>{FailOutcome::kRequeued, FailOutcome::kRequeued,
                                                  FailOutcome::kProjectFailed}));

    ProjectRecord p = project("p");
    EXPECT_EQ(p.state, ProjectState::kFailed);
    EXPECT_EQ(p.error,
              fmt::format("work unit {} failed on 3 providers; last error from p3: crash on p3",
                          unlucky));
    EXPECT_EQ(p.finished_ms, 3000);
    for (const UnitRecord& u : units("p")) {
        EXPECT_EQ(u.state, UnitState::kFailed) << u.id;
        EXPECT_TRUE(u.lease.empty());
    }
    EXPECT_FALSE(lease("p4", "l").has_value());
    auto renewed = store_->renew_lease(other->id, "lb", 99'000);
    ASSERT_TRUE(renewed.ok());
    EXPECT_FALSE(*renewed);
}

TEST_P(StoreTest, ExpiredLeaseIsRequeuedAndLeasedAgain) {
    create(make_project("p", 0, 100), make_units(1));
    auto first = lease("slow", "l1", 1000, 500);
    ASSERT_TRUE(first.has_value());
    EXPECT_EQ(first->deadline_ms, 1500);

    EXPECT_EQ(*store_->expire_leases(1500), 0);  // the deadline itself is still in time
    ASSERT_TRUE(*store_->renew_lease(first->id, "l1", 2500));
    EXPECT_EQ(*store_->expire_leases(2000), 0);
    EXPECT_EQ(*store_->expire_leases(2501), 1);

    UnitRecord expired = unit(first->id);
    EXPECT_EQ(expired.state, UnitState::kQueued);
    EXPECT_TRUE(expired.lease.empty());
    EXPECT_EQ(expired.attempts, 1);
    EXPECT_FALSE(*store_->renew_lease(first->id, "l1", 5000));

    auto second = lease("fast", "l2", 3000, 500);
    ASSERT_TRUE(second.has_value());
    EXPECT_EQ(second->id, first->id);
    EXPECT_EQ(second->attempts, 2);
    EXPECT_EQ(second->provider_id, "fast");
}

TEST_P(StoreTest, LateResultFromExpiredLeaseIsAcceptedAndSecondIsDuplicate) {
    add_provider("slow");
    add_provider("fast");
    create(make_project("p", 0, 100), make_units(1));
    auto first = lease("slow", "l1", 1000, 500);
    ASSERT_TRUE(first.has_value());
    ASSERT_EQ(*store_->expire_leases(2000), 1);
    auto second = lease("fast", "l2", 2000, 500);
    ASSERT_TRUE(second.has_value());

    CompleteResult late = complete(first->id, "slow", 2100);
    EXPECT_EQ(late.outcome, CompleteOutcome::kAccepted);
    EXPECT_TRUE(late.project_ready);
    UnitRecord done = unit(first->id);
    EXPECT_EQ(done.state, UnitState::kDone);
    EXPECT_EQ(done.provider_id, "slow");
    EXPECT_TRUE(done.lease.empty());
    EXPECT_EQ(done.result_hash, std::string(64, 'c'));
    EXPECT_DOUBLE_EQ(done.render_seconds, 1.25);
    EXPECT_DOUBLE_EQ(done.cpu_seconds, 9.5);
    ASSERT_TRUE(done.used.has_value());
    EXPECT_EQ(done.used->spp, 16);
    EXPECT_EQ(done.used->light_samples, 2);
    EXPECT_EQ(done.used->max_depth, 5);
    EXPECT_EQ(done.used->threads, 4);
    EXPECT_EQ(done.finished_ms, 2100);

    // The current holder's renewal fails (so it stops), and its result is a duplicate.
    EXPECT_FALSE(*store_->renew_lease(second->id, "l2", 9000));
    CompleteResult again = complete(second->id, "fast", 2200);
    EXPECT_EQ(again.outcome, CompleteOutcome::kDuplicate);
    EXPECT_FALSE(again.project_ready);
    EXPECT_EQ(unit(first->id).provider_id, "slow");
    EXPECT_EQ(unit(first->id).finished_ms, 2100);
    EXPECT_EQ(provider("slow").units_done, 1);
    EXPECT_DOUBLE_EQ(provider("slow").cpu_seconds, 9.5);
    EXPECT_EQ(provider("fast").units_done, 0);
    EXPECT_EQ(*store_->fail_unit(second->id, "fast", "l2", "late", FailurePolicy{}, 2300),
              FailOutcome::kStale);

    CompleteResult unknown = complete(first->id + 1000, "fast");
    EXPECT_EQ(unknown.outcome, CompleteOutcome::kUnknownUnit);
}

TEST_P(StoreTest, ConcurrentLeasesNeverShareAUnit) {
    constexpr int kThreads = 4, kLeasesEach = 50;
    create(make_project("big", 0, 100), make_units(kThreads * kLeasesEach));

    std::vector<std::vector<int64_t>> leased(kThreads);
    std::atomic<int> errors{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
        threads.emplace_back([&, t] {
            std::string provider = fmt::format("prov-{}", t);
            for (int i = 0; i < kLeasesEach; ++i) {
                auto u = store_->lease_next_unit(provider, fmt::format("{}-{}", provider, i), 1000,
                                                 kLeaseMs);
                if (!u.ok() || !u->has_value()) {
                    ++errors;
                    continue;
                }
                leased[t].push_back((*u)->id);
            }
        });
    }
    for (std::thread& t : threads) t.join();

    EXPECT_EQ(errors.load(), 0);
    std::set<int64_t> distinct;
    for (const auto& ids : leased) distinct.insert(ids.begin(), ids.end());
    EXPECT_EQ(distinct.size(), size_t(kThreads * kLeasesEach));
    EXPECT_FALSE(lease("late", "l").has_value());
    for (const UnitRecord& u : units("big")) EXPECT_EQ(u.attempts, 1);
}

TEST_P(StoreTest, ProjectReadyIsTrueExactlyOnce) {
    add_provider("prov");
    create(make_project("p", 0, 100), make_units(3));
    std::vector<UnitRecord> leased;
    for (int i = 0; i < 3; ++i) leased.push_back(*lease("prov", fmt::format("l{}", i)));

    EXPECT_FALSE(complete(leased[0].id, "prov").project_ready);
    EXPECT_FALSE(complete(leased[2].id, "prov").project_ready);
    EXPECT_EQ(project("p").state, ProjectState::kRendering);
    CompleteResult last = complete(leased[1].id, "prov");
    EXPECT_EQ(last.outcome, CompleteOutcome::kAccepted);
    EXPECT_TRUE(last.project_ready);
    EXPECT_EQ(project("p").state, ProjectState::kComposing);
    EXPECT_EQ(*store_->projects_to_compose(), std::vector<std::string>{"p"});

    CompleteResult dup = complete(leased[1].id, "prov");
    EXPECT_EQ(dup.outcome, CompleteOutcome::kDuplicate);
    EXPECT_FALSE(dup.project_ready);
    EXPECT_EQ(provider("prov").units_done, 3);
}

// A project's figures are one aggregate: counts by state, the done units' CPU and span.
TEST_P(StoreTest, TheUnitSummaryCountsWhatTheUnitsSay) {
    add_provider("prov");
    create(make_project("p", 0, 100), make_units(4));
    auto a = *lease("prov", "l0", 1000);
    auto b = *lease("prov", "l1", 1500);
    lease("prov", "l2", 1700);
    complete(a.id, "prov", 2000);
    complete(b.id, "prov", 2600);
    auto s = store_->unit_summary("p");
    ASSERT_TRUE(s.ok()) << s.error().message;
    EXPECT_EQ(s->total, 4);
    EXPECT_EQ(s->done, 2);
    EXPECT_EQ(s->leased, 1);
    EXPECT_EQ(s->queued, 1);
    EXPECT_EQ(s->failed, 0);
    EXPECT_EQ(s->pending, 0);
    double cpu = 0;
    for (const UnitRecord& u : units("p"))
        if (u.state == UnitState::kDone) cpu += u.cpu_seconds;
    EXPECT_DOUBLE_EQ(s->cpu_seconds, cpu);
    EXPECT_GT(s->cpu_seconds, 0);
    EXPECT_EQ(s->render_first_ms, 1000);
    EXPECT_EQ(s->render_last_ms, 2600);
    EXPECT_TRUE(s->has_render);
    EXPECT_FALSE(s->has_analysis);
    auto none = store_->unit_summary("p-nothing");
    ASSERT_TRUE(none.ok());
    EXPECT_EQ(none->total, 0);
}

// The figures are kept by triggers on every change of a unit: after leases, results, failures,
// expiries, releases, a re-queue, a cancel and a deletion they equal what the units say.
TEST_P(StoreTest, TheUnitFiguresFollowEveryChangeOfAUnit) {
    add_provider("a");
    add_provider("b");
    create(make_project("p", 0, 100), make_units(8));
    auto expect_matches = [&](const std::string& id, const char* when) {
        auto s = store_->unit_summary(id);
        ASSERT_TRUE(s.ok()) << s.error().message;
        int64_t queued = 0, leased = 0, done = 0, failed = 0;
        double cpu = 0;
        std::vector<UnitRecord> all = units(id);
        for (const UnitRecord& u : all) {
            queued += u.state == UnitState::kQueued;
            leased += u.state == UnitState::kLeased;
            done += u.state == UnitState::kDone;
            failed += u.state == UnitState::kFailed;
            if (u.state == UnitState::kDone) cpu += u.cpu_seconds;
        }
        EXPECT_EQ(s->total, int64_t(all.size())) << when;
        EXPECT_EQ(s->queued, queued) << when;
        EXPECT_EQ(s->leased, leased) << when;
        EXPECT_EQ(s->done, done) << when;
        EXPECT_EQ(s->failed, failed) << when;
        EXPECT_NEAR(s->cpu_seconds, cpu, 1e-9) << when;
    };
    std::vector<UnitRecord> held;
    for (int i = 0; i < 6; ++i) held.push_back(*lease(i % 2 ? "b" : "a", fmt::format("l{}", i)));
    expect_matches("p", "after 6 leases");
    complete(held[0].id, "a");
    complete(held[1].id, "b");
    expect_matches("p", "after 2 results");
    fail(held[2]);
    expect_matches("p", "after a failure");
    ASSERT_TRUE(*store_->release_lease(held[3].id, held[3].lease));
    expect_matches("p", "after a release");
    EXPECT_GE(*store_->expire_leases(int64_t(1) << 40), 1);
    expect_matches("p", "after the expiries");
    ASSERT_TRUE(store_->requeue_units("p", {held[0].id}, 5000).ok());
    expect_matches("p", "after a re-queue");
    ASSERT_TRUE(*store_->cancel_project("p", 6000));
    expect_matches("p", "after the cancel");
    ASSERT_TRUE(*store_->delete_project("p"));
    create(make_project("q", 0, 200), make_units(2));
    expect_matches("q", "a new project after a deletion");
}

// A huge project's units come in batches: while some are pending the project is not finished
// however many stored units are done, each batch is added once (a second server's try with the
// same count is refused), and none is added to a cancelled project.
TEST_P(StoreTest, PendingUnitsAreAddedInBatchesOnceAndHoldTheProjectOpen) {
    add_provider("prov");
    ProjectRecord p = make_project("p", 0, 100);
    p.units_pending = 4;
    create(p, make_units(2));
    EXPECT_EQ(*store_->projects_with_pending_units(), std::vector<std::string>{"p"});
    EXPECT_EQ(store_->unit_summary("p")->total, 6);
    for (int i = 0; i < 2; ++i) complete(lease("prov", fmt::format("l{}", i))->id, "prov");
    EXPECT_EQ(project("p").state, ProjectState::kRendering);  // 4 to come
    auto added = store_->add_pending_units("p", 4, make_units(3), 3000);
    ASSERT_TRUE(added.ok()) << added.error().message;
    EXPECT_EQ(*added, 1);
    auto again = store_->add_pending_units("p", 4, make_units(3), 3000);
    ASSERT_FALSE(again.ok());
    EXPECT_EQ(again.error().code, ErrorCode::kConflict) << again.error().message;
    EXPECT_EQ(units("p").size(), 5u);
    EXPECT_FALSE(store_->add_pending_units("p", 1, make_units(2), 3000).ok());  // more than pending
    for (int i = 0; i < 3; ++i) complete(lease("prov", fmt::format("m{}", i))->id, "prov");
    EXPECT_EQ(project("p").state, ProjectState::kRendering);  // 1 to come
    ASSERT_EQ(*store_->add_pending_units("p", 1, make_units(1), 3000), 0);
    EXPECT_TRUE(store_->projects_with_pending_units()->empty());
    EXPECT_TRUE(complete(lease("prov", "last")->id, "prov").project_ready);
    EXPECT_EQ(project("p").state, ProjectState::kComposing);

    ProjectRecord q = make_project("q", 0, 200);
    q.units_pending = 10;
    create(q, make_units(1));
    ASSERT_TRUE(*store_->cancel_project("q", 4000));
    auto late = store_->add_pending_units("q", 10, make_units(5), 4000);
    ASSERT_FALSE(late.ok());
    EXPECT_EQ(late.error().code, ErrorCode::kNotFound) << late.error().message;
    EXPECT_EQ(units("q").size(), 1u);
    EXPECT_EQ(project("q").units_pending, 0);
}

TEST_P(StoreTest, ConcurrentCompletionsTriggerOneComposition) {
    constexpr int kUnits = 120, kThreads = 4;
    create(make_project("p", 0, 100), make_units(kUnits));
    std::vector<int64_t> ids;
    for (int i = 0; i < kUnits; ++i) ids.push_back(lease("prov", fmt::format("l{}", i))->id);

    // Every unit is completed twice, by two threads each, in opposite orders.
    std::atomic<int> ready{0}, accepted{0}, duplicates{0}, errors{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
        threads.emplace_back([&, t] {
            for (int i = 0; i < kUnits; ++i) {
                int64_t id = (t % 2 == 0) ? ids[i] : ids[kUnits - 1 - i];
                auto r =
                    store_->complete_unit(id, "prov", "hash", RenderReport{1, 1, {}, ""}, 5000);
                if (!r.ok()) {
                    ++errors;
                    continue;
                }
                if (r->project_ready) ++ready;
                if (r->outcome == CompleteOutcome::kAccepted) ++accepted;
                if (r->outcome == CompleteOutcome::kDuplicate) ++duplicates;
            }
        });
    }
    for (std::thread& t : threads) t.join();
    EXPECT_EQ(errors.load(), 0);
    EXPECT_EQ(ready.load(), 1);
    EXPECT_EQ(accepted.load(), kUnits);
    EXPECT_EQ(duplicates.load(), kUnits * (kThreads - 1));
}

TEST_P(StoreTest, ResultsAfterCancelDoNotReviveTheProject) {
    create(make_project("p", 0, 100), make_units(2));
    auto a = lease("prov", "l1");
    auto b = lease("prov", "l2");
    ASSERT_TRUE(*store_->cancel_project("p", 4000));
    // Late tiles are kept (they are valid), but the project stays cancelled and is not composed.
    EXPECT_EQ(complete(a->id, "prov").outcome, CompleteOutcome::kAccepted);
    CompleteResult last = complete(b->id, "prov");
    EXPECT_EQ(last.outcome, CompleteOutcome::kAccepted);
    EXPECT_FALSE(last.project_ready);
    EXPECT_EQ(project("p").state, ProjectState::kCancelled);
    EXPECT_TRUE(store_->projects_to_compose()->empty());
}

TEST_P(StoreTest, CancelMarksUnitsFailedAndNothingIsLeased) {
    create(make_project("p", 0, 100), make_units(3));
    auto held = lease("prov", "l1");
    ASSERT_TRUE(held.has_value());

    ASSERT_TRUE(*store_->cancel_project("p", 4000));
    ProjectRecord p = project("p");
    EXPECT_EQ(p.state, ProjectState::kCancelled);
    EXPECT_EQ(p.finished_ms, 4000);
    for (const UnitRecord& u : units("p")) {
        EXPECT_EQ(u.state, UnitState::kFailed);
        EXPECT_TRUE(u.lease.empty());
    }
    EXPECT_FALSE(lease("prov", "l2").has_value());
    auto leased = store_->leased_unit_of("prov");
    ASSERT_TRUE(leased.ok());
    EXPECT_FALSE(leased->has_value());
    EXPECT_FALSE(*store_->cancel_project("p", 5000));  // already final
    EXPECT_FALSE(*store_->cancel_project("unknown", 5000));
}

TEST_P(StoreTest, ReleasedUnitsGoBackToTheQueue) {
    create(make_project("p", 0, 100), make_units(3));
    auto a = lease("leaving", "l1");
    auto b = lease("leaving", "l2");
    auto c = lease("staying", "l3");
    ASSERT_TRUE(a && b && c);
    EXPECT_EQ(**store_->leased_unit_of("staying"), c->id);
    EXPECT_EQ(*store_->release_provider_units("leaving"), 2);
    EXPECT_FALSE(store_->leased_unit_of("leaving")->has_value());
    EXPECT_EQ(unit(a->id).state, UnitState::kQueued);
    EXPECT_EQ(unit(c->id).state, UnitState::kLeased);
    EXPECT_EQ(lease("other", "l4")->id, a->id);
}

TEST_P(StoreTest, DeleteProjectRemovesEverythingAndIdsAreNotReused) {
    create(make_project("p", 0, 100), make_units(2));
    std::vector<UnitRecord> before = units("p");
    auto u = lease("prov", "l1");
    fail(*u);
    ASSERT_TRUE(store_->set_frame_result("p", FrameResult{0, "exr", "png"}).ok());

    ASSERT_TRUE(*store_->delete_project("p"));
    EXPECT_FALSE(*store_->delete_project("p"));
    EXPECT_FALSE(store_->get_project("p")->has_value());
    EXPECT_FALSE(store_->get_unit(before[0].id)->has_value());
    EXPECT_TRUE(store_->frame_results("p")->empty());
    EXPECT_TRUE(store_->list_projects()->empty());

    // A late result for a deleted unit must not land on a newer project's unit.
    create(make_project("q", 0, 200), make_units(2));
    for (const UnitRecord& nu : units("q")) EXPECT_GT(nu.id, before.back().id);
    EXPECT_EQ(complete(before[1].id, "prov").outcome, CompleteOutcome::kUnknownUnit);
}

// A project of more units than one batch (5,000) is cancelled and deleted a batch per
// transaction: every unit is failed, then gone, and another project's are untouched.
TEST_P(StoreTest, AHugeProjectIsCancelledAndDeletedInBatches) {
    constexpr int kUnits = 12'345;
    create(make_project("huge", 0, 100), make_units(kUnits));
    create(make_project("other", 0, 200), make_units(3));
    auto held = lease("prov", "l1");  // the first unit of the older project: leased
    ASSERT_TRUE(held.has_value());
    ASSERT_TRUE(*store_->cancel_project("huge", 4000));
    const std::vector<UnitRecord> failed = units("huge");
    ASSERT_EQ(failed.size(), size_t(kUnits));
    EXPECT_EQ(std::count_if(failed.begin(), failed.end(),
                            [](const UnitRecord& u) { return u.state == UnitState::kFailed; }),
              kUnits);
    EXPECT_EQ(project("huge").units_pending, 0);
    EXPECT_EQ(lease("prov2", "l2")->project_id, "other");
    ASSERT_TRUE(*store_->delete_project("huge"));
    EXPECT_FALSE(store_->get_project("huge")->has_value());
    EXPECT_TRUE(units("huge").empty());
    EXPECT_FALSE(store_->get_unit(failed.back().id)->has_value());
    EXPECT_EQ(units("other").size(), 3u);
}

TEST_P(StoreTest, FrameResultsAreUpserted) {
    create(make_project("p", 0, 100), make_units(1));
    ASSERT_TRUE(store_->set_frame_result("p", FrameResult{2, "exr2", "png2"}).ok());
    ASSERT_TRUE(store_->set_frame_result("p", FrameResult{1, "exr1", "png1"}).ok());
    ASSERT_TRUE(store_->set_frame_result("p", FrameResult{2, "exr2b", "png2b"}).ok());
    auto results = store_->frame_results("p");
    ASSERT_TRUE(results.ok());
    ASSERT_EQ(results->size(), 2u);
    EXPECT_EQ((*results)[0].frame, 1);
    EXPECT_EQ((*results)[1].frame, 2);
    EXPECT_EQ((*results)[1].exr_hash, "exr2b");
    EXPECT_EQ((*results)[1].png_hash, "png2b");

    Status orphan = store_->set_frame_result("nope", FrameResult{0, "e", "p"});
    ASSERT_FALSE(orphan.ok());
    EXPECT_NE(orphan.error().message.find("store: set_frame_result: "), std::string::npos);
}

TEST_P(StoreTest, ProvidersAreKeptAndTouched) {
    add_provider("a", 100);
    add_provider("b", 200);
    EXPECT_FALSE(store_->create_provider(make_provider("a", 300)).ok());

    ASSERT_TRUE(*store_->set_provider_left("a", true));
    EXPECT_TRUE(provider("a").left);
    ASSERT_TRUE(*store_->touch_provider("a", 500, 0));  // speed 0 keeps the benchmark
    ProviderRecord a = provider("a");
    EXPECT_FALSE(a.left);
    EXPECT_EQ(a.last_seen_ms, 500);
    EXPECT_DOUBLE_EQ(a.speed, 1.5);
    ASSERT_TRUE(*store_->touch_provider("a", 600, 4.0));
    EXPECT_DOUBLE_EQ(provider("a").speed, 4.0);
    EXPECT_FALSE(*store_->touch_provider("ghost", 600, 1));
    EXPECT_FALSE(*store_->set_provider_left("ghost", true));

    auto all = store_->list_providers();
    ASSERT_TRUE(all.ok());
    ASSERT_EQ(all->size(), 2u);
    EXPECT_EQ((*all)[0].id, "a");
    EXPECT_EQ((*all)[1].id, "b");
    EXPECT_EQ((*all)[1].threads, 8);
    EXPECT_EQ((*all)[1].token_hash, std::string(64, 'b'));
}

TEST_P(StoreTest, StoreReopensWithEverythingKept) {
    add_provider("prov", 50);
    add_provider("bad", 50);
    create(make_project("p", 2, 100), make_units(4));
    create(make_project("other", 0, 200), make_units(1));
    auto bad1 = lease("bad", "b1");
    fail(*bad1);
    auto bad2 = lease("bad", "b2");
    ASSERT_EQ(fail(*bad2), FailOutcome::kProviderBlocklisted);
    auto done = lease("prov", "l1", 1000);
    complete(done->id, "prov");
    auto held = lease("prov", "l2", 1000);
    ASSERT_TRUE(held.has_value());
    ASSERT_TRUE(store_->set_frame_result("p", FrameResult{0, "exr", "png"}).ok());

    store_.reset();  // the server stops
    store_ = open();
    ASSERT_NE(store_, nullptr);

    ProjectRecord p = project("p");
    EXPECT_EQ(p.state, ProjectState::kRendering);
    EXPECT_EQ(p.priority, 2);
    EXPECT_EQ(p.started_ms, 1000);
    UnitRecord still_held = unit(held->id);
    EXPECT_EQ(still_held.state, UnitState::kLeased);
    EXPECT_EQ(still_held.lease, "l2");
    EXPECT_EQ(still_held.provider_id, "prov");
    EXPECT_EQ(still_held.deadline_ms, 1000 + kLeaseMs);
    EXPECT_EQ(**store_->leased_unit_of("prov"), held->id);
    EXPECT_TRUE(*store_->renew_lease(held->id, "l2", 99'000));
    EXPECT_EQ(unit(done->id).state, UnitState::kDone);
    EXPECT_EQ(provider("prov").units_done, 1);
    EXPECT_EQ(provider("bad").units_failed, 2);
    EXPECT_EQ(store_->frame_results("p")->size(), 1u);
    EXPECT_EQ(store_->list_projects()->size(), 2u);
    // The blocklist survived: "bad" is still kept away from p.
    EXPECT_EQ(lease("bad", "b3")->project_id, "other");
    EXPECT_EQ(complete(held->id, "prov").outcome, CompleteOutcome::kAccepted);
}

// What only PostgreSQL does: a failed statement ends the transaction it is in.
class PostgresStoreTest : public StoreTest {};

// PostgreSQL answers COMMIT of a transaction that a failed statement ended as if it committed
// (it rolls it back): the engine says so as an error, so what was written is not lost unsaid.
TEST_P(PostgresStoreTest, ACommitAfterAFailedStatementIsAnErrorAndWritesNothing) {
    auto opened = open_postgres_db(uri_);
    ASSERT_TRUE(opened.ok()) << opened.error().message;
    SqlDb& db = **opened;
    ASSERT_TRUE(db.exec_script("test", "CREATE TABLE notes (n BIGINT)").ok());
    const std::array<SqlValue, 1> one{int64_t(1)};
    ASSERT_TRUE(db.begin("test").ok());
    ASSERT_TRUE(db.run("test", "INSERT INTO notes (n) VALUES (?)", one, {}).ok());
    EXPECT_FALSE(db.run("test", "SELECT 1 / 0", {}, {}).ok());
    Status committed = db.commit("test");
    ASSERT_FALSE(committed.ok());
    EXPECT_EQ(committed.error().code, ErrorCode::kIo);
    EXPECT_NE(committed.error().message.find("rolled back"), std::string::npos)
        << committed.error().message;
    int64_t rows = -1;
    auto count = [&] {
        return db.run("test", "SELECT COUNT(*) FROM notes", {}, [&](const SqlRow& r) {
            rows = r.int64(0);
            return Status();
        });
    };
    ASSERT_TRUE(count().ok());
    EXPECT_EQ(rows, 0);
    // The connection goes on: the next transaction commits.
    ASSERT_TRUE(db.begin("test").ok());
    ASSERT_TRUE(db.run("test", "INSERT INTO notes (n) VALUES (?)", one, {}).ok());
    ASSERT_TRUE(db.commit("test").ok());
    ASSERT_TRUE(count().ok());
    EXPECT_EQ(rows, 1);
}

TEST_P(SqliteStoreTest, NewerSchemaIsRefused) {
    store_.reset();
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(db_path().c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "INSERT INTO schema_migrations (version) VALUES (999)", nullptr,
                           nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);

    auto refused = open_sqlite_store(db_path());
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().code, ErrorCode::kUnsupported);
    const std::string& message = refused.error().message;
    EXPECT_NE(message.find("schema version 999"), std::string::npos) << message;
    EXPECT_NE(message.find("newer yafrid"), std::string::npos) << message;
    EXPECT_NE(message.find(db_path().string()), std::string::npos) << message;
}

TEST_P(SqliteStoreTest, NotADatabaseIsAClearError) {
    fs::path junk = dir_ / "junk.db";
    {
        std::FILE* f = std::fopen(junk.c_str(), "wb");
        ASSERT_NE(f, nullptr);
        std::string text(4096, 'x');
        std::fwrite(text.data(), 1, text.size(), f);
        std::fclose(f);
    }
    auto refused = open_sqlite_store(junk);
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().code, ErrorCode::kIo);
    EXPECT_NE(refused.error().message.find("file is not a database"), std::string::npos)
        << refused.error().message;
}

TEST_P(SqliteStoreTest, OpenCreatesTheFolder) {
    auto store = open_sqlite_store(dir_ / "nested" / "deeper" / "y.db");
    ASSERT_TRUE(store.ok()) << store.error().message;
    EXPECT_TRUE(fs::exists(dir_ / "nested" / "deeper" / "y.db"));
}

TEST_P(StoreTest, SystemStatsCounts) {
    const int64_t now = 100'000, window = 30'000;
    add_provider("busy", 0);
    add_provider("idle", 0);
    add_provider("stale", 0);
    add_provider("gone", 0);
    ASSERT_TRUE(*store_->touch_provider("busy", now - 1000, 0));
    ASSERT_TRUE(*store_->touch_provider("idle", now - window, 0));  // just within the window
    ASSERT_TRUE(*store_->touch_provider("stale", now - window - 1, 0));
    ASSERT_TRUE(*store_->touch_provider("gone", now, 0));
    ASSERT_TRUE(*store_->set_provider_left("gone", true));

    create(make_project("rendering", 0, 100), make_units(3));
    create(make_project("queued", 0, 200), make_units(2));
    create(make_project("done", 0, 300), make_units(1));
    create(make_project("failed", 0, 400), make_units(1));
    ASSERT_TRUE(*store_->set_project_state("queued", ProjectState::kQueued, "", now));
    ASSERT_TRUE(*store_->set_project_state("done", ProjectState::kDone, "", now));
    ASSERT_TRUE(*store_->set_project_state("failed", ProjectState::kFailed, "x", now));
    ASSERT_TRUE(lease("busy", "l1", now).has_value());
    ASSERT_TRUE(lease("stale", "l2", now).has_value());  // leased but not online: not busy

    auto stats = store_->system_stats(now, window);
    ASSERT_TRUE(stats.ok()) << stats.error().message;
    EXPECT_EQ(stats->providers_total, 4);
    EXPECT_EQ(stats->providers_online, 2);
    EXPECT_EQ(stats->providers_busy, 1);
    EXPECT_EQ(stats->projects_queued, 1);
    EXPECT_EQ(stats->projects_rendering, 1);
    EXPECT_EQ(stats->projects_done, 1);
    EXPECT_EQ(stats->projects_failed, 1);
    EXPECT_EQ(stats->units_queued, 1 + 2 + 1 + 1);  // done/failed projects keep their units
    EXPECT_EQ(stats->units_leased, 2);
}

TEST_P(StoreTest, LeaseNeedsProviderAndToken) {
    create(make_project("p", 0, 100), make_units(1));
    auto no_token = store_->lease_next_unit("prov", "", 1000, kLeaseMs);
    ASSERT_FALSE(no_token.ok());
    EXPECT_EQ(no_token.error().code, ErrorCode::kInvalidArgument);
    EXPECT_EQ(no_token.error().message.rfind("store: lease_next_unit: ", 0), 0u);
}

TEST(StoreStateNamesTest, RoundTrip) {
    for (ProjectState s :
         {ProjectState::kQueued, ProjectState::kRendering, ProjectState::kComposing,
          ProjectState::kDone, ProjectState::kFailed, ProjectState::kCancelled}) {
        EXPECT_EQ(parse_project_state(project_state_name(s)), s);
    }
    for (UnitState s :
         {UnitState::kQueued, UnitState::kLeased, UnitState::kDone, UnitState::kFailed}) {
        EXPECT_EQ(parse_unit_state(unit_state_name(s)), s);
    }
    EXPECT_FALSE(parse_project_state("bogus").has_value());
    EXPECT_FALSE(parse_unit_state("").has_value());
}

// MAgArRO: units scheduled by auction, leased one by one; analysis units; the Analyst's units.
class AuctionStoreTest : public StoreTest {
  protected:
    std::vector<UnitRecord> auction_units(int count) {
        std::vector<UnitRecord> units = make_units(count);
        for (size_t i = 0; i < units.size(); ++i) {
            units[i].scheduling = Scheduling::kAuction;
            units[i].work = double(i + 1);
        }
        return units;
    }
};

class SqliteAuctionStoreTest : public AuctionStoreTest {};

TEST_P(AuctionStoreTest, AuctionUnitsAreNotInTheQueueButCanBeLeasedOneByOne) {
    create(make_project("p", 0, 10), auction_units(3));
    add_provider("a");
    EXPECT_FALSE(lease("a", "t1").has_value());  // only an award leases them
    auto queued = store_->queued_auction_units();
    ASSERT_TRUE(queued.ok()) << queued.error().message;
    ASSERT_EQ(queued->size(), 3u);
    EXPECT_EQ((*queued)[2].work, 3.0);
    EXPECT_EQ((*queued)[0].scheduling, Scheduling::kAuction);
    int64_t id = (*queued)[1].id;
    auto leased = store_->lease_unit(id, "a", "t1", 1000, kLeaseMs);
    ASSERT_TRUE(leased.ok() && leased->has_value());
    EXPECT_EQ((*leased)->state, UnitState::kLeased);
    EXPECT_EQ(project("p").state, ProjectState::kRendering);
    // A unit that is no longer queued is not leased again.
    auto again = store_->lease_unit(id, "b", "t2", 1000, kLeaseMs);
    ASSERT_TRUE(again.ok());
    EXPECT_FALSE(again->has_value());
    EXPECT_EQ(store_->queued_auction_units()->size(), 2u);
}

TEST_P(AuctionStoreTest, BlocklistedProviderCannotLeaseAnAward) {
    create(make_project("p", 0, 10), auction_units(2));
    add_provider("a");
    int64_t first = (*store_->queued_auction_units())[0].id;
    for (int i = 0; i < 2; ++i) {
        auto u = store_->lease_unit(first, "a", "t" + std::to_string(i), 1000, kLeaseMs);
        ASSERT_TRUE(u.ok() && u->has_value());
        fail(**u);
    }
    EXPECT_TRUE(*store_->is_blocklisted("p", "a"));
    EXPECT_FALSE(*store_->is_blocklisted("p", "b"));
    auto refused = store_->lease_unit(first, "a", "t9", 1000, kLeaseMs);
    ASSERT_TRUE(refused.ok());
    EXPECT_FALSE(refused->has_value());
}

TEST_P(AuctionStoreTest, AnalysisResultAsksForAPlanNotAComposition) {
    UnitRecord analysis;
    analysis.core = analysis.region = Region{0, 0, 16, 16};
    analysis.kind = UnitKind::kAnalysis;
    create(make_project("p", 0, 10), {analysis});
    add_provider("a");
    auto u = lease("a", "t1");
    ASSERT_TRUE(u.has_value());
    EXPECT_EQ(u->kind, UnitKind::kAnalysis);
    CompleteResult r = complete(u->id, "a");
    EXPECT_TRUE(r.analysis_ready);
    EXPECT_FALSE(r.project_ready);
    EXPECT_EQ(project("p").state, ProjectState::kRendering);
    EXPECT_EQ(*store_->unplanned_analyses(), std::vector<int64_t>{u->id});

    Status st = store_->add_units("p", auction_units(2), R"({"width":32})", 3000);
    ASSERT_TRUE(st.ok()) << st.error().message;
    EXPECT_TRUE(store_->unplanned_analyses()->empty());
    EXPECT_EQ(project("p").settings_json, R"({"width":32})");
    std::vector<UnitRecord> all = units("p");
    ASSERT_EQ(all.size(), 3u);
    EXPECT_EQ(all[1].scheduling, Scheduling::kAuction);
    EXPECT_EQ(all[1].project_id, "p");
    // The project is ready once its render units are done, not before.
    EXPECT_FALSE(complete(all[1].id, "a").project_ready);
    EXPECT_TRUE(complete(all[2].id, "a").project_ready);
}

TEST_P(AuctionStoreTest, UnitsAreNotAddedToAFinishedProject) {
    create(make_project("p", 0, 10), make_units(1));
    ASSERT_TRUE(*store_->cancel_project("p", 2000));
    Status st = store_->add_units("p", auction_units(1), "{}", 3000);
    ASSERT_FALSE(st.ok());
    EXPECT_NE(st.error().message.find("no longer rendering"), std::string::npos)
        << st.error().message;
    EXPECT_EQ(units("p").size(), 1u);
}

TEST_P(SqliteAuctionStoreTest, VersionOneDatabaseIsMigratedWithDefaults) {
    store_.reset();
    fs::remove(db_path());
    // A database as version 1 wrote it: no kind, scheduling or work columns.
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(db_path().c_str(), &db), SQLITE_OK);
    const char* v1 = R"sql(
CREATE TABLE schema_migrations (version INTEGER PRIMARY KEY);
INSERT INTO schema_migrations VALUES (1);
CREATE TABLE projects (id TEXT PRIMARY KEY, name TEXT NOT NULL, manifest_hash TEXT NOT NULL,
    settings_json TEXT NOT NULL, state TEXT NOT NULL, priority INTEGER NOT NULL DEFAULT 0,
    created_ms BIGINT NOT NULL, updated_ms BIGINT NOT NULL, started_ms BIGINT NOT NULL DEFAULT 0,
    finished_ms BIGINT NOT NULL DEFAULT 0, error TEXT NOT NULL DEFAULT '');
CREATE TABLE work_units (id INTEGER PRIMARY KEY AUTOINCREMENT, project_id TEXT NOT NULL,
    frame INTEGER NOT NULL, region_x0 INTEGER NOT NULL, region_y0 INTEGER NOT NULL,
    region_x1 INTEGER NOT NULL, region_y1 INTEGER NOT NULL, core_x0 INTEGER NOT NULL,
    core_y0 INTEGER NOT NULL, core_x1 INTEGER NOT NULL, core_y1 INTEGER NOT NULL,
    state TEXT NOT NULL, attempts INTEGER NOT NULL DEFAULT 0, provider_id TEXT NOT NULL DEFAULT '',
    lease TEXT NOT NULL DEFAULT '', deadline_ms BIGINT NOT NULL DEFAULT 0,
    result_hash TEXT NOT NULL DEFAULT '', render_seconds DOUBLE PRECISION NOT NULL DEFAULT 0,
    cpu_seconds DOUBLE PRECISION NOT NULL DEFAULT 0, params_json TEXT NOT NULL DEFAULT '',
    leased_ms BIGINT NOT NULL DEFAULT 0, finished_ms BIGINT NOT NULL DEFAULT 0,
    error TEXT NOT NULL DEFAULT '');
CREATE TABLE providers (id TEXT PRIMARY KEY, name TEXT NOT NULL, token_hash TEXT NOT NULL,
    threads INTEGER NOT NULL DEFAULT 0, speed DOUBLE PRECISION NOT NULL DEFAULT 0,
    created_ms BIGINT NOT NULL, last_seen_ms BIGINT NOT NULL DEFAULT 0,
    has_left INTEGER NOT NULL DEFAULT 0, units_done BIGINT NOT NULL DEFAULT 0,
    units_failed BIGINT NOT NULL DEFAULT 0, cpu_seconds DOUBLE PRECISION NOT NULL DEFAULT 0);
CREATE TABLE unit_failures (unit_id BIGINT NOT NULL, provider_id TEXT NOT NULL,
    error TEXT NOT NULL, at_ms BIGINT NOT NULL);
CREATE TABLE blocklist (project_id TEXT NOT NULL, provider_id TEXT NOT NULL,
    PRIMARY KEY (project_id, provider_id));
CREATE TABLE frame_results (project_id TEXT NOT NULL, frame INTEGER NOT NULL,
    exr_hash TEXT NOT NULL, png_hash TEXT NOT NULL, PRIMARY KEY (project_id, frame));
INSERT INTO projects (id, name, manifest_hash, settings_json, state, created_ms, updated_ms)
    VALUES ('old', 'old', 'aa', '{}', 'queued', 1, 1);
INSERT INTO work_units (project_id, frame, region_x0, region_y0, region_x1, region_y1, core_x0,
    core_y0, core_x1, core_y1, state) VALUES ('old', 0, 0, 0, 8, 8, 0, 0, 8, 8, 'queued');
)sql";
    ASSERT_EQ(sqlite3_exec(db, v1, nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
    sqlite3_close(db);
    store_ = open();
    ASSERT_NE(store_, nullptr);
    std::vector<UnitRecord> old = units("old");
    ASSERT_EQ(old.size(), 1u);
    EXPECT_EQ(old[0].kind, UnitKind::kRender);
    EXPECT_EQ(old[0].scheduling, Scheduling::kQueue);
    EXPECT_EQ(old[0].work, 0.0);
    auto project = store_->get_project("old");
    ASSERT_TRUE(project.ok() && project->has_value());
    EXPECT_EQ((*project)->owner_id, "");  // from before accounts: only administrators see it
    // and from before the splatted pixel filter (rendered with the window importance-sampled)
    // and edge sums
    EXPECT_EQ((*project)->settings_json, R"({"pixel_filter":"importance","edge_sums":false})");
    add_provider("a");
    EXPECT_TRUE(lease("a", "t").has_value());  // still in the queue
}

// A newer yafrid's PostgreSQL schema is refused as a newer SQLite file is.
TEST_P(StoreTest, ANewerSchemaIsRefusedOnEitherEngine) {
    store_.reset();
    exec_on_database("INSERT INTO schema_migrations (version) VALUES (999)");
    auto refused =
        GetParam() == Backend::kPostgres ? open_postgres_store(uri_) : open_sqlite_store(db_path());
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().code, ErrorCode::kUnsupported);
    EXPECT_NE(refused.error().message.find("schema version 999"), std::string::npos)
        << refused.error().message;
}

// The deadline re-plan reads only the open projects planned to a deadline.
TEST_P(StoreTest, OpenDeadlineProjectsAreTheOpenOnesWithADeadlinePlan) {
    ProjectRecord planned = make_project("planned", 0, 10), plain = make_project("plain", 0, 11),
                  done = make_project("done", 0, 12), later = make_project("later", 0, 13);
    const std::string deadline =
        R"({"width":64,"height":64,"deadline_seconds":60,"requested_spp":16})";
    planned.settings_json = deadline;
    done.settings_json = deadline;
    later.settings_json = deadline;
    for (const ProjectRecord& p : {planned, plain, done, later}) create(p, make_units(1));
    ASSERT_TRUE(*store_->set_project_state("done", ProjectState::kDone, "", 20));
    ASSERT_TRUE(*store_->set_project_state("later", ProjectState::kRendering, "", 20));
    auto due = store_->open_deadline_projects();
    ASSERT_TRUE(due.ok()) << due.error().message;
    std::vector<std::string> ids;
    for (const ProjectRecord& p : *due) ids.push_back(p.id);
    EXPECT_EQ(ids, (std::vector<std::string>{"planned", "later"}));
    EXPECT_EQ(due->front().settings_json, deadline);
}

// Projects made before the splatted pixel filter became the default were rendered with it
// importance-sampled: migration 14 says so in their settings, on either engine, and leaves the
// projects that name a filter as they are.
TEST_P(StoreTest, ProjectsFromBeforeTheSplattedFilterKeepTheImportanceSampledOne) {
    ProjectRecord old = make_project("old", 0, 10), named = make_project("named", 0, 11);
    named.settings_json = R"({"width":64,"height":64,"pixel_filter":"splat"})";
    create(old, make_units(1));
    create(named, make_units(1));
    store_.reset();
    exec_on_database("DELETE FROM schema_migrations WHERE version >= 14");
    store_ = open();
    ASSERT_NE(store_, nullptr);
    const nlohmann::json migrated = nlohmann::json::parse(project("old").settings_json);
    EXPECT_EQ(migrated.value("pixel_filter", ""), "importance") << migrated.dump();
    EXPECT_EQ(migrated.value("width", 0), 64);
    EXPECT_EQ(nlohmann::json::parse(project("named").settings_json).value("pixel_filter", ""),
              "splat");
}

// Projects made before splatted tiles handed in edge sums have tiles that traced the ring around
// them: migration 15 says so in their settings (edge_sums false), on either engine, and leaves
// the projects that say how as they are.
TEST_P(StoreTest, ProjectsFromBeforeEdgeSumsKeepTracingTheRing) {
    ProjectRecord old = make_project("old", 0, 10), named = make_project("named", 0, 11);
    named.settings_json = R"({"width":64,"height":64,"edge_sums":true})";
    create(old, make_units(1));
    create(named, make_units(1));
    store_.reset();
    exec_on_database("DELETE FROM schema_migrations WHERE version = 15");
    store_ = open();
    ASSERT_NE(store_, nullptr);
    const nlohmann::json migrated = nlohmann::json::parse(project("old").settings_json);
    ASSERT_TRUE(migrated.contains("edge_sums")) << migrated.dump();
    EXPECT_EQ(migrated["edge_sums"], false) << migrated.dump();
    EXPECT_EQ(migrated.value("width", 0), 64);
    EXPECT_EQ(nlohmann::json::parse(project("named").settings_json)["edge_sums"], true);
}

// A database URI yafrid does not speak, or a PostgreSQL URI libpq cannot parse, is a clear error
// naming it, not a SQLite file made under that name; no password is shown.
TEST(PostgresStoreOpenTest, AnUnknownOrUnparsableDatabaseUriIsAClearError) {
    const fs::path dir = fs::temp_directory_path() / ("yafrid-uri-test-" + random_token(6));
    fs::create_directories(dir);
    const fs::path cwd = fs::current_path();
    fs::current_path(dir);
    auto other = open_store("mysql://root:secret@localhost/yafrid");
    fs::current_path(cwd);
    ASSERT_FALSE(other.ok());
    EXPECT_EQ(other.error().code, ErrorCode::kInvalidArgument);
    EXPECT_NE(other.error().message.find("the scheme 'mysql' is not one yafrid speaks"),
              std::string::npos)
        << other.error().message;
    EXPECT_EQ(other.error().message.find("secret"), std::string::npos) << other.error().message;
    EXPECT_TRUE(fs::is_empty(dir));  // no file made
    fs::remove_all(dir);
    for (const char* bad : {"postgresql://%zz@localhost/db", "postgresql://host:notaport/db",
                            "postgresql://localhost/db?sslmode=sometimes"}) {
        auto unparsable = open_store(bad);
        ASSERT_FALSE(unparsable.ok()) << bad;
        EXPECT_NE(unparsable.error().message.find("store: open PostgreSQL"), std::string::npos)
            << bad << ": " << unparsable.error().message;
    }
}

// A server that is not there is a clear error naming the connection, not a crash.
TEST(PostgresStoreOpenTest, NoServerIsAClearError) {
    auto refused = open_store("postgresql:///nothing?host=/nonexistent-folder&port=1&user=x");
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().code, ErrorCode::kIo);
    EXPECT_NE(refused.error().message.find("store: open PostgreSQL"), std::string::npos)
        << refused.error().message;
    EXPECT_NE(refused.error().message.find("/nonexistent-folder"), std::string::npos)
        << refused.error().message;
}

// A lost PostgreSQL connection is opened again with back-off: a call made while the server
// restarts waits for it and succeeds; with the server gone for good it fails, naming the cause,
// and the store works again once the server is back. /health's figures follow.
TEST(PostgresStoreReconnectTest, ALostConnectionIsOpenedAgainWithBackOff) {
    std::string why;
    auto pg = test::TestPostgres::start_own(&why);
    if (!pg) {
        const char* ci = std::getenv("CI");
        if (ci && std::string(ci) == "true") FAIL() << "PostgreSQL is needed under CI: " << why;
        GTEST_SKIP() << "no PostgreSQL: " << why;
    }
    const std::string uri = pg->fresh_database();
    auto opened = open_postgres_store(uri);
    ASSERT_TRUE(opened.ok()) << opened.error().message;
    std::unique_ptr<Store> store = std::move(*opened);
    ASSERT_TRUE(store->create_project(make_project("p", 0, 10), make_units(2)).ok());
    EXPECT_EQ(store->health().engine, "postgresql");
    EXPECT_TRUE(store->health().ok);

    // The server restarts while a call is made: the call waits and succeeds.
    ASSERT_TRUE(pg->stop());
    std::thread restart([&] {
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
        EXPECT_TRUE(pg->start_again());
    });
    auto units = store->list_units("p");
    restart.join();
    ASSERT_TRUE(units.ok()) << units.error().message;
    EXPECT_EQ(units->size(), 2u);
    EXPECT_GE(store->health().reconnects, 1);

    // Gone for good: the call fails after its retries, saying why; nothing was lost.
    ASSERT_TRUE(pg->stop());
    auto gone = store->list_projects();
    ASSERT_FALSE(gone.ok());
    EXPECT_EQ(gone.error().code, ErrorCode::kIo);
    EXPECT_NE(gone.error().message.find("store: list_projects"), std::string::npos)
        << gone.error().message;
    StoreHealth down = store->health();
    EXPECT_FALSE(down.ok);
    EXPECT_FALSE(down.error.empty());
    ASSERT_TRUE(pg->start_again());
    auto back = store->list_units("p");
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->size(), 2u);
    EXPECT_TRUE(store->health().ok);
}

INSTANTIATE_TEST_SUITE_P(Sqlite, StoreTest, ::testing::Values(Backend::kSqlite));
INSTANTIATE_TEST_SUITE_P(Postgres, StoreTest, ::testing::Values(Backend::kPostgres));
INSTANTIATE_TEST_SUITE_P(Sqlite, AuctionStoreTest, ::testing::Values(Backend::kSqlite));
INSTANTIATE_TEST_SUITE_P(Postgres, AuctionStoreTest, ::testing::Values(Backend::kPostgres));
INSTANTIATE_TEST_SUITE_P(Sqlite, SqliteStoreTest, ::testing::Values(Backend::kSqlite));
INSTANTIATE_TEST_SUITE_P(Postgres, PostgresStoreTest, ::testing::Values(Backend::kPostgres));
INSTANTIATE_TEST_SUITE_P(Sqlite, SqliteAuctionStoreTest, ::testing::Values(Backend::kSqlite));

}  // namespace
}  // namespace yafrid
