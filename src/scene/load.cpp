// load_scene(): picks the importer by file extension.
#include <algorithm>
#include <cctype>

#include "scene/flatten.h"
#include "scene/importers.h"
#include "scene/scene.h"
#include "util/parse.h"

namespace yafrid {

int find_camera(const SceneDesc& scene, const std::string& spec) {
    if (spec.size() > 1 && spec[0] == '#') {
        auto n = parse_integer(std::string_view(spec).substr(1), "camera", 0, 1 << 30);
        if (n && size_t(*n) < scene.cameras.size()) return int(*n);
    }
    for (size_t i = 0; i < scene.cameras.size(); ++i) {
        if (!spec.empty() && scene.cameras[i].name == spec) return int(i);
    }
    return -1;
}

std::string camera_list(const SceneDesc& scene) {
    if (scene.cameras.empty()) return "none";
    std::string names;
    for (size_t i = 0; i < scene.cameras.size(); ++i) {
        const std::string& name = scene.cameras[i].name;
        names += fmt::format("{}#{}{}", i ? ", " : "", i,
                             name.empty() ? " (unnamed)" : " '" + terminal_safe(name) + "'");
    }
    return names;
}

Result<SceneDesc> load_scene(const std::filesystem::path& path, const LoadOptions& options) {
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
    if (ext == ".obj") scene = load_obj(path, options.strict);
    if (ext == ".ply") scene = load_ply(path);
    if (!scene.ok()) return scene;
    // At the start of the animation; every frame is checked again when it is rendered.
    FlatScene flat = flatten(*scene, 0.0f);
    YAFRID_TRY(check_world_bounds(*scene, flat));
    size_t triangles = 0;
    for (const MeshInstance& inst : flat.meshes)
        if (inst.mesh >= 0 && size_t(inst.mesh) < scene->meshes.size())
            triangles += scene->meshes[size_t(inst.mesh)].indices.size() / 3;
    if (triangles == 0)
        return make_error(ErrorCode::kParse,
                          "{}: the scene has no triangles to render (no mesh of its displayed "
                          "scene has any){}{}",
                          path.string(), scene->warnings.empty() ? "" : "; ",
                          scene->warnings.empty() ? "" : scene->warnings.front());
    // Many files (most of the glTF sample models) bring no light: viewers light them with an
    // environment. Rendered as they are they would be black, so they get a white sky instead,
    // and a warning says so.
    bool lit = !flat.lights.empty() || !is_black(scene->environment.color) ||
               scene->environment.texture >= 0;
    for (const MeshInstance& inst : flat.meshes) {
        if (lit) break;
        if (inst.mesh < 0 || size_t(inst.mesh) >= scene->meshes.size()) continue;
        const int k = scene->meshes[size_t(inst.mesh)].material;
        if (k < 0 || size_t(k) >= scene->materials.size()) continue;
        const MaterialDesc& m = scene->materials[size_t(k)];
        lit = m.unlit || (m.emissive_strength > 0 && !is_black(m.emissive));
    }
    if (!lit) {
        scene->environment.color = Rgb(1.0f);
        scene->warnings.push_back(fmt::format(
            "{}: the scene has no light (no punctual light, no emissive or unlit material): it "
            "is lit by a uniform white sky of radiance 1, as viewers light such files",
            path.string()));
    }
    return scene;
}

}  // namespace yafrid
