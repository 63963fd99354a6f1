// Names of project and work-unit states, as stored in the database and shown by the API.
#include "server/store/store.h"

#include <algorithm>
#include <cctype>

namespace yafrid {

const char* project_state_name(ProjectState s) {
    switch (s) {
        case ProjectState::kQueued:
            return "queued";
        case ProjectState::kRendering:
            return "rendering";
        case ProjectState::kComposing:
            return "composing";
        case ProjectState::kDone:
            return "done";
        case ProjectState::kFailed:
            return "failed";
        case ProjectState::kCancelled:
            return "cancelled";
        case ProjectState::kQuoted:
            return "quoted";
        case ProjectState::kDeleting:
            return "deleting";
    }
    return "unknown";
}

std::optional<ProjectState> parse_project_state(const std::string& s) {
    for (ProjectState state :
         {ProjectState::kQueued, ProjectState::kRendering, ProjectState::kComposing,
          ProjectState::kDone, ProjectState::kFailed, ProjectState::kCancelled,
          ProjectState::kQuoted, ProjectState::kDeleting}) {
        if (s == project_state_name(state)) return state;
    }
    return std::nullopt;
}

const char* unit_state_name(UnitState s) {
    switch (s) {
        case UnitState::kQueued:
            return "queued";
        case UnitState::kLeased:
            return "leased";
        case UnitState::kDone:
            return "done";
        case UnitState::kFailed:
            return "failed";
    }
    return "unknown";
}

std::optional<UnitState> parse_unit_state(const std::string& s) {
    for (UnitState state :
         {UnitState::kQueued, UnitState::kLeased, UnitState::kDone, UnitState::kFailed}) {
        if (s == unit_state_name(state)) return state;
    }
    return std::nullopt;
}

const char* unit_kind_name(UnitKind k) {
    switch (k) {
        case UnitKind::kAnalysis:
            return "analysis";
        case UnitKind::kPhotons:
            return "photons";
        case UnitKind::kRender:
            break;
    }
    return "render";
}

std::optional<UnitKind> parse_unit_kind(const std::string& s) {
    if (s == "render") return UnitKind::kRender;
    if (s == "analysis") return UnitKind::kAnalysis;
    if (s == "photons") return UnitKind::kPhotons;
    return std::nullopt;
}

const char* scheduling_name(Scheduling s) {
    return s == Scheduling::kAuction ? "auction" : "queue";
}

std::optional<Scheduling> parse_scheduling(const std::string& s) {
    if (s == "queue") return Scheduling::kQueue;
    if (s == "auction") return Scheduling::kAuction;
    return std::nullopt;
}

const char* role_name(Role r) {
    switch (r) {
        case Role::kClient:
            return "client";
        case Role::kProvider:
            return "provider";
        case Role::kAdministrator:
            return "administrator";
    }
    return "unknown";
}

std::optional<Role> parse_role(const std::string& s) {
    for (Role r : {Role::kClient, Role::kProvider, Role::kAdministrator})
        if (s == role_name(r)) return r;
    return std::nullopt;
}

const char* member_state_name(MemberState s) {
    switch (s) {
        case MemberState::kInvited:
            return "invited";
        case MemberState::kRequested:
            return "requested";
        case MemberState::kActive:
            return "active";
    }
    return "unknown";
}

bool is_postgres_uri(const std::string& where) {
    return where.rfind("postgresql://", 0) == 0 || where.rfind("postgres://", 0) == 0;
}

std::string redacted_database(const std::string& where) {
    if (!is_postgres_uri(where)) return where;
    // postgresql://user:password@host/...: the password ends at the last '@' of the authority.
    const size_t start = where.find("://") + 3;
    const size_t end = std::min(where.find('/', start), where.find('?', start));
    const size_t at = where.rfind('@', end == std::string::npos ? where.size() : end);
    std::string out = where;
    if (at != std::string::npos && at > start) {
        const size_t colon = where.find(':', start);
        if (colon != std::string::npos && colon < at) out.replace(colon + 1, at - colon - 1, "***");
    }
    // ...?password=secret as a parameter.
    const size_t p = out.find("password=");
    if (p != std::string::npos && (out[p - 1] == '?' || out[p - 1] == '&')) {
        const size_t e = out.find('&', p);
        out.replace(p + 9, (e == std::string::npos ? out.size() : e) - p - 9, "***");
    }
    return out;
}

Result<std::unique_ptr<Store>> open_store(const std::string& where) {
    if (is_postgres_uri(where)) return open_postgres_store(where);
    // A URI of another engine (or a mistyped one) is not a file name to create.
    const size_t scheme = where.find("://");
    if (scheme != std::string::npos && scheme > 0 &&
        std::all_of(where.begin(), where.begin() + ptrdiff_t(scheme), [](char c) {
            return std::isalnum(static_cast<unsigned char>(c)) || c == '+' || c == '-' || c == '.';
        }))
        return make_error(ErrorCode::kInvalidArgument,
                          "database {}://...: the scheme '{}' is not one yafrid speaks (expected "
                          "postgresql://... or the path of a SQLite file)",
                          where.substr(0, scheme), where.substr(0, scheme));
    return open_sqlite_store(where);
}

}  // namespace yafrid
