// File helpers.
#include "util/files.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>

namespace yafrid {

namespace fs = std::filesystem;

namespace {
Status check_regular_file(const fs::path& path) {
    std::error_code ec;
    auto st = fs::status(path, ec);
    if (ec || !fs::exists(st)) {
        return make_error(ErrorCode::kNotFound, "{}: no such file", path.string());
    }
    if (!fs::is_regular_file(st)) {
        return make_error(ErrorCode::kInvalidArgument, "{}: not a regular file", path.string());
    }
    return {};
}
}  // namespace

Result<std::string> read_text_file(const fs::path& path) {
    YAFRID_TRY(check_regular_file(path));
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        return make_error(ErrorCode::kNotFound, "{}: cannot open: {}", path.string(),
                          std::strerror(errno));
    }
    // In one read of the file's size (a character at a time through istreambuf_iterator read a
    // pool's tiles at a tenth of the disk's speed), then whatever it grew by since.
    std::string data;
    std::error_code ec;
    const auto size = fs::file_size(path, ec);
    if (!ec && size > 0) {
        data.resize(size_t(size));
        in.read(data.data(), std::streamsize(size));
        data.resize(size_t(in.gcount()));
    }
    if (!in.bad() && in.good()) {
        char buffer[65536];
        while (in.read(buffer, sizeof buffer) || in.gcount() > 0)
            data.append(buffer, size_t(in.gcount()));
    }
    if (in.bad()) return make_error(ErrorCode::kIo, "{}: read failed", path.string());
    return data;
}

Result<std::vector<uint8_t>> read_binary_file(const fs::path& path) {
    auto text = read_text_file(path);
    if (!text.ok()) return text.error();
    return std::vector<uint8_t>(text->begin(), text->end());
}

Status write_binary_file(const fs::path& path, const void* data, size_t size) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out) {
        return make_error(ErrorCode::kIo, "{}: cannot open for writing: {}", path.string(),
                          std::strerror(errno));
    }
    out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
    if (!out) return make_error(ErrorCode::kIo, "{}: write failed", path.string());
    return {};
}

Status prepare_output(const fs::path& path) {
    if (path.empty()) return make_error(ErrorCode::kInvalidArgument, "an empty output path");
    std::error_code ec;
    if (fs::is_directory(path, ec))
        return make_error(ErrorCode::kInvalidArgument, "{}: is a folder, not a file",
                          path.string());
    fs::path dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
    fs::create_directories(dir, ec);
    if (ec)
        return make_error(ErrorCode::kIo, "{}: cannot create the folder {}: {}", path.string(),
                          dir.string(), ec.message());
    fs::path probe = dir / (".yafrid-write-test-" + std::to_string(::getpid()));
    {
        std::ofstream out(probe, std::ios::binary | std::ios::trunc);
        if (!out)
            return make_error(ErrorCode::kIo, "{}: cannot write in {}: {}", path.string(),
                              dir.string(), std::strerror(errno));
    }
    fs::remove(probe, ec);
    return {};
}

std::string percent_decode(const std::string& s) {
    std::string out;
    out.reserve(s.size());
    for (size_t i = 0; i < s.size(); ++i) {
        if (s[i] == '%' && i + 2 < s.size() &&
            std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
            std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
            out.push_back(static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16)));
            i += 2;
        } else {
            out.push_back(s[i]);
        }
    }
    return out;
}

Result<fs::path> resolve_asset_path(const fs::path& root, const std::string& relative) {
    if (relative.empty()) {
        return make_error(ErrorCode::kInvalidArgument, "empty asset path");
    }
    fs::path rel(relative);
    if (rel.is_absolute() || rel.has_root_name() || rel.has_root_directory()) {
        return make_error(ErrorCode::kPermission,
                          "asset path '{}' is absolute; scene assets must be relative to the "
                          "scene's folder",
                          relative);
    }
    for (const auto& part : rel) {
        if (part == "..") {
            return make_error(ErrorCode::kPermission,
                              "asset path '{}' leaves the scene's folder ('..' is not allowed)",
                              relative);
        }
    }
    std::error_code ec;
    fs::path canonical_root = fs::weakly_canonical(root, ec);
    if (ec) {
        return make_error(ErrorCode::kIo, "{}: {}", root.string(), ec.message());
    }
    fs::path full = canonical_root / rel;
    if (!fs::exists(full, ec)) {
        return make_error(ErrorCode::kNotFound, "asset '{}' not found (looked for {})", relative,
                          full.string());
    }
    fs::path canonical = fs::canonical(full, ec);
    if (ec) {
        return make_error(ErrorCode::kIo, "{}: {}", full.string(), ec.message());
    }
    auto [root_end, ignored] = std::mismatch(canonical_root.begin(), canonical_root.end(),
                                             canonical.begin(), canonical.end());
    if (root_end != canonical_root.end()) {
        return make_error(ErrorCode::kPermission,
                          "asset path '{}' is a link to {}, outside the scene's folder", relative,
                          canonical.string());
    }
    return canonical;
}

Result<std::filesystem::path> shipped_path(const std::string& relative, const char* env) {
    namespace fs = std::filesystem;
    if (const char* value = std::getenv(env)) return fs::path(value);
    std::error_code ec;
    fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (ec)
        return make_error(ErrorCode::kIo, "cannot find this program's folder to find {}: {}",
                          relative, ec.message());
    std::vector<fs::path> tried;
    for (const fs::path& dir : {exe.parent_path().parent_path(), exe.parent_path()}) {
        fs::path p = dir / "share" / "yafrid" / relative;
        if (fs::exists(p, ec)) return p;
        tried.push_back(p);
    }
    return make_error(ErrorCode::kNotFound, "{} is in neither {} nor {} (set {})", relative,
                      tried[0].string(), tried[1].string(), env);
}

long process_memory_kb(const std::string& field) {
    std::ifstream in("/proc/self/status");
    std::string line;
    while (std::getline(in, line))
        if (line.rfind(field + ":", 0) == 0) return std::stol(line.substr(field.size() + 1));
    return -1;
}

void reset_peak_memory() { std::ofstream("/proc/self/clear_refs") << "5"; }

}  // namespace yafrid
