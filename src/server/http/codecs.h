// JSON codecs of the server's own types (projects with their units, providers, the blackboard,
// system figures, requests to the Distributor): the HTTP layer's boundary. The shapes are the
// ones docs/api.yaml describes; the wire types shared with providers are in grid/wire.h.
#pragma once

#include "grid/wire.h"
#include "server/distributor.h"
#include "server/sched/blackboard.h"
#include "server/statistics.h"

namespace yafrid {

json to_json(const ProjectStatus& p);
json to_json(const UnitRecord& u);
json to_json(const ProviderStatus& p);
json to_json(const SystemStats& s);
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

}  // namespace yafrid
