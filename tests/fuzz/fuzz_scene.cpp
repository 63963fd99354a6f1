// Fuzzes load_scene() on one file: glTF (.gltf JSON or .glb), OBJ or PLY, as FUZZ_FORMAT says.
// Any input must end in a scene or an Error, never a crash, a hang or a huge allocation.
#include <string>

#include "fuzz_util.h"
#include "scene/scene.h"

#ifndef FUZZ_FORMAT
#error "FUZZ_FORMAT: gltf, obj or ply"
#endif
#define FUZZ_STR2(x) #x
#define FUZZ_STR(x) FUZZ_STR2(x)

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string format = FUZZ_STR(FUZZ_FORMAT);
    std::string name = "scene." + format;
    if (format == "gltf" && size >= 4 &&
        std::string(reinterpret_cast<const char*>(data), 4) == "glTF")
        name = "scene.glb";
    auto path = yafrid::fuzz::write_input(name, data, size);
    auto scene = yafrid::load_scene(path);
    (void)scene;
    return 0;
}
