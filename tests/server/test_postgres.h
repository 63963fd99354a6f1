// A PostgreSQL server of the test process's own: Debian's binaries, initdb in a temporary folder,
// reached only through a Unix socket in that folder (no TCP port to collide with), a fresh
// database per test, stopped and removed when the process ends (a watcher stops it even if the
// process dies). Where the binaries are absent the tests are skipped saying so, except under CI
// (CI=true), which installs them: there it is a failure.
#pragma once

#include <fcntl.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <pwd.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <ostream>
#include <string>
#include <vector>

#include "server/store/sql_db.h"

namespace yafrid::test {

// Which engine a store test suite runs on (its instances are named Sqlite/... and Postgres/...).
enum class StoreBackend { kSqlite, kPostgres };
inline void PrintTo(StoreBackend b, std::ostream* os) {
    *os << (b == StoreBackend::kPostgres ? "postgresql" : "sqlite");
}

class TestPostgres {
  public:
    // The process's server, started on first use; nullptr when it cannot run (why()).
    static TestPostgres* get() {
        static std::once_flag once;
        static std::unique_ptr<TestPostgres> server;
        static std::string reason;
        std::call_once(once, [] {
            auto s = std::unique_ptr<TestPostgres>(new TestPostgres());
            reason = s->start();
            if (reason.empty()) server = std::move(s);
        });
        why_ = reason;
        return server.get();
    }
    static const std::string& why() { return why_; }

    // A server of the caller's own (to stop and start again), or nullptr with *why set.
    static std::unique_ptr<TestPostgres> start_own(std::string* why) {
        auto s = std::unique_ptr<TestPostgres>(new TestPostgres());
        *why = s->start();
        if (!why->empty()) return nullptr;
        return s;
    }

    // Stops the server (fast shutdown: connections are cut) or starts it again, on the same
    // folder and socket; true when done.
    bool stop() {
        started_ = run({pg_ctl_, "-D", data_.string(), "-m", "fast", "-w", "stop"}) != 0;
        return !started_;
    }
    bool start_again() {
        started_ = run({pg_ctl_, "-D", data_.string(), "-l", (dir_ / "server.log").string(), "-o",
                        options(), "-w", "-t", "60", "start"}) == 0;
        return started_;
    }

    // A new, empty database on the server: its libpq URI.
    std::string fresh_database() {
        static std::atomic<int> next{0};
        const std::string name = fmt::format("t{}_{}", ::getpid(), ++next);
        auto admin = open_postgres_db(uri("postgres"));
        if (!admin.ok()) {
            ADD_FAILURE() << admin.error().message;
            return "";
        }
        Status made =
            (*admin)->exec_script("test", fmt::format("CREATE DATABASE {}", name).c_str());
        if (!made.ok()) ADD_FAILURE() << made.error().message;
        return uri(name);
    }

    std::string uri(const std::string& database) const {
        return fmt::format("postgresql:///{}?host={}&port={}&user=yafrid", database,
                           socket_dir_.string(), kPort);
    }

    ~TestPostgres() {
        if (started_) run({pg_ctl_, "-D", data_.string(), "-m", "immediate", "-w", "stop"});
        std::error_code ec;
        std::filesystem::remove_all(dir_, ec);
    }

  private:
    static constexpr int kPort = 5432;  // names the socket file in our own folder only
    static inline std::string why_;

    TestPostgres() = default;

    std::vector<std::string> command(std::vector<std::string> argv) const {
        if (as_postgres_) argv.insert(argv.begin(), {"/usr/sbin/runuser", "-u", "postgres", "--"});
        return argv;
    }

    static std::vector<char*> pointers(std::vector<std::string>& argv) {
        std::vector<char*> args;
        for (std::string& a : argv) args.push_back(a.data());
        args.push_back(nullptr);
        return args;
    }

    // Starts a program, its output to /dev/null. Nothing is allocated after fork: the child of a
    // process with threads may only call what is safe there.
    static pid_t spawn(char* const* args) {
        const int null = ::open("/dev/null", O_WRONLY);
        pid_t pid = fork();
        if (pid == 0) {
            if (null >= 0) {
                dup2(null, 1);
                dup2(null, 2);
            }
            execv(args[0], args);
            _exit(127);
        }
        if (null >= 0) ::close(null);
        return pid;
    }

    // Runs it to the end: its exit code.
    int run(std::vector<std::string> argv) const {
        std::vector<std::string> full = command(std::move(argv));
        std::vector<char*> args = pointers(full);
        pid_t pid = spawn(args.data());
        if (pid < 0) return -1;
        int status = 0;
        waitpid(pid, &status, 0);
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }

    std::string options() const {
        return fmt::format(
            "-c listen_addresses='' -k {} -p {} -c fsync=off -c synchronous_commit=off "
            "-c full_page_writes=off -c max_connections=200",
            socket_dir_.string(), kPort);
    }

    // "" when running, else why not.
    std::string start() {
        namespace fs = std::filesystem;
        std::vector<fs::path> bins;
        std::error_code ec;
        for (const auto& e : fs::directory_iterator("/usr/lib/postgresql", ec))
            if (fs::exists(e.path() / "bin" / "initdb")) bins.push_back(e.path() / "bin");
        if (bins.empty())
            return "PostgreSQL is not installed (no /usr/lib/postgresql/*/bin/initdb)";
        std::sort(bins.begin(), bins.end());
        const fs::path bin = bins.back();
        pg_ctl_ = (bin / "pg_ctl").string();
        as_postgres_ = ::geteuid() == 0;
        struct passwd* pw = as_postgres_ ? getpwnam("postgres") : nullptr;
        if (as_postgres_ && !pw) return "running as root and there is no 'postgres' user";
        char tmpl[] = "/tmp/yafrid-pg-XXXXXX";
        if (!mkdtemp(tmpl)) return "cannot make a temporary folder";
        dir_ = tmpl;
        data_ = dir_ / "data";
        socket_dir_ = dir_;
        if (as_postgres_ && chown(dir_.c_str(), pw->pw_uid, pw->pw_gid) != 0)
            return "cannot give the temporary folder to the postgres user";
        if (run({(bin / "initdb").string(), "-D", data_.string(), "-U", "yafrid", "-A", "trust",
                 "-E", "UTF8", "--no-locale", "--no-sync"}) != 0)
            return "initdb failed";
        if (run({pg_ctl_, "-D", data_.string(), "-l", (dir_ / "server.log").string(), "-o",
                 options(), "-w", "-t", "60", "start"}) != 0)
            return fmt::format("the server did not start (see {})", (dir_ / "server.log").string());
        started_ = true;
        watch();
        return "";
    }

    // A watcher outlives a process that dies without its destructors (a crash, a sanitizer's
    // abort): it stops the server and removes the folder once this process is gone.
    void watch() const {
        const pid_t parent = ::getpid();
        std::vector<std::string> stop =
            command({pg_ctl_, "-D", data_.string(), "-m", "immediate", "stop"});
        std::vector<std::string> remove = {"/bin/rm", "-rf", dir_.string()};
        std::vector<char*> stop_args = pointers(stop), remove_args = pointers(remove);
        pid_t pid = fork();
        if (pid != 0) {
            if (pid > 0) waitpid(pid, nullptr, 0);  // the first child exits at once
            return;
        }
        setsid();
        if (fork() != 0) _exit(0);  // the watcher is nobody's child: no zombie, no wait
        while (kill(parent, 0) == 0) sleep(1);
        pid_t stopping = spawn(stop_args.data());
        if (stopping > 0) waitpid(stopping, nullptr, 0);
        pid_t removing = spawn(remove_args.data());
        if (removing > 0) waitpid(removing, nullptr, 0);
        _exit(0);
    }

    std::filesystem::path dir_, data_, socket_dir_;
    std::string pg_ctl_;
    bool as_postgres_ = false;
    bool started_ = false;
};

// In a fixture's SetUp: the server, or a skip (a failure under CI) saying why there is none.
#define YAFRID_REQUIRE_POSTGRES(pg)                                                   \
    do {                                                                              \
        pg = ::yafrid::test::TestPostgres::get();                                     \
        if (!pg) {                                                                    \
            const char* ci = std::getenv("CI");                                       \
            if (ci && std::string(ci) == "true")                                      \
                FAIL() << "PostgreSQL is needed under CI: "                           \
                       << ::yafrid::test::TestPostgres::why();                        \
            GTEST_SKIP() << "no PostgreSQL: " << ::yafrid::test::TestPostgres::why(); \
        }                                                                             \
    } while (0)

}  // namespace yafrid::test
