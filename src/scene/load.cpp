// load_scene(): picks the importer by file extension.
#include <algorithm>
#include <cctype>

#include "scene/flatten.h"
#include "scene/importers.h"
#include "scene/scene.h"

namespace yafrid {

Result<SceneDesc> load_scene(const std::filesystem::path& path) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
        return make_error(ErrorCode::kNotFound, "{}: no such scene file", path.string());
    }
    std::string ext = path.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    Result<SceneDesc> scene =
        make_error(ErrorCode::kUnsupported,
                   "{}: unsupported scene format '{}' (supported: .gltf, .glb, .obj, .ply)",
                   path.string(), ext);
    if (ext == ".gltf" || ext == ".glb") scene = load_gltf(path);
    if (ext == ".obj") scene = load_obj(path);
    if (ext == ".ply") scene = load_ply(path);
    if (!scene.ok()) return scene;
    // At the start of the animation; every frame is checked again when it is rendered.
    YAFRID_TRY(check_world_bounds(*scene, flatten(*scene, 0.0f)));
    return scene;
}

}  // namespace yafrid
