// `yafrid login`, `logout`, and `admin` (accounts on the server's own data folder: the first
// administrator, tokens for scripts and provider machines).
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>

#include "cli/commands.h"
#include "cli/credentials.h"
#include "cli/grid_client.h"
#include "server/accounts.h"
#include "server/store/store.h"
#include "util/parse.h"

namespace yafrid::cli {

namespace {

int fail(const std::string& cmd, const Error& e) {
    fmt::print(stderr, "yafrid {}: error: {}\n", cmd, e.message);
    return 1;
}

int64_t now_ms() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
}

// The server's store, opened directly (the server may be running: SQLite's WAL lets both write;
// PostgreSQL serves both): its --db, else DATA/store.db.
Result<std::unique_ptr<Store>> open_data(const std::string& data, const std::string& db) {
    if (!db.empty()) return open_store(db);
    if (data.empty())
        return make_error(ErrorCode::kInvalidArgument, "give the server's --data folder or --db");
    std::error_code ec;
    if (!std::filesystem::is_directory(data, ec))
        return make_error(ErrorCode::kNotFound, "--data {}: no such folder", data);
    return open_sqlite_store(std::filesystem::path(data) / "store.db");
}

// A new password, asked twice on a terminal.
Result<std::string> new_password() {
    auto p = read_password("new password: ");
    if (!p.ok() || !isatty(STDIN_FILENO)) return p;
    auto again = read_password("again: ");
    if (!again.ok()) return again;
    if (*again != *p) return make_error(ErrorCode::kInvalidArgument, "the passwords differ");
    return p;
}

}  // namespace

void add_account_commands(CLI::App& app) {
    // login
    {
        auto server = std::make_shared<std::string>("http://127.0.0.1:8080");
        auto user = std::make_shared<std::string>();
        auto tls = std::make_shared<ClientTls>();
        CLI::App* cmd =
            app.add_subcommand("login", "Sign in to a server; its API token is kept for you");
        cmd->add_option("--server", *server, "Server URL");
        cmd->add_option("--user", *user, "User name")->required();
        add_tls_flags(cmd, tls.get());
        cmd->callback([server, user, tls] {
            // Before the password is asked for, not after it was sent in the clear.
            if (auto st = check_server_url(*server, *tls); !st.ok())
                return set_exit_code(fail("login", st.error()));
            auto password = read_password(fmt::format("password for {}: ", *user));
            if (!password.ok()) return set_exit_code(fail("login", password.error()));
            HttpClient client(*server, 30, *tls);
            json body = {{"name", *user}, {"password", *password}, {"label", "yafrid login"}};
            auto r = client.post_json("/api/v1/login", body.dump());
            if (!r.ok()) return set_exit_code(fail("login", r.error()));
            if (r->status != 200)
                return set_exit_code(fail(
                    "login", Error(ErrorCode::kUnauthenticated,
                                   fmt::format("HTTP {}: {}", r->status, error_message_of(*r)))));
            auto j = parse_json(r->body, "login");
            if (!j.ok() || !(*j)["token"].is_string())
                return set_exit_code(fail("login", Error(ErrorCode::kParse, "odd login answer")));
            Status st = save_login(*server, *user, (*j)["token"].get<std::string>());
            if (!st.ok()) return set_exit_code(fail("login", st.error()));
            fmt::print("signed in to {} as {} ({}); token kept in {}\n", *server, *user,
                       (*j)["user"].value("role", "?"), credentials_path().string());
            set_exit_code(0);
        });
    }
    // logout
    {
        auto server = std::make_shared<ServerFlags>();
        CLI::App* cmd = app.add_subcommand("logout", "Revoke your token on a server and forget it");
        add_server_flags(cmd, server.get());
        cmd->callback([server] {
            auto client = connect(*server, 30);
            if (!client.ok()) return set_exit_code(fail("logout", client.error()));
            auto r = (*client)->post_json("/api/v1/logout", "{}");
            if (!r.ok()) return set_exit_code(fail("logout", r.error()));
            if (r->status != 200 && r->status != 401)
                return set_exit_code(fail(
                    "logout", Error(ErrorCode::kIo,
                                    fmt::format("HTTP {}: {}", r->status, error_message_of(*r)))));
            Status st = forget_login(server->url);
            if (!st.ok()) return set_exit_code(fail("logout", st.error()));
            fmt::print("signed out of {}\n", server->url);
            set_exit_code(0);
        });
    }
    // admin
    CLI::App* admin = app.add_subcommand(
        "admin", "Accounts on a server's data folder (the first administrator, script tokens)");
    admin->require_subcommand(1);
    {
        auto data = std::make_shared<std::string>();
        auto db = std::make_shared<std::string>();
        auto name = std::make_shared<std::string>();
        auto role = std::make_shared<std::string>("client");
        auto no_password = std::make_shared<bool>(false);
        CLI::App* cmd = admin->add_subcommand(
            "create-user", "Create a user (the password is read from the terminal or stdin)");
        cmd->add_option("name", *name, "User name")->required();
        cmd->add_option("--role", *role, "client, provider or administrator");
        cmd->add_option("--data", *data, "The server's data folder");
        cmd->add_option("--db", *db,
                        "The server's database, if not DATA/store.db (postgresql://...)");
        cmd->add_flag("--no-password", *no_password,
                      "An account that signs in only with tokens (e.g. for provider machines)");
        cmd->callback([data, db, name, role, no_password] {
            auto r = parse_role(*role);
            if (!r)
                return set_exit_code(fail(
                    "admin create-user",
                    Error(ErrorCode::kInvalidArgument,
                          fmt::format("--role '{}': expected client, provider or administrator",
                                      *role))));
            std::string password;
            if (!*no_password) {
                auto p = new_password();
                if (!p.ok()) return set_exit_code(fail("admin create-user", p.error()));
                password = *p;
            }
            auto store = open_data(*data, *db);
            if (!store.ok()) return set_exit_code(fail("admin create-user", store.error()));
            Accounts accounts(**store, now_ms);
            auto u = accounts.create_user(*name, *r, password);
            if (!u.ok()) return set_exit_code(fail("admin create-user", u.error()));
            fmt::print("created {} '{}' ({})\n", role_name(u->role), u->name, u->id);
            set_exit_code(0);
        });
    }
    {
        auto data = std::make_shared<std::string>();
        auto db = std::make_shared<std::string>();
        auto name = std::make_shared<std::string>();
        auto out = std::make_shared<std::string>();
        auto label = std::make_shared<std::string>("admin create-token");
        auto days = std::make_shared<int>(90);
        CLI::App* cmd = admin->add_subcommand(
            "create-token", "Make an API token for a user (for scripts and provider machines)");
        cmd->add_option("name", *name, "User name")->required();
        cmd->add_option("--data", *data, "The server's data folder");
        cmd->add_option("--db", *db,
                        "The server's database, if not DATA/store.db (postgresql://...)");
        cmd->add_option("-o,--output", *out, "Write it to this file (0600) instead of stdout");
        cmd->add_option("--label", *label, "What the token is for");
        cmd->add_option("--days", *days, "Days until it expires")->check(CLI::Range(1, 3650));
        cmd->callback([data, db, name, out, label, days] {
            auto store = open_data(*data, *db);
            if (!store.ok()) return set_exit_code(fail("admin create-token", store.error()));
            Accounts accounts(**store, now_ms);
            auto u = accounts.user_by_name(*name);
            if (!u.ok()) return set_exit_code(fail("admin create-token", u.error()));
            auto t = accounts.issue_token(u->id, *label, int64_t(*days) * 24 * 3600 * 1000);
            if (!t.ok()) return set_exit_code(fail("admin create-token", t.error()));
            if (out->empty()) {
                fmt::print("{}\n", t->token);
            } else {
                Status st = write_token_file(*out, t->token);
                if (!st.ok()) return set_exit_code(fail("admin create-token", st.error()));
                fmt::print("token {} for {} written to {}\n", t->record.id, u->name, *out);
            }
            set_exit_code(0);
        });
    }
    {
        auto data = std::make_shared<std::string>();
        auto db = std::make_shared<std::string>();
        auto id = std::make_shared<std::string>();
        CLI::App* cmd = admin->add_subcommand(
            "unblock-provider",
            "Clear the block of a provider machine caught with a wrong result (it is checked on "
            "every unit again)");
        cmd->add_option("id", *id, "The machine's id (as `yafrid providers` lists it)")->required();
        cmd->add_option("--data", *data, "The server's data folder");
        cmd->add_option("--db", *db,
                        "The server's database, if not DATA/store.db (postgresql://...)");
        cmd->callback([data, db, id] {
            auto store = open_data(*data, *db);
            if (!store.ok()) return set_exit_code(fail("admin unblock-provider", store.error()));
            auto p = (*store)->get_provider(*id);
            if (!p.ok()) return set_exit_code(fail("admin unblock-provider", p.error()));
            if (!p->has_value())
                return set_exit_code(
                    fail("admin unblock-provider",
                         Error(ErrorCode::kNotFound, fmt::format("no provider '{}'", *id))));
            auto cleared = (*store)->unblock_provider(*id);
            if (!cleared.ok())
                return set_exit_code(fail("admin unblock-provider", cleared.error()));
            if (!*cleared)
                return set_exit_code(fail(
                    "admin unblock-provider",
                    Error(ErrorCode::kConflict, fmt::format("provider '{}' is not blocked", *id))));
            fmt::print("provider {} '{}' unblocked: it takes work again, checked on every unit\n",
                       *id, terminal_safe((*p)->name));
            set_exit_code(0);
        });
    }
    {
        auto data = std::make_shared<std::string>();
        auto db = std::make_shared<std::string>();
        CLI::App* cmd = admin->add_subcommand("users", "List the users");
        cmd->add_option("--data", *data, "The server's data folder");
        cmd->add_option("--db", *db,
                        "The server's database, if not DATA/store.db (postgresql://...)");
        cmd->callback([data, db] {
            auto store = open_data(*data, *db);
            if (!store.ok()) return set_exit_code(fail("admin users", store.error()));
            auto users = (*store)->list_users();
            if (!users.ok()) return set_exit_code(fail("admin users", users.error()));
            fmt::print("{:<18} {:<14} {:<9}  {}\n", "ID", "ROLE", "STATE", "NAME");
            for (const UserRecord& u : *users)
                fmt::print("{:<18} {:<14} {:<9}  {}\n", u.id, role_name(u.role),
                           u.disabled ? "disabled" : "active", u.name);
            set_exit_code(0);
        });
    }
    {
        auto data = std::make_shared<std::string>();
        auto db = std::make_shared<std::string>();
        auto name = std::make_shared<std::string>();
        auto role = std::make_shared<std::string>();
        auto disable = std::make_shared<bool>(false), enable = std::make_shared<bool>(false);
        auto password = std::make_shared<bool>(false);
        CLI::App* cmd = admin->add_subcommand(
            "set-user", "Change a user's role, disable or enable it, or reset its password");
        cmd->add_option("name", *name, "User name")->required();
        cmd->add_option("--data", *data, "The server's data folder");
        cmd->add_option("--db", *db,
                        "The server's database, if not DATA/store.db (postgresql://...)");
        cmd->add_option("--role", *role, "client, provider or administrator");
        cmd->add_flag("--disable", *disable, "Disable it (its tokens are revoked)");
        cmd->add_flag("--enable", *enable, "Enable it again");
        cmd->add_flag("--password", *password,
                      "Set a new password (read from the terminal or stdin; tokens are revoked)");
        cmd->callback([data, db, name, role, disable, enable, password] {
            Accounts::Change change;
            if (!role->empty()) {
                auto r = parse_role(*role);
                if (!r)
                    return set_exit_code(
                        fail("admin set-user",
                             Error(ErrorCode::kInvalidArgument,
                                   fmt::format("--role '{}': expected client, provider or "
                                               "administrator",
                                               *role))));
                change.role = *r;
            }
            if (*disable && *enable)
                return set_exit_code(
                    fail("admin set-user",
                         Error(ErrorCode::kInvalidArgument, "--disable and --enable contradict")));
            if (*disable || *enable) change.disabled = *disable;
            if (*password) {
                auto p = new_password();
                if (!p.ok()) return set_exit_code(fail("admin set-user", p.error()));
                change.password = *p;
            }
            auto store = open_data(*data, *db);
            if (!store.ok()) return set_exit_code(fail("admin set-user", store.error()));
            Accounts accounts(**store, now_ms);
            auto u = accounts.user_by_name(*name);
            if (!u.ok()) return set_exit_code(fail("admin set-user", u.error()));
            auto changed = accounts.change(u->id, change);
            if (!changed.ok()) return set_exit_code(fail("admin set-user", changed.error()));
            fmt::print("{} '{}': {}\n", role_name(changed->role), changed->name,
                       changed->disabled ? "disabled" : "active");
            set_exit_code(0);
        });
    }
}

}  // namespace yafrid::cli
