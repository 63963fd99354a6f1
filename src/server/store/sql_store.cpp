// The SQL Store, on SQLite or PostgreSQL (sql_db.h): one connection behind a mutex, schema
// migrations at open, and the scheduling primitives (lease, complete, fail) as one transaction
// each.
#include <spdlog/spdlog.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <exception>
#include <iterator>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <unordered_map>
#include <utility>

#include "server/store/sql_db.h"
#include "server/store/store.h"

namespace yafrid {

namespace {

namespace fs = std::filesystem;

// A project's units in figures (migration 13): counts by state and kind, the done units' CPU
// and photon seconds, and the span and cost of its render and analysis units.
#define YAFRID_UNIT_COUNT_COLUMNS_SQL                                                           \
    "ALTER TABLE projects ADD COLUMN n_units BIGINT NOT NULL DEFAULT 0; "                       \
    "ALTER TABLE projects ADD COLUMN n_queued BIGINT NOT NULL DEFAULT 0; "                      \
    "ALTER TABLE projects ADD COLUMN n_leased BIGINT NOT NULL DEFAULT 0; "                      \
    "ALTER TABLE projects ADD COLUMN n_done BIGINT NOT NULL DEFAULT 0; "                        \
    "ALTER TABLE projects ADD COLUMN n_failed BIGINT NOT NULL DEFAULT 0; "                      \
    "ALTER TABLE projects ADD COLUMN n_analysis BIGINT NOT NULL DEFAULT 0; "                    \
    "ALTER TABLE projects ADD COLUMN n_render BIGINT NOT NULL DEFAULT 0; "                      \
    "ALTER TABLE projects ADD COLUMN done_cpu_seconds DOUBLE PRECISION NOT NULL DEFAULT 0; "    \
    "ALTER TABLE projects ADD COLUMN done_photon_seconds DOUBLE PRECISION NOT NULL DEFAULT 0; " \
    "ALTER TABLE projects ADD COLUMN render_first_ms BIGINT NOT NULL DEFAULT 0; "               \
    "ALTER TABLE projects ADD COLUMN render_last_ms BIGINT NOT NULL DEFAULT 0; "                \
    "ALTER TABLE projects ADD COLUMN analysis_ms BIGINT NOT NULL DEFAULT 0; "                   \
    "ALTER TABLE projects ADD COLUMN analysis_cpu_seconds DOUBLE PRECISION NOT NULL DEFAULT 0; "
// The blackboard reads the queued auction units on every change of the queue: by this index, not
// by a walk over every queued unit (a huge project's tens of thousands). The next unit to lease
// walks the open projects in their order (kNextUnitSql).
#define YAFRID_AUCTION_INDEX_SQL                                                                \
    "CREATE INDEX work_units_by_scheduling ON work_units (scheduling, state, project_id, id); " \
    "CREATE INDEX projects_open_by_order ON projects (priority DESC, created_ms ASC) WHERE "    \
    "state IN ('queued', 'rendering'); "
// Adds (S "+") or takes away (S "-") the unit row R ("NEW" or "OLD") from its project's counts.
#define YAFRID_UNIT_DELTA_SQL(R, S)                                                         \
    "n_units = n_units " S                                                                  \
    " 1, "                                                                                  \
    "n_queued = n_queued " S " CASE WHEN " R                                                \
    ".state = 'queued' THEN 1 ELSE 0 END, "                                                 \
    "n_leased = n_leased " S " CASE WHEN " R                                                \
    ".state = 'leased' THEN 1 ELSE 0 END, "                                                 \
    "n_done = n_done " S " CASE WHEN " R                                                    \
    ".state = 'done' THEN 1 ELSE 0 END, "                                                   \
    "n_failed = n_failed " S " CASE WHEN " R                                                \
    ".state = 'failed' THEN 1 ELSE 0 END, "                                                 \
    "n_analysis = n_analysis " S " CASE WHEN " R                                            \
    ".kind = 'analysis' THEN 1 ELSE 0 END, "                                                \
    "n_render = n_render " S " CASE WHEN " R                                                \
    ".kind = 'render' THEN 1 ELSE 0 END, "                                                  \
    "done_cpu_seconds = done_cpu_seconds " S " CASE WHEN " R ".state = 'done' AND " R       \
    ".kind <> 'analysis' THEN " R                                                           \
    ".cpu_seconds ELSE 0 END, "                                                             \
    "done_photon_seconds = done_photon_seconds " S " CASE WHEN " R ".state = 'done' AND " R \
    ".kind = 'photons' THEN " R ".render_seconds ELSE 0 END"
// A unit R that is done widens its project's span (the first lease and the last result of its
// render units, ever) or gives its analysis figures.
#define YAFRID_UNIT_SPAN_SQL(R)                                                                 \
    "render_first_ms = CASE WHEN " R ".state = 'done' AND " R ".kind <> 'analysis' AND " R      \
    ".leased_ms > 0 AND (render_first_ms = 0 OR " R ".leased_ms < render_first_ms) THEN " R     \
    ".leased_ms ELSE render_first_ms END, "                                                     \
    "render_last_ms = CASE WHEN " R ".state = 'done' AND " R ".kind <> 'analysis' AND " R       \
    ".finished_ms > render_last_ms THEN " R                                                     \
    ".finished_ms ELSE render_last_ms END, "                                                    \
    "analysis_ms = CASE WHEN " R ".state = 'done' AND " R ".kind = 'analysis' THEN " R          \
    ".finished_ms - " R                                                                         \
    ".leased_ms ELSE analysis_ms END, "                                                         \
    "analysis_cpu_seconds = CASE WHEN " R ".state = 'done' AND " R ".kind = 'analysis' THEN " R \
    ".cpu_seconds ELSE analysis_cpu_seconds END"
#define YAFRID_UNIT_CHANGED_SQL                                                             \
    "OLD.state <> NEW.state OR OLD.kind <> NEW.kind OR OLD.cpu_seconds <> NEW.cpu_seconds " \
    "OR OLD.render_seconds <> NEW.render_seconds"
// The figures of the units a database has already.
#define YAFRID_UNIT_COUNT_BACKFILL_SQL                                                         \
    "UPDATE projects SET "                                                                     \
    "n_units = (SELECT COUNT(*) FROM work_units u WHERE u.project_id = projects.id), "         \
    "n_queued = (SELECT COUNT(*) FROM work_units u WHERE u.project_id = projects.id AND "      \
    "u.state = 'queued'), "                                                                    \
    "n_leased = (SELECT COUNT(*) FROM work_units u WHERE u.project_id = projects.id AND "      \
    "u.state = 'leased'), "                                                                    \
    "n_done = (SELECT COUNT(*) FROM work_units u WHERE u.project_id = projects.id AND "        \
    "u.state = 'done'), "                                                                      \
    "n_failed = (SELECT COUNT(*) FROM work_units u WHERE u.project_id = projects.id AND "      \
    "u.state = 'failed'), "                                                                    \
    "n_analysis = (SELECT COUNT(*) FROM work_units u WHERE u.project_id = projects.id AND "    \
    "u.kind = 'analysis'), "                                                                   \
    "n_render = (SELECT COUNT(*) FROM work_units u WHERE u.project_id = projects.id AND "      \
    "u.kind = 'render'), "                                                                     \
    "done_cpu_seconds = COALESCE((SELECT SUM(u.cpu_seconds) FROM work_units u WHERE "          \
    "u.project_id = projects.id AND u.state = 'done' AND u.kind <> 'analysis'), 0), "          \
    "done_photon_seconds = COALESCE((SELECT SUM(u.render_seconds) FROM work_units u WHERE "    \
    "u.project_id = projects.id AND u.state = 'done' AND u.kind = 'photons'), 0), "            \
    "render_first_ms = COALESCE((SELECT MIN(u.leased_ms) FROM work_units u WHERE "             \
    "u.project_id = projects.id AND u.state = 'done' AND u.kind <> 'analysis' AND "            \
    "u.leased_ms > 0), 0), "                                                                   \
    "render_last_ms = COALESCE((SELECT MAX(u.finished_ms) FROM work_units u WHERE "            \
    "u.project_id = projects.id AND u.state = 'done' AND u.kind <> 'analysis'), 0), "          \
    "analysis_ms = COALESCE((SELECT MAX(u.finished_ms - u.leased_ms) FROM work_units u WHERE " \
    "u.project_id = projects.id AND u.state = 'done' AND u.kind = 'analysis'), 0), "           \
    "analysis_cpu_seconds = COALESCE((SELECT MAX(u.cpu_seconds) FROM work_units u WHERE "      \
    "u.project_id = projects.id AND u.state = 'done' AND u.kind = 'analysis'), 0);"

// Schema Migrations
// Applied in order at open, each in its own transaction; schema_migrations holds the versions
// applied. Append only: never edit a migration that has shipped. Types are the portable subset
// (INTEGER, BIGINT, TEXT, DOUBLE PRECISION); the PostgreSQL store keeps the same tables and differs
// only where DDL must (AUTOINCREMENT is an identity column there).
constexpr const char* kMigrations[] = {
    // 1: the initial schema.
    R"sql(
CREATE TABLE projects (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    manifest_hash TEXT NOT NULL,
    settings_json TEXT NOT NULL,
    state TEXT NOT NULL,
    priority INTEGER NOT NULL DEFAULT 0,
    created_ms BIGINT NOT NULL,
    updated_ms BIGINT NOT NULL,
    started_ms BIGINT NOT NULL DEFAULT 0,
    finished_ms BIGINT NOT NULL DEFAULT 0,
    error TEXT NOT NULL DEFAULT ''
);
CREATE INDEX projects_by_state ON projects (state);

-- AUTOINCREMENT: ids are never reused after a project is deleted, so a late result for a unit of
-- a deleted project cannot land on a unit of a newer project.
CREATE TABLE work_units (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    project_id TEXT NOT NULL REFERENCES projects (id) ON DELETE CASCADE,
    frame INTEGER NOT NULL,
    region_x0 INTEGER NOT NULL,
    region_y0 INTEGER NOT NULL,
    region_x1 INTEGER NOT NULL,
    region_y1 INTEGER NOT NULL,
    core_x0 INTEGER NOT NULL,
    core_y0 INTEGER NOT NULL,
    core_x1 INTEGER NOT NULL,
    core_y1 INTEGER NOT NULL,
    state TEXT NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0,
    provider_id TEXT NOT NULL DEFAULT '',
    lease TEXT NOT NULL DEFAULT '',
    deadline_ms BIGINT NOT NULL DEFAULT 0,
    result_hash TEXT NOT NULL DEFAULT '',
    render_seconds DOUBLE PRECISION NOT NULL DEFAULT 0,
    cpu_seconds DOUBLE PRECISION NOT NULL DEFAULT 0,
    params_json TEXT NOT NULL DEFAULT '',
    leased_ms BIGINT NOT NULL DEFAULT 0,
    finished_ms BIGINT NOT NULL DEFAULT 0,
    error TEXT NOT NULL DEFAULT ''
);
-- The scheduler's index: the first queued unit of a project is one lookup.
CREATE INDEX work_units_by_state ON work_units (state, project_id, id);
CREATE INDEX work_units_by_project ON work_units (project_id, id);
CREATE INDEX work_units_by_provider ON work_units (provider_id, state);

CREATE TABLE providers (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    token_hash TEXT NOT NULL,
    threads INTEGER NOT NULL DEFAULT 0,
    speed DOUBLE PRECISION NOT NULL DEFAULT 0,
    created_ms BIGINT NOT NULL,
    last_seen_ms BIGINT NOT NULL DEFAULT 0,
    has_left INTEGER NOT NULL DEFAULT 0,
    units_done BIGINT NOT NULL DEFAULT 0,
    units_failed BIGINT NOT NULL DEFAULT 0,
    cpu_seconds DOUBLE PRECISION NOT NULL DEFAULT 0
);

CREATE TABLE unit_failures (
    unit_id BIGINT NOT NULL REFERENCES work_units (id) ON DELETE CASCADE,
    provider_id TEXT NOT NULL,
    error TEXT NOT NULL,
    at_ms BIGINT NOT NULL
);
CREATE INDEX unit_failures_by_unit ON unit_failures (unit_id);
CREATE INDEX unit_failures_by_provider ON unit_failures (provider_id);

CREATE TABLE blocklist (
    project_id TEXT NOT NULL REFERENCES projects (id) ON DELETE CASCADE,
    provider_id TEXT NOT NULL,
    PRIMARY KEY (project_id, provider_id)
);

CREATE TABLE frame_results (
    project_id TEXT NOT NULL REFERENCES projects (id) ON DELETE CASCADE,
    frame INTEGER NOT NULL,
    exr_hash TEXT NOT NULL,
    png_hash TEXT NOT NULL,
    PRIMARY KEY (project_id, frame)
);
)sql",
    // 2: MAgArRO: analysis units, units scheduled by auction, and each unit's estimated work.
    R"sql(
ALTER TABLE work_units ADD COLUMN kind TEXT NOT NULL DEFAULT 'render';
ALTER TABLE work_units ADD COLUMN scheduling TEXT NOT NULL DEFAULT 'queue';
ALTER TABLE work_units ADD COLUMN work DOUBLE PRECISION NOT NULL DEFAULT 0;
)sql",
    // 3: what a provider used, beside what was planned (params_json keeps the plan only).
    R"sql(
ALTER TABLE work_units ADD COLUMN used_json TEXT NOT NULL DEFAULT '';
)sql",
    // 4: accounts (users with a role, their API tokens and web sessions); who owns each project
    // and each provider machine.
    R"sql(
CREATE TABLE users (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    role TEXT NOT NULL,
    password_hash TEXT NOT NULL DEFAULT '',
    disabled INTEGER NOT NULL DEFAULT 0,
    created_ms BIGINT NOT NULL
);
CREATE TABLE api_tokens (
    id TEXT PRIMARY KEY,
    user_id TEXT NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    token_hash TEXT NOT NULL UNIQUE,
    label TEXT NOT NULL DEFAULT '',
    session INTEGER NOT NULL DEFAULT 0,
    csrf_hash TEXT NOT NULL DEFAULT '',
    created_ms BIGINT NOT NULL,
    expires_ms BIGINT NOT NULL
);
CREATE INDEX api_tokens_by_user ON api_tokens (user_id);
ALTER TABLE projects ADD COLUMN owner_id TEXT NOT NULL DEFAULT '';
CREATE INDEX projects_by_owner ON projects (owner_id);
ALTER TABLE providers ADD COLUMN owner_id TEXT NOT NULL DEFAULT '';
)sql",
    // 5: every provider a unit was ever leased to (a late result from an earlier holder is
    // accepted, a result from anyone else is not).
    R"sql(
CREATE TABLE unit_leases (
    unit_id BIGINT NOT NULL REFERENCES work_units (id) ON DELETE CASCADE,
    provider_id TEXT NOT NULL,
    leased_ms BIGINT NOT NULL,
    PRIMARY KEY (unit_id, provider_id)
);
INSERT INTO unit_leases (unit_id, provider_id, leased_ms)
    SELECT id, provider_id, leased_ms FROM work_units WHERE provider_id <> '';
)sql",
    // 6: exact validation. Each result a provider delivered; how many agreeing results a unit
    // needs (1: none asked for); each provider's engine build, its agreements and disagreements,
    // and whether it is blocklisted everywhere for a wrong result.
    R"sql(
CREATE TABLE unit_results (
    unit_id BIGINT NOT NULL REFERENCES work_units (id) ON DELETE CASCADE,
    provider_id TEXT NOT NULL,
    result_hash TEXT NOT NULL,
    render_seconds DOUBLE PRECISION NOT NULL DEFAULT 0,
    cpu_seconds DOUBLE PRECISION NOT NULL DEFAULT 0,
    used_json TEXT NOT NULL DEFAULT '',
    at_ms BIGINT NOT NULL,
    PRIMARY KEY (unit_id, provider_id)
);
CREATE INDEX unit_results_by_provider ON unit_results (provider_id);
ALTER TABLE work_units ADD COLUMN copies INTEGER NOT NULL DEFAULT 1;
ALTER TABLE providers ADD COLUMN build TEXT NOT NULL DEFAULT '';
ALTER TABLE providers ADD COLUMN agreed BIGINT NOT NULL DEFAULT 0;
ALTER TABLE providers ADD COLUMN disagreed BIGINT NOT NULL DEFAULT 0;
ALTER TABLE providers ADD COLUMN blocked INTEGER NOT NULL DEFAULT 0;
CREATE TABLE validation_events (
    at_ms BIGINT NOT NULL,
    unit_id BIGINT NOT NULL,
    provider_id TEXT NOT NULL,
    outcome TEXT NOT NULL
);
)sql",
    // 7: render groups: a group's projects go only to the machines of its provider members; a
    // provider account may decline public projects.
    R"sql(
CREATE TABLE render_groups (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    owner_id TEXT NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    created_ms BIGINT NOT NULL
);
CREATE TABLE group_members (
    group_id TEXT NOT NULL REFERENCES render_groups (id) ON DELETE CASCADE,
    user_id TEXT NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    state TEXT NOT NULL,
    PRIMARY KEY (group_id, user_id)
);
CREATE INDEX group_members_by_user ON group_members (user_id, state);
ALTER TABLE projects ADD COLUMN group_id TEXT NOT NULL DEFAULT '';
ALTER TABLE users ADD COLUMN public_work INTEGER NOT NULL DEFAULT 1;
)sql",
    // 8: results compared by an agreement key where they are not bit-reproducible (MAgArRO's
    // analysis: the exact channels' hash and the class of the measured times); '' is the hash.
    R"sql(
ALTER TABLE unit_results ADD COLUMN agreement TEXT NOT NULL DEFAULT '';
)sql",
    // 9: the system's figures over time (Statistics samples them; the web interface charts them).
    R"sql(
CREATE TABLE stats_samples (
    t_ms INTEGER PRIMARY KEY,
    providers_online INTEGER NOT NULL, providers_busy INTEGER NOT NULL,
    projects_queued INTEGER NOT NULL, projects_rendering INTEGER NOT NULL,
    units_queued INTEGER NOT NULL, units_leased INTEGER NOT NULL,
    units_done INTEGER NOT NULL, lease_expiries INTEGER NOT NULL,
    validation_failures INTEGER NOT NULL
);
)sql",
    // 10: units by their finish time (the statistics count each interval's; a machine's history).
    R"sql(
CREATE INDEX work_units_by_finish ON work_units (state, finished_ms);
)sql",
    // 11: photon units: a render unit waits for its frame's (found by project, kind and frame).
    R"sql(
CREATE INDEX work_units_by_kind ON work_units (project_id, kind, frame, state);
)sql",
    // 12: a huge project's tile units are added in batches after it is made; these are the ones
    // not added yet.
    R"sql(
ALTER TABLE projects ADD COLUMN units_pending BIGINT NOT NULL DEFAULT 0;
)sql",
    // 13: each project's units in figures, kept by triggers on every change and delete of a
    // unit, so that a listing reads one row a project whatever its number of units. Inserts
    // count themselves, one update a statement (SqlStore::insert_units): a trigger a row made
    // a huge project's batches four times slower. (SQLite's triggers here; PostgreSQL's in
    // kPostgresUnitCounts.)
    YAFRID_UNIT_COUNT_COLUMNS_SQL YAFRID_AUCTION_INDEX_SQL
    "CREATE TRIGGER work_units_counted_update AFTER UPDATE OF state, kind, cpu_seconds, "
    "render_seconds ON work_units WHEN " YAFRID_UNIT_CHANGED_SQL " BEGIN "
    "UPDATE projects SET " YAFRID_UNIT_DELTA_SQL("OLD", "-") " WHERE id = OLD.project_id; "
    "UPDATE projects SET " YAFRID_UNIT_DELTA_SQL("NEW", "+") ", " YAFRID_UNIT_SPAN_SQL("NEW")
    " WHERE id = NEW.project_id; END; "
    "CREATE TRIGGER work_units_counted_delete AFTER DELETE ON work_units BEGIN "
    "UPDATE projects SET " YAFRID_UNIT_DELTA_SQL("OLD", "-") " WHERE id = OLD.project_id; END; "
    YAFRID_UNIT_COUNT_BACKFILL_SQL,
    // 14: the pixel filter is splatted by default now (settings.pixel_filter). Projects made
    // before were rendered with it importance-sampled, and their remaining units, validation
    // copies and re-renders must be too. (PostgreSQL: kPostgresPixelFilter.)
    R"sql(
UPDATE projects SET settings_json = json_set(settings_json, '$.pixel_filter', 'importance')
WHERE json_extract(settings_json, '$.pixel_filter') IS NULL;
)sql",
    // 15: splatted tiles hand in edge sums by default now (settings.edge_sums). Projects made
    // before have tiles that traced the ring around them and handed in pixels only, which their
    // remaining units, validation copies and re-renders must match. (PostgreSQL:
    // kPostgresEdgeSums.)
    R"sql(
UPDATE projects SET settings_json = json_set(settings_json, '$.edge_sums', json('false'))
WHERE json_extract(settings_json, '$.edge_sums') IS NULL;
)sql",
};

// Migration 13 on PostgreSQL: its triggers call a function.
constexpr int kUnitCountsMigration = 13;
const char* const kPostgresUnitCounts =
    YAFRID_UNIT_COUNT_COLUMNS_SQL YAFRID_AUCTION_INDEX_SQL
    "CREATE FUNCTION yafrid_count_units() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
    "IF TG_OP <> 'INSERT' THEN UPDATE projects SET " YAFRID_UNIT_DELTA_SQL("OLD", "-")
    " WHERE id = OLD.project_id; END IF; "
    "IF TG_OP <> 'DELETE' THEN UPDATE projects SET " YAFRID_UNIT_DELTA_SQL("NEW", "+")
    ", " YAFRID_UNIT_SPAN_SQL("NEW") " WHERE id = NEW.project_id; END IF; "
    "RETURN NULL; END $$; "
    "CREATE TRIGGER work_units_counted AFTER DELETE ON work_units FOR EACH ROW "
    "EXECUTE FUNCTION yafrid_count_units(); "
    "CREATE TRIGGER work_units_counted_update AFTER UPDATE OF state, kind, cpu_seconds, "
    "render_seconds ON work_units FOR EACH ROW WHEN (" YAFRID_UNIT_CHANGED_SQL ") "
    "EXECUTE FUNCTION yafrid_count_units(); "
    // A lease or a result leaves a dead row version and dead index entries behind; the next
    // lease's walk to the first queued unit steps over them until a vacuum removes them. Vacuum
    // and analyze these tables after a few thousand changes, not a fifth of the table.
    "ALTER TABLE work_units SET (autovacuum_vacuum_scale_factor = 0, "
    "autovacuum_vacuum_threshold = 2000, autovacuum_analyze_scale_factor = 0, "
    "autovacuum_analyze_threshold = 2000, autovacuum_vacuum_cost_delay = 0); "
    "ALTER TABLE projects SET (autovacuum_vacuum_scale_factor = 0, "
    "autovacuum_vacuum_threshold = 500, autovacuum_analyze_scale_factor = 0, "
    "autovacuum_analyze_threshold = 50, autovacuum_vacuum_cost_delay = 0); "
    YAFRID_UNIT_COUNT_BACKFILL_SQL;

// Migration 14 on PostgreSQL, where the settings are read as jsonb.
constexpr int kPixelFilterMigration = 14;
const char* const kPostgresPixelFilter = R"sql(
UPDATE projects
SET settings_json = (settings_json::jsonb || '{"pixel_filter": "importance"}'::jsonb)::text
WHERE settings_json::jsonb -> 'pixel_filter' IS NULL;
)sql";

// Migration 15 on PostgreSQL.
constexpr int kEdgeSumsMigration = 15;
const char* const kPostgresEdgeSums = R"sql(
UPDATE projects
SET settings_json = (settings_json::jsonb || '{"edge_sums": false}'::jsonb)::text
WHERE settings_json::jsonb -> 'edge_sums' IS NULL;
)sql";

// A render unit `u` of a frame with a photon unit is taken only once that unit is done.
#define YAFRID_PHOTONS_READY_SQL(u)                               \
    " (" u                                                        \
    ".kind <> 'render' OR NOT EXISTS (SELECT 1 FROM work_units g" \
    "   WHERE g.project_id = " u                                  \
    ".project_id AND g.kind = 'photons'"                          \
    "     AND g.frame = " u ".frame AND g.state <> 'done'))"

// Column Lists (in the order the read_* functions expect)
#define YAFRID_PROJECT_COLUMNS                                                          \
    "id, name, manifest_hash, settings_json, state, priority, created_ms, updated_ms, " \
    "started_ms, finished_ms, error, owner_id, group_id, units_pending"
#define YAFRID_UNIT_DATA_COLUMNS                                                                  \
    "project_id, frame, region_x0, region_y0, region_x1, region_y1, core_x0, core_y0, "           \
    "core_x1, core_y1, state, attempts, provider_id, lease, deadline_ms, result_hash, "           \
    "render_seconds, cpu_seconds, params_json, leased_ms, finished_ms, error, kind, scheduling, " \
    "work, used_json"
#define YAFRID_UNIT_COLUMNS "id, " YAFRID_UNIT_DATA_COLUMNS
#define YAFRID_PROVIDER_COLUMNS                                                  \
    "id, name, token_hash, threads, speed, created_ms, last_seen_ms, has_left, " \
    "units_done, units_failed, cpu_seconds, owner_id, build, agreed, disagreed, blocked"
#define YAFRID_USER_COLUMNS "id, name, role, password_hash, disabled, created_ms, public_work"
#define YAFRID_TOKEN_COLUMNS \
    "id, user_id, token_hash, label, session, csrf_hash, created_ms, expires_ms"

// The queued unit to lease next. Per eligible project, the first queued unit is one index lookup,
// so a lease costs O(active projects), not a sort of every queued unit. Ordering by the project's
// first unit id last gives the same order as priority DESC, created_ms, unit id over all units.
// Whether the provider (the parameter `provider`) may take work of project p: not blocked, not on
// the project's blocklist, and, for a group's project, a machine of a provider member of the group;
// for a public one, of an account that takes public work (machines of no account: from before
// accounts). WorkScope (store.h) states the same rule for the auctions.
#define YAFRID_MAY_TAKE_SQL(provider)                                                         \
    " NOT EXISTS (SELECT 1 FROM providers q WHERE q.id = " provider                           \
    " AND q.blocked = 1)"                                                                     \
    " AND NOT EXISTS (SELECT 1 FROM blocklist b"                                              \
    "                 WHERE b.project_id = p.id AND b.provider_id = " provider                \
    ")"                                                                                       \
    " AND (CASE WHEN p.group_id = ''"                                                         \
    "           THEN NOT EXISTS (SELECT 1 FROM providers q JOIN users o ON o.id = q.owner_id" \
    "                             WHERE q.id = " provider                                     \
    " AND o.public_work = 0)"                                                                 \
    "           ELSE EXISTS (SELECT 1 FROM providers q JOIN group_members m"                  \
    "                            ON m.user_id = q.owner_id"                                   \
    "                         WHERE q.id = " provider                                         \
    " AND m.group_id = p.group_id"                                                            \
    "                           AND m.state = 'active')"                                      \
    "      END)"

// The first queued unit (by id) a provider may take of a project `p`.
#define YAFRID_FIRST_UNIT_SQL \
    "(SELECT u.id FROM work_units u WHERE u.state = 'queued' AND u.project_id = p.id"          \
    "   AND u.scheduling = 'queue' AND " YAFRID_PHOTONS_READY_SQL("u")                         \
    /* a validation copy goes to a provider that has not rendered the unit, of the same */    \
    /* engine build as those that have */                                                     \
    "   AND NOT EXISTS (SELECT 1 FROM unit_results r WHERE r.unit_id = u.id"                   \
    "                    AND r.provider_id = ?1)"                                               \
    "   AND NOT EXISTS (SELECT 1 FROM unit_results r JOIN providers q ON q.id = r.provider_id" \
    "                    WHERE r.unit_id = u.id AND q.build <> ?2)"                             \
    /* ORDER BY ... LIMIT 1, not MIN(): PostgreSQL then walks the index in id order and */     \
    /* stops at the first unit that passes (MIN evaluated the filters of every queued unit: */ \
    /* 68 ms a lease with 4,096 queued) */                                                     \
    " ORDER BY u.id LIMIT 1)"

// The unit to lease: the first one of the first project (priority, then age, then the unit's
// id) that has one for this provider. The open projects are walked in that order by an index
// and the walk stops at the first with a unit (SQLite sorts only the projects of one priority
// and age; PostgreSQL chooses by its statistics): where every open project's first unit was
// computed before sorting, a lease cost 0.3 ms with 60 projects open.
constexpr const char* kNextUnitSql =
    "SELECT p.id, " YAFRID_FIRST_UNIT_SQL
    " AS unit_id FROM projects p INDEXED BY projects_open_by_order"
    " WHERE p.state IN ('queued', 'rendering') AND " YAFRID_MAY_TAKE_SQL(
        "?1") " AND " YAFRID_FIRST_UNIT_SQL
              " IS NOT NULL"
              " ORDER BY p.priority DESC, p.created_ms ASC, unit_id ASC LIMIT 1";

Error store_error(ErrorCode code, std::string_view op, std::string_view message) {
    return make_error(code, "store: {}: {}", op, message);
}

// Row Readers
Result<ProjectRecord> read_project(const SqlRow& s) {
    ProjectRecord p;
    p.id = column_text(s, 0);
    p.name = column_text(s, 1);
    p.manifest_hash = column_text(s, 2);
    p.settings_json = column_text(s, 3);
    std::string state = column_text(s, 4);
    std::optional<ProjectState> parsed = parse_project_state(state);
    if (!parsed) {
        return make_error(ErrorCode::kInternal, "project {} has the unknown state '{}'", p.id,
                          state);
    }
    p.state = *parsed;
    p.priority = column_int(s, 5);
    p.created_ms = column_int64(s, 6);
    p.updated_ms = column_int64(s, 7);
    p.started_ms = column_int64(s, 8);
    p.finished_ms = column_int64(s, 9);
    p.error = column_text(s, 10);
    p.owner_id = column_text(s, 11);
    p.group_id = column_text(s, 12);
    p.units_pending = column_int64(s, 13);
    return p;
}

Result<UnitRecord> read_unit(const SqlRow& s) {
    UnitRecord u;
    u.id = column_int64(s, 0);
    u.project_id = column_text(s, 1);
    u.frame = column_int(s, 2);
    u.region = Region{column_int(s, 3), column_int(s, 4), column_int(s, 5), column_int(s, 6)};
    u.core = Region{column_int(s, 7), column_int(s, 8), column_int(s, 9), column_int(s, 10)};
    std::string state = column_text(s, 11);
    std::optional<UnitState> parsed = parse_unit_state(state);
    if (!parsed) {
        return make_error(ErrorCode::kInternal, "work unit {} has the unknown state '{}'", u.id,
                          state);
    }
    u.state = *parsed;
    u.attempts = column_int(s, 12);
    u.provider_id = column_text(s, 13);
    u.lease = column_text(s, 14);
    u.deadline_ms = column_int64(s, 15);
    u.result_hash = column_text(s, 16);
    u.render_seconds = column_double(s, 17);
    u.cpu_seconds = column_double(s, 18);
    std::string planned = column_text(s, 19);
    u.leased_ms = column_int64(s, 20);
    u.finished_ms = column_int64(s, 21);
    u.error = column_text(s, 22);
    std::string kind = column_text(s, 23), scheduling = column_text(s, 24);
    std::optional<UnitKind> k = parse_unit_kind(kind);
    std::optional<Scheduling> sch = parse_scheduling(scheduling);
    if (!k || !sch) {
        return make_error(ErrorCode::kInternal,
                          "work unit {} has the unknown kind '{}' or scheduling '{}'", u.id, kind,
                          scheduling);
    }
    u.kind = *k;
    u.scheduling = *sch;
    u.work = column_double(s, 25);
    // Both are written by this store from the wire codecs; a row that does not decode is damage.
    auto params =
        unit_params_from_json(json::parse(planned.empty() ? "{}" : planned, nullptr, false),
                              fmt::format("work unit {} params", u.id));
    if (!params.ok()) return make_error(ErrorCode::kInternal, "{}", params.error().message);
    u.params = *params;
    std::string used = column_text(s, 26);
    if (!used.empty()) {
        auto p = used_params_from_json(json::parse(used, nullptr, false),
                                       fmt::format("work unit {} used params", u.id));
        if (!p.ok()) return make_error(ErrorCode::kInternal, "{}", p.error().message);
        u.used = *p;
    }
    return u;
}

ProviderRecord read_provider(const SqlRow& s) {
    ProviderRecord p;
    p.id = column_text(s, 0);
    p.name = column_text(s, 1);
    p.token_hash = column_text(s, 2);
    p.threads = column_int(s, 3);
    p.speed = column_double(s, 4);
    p.created_ms = column_int64(s, 5);
    p.last_seen_ms = column_int64(s, 6);
    p.left = column_int(s, 7) != 0;
    p.units_done = column_int64(s, 8);
    p.units_failed = column_int64(s, 9);
    p.cpu_seconds = column_double(s, 10);
    p.owner_id = column_text(s, 11);
    p.build = column_text(s, 12);
    p.agreed = column_int64(s, 13);
    p.disagreed = column_int64(s, 14);
    p.blocked = column_int(s, 15) != 0;
    return p;
}

Result<UserRecord> read_user(const SqlRow& s) {
    UserRecord u;
    u.id = column_text(s, 0);
    u.name = column_text(s, 1);
    std::string role = column_text(s, 2);
    std::optional<Role> r = parse_role(role);
    if (!r)
        return make_error(ErrorCode::kInternal, "user {} has the unknown role '{}'", u.id, role);
    u.role = *r;
    u.password_hash = column_text(s, 3);
    u.disabled = column_int(s, 4) != 0;
    u.created_ms = column_int64(s, 5);
    u.public_work = column_int(s, 6) != 0;
    return u;
}

TokenRecord read_token(const SqlRow& s) {
    TokenRecord t;
    t.id = column_text(s, 0);
    t.user_id = column_text(s, 1);
    t.token_hash = column_text(s, 2);
    t.label = column_text(s, 3);
    t.session = column_int(s, 4) != 0;
    t.csrf_hash = column_text(s, 5);
    t.created_ms = column_int64(s, 6);
    t.expires_ms = column_int64(s, 7);
    return t;
}

class SqlStore final : public Store {
  public:
    static Result<std::unique_ptr<Store>> open(std::unique_ptr<SqlDb> db, const std::string& what);

    // Set once, before the store is shared between threads (the server's composition root).
    void observe_latency(std::function<void(std::string_view, double)> f) override {
        observer_ = std::move(f);
    }

    void on_external_change(std::function<void()> f) override {
        {
            std::lock_guard lock(callback_mu_);
            callback_ = std::move(f);
            if (!callback_ || listening_) return;
            listening_ = true;
        }
        std::lock_guard lock(mu_);
        Status st = db_->listen([this] {
            std::lock_guard lock(callback_mu_);  // so that clearing it waits for a call under way
            if (callback_) callback_();
        });
        if (!st.ok())
            spdlog::warn("{}: this server will not hear of the other servers' changes at once",
                         st.error().message);
    }

    Status batch(const std::function<Status()>& body) override;

    StoreHealth health() override {
        std::lock_guard lock(mu_);
        StoreHealth h;
        h.engine = db_->engine();
        Status answered = db_->ping("health");
        h.ok = answered.ok();
        if (!answered.ok()) h.error = answered.error().message;
        h.reconnects = db_->reconnects();
        return h;
    }

    Status create_project(const ProjectRecord& project,
                          const std::vector<UnitRecord>& units) override;
    Result<std::optional<ProjectRecord>> get_project(const std::string& id) override;
    Result<std::vector<ProjectRecord>> list_projects() override;
    Result<std::vector<ProjectRecord>> open_deadline_projects() override;
    Result<std::vector<ProjectRecord>> list_projects_page(const ProjectQuery& q) override;
    Result<UnitSummary> unit_summary(const std::string& project_id) override;
    Result<int64_t> add_pending_units(const std::string& project_id, int64_t pending,
                                      const std::vector<UnitRecord>& units,
                                      int64_t now_ms) override;
    Result<std::vector<std::string>> projects_with_pending_units() override;
    Result<bool> set_project_state(const std::string& id, ProjectState state,
                                   const std::string& error, int64_t now_ms) override;
    Result<bool> cancel_project(const std::string& id, int64_t now_ms, bool queued_later) override;
    Result<bool> fail_queued_units(const std::string& id, int64_t now_ms, int limit) override;
    Result<std::vector<std::string>> final_projects_with_queued_units() override;
    Result<bool> delete_project(const std::string& id) override;
    Result<bool> start_deleting_project(const std::string& id, int64_t now_ms) override;
    Result<bool> delete_project_batch(const std::string& id, int limit) override;
    Result<std::vector<std::string>> projects_being_deleted() override;
    Status set_frame_result(const std::string& project_id, const FrameResult& r) override;
    Result<std::vector<FrameResult>> frame_results(const std::string& project_id) override;
    Result<std::vector<std::string>> projects_to_compose() override;

    Result<std::vector<UnitRecord>> list_units(const std::string& project_id) override;
    Result<std::vector<UnitRecord>> list_units_page(const std::string& project_id, int64_t after_id,
                                                    int limit) override;
    Result<std::optional<UnitRecord>> get_unit(int64_t id) override;
    Result<std::vector<UnitRecord>> lease_next_units(const std::string& provider_id,
                                                     const std::vector<std::string>& leases,
                                                     int64_t now_ms, int64_t lease_ms) override;
    Result<std::optional<UnitRecord>> lease_next_unit(const std::string& provider_id,
                                                      const std::string& lease, int64_t now_ms,
                                                      int64_t lease_ms) override;
    Result<std::optional<UnitRecord>> lease_unit(int64_t unit_id, const std::string& provider_id,
                                                 const std::string& lease, int64_t now_ms,
                                                 int64_t lease_ms) override;
    Result<std::vector<UnitRecord>> queued_auction_units() override;
    Result<std::vector<int64_t>> unplanned_analyses() override;
    Result<std::optional<UnitRecord>> photon_unit(const std::string& project_id,
                                                  int frame) override;
    Result<bool> is_blocklisted(const std::string& project_id,
                                const std::string& provider_id) override;
    Status add_units(const std::string& project_id, const std::vector<UnitRecord>& units,
                     const std::string& settings_json, int64_t now_ms) override;
    Result<int> replan_units(const std::string& project_id, const std::vector<UnitRecord>& units,
                             const std::string& settings_json, int64_t now_ms) override;
    Result<bool> renew_lease(int64_t unit_id, const std::string& lease,
                             int64_t deadline_ms) override;
    Result<bool> release_lease(int64_t unit_id, const std::string& lease) override;
    Result<std::vector<std::pair<std::string, std::string>>> blocklist() override;
    Result<int> expire_leases(int64_t now_ms) override;
    Result<CompleteResult> complete_unit(int64_t unit_id, const std::string& provider_id,
                                         const std::string& result_hash, const RenderReport& report,
                                         int64_t now_ms, int copies,
                                         const std::string& agreement) override;
    Result<std::vector<UnitResult>> unit_results(int64_t unit_id) override;
    Result<std::vector<std::string>> settle_waiting_units(int64_t before_ms,
                                                          int64_t now_ms) override;
    Result<std::pair<int64_t, int64_t>> validation_counts() override;
    Result<std::pair<int64_t, int64_t>> open_work_of(const std::string& owner_id) override;
    Result<int> requeue_units(const std::string& project_id, const std::vector<int64_t>& unit_ids,
                              int64_t now_ms) override;
    Result<BlobReferences> blob_references() override;
    Result<FailOutcome> fail_unit(int64_t unit_id, const std::string& provider_id,
                                  const std::string& lease, const std::string& error,
                                  const FailurePolicy& policy, int64_t now_ms) override;
    Result<int> release_provider_units(const std::string& provider_id) override;
    Result<bool> was_leased_to(int64_t unit_id, const std::string& provider_id) override;

    Status create_provider(const ProviderRecord& p) override;
    Result<std::optional<ProviderRecord>> get_provider(const std::string& id) override;
    Result<std::vector<ProviderRecord>> list_providers() override;
    Result<std::vector<ProviderListing>> list_providers_page(const std::string& owner_id,
                                                             const std::string& after,
                                                             int limit) override;
    Result<bool> touch_provider(const std::string& id, int64_t now_ms, double speed) override;
    Result<bool> set_provider_left(const std::string& id, bool left) override;
    Result<std::optional<int64_t>> leased_unit_of(const std::string& provider_id) override;
    Result<int> blocked_machines_of(const std::string& owner_id) override;
    Result<bool> unblock_provider(const std::string& id) override;
    Result<WorkScope> work_scope_of(const std::string& provider_id) override;

    Status create_group(const GroupRecord& g) override;
    Result<std::optional<GroupRecord>> get_group(const std::string& id) override;
    Result<std::vector<GroupRecord>> groups_of(const std::string& user_id) override;
    Result<std::vector<GroupMember>> members(const std::string& group_id) override;
    Status set_member(const std::string& group_id, const std::string& user_id,
                      MemberState state) override;
    Result<bool> remove_member(const std::string& group_id, const std::string& user_id) override;
    Result<std::optional<MemberState>> membership(const std::string& group_id,
                                                  const std::string& user_id) override;
    Status create_user(const UserRecord& u) override;
    Result<std::optional<UserRecord>> get_user(const std::string& id) override;
    Result<std::optional<UserRecord>> find_user(const std::string& name) override;
    Result<std::vector<UserRecord>> list_users() override;
    Result<bool> update_user(const UserRecord& u) override;
    Result<bool> change_password_hash(const std::string& user_id, const std::string& old_hash,
                                      const std::string& new_hash,
                                      const std::string& keep_token_id) override;
    Status create_token(const TokenRecord& t) override;
    Result<std::optional<TokenRecord>> find_token(const std::string& token_hash) override;
    Result<std::vector<TokenRecord>> list_tokens(const std::string& user_id) override;
    Result<bool> delete_token(const std::string& user_id, const std::string& token_id) override;
    Result<int> delete_user_tokens(const std::string& user_id) override;
    Result<int> delete_expired_tokens(int64_t now_ms) override;

    Result<SystemStats> system_stats(int64_t now_ms, int64_t online_window_ms) override;
    Result<int64_t> units_done_between(int64_t from_ms, int64_t to_ms) override;
    Status add_stats_sample(const StatsSample& sample, int64_t keep_since_ms) override;
    Result<std::vector<MachineBucket>> machine_history(const std::string& provider_id,
                                                       int64_t since_ms,
                                                       int64_t bucket_ms) override;
    Result<std::vector<StatsSample>> stats_samples(int64_t since_ms, int limit) override;

  private:
    explicit SqlStore(std::unique_ptr<SqlDb> db) : db_(std::move(db)) {}

    // Database Helpers (all called with mu_ held)
    // Runs a statement; returns the number of rows it changed.
    template <typename... Args>
    Result<int> exec(std::string_view op, const char* sql, const Args&... args);
    // Runs a query and calls on_row(row) for each row (on_row returns void or Status).
    template <typename F, typename... Args>
    Status query(std::string_view op, const char* sql, F&& on_row, const Args&... args);
    // Runs a query of YAFRID_PROJECT_COLUMNS and appends its projects to *out.
    template <typename... Args>
    Status query_projects(std::string_view op, const char* sql, std::vector<ProjectRecord>* out,
                          const Args&... args) {
        return query(
            op, sql,
            [&](const SqlRow& s) -> Status {
                Result<ProjectRecord> p = read_project(s);
                if (!p.ok()) return p.error();
                out->push_back(std::move(*p));
                return Status();
            },
            args...);
    }
    // Constant SQL without parameters (transaction control, migrations).
    Status exec_script(std::string_view op, const char* sql) { return db_->exec_script(op, sql); }
    void rollback_if_open() { db_->rollback_if_open(); }
    Status migrate(std::string_view op);
    Result<std::optional<UnitRecord>> read_unit_by_id(std::string_view op, int64_t id);
    // Where a page of a listing by (created_ms, id) starts: the created_ms of the row `after`
    // that `sql` reads (-1 when `after` is empty: the first page); kNotFound with `missing`
    // (a format with {} for the id) when there is no such row.
    Result<int64_t> page_start(std::string_view op, const char* sql, const std::string& after,
                               const char* missing);
    // Marks the unit done with the result of `provider_id` (from unit_results) and, if that was
    // the project's last unit, moves the project to composing: true then.
    Result<bool> finish_unit_locked(std::string_view op, int64_t unit_id,
                                    const std::string& project_id, const std::string& provider_id,
                                    int64_t now_ms);
    // A provider found wrong: blocklisted everywhere, and its results no one else confirmed are
    // reset (the units queued again, their projects back to rendering).
    Status convict_locked(std::string_view op, const std::string& provider_id, int64_t now_ms,
                          CompleteResult* out);
    // Replaces the settings of a project that is queued or rendering (kNotFound otherwise).
    Status set_open_settings(std::string_view op, const std::string& project_id,
                             const std::string& settings_json, int64_t now_ms);
    Status insert_units(std::string_view op, const std::string& project_id,
                        const std::vector<UnitRecord>& units);
    // Fails a project's leased units (inside a transaction): cancelled or being deleted.
    Status fail_leased_units_locked(std::string_view op, const std::string& project_id,
                                    int64_t now_ms);
    // Marks a queued unit leased and its project rendering (inside a transaction).
    Result<std::optional<UnitRecord>> lease_locked(std::string_view op, int64_t unit_id,
                                                   const std::string& project_id,
                                                   const std::string& provider_id,
                                                   const std::string& lease, int64_t now_ms,
                                                   int64_t lease_ms);

    // Tells the other servers on the database (SqlDb::notify) that a write outside a
    // transaction changed what they show or hand out: when `r` says something changed.
    template <typename R>
    R announce(std::string_view op, R r) {
        bool changed = r.ok();
        if constexpr (!std::is_same_v<R, Status>) changed = changed && *r;
        if (changed) {
            std::lock_guard lock(mu_);
            db_->notify(op);
        }
        return r;
    }
    // Serializes callers and turns any exception into an Error.
    template <typename F>
    auto locked(std::string_view op, F&& body) -> decltype(body());
    // locked() plus BEGIN IMMEDIATE ... COMMIT around body; rolls back if body fails. IMMEDIATE
    // takes the write lock up front, so a read-modify-write never meets a conflicting writer
    // between its read and its write.
    template <typename F>
    auto transaction(std::string_view op, F&& body) -> decltype(body());
    template <typename F>
    auto in_transaction(std::string_view op, F&& body) -> decltype(body());

    std::unique_ptr<SqlDb> db_;
    std::recursive_mutex mu_;  // recursive: a batch's body calls the store again
    bool in_batch_ = false;    // a batch's transaction is open (guarded by mu_)
    std::mutex callback_mu_;   // guards callback_ and listening_
    std::function<void()> callback_;
    bool listening_ = false;
    std::function<void(std::string_view, double)> observer_;
};

// SqlStore Database Helpers
namespace detail {
template <typename T>
SqlValue sql_value(const T& value) {
    if constexpr (std::is_same_v<T, bool>) {
        return int64_t(value ? 1 : 0);
    } else if constexpr (std::is_integral_v<T>) {
        return static_cast<int64_t>(value);
    } else if constexpr (std::is_floating_point_v<T>) {
        return static_cast<double>(value);
    } else {
        return std::string_view(value);
    }
}
}  // namespace detail

template <typename... Args>
Result<int> SqlStore::exec(std::string_view op, const char* sql, const Args&... args) {
    const std::array<SqlValue, sizeof...(Args)> values{detail::sql_value(args)...};
    Result<int64_t> changed = db_->run(op, sql, values, {});
    if (!changed.ok()) return changed.error();
    return int(*changed);
}

template <typename F, typename... Args>
Status SqlStore::query(std::string_view op, const char* sql, F&& on_row, const Args&... args) {
    const std::array<SqlValue, sizeof...(Args)> values{detail::sql_value(args)...};
    SqlRowFn each = [&](const SqlRow& row) -> Status {
        if constexpr (std::is_void_v<decltype(on_row(row))>) {
            on_row(row);
            return Status();
        } else {
            return on_row(row);
        }
    };
    Result<int64_t> done = db_->run(op, sql, values, each);
    if (!done.ok()) return done.error();
    return Status();
}

template <typename F>
auto SqlStore::locked(std::string_view op, F&& body) -> decltype(body()) {
    const auto start = std::chrono::steady_clock::now();
    auto result = [&]() -> decltype(body()) {
        std::unique_lock lock(mu_, std::defer_lock);
        try {
            lock.lock();
            return body();
        } catch (const std::exception& e) {
            if (lock.owns_lock()) rollback_if_open();
            return store_error(ErrorCode::kInternal, op, e.what());
        }
    }();
    if (observer_)
        observer_(op,
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    return result;
}

template <typename F>
auto SqlStore::in_transaction(std::string_view op, F&& body) -> decltype(body()) {
    if (in_batch_) {
        // A savepoint of the batch's transaction: undone alone if the body fails.
        YAFRID_TRY(db_->exec_script(op, "SAVEPOINT call"));
        auto result = body();
        if (!result.ok()) {
            Status undone = db_->exec_script(op, "ROLLBACK TO SAVEPOINT call");
            if (!undone.ok()) return undone.error();  // the batch then fails as a whole
        }
        YAFRID_TRY(db_->exec_script(op, "RELEASE SAVEPOINT call"));
        return result;
    }
    YAFRID_TRY(db_->begin(op));
    auto result = body();
    if (!result.ok()) {
        rollback_if_open();
        return result;
    }
    Status committed = db_->commit(op);
    if (!committed.ok()) {
        rollback_if_open();
        return committed.error();
    }
    return result;
}

template <typename F>
auto SqlStore::transaction(std::string_view op, F&& body) -> decltype(body()) {
    return locked(op, [&] { return in_transaction(op, body); });
}

Status SqlStore::batch(const std::function<Status()>& body) {
    // in_transaction's transaction; the calls in `body` see in_batch_ and make savepoints.
    return transaction("batch", [&]() -> Status {
        if (in_batch_) return body();  // a batch in a batch: in a savepoint of the outer one
        in_batch_ = true;
        struct Ended {
            bool& flag;
            ~Ended() { flag = false; }  // before the commit, and also when body throws
        } ended{in_batch_};
        return body();
    });
}

Result<std::optional<UnitRecord>> SqlStore::read_unit_by_id(std::string_view op, int64_t id) {
    std::optional<UnitRecord> unit;
    YAFRID_TRY(query(
        op, "SELECT " YAFRID_UNIT_COLUMNS " FROM work_units WHERE id = ?",
        [&](const SqlRow& s) -> Status {
            Result<UnitRecord> u = read_unit(s);
            if (!u.ok()) return u.error();
            unit = std::move(*u);
            return Status();
        },
        id));
    return unit;
}

Result<int64_t> SqlStore::page_start(std::string_view op, const char* sql, const std::string& after,
                                     const char* missing) {
    if (after.empty()) return int64_t(-1);
    std::optional<int64_t> at;
    YAFRID_TRY(query(
        op, sql, [&](const SqlRow& s) { at = column_int64(s, 0); }, after));
    if (!at)
        return store_error(ErrorCode::kNotFound, op,
                           "after: " + fmt::format(fmt::runtime(missing), after));
    return *at;
}

// SqlStore Opening and Migrations
Result<std::unique_ptr<Store>> SqlStore::open(std::unique_ptr<SqlDb> db, const std::string& what) {
    const std::string op = "open " + what;
    std::unique_ptr<SqlStore> store(new SqlStore(std::move(db)));
    Status ready = store->locked(op, [&]() -> Status { return store->migrate(op); });
    if (!ready.ok()) return ready.error();
    return std::unique_ptr<Store>(std::move(store));
}

Status SqlStore::migrate(std::string_view op) {
    // In a write transaction: servers starting at once on one database make the table once.
    YAFRID_TRY(in_transaction(op, [&]() -> Status {
        return exec_script(
            op, db_->migration_sql("CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER "
                                   "PRIMARY KEY)")
                    .c_str());
    }));
    const int64_t latest = static_cast<int64_t>(std::size(kMigrations));
    for (;;) {
        // The version is read inside the transaction, so two processes opening one database at
        // once apply each migration once.
        Result<bool> applied = in_transaction(op, [&]() -> Result<bool> {
            int64_t version = 0;
            YAFRID_TRY(query(op, "SELECT COALESCE(MAX(version), 0) FROM schema_migrations",
                             [&](const SqlRow& s) { version = column_int64(s, 0); }));
            if (version > latest) {
                return store_error(
                    ErrorCode::kUnsupported, op,
                    fmt::format("the database has schema version {} but this yafrid knows "
                                "versions up to {}: it was written by a newer yafrid; upgrade "
                                "yafrid or use another database file",
                                version, latest));
            }
            if (version == latest) return false;
            const char* sql = kMigrations[version];
            if (std::string_view(db_->engine()) == "postgresql") {
                if (version + 1 == kUnitCountsMigration) sql = kPostgresUnitCounts;
                if (version + 1 == kPixelFilterMigration) sql = kPostgresPixelFilter;
                if (version + 1 == kEdgeSumsMigration) sql = kPostgresEdgeSums;
            }
            Status migrated = exec_script(op, db_->migration_sql(sql).c_str());
            if (!migrated.ok()) {
                return make_error(migrated.error().code, "{} (migration to schema version {})",
                                  migrated.error().message, version + 1);
            }
            YAFRID_TRY(exec(op, "INSERT INTO schema_migrations (version) VALUES (?)", version + 1));
            return true;
        });
        if (!applied.ok()) return applied.error();
        if (!*applied) return Status();
    }
}

// SqlStore Projects
Status SqlStore::create_project(const ProjectRecord& p, const std::vector<UnitRecord>& units) {
    constexpr std::string_view op = "create_project";
    if (p.id.empty()) return store_error(ErrorCode::kInvalidArgument, op, "the project has no id");
    return transaction(op, [&]() -> Status {
        YAFRID_TRY(exec(op,
                        "INSERT INTO projects (" YAFRID_PROJECT_COLUMNS
                        ") VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        p.id, p.name, p.manifest_hash, p.settings_json, project_state_name(p.state),
                        p.priority, p.created_ms, p.updated_ms, p.started_ms, p.finished_ms,
                        p.error, p.owner_id, p.group_id, p.units_pending));
        return insert_units(op, p.id, units);
    });
}

Status SqlStore::insert_units(std::string_view op, const std::string& project_id,
                              const std::vector<UnitRecord>& units) {
    // kRowsPerInsert units a statement (26 parameters each, under both engines' limits): a
    // huge project's batch is 64 times fewer round trips to PostgreSQL than a row a statement.
    constexpr size_t kColumns = 26, kRowsPerInsert = 64;
    static const std::string many = [] {
        std::string sql = "INSERT INTO work_units (" YAFRID_UNIT_DATA_COLUMNS ") VALUES ";
        for (size_t r = 0; r < kRowsPerInsert; ++r) {
            sql += r ? ", (" : "(";
            for (size_t c = 0; c < kColumns; ++c) sql += c ? ", ?" : "?";
            sql += ")";
        }
        return sql;
    }();
    static const std::string one = [] {
        std::string sql = "INSERT INTO work_units (" YAFRID_UNIT_DATA_COLUMNS ") VALUES (";
        for (size_t c = 0; c < kColumns; ++c) sql += c ? ", ?" : "?";
        return sql + ")";
    }();
    // The JSON texts the parameters borrow, made before any is bound (no reallocation moves
    // them).
    std::vector<std::string> texts;
    texts.reserve(kRowsPerInsert * 2);
    std::vector<SqlValue> values;
    values.reserve(kRowsPerInsert * kColumns);
    for (size_t at = 0; at < units.size();) {
        const size_t rows = units.size() - at >= kRowsPerInsert ? kRowsPerInsert : 1;
        texts.clear();
        values.clear();
        for (size_t r = 0; r < rows; ++r) {
            const UnitRecord& u = units[at + r];
            texts.push_back(to_json(u.params).dump());
            texts.push_back(u.used ? to_json(*u.used).dump() : std::string());
        }
        for (size_t r = 0; r < rows; ++r) {
            const UnitRecord& u = units[at + r];
            // The unit belongs to this project whatever its project_id says; the id is assigned.
            for (SqlValue v :
                 std::initializer_list<SqlValue>{std::string_view(project_id),
                                                 int64_t(u.frame),
                                                 int64_t(u.region.x0),
                                                 int64_t(u.region.y0),
                                                 int64_t(u.region.x1),
                                                 int64_t(u.region.y1),
                                                 int64_t(u.core.x0),
                                                 int64_t(u.core.y0),
                                                 int64_t(u.core.x1),
                                                 int64_t(u.core.y1),
                                                 std::string_view(unit_state_name(u.state)),
                                                 int64_t(u.attempts),
                                                 std::string_view(u.provider_id),
                                                 std::string_view(u.lease),
                                                 int64_t(u.deadline_ms),
                                                 std::string_view(u.result_hash),
                                                 u.render_seconds,
                                                 u.cpu_seconds,
                                                 std::string_view(texts[2 * r]),
                                                 int64_t(u.leased_ms),
                                                 int64_t(u.finished_ms),
                                                 std::string_view(u.error),
                                                 std::string_view(unit_kind_name(u.kind)),
                                                 std::string_view(scheduling_name(u.scheduling)),
                                                 u.work,
                                                 std::string_view(texts[2 * r + 1])})
                values.push_back(v);
        }
        Result<int64_t> ran = db_->run(op, rows == 1 ? one.c_str() : many.c_str(), values, {});
        if (!ran.ok()) return ran.error();
        at += rows;
    }
    // The units' figures (migration 13 keeps them on changes; inserts count here).
    int64_t n[7] = {};  // queued, leased, done, failed, analysis, render, all
    double cpu = 0, photons = 0, analysis_cpu = 0;
    int64_t first = 0, last = 0, analysis_ms = 0;
    for (const UnitRecord& u : units) {
        ++n[6];
        n[0] += u.state == UnitState::kQueued;
        n[1] += u.state == UnitState::kLeased;
        n[2] += u.state == UnitState::kDone;
        n[3] += u.state == UnitState::kFailed;
        n[4] += u.kind == UnitKind::kAnalysis;
        n[5] += u.kind == UnitKind::kRender;
        if (u.state != UnitState::kDone) continue;
        if (u.kind == UnitKind::kAnalysis) {
            analysis_ms = u.finished_ms - u.leased_ms;
            analysis_cpu = u.cpu_seconds;
            continue;
        }
        cpu += u.cpu_seconds;
        if (u.kind == UnitKind::kPhotons) photons += u.render_seconds;
        if (u.leased_ms > 0 && (first == 0 || u.leased_ms < first)) first = u.leased_ms;
        last = std::max(last, u.finished_ms);
    }
    if (n[6] == 0) return Status();
    Result<int> counted = exec(
        op,
        "UPDATE projects SET n_units = n_units + ?, n_queued = n_queued + ?, n_leased = n_leased "
        "+ ?, n_done = n_done + ?, n_failed = n_failed + ?, n_analysis = n_analysis + ?, "
        "n_render = n_render + ?, done_cpu_seconds = done_cpu_seconds + ?, done_photon_seconds = "
        "done_photon_seconds + ?, render_first_ms = CASE WHEN ? > 0 AND (render_first_ms = 0 OR "
        "? < render_first_ms) THEN ? ELSE render_first_ms END, render_last_ms = CASE WHEN ? > "
        "render_last_ms THEN ? ELSE render_last_ms END, analysis_ms = CASE WHEN ? = 1 THEN ? ELSE "
        "analysis_ms END, analysis_cpu_seconds = CASE WHEN ? = 1 THEN ? ELSE analysis_cpu_seconds "
        "END WHERE id = ?",
        n[6], n[0], n[1], n[2], n[3], n[4], n[5], cpu, photons, first, first, first, last, last,
        analysis_ms != 0 || analysis_cpu != 0, analysis_ms, analysis_ms != 0 || analysis_cpu != 0,
        analysis_cpu, project_id);
    if (!counted.ok()) return counted.error();
    return Status();
}

Status SqlStore::set_open_settings(std::string_view op, const std::string& project_id,
                                   const std::string& settings_json, int64_t now_ms) {
    Result<int> changed = exec(op,
                               "UPDATE projects SET settings_json = ?, updated_ms = ? "
                               "WHERE id = ? AND state IN ('queued', 'rendering')",
                               settings_json, now_ms, project_id);
    if (!changed.ok()) return changed.error();
    if (*changed == 0) {
        return store_error(ErrorCode::kNotFound, op,
                           fmt::format("project {} is gone or no longer rendering", project_id));
    }
    return Status();
}

Status SqlStore::add_units(const std::string& project_id, const std::vector<UnitRecord>& units,
                           const std::string& settings_json, int64_t now_ms) {
    constexpr std::string_view op = "add_units";
    return transaction(op, [&]() -> Status {
        YAFRID_TRY(set_open_settings(op, project_id, settings_json, now_ms));
        if (!units.empty()) {
            // One plan per project: two servers on one database may both have run the Analyst.
            bool planned = false;
            YAFRID_TRY(query(
                op, "SELECT 1 FROM work_units WHERE project_id = ? AND kind = 'render' LIMIT 1",
                [&](const SqlRow&) { planned = true; }, project_id));
            if (planned)
                return store_error(ErrorCode::kConflict, op,
                                   fmt::format("project {} is planned already", project_id));
        }
        return insert_units(op, project_id, units);
    });
}

Result<int> SqlStore::replan_units(const std::string& project_id,
                                   const std::vector<UnitRecord>& units,
                                   const std::string& settings_json, int64_t now_ms) {
    constexpr std::string_view op = "replan_units";
    int changed_units = 0;
    Status st = transaction(op, [&]() -> Status {
        changed_units = 0;
        YAFRID_TRY(set_open_settings(op, project_id, settings_json, now_ms));
        for (const UnitRecord& u : units) {
            Result<int> n = exec(op,
                                 "UPDATE work_units SET params_json = ?, work = ? "
                                 "WHERE id = ? AND project_id = ? AND state = 'queued' "
                                 "AND NOT EXISTS (SELECT 1 FROM unit_results r "
                                 "WHERE r.unit_id = work_units.id)",
                                 to_json(u.params).dump(), u.work, u.id, project_id);
            if (!n.ok()) return n.error();
            changed_units += *n;
        }
        return Status();
    });
    if (!st.ok()) return st.error();
    return changed_units;
}

Result<std::optional<ProjectRecord>> SqlStore::get_project(const std::string& id) {
    constexpr std::string_view op = "get_project";
    return locked(op, [&]() -> Result<std::optional<ProjectRecord>> {
        std::optional<ProjectRecord> project;
        YAFRID_TRY(query(
            op,
            "SELECT " YAFRID_PROJECT_COLUMNS " FROM projects WHERE id = ? AND state <> 'deleting'",
            [&](const SqlRow& s) -> Status {
                Result<ProjectRecord> p = read_project(s);
                if (!p.ok()) return p.error();
                project = std::move(*p);
                return Status();
            },
            id));
        return project;
    });
}

Result<std::vector<ProjectRecord>> SqlStore::open_deadline_projects() {
    constexpr std::string_view op = "open_deadline_projects";
    return locked(op, [&]() -> Result<std::vector<ProjectRecord>> {
        std::vector<ProjectRecord> projects;
        YAFRID_TRY(
            query_projects(op,
                           "SELECT " YAFRID_PROJECT_COLUMNS " FROM projects WHERE state IN "
                           "('queued', 'rendering') AND settings_json LIKE ? ORDER BY created_ms "
                           "ASC, id ASC",
                           &projects, std::string("%\"requested_spp\"%")));
        return projects;
    });
}

Result<std::vector<ProjectRecord>> SqlStore::list_projects() {
    constexpr std::string_view op = "list_projects";
    return locked(op, [&]() -> Result<std::vector<ProjectRecord>> {
        std::vector<ProjectRecord> projects;
        YAFRID_TRY(query_projects(
            op,
            "SELECT " YAFRID_PROJECT_COLUMNS
            " FROM projects WHERE state <> 'deleting' ORDER BY created_ms ASC, id ASC",
            &projects));
        return projects;
    });
}

Result<bool> SqlStore::set_project_state(const std::string& id, ProjectState state,
                                         const std::string& error, int64_t now_ms) {
    constexpr std::string_view op = "set_project_state";
    return announce(
        op, locked(op, [&]() -> Result<bool> {
            Result<int> changed =
                exec(op,
                     "UPDATE projects SET state = ?, error = ?, updated_ms = ?, "
                     "finished_ms = CASE WHEN ? = 1 THEN ? ELSE finished_ms END WHERE id = ? "
                     "AND state <> 'deleting'",
                     project_state_name(state), error, now_ms, is_final(state) ? 1 : 0, now_ms, id);
            if (!changed.ok()) return changed.error();
            return *changed > 0;
        }));
}

Result<std::vector<ProjectRecord>> SqlStore::list_projects_page(const ProjectQuery& q) {
    constexpr std::string_view op = "list_projects_page";
    // The groups as ",g1,g2,": one statement whatever their number.
    std::string groups = ",";
    for (const std::string& g : q.groups) groups += g + ",";
    const int64_t limit = q.limit > 0 ? int64_t(q.limit) : int64_t(1) << 62;
    return locked(op, [&]() -> Result<std::vector<ProjectRecord>> {
        auto after_ms = page_start(
            op, "SELECT created_ms FROM projects WHERE id = ?", q.after,
            "no project '{}' (it may have been deleted: list from the first page again)");
        if (!after_ms.ok()) return after_ms.error();
        std::vector<ProjectRecord> projects;
        YAFRID_TRY(query_projects(
            op,
            "SELECT " YAFRID_PROJECT_COLUMNS
            " FROM projects WHERE state <> 'deleting' AND (? = 1 OR owner_id = ? OR (group_id "
            "<> '' AND instr(?, ',' || group_id || ',') > 0)) AND (created_ms > ? OR (created_ms "
            "= ? AND id > ?)) ORDER BY created_ms ASC, id ASC LIMIT ?",
            &projects, q.all, q.owner_id, groups, *after_ms, *after_ms, q.after, limit));
        return projects;
    });
}

Result<UnitSummary> SqlStore::unit_summary(const std::string& project_id) {
    constexpr std::string_view op = "unit_summary";
    // The triggers' figures (migration 13): one row, however many units.
    return locked(op, [&]() -> Result<UnitSummary> {
        UnitSummary u;
        YAFRID_TRY(query(
            op,
            "SELECT n_units, n_queued, n_leased, n_done, n_failed, done_cpu_seconds, "
            "render_first_ms, render_last_ms, analysis_ms, analysis_cpu_seconds, "
            "done_photon_seconds, n_analysis, n_render, units_pending FROM projects WHERE id = ?",
            [&](const SqlRow& s) {
                u.total = column_int64(s, 0);
                u.queued = column_int64(s, 1);
                u.leased = column_int64(s, 2);
                u.done = column_int64(s, 3);
                u.failed = column_int64(s, 4);
                u.cpu_seconds = column_double(s, 5);
                u.render_first_ms = column_int64(s, 6);
                u.render_last_ms = column_int64(s, 7);
                u.analysis_seconds = double(column_int64(s, 8)) / 1000.0;
                u.analysis_cpu_seconds = column_double(s, 9);
                u.photon_seconds = column_double(s, 10);
                u.has_analysis = column_int64(s, 11) > 0;
                u.has_render = column_int64(s, 12) > 0;
                u.pending = column_int64(s, 13);
            },
            project_id));
        u.total += u.pending;
        return u;
    });
}

Result<int64_t> SqlStore::add_pending_units(const std::string& project_id, int64_t pending,
                                            const std::vector<UnitRecord>& units, int64_t now_ms) {
    constexpr std::string_view op = "add_pending_units";
    const int64_t n = int64_t(units.size());
    if (n == 0 || n > pending)
        return store_error(ErrorCode::kInvalidArgument, op,
                           fmt::format("{} units for a project with {} pending", n, pending));
    return transaction(op, [&]() -> Result<int64_t> {
        Result<int> changed = exec(op,
                                   "UPDATE projects SET units_pending = units_pending - ?, "
                                   "updated_ms = ? WHERE id = ? AND units_pending = ? AND state IN "
                                   "('queued', 'rendering')",
                                   n, now_ms, project_id, pending);
        if (!changed.ok()) return changed.error();
        if (*changed == 0) {
            bool open = false;
            YAFRID_TRY(query(
                op,
                "SELECT 1 FROM projects WHERE id = ? AND state IN ('queued', 'rendering') AND "
                "units_pending > 0",
                [&](const SqlRow&) { open = true; }, project_id));
            if (!open)
                return store_error(ErrorCode::kNotFound, op,
                                   fmt::format("project {} is gone, final or has no units "
                                               "pending",
                                               project_id));
            return store_error(
                ErrorCode::kConflict, op,
                fmt::format("project {}: its pending units were added already", project_id));
        }
        YAFRID_TRY(insert_units(op, project_id, units));
        return pending - n;
    });
}

Result<std::vector<std::string>> SqlStore::projects_with_pending_units() {
    constexpr std::string_view op = "projects_with_pending_units";
    return locked(op, [&]() -> Result<std::vector<std::string>> {
        std::vector<std::string> ids;
        YAFRID_TRY(query(op,
                         "SELECT id FROM projects WHERE units_pending > 0 AND state IN "
                         "('queued', 'rendering') ORDER BY created_ms, id",
                         [&](const SqlRow& s) { ids.push_back(column_text(s, 0)); }));
        return ids;
    });
}

Status SqlStore::fail_leased_units_locked(std::string_view op, const std::string& project_id,
                                          int64_t now_ms) {
    Result<int> failed = exec(op,
                              "UPDATE work_units SET state = 'failed', lease = '', deadline_ms = "
                              "0, finished_ms = ? WHERE project_id = ? AND state = 'leased'",
                              now_ms, project_id);
    if (!failed.ok()) return failed.error();
    return Status();
}

// A huge project's units are failed, or deleted, a batch per transaction: the other requests,
// which wait for the store, wait for one batch (tens of milliseconds), not for millions of rows.
constexpr int kUnitBatch = 5000;

Result<bool> SqlStore::cancel_project(const std::string& id, int64_t now_ms, bool queued_later) {
    constexpr std::string_view op = "cancel_project";
    Result<bool> cancelled = transaction(op, [&]() -> Result<bool> {
        Result<int> changed = exec(op,
                                   "UPDATE projects SET state = 'cancelled', updated_ms = ?, "
                                   "finished_ms = ?, units_pending = 0 WHERE id = ? AND state IN "
                                   "('queued', 'rendering', 'composing')",
                                   now_ms, now_ms, id);
        if (!changed.ok()) return changed.error();
        if (*changed == 0) return false;
        // The leased ones at once (a machine's heartbeat or result for one must find it over).
        YAFRID_TRY(fail_leased_units_locked(op, id, now_ms));
        return true;
    });
    if (!cancelled.ok() || !*cancelled || queued_later) return cancelled;
    // The queued ones a batch at a time: no one leases a unit of a cancelled project meanwhile.
    for (;;) {
        Result<bool> more = fail_queued_units(id, now_ms, kUnitBatch);
        if (!more.ok()) return more.error();
        if (!*more) break;
    }
    return true;
}

Result<bool> SqlStore::fail_queued_units(const std::string& id, int64_t now_ms, int limit) {
    constexpr std::string_view op = "fail_queued_units";
    Result<int> failed = transaction(op, [&]() -> Result<int> {
        return exec(op,
                    "UPDATE work_units SET state = 'failed', lease = '', deadline_ms = 0, "
                    "finished_ms = ? WHERE id IN (SELECT u.id FROM work_units u JOIN projects p "
                    "ON p.id = u.project_id WHERE u.state = 'queued' AND u.project_id = ? AND "
                    "p.state NOT IN ('queued', 'rendering', 'composing') ORDER BY u.id LIMIT ?)",
                    now_ms, id, limit);
    });
    if (!failed.ok()) return failed.error();
    return *failed >= limit;
}

Result<std::vector<std::string>> SqlStore::final_projects_with_queued_units() {
    constexpr std::string_view op = "final_projects_with_queued_units";
    return locked(op, [&]() -> Result<std::vector<std::string>> {
        std::vector<std::string> ids;
        YAFRID_TRY(query(op,
                         "SELECT p.id FROM projects p WHERE p.state = 'cancelled' AND EXISTS "
                         "(SELECT 1 FROM work_units u WHERE u.state = 'queued' AND "
                         "u.project_id = p.id) ORDER BY p.id",
                         [&](const SqlRow& s) { ids.push_back(column_text(s, 0)); }));
        return ids;
    });
}

Result<bool> SqlStore::delete_project(const std::string& id) {
    constexpr std::string_view op = "delete_project";
    // The units first, a batch at a time (with what goes with them: ON DELETE CASCADE).
    for (;;) {
        Result<int> deleted = transaction(op, [&]() -> Result<int> {
            return exec(op,
                        "DELETE FROM work_units WHERE id IN (SELECT id FROM work_units WHERE "
                        "project_id = ? ORDER BY id LIMIT ?)",
                        id, kUnitBatch);
        });
        if (!deleted.ok()) return deleted.error();
        if (*deleted < kUnitBatch) break;
    }
    return announce(op, locked(op, [&]() -> Result<bool> {
                        // The blocklist and frame results go with it (ON DELETE CASCADE).
                        Result<int> changed = exec(op, "DELETE FROM projects WHERE id = ?", id);
                        if (!changed.ok()) return changed.error();
                        return *changed > 0;
                    }));
}

Result<bool> SqlStore::start_deleting_project(const std::string& id, int64_t now_ms) {
    constexpr std::string_view op = "start_deleting_project";
    return transaction(op, [&]() -> Result<bool> {
        Result<int> changed = exec(op,
                                   "UPDATE projects SET state = 'deleting', updated_ms = ?, "
                                   "units_pending = 0 WHERE id = ? AND state <> 'deleting'",
                                   now_ms, id);
        if (!changed.ok()) return changed.error();
        if (*changed == 0) return false;
        // A machine's heartbeat or result for one of its units must find it over.
        YAFRID_TRY(fail_leased_units_locked(op, id, now_ms));
        return true;
    });
}

Result<bool> SqlStore::delete_project_batch(const std::string& id, int limit) {
    constexpr std::string_view op = "delete_project_batch";
    Result<int> deleted = transaction(op, [&]() -> Result<int> {
        return exec(op,
                    "DELETE FROM work_units WHERE id IN (SELECT id FROM work_units WHERE "
                    "project_id = ? ORDER BY id LIMIT ?)",
                    id, limit);
    });
    if (!deleted.ok()) return deleted.error();
    if (*deleted >= limit) return true;
    Result<bool> gone = announce(op, locked(op, [&]() -> Result<bool> {
                                     Result<int> changed =
                                         exec(op,
                                              "DELETE FROM projects WHERE id = ? AND state = "
                                              "'deleting' AND NOT EXISTS (SELECT 1 FROM work_units "
                                              "WHERE project_id = ?)",
                                              id, id);
                                     if (!changed.ok()) return changed.error();
                                     return *changed > 0;
                                 }));
    if (!gone.ok()) return gone.error();
    return false;
}

Result<std::vector<std::string>> SqlStore::projects_being_deleted() {
    constexpr std::string_view op = "projects_being_deleted";
    return locked(op, [&]() -> Result<std::vector<std::string>> {
        std::vector<std::string> ids;
        YAFRID_TRY(query(op, "SELECT id FROM projects WHERE state = 'deleting' ORDER BY id",
                         [&](const SqlRow& s) { ids.push_back(column_text(s, 0)); }));
        return ids;
    });
}

Status SqlStore::set_frame_result(const std::string& project_id, const FrameResult& r) {
    constexpr std::string_view op = "set_frame_result";
    return announce(
        op, locked(op, [&]() -> Status {
            YAFRID_TRY(exec(op,
                            "INSERT INTO frame_results (project_id, frame, exr_hash, png_hash) "
                            "VALUES (?, ?, ?, ?) ON CONFLICT (project_id, frame) DO UPDATE SET "
                            "exr_hash = excluded.exr_hash, png_hash = excluded.png_hash",
                            project_id, r.frame, r.exr_hash, r.png_hash));
            return Status();
        }));
}

Result<std::vector<FrameResult>> SqlStore::frame_results(const std::string& project_id) {
    constexpr std::string_view op = "frame_results";
    return locked(op, [&]() -> Result<std::vector<FrameResult>> {
        std::vector<FrameResult> results;
        YAFRID_TRY(query(
            op,
            "SELECT frame, exr_hash, png_hash FROM frame_results WHERE project_id = ? "
            "ORDER BY frame",
            [&](const SqlRow& s) {
                results.push_back(
                    FrameResult{column_int(s, 0), column_text(s, 1), column_text(s, 2)});
            },
            project_id));
        return results;
    });
}

Result<std::vector<std::string>> SqlStore::projects_to_compose() {
    constexpr std::string_view op = "projects_to_compose";
    return locked(op, [&]() -> Result<std::vector<std::string>> {
        std::vector<std::string> ids;
        YAFRID_TRY(
            query(op, "SELECT id FROM projects WHERE state = 'composing' ORDER BY created_ms, id",
                  [&](const SqlRow& s) { ids.push_back(column_text(s, 0)); }));
        return ids;
    });
}

// SqlStore Work Units
Result<std::vector<UnitRecord>> SqlStore::list_units_page(const std::string& project_id,
                                                          int64_t after_id, int limit) {
    constexpr std::string_view op = "list_units_page";
    return locked(op, [&]() -> Result<std::vector<UnitRecord>> {
        std::vector<UnitRecord> units;
        YAFRID_TRY(query(
            op,
            "SELECT " YAFRID_UNIT_COLUMNS
            " FROM work_units WHERE project_id = ? AND id > ? ORDER BY id LIMIT ?",
            [&](const SqlRow& s) -> Status {
                Result<UnitRecord> u = read_unit(s);
                if (!u.ok()) return u.error();
                units.push_back(std::move(*u));
                return Status();
            },
            project_id, after_id, limit));
        return units;
    });
}

Result<std::vector<UnitRecord>> SqlStore::list_units(const std::string& project_id) {
    constexpr std::string_view op = "list_units";
    return locked(op, [&]() -> Result<std::vector<UnitRecord>> {
        std::vector<UnitRecord> units;
        YAFRID_TRY(query(
            op, "SELECT " YAFRID_UNIT_COLUMNS " FROM work_units WHERE project_id = ? ORDER BY id",
            [&](const SqlRow& s) -> Status {
                Result<UnitRecord> u = read_unit(s);
                if (!u.ok()) return u.error();
                units.push_back(std::move(*u));
                return Status();
            },
            project_id));
        return units;
    });
}

Result<std::optional<UnitRecord>> SqlStore::get_unit(int64_t id) {
    constexpr std::string_view op = "get_unit";
    return locked(op, [&] { return read_unit_by_id(op, id); });
}

Result<std::optional<UnitRecord>> SqlStore::lease_next_unit(const std::string& provider_id,
                                                            const std::string& lease,
                                                            int64_t now_ms, int64_t lease_ms) {
    auto leased = lease_next_units(provider_id, {lease}, now_ms, lease_ms);
    if (!leased.ok()) return leased.error();
    if (leased->empty()) return std::optional<UnitRecord>();
    return std::optional<UnitRecord>(std::move(leased->front()));
}

Result<std::vector<UnitRecord>> SqlStore::lease_next_units(const std::string& provider_id,
                                                           const std::vector<std::string>& leases,
                                                           int64_t now_ms, int64_t lease_ms) {
    constexpr std::string_view op = "lease_next_unit";
    if (provider_id.empty() ||
        std::any_of(leases.begin(), leases.end(), [](const std::string& l) { return l.empty(); })) {
        return store_error(ErrorCode::kInvalidArgument, op,
                           "a lease needs a provider id and a lease token");
    }
    return transaction(op, [&]() -> Result<std::vector<UnitRecord>> {
        std::vector<UnitRecord> out;
        std::string build;
        YAFRID_TRY(query(
            op, "SELECT build FROM providers WHERE id = ?",
            [&](const SqlRow& s) { build = column_text(s, 0); }, provider_id));
        for (const std::string& lease : leases) {
            std::optional<int64_t> unit_id;
            std::string project_id;
            YAFRID_TRY(query(
                op, kNextUnitSql,
                [&](const SqlRow& s) {
                    project_id = column_text(s, 0);
                    unit_id = column_int64(s, 1);
                },
                provider_id, build));
            if (!unit_id) break;
            auto u = lease_locked(op, *unit_id, project_id, provider_id, lease, now_ms, lease_ms);
            if (!u.ok()) return u.error();
            if (!u->has_value())
                return store_error(ErrorCode::kInternal, op,
                                   fmt::format("work unit {} vanished as it was leased", *unit_id));
            out.push_back(std::move(**u));
        }
        return out;
    });
}

Result<std::optional<UnitRecord>> SqlStore::lease_locked(std::string_view op, int64_t unit_id,
                                                         const std::string& project_id,
                                                         const std::string& provider_id,
                                                         const std::string& lease, int64_t now_ms,
                                                         int64_t lease_ms) {
    // BEGIN IMMEDIATE already excludes other writers; the state check keeps the update
    // correct under weaker isolation too, as a PostgreSQL store will need.
    Result<int> leased = exec(op,
                              "UPDATE work_units SET state = 'leased', attempts = attempts + 1, "
                              "provider_id = ?, lease = ?, deadline_ms = ?, leased_ms = ? "
                              "WHERE id = ? AND state = 'queued'",
                              provider_id, lease, now_ms + lease_ms, now_ms, unit_id);
    if (!leased.ok()) return leased.error();
    if (*leased != 1) {
        return store_error(ErrorCode::kInternal, op,
                           fmt::format("work unit {} was taken during the transaction", unit_id));
    }
    YAFRID_TRY(exec(op,
                    "INSERT INTO unit_leases (unit_id, provider_id, leased_ms) VALUES (?, ?, ?) "
                    "ON CONFLICT (unit_id, provider_id) DO NOTHING",
                    unit_id, provider_id, now_ms));
    YAFRID_TRY(exec(op,
                    "UPDATE projects SET state = 'rendering', updated_ms = ?, "
                    "started_ms = CASE WHEN started_ms = 0 THEN ? ELSE started_ms END "
                    "WHERE id = ? AND (state = 'queued' OR started_ms = 0)",
                    now_ms, now_ms, project_id));
    return read_unit_by_id(op, unit_id);
}

Result<std::optional<UnitRecord>> SqlStore::lease_unit(int64_t unit_id,
                                                       const std::string& provider_id,
                                                       const std::string& lease, int64_t now_ms,
                                                       int64_t lease_ms) {
    constexpr std::string_view op = "lease_unit";
    if (provider_id.empty() || lease.empty()) {
        return store_error(ErrorCode::kInvalidArgument, op,
                           "a lease needs a provider id and a lease token");
    }
    return transaction(op, [&]() -> Result<std::optional<UnitRecord>> {
        std::optional<std::string> project_id;
        YAFRID_TRY(query(
            op,
            "SELECT u.project_id FROM work_units u JOIN projects p ON p.id = u.project_id "
            "WHERE u.id = ?1 AND u.state = 'queued' AND p.state IN ('queued', 'rendering') "
            "AND " YAFRID_PHOTONS_READY_SQL("u") " AND " YAFRID_MAY_TAKE_SQL("?2"),
            [&](const SqlRow& s) { project_id = column_text(s, 0); }, unit_id, provider_id));
        if (!project_id) return std::optional<UnitRecord>();
        return lease_locked(op, unit_id, *project_id, provider_id, lease, now_ms, lease_ms);
    });
}

Result<std::vector<int64_t>> SqlStore::unplanned_analyses() {
    constexpr std::string_view op = "unplanned_analyses";
    return locked(op, [&]() -> Result<std::vector<int64_t>> {
        std::vector<int64_t> ids;
        YAFRID_TRY(query(op,
                         "SELECT u.id FROM work_units u JOIN projects p ON p.id = u.project_id "
                         "WHERE u.kind = 'analysis' AND u.state = 'done' "
                         "AND p.state IN ('queued', 'rendering') "
                         "AND NOT EXISTS (SELECT 1 FROM work_units r "
                         "WHERE r.project_id = u.project_id AND r.kind = 'render') ORDER BY u.id",
                         [&](const SqlRow& s) { ids.push_back(column_int64(s, 0)); }));
        return ids;
    });
}

Result<std::optional<UnitRecord>> SqlStore::photon_unit(const std::string& project_id, int frame) {
    constexpr std::string_view op = "photon_unit";
    return locked(op, [&]() -> Result<std::optional<UnitRecord>> {
        std::optional<int64_t> id;
        // No ORDER BY: with it SQLite walks the project's units by id (millions in a huge
        // project) instead of looking the frame's photon units up by their index; the first is
        // taken here.
        YAFRID_TRY(query(
            op, "SELECT id FROM work_units WHERE project_id = ? AND kind = 'photons' AND frame = ?",
            [&](const SqlRow& s) {
                const int64_t found = column_int64(s, 0);
                if (!id || found < *id) id = found;
            },
            project_id, frame));
        if (!id) return std::optional<UnitRecord>();
        return read_unit_by_id(op, *id);
    });
}

Result<std::vector<UnitRecord>> SqlStore::queued_auction_units() {
    constexpr std::string_view op = "queued_auction_units";
    return locked(op, [&]() -> Result<std::vector<UnitRecord>> {
        std::vector<UnitRecord> units;
        YAFRID_TRY(
            query(op,
                  // The inner select joins the projects; the outer one reads the unit columns
                  // by their own names, in read_unit's order.
                  "SELECT " YAFRID_UNIT_COLUMNS " FROM ("
                  "SELECT u.*, p.priority AS project_priority, p.created_ms AS project_created_ms "
                  "FROM work_units u JOIN projects p ON p.id = u.project_id "
                  "WHERE u.state = 'queued' AND u.scheduling = 'auction' "
                  "AND p.state IN ('queued', 'rendering') AND " YAFRID_PHOTONS_READY_SQL(
                      "u") ") AS queued "
                           "ORDER BY project_priority DESC, project_created_ms ASC, id ASC",
                  [&](const SqlRow& s) -> Status {
                      Result<UnitRecord> u = read_unit(s);
                      if (!u.ok()) return u.error();
                      units.push_back(std::move(*u));
                      return Status();
                  }));
        return units;
    });
}

Result<bool> SqlStore::is_blocklisted(const std::string& project_id,
                                      const std::string& provider_id) {
    constexpr std::string_view op = "is_blocklisted";
    return locked(op, [&]() -> Result<bool> {
        bool listed = false;
        YAFRID_TRY(query(
            op, "SELECT 1 FROM blocklist WHERE project_id = ? AND provider_id = ?",
            [&](const SqlRow&) { listed = true; }, project_id, provider_id));
        return listed;
    });
}

Result<bool> SqlStore::renew_lease(int64_t unit_id, const std::string& lease, int64_t deadline_ms) {
    constexpr std::string_view op = "renew_lease";
    return locked(op, [&]() -> Result<bool> {
        Result<int> changed = exec(op,
                                   "UPDATE work_units SET deadline_ms = ? "
                                   "WHERE id = ? AND state = 'leased' AND lease = ?",
                                   deadline_ms, unit_id, lease);
        if (!changed.ok()) return changed.error();
        return *changed > 0;
    });
}

Result<bool> SqlStore::release_lease(int64_t unit_id, const std::string& lease) {
    constexpr std::string_view op = "release_lease";
    return announce(op, locked(op, [&]() -> Result<bool> {
                        Result<int> changed =
                            exec(op,
                                 "UPDATE work_units SET state = 'queued', lease = '', "
                                 "deadline_ms = 0 WHERE id = ? AND state = 'leased' AND lease = ?",
                                 unit_id, lease);
                        if (!changed.ok()) return changed.error();
                        return *changed > 0;
                    }));
}

Result<std::vector<std::pair<std::string, std::string>>> SqlStore::blocklist() {
    constexpr std::string_view op = "blocklist";
    return locked(op, [&]() -> Result<std::vector<std::pair<std::string, std::string>>> {
        std::vector<std::pair<std::string, std::string>> pairs;
        YAFRID_TRY(query(
            op, "SELECT project_id, provider_id FROM blocklist ORDER BY 1, 2",
            [&](const SqlRow& s) { pairs.emplace_back(column_text(s, 0), column_text(s, 1)); }));
        return pairs;
    });
}

Result<int> SqlStore::expire_leases(int64_t now_ms) {
    constexpr std::string_view op = "expire_leases";
    // attempts stays: it counts leases handed out, and the next lease adds one.
    return announce(op, locked(op, [&] {
                        return exec(
                            op,
                            "UPDATE work_units SET state = 'queued', lease = '', deadline_ms = 0 "
                            "WHERE state = 'leased' AND deadline_ms < ?",
                            now_ms);
                    }));
}

Result<bool> SqlStore::finish_unit_locked(std::string_view op, int64_t unit_id,
                                          const std::string& project_id,
                                          const std::string& provider_id, int64_t now_ms) {
    YAFRID_TRY(
        exec(op,
             "UPDATE work_units SET state = 'done', provider_id = r.provider_id, lease = '', "
             "deadline_ms = 0, result_hash = r.result_hash, "
             "render_seconds = r.render_seconds, cpu_seconds = r.cpu_seconds, "
             "used_json = r.used_json, finished_ms = ? "
             "FROM (SELECT * FROM unit_results WHERE unit_id = ? AND provider_id = ?) r "
             "WHERE work_units.id = ?",
             now_ms, unit_id, provider_id, unit_id));
    std::string kind;
    YAFRID_TRY(query(
        op, "SELECT kind FROM work_units WHERE id = ?",
        [&](const SqlRow& s) { kind = column_text(s, 0); }, unit_id));
    if (kind == unit_kind_name(UnitKind::kAnalysis)) return false;  // the Analyst is told
    bool any_left = false, any_tile = false;
    YAFRID_TRY(query(
        op,
        "SELECT 1 FROM work_units WHERE state IN ('queued', 'leased', 'failed') "
        "AND project_id = ? LIMIT 1",
        [&](const SqlRow&) { any_left = true; }, project_id));
    if (any_left) return false;
    // Units of a huge project not added yet are work left too.
    YAFRID_TRY(query(
        op, "SELECT 1 FROM projects WHERE id = ? AND units_pending > 0",
        [&](const SqlRow&) { any_left = true; }, project_id));
    if (any_left) return false;
    // A photon map done before the Analyst has planned the tiles finishes nothing.
    YAFRID_TRY(query(
        op, "SELECT 1 FROM work_units WHERE project_id = ? AND kind = 'render' LIMIT 1",
        [&](const SqlRow&) { any_tile = true; }, project_id));
    if (!any_tile) return false;
    // Only the completion that moves the project from rendering to composing reports it ready,
    // so two completions racing for the last units trigger one composition.
    Result<int> changed = exec(op,
                               "UPDATE projects SET state = 'composing', updated_ms = ? "
                               "WHERE id = ? AND state = 'rendering'",
                               now_ms, project_id);
    if (!changed.ok()) return changed.error();
    return *changed > 0;
}

Status SqlStore::convict_locked(std::string_view op, const std::string& provider_id, int64_t now_ms,
                                CompleteResult* out) {
    YAFRID_TRY(exec(op, "UPDATE providers SET blocked = 1, disagreed = disagreed + 1 WHERE id = ?",
                    provider_id));
    out->liars.push_back(provider_id);
    // Its results that still wait for a copy are dropped: an honest copy will be the first.
    YAFRID_TRY(exec(op,
                    "DELETE FROM unit_results WHERE provider_id = ? AND unit_id IN "
                    "(SELECT id FROM work_units WHERE state IN ('queued', 'leased'))",
                    provider_id));
    // Its done units that no other provider's result confirms go back to the queue.
    struct Reset {
        int64_t id;
        std::string project;
        int frame;
        bool photons;
    };
    std::vector<Reset> units;
    YAFRID_TRY(query(
        op,
        "SELECT u.id, u.project_id, u.frame, u.kind FROM work_units u "
        "WHERE u.state = 'done' AND u.provider_id = ? AND u.kind IN ('render', 'photons') "
        "AND NOT EXISTS (SELECT 1 FROM unit_results r WHERE r.unit_id = u.id "
        "AND r.provider_id <> u.provider_id AND r.result_hash = u.result_hash)",
        [&](const SqlRow& s) {
            units.push_back(Reset{column_int64(s, 0), column_text(s, 1), int(column_int64(s, 2)),
                                  column_text(s, 3) == "photons"});
        },
        provider_id));
    std::set<std::string> projects;
    for (const Reset& r : units) {
        YAFRID_TRY(exec(op, "DELETE FROM unit_results WHERE unit_id = ? AND provider_id = ?", r.id,
                        provider_id));
        YAFRID_TRY(exec(op,
                        "UPDATE work_units SET state = 'queued', lease = '', deadline_ms = 0, "
                        "result_hash = '', finished_ms = 0, scheduling = 'queue' WHERE id = ?",
                        r.id));
        projects.insert(r.project);
        if (!r.photons) continue;
        // Its photon map is a lie: every tile of the frame made with it, by whomever, is too.
        // They wait for the new map (a tile still being rendered with the old one is refused).
        YAFRID_TRY(exec(op,
                        "DELETE FROM unit_results WHERE unit_id IN (SELECT id FROM work_units "
                        "WHERE project_id = ? AND frame = ? AND kind = 'render')",
                        r.project, r.frame));
        Result<int> tiles = exec(op,
                                 "UPDATE work_units SET state = 'queued', lease = '', "
                                 "deadline_ms = 0, result_hash = '', finished_ms = 0, "
                                 "scheduling = 'queue' WHERE project_id = ? AND frame = ? "
                                 "AND kind = 'render' AND state IN ('done', 'leased')",
                                 r.project, r.frame);
        if (!tiles.ok()) return tiles.error();
        out->units_reset += *tiles;
    }
    out->units_reset += int(units.size());
    for (const std::string& project : projects) {
        Result<int> changed = exec(op,
                                   "UPDATE projects SET state = 'rendering', finished_ms = 0, "
                                   "updated_ms = ? WHERE id = ? AND state IN ('composing', 'done')",
                                   now_ms, project);
        if (!changed.ok()) return changed.error();
        if (*changed > 0) out->projects_reset.push_back(project);
    }
    return {};
}

Result<std::vector<UnitResult>> SqlStore::unit_results(int64_t unit_id) {
    constexpr std::string_view op = "unit_results";
    return locked(op, [&]() -> Result<std::vector<UnitResult>> {
        std::vector<UnitResult> out;
        YAFRID_TRY(query(
            op,
            "SELECT provider_id, result_hash, agreement FROM unit_results WHERE unit_id = ? "
            "ORDER BY at_ms, provider_id",
            [&](const SqlRow& s) {
                out.push_back(UnitResult{column_text(s, 0), column_text(s, 1), column_text(s, 2)});
            },
            unit_id));
        return out;
    });
}

Result<CompleteResult> SqlStore::complete_unit(int64_t unit_id, const std::string& provider_id,
                                               const std::string& result_hash,
                                               const RenderReport& report, int64_t now_ms,
                                               int copies, const std::string& agreement) {
    constexpr std::string_view op = "complete_unit";
    return transaction(op, [&]() -> Result<CompleteResult> {
        CompleteResult result;
        std::optional<std::string> state;
        std::string project_id, kind;
        int wanted = 1;
        YAFRID_TRY(query(
            op, "SELECT state, project_id, kind, copies FROM work_units WHERE id = ?",
            [&](const SqlRow& s) {
                state = column_text(s, 0);
                project_id = column_text(s, 1);
                kind = column_text(s, 2);
                wanted = column_int(s, 3);
            },
            unit_id));
        if (!state) {
            result.outcome = CompleteOutcome::kUnknownUnit;
            return result;
        }
        result.project_id = project_id;
        bool already = false;
        YAFRID_TRY(query(
            op, "SELECT 1 FROM unit_results WHERE unit_id = ? AND provider_id = ?",
            [&](const SqlRow&) { already = true; }, unit_id, provider_id));
        if (*state == unit_state_name(UnitState::kDone) || already) {
            result.outcome = CompleteOutcome::kDuplicate;
            return result;
        }
        YAFRID_TRY(
            exec(op,
                 "INSERT INTO unit_results (unit_id, provider_id, result_hash, "
                 "render_seconds, cpu_seconds, used_json, at_ms, agreement) "
                 "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                 unit_id, provider_id, result_hash, report.render_seconds, report.cpu_seconds,
                 report.used ? to_json(*report.used).dump() : std::string(), now_ms, agreement));
        YAFRID_TRY(exec(op,
                        "UPDATE providers SET units_done = units_done + 1, "
                        "cpu_seconds = cpu_seconds + ? WHERE id = ?",
                        report.cpu_seconds, provider_id));
        // The results so far, by agreement key (the hash, unless the caller gave a key).
        std::vector<std::pair<std::string, std::string>> results;  // provider, key
        YAFRID_TRY(query(
            op,
            "SELECT provider_id, CASE WHEN agreement = '' THEN result_hash ELSE agreement END "
            "FROM unit_results WHERE unit_id = ? ORDER BY at_ms, provider_id",
            [&](const SqlRow& s) { results.emplace_back(column_text(s, 0), column_text(s, 1)); },
            unit_id));
        // A key "EXACT|SOFT" has a bit-reproducible part and a part compared by tolerance (a
        // plain hash is all exact). The exact parts are voted on first: a strict majority
        // decides, and only a result whose exact part lost is proof of a fault. Within that
        // majority the soft parts decide which result is taken.
        auto exact_part = [](const std::string& key) { return key.substr(0, key.find('|')); };
        const int n = int(results.size());
        std::map<std::string, int> exact_votes;
        for (const auto& r : results) ++exact_votes[exact_part(r.second)];
        std::string best_exact;
        int majority = 0;
        for (const auto& [key, votes] : exact_votes)
            if (votes > majority) best_exact = key, majority = votes;
        wanted = std::max(wanted, copies);
        std::string best;        // the key taken, once decided
        bool undecided = false;  // the soft parts could not decide: no one is blamed for them
        if (majority * 2 <= n) {
            wanted = std::max(wanted, n + 1);  // no majority: one more provider decides
        } else {
            std::map<std::string, int> soft_votes;
            for (const auto& r : results)
                if (exact_part(r.second) == best_exact) ++soft_votes[r.second];
            int soft_best = 0;
            for (const auto& [key, votes] : soft_votes)
                if (votes > soft_best) best = key, soft_best = votes;
            if (soft_best * 2 <= majority) {
                best.clear();
                if (majority >= 3 || majority < n) {
                    // Three copies whose measured parts have no majority, or two beside a result
                    // proven wrong: the measurements are too noisy to decide, and more copies
                    // would not end it. The first of the majority is taken.
                    for (const auto& r : results)
                        if (best.empty() && exact_part(r.second) == best_exact) best = r.second;
                    undecided = true;
                } else {
                    wanted = std::max(wanted, n + 1);  // two that differ in their times alone
                }
            }
        }
        if (n < wanted) {
            // Back to the queue for a provider that has not rendered it (the lease path keeps
            // this provider and other builds away).
            YAFRID_TRY(exec(op,
                            "UPDATE work_units SET state = 'queued', lease = '', deadline_ms = 0, "
                            "copies = ?1, scheduling = 'queue', result_hash = (SELECT result_hash "
                            "FROM unit_results WHERE unit_id = ?2 AND provider_id = ?3) "
                            "WHERE id = ?2",
                            wanted, unit_id, results.front().first));
            result.outcome = CompleteOutcome::kAwaitingCopy;
            return result;
        }
        if (n > 1) {
            // A result whose exact part lost convicts its provider; one that lost on the
            // tolerance alone is dropped (outvoted), or, undecided, just not taken: neither is
            // blamed.
            for (const auto& [who, key] : results) {
                const bool agrees = key == best;
                const bool proven = exact_part(key) != best_exact;
                const char* outcome = agrees      ? "agreed"
                                      : proven    ? "disagreed"
                                      : undecided ? "undecided"
                                                  : "outvoted";
                YAFRID_TRY(
                    exec(op,
                         "INSERT INTO validation_events (at_ms, unit_id, provider_id, outcome) "
                         "VALUES (?, ?, ?, ?)",
                         now_ms, unit_id, who, outcome));
                if (agrees) {
                    YAFRID_TRY(
                        exec(op, "UPDATE providers SET agreed = agreed + 1 WHERE id = ?", who));
                } else if (proven) {
                    YAFRID_TRY(convict_locked(op, who, now_ms, &result));
                } else if (!undecided) {
                    result.outvoted.push_back(who);
                }
            }
        }
        std::string winner;
        for (const auto& [who, key] : results)
            if (key == best && winner.empty()) winner = who;
        auto ready = finish_unit_locked(op, unit_id, project_id, winner, now_ms);
        if (!ready.ok()) return ready.error();
        result.project_ready = *ready;
        result.analysis_ready = kind == unit_kind_name(UnitKind::kAnalysis);
        result.outcome = CompleteOutcome::kAccepted;
        return result;
    });
}

Result<std::vector<std::string>> SqlStore::settle_waiting_units(int64_t before_ms, int64_t now_ms) {
    constexpr std::string_view op = "settle_waiting_units";
    return transaction(op, [&]() -> Result<std::vector<std::string>> {
        // Queued units that have results, all equal, the last older than before_ms.
        std::vector<std::tuple<int64_t, std::string, std::string>> waiting;
        YAFRID_TRY(query(
            op,
            "SELECT u.id, u.project_id, MIN(r.provider_id) FROM work_units u "
            "JOIN unit_results r ON r.unit_id = u.id "
            "WHERE u.state = 'queued' GROUP BY u.id, u.project_id "
            // (by the agreement keys' exact parts: results that differ only in measured times
            // settle too, with one of them)
            "HAVING COUNT(DISTINCT CASE WHEN r.agreement = '' THEN r.result_hash "
            "WHEN instr(r.agreement, '|') > 0 "
            "THEN substr(r.agreement, 1, instr(r.agreement, '|') - 1) "
            "ELSE r.agreement END) = 1 AND MAX(r.at_ms) < ?",
            [&](const SqlRow& s) {
                waiting.emplace_back(column_int64(s, 0), column_text(s, 1), column_text(s, 2));
            },
            before_ms));
        std::vector<std::string> ready;
        for (const auto& [unit, project, provider] : waiting) {
            auto r = finish_unit_locked(op, unit, project, provider, now_ms);
            if (!r.ok()) return r.error();
            if (*r) ready.push_back(project);
        }
        return ready;
    });
}

Result<std::pair<int64_t, int64_t>> SqlStore::validation_counts() {
    constexpr std::string_view op = "validation_counts";
    return locked(op, [&]() -> Result<std::pair<int64_t, int64_t>> {
        std::pair<int64_t, int64_t> out{0, 0};
        YAFRID_TRY(query(op,
                         "SELECT COUNT(DISTINCT unit_id), "
                         "COALESCE(SUM(CASE WHEN outcome = 'disagreed' THEN 1 ELSE 0 END), 0) "
                         "FROM validation_events",
                         [&](const SqlRow& s) {
                             out.first = column_int64(s, 0);
                             out.second = column_int64(s, 1);
                         }));
        return out;
    });
}

Result<int> SqlStore::requeue_units(const std::string& project_id,
                                    const std::vector<int64_t>& unit_ids, int64_t now_ms) {
    constexpr std::string_view op = "requeue_units";
    return transaction(op, [&]() -> Result<int> {
        int n = 0;
        for (int64_t id : unit_ids) {
            YAFRID_TRY(exec(op, "DELETE FROM unit_results WHERE unit_id = ?", id));
            Result<int> changed =
                exec(op,
                     "UPDATE work_units SET state = 'queued', lease = '', deadline_ms = 0, "
                     "result_hash = '', finished_ms = 0, scheduling = 'queue' "
                     "WHERE id = ? AND project_id = ?",
                     id, project_id);
            if (!changed.ok()) return changed.error();
            n += *changed;
        }
        if (n > 0) {
            YAFRID_TRY(exec(op,
                            "UPDATE projects SET state = 'rendering', finished_ms = 0, "
                            "updated_ms = ? WHERE id = ? AND state IN ('composing', 'done')",
                            now_ms, project_id));
        }
        return n;
    });
}

Result<BlobReferences> SqlStore::blob_references() {
    constexpr std::string_view op = "blob_references";
    return locked(op, [&]() -> Result<BlobReferences> {
        BlobReferences out;
        YAFRID_TRY(query(op, "SELECT DISTINCT manifest_hash FROM projects",
                         [&](const SqlRow& s) { out.manifests.push_back(column_text(s, 0)); }));
        YAFRID_TRY(query(op,
                         "SELECT result_hash FROM work_units WHERE result_hash <> '' "
                         "UNION SELECT result_hash FROM unit_results "
                         "UNION SELECT exr_hash FROM frame_results "
                         "UNION SELECT png_hash FROM frame_results",
                         [&](const SqlRow& s) { out.results.push_back(column_text(s, 0)); }));
        return out;
    });
}

Result<std::pair<int64_t, int64_t>> SqlStore::open_work_of(const std::string& owner_id) {
    constexpr std::string_view op = "open_work_of";
    return locked(op, [&]() -> Result<std::pair<int64_t, int64_t>> {
        std::pair<int64_t, int64_t> out{0, 0};
        YAFRID_TRY(query(
            op,
            "SELECT COUNT(*), COALESCE(SUM((SELECT COUNT(*) FROM work_units u "
            "WHERE u.project_id = p.id AND u.state IN ('queued', 'leased')) + p.units_pending), 0) "
            "FROM projects p WHERE p.owner_id = ? AND p.state IN ('queued', 'rendering', "
            "'composing')",
            [&](const SqlRow& s) {
                out.first = column_int64(s, 0);
                out.second = column_int64(s, 1);
            },
            owner_id));
        return out;
    });
}

Result<FailOutcome> SqlStore::fail_unit(int64_t unit_id, const std::string& provider_id,
                                        const std::string& lease, const std::string& error,
                                        const FailurePolicy& policy, int64_t now_ms) {
    constexpr std::string_view op = "fail_unit";
    return transaction(op, [&]() -> Result<FailOutcome> {
        bool holds_lease = false;
        std::string project_id;
        YAFRID_TRY(query(
            op,
            "SELECT project_id FROM work_units "
            "WHERE id = ? AND state = 'leased' AND provider_id = ? AND lease = ?",
            [&](const SqlRow& s) {
                holds_lease = true;
                project_id = column_text(s, 0);
            },
            unit_id, provider_id, lease));
        if (!holds_lease) return FailOutcome::kStale;

        YAFRID_TRY(exec(op,
                        "INSERT INTO unit_failures (unit_id, provider_id, error, at_ms) "
                        "VALUES (?, ?, ?, ?)",
                        unit_id, provider_id, error, now_ms));
        YAFRID_TRY(exec(op, "UPDATE providers SET units_failed = units_failed + 1 WHERE id = ?",
                        provider_id));
        YAFRID_TRY(exec(op,
                        "UPDATE work_units SET state = 'queued', lease = '', deadline_ms = 0, "
                        "error = ? WHERE id = ?",
                        error, unit_id));

        int64_t providers_failed = 0;
        YAFRID_TRY(query(
            op, "SELECT COUNT(DISTINCT provider_id) FROM unit_failures WHERE unit_id = ?",
            [&](const SqlRow& s) { providers_failed = column_int64(s, 0); }, unit_id));
        if (providers_failed >= policy.providers_before_project_fails) {
            std::string message =
                fmt::format("work unit {} failed on {} providers; last error from {}: {}", unit_id,
                            providers_failed, provider_id, error);
            YAFRID_TRY(exec(op,
                            "UPDATE projects SET state = 'failed', error = ?, updated_ms = ?, "
                            "finished_ms = ? WHERE id = ? AND state IN ('queued', 'rendering')",
                            message, now_ms, now_ms, project_id));
            YAFRID_TRY(exec(op,
                            "UPDATE work_units SET state = 'failed', lease = '', deadline_ms = 0, "
                            "finished_ms = ? WHERE project_id = ? AND state IN ('queued', "
                            "'leased')",
                            now_ms, project_id));
            return FailOutcome::kProjectFailed;
        }

        int64_t provider_failures = 0;
        YAFRID_TRY(query(
            op,
            "SELECT COUNT(*) FROM unit_failures f JOIN work_units u ON u.id = f.unit_id "
            "WHERE f.provider_id = ? AND u.project_id = ?",
            [&](const SqlRow& s) { provider_failures = column_int64(s, 0); }, provider_id,
            project_id));
        if (provider_failures >= policy.failures_before_blocklist) {
            YAFRID_TRY(exec(op,
                            "INSERT INTO blocklist (project_id, provider_id) VALUES (?, ?) "
                            "ON CONFLICT (project_id, provider_id) DO NOTHING",
                            project_id, provider_id));
            return FailOutcome::kProviderBlocklisted;
        }
        return FailOutcome::kRequeued;
    });
}

Result<int> SqlStore::release_provider_units(const std::string& provider_id) {
    constexpr std::string_view op = "release_provider_units";
    return announce(op, locked(op, [&] {
                        return exec(
                            op,
                            "UPDATE work_units SET state = 'queued', lease = '', deadline_ms = 0 "
                            "WHERE state = 'leased' AND provider_id = ?",
                            provider_id);
                    }));
}

// SqlStore Providers
Result<bool> SqlStore::was_leased_to(int64_t unit_id, const std::string& provider_id) {
    constexpr std::string_view op = "was_leased_to";
    return locked(op, [&]() -> Result<bool> {
        bool found = false;
        YAFRID_TRY(query(
            op, "SELECT 1 FROM unit_leases WHERE unit_id = ? AND provider_id = ?",
            [&](const SqlRow&) { found = true; }, unit_id, provider_id));
        return found;
    });
}

Result<int> SqlStore::blocked_machines_of(const std::string& owner_id) {
    constexpr std::string_view op = "blocked_machines_of";
    return locked(op, [&]() -> Result<int> {
        int n = 0;
        YAFRID_TRY(query(
            op, "SELECT COUNT(*) FROM providers WHERE owner_id = ? AND blocked = 1",
            [&](const SqlRow& s) { n = column_int(s, 0); }, owner_id));
        return n;
    });
}

Result<bool> SqlStore::unblock_provider(const std::string& id) {
    constexpr std::string_view op = "unblock_provider";
    return announce(
        op, locked(op, [&]() -> Result<bool> {
            auto n = exec(
                op, "UPDATE providers SET blocked = 0, agreed = 0 WHERE id = ? AND blocked = 1",
                id);
            if (!n.ok()) return n.error();
            return *n == 1;
        }));
}

Result<WorkScope> SqlStore::work_scope_of(const std::string& provider_id) {
    constexpr std::string_view op = "work_scope_of";
    return locked(op, [&]() -> Result<WorkScope> {
        WorkScope scope;
        bool known = false, blocked = false;
        YAFRID_TRY(query(
            op,
            "SELECT q.blocked, COALESCE(o.public_work, 1) FROM providers q "
            "LEFT JOIN users o ON o.id = q.owner_id WHERE q.id = ?",
            [&](const SqlRow& s) {
                known = true;
                blocked = column_int(s, 0) != 0;
                scope.public_work = column_int(s, 1) != 0;
            },
            provider_id));
        if (!known || blocked) return WorkScope{false, {}};
        YAFRID_TRY(query(
            op,
            "SELECT m.group_id FROM providers q JOIN group_members m ON m.user_id = q.owner_id "
            "WHERE q.id = ? AND m.state = 'active'",
            [&](const SqlRow& s) { scope.groups.insert(column_text(s, 0)); }, provider_id));
        return scope;
    });
}

Status SqlStore::create_provider(const ProviderRecord& p) {
    constexpr std::string_view op = "create_provider";
    if (p.id.empty()) return store_error(ErrorCode::kInvalidArgument, op, "the provider has no id");
    return locked(op, [&]() -> Status {
        YAFRID_TRY(exec(op,
                        "INSERT INTO providers (" YAFRID_PROVIDER_COLUMNS
                        ") VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        p.id, p.name, p.token_hash, p.threads, p.speed, p.created_ms,
                        p.last_seen_ms, p.left, p.units_done, p.units_failed, p.cpu_seconds,
                        p.owner_id, p.build, p.agreed, p.disagreed, p.blocked));
        return Status();
    });
}

Result<std::optional<ProviderRecord>> SqlStore::get_provider(const std::string& id) {
    constexpr std::string_view op = "get_provider";
    return locked(op, [&]() -> Result<std::optional<ProviderRecord>> {
        std::optional<ProviderRecord> provider;
        YAFRID_TRY(query(
            op, "SELECT " YAFRID_PROVIDER_COLUMNS " FROM providers WHERE id = ?",
            [&](const SqlRow& s) { provider = read_provider(s); }, id));
        return provider;
    });
}

Result<std::vector<ProviderRecord>> SqlStore::list_providers() {
    constexpr std::string_view op = "list_providers";
    return locked(op, [&]() -> Result<std::vector<ProviderRecord>> {
        std::vector<ProviderRecord> providers;
        YAFRID_TRY(
            query(op, "SELECT " YAFRID_PROVIDER_COLUMNS " FROM providers ORDER BY created_ms, id",
                  [&](const SqlRow& s) { providers.push_back(read_provider(s)); }));
        return providers;
    });
}

Result<std::vector<ProviderListing>> SqlStore::list_providers_page(const std::string& owner_id,
                                                                   const std::string& after,
                                                                   int limit) {
    constexpr std::string_view op = "list_providers_page";
    const int64_t cap = limit > 0 ? int64_t(limit) : int64_t(1) << 62;
    return locked(op, [&]() -> Result<std::vector<ProviderListing>> {
        auto after_ms = page_start(op, "SELECT created_ms FROM providers WHERE id = ?", after,
                                   "no provider '{}'");
        if (!after_ms.ok()) return after_ms.error();
        std::vector<ProviderListing> out;
        // The unit each holds, by the same index as leased_unit_of (provider, state): one
        // statement for the page, not two per machine.
        YAFRID_TRY(query(
            op,
            "SELECT " YAFRID_PROVIDER_COLUMNS
            ", COALESCE((SELECT u.id FROM work_units u WHERE u.provider_id = p.id AND u.state = "
            "'leased' ORDER BY u.id LIMIT 1), 0), COALESCE((SELECT u.project_id FROM work_units u "
            "WHERE u.provider_id = p.id AND u.state = 'leased' ORDER BY u.id LIMIT 1), '') "
            "FROM providers p WHERE (? = '' OR owner_id = ?) AND (created_ms > ? OR (created_ms "
            "= ? AND id > ?)) ORDER BY created_ms, id LIMIT ?",
            [&](const SqlRow& s) {
                ProviderListing l;
                l.record = read_provider(s);
                if (int64_t unit = column_int64(s, 16); unit > 0) {
                    l.unit_id = unit;
                    l.project_id = column_text(s, 17);
                }
                out.push_back(std::move(l));
            },
            owner_id, owner_id, *after_ms, *after_ms, after, cap));
        return out;
    });
}

Result<bool> SqlStore::touch_provider(const std::string& id, int64_t now_ms, double speed) {
    constexpr std::string_view op = "touch_provider";
    return locked(op, [&]() -> Result<bool> {
        Result<int> changed = exec(op,
                                   "UPDATE providers SET last_seen_ms = ?, has_left = 0, "
                                   "speed = CASE WHEN ? > 0 THEN ? ELSE speed END WHERE id = ?",
                                   now_ms, speed, speed, id);
        if (!changed.ok()) return changed.error();
        return *changed > 0;
    });
}

Result<bool> SqlStore::set_provider_left(const std::string& id, bool left) {
    constexpr std::string_view op = "set_provider_left";
    return locked(op, [&]() -> Result<bool> {
        Result<int> changed = exec(op, "UPDATE providers SET has_left = ? WHERE id = ?", left, id);
        if (!changed.ok()) return changed.error();
        return *changed > 0;
    });
}

Result<std::optional<int64_t>> SqlStore::leased_unit_of(const std::string& provider_id) {
    constexpr std::string_view op = "leased_unit_of";
    return locked(op, [&]() -> Result<std::optional<int64_t>> {
        std::optional<int64_t> unit;
        YAFRID_TRY(query(
            op,
            "SELECT id FROM work_units WHERE provider_id = ? AND state = 'leased' "
            "ORDER BY id LIMIT 1",
            [&](const SqlRow& s) { unit = column_int64(s, 0); }, provider_id));
        return unit;
    });
}

// SqlStore Statistics
// Render Groups

namespace {
std::optional<MemberState> parse_member_state(const std::string& s) {
    for (MemberState m : {MemberState::kInvited, MemberState::kRequested, MemberState::kActive})
        if (s == member_state_name(m)) return m;
    return std::nullopt;
}
GroupRecord read_group(const SqlRow& s) {
    return GroupRecord{column_text(s, 0), column_text(s, 1), column_text(s, 2), column_int64(s, 3)};
}
}  // namespace

Status SqlStore::create_group(const GroupRecord& g) {
    constexpr std::string_view op = "create_group";
    return locked(op, [&]() -> Status {
        bool taken = false;
        YAFRID_TRY(query(
            op, "SELECT 1 FROM render_groups WHERE name = ?", [&](const SqlRow&) { taken = true; },
            g.name));
        if (taken) return make_error(ErrorCode::kConflict, "the group name '{}' is taken", g.name);
        YAFRID_TRY(exec(op,
                        "INSERT INTO render_groups (id, name, owner_id, created_ms) "
                        "VALUES (?, ?, ?, ?)",
                        g.id, g.name, g.owner_id, g.created_ms));
        return Status();
    });
}

Result<std::optional<GroupRecord>> SqlStore::get_group(const std::string& id) {
    constexpr std::string_view op = "get_group";
    return locked(op, [&]() -> Result<std::optional<GroupRecord>> {
        std::optional<GroupRecord> g;
        YAFRID_TRY(query(
            op, "SELECT id, name, owner_id, created_ms FROM render_groups WHERE id = ?",
            [&](const SqlRow& s) { g = read_group(s); }, id));
        return g;
    });
}

Result<std::vector<GroupRecord>> SqlStore::groups_of(const std::string& user_id) {
    constexpr std::string_view op = "groups_of";
    return locked(op, [&]() -> Result<std::vector<GroupRecord>> {
        std::vector<GroupRecord> out;
        YAFRID_TRY(query(
            op,
            "SELECT id, name, owner_id, created_ms FROM render_groups g WHERE owner_id = ? "
            "OR EXISTS (SELECT 1 FROM group_members m WHERE m.group_id = g.id AND m.user_id = ?) "
            "ORDER BY created_ms, id",
            [&](const SqlRow& s) { out.push_back(read_group(s)); }, user_id, user_id));
        return out;
    });
}

Result<std::vector<GroupMember>> SqlStore::members(const std::string& group_id) {
    constexpr std::string_view op = "members";
    return locked(op, [&]() -> Result<std::vector<GroupMember>> {
        std::vector<GroupMember> out;
        YAFRID_TRY(query(
            op,
            "SELECT m.group_id, m.user_id, u.name, u.role, m.state FROM group_members m "
            "JOIN users u ON u.id = m.user_id WHERE m.group_id = ? ORDER BY u.name",
            [&](const SqlRow& s) -> Status {
                GroupMember m;
                m.group_id = column_text(s, 0);
                m.user_id = column_text(s, 1);
                m.user_name = column_text(s, 2);
                auto role = parse_role(column_text(s, 3));
                auto state = parse_member_state(column_text(s, 4));
                if (!role || !state)
                    return make_error(ErrorCode::kInternal, "group {}: a damaged membership",
                                      group_id);
                m.role = *role;
                m.state = *state;
                out.push_back(std::move(m));
                return Status();
            },
            group_id));
        return out;
    });
}

Status SqlStore::set_member(const std::string& group_id, const std::string& user_id,
                            MemberState state) {
    constexpr std::string_view op = "set_member";
    return announce(
        op, locked(op, [&]() -> Status {
            YAFRID_TRY(exec(op,
                            "INSERT INTO group_members (group_id, user_id, state) VALUES (?, ?, ?) "
                            "ON CONFLICT (group_id, user_id) DO UPDATE SET state = excluded.state",
                            group_id, user_id, member_state_name(state)));
            return Status();
        }));
}

Result<bool> SqlStore::remove_member(const std::string& group_id, const std::string& user_id) {
    constexpr std::string_view op = "remove_member";
    return announce(op, locked(op, [&]() -> Result<bool> {
                        Result<int> n =
                            exec(op, "DELETE FROM group_members WHERE group_id = ? AND user_id = ?",
                                 group_id, user_id);
                        if (!n.ok()) return n.error();
                        return *n > 0;
                    }));
}

Result<std::optional<MemberState>> SqlStore::membership(const std::string& group_id,
                                                        const std::string& user_id) {
    constexpr std::string_view op = "membership";
    return locked(op, [&]() -> Result<std::optional<MemberState>> {
        std::optional<MemberState> out;
        YAFRID_TRY(query(
            op, "SELECT state FROM group_members WHERE group_id = ? AND user_id = ?",
            [&](const SqlRow& s) { out = parse_member_state(column_text(s, 0)); }, group_id,
            user_id));
        return out;
    });
}

// Accounts

Status SqlStore::create_user(const UserRecord& u) {
    constexpr std::string_view op = "create_user";
    if (u.id.empty() || u.name.empty())
        return store_error(ErrorCode::kInvalidArgument, op, "a user needs an id and a name");
    return locked(op, [&]() -> Status {
        bool taken = false;
        YAFRID_TRY(query(
            op, "SELECT 1 FROM users WHERE name = ?", [&](const SqlRow&) { taken = true; },
            u.name));
        if (taken) return make_error(ErrorCode::kConflict, "the user name '{}' is taken", u.name);
        YAFRID_TRY(exec(
            op, "INSERT INTO users (" YAFRID_USER_COLUMNS ") VALUES (?, ?, ?, ?, ?, ?, ?)", u.id,
            u.name, role_name(u.role), u.password_hash, u.disabled, u.created_ms, u.public_work));
        return Status();
    });
}

Result<std::optional<UserRecord>> SqlStore::get_user(const std::string& id) {
    constexpr std::string_view op = "get_user";
    return locked(op, [&]() -> Result<std::optional<UserRecord>> {
        std::optional<UserRecord> user;
        YAFRID_TRY(query(
            op, "SELECT " YAFRID_USER_COLUMNS " FROM users WHERE id = ?",
            [&](const SqlRow& s) -> Status {
                auto u = read_user(s);
                if (!u.ok()) return u.error();
                user = std::move(u.value());
                return Status();
            },
            id));
        return user;
    });
}

Result<std::optional<UserRecord>> SqlStore::find_user(const std::string& name) {
    constexpr std::string_view op = "find_user";
    return locked(op, [&]() -> Result<std::optional<UserRecord>> {
        std::optional<UserRecord> user;
        YAFRID_TRY(query(
            op, "SELECT " YAFRID_USER_COLUMNS " FROM users WHERE name = ?",
            [&](const SqlRow& s) -> Status {
                auto u = read_user(s);
                if (!u.ok()) return u.error();
                user = std::move(u.value());
                return Status();
            },
            name));
        return user;
    });
}

Result<std::vector<UserRecord>> SqlStore::list_users() {
    constexpr std::string_view op = "list_users";
    return locked(op, [&]() -> Result<std::vector<UserRecord>> {
        std::vector<UserRecord> users;
        YAFRID_TRY(query(op, "SELECT " YAFRID_USER_COLUMNS " FROM users ORDER BY created_ms, name",
                         [&](const SqlRow& s) -> Status {
                             auto u = read_user(s);
                             if (!u.ok()) return u.error();
                             users.push_back(std::move(u.value()));
                             return Status();
                         }));
        return users;
    });
}

Result<bool> SqlStore::update_user(const UserRecord& u) {
    constexpr std::string_view op = "update_user";
    return locked(op, [&]() -> Result<bool> {
        Result<int> changed =
            exec(op,
                 "UPDATE users SET role = ?, password_hash = ?, disabled = ?, public_work = ? "
                 "WHERE id = ?",
                 role_name(u.role), u.password_hash, u.disabled, u.public_work, u.id);
        if (!changed.ok()) return changed.error();
        return *changed > 0;
    });
}

Result<bool> SqlStore::change_password_hash(const std::string& user_id, const std::string& old_hash,
                                            const std::string& new_hash,
                                            const std::string& keep_token_id) {
    constexpr std::string_view op = "change_password_hash";
    return transaction(op, [&]() -> Result<bool> {
        Result<int> changed = exec(op,
                                   "UPDATE users SET password_hash = ? WHERE id = ? AND "
                                   "password_hash = ? AND disabled = 0",
                                   new_hash, user_id, old_hash);
        if (!changed.ok()) return changed.error();
        if (*changed == 0) return false;
        YAFRID_TRY(exec(op, "DELETE FROM api_tokens WHERE user_id = ? AND id <> ?", user_id,
                        keep_token_id));
        return true;
    });
}

Status SqlStore::create_token(const TokenRecord& t) {
    constexpr std::string_view op = "create_token";
    return locked(op, [&]() -> Status {
        YAFRID_TRY(exec(
            op, "INSERT INTO api_tokens (" YAFRID_TOKEN_COLUMNS ") VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            t.id, t.user_id, t.token_hash, t.label, t.session, t.csrf_hash, t.created_ms,
            t.expires_ms));
        return Status();
    });
}

Result<std::optional<TokenRecord>> SqlStore::find_token(const std::string& token_hash) {
    constexpr std::string_view op = "find_token";
    return locked(op, [&]() -> Result<std::optional<TokenRecord>> {
        std::optional<TokenRecord> token;
        YAFRID_TRY(query(
            op, "SELECT " YAFRID_TOKEN_COLUMNS " FROM api_tokens WHERE token_hash = ?",
            [&](const SqlRow& s) { token = read_token(s); }, token_hash));
        return token;
    });
}

Result<std::vector<TokenRecord>> SqlStore::list_tokens(const std::string& user_id) {
    constexpr std::string_view op = "list_tokens";
    return locked(op, [&]() -> Result<std::vector<TokenRecord>> {
        std::vector<TokenRecord> tokens;
        YAFRID_TRY(query(
            op,
            "SELECT " YAFRID_TOKEN_COLUMNS
            " FROM api_tokens WHERE user_id = ? ORDER BY created_ms, id",
            [&](const SqlRow& s) { tokens.push_back(read_token(s)); }, user_id));
        return tokens;
    });
}

Result<bool> SqlStore::delete_token(const std::string& user_id, const std::string& token_id) {
    constexpr std::string_view op = "delete_token";
    return locked(op, [&]() -> Result<bool> {
        Result<int> changed =
            exec(op, "DELETE FROM api_tokens WHERE user_id = ? AND id = ?", user_id, token_id);
        if (!changed.ok()) return changed.error();
        return *changed > 0;
    });
}

Result<int> SqlStore::delete_user_tokens(const std::string& user_id) {
    constexpr std::string_view op = "delete_user_tokens";
    return locked(op, [&]() -> Result<int> {
        return exec(op, "DELETE FROM api_tokens WHERE user_id = ?", user_id);
    });
}

Result<int> SqlStore::delete_expired_tokens(int64_t now_ms) {
    constexpr std::string_view op = "delete_expired_tokens";
    return locked(op, [&]() -> Result<int> {
        return exec(op, "DELETE FROM api_tokens WHERE expires_ms <= ?", now_ms);
    });
}

Result<SystemStats> SqlStore::system_stats(int64_t now_ms, int64_t online_window_ms) {
    constexpr std::string_view op = "system_stats";
    const int64_t seen_since = now_ms - online_window_ms;
    // One statement, so the figures come from one snapshot.
    return locked(op, [&]() -> Result<SystemStats> {
        SystemStats stats;
        YAFRID_TRY(query(
            op,
            R"sql(
SELECT
    (SELECT COUNT(*) FROM providers),
    (SELECT COUNT(*) FROM providers WHERE has_left = 0 AND last_seen_ms >= ?),
    (SELECT COUNT(*) FROM providers p WHERE p.has_left = 0 AND p.last_seen_ms >= ?
        AND EXISTS (SELECT 1 FROM work_units u WHERE u.state = 'leased' AND u.provider_id = p.id)),
    (SELECT COUNT(*) FROM projects WHERE state = 'queued'),
    (SELECT COUNT(*) FROM projects WHERE state = 'rendering'),
    (SELECT COUNT(*) FROM projects WHERE state = 'done'),
    (SELECT COUNT(*) FROM projects WHERE state = 'failed'),
    (SELECT COUNT(*) FROM work_units WHERE state = 'queued'),
    (SELECT COUNT(*) FROM work_units WHERE state = 'leased'),
    (SELECT COUNT(*) FROM work_units WHERE state = 'done'),
    (SELECT COUNT(*) FROM work_units WHERE state = 'failed')
)sql",
            [&](const SqlRow& s) {
                stats.providers_total = column_int(s, 0);
                stats.providers_online = column_int(s, 1);
                stats.providers_busy = column_int(s, 2);
                stats.projects_queued = column_int(s, 3);
                stats.projects_rendering = column_int(s, 4);
                stats.projects_done = column_int(s, 5);
                stats.projects_failed = column_int(s, 6);
                stats.units_queued = column_int(s, 7);
                stats.units_leased = column_int(s, 8);
                stats.units_done = column_int64(s, 9);
                stats.units_failed = column_int64(s, 10);
            },
            seen_since, seen_since));
        return stats;
    });
}

Result<int64_t> SqlStore::units_done_between(int64_t from_ms, int64_t to_ms) {
    constexpr std::string_view op = "units_done_between";
    return locked(op, [&]() -> Result<int64_t> {
        int64_t n = 0;
        YAFRID_TRY(query(
            op,
            "SELECT COUNT(*) FROM work_units WHERE state = 'done' AND finished_ms >= ? AND "
            "finished_ms < ?",
            [&](const SqlRow& s) { n = column_int64(s, 0); }, from_ms, to_ms));
        return n;
    });
}

Result<std::vector<MachineBucket>> SqlStore::machine_history(const std::string& provider_id,
                                                             int64_t since_ms, int64_t bucket_ms) {
    constexpr std::string_view op = "machine_history";
    if (bucket_ms <= 0) return make_error(ErrorCode::kInvalidArgument, "bucket_ms must be > 0");
    return locked(op, [&]() -> Result<std::vector<MachineBucket>> {
        std::vector<MachineBucket> out;
        YAFRID_TRY(query(
            op,
            "SELECT (finished_ms - ?) / ?, COUNT(*), COALESCE(SUM(cpu_seconds), 0) FROM work_units "
            "WHERE state = 'done' AND provider_id = ? AND finished_ms >= ? GROUP BY 1 ORDER BY 1",
            [&](const SqlRow& s) {
                out.push_back(MachineBucket{since_ms + column_int64(s, 0) * bucket_ms,
                                            column_int64(s, 1), column_double(s, 2)});
            },
            since_ms, bucket_ms, provider_id, since_ms));
        return out;
    });
}

Status SqlStore::add_stats_sample(const StatsSample& x, int64_t keep_since_ms) {
    constexpr std::string_view op = "add_stats_sample";
    return transaction(op, [&]() -> Status {
        YAFRID_TRY(exec(op,
                        "INSERT INTO stats_samples (t_ms, providers_online, "
                        "providers_busy, projects_queued, projects_rendering, units_queued, "
                        "units_leased, units_done, lease_expiries, validation_failures) VALUES "
                        "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT (t_ms) DO UPDATE SET "
                        "providers_online = excluded.providers_online, "
                        "providers_busy = excluded.providers_busy, "
                        "projects_queued = excluded.projects_queued, "
                        "projects_rendering = excluded.projects_rendering, "
                        "units_queued = excluded.units_queued, "
                        "units_leased = excluded.units_leased, units_done = excluded.units_done, "
                        "lease_expiries = excluded.lease_expiries, "
                        "validation_failures = excluded.validation_failures",
                        x.t_ms, x.providers_online, x.providers_busy, x.projects_queued,
                        x.projects_rendering, x.units_queued, x.units_leased, x.units_done,
                        x.lease_expiries, x.validation_failures));
        YAFRID_TRY(exec(op, "DELETE FROM stats_samples WHERE t_ms < ?", keep_since_ms));
        return Status();
    });
}

Result<std::vector<StatsSample>> SqlStore::stats_samples(int64_t since_ms, int limit) {
    constexpr std::string_view op = "stats_samples";
    return locked(op, [&]() -> Result<std::vector<StatsSample>> {
        std::vector<StatsSample> out;
        // The newest `limit`, returned oldest first.
        YAFRID_TRY(query(
            op,
            "SELECT * FROM (SELECT t_ms, providers_online, providers_busy, projects_queued, "
            "projects_rendering, units_queued, units_leased, units_done, lease_expiries, "
            "validation_failures FROM stats_samples WHERE t_ms > ? ORDER BY t_ms DESC LIMIT ?) AS "
            "newest ORDER BY t_ms",
            [&](const SqlRow& s) {
                StatsSample x;
                x.t_ms = column_int64(s, 0);
                x.providers_online = column_int(s, 1);
                x.providers_busy = column_int(s, 2);
                x.projects_queued = column_int(s, 3);
                x.projects_rendering = column_int(s, 4);
                x.units_queued = column_int(s, 5);
                x.units_leased = column_int(s, 6);
                x.units_done = column_int64(s, 7);
                x.lease_expiries = column_int64(s, 8);
                x.validation_failures = column_int64(s, 9);
                out.push_back(x);
            },
            since_ms, limit));
        return out;
    });
}

#undef YAFRID_PROJECT_COLUMNS
#undef YAFRID_UNIT_DATA_COLUMNS
#undef YAFRID_UNIT_COLUMNS
#undef YAFRID_PROVIDER_COLUMNS
#undef YAFRID_USER_COLUMNS
#undef YAFRID_TOKEN_COLUMNS

}  // namespace

Result<std::unique_ptr<Store>> open_sqlite_store(const std::filesystem::path& path) {
    try {
        auto db = open_sqlite_db(path);
        if (!db.ok()) return db.error();
        return SqlStore::open(std::move(*db), path.string());
    } catch (const std::exception& e) {
        return make_error(ErrorCode::kInternal, "store: open {}: {}", path.string(), e.what());
    }
}

Result<std::unique_ptr<Store>> open_postgres_store(const std::string& conninfo) {
    try {
        auto db = open_postgres_db(conninfo);
        if (!db.ok()) return db.error();
        return SqlStore::open(std::move(*db), "PostgreSQL");
    } catch (const std::exception& e) {
        return make_error(ErrorCode::kInternal, "store: open PostgreSQL: {}", e.what());
    }
}

}  // namespace yafrid
