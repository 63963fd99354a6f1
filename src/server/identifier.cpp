// The Identifier (see identifier.h).
#include "server/identifier.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <vector>

#include "util/hash.h"

namespace yafrid {

Result<Credentials> Identifier::register_provider(const ProviderRegistration& registration,
                                                  const std::string& owner_id,
                                                  const std::string& address) {
    std::vector<std::string> keys = {"account " + owner_id};
    if (!address.empty()) keys.push_back("address " + address);
    if (auto wait = registrations_.note(keys, clock_()))
        return make_error(ErrorCode::kExhausted,
                          "too many provider registrations ({} an hour per account and per "
                          "address, the server's --registrations-per-hour); try again in {} s",
                          registrations_.max_events(), (*wait + 999) / 1000);
    if (!min_version_.empty()) {
        // The build reads "yafrid VERSION HASH".
        std::string version;
        if (registration.build.rfind("yafrid ", 0) == 0) {
            version = registration.build.substr(7);
            version = version.substr(0, version.find(' '));
        }
        auto order = compare_versions(version, min_version_);
        if (!order || *order < 0)
            return make_error(ErrorCode::kPermission,
                              "build: this server takes providers of version {} or later, and this "
                              "machine reports '{}': upgrade yafrid",
                              min_version_,
                              registration.build.empty() ? "no build" : registration.build);
    }
    if (max_convicted_ > 0 && !owner_id.empty()) {
        auto convicted = store_.blocked_machines_of(owner_id);
        if (!convicted.ok()) return convicted.error();
        if (*convicted >= max_convicted_)
            return make_error(ErrorCode::kPermission,
                              "{} machines of this account were caught delivering wrong results "
                              "(the server's limit, --max-convicted-machines, is {}): it may "
                              "register no more",
                              *convicted, max_convicted_);
    }
    ProviderRecord p;
    p.id = "prov-" + token_(6);
    p.owner_id = owner_id;
    p.name = registration.name.empty() ? p.id : registration.name;
    p.threads = registration.threads;
    p.speed = registration.speed;
    p.build = registration.build;
    p.created_ms = p.last_seen_ms = clock_();
    Credentials c{p.id, token_(24)};
    p.token_hash = sha256_hex(c.token);
    YAFRID_TRY(store_.create_provider(p));
    spdlog::info("provider {} '{}' registered ({} threads)", p.id, p.name, p.threads);
    return c;
}

Result<ProviderRecord> Identifier::authenticate(const std::string& provider_id,
                                                const std::string& token) {
    auto p = store_.get_provider(provider_id);
    if (!p.ok()) return p.error();
    if (!p->has_value())
        return make_error(ErrorCode::kNotFound, "unknown provider '{}': register again",
                          provider_id);
    if (!secure_equal(sha256_hex(token), (*p)->token_hash))
        return make_error(ErrorCode::kPermission, "wrong token for provider '{}'", provider_id);
    if ((*p)->blocked)
        return make_error(ErrorCode::kPermission,
                          "provider '{}' is blocklisted: a result of it disagreed with other "
                          "providers' copies",
                          provider_id);
    if (!(*p)->owner_id.empty()) {
        // A disabled account's machines get no more work.
        auto owner = store_.get_user((*p)->owner_id);
        if (!owner.ok()) return owner.error();
        if (!owner->has_value() || (*owner)->disabled)
            return make_error(ErrorCode::kPermission,
                              "provider '{}': its owner's account is disabled or gone",
                              provider_id);
    }
    return std::move(**p);
}

std::optional<int> compare_versions(const std::string& a, const std::string& b) {
    auto parts = [](const std::string& v) -> std::optional<std::vector<int64_t>> {
        std::vector<int64_t> out;
        size_t at = 0;
        if (v.empty()) return std::nullopt;
        for (;;) {
            size_t dot = v.find('.', at);
            std::string part =
                v.substr(at, dot == std::string::npos ? std::string::npos : dot - at);
            if (part.empty() || part.size() > 9 ||
                part.find_first_not_of("0123456789") != std::string::npos)
                return std::nullopt;
            out.push_back(std::stoll(part));
            if (dot == std::string::npos) return out;
            at = dot + 1;
        }
    };
    auto pa = parts(a), pb = parts(b);
    if (!pa || !pb) return std::nullopt;
    size_t n = std::max(pa->size(), pb->size());
    pa->resize(n, 0);
    pb->resize(n, 0);
    if (*pa < *pb) return -1;
    return *pa > *pb ? 1 : 0;
}

}  // namespace yafrid
