// Accounts: users with a role (client, provider, administrator), their passwords (Argon2id), API
// tokens and web sessions. Every secret is random (192 bits) and kept only as a hash; tokens
// expire and can be listed and revoked. Knows nothing of HTTP: the route table asks it who a
// bearer token or a session cookie belongs to.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "server/rate_limiter.h"
#include "server/store/store.h"
#include "util/error.h"

namespace yafrid {

// A name of a user or a group: 1-64 letters, digits, '.', '-' or '_'.
bool valid_name(const std::string& name);

// The user behind a request, once authenticated.
struct Principal {
    std::string user_id;
    std::string name;
    Role role = Role::kClient;
    std::string token_id;  // the token or session the request came with
    bool session = false;  // a web session (state-changing requests need its CSRF token)
    std::string csrf_hash;
};

// A token as handed out: the secret is shown once.
struct IssuedToken {
    TokenRecord record;
    std::string token;
    std::string csrf_token;  // sessions only
};

struct AccountSettings {
    int64_t token_ttl_ms = int64_t(90) * 24 * 3600 * 1000;  // API tokens: 90 days by default
    int64_t session_ttl_ms = int64_t(12) * 3600 * 1000;     // web sessions: 12 hours
    size_t min_password = 8, max_password = 1024;
    int concurrent_hashes = 2;   // Argon2id takes 64 MiB each: more logins at once wait or get 429
    int logins_per_minute = 10;  // sign-in attempts per address and per user name (0: no limit)
};

class Accounts {
  public:
    Accounts(Store& store, std::function<int64_t()> clock, AccountSettings settings = {});

    // Names: 1-64 letters, digits, '.', '-', '_'. An empty password makes an account that only
    // ever signs in with tokens (e.g. a provider machine's, or the local render's administrator).
    Result<UserRecord> create_user(const std::string& name, Role role, const std::string& password);
    // A new token for the user (ttl_ms 0: the default for its kind).
    Result<IssuedToken> issue_token(const std::string& user_id, const std::string& label,
                                    int64_t ttl_ms = 0, bool session = false);
    // Name and password -> a token (or a web session). The same kUnauthenticated error for an
    // unknown name, a wrong password and a disabled account.
    // `address` is the caller's (attempts are limited per address and per name: kExhausted).
    Result<IssuedToken> login(const std::string& name, const std::string& password,
                              bool session = false, const std::string& label = "login",
                              const std::string& address = "");
    // Who holds this token (kUnauthenticated: unknown, expired or revoked; or a disabled user).
    Result<Principal> authenticate(const std::string& token);
    // Whether the token or session `p` came with is still valid (not revoked, not expired, its
    // user not disabled, its role unchanged): a long-lived stream asks now and then.
    Result<bool> still_signed_in(const Principal& p);
    // The user's own new password, given its current one (limited like sign-ins, per user name).
    // Every other token and session of the user is revoked; the one `p` came with is kept.
    Status change_password(const Principal& p, const std::string& current,
                           const std::string& password, const std::string& address = "");
    // Whether a request of this session carries its CSRF token.
    static bool csrf_matches(const Principal& p, const std::string& csrf_token);

    Result<std::vector<UserRecord>> users();
    Result<UserRecord> user(const std::string& id);
    Result<UserRecord> user_by_name(const std::string& name);
    Result<std::vector<TokenRecord>> tokens(const std::string& user_id);
    Status revoke(const std::string& user_id, const std::string& token_id);

    // An administrator's changes (each optional); disabling a user or resetting its password
    // revokes its tokens and sessions.
    struct Change {
        std::optional<Role> role;
        std::optional<bool> disabled;
        std::optional<std::string> password;
        std::optional<bool> public_work;  // provider accounts: take public projects too
    };
    Result<UserRecord> change(const std::string& user_id, const Change& change);

    const AccountSettings& settings() const { return settings_; }

  private:
    Status check_password(const std::string& password) const;
    // Counts a sign-in attempt for each key; kExhausted when one is over the limit.
    Status note_attempt(const std::vector<std::string>& keys);
    Status hashing(const std::function<void()>& work);
    Result<std::string> hash_password(const std::string& password);

    Store& store_;
    std::function<int64_t()> clock_;
    AccountSettings settings_;
    std::mutex hash_mutex_;
    int hashing_ = 0;       // Argon2id computations running now
    RateLimiter attempts_;  // sign-ins per address and per name, in the last minute
};

}  // namespace yafrid
