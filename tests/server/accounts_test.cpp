// Accounts against a real store (SQLite and PostgreSQL) on a test clock: users and roles, Argon2id
// passwords, tokens that expire and are revoked, web sessions with their CSRF token, an
// administrator's changes, and a disabled owner's provider machines.
#include "server/accounts.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "server/identifier.h"
#include "test_postgres.h"
#include "util/hash.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

// Each test runs on SQLite and on PostgreSQL (tests/server/test_postgres.h).
class AccountsTest : public ::testing::TestWithParam<test::StoreBackend> {
  protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("yafrid-accounts-test-" + random_token(6));
        fs::create_directories(dir_);
        test::TestPostgres* pg = nullptr;
        if (GetParam() == test::StoreBackend::kPostgres) YAFRID_REQUIRE_POSTGRES(pg);
        auto s =
            pg ? open_postgres_store(pg->fresh_database()) : open_sqlite_store(dir_ / "store.db");
        ASSERT_TRUE(s.ok()) << s.error().message;
        store_ = std::move(s.value());
        AccountSettings settings;
        settings.token_ttl_ms = 10'000;
        settings.session_ttl_ms = 1'000;
        accounts_ = std::make_unique<Accounts>(
            *store_, [this] { return now_; }, settings);
    }
    void TearDown() override {
        accounts_.reset();
        store_.reset();
        std::error_code ec;
        fs::remove_all(dir_, ec);
    }
    UserRecord user(const std::string& name, Role role, const std::string& password = "") {
        auto u = accounts_->create_user(name, role, password);
        EXPECT_TRUE(u.ok()) << u.error().message;
        return u.ok() ? *u : UserRecord{};
    }
    static void expect_error(const Status& st, ErrorCode code, const std::string& part) {
        ASSERT_FALSE(st.ok());
        EXPECT_EQ(st.error().code, code) << st.error().message;
        EXPECT_NE(st.error().message.find(part), std::string::npos) << st.error().message;
    }

    fs::path dir_;
    std::unique_ptr<Store> store_;
    std::unique_ptr<Accounts> accounts_;
    int64_t now_ = 1'000'000;
};

TEST(PasswordHashTest, Argon2idHashesVerifyOnlyTheirPassword) {
    std::string h = password_hash("correct horse");
    ASSERT_FALSE(h.empty());
    EXPECT_EQ(h.rfind("$argon2id$", 0), 0u) << h;
    EXPECT_TRUE(password_verify(h, "correct horse"));
    EXPECT_FALSE(password_verify(h, "correct horse "));
    EXPECT_FALSE(password_verify("", "correct horse"));
    EXPECT_FALSE(password_verify("not a hash", "correct horse"));
    EXPECT_NE(password_hash("correct horse"), h);  // salted
}

TEST_P(AccountsTest, UsersHaveUniqueValidNamesAndPasswordsOfAtLeastEightCharacters) {
    UserRecord a = user("alice", Role::kClient, "correct horse");
    EXPECT_EQ(a.role, Role::kClient);
    EXPECT_EQ(a.password_hash.rfind("$argon2id$", 0), 0u);
    expect_error(accounts_->create_user("alice", Role::kProvider, "").error(), ErrorCode::kConflict,
                 "taken");
    expect_error(accounts_->create_user("", Role::kClient, "").error(), ErrorCode::kInvalidArgument,
                 "name");
    expect_error(accounts_->create_user("a b", Role::kClient, "").error(),
                 ErrorCode::kInvalidArgument, "name 'a b'");
    expect_error(accounts_->create_user(std::string(65, 'x'), Role::kClient, "").error(),
                 ErrorCode::kInvalidArgument, "1-64");
    expect_error(accounts_->create_user("bob", Role::kClient, "short").error(),
                 ErrorCode::kInvalidArgument, "at least 8");
    auto users = accounts_->users();
    ASSERT_TRUE(users.ok());
    ASSERT_EQ(users->size(), 1u);
    EXPECT_EQ((*users)[0].name, "alice");
}

TEST_P(AccountsTest, LoginGivesATokenThatNamesTheUserAndWrongAnswersLookTheSame) {
    UserRecord a = user("alice", Role::kAdministrator, "correct horse");
    auto t = accounts_->login("alice", "correct horse");
    ASSERT_TRUE(t.ok()) << t.error().message;
    EXPECT_EQ(t->token.rfind("yft_", 0), 0u);
    EXPECT_GE(t->token.size(), 4u + 48u);  // 192 random bits
    EXPECT_NE(t->record.token_hash, t->token);
    EXPECT_EQ(t->record.token_hash, sha256_hex(t->token));  // only the hash is stored
    auto p = accounts_->authenticate(t->token);
    ASSERT_TRUE(p.ok()) << p.error().message;
    EXPECT_EQ(p->user_id, a.id);
    EXPECT_EQ(p->role, Role::kAdministrator);
    EXPECT_FALSE(p->session);

    auto wrong = accounts_->login("alice", "wrong horse");
    auto unknown = accounts_->login("nobody", "correct horse");
    auto empty = accounts_->login("alice", "");
    for (const auto* r : {&wrong, &unknown, &empty}) {
        ASSERT_FALSE(r->ok());
        EXPECT_EQ(r->error().code, ErrorCode::kUnauthenticated);
        EXPECT_EQ(r->error().message, "wrong user name or password");
    }
    // An account without a password signs in only with tokens.
    user("machines", Role::kProvider);
    EXPECT_FALSE(accounts_->login("machines", "anything at all").ok());
}

// Guessing passwords is slow: ten attempts a minute per address and per name.
TEST_P(AccountsTest, SignInAttemptsAreLimitedPerAddressAndPerName) {
    user("alice", Role::kClient, "correct horse");
    for (int i = 0; i < 10; ++i) {
        auto r = accounts_->login("alice", "guess " + std::to_string(i), false, "l", "10.0.0.1");
        ASSERT_FALSE(r.ok());
        ASSERT_EQ(r.error().code, ErrorCode::kUnauthenticated);
    }
    auto limited = accounts_->login("alice", "correct horse", false, "l", "10.0.0.1");
    ASSERT_FALSE(limited.ok());
    EXPECT_EQ(limited.error().code, ErrorCode::kExhausted);
    EXPECT_NE(limited.error().message.find("too many sign-in attempts"), std::string::npos);
    // From another address the name is still limited; another name from there is not.
    EXPECT_EQ(accounts_->login("alice", "correct horse", false, "l", "10.0.0.2").error().code,
              ErrorCode::kExhausted);
    user("bob", Role::kClient, "battery staple");
    EXPECT_TRUE(accounts_->login("bob", "battery staple", false, "l", "10.0.0.2").ok());
    now_ += 60'000;
    EXPECT_TRUE(accounts_->login("alice", "correct horse", false, "l", "10.0.0.1").ok());
}

TEST_P(AccountsTest, TokensExpireAndCanBeListedAndRevoked) {
    UserRecord a = user("alice", Role::kClient);
    auto t1 = accounts_->issue_token(a.id, "ci");
    auto t2 = accounts_->issue_token(a.id, "laptop", 60'000);
    ASSERT_TRUE(t1.ok() && t2.ok());
    auto list = accounts_->tokens(a.id);
    ASSERT_TRUE(list.ok());
    ASSERT_EQ(list->size(), 2u);
    for (const TokenRecord& t : *list) {
        EXPECT_TRUE(t.label == "ci" || t.label == "laptop") << t.label;
        EXPECT_EQ(t.expires_ms, now_ + (t.label == "ci" ? 10'000 : 60'000));
        EXPECT_FALSE(t.session);
    }

    now_ += 10'000;  // the default lifetime is over for t1
    expect_error(accounts_->authenticate(t1->token).error(), ErrorCode::kUnauthenticated,
                 "expired");
    EXPECT_TRUE(accounts_->authenticate(t2->token).ok());
    ASSERT_EQ(accounts_->tokens(a.id)->size(), 1u);  // expired ones are forgotten

    ASSERT_TRUE(accounts_->revoke(a.id, t2->record.id).ok());
    EXPECT_FALSE(accounts_->authenticate(t2->token).ok());
    expect_error(accounts_->revoke(a.id, t2->record.id), ErrorCode::kNotFound, "no token");
    // One user cannot revoke another's token.
    UserRecord b = user("bob", Role::kClient);
    auto tb = accounts_->issue_token(b.id, "b");
    EXPECT_FALSE(accounts_->revoke(a.id, tb->record.id).ok());
    EXPECT_TRUE(accounts_->authenticate(tb->token).ok());
    // Garbage is refused without a lookup.
    EXPECT_FALSE(accounts_->authenticate("").ok());
    EXPECT_FALSE(accounts_->authenticate("yft_" + std::string(500, 'a')).ok());
    EXPECT_FALSE(accounts_->authenticate(tb->token.substr(4)).ok());
}

TEST_P(AccountsTest, ASessionCarriesACsrfTokenAndLivesShorter) {
    user("alice", Role::kClient, "correct horse");
    auto s = accounts_->login("alice", "correct horse", true);
    ASSERT_TRUE(s.ok()) << s.error().message;
    ASSERT_FALSE(s->csrf_token.empty());
    auto p = accounts_->authenticate(s->token);
    ASSERT_TRUE(p.ok());
    EXPECT_TRUE(p->session);
    EXPECT_TRUE(Accounts::csrf_matches(*p, s->csrf_token));
    EXPECT_FALSE(Accounts::csrf_matches(*p, ""));
    EXPECT_FALSE(Accounts::csrf_matches(*p, s->csrf_token + "x"));
    now_ += 1'000;
    EXPECT_FALSE(accounts_->authenticate(s->token).ok());
}

TEST_P(AccountsTest, DisablingAUserOrResettingItsPasswordRevokesItsTokens) {
    UserRecord a = user("alice", Role::kClient, "correct horse");
    auto t = accounts_->issue_token(a.id, "t");
    Accounts::Change role;
    role.role = Role::kProvider;
    auto changed = accounts_->change(a.id, role);
    ASSERT_TRUE(changed.ok());
    EXPECT_EQ(accounts_->authenticate(t->token)->role, Role::kProvider);  // tokens follow the role

    Accounts::Change off;
    off.disabled = true;
    ASSERT_TRUE(accounts_->change(a.id, off).ok());
    EXPECT_FALSE(accounts_->authenticate(t->token).ok());
    EXPECT_FALSE(accounts_->login("alice", "correct horse").ok());
    auto late = accounts_->issue_token(a.id, "late");  // a token made anyway is refused
    expect_error(accounts_->authenticate(late->token).error(), ErrorCode::kUnauthenticated,
                 "disabled");
    Accounts::Change on;
    on.disabled = false;
    ASSERT_TRUE(accounts_->change(a.id, on).ok());
    EXPECT_TRUE(accounts_->login("alice", "correct horse").ok());

    auto t2 = accounts_->issue_token(a.id, "t2");
    Accounts::Change pw;
    pw.password = "battery staple";
    ASSERT_TRUE(accounts_->change(a.id, pw).ok());
    EXPECT_FALSE(accounts_->authenticate(t2->token).ok());
    EXPECT_FALSE(accounts_->login("alice", "correct horse").ok());
    EXPECT_TRUE(accounts_->login("alice", "battery staple").ok());
    pw.password = "short";
    expect_error(accounts_->change(a.id, pw).error(), ErrorCode::kInvalidArgument, "at least 8");
    expect_error(accounts_->change("user-none", on).error(), ErrorCode::kNotFound, "no user");
}

TEST_P(AccountsTest, ADisabledOwnersMachinesAreRefused) {
    UserRecord pat = user("pat", Role::kProvider);
    int n = 0;
    Identifier identifier(
        *store_, [this] { return now_; }, [&n](size_t) { return fmt::format("tok{}", ++n); });
    auto c = identifier.register_provider(ProviderRegistration{"m", 1, 1.0, false, ""}, pat.id);
    ASSERT_TRUE(c.ok());
    ASSERT_TRUE(identifier.authenticate(c->id, c->token).ok());
    Accounts::Change off;
    off.disabled = true;
    ASSERT_TRUE(accounts_->change(pat.id, off).ok());
    auto refused = identifier.authenticate(c->id, c->token);
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().code, ErrorCode::kPermission);
    EXPECT_NE(refused.error().message.find("disabled"), std::string::npos);
}

TEST_P(AccountsTest, AnAccountWhoseMachinesWereCaughtLyingRegistersNoMore) {
    UserRecord pat = user("pat", Role::kProvider);
    UserRecord pia = user("pia", Role::kProvider);
    int n = 0;
    Identifier identifier(
        *store_, [this] { return now_; }, [&n](size_t) { return fmt::format("tok{}", ++n); }, 0, "",
        2);
    for (int i = 0; i < 2; ++i) {
        ProviderRecord caught;
        caught.id = fmt::format("prov-liar{}", i);
        caught.owner_id = pat.id;
        caught.blocked = true;
        ASSERT_TRUE(store_->create_provider(caught).ok());
    }
    auto refused =
        identifier.register_provider(ProviderRegistration{"m", 1, 1.0, false, ""}, pat.id);
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().code, ErrorCode::kPermission);
    EXPECT_NE(refused.error().message.find("--max-convicted-machines"), std::string::npos);
    // Another account is not touched.
    EXPECT_TRUE(
        identifier.register_provider(ProviderRegistration{"m", 1, 1.0, false, ""}, pia.id).ok());
}

TEST_P(AccountsTest, MachinesOfAnOlderBuildThanTheServersMinimumAreRefused) {
    UserRecord pat = user("pat", Role::kProvider);
    int n = 0;
    Identifier identifier(
        *store_, [this] { return now_; }, [&n](size_t) { return fmt::format("tok{}", ++n); }, 0,
        "0.2.0");
    auto old = identifier.register_provider(
        ProviderRegistration{"m", 1, 1.0, false, "yafrid 0.1.9 0123456789abcdef"}, pat.id);
    ASSERT_FALSE(old.ok());
    EXPECT_EQ(old.error().code, ErrorCode::kPermission);
    EXPECT_NE(old.error().message.find("version 0.2.0 or later"), std::string::npos);
    EXPECT_FALSE(identifier.register_provider(ProviderRegistration{"m", 1, 1.0, false, ""}, pat.id)
                     .ok());  // no build: no version to trust
    EXPECT_TRUE(
        identifier
            .register_provider(
                ProviderRegistration{"m", 1, 1.0, false, "yafrid 0.10.0 0123456789abcdef"}, pat.id)
            .ok());
}

TEST(RateLimiterTest, CountsPerKeyInASlidingWindowAndRefusesAllOrNothing) {
    RateLimiter limiter(2, 1000);
    EXPECT_FALSE(limiter.note({"a", "b"}, 0));
    EXPECT_FALSE(limiter.note({"a"}, 100));
    // "a" is full until its first event leaves the window; "c" is not counted either.
    auto wait = limiter.note({"c", "a"}, 500);
    ASSERT_TRUE(wait);
    EXPECT_EQ(*wait, 500);
    EXPECT_FALSE(limiter.note({"c"}, 500));
    EXPECT_FALSE(limiter.note({"c"}, 501));
    EXPECT_TRUE(limiter.note({"c"}, 502));    // "c" had two: the refused call counted nothing
    EXPECT_FALSE(limiter.note({"a"}, 1000));  // the event at 0 has left the window
    EXPECT_FALSE(RateLimiter(0, 1000).note({"a"}, 0));  // no limit
}

TEST(VersionTest, DottedVersionsCompareByNumber) {
    EXPECT_EQ(compare_versions("0.10.1", "0.9"), 1);
    EXPECT_EQ(compare_versions("0.2", "0.2.0"), 0);
    EXPECT_EQ(compare_versions("1.0.0", "1.0.1"), -1);
    EXPECT_FALSE(compare_versions("", "0.1"));
    EXPECT_FALSE(compare_versions("0.1-rc1", "0.1"));
    EXPECT_FALSE(compare_versions("0..1", "0.1"));
}

INSTANTIATE_TEST_SUITE_P(Sqlite, AccountsTest, ::testing::Values(test::StoreBackend::kSqlite));
INSTANTIATE_TEST_SUITE_P(Postgres, AccountsTest, ::testing::Values(test::StoreBackend::kPostgres));

}  // namespace
}  // namespace yafrid
