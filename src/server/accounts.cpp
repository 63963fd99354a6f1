// Accounts (see accounts.h).
#include "server/accounts.h"

#include <spdlog/spdlog.h>

#include "util/hash.h"

namespace yafrid {

bool valid_name(const std::string& name) {
    if (name.empty() || name.size() > 64) return false;
    for (char c : name)
        if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '-' && c != '_')
            return false;
    return true;
}

namespace {

// Tokens start with a tag, so that a leaked one is recognisable (secret scanners) and a
// provider machine's token is not mistaken for a user's.
constexpr const char* kTokenTag = "yft_";

}  // namespace

Accounts::Accounts(Store& store, std::function<int64_t()> clock, AccountSettings settings)
    : store_(store),
      clock_(std::move(clock)),
      settings_(settings),
      attempts_(settings.logins_per_minute, 60000) {}

Status Accounts::check_password(const std::string& password) const {
    if (password.size() < settings_.min_password)
        return make_error(ErrorCode::kInvalidArgument, "password: at least {} characters",
                          settings_.min_password);
    if (password.size() > settings_.max_password)
        return make_error(ErrorCode::kInvalidArgument, "password: at most {} characters",
                          settings_.max_password);
    return {};
}

// Runs an Argon2id computation (64 MiB and ~0.1 s of a core each) if fewer than
// concurrent_hashes are running, else refuses with kExhausted.
Status Accounts::hashing(const std::function<void()>& work) {
    {
        std::lock_guard<std::mutex> lock(hash_mutex_);
        if (hashing_ >= settings_.concurrent_hashes)
            return make_error(ErrorCode::kExhausted,
                              "too many sign-ins at once; try again in a moment");
        ++hashing_;
    }
    work();
    std::lock_guard<std::mutex> lock(hash_mutex_);
    --hashing_;
    return {};
}

Result<std::string> Accounts::hash_password(const std::string& password) {
    std::string h;
    YAFRID_TRY(hashing([&] { h = password_hash(password); }));
    if (h.empty()) return make_error(ErrorCode::kIo, "out of memory hashing a password");
    return h;
}

Result<UserRecord> Accounts::create_user(const std::string& name, Role role,
                                         const std::string& password) {
    if (!valid_name(name))
        return make_error(ErrorCode::kInvalidArgument,
                          "name '{}': expected 1-64 letters, digits, '.', '-' or '_'", name);
    UserRecord u;
    u.id = "user-" + random_token(6);
    u.name = name;
    u.role = role;
    u.created_ms = clock_();
    if (!password.empty()) {
        YAFRID_TRY(check_password(password));
        auto h = hash_password(password);
        if (!h.ok()) return h.error();
        u.password_hash = *h;
    }
    YAFRID_TRY(store_.create_user(u));
    spdlog::info("user '{}' created ({})", u.name, role_name(u.role));
    return u;
}

Result<IssuedToken> Accounts::issue_token(const std::string& user_id, const std::string& label,
                                          int64_t ttl_ms, bool session) {
    if (label.size() > 200)
        return make_error(ErrorCode::kInvalidArgument, "label: at most 200 characters");
    IssuedToken out;
    TokenRecord& t = out.record;
    t.id = "tok-" + random_token(6);
    t.user_id = user_id;
    t.label = label;
    t.session = session;
    t.created_ms = clock_();
    int64_t ttl =
        ttl_ms > 0 ? ttl_ms : (session ? settings_.session_ttl_ms : settings_.token_ttl_ms);
    t.expires_ms = t.created_ms + ttl;
    out.token = kTokenTag + random_token(24);
    t.token_hash = sha256_hex(out.token);
    if (session) {
        out.csrf_token = random_token(24);
        t.csrf_hash = sha256_hex(out.csrf_token);
    }
    YAFRID_TRY(store_.create_token(t));
    return out;
}

Status Accounts::note_attempt(const std::vector<std::string>& keys) {
    auto wait = attempts_.note(keys, clock_());
    if (!wait) return {};
    return make_error(ErrorCode::kExhausted,
                      "too many sign-in attempts ({} a minute at most); try again in {} s",
                      settings_.logins_per_minute, (*wait + 999) / 1000);
}

Result<IssuedToken> Accounts::login(const std::string& name, const std::string& password,
                                    bool session, const std::string& label,
                                    const std::string& address) {
    const Error refused(ErrorCode::kUnauthenticated, "wrong user name or password");
    YAFRID_TRY(note_attempt({"address " + address, "name " + name}));
    if (password.empty() || password.size() > settings_.max_password) return refused;
    auto u = store_.find_user(name);
    if (!u.ok()) return u.error();
    // An unknown name costs the same Argon2id computation as a known one, so that timing does not
    // tell which names exist.
    static const std::string dummy = password_hash("not a password of anyone");
    const std::string& hash =
        u->has_value() && !(*u)->password_hash.empty() ? (*u)->password_hash : dummy;
    bool ok = false;
    YAFRID_TRY(hashing([&] { ok = password_verify(hash, password); }));
    if (!ok || !u->has_value() || (*u)->password_hash.empty() || (*u)->disabled) return refused;
    return issue_token((*u)->id, label, 0, session);
}

Result<Principal> Accounts::authenticate(const std::string& token) {
    const Error refused(ErrorCode::kUnauthenticated,
                        "the token is unknown, expired or revoked: sign in again");
    if (token.rfind(kTokenTag, 0) != 0 || token.size() > 200) return refused;
    auto t = store_.find_token(sha256_hex(token));
    if (!t.ok()) return t.error();
    if (!t->has_value() || (*t)->expires_ms <= clock_()) return refused;
    auto u = store_.get_user((*t)->user_id);
    if (!u.ok()) return u.error();
    if (!u->has_value()) return refused;
    if ((*u)->disabled)
        return make_error(ErrorCode::kUnauthenticated, "the account '{}' is disabled", (*u)->name);
    Principal p;
    p.user_id = (*u)->id;
    p.name = (*u)->name;
    p.role = (*u)->role;
    p.token_id = (*t)->id;
    p.session = (*t)->session;
    p.csrf_hash = (*t)->csrf_hash;
    return p;
}

Result<bool> Accounts::still_signed_in(const Principal& p) {
    auto u = store_.get_user(p.user_id);
    if (!u.ok()) return u.error();
    // A changed role ends what was granted for the old one.
    if (!u->has_value() || (*u)->disabled || (*u)->role != p.role) return false;
    auto ts = store_.list_tokens(p.user_id);
    if (!ts.ok()) return ts.error();
    int64_t now = clock_();
    for (const TokenRecord& t : *ts)
        if (t.id == p.token_id) return t.expires_ms > now;
    return false;
}

Status Accounts::change_password(const Principal& p, const std::string& current,
                                 const std::string& password, const std::string& address) {
    // Not kUnauthenticated: the session is fine, a field of the form is wrong.
    const Error refused(ErrorCode::kInvalidArgument, "current_password: wrong password");
    YAFRID_TRY(note_attempt({"address " + address, "name " + p.name}));
    auto u = user(p.user_id);
    if (!u.ok()) return u.error();
    if (u->password_hash.empty())
        return make_error(ErrorCode::kConflict,
                          "the account '{}' signs in with tokens only (an administrator sets a "
                          "password)",
                          u->name);
    if (current.empty() || current.size() > settings_.max_password) return refused;
    bool ok = false;
    YAFRID_TRY(hashing([&] { ok = password_verify(u->password_hash, current); }));
    if (!ok) return refused;
    YAFRID_TRY(check_password(password));
    auto h = hash_password(password);
    if (!h.ok()) return h.error();
    // Only the hash changes, and only if nobody changed the account meanwhile (an administrator
    // disabling it or resetting its password wins); the other sessions end in the same step.
    auto changed = store_.change_password_hash(p.user_id, u->password_hash, *h, p.token_id);
    if (!changed.ok()) return changed.error();
    if (!*changed)
        return make_error(ErrorCode::kConflict,
                          "the account '{}' was changed meanwhile (disabled, or its password "
                          "reset): sign in again",
                          u->name);
    return {};
}

bool Accounts::csrf_matches(const Principal& p, const std::string& csrf_token) {
    return !p.csrf_hash.empty() && !csrf_token.empty() &&
           secure_equal(sha256_hex(csrf_token), p.csrf_hash);
}

Result<std::vector<UserRecord>> Accounts::users() { return store_.list_users(); }

Result<UserRecord> Accounts::user(const std::string& id) {
    auto u = store_.get_user(id);
    if (!u.ok()) return u.error();
    if (!u->has_value()) return make_error(ErrorCode::kNotFound, "no user '{}'", id);
    return std::move(**u);
}

Result<UserRecord> Accounts::user_by_name(const std::string& name) {
    auto u = store_.find_user(name);
    if (!u.ok()) return u.error();
    if (!u->has_value()) return make_error(ErrorCode::kNotFound, "no user named '{}'", name);
    return std::move(**u);
}

Result<std::vector<TokenRecord>> Accounts::tokens(const std::string& user_id) {
    YAFRID_TRY(store_.delete_expired_tokens(clock_()));
    return store_.list_tokens(user_id);
}

Status Accounts::revoke(const std::string& user_id, const std::string& token_id) {
    auto gone = store_.delete_token(user_id, token_id);
    if (!gone.ok()) return gone.error();
    if (!*gone) return make_error(ErrorCode::kNotFound, "no token '{}'", token_id);
    return {};
}

Result<UserRecord> Accounts::change(const std::string& user_id, const Change& change) {
    auto u = user(user_id);
    if (!u.ok()) return u.error();
    bool revoke_all = false;
    if (change.role) u->role = *change.role;
    if (change.public_work) u->public_work = *change.public_work;
    if (change.disabled) {
        revoke_all |= *change.disabled && !u->disabled;
        u->disabled = *change.disabled;
    }
    if (change.password) {
        YAFRID_TRY(check_password(*change.password));
        auto h = hash_password(*change.password);
        if (!h.ok()) return h.error();
        u->password_hash = *h;
        revoke_all = true;
    }
    auto updated = store_.update_user(*u);
    if (!updated.ok()) return updated.error();
    if (!*updated) return make_error(ErrorCode::kNotFound, "no user '{}'", user_id);
    if (revoke_all) {
        auto n = store_.delete_user_tokens(user_id);
        if (!n.ok()) return n.error();
    }
    return u;
}

}  // namespace yafrid
