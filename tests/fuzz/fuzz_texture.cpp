// Fuzzes load_texture_file() (stb for PNG/JPEG/HDR, OpenEXR with our own header check) and the
// result tiles providers upload (decode_tile).
#include <cstring>
#include <string>

#include "fuzz_util.h"
#include "grid/wire.h"
#include "scene/importers.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string name = "texture.png";
    if (size >= 4 && std::memcmp(data, "\x76\x2f\x31\x01", 4) == 0) name = "texture.exr";
    if (size >= 2 && std::memcmp(data, "#?", 2) == 0) name = "texture.hdr";
    if (size >= 2 && std::memcmp(data, "\xff\xd8", 2) == 0) name = "texture.jpg";
    auto path = yafrid::fuzz::write_input(name, data, size);
    auto tex = yafrid::load_texture_file(path);
    (void)tex;
    // The same bytes as an uploaded tile of a few sizes.
    std::string bytes(reinterpret_cast<const char*>(data), size);
    for (int side : {1, 4, 16}) (void)yafrid::decode_tile(bytes, side, side);
    return 0;
}
