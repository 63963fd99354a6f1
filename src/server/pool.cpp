// The content-addressed file pool.
#include "server/pool.h"

#include <chrono>
#include <fstream>

#include "util/files.h"
#include "util/hash.h"

namespace yafrid {

namespace fs = std::filesystem;

Pool::Pool(fs::path root) : root_(std::move(root)) {}

fs::path Pool::path_of(const std::string& hash) const {
    return root_ / hash.substr(0, 2) / hash.substr(2);
}

bool Pool::contains(const std::string& hash) const {
    if (!is_sha256_hex(hash)) return false;
    std::error_code ec;
    return fs::is_regular_file(path_of(hash), ec);
}

Result<std::string> Pool::put(std::string_view bytes, const std::string& expected_hash) {
    std::string hash = sha256_hex(bytes);
    if (!expected_hash.empty() && expected_hash != hash) {
        return make_error(ErrorCode::kInvalidArgument,
                          "checksum mismatch: the data hashes to {} but {} was announced", hash,
                          expected_hash);
    }
    if (contains(hash)) {
        touch(hash);
        return hash;
    }
    fs::path target = path_of(hash);
    std::error_code ec;
    fs::create_directories(target.parent_path(), ec);
    if (ec) {
        return make_error(ErrorCode::kIo, "pool: cannot create {}: {}",
                          target.parent_path().string(), ec.message());
    }
    fs::path tmp = target;
    tmp += ".tmp-" + random_token(6);
    YAFRID_TRY(write_binary_file(tmp, bytes.data(), bytes.size()));
    fs::rename(tmp, target, ec);
    if (ec) {
        fs::remove(tmp, ec);
        return make_error(ErrorCode::kIo, "pool: cannot store {}: {}", hash, ec.message());
    }
    return hash;
}

Result<std::string> Pool::get(const std::string& hash) const {
    if (!is_sha256_hex(hash)) {
        return make_error(ErrorCode::kInvalidArgument, "'{}' is not a SHA-256 hash", hash);
    }
    fs::path p = path_of(hash);
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) {
        return make_error(ErrorCode::kNotFound, "blob {} is not in the pool", hash);
    }
    auto data = read_text_file(p);
    if (!data.ok()) return data.error();
    if (sha256_hex(*data) != hash) {
        fs::path aside = root_ / "corrupt" / (hash + "-" + random_token(4));
        fs::create_directories(aside.parent_path(), ec);
        fs::rename(p, aside, ec);
        return make_error(ErrorCode::kInternal,
                          "blob {} is corrupt on disk: its content no longer matches its hash "
                          "(moved to {})",
                          hash, aside.string());
    }
    return std::move(data.value());
}

void Pool::touch(const std::string& hash) const {
    if (!is_sha256_hex(hash)) return;
    std::error_code ec;
    fs::last_write_time(path_of(hash), fs::file_time_type::clock::now(), ec);
}

std::vector<Pool::Entry> Pool::list() const {
    std::vector<Entry> out;
    std::error_code ec;
    for (fs::directory_iterator top(root_, ec), end; !ec && top != end; top.increment(ec)) {
        const std::string prefix = top->path().filename().string();
        if (prefix.size() != 2 || !top->is_directory(ec)) continue;
        for (fs::directory_iterator it(top->path(), ec); !ec && it != end; it.increment(ec)) {
            std::string hash = prefix + it->path().filename().string();
            if (!is_sha256_hex(hash) || !it->is_regular_file(ec)) continue;  // temp files
            auto time = fs::last_write_time(it->path(), ec);
            auto since_epoch = std::chrono::file_clock::to_sys(time).time_since_epoch();
            out.push_back(Entry{
                hash, std::chrono::duration_cast<std::chrono::milliseconds>(since_epoch).count(),
                uint64_t(fs::file_size(it->path(), ec))});
        }
        ec.clear();
    }
    return out;
}

Status Pool::remove(const std::string& hash) {
    if (!is_sha256_hex(hash)) return {};
    std::error_code ec;
    fs::remove(path_of(hash), ec);
    if (ec) return make_error(ErrorCode::kIo, "pool: cannot remove {}: {}", hash, ec.message());
    return {};
}

}  // namespace yafrid
