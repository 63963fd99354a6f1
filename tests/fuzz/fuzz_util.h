// Helpers for the libFuzzer targets (tests/fuzz/*.cpp, built by scripts/fuzz.sh): the importers
// read files, so each input is written to a file of its own in a folder of the process's.
#pragma once

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace yafrid::fuzz {

// A folder for this process's inputs (in /dev/shm when there is one: no disk writes).
inline const std::filesystem::path& work_dir() {
    static const std::filesystem::path dir = [] {
        spdlog::set_level(spdlog::level::off);
        std::error_code ec;
        std::filesystem::path base =
            std::filesystem::is_directory("/dev/shm", ec) ? "/dev/shm" : "/tmp";
        std::filesystem::path d = base / ("yafrid-fuzz-" + std::to_string(::getpid()));
        std::filesystem::create_directories(d, ec);
        return d;
    }();
    return dir;
}

// Writes the input to work_dir()/name and returns the path.
inline std::filesystem::path write_input(const std::string& name, const uint8_t* data,
                                         size_t size) {
    std::filesystem::path p = work_dir() / name;
    if (std::FILE* f = std::fopen(p.c_str(), "wb")) {
        if (size > 0) std::fwrite(data, 1, size, f);
        std::fclose(f);
    }
    return p;
}

}  // namespace yafrid::fuzz
