// The plain scene description that every importer (glTF, OBJ, PLY) produces and the renderer reads.
//
// Units and conventions follow glTF 2.0: right-handed, +Y up, metres; cameras look down their local
// -Z; punctual lights point down their local -Z. Colours are linear RGB.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "core/vecmath.h"
#include "util/error.h"

namespace yafrid {

enum class WrapMode { kRepeat, kClampToEdge, kMirroredRepeat };

// A decoded image used as a texture. 8-bit images keep their bytes (colour slots decode sRGB at
// lookup); HDR images (environment maps) keep linear floats.
struct TextureDesc {
    std::string name;  // file name or "images[3]", for messages
    int width = 0, height = 0;
    int channels = 0;             // 1..4
    std::vector<uint8_t> texels;  // width*height*channels bytes, row-major, top row first; or
    std::vector<float> texels_f;  // the same layout as floats for HDR images (one is non-empty)
    WrapMode wrap_s = WrapMode::kRepeat, wrap_t = WrapMode::kRepeat;
    bool nearest = false;  // nearest-neighbour filtering instead of bilinear
    std::string warning;   // what decoding changed (negative HDR texels clamped), or empty
};

// A material slot's texture: an index into SceneDesc::textures (-1: none), its UV set and its
// KHR_texture_transform, uv' = offset + R(rotation) (scale * uv), kept as the 2x2 matrix m and
// the offset (computed once at import, with the deterministic sine and cosine).
struct TextureRef {
    int texture = -1;
    int texcoord = 0;
    bool transformed = false;
    float m00 = 1, m01 = 0, m10 = 0, m11 = 1;
    Vec2f offset{0, 0};
    bool valid() const { return texture >= 0; }
    Vec2f apply(Vec2f uv) const {
        if (!transformed) return uv;
        return {m00 * uv.x + m01 * uv.y + offset.x, m10 * uv.x + m11 * uv.y + offset.y};
    }
};

enum class AlphaMode { kOpaque, kMask, kBlend };

// glTF 2.0 metallic-roughness material with the extensions we read. OBJ/MTL and PLY map onto it.
struct MaterialDesc {
    std::string name;
    Rgb base_color{1.0f};
    float base_alpha = 1.0f;
    TextureRef base_color_texture;          // sRGB; alpha in channel 4 if present
    float metallic = 1.0f;                  // glTF defaults
    float roughness = 1.0f;                 // perceptual roughness; GGX alpha = roughness^2
    TextureRef metallic_roughness_texture;  // linear; G = roughness, B = metallic
    TextureRef normal_texture;              // linear tangent-space normal map
    float normal_scale = 1.0f;
    Rgb emissive{0.0f};
    float emissive_strength = 1.0f;  // KHR_materials_emissive_strength
    TextureRef emissive_texture;     // sRGB
    AlphaMode alpha_mode = AlphaMode::kOpaque;
    float alpha_cutoff = 0.5f;
    // false: back faces (clockwise as seen) are culled, as glTF says. glTF's default is false and
    // its importer sets it; scenes made in code and OBJ/PLY files have no winding convention.
    bool double_sided = true;
    // Weight of the dielectric specular layer over the diffuse base (KHR_materials_specular's
    // specularFactor). 1 for glTF; 0 gives a pure Lambertian surface (OBJ illum 0/1).
    float specular = 1.0f;
    float transmission = 0.0f;        // KHR_materials_transmission
    TextureRef transmission_texture;  // linear; R channel
    float ior = 1.5f;                 // KHR_materials_ior
    // KHR_materials_volume. Without it (thickness 0) a transmissive surface is thin-walled.
    float thickness = 0.0f;
    Rgb attenuation_color{1.0f};
    float attenuation_distance = kInfinity;
    // KHR_materials_specular: the layer's F0 tint (sRGB texture) and the weight's texture (A).
    Rgb specular_color{1.0f};
    TextureRef specular_color_texture;
    TextureRef specular_texture;
    // KHR_materials_clearcoat.
    float clearcoat = 0.0f;
    TextureRef clearcoat_texture;  // R
    float clearcoat_roughness = 0.0f;
    TextureRef clearcoat_roughness_texture;  // G
    TextureRef clearcoat_normal_texture;     // without it the coat follows the geometry's normal
    float clearcoat_normal_scale = 1.0f;
    // KHR_materials_sheen.
    Rgb sheen_color{0.0f};
    TextureRef sheen_color_texture;  // sRGB
    float sheen_roughness = 0.0f;
    TextureRef sheen_roughness_texture;  // A
    // KHR_materials_unlit: the base colour is the surface's emitted radiance; it scatters nothing.
    bool unlit = false;
};

// A morph target: per-vertex displacements (each empty or as long as the mesh's positions).
struct MorphTargetDesc {
    std::vector<Vec3f> positions, normals, tangents;
};

// A skin: the joints (node indices) and their inverse bind matrices.
struct SkinDesc {
    std::string name;
    std::vector<int> joints;
    std::vector<Mat4> inverse_bind;  // one per joint (identity where the file gives none)
};

// An indexed triangle mesh with one material. Normals, UVs and tangents are per vertex and either
// empty or as long as positions.
struct MeshDesc {
    std::string name;
    std::vector<Vec3f> positions;
    std::vector<Vec3f> normals;
    std::vector<Vec2f> uvs;       // TEXCOORD_0
    std::vector<Vec2f> uvs1;      // TEXCOORD_1 (may be empty)
    std::vector<Vec4f> tangents;  // xyz tangent, w handedness (may be empty)
    std::vector<Vec4f> colors;    // COLOR_0 as linear RGBA, multiplying base colour (may be empty)
    // Skinning: four joints (indices into the skin's joints) and their weights per vertex.
    std::vector<std::array<uint16_t, 4>> joints;  // JOINTS_0 (may be empty)
    std::vector<Vec4f> joint_weights;             // WEIGHTS_0
    std::vector<MorphTargetDesc> targets;         // morph targets
    std::vector<float> weights;                   // their default weights (the glTF mesh's)
    std::vector<uint32_t> indices;                // 3 per triangle
    int material = -1;                            // -1: the default material (white diffuse)
};

struct CameraDesc {
    std::string name;
    float yfov = 0.6911f;  // vertical field of view, radians
    float aspect = 0.0f;   // 0: take it from the image size
    float znear = 0.001f;
    // An orthographic camera: rays run parallel to local -Z from the plane z = 0, over
    // [-xmag, xmag] x [-ymag, ymag] (xmag follows the image's aspect from ymag, as yfov does).
    bool orthographic = false;
    float ymag = 1.0f;
};

enum class LightType { kPoint, kSpot, kDirectional };

// KHR_lights_punctual: point and spot intensity in candela (lm/sr), directional in lux (lm/m^2).
struct LightDesc {
    std::string name;
    LightType type = LightType::kPoint;
    Rgb color{1.0f};
    float intensity = 1.0f;
    float range = 0.0f;  // 0: infinite
    float inner_cone_angle = 0.0f;
    float outer_cone_angle = kPi / 4;
};

struct NodeDesc {
    std::string name;
    Vec3f translation{0.0f};
    Quat rotation{};
    Vec3f scale{1.0f};
    std::optional<Mat4> matrix;  // if set, replaces T*R*S (and the node cannot be animated)
    std::vector<int> children;
    std::vector<int> meshes;  // indices into SceneDesc::meshes (one glTF mesh -> its primitives)
    int camera = -1;
    int light = -1;
    int skin = -1;               // SceneDesc::skins; the node's own transform is then ignored
    std::vector<float> weights;  // morph weights replacing the meshes' defaults (may be empty)
    // EXT_mesh_gpu_instancing: the node's meshes are drawn once per transform here (each applied
    // before the node's own); empty: once. Children, cameras and lights are not instanced.
    std::vector<Mat4> instances;
};

enum class AnimationPath { kTranslation, kRotation, kScale, kWeights };
enum class Interpolation { kLinear, kStep, kCubicSpline };

struct AnimationChannel {
    int node = -1;
    AnimationPath path = AnimationPath::kTranslation;
    Interpolation interpolation = Interpolation::kLinear;
    std::vector<float> times;  // seconds, increasing
    // Per key: 3 floats (translation, scale), 4 (rotation quaternion x,y,z,w) or one per morph
    // target (weights); for cubic spline each key holds in-tangent, value, out-tangent (3 times as
    // many floats).
    std::vector<float> values;
    int width = 0;  // floats per value (0: 3 or 4 by the path)
};

struct AnimationDesc {
    std::string name;
    std::vector<AnimationChannel> channels;
};

// Light from infinitely far away: a constant colour, or an equirectangular map scaled by
// `intensity`. Map convention: +Y up; a world direction d maps to u = 0.5 + atan2(d.x, -d.z)/(2
// pi), v = acos(d.y)/pi (v = 0 is the top row).
struct EnvironmentDesc {
    Rgb color{0.0f};
    int texture = -1;  // an HDR texture in SceneDesc::textures
    float intensity = 1.0f;
};

struct SceneDesc {
    std::filesystem::path source;  // the file it was read from
    std::vector<MeshDesc> meshes;
    std::vector<MaterialDesc> materials;
    std::vector<TextureDesc> textures;
    std::vector<CameraDesc> cameras;
    std::vector<LightDesc> lights;
    std::vector<NodeDesc> nodes;
    std::vector<int> roots;  // the nodes of the displayed scene
    std::vector<AnimationDesc> animations;
    std::vector<SkinDesc> skins;
    EnvironmentDesc environment;
    // What the importer skipped or changed, each naming the file and where ("meshes[2]: LINES
    // skipped"); the commands print them, the server returns them with the new project.
    std::vector<std::string> warnings;
};

// The camera that `--camera SPEC` names: a name, or "#N" for SceneDesc::cameras[N] (unnamed ones
// too). -1 if none. A name shared by several cameras is the first of them.
int find_camera(const SceneDesc& scene, const std::string& spec);
// "#0 'Main', #1 (unnamed)", or "none": the cameras as --camera takes them, terminal-safe.
std::string camera_list(const SceneDesc& scene);

// Reads a scene, choosing the importer by extension (.gltf, .glb, .obj, .ply). Errors name the file
// and the field, line or byte offset that is wrong.
struct LoadOptions {
    // Refuse what is otherwise a warning: an OBJ's missing mtllib, texture or material.
    bool strict = false;
};
Result<SceneDesc> load_scene(const std::filesystem::path& path, const LoadOptions& options = {});

}  // namespace yafrid
