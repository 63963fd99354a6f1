// Tokens and passwords for the CLI (see credentials.h).
#include "cli/credentials.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>

#include "grid/wire.h"
#include "util/files.h"

namespace yafrid::cli {

namespace fs = std::filesystem;

namespace {

std::string trim(const std::string& s) {
    size_t a = s.find_first_not_of(" \t\r\n"), b = s.find_last_not_of(" \t\r\n");
    return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

// Writes `text` to `path` with mode 0600 (through a temporary file, renamed over the old one).
Status write_private(const fs::path& path, const std::string& text) {
    std::error_code ec;
    // A bare file name ("token") is in the current folder: nothing to create.
    if (!path.parent_path().empty()) fs::create_directories(path.parent_path(), ec);
    if (ec)
        return make_error(ErrorCode::kIo, "cannot create {}: {}", path.parent_path().string(),
                          ec.message());
    fs::path tmp = path;
    tmp += ".tmp";
    int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd < 0)
        return make_error(ErrorCode::kIo, "cannot write {}: {}", tmp.string(),
                          std::strerror(errno));
    ::fchmod(fd, 0600);  // an old file of the same name keeps its mode otherwise
    size_t done = 0;
    while (done < text.size()) {
        ssize_t n = ::write(fd, text.data() + done, text.size() - done);
        if (n <= 0) {
            ::close(fd);
            return make_error(ErrorCode::kIo, "cannot write {}", tmp.string());
        }
        done += size_t(n);
    }
    if (::fsync(fd) != 0 || ::close(fd) != 0)
        return make_error(ErrorCode::kIo, "cannot write {}", tmp.string());
    fs::rename(tmp, path, ec);
    if (ec) return make_error(ErrorCode::kIo, "cannot write {}: {}", path.string(), ec.message());
    return {};
}

Result<json> read_credentials() {
    fs::path p = credentials_path();
    std::error_code ec;
    if (!fs::exists(p, ec)) return json::object();
    auto text = read_text_file(p);
    if (!text.ok()) return text.error();
    auto j = parse_json(*text, p.string());
    if (!j.ok()) return j.error();
    if (!j->is_object()) return make_error(ErrorCode::kParse, "{}: expected an object", p.string());
    return j;
}

}  // namespace

fs::path credentials_path() {
    const char* xdg = std::getenv("XDG_CONFIG_HOME");
    if (xdg && *xdg) return fs::path(xdg) / "yafrid" / "credentials.json";
    const char* home = std::getenv("HOME");
    return fs::path(home && *home ? home : "/tmp") / ".config" / "yafrid" / "credentials.json";
}

Result<std::string> read_token_file(const fs::path& path) {
    struct stat st;
    if (::stat(path.c_str(), &st) != 0)
        return make_error(ErrorCode::kNotFound, "token file {}: {}", path.string(),
                          std::strerror(errno));
    if (st.st_mode & (S_IRWXG | S_IRWXO))
        return make_error(ErrorCode::kPermission,
                          "token file {}: others may read it (mode {:o}); chmod 600 it",
                          path.string(), st.st_mode & 0777);
    auto text = read_text_file(path);
    if (!text.ok()) return text.error();
    std::string token = trim(*text);
    if (token.empty())
        return make_error(ErrorCode::kInvalidArgument, "token file {} is empty", path.string());
    return token;
}

Status write_token_file(const fs::path& path, const std::string& token) {
    return write_private(path, token + "\n");
}

Result<std::string> find_token(const std::string& server, const std::string& token_file) {
    if (!token_file.empty()) return read_token_file(token_file);
    if (const char* env = std::getenv("YAFRID_TOKEN_FILE"); env && *env) {
        auto t = read_token_file(env);
        if (!t.ok()) return t.error().with_context("$YAFRID_TOKEN_FILE");
        return t;
    }
    auto creds = read_credentials();
    if (!creds.ok()) return creds.error();
    if (creds->contains(server) && (*creds)[server].is_object() &&
        (*creds)[server].contains("token") && (*creds)[server]["token"].is_string())
        return (*creds)[server]["token"].get<std::string>();
    return std::string();
}

Status save_login(const std::string& server, const std::string& user, const std::string& token) {
    auto creds = read_credentials();
    if (!creds.ok()) return creds.error();
    (*creds)[server] = {{"user", user}, {"token", token}};
    return write_private(credentials_path(), creds->dump(2) + "\n");
}

Status forget_login(const std::string& server) {
    auto creds = read_credentials();
    if (!creds.ok()) return creds.error();
    if (!creds->contains(server)) return {};
    creds->erase(server);
    return write_private(credentials_path(), creds->dump(2) + "\n");
}

Result<std::string> read_password(const std::string& prompt) {
    std::string line;
    if (::isatty(STDIN_FILENO)) {
        std::fprintf(stderr, "%s", prompt.c_str());
        std::fflush(stderr);
        termios old{};
        ::tcgetattr(STDIN_FILENO, &old);
        termios quiet = old;
        quiet.c_lflag &= ~tcflag_t(ECHO);
        ::tcsetattr(STDIN_FILENO, TCSANOW, &quiet);
        std::getline(std::cin, line);
        ::tcsetattr(STDIN_FILENO, TCSANOW, &old);
        std::fprintf(stderr, "\n");
    } else {
        std::getline(std::cin, line);
    }
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) return make_error(ErrorCode::kInvalidArgument, "no password given");
    return line;
}

}  // namespace yafrid::cli
