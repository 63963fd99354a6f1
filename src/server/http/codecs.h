// JSON codecs of the server's own types (projects with their units, providers, the blackboard,
// system figures, requests to the Distributor): the HTTP layer's boundary. The shapes are the
// ones docs/api.yaml describes; the wire types shared with providers are in grid/wire.h.
#pragma once

#include "grid/wire.h"
#include "server/accounts.h"
#include "server/distributor.h"
#include "server/sched/blackboard.h"
#include "server/statistics.h"

namespace yafrid {

json to_json(const ProjectStatus& p);
json to_json(const UnitRecord& u);
json to_json(const ProviderStatus& p);
json to_json(const SystemStats& s);
json to_json(const StatsSample& s);
json to_json(const Blackboard::Snapshot& b);

// {"name", "scene": {...}, "settings": {...}, "units": [{"core", "region", "light_samples",
// "max_depth"}]}: errors name the field.
Result<ProjectRequest> project_request_from_json(const json& j);
// {"lease", "error"}: a provider's report that it could not render a unit.
struct FailureReport {
    std::string lease;
    std::string error;
};
Result<FailureReport> failure_report_from_json(const json& j);

// Render groups and their members.
json to_json(const GroupRecord& g);
json to_json(const GroupMember& m);
// Accounts: users and tokens without their hashes.
json to_json(const UserRecord& u);  // with public_work
json to_json(const TokenRecord& t);
struct LoginRequest {
    std::string name, password;
    bool session = false;  // a web session (cookie) instead of an API token
    std::string label = "login";
};
Result<LoginRequest> login_request_from_json(const json& j);
struct TokenRequest {
    std::string label = "api";
    int64_t days = 90;
};
Result<TokenRequest> token_request_from_json(const json& j);
struct NewUser {
    std::string name, password;
    Role role = Role::kClient;
};
Result<NewUser> new_user_from_json(const json& j);
Result<Accounts::Change> user_change_from_json(const json& j);

// A batch of one machine's results (POST /api/v1/providers/{id}/results): one line of JSON,
// {"results": [{"unit": ID, "size": BYTES, "checksum": SHA-256, "render_seconds": S,
// "cpu_seconds": S, "photon_map": SHA-256, "render_params": {...}}, ...]} (1 to
// kMaxResultBatch; unit, size and checksum required, the others what a single upload's headers
// say), a newline, then each result's bytes in that order. Errors name the result and field; a
// unit twice, or sizes that do not add up to the bytes after the line, refuse the whole body.
constexpr int kMaxResultBatch = 64;
constexpr double kMaxReportedSeconds = 1e7;  // a render of more than ~4 months is a lie
Result<std::vector<UnitUpload>> result_batch_from_body(const std::string& provider_id,
                                                       const std::string& body);

}  // namespace yafrid
