// The Identifier (see identifier.h).
#include "server/identifier.h"

#include <spdlog/spdlog.h>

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

}  // namespace yafrid
