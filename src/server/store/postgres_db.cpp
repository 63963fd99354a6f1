// SqlDb on PostgreSQL (libpq): one connection, statements prepared once by their SQL text, writers
// serialized across every server on the database by a transaction-scoped advisory lock, and a
// lost connection re-opened with back-off.
#include <libpq-fe.h>
#include <poll.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <regex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "server/store/sql_db.h"
#include "util/hash.h"

namespace yafrid {

namespace {

// The advisory lock every write transaction holds: 'YAFR'.
constexpr int64_t kWriteLockKey = 0x59414652;
// A lost connection is re-opened this many times, waiting twice as long each time from the first
// wait (0.1 s: about 6 s in all), before the call fails.
constexpr int kReconnectTries = 6;
constexpr int kFirstReconnectWaitMs = 100;
// Commits that change what servers hand out are announced on this channel; the payload is the
// announcing process's own token, so that it can ignore its own.
constexpr const char* kChannel = "yafrid_changes";
// The listener wakes this often to see whether it should stop.
constexpr int kListenPollMs = 250;
// At most one call of the listener's callback in this time (a busy farm commits thousands of
// results a second).
constexpr int kListenCoalesceMs = 50;

Error store_error(ErrorCode code, std::string_view op, std::string_view message) {
    return make_error(code, "store: {}: {}", op, message);
}

// libpq's messages end in a newline and may hold more (a FATAL line, then a hint): one line.
std::string trimmed(const char* message) {
    std::string m = message ? message : "";
    while (!m.empty() && (m.back() == '\n' || m.back() == ' ')) m.pop_back();
    for (char& c : m)
        if (c == '\n') c = ' ';
    return m;
}

// SQLSTATE classes (PostgreSQL's Appendix A) as the store's error codes.
ErrorCode error_code_of(const char* sqlstate) {
    std::string_view s = sqlstate ? sqlstate : "";
    if (s.size() < 2) return ErrorCode::kIo;  // no server answer: the connection
    std::string_view cls = s.substr(0, 2);
    if (cls == "23" || cls == "22") return ErrorCode::kInvalidArgument;  // constraint, data
    if (cls == "08" || cls == "40" || cls == "53" || cls == "57" || cls == "58")
        return ErrorCode::kIo;  // connection, rollback, resources, operator, system
    if (cls == "28" || s == "42501") return ErrorCode::kPermission;
    return ErrorCode::kInternal;
}

// The store's SQL is written for SQLite; PostgreSQL numbers its parameters ($1), names two
// functions otherwise and takes no INDEXED BY.
std::string to_postgres(const char* sql) {
    std::string out;
    int next = 0;
    for (const char* p = sql; *p; ++p) {
        if (p[0] == '-' && p[1] == '-') {  // a comment, to the end of its line, as it is
            while (p[1] && p[1] != '\n') out += *p++;
            out += *p;
            continue;
        }
        if (*p == '\'') {  // a literal is copied as it is
            out += *p;
            while (p[1] && p[1] != '\'') out += *++p;
            if (p[1]) out += *++p;
            continue;
        }
        if (*p != '?') {
            out += *p;
            continue;
        }
        if (p[1] >= '0' && p[1] <= '9') {
            out += '$';
            while (p[1] >= '0' && p[1] <= '9') out += *++p;
        } else {
            out += '$';
            out += std::to_string(++next);
        }
    }
    static const std::regex instr(R"(\binstr\()", std::regex::icase);
    // SQLite's planner is told which index walks the open projects in order; PostgreSQL's
    // chooses by its statistics and has no such clause.
    static const std::regex indexed_by(R"(\bINDEXED BY \w+)");
    return std::regex_replace(std::regex_replace(out, instr, "strpos("), indexed_by, "");
}

class PgRow final : public SqlRow {
  public:
    PgRow(const PGresult* r, int row) : r_(r), row_(row) {}
    std::string text(int i) const override {
        if (PQgetisnull(r_, row_, i)) return {};
        return std::string(PQgetvalue(r_, row_, i), size_t(PQgetlength(r_, row_, i)));
    }
    int64_t int64(int i) const override {
        if (PQgetisnull(r_, row_, i)) return 0;
        const char* v = PQgetvalue(r_, row_, i);
        if (v[0] == 't' && v[1] == 0) return 1;  // boolean
        if (v[0] == 'f' && v[1] == 0) return 0;
        char* end = nullptr;
        long long n = std::strtoll(v, &end, 10);
        if (end && *end == '.') return int64_t(std::llround(std::strtod(v, nullptr)));  // numeric
        return n;
    }
    double real(int i) const override {
        if (PQgetisnull(r_, row_, i)) return 0;
        return std::strtod(PQgetvalue(r_, row_, i), nullptr);  // also Infinity, NaN
    }

  private:
    const PGresult* r_;
    int row_;
};

struct ResultFree {
    void operator()(PGresult* r) const { PQclear(r); }
};
using PgResult = std::unique_ptr<PGresult, ResultFree>;

class PostgresDb final : public SqlDb {
  public:
    PostgresDb(PGconn* c, std::string conninfo, std::string token)
        : conn_(c), conninfo_(std::move(conninfo)), token_(std::move(token)) {
        PQsetNoticeProcessor(
            conn_, [](void*, const char*) {}, nullptr);
        notify_sql_ = fmt::format("SELECT pg_notify('{}', '{}')", kChannel, token_);
        commit_sql_ = notify_sql_ + "; COMMIT";
    }
    ~PostgresDb() override {
        stop_listening_ = true;
        if (listener_.joinable()) listener_.join();
        PQfinish(conn_);
    }
    const char* engine() const override { return "postgresql"; }

    Result<int64_t> run(std::string_view op, const char* sql, std::span<const SqlValue> args,
                        const SqlRowFn& on_row) override {
        std::vector<std::string> texts(args.size());
        std::vector<const char*> values(args.size());
        for (size_t i = 0; i < args.size(); ++i) {
            const SqlValue& v = args[i];
            if (const int64_t* n = std::get_if<int64_t>(&v)) {
                texts[i] = std::to_string(*n);
            } else if (const double* d = std::get_if<double>(&v)) {
                texts[i] = std::isnan(*d)   ? std::string("NaN")
                           : std::isinf(*d) ? std::string(*d > 0 ? "Infinity" : "-Infinity")
                                            : fmt::format("{}", *d);
            } else {
                std::string_view t = std::get<std::string_view>(v);
                if (t.find('\0') != std::string_view::npos) {
                    return store_error(ErrorCode::kInvalidArgument, op,
                                       fmt::format("parameter {} holds a NUL byte", i + 1));
                }
                texts[i] = std::string(t);
            }
            values[i] = texts[i].c_str();
        }
        for (int attempt = 0;; ++attempt) {
            Result<std::string> name = prepare(op, sql);
            PgResult r;
            if (name.ok()) {
                r.reset(PQexecPrepared(conn_, name->c_str(), int(values.size()), values.data(),
                                       nullptr, nullptr, 0));
            }
            if (name.ok() && r) {
                ExecStatusType st = PQresultStatus(r.get());
                if (st == PGRES_TUPLES_OK || st == PGRES_COMMAND_OK) {
                    if (on_row) {
                        const int rows = PQntuples(r.get());
                        for (int i = 0; i < rows; ++i) {
                            Status row = on_row(PgRow(r.get(), i));
                            if (!row.ok())
                                return store_error(row.error().code, op, row.error().message);
                        }
                    }
                    const char* changed = PQcmdTuples(r.get());
                    return int64_t(changed && *changed ? std::atoll(changed) : 0);
                }
            }
            // Outside a transaction a lost connection is opened again and the statement retried
            // (it had not run); inside one the transaction is lost with it, and so is the call.
            if (PQstatus(conn_) == CONNECTION_BAD && !in_transaction_ &&
                attempt < kReconnectTries) {
                reconnect(attempt);
                continue;
            }
            if (!name.ok()) return name.error();
            return error(op, r.get());
        }
    }

    Status exec_script(std::string_view op, const char* sql) override {
        PgResult r(PQexec(conn_, sql));
        if (r && (PQresultStatus(r.get()) == PGRES_COMMAND_OK ||
                  PQresultStatus(r.get()) == PGRES_TUPLES_OK))
            return Status();
        return error(op, r.get());
    }

    std::string migration_sql(const char* sql) const override {
        // Ids are identity columns; every integer column is 64-bit (SQLite's are).
        static const std::regex autoinc(R"(INTEGER PRIMARY KEY AUTOINCREMENT)");
        static const std::regex integer(R"(\bINTEGER\b)");
        std::string out =
            std::regex_replace(sql, autoinc, "BIGINT GENERATED BY DEFAULT AS IDENTITY PRIMARY KEY");
        return std::regex_replace(out, integer, "BIGINT");
    }

    Status begin(std::string_view op) override {
        if (PQstatus(conn_) == CONNECTION_BAD) {
            for (int attempt = 0; attempt < kReconnectTries && PQstatus(conn_) == CONNECTION_BAD;
                 ++attempt)
                reconnect(attempt);
        }
        YAFRID_TRY(exec_script(op, "BEGIN"));
        in_transaction_ = true;
        Status locked =
            exec_script(op, fmt::format("SELECT pg_advisory_xact_lock({})", kWriteLockKey).c_str());
        if (!locked.ok()) rollback_if_open();
        return locked;
    }
    // The other servers hear of it once it is committed (NOTIFY is sent at COMMIT).
    Status commit(std::string_view op) override {
        // COMMIT of a transaction that a failed statement ended rolls it back and answers as if
        // it committed: what the caller wrote would be lost without a word.
        if (PQstatus(conn_) == CONNECTION_OK && PQtransactionStatus(conn_) == PQTRANS_INERROR) {
            rollback_if_open();
            return store_error(ErrorCode::kIo, op,
                               "a statement of the transaction failed, so it was rolled back");
        }
        Status st = exec_script(op, commit_sql_.c_str());
        in_transaction_ = false;
        return st;
    }
    void notify(std::string_view op) override {
        Status st = exec_script(op, notify_sql_.c_str());
        if (!st.ok()) spdlog::warn("{} (the other servers will see it later)", st.error().message);
    }

    // A connection of its own LISTENs; a thread waits on its socket and calls on_change for each
    // batch of other processes' notifications.
    Status listen(std::function<void()> on_change) override {
        if (listener_.joinable()) return Status();
        PGconn* c = PQconnectdb(conninfo_.c_str());
        if (!c || PQstatus(c) != CONNECTION_OK) {
            std::string why = trimmed(c ? PQerrorMessage(c) : "out of memory");
            PQfinish(c);
            return store_error(ErrorCode::kIo, "listen", why);
        }
        listener_ = std::thread(
            [this, c, on_change = std::move(on_change)] { run_listener(c, on_change); });
        return Status();
    }
    void rollback_if_open() override {
        in_transaction_ = false;
        if (PQstatus(conn_) == CONNECTION_OK && PQtransactionStatus(conn_) != PQTRANS_IDLE)
            PgResult(PQexec(conn_, "ROLLBACK"));
    }

    int64_t reconnects() const override { return reconnects_; }

    Status ping(std::string_view op) override {
        if (PQstatus(conn_) == CONNECTION_BAD && !reopen())
            return store_error(ErrorCode::kIo, op, trimmed(PQerrorMessage(conn_)));
        return exec_script(op, "SELECT 1");
    }

    Status configure(std::string_view op) {
        // Quiet notices; the server's time zone and encoding do not matter to the store's
        // columns (milliseconds and UTF-8 text).
        return exec_script(op, "SET client_min_messages = warning; SET client_encoding = 'UTF8'");
    }

  private:
    Error error(std::string_view op, const PGresult* r) const {
        const char* sqlstate = r ? PQresultErrorField(r, PG_DIAG_SQLSTATE) : nullptr;
        std::string message = trimmed(r ? PQresultErrorMessage(r) : PQerrorMessage(conn_));
        if (message.empty()) message = trimmed(PQerrorMessage(conn_));
        return store_error(error_code_of(sqlstate), op, message);
    }

    Result<std::string> prepare(std::string_view op, const char* sql) {
        auto it = statements_.find(sql);
        if (it != statements_.end()) return it->second;
        const std::string name = fmt::format("s{}", statements_.size() + 1);
        const std::string text = to_postgres(sql);
        PgResult r(PQprepare(conn_, name.c_str(), text.c_str(), 0, nullptr));
        if (!r || PQresultStatus(r.get()) != PGRES_COMMAND_OK) return error(op, r.get());
        statements_.emplace(sql, name);
        return name;
    }

    void reconnect(int attempt) {
        const int wait_ms = kFirstReconnectWaitMs << attempt;
        spdlog::warn("store: the PostgreSQL connection is lost ({}); opening it again in {} ms",
                     trimmed(PQerrorMessage(conn_)), wait_ms);
        std::this_thread::sleep_for(std::chrono::milliseconds(wait_ms));
        if (reopen()) spdlog::info("store: the PostgreSQL connection is open again");
    }

    // One try to open the lost connection again; counted only when it opens.
    bool reopen() {
        PQreset(conn_);
        statements_.clear();  // a new session has none of them
        if (PQstatus(conn_) != CONNECTION_OK) return false;
        ++reconnects_;
        PQsetNoticeProcessor(
            conn_, [](void*, const char*) {}, nullptr);
        (void)configure("reconnect");
        return true;
    }

    void run_listener(PGconn* c, const std::function<void()>& on_change) {
        PQsetNoticeProcessor(
            c, [](void*, const char*) {}, nullptr);
        const std::string listen_sql = fmt::format("LISTEN {}", kChannel);
        bool listening = false;
        int attempt = 0;
        while (!stop_listening_) {
            if (PQstatus(c) != CONNECTION_OK || !listening) {
                if (PQstatus(c) != CONNECTION_OK || attempt > 0) {
                    std::this_thread::sleep_for(std::chrono::milliseconds(
                        kFirstReconnectWaitMs << std::min(attempt, kReconnectTries - 1)));
                    ++attempt;
                    PQreset(c);
                    if (PQstatus(c) != CONNECTION_OK) continue;
                }
                PgResult r(PQexec(c, listen_sql.c_str()));
                listening = r && PQresultStatus(r.get()) == PGRES_COMMAND_OK;
                if (!listening) {
                    ++attempt;
                    continue;
                }
                // Whatever happened while it was not listening is news too.
                if (attempt > 0) on_change();
                attempt = 0;
            }
            pollfd p{PQsocket(c), POLLIN, 0};
            if (poll(&p, 1, kListenPollMs) <= 0) continue;
            if (!PQconsumeInput(c)) {
                listening = false;  // the connection is lost: open it again
                ++attempt;
                continue;
            }
            bool news = false;
            while (PGnotify* n = PQnotifies(c)) {
                news = news || token_ != n->extra;
                PQfreemem(n);
            }
            if (news) {
                on_change();
                // What comes meanwhile waits in the socket and makes one call, not one each.
                std::this_thread::sleep_for(std::chrono::milliseconds(kListenCoalesceMs));
            }
        }
        PQfinish(c);
    }

    PGconn* conn_;
    std::string conninfo_;
    std::string token_;  // this process's, in its notifications
    std::string notify_sql_, commit_sql_;
    std::thread listener_;
    std::atomic<bool> stop_listening_{false};
    bool in_transaction_ = false;
    int64_t reconnects_ = 0;
    std::unordered_map<std::string, std::string> statements_;  // SQL text -> prepared name
};

}  // namespace

Result<std::unique_ptr<SqlDb>> open_postgres_db(const std::string& conninfo) {
    const std::string op = "open PostgreSQL";
    PGconn* c = PQconnectdb(conninfo.c_str());
    if (c == nullptr) return store_error(ErrorCode::kIo, op, "out of memory");
    if (PQstatus(c) != CONNECTION_OK) {
        std::string message = trimmed(PQerrorMessage(c));
        PQfinish(c);
        return store_error(ErrorCode::kIo, op, message);
    }
    auto db = std::make_unique<PostgresDb>(c, conninfo, random_token(8));
    YAFRID_TRY(db->configure(op));
    return std::unique_ptr<SqlDb>(std::move(db));
}

}  // namespace yafrid
