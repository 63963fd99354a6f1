// The importers behind load_scene(), one per format.
#pragma once

#include <filesystem>

#include "scene/scene.h"

namespace yafrid {

// glTF 2.0: .gltf (JSON, external or base64 buffers and images) and .glb (binary).
Result<SceneDesc> load_gltf(const std::filesystem::path& path);
// Wavefront OBJ with its MTL libraries.
// strict: a missing mtllib, texture or material is an error (by default a warning, and the default
// material or no texture).
Result<SceneDesc> load_obj(const std::filesystem::path& path, bool strict = false);
// Stanford PLY, ASCII and binary (little and big endian).
Result<SceneDesc> load_ply(const std::filesystem::path& path);

// Reads a PNG or JPEG (8-bit) or Radiance .hdr / OpenEXR (float) image into a texture.
Result<TextureDesc> load_texture_file(const std::filesystem::path& path);

// Limits on a texture's declared size, checked before it is decoded: at most 2^27 texels, and at
// most 256 MiB or 1024 times the file's size once decoded, whichever is more (a 10-KB file may
// not claim 20000 x 20000 texels). kUnsupported naming `where` and the sizes.
inline constexpr int64_t kMaxTextureTexels = int64_t(1) << 27;
Status check_texture_size(const std::string& where, int64_t width, int64_t height,
                          int64_t bytes_per_texel, int64_t file_bytes);

// Fills in missing per-vertex normals of `mesh` (area-weighted face normals) so every mesh has
// them; validates indices. `where` names the mesh in error messages.
Status finish_mesh(MeshDesc& mesh, const std::string& where);

// Gives every triangle its own three vertices with the triangle's normal (flat shading), as glTF
// requires for meshes without NORMAL. Validates indices first.
Status make_flat_shaded(MeshDesc& mesh, const std::string& where);

}  // namespace yafrid
