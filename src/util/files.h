// File helpers: whole-file reads and writes, and sandboxed resolution of asset paths.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "util/error.h"

namespace yafrid {

Result<std::string> read_text_file(const std::filesystem::path& path);
Result<std::vector<uint8_t>> read_binary_file(const std::filesystem::path& path);
Status write_binary_file(const std::filesystem::path& path, const void* data, size_t size);
// Makes sure a file can be written at `path` before the work that produces it: creates missing
// folders, and writes and removes a probe file beside it. The error says why not.
Status prepare_output(const std::filesystem::path& path);

// This process's memory from /proc/self/status, in kilobytes: `field` is "VmRSS" (resident now) or
// "VmHWM" (its peak); -1 where there is no such line. reset_peak_memory() makes the peak the
// resident size of now (Linux: 5 into /proc/self/clear_refs), so a peak measures what follows.
long process_memory_kb(const std::string& field);
void reset_peak_memory();

// Resolves `relative` (as written in a scene file) against `root`, the scene's folder. Refuses
// absolute paths, paths that climb out of `root` with "..", and symbolic links whose target lies
// outside `root`. The result is the canonical path of an existing file.
Result<std::filesystem::path> resolve_asset_path(const std::filesystem::path& root,
                                                 const std::string& relative);

// A file or folder shipped with Yafrid (the rule bases, the web interface), found beside this
// program: PREFIX/share/yafrid/RELATIVE when installed (PREFIX/bin/yafrid), or
// BUILD/share/yafrid/RELATIVE in the build tree. The environment variable `env`, when set, names
// it instead. The error names the places it looked and the variable.
Result<std::filesystem::path> shipped_path(const std::string& relative, const char* env);

// Decodes percent-escapes (%20) as used in glTF URIs.
std::string percent_decode(const std::string& s);

}  // namespace yafrid
