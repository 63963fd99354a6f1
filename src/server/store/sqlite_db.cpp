// SqlDb on SQLite: one connection in WAL mode, statements prepared once by their SQL text.
#include <sqlite3.h>

#include <string>
#include <unordered_map>

#include "server/store/sql_db.h"

namespace yafrid {

namespace {

namespace fs = std::filesystem;

constexpr int kBusyTimeoutMs = 5000;  // wait this long for another process's write lock

ErrorCode error_code_of(int sqlite_code) {
    switch (sqlite_code & 0xff) {
        case SQLITE_CONSTRAINT:
        case SQLITE_MISMATCH:
        case SQLITE_TOOBIG:
            return ErrorCode::kInvalidArgument;
        case SQLITE_BUSY:
        case SQLITE_LOCKED:
        case SQLITE_IOERR:
        case SQLITE_FULL:
        case SQLITE_CANTOPEN:
        case SQLITE_CORRUPT:
        case SQLITE_NOTADB:
        case SQLITE_READONLY:
        case SQLITE_PERM:
        case SQLITE_PROTOCOL:
        case SQLITE_NOLFS:
            return ErrorCode::kIo;
        case SQLITE_AUTH:
            return ErrorCode::kPermission;
        default:
            return ErrorCode::kInternal;
    }
}

Error store_error(ErrorCode code, std::string_view op, std::string_view message) {
    return make_error(code, "store: {}: {}", op, message);
}

class SqliteRow final : public SqlRow {
  public:
    explicit SqliteRow(sqlite3_stmt* s) : s_(s) {}
    std::string text(int i) const override {
        const unsigned char* t = sqlite3_column_text(s_, i);
        if (t == nullptr) return {};
        return std::string(reinterpret_cast<const char*>(t),
                           static_cast<size_t>(sqlite3_column_bytes(s_, i)));
    }
    int64_t int64(int i) const override { return sqlite3_column_int64(s_, i); }
    double real(int i) const override { return sqlite3_column_double(s_, i); }

  private:
    sqlite3_stmt* s_;
};

// Resets a borrowed statement (and clears its bindings) when it goes out of scope.
class StatementReset {
  public:
    explicit StatementReset(sqlite3_stmt* s) : s_(s) {}
    ~StatementReset() {
        sqlite3_reset(s_);
        sqlite3_clear_bindings(s_);
    }
    StatementReset(const StatementReset&) = delete;
    StatementReset& operator=(const StatementReset&) = delete;

  private:
    sqlite3_stmt* s_;
};

class SqliteDb final : public SqlDb {
  public:
    explicit SqliteDb(sqlite3* db) : db_(db) {}
    ~SqliteDb() override {
        for (auto& [sql, s] : statements_) sqlite3_finalize(s);
        sqlite3_close_v2(db_);
    }
    const char* engine() const override { return "sqlite"; }

    Result<int64_t> run(std::string_view op, const char* sql, std::span<const SqlValue> args,
                        const SqlRowFn& on_row) override {
        Result<sqlite3_stmt*> prepared = prepare(op, sql);
        if (!prepared.ok()) return prepared.error();
        sqlite3_stmt* s = *prepared;
        StatementReset reset(s);
        int index = 0;
        for (const SqlValue& v : args) {
            ++index;
            int rc = SQLITE_OK;
            if (const int64_t* i = std::get_if<int64_t>(&v)) {
                rc = sqlite3_bind_int64(s, index, static_cast<sqlite3_int64>(*i));
            } else if (const double* d = std::get_if<double>(&v)) {
                rc = sqlite3_bind_double(s, index, *d);
            } else {
                // SQLITE_STATIC: the caller's arguments outlive the statement's use (it is reset
                // and its bindings cleared before this returns).
                std::string_view text = std::get<std::string_view>(v);
                rc = sqlite3_bind_text64(s, index, text.data(), text.size(), SQLITE_STATIC,
                                         SQLITE_UTF8);
            }
            if (rc != SQLITE_OK) return error(op);
        }
        SqliteRow row(s);
        for (;;) {
            int rc = sqlite3_step(s);
            if (rc == SQLITE_DONE) break;
            if (rc != SQLITE_ROW) return error(op);
            if (on_row) {
                Status st = on_row(row);
                if (!st.ok()) return store_error(st.error().code, op, st.error().message);
            }
        }
        return int64_t(sqlite3_changes(db_));
    }

    Status exec_script(std::string_view op, const char* sql) override {
        if (sqlite3_exec(db_, sql, nullptr, nullptr, nullptr) != SQLITE_OK) return error(op);
        return Status();
    }
    std::string migration_sql(const char* sql) const override { return sql; }
    Status begin(std::string_view op) override { return exec_script(op, "BEGIN IMMEDIATE"); }
    Status commit(std::string_view op) override { return exec_script(op, "COMMIT"); }
    void rollback_if_open() override {
        if (sqlite3_get_autocommit(db_) == 0)
            sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    }

    Status configure(std::string_view op) {
        sqlite3_busy_timeout(db_, kBusyTimeoutMs);
        // journal_mode answers with the mode in effect: a file system without shared memory
        // (some network mounts) stays in another mode, and several threads would then block each
        // other.
        std::string mode;
        YAFRID_TRY(run(op, "PRAGMA journal_mode = WAL", {}, [&](const SqlRow& r) {
            mode = r.text(0);
            return Status();
        }));
        if (mode != "wal") {
            return store_error(
                ErrorCode::kUnsupported, op,
                "cannot switch the database to write-ahead logging (journal mode is '" + mode +
                    "'); put it on a local file system");
        }
        YAFRID_TRY(exec_script(op, "PRAGMA foreign_keys = ON"));
        int64_t foreign_keys = 0;
        YAFRID_TRY(run(op, "PRAGMA foreign_keys", {}, [&](const SqlRow& r) {
            foreign_keys = r.int64(0);
            return Status();
        }));
        if (foreign_keys != 1) {
            return store_error(ErrorCode::kUnsupported, op,
                               "this SQLite library does not enforce foreign keys");
        }
        // Statement and savepoint journals in memory, not in temporary files: a batch's
        // savepoints (Store::batch) wrote every page they changed to one (20 % of a batch's time).
        YAFRID_TRY(exec_script(op, "PRAGMA temp_store = MEMORY"));
        return exec_script(op, "PRAGMA synchronous = NORMAL");
    }

  private:
    Error error(std::string_view op) const {
        return store_error(error_code_of(sqlite3_extended_errcode(db_)), op, sqlite3_errmsg(db_));
    }
    Result<sqlite3_stmt*> prepare(std::string_view op, const char* sql) {
        auto it = statements_.find(sql);
        if (it != statements_.end()) return it->second;
        sqlite3_stmt* s = nullptr;
        if (sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr) != SQLITE_OK) {
            return error(op);
        }
        statements_.emplace(sql, s);
        return s;
    }

    sqlite3* db_;
    std::unordered_map<std::string, sqlite3_stmt*> statements_;  // prepared once, by SQL text
};

}  // namespace

Result<std::unique_ptr<SqlDb>> open_sqlite_db(const fs::path& path) {
    const std::string op = "open " + path.string();
    std::error_code ec;
    if (path.has_parent_path() && !fs::exists(path.parent_path(), ec)) {
        fs::create_directories(path.parent_path(), ec);
        if (ec) {
            return store_error(
                ErrorCode::kIo, op,
                "cannot create the folder " + path.parent_path().string() + ": " + ec.message());
        }
    }
    sqlite3* db = nullptr;
    int rc =
        sqlite3_open_v2(path.c_str(), &db,
                        SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) {
        std::string message = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
        sqlite3_close(db);
        return store_error(error_code_of(rc), op, message);
    }
    auto out = std::make_unique<SqliteDb>(db);
    YAFRID_TRY(out->configure(op));
    return std::unique_ptr<SqlDb>(std::move(out));
}

}  // namespace yafrid
