// The file pool: content-addressed blobs (scenes and their assets, tiles, results) under a folder,
// named by SHA-256. Hashes are checked when a blob is written and again when it is read.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "util/error.h"

namespace yafrid {

class Pool {
  public:
    explicit Pool(std::filesystem::path root);  // root/ab/cdef... (created on demand)

    // Stores bytes; if `expected_hash` is non-empty it must match (else kInvalidArgument).
    // Returns the hash. Atomic: a blob is either absent or complete (temp file + rename). A blob
    // already there is only touched (its time is what the garbage collector's grace counts).
    Result<std::string> put(std::string_view bytes, const std::string& expected_hash = "");
    // Reads a blob and checks its hash (kNotFound if absent, kInternal if corrupt: the corrupt
    // file is then moved to root/corrupt/, so that the blob is missing and can be put again).
    Result<std::string> get(const std::string& hash) const;
    bool contains(const std::string& hash) const;
    // Marks a blob as just used (see put).
    void touch(const std::string& hash) const;
    struct Entry {
        std::string hash;
        int64_t mtime_ms = 0;  // since the epoch
        uint64_t bytes = 0;
    };
    // Every blob in the pool.
    std::vector<Entry> list() const;
    std::filesystem::path path_of(const std::string& hash) const;
    Status remove(const std::string& hash);
    const std::filesystem::path& root() const { return root_; }

  private:
    std::filesystem::path root_;
};

}  // namespace yafrid
