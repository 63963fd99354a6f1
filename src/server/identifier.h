// The Identifier: meets each provider the first time it connects, gives it its own controller
// (an id and a secret token, of which the store keeps only the hash) and recognises it after.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "grid/wire.h"
#include "server/rate_limiter.h"
#include "server/store/store.h"

namespace yafrid {

struct Credentials {
    std::string id;
    std::string token;  // shown once; the store keeps its SHA-256
};

class Identifier {
  public:
    // At most `registrations_per_hour` new machines an hour per account and per address (<= 0:
    // no limit).
    // Machines whose build is older than `min_version` ("0.2.0"; empty: any) are refused.
    // An account with `max_convicted` blocked machines registers no more (0: no limit).
    Identifier(Store& store, std::function<int64_t()> clock,
               std::function<std::string(size_t)> token, int registrations_per_hour = 0,
               std::string min_version = "", int max_convicted = 0)
        : store_(store),
          clock_(std::move(clock)),
          token_(std::move(token)),
          registrations_(registrations_per_hour, 3'600'000),
          min_version_(std::move(min_version)),
          max_convicted_(max_convicted) {}

    // A new machine of the user `owner_id` (a provider account or an administrator), calling
    // from `address` (empty for callers inside the server, as the simulator, which only the
    // account's limit counts). kExhausted over the limits.
    Result<Credentials> register_provider(const ProviderRegistration& registration,
                                          const std::string& owner_id,
                                          const std::string& address = "");
    // The provider `provider_id` if `token` is its token (kPermission otherwise, kNotFound if
    // there is no such provider, kPermission if its owner's account is disabled).
    Result<ProviderRecord> authenticate(const std::string& provider_id, const std::string& token);

  private:
    Store& store_;
    std::function<int64_t()> clock_;
    std::function<std::string(size_t)> token_;
    RateLimiter registrations_;
    std::string min_version_;
    int max_convicted_;
};

// Compares dotted versions ("0.10.1" > "0.9"); missing parts are 0. Nullopt if either is not
// made of dot-separated numbers.
std::optional<int> compare_versions(const std::string& a, const std::string& b);

}  // namespace yafrid
