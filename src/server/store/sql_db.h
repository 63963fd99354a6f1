// The database engines under the SQL Store: one connection to SQLite or to PostgreSQL, running the
// store's portable SQL with its parameters, and transactions that serialize writers.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <variant>

#include "util/error.h"

namespace yafrid {

// One row of a query's answer.
class SqlRow {
  public:
    virtual ~SqlRow() = default;
    virtual std::string text(int column) const = 0;
    virtual int64_t int64(int column) const = 0;  // a boolean reads as 0 or 1
    virtual double real(int column) const = 0;
};

inline std::string column_text(const SqlRow& r, int i) { return r.text(i); }
inline int64_t column_int64(const SqlRow& r, int i) { return r.int64(i); }
inline int column_int(const SqlRow& r, int i) { return static_cast<int>(r.int64(i)); }
inline double column_double(const SqlRow& r, int i) { return r.real(i); }

// A statement's parameter. Text is borrowed: it must outlive the call.
using SqlValue = std::variant<int64_t, double, std::string_view>;

using SqlRowFn = std::function<Status(const SqlRow&)>;

class SqlDb {
  public:
    virtual ~SqlDb() = default;
    // "sqlite" or "postgresql".
    virtual const char* engine() const = 0;
    // Runs one statement of the store's SQL: parameters are `?` (in order) or `?N`; on_row (may be
    // empty) sees each row. Returns the number of rows the statement changed.
    virtual Result<int64_t> run(std::string_view op, const char* sql,
                                std::span<const SqlValue> args, const SqlRowFn& on_row) = 0;
    // Constant SQL without parameters, possibly several statements.
    virtual Status exec_script(std::string_view op, const char* sql) = 0;
    // A schema migration's script (written for SQLite) in this engine's dialect.
    virtual std::string migration_sql(const char* sql) const = 0;
    // A write transaction that no other writer, in this process or another sharing the database,
    // runs beside: SQLite's BEGIN IMMEDIATE, PostgreSQL's transaction-scoped advisory lock.
    virtual Status begin(std::string_view op) = 0;
    virtual Status commit(std::string_view op) = 0;
    virtual void rollback_if_open() = 0;
    // Whether the database answers now, at once: one try to open a lost connection again, no
    // back-off (health checks must not hang).
    virtual Status ping(std::string_view op) {
        Result<int64_t> ran = run(op, "SELECT 1", {}, {});
        if (!ran.ok()) return ran.error();
        return Status();
    }
    // Another server's commits: `on_change` is called (from a thread of the SqlDb's) after
    // another process on the database committed a write transaction or called notify().
    virtual Status listen(std::function<void()> on_change) {
        (void)on_change;
        return Status();
    }
    // Tells the listening processes that a write outside a transaction changed something (write
    // transactions tell by themselves, at their commit).
    virtual void notify(std::string_view op) { (void)op; }
    // Connections lost and opened again since the start.
    virtual int64_t reconnects() const { return 0; }
};

// SQLite in WAL mode at `path` (its folder is made if missing).
Result<std::unique_ptr<SqlDb>> open_sqlite_db(const std::filesystem::path& path);
// A PostgreSQL server, by a libpq connection string or URI (postgresql://user@host:port/db).
Result<std::unique_ptr<SqlDb>> open_postgres_db(const std::string& conninfo);

}  // namespace yafrid
