// Fuzzes load_texture_file() (stb for PNG/JPEG/HDR, OpenEXR with our own header check) and the
// results providers upload: tiles (decode_tile) and photon maps (decode_photon_map, whose
// accepted maps are encoded again and must give the same bytes).
//
// Inputs whose header declares more than kFuzzTexels texels are not decoded: a 400-byte file may
// legally declare 2^27 texels (the limit check_texture_size() enforces, tested in scene_test), and
// decoding one took about a second, which held the fuzzer at about 600 inputs a second. What the
// fuzzer looks for is in the parsers, which small images reach just as well.
#include <stb_image.h>

#include <cstring>
#include <string>

#include "core/image.h"
#include "core/photon_data.h"
#include "fuzz_util.h"
#include "grid/wire.h"
#include "scene/importers.h"

namespace {
constexpr int64_t kFuzzTexels = int64_t(1) << 16;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string name = "texture.png";
    const bool exr = size >= 4 && std::memcmp(data, "\x76\x2f\x31\x01", 4) == 0;
    if (exr) name = "texture.exr";
    if (size >= 2 && std::memcmp(data, "#?", 2) == 0) name = "texture.hdr";
    if (size >= 2 && std::memcmp(data, "\xff\xd8", 2) == 0) name = "texture.jpg";
    auto path = yafrid::fuzz::write_input(name, data, size);
    bool small = true;
    if (exr) {
        auto header = yafrid::read_exr_header(path);
        small = !header.ok() || header->width * header->height <= kFuzzTexels;
    } else if (size <= size_t(INT32_MAX)) {
        int w = 0, h = 0, n = 0;
        if (stbi_info_from_memory(data, int(size), &w, &h, &n))
            small = int64_t(w) * int64_t(h) <= kFuzzTexels;
    }
    if (small) (void)yafrid::load_texture_file(path);
    // The same bytes as an uploaded tile of a few sizes.
    std::string bytes(reinterpret_cast<const char*>(data), size);
    for (int side : {1, 4, 16}) (void)yafrid::decode_tile(bytes, side, side);
    if (auto map = yafrid::decode_photon_map(bytes); map.ok()) {
        if (yafrid::encode_photon_map(map->settings, map->radius, map->photons) != bytes)
            __builtin_trap();
    }
    return 0;
}
