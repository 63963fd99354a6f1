// Draco (KHR_draco_mesh_compression) behind a narrow interface of standard types, in a shared
// library of its own (yafrid_draco): Debian's libdraco carries a private copy of tinygltf whose
// symbols would take the place of the tinygltf the importer uses if both were linked into one
// program. Linked here with its symbols kept local, it cannot.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#define YAFRID_DRACO_API __attribute__((visibility("default")))

namespace yafrid::draco_codec {

struct Attribute {
    std::string semantic;  // for encode(): "POSITION", "NORMAL", "TEXCOORD_0", "COLOR_0", other
    int unique_id = -1;    // decode() fills it; glTF's extension names attributes by it
    int components = 0;
    std::vector<float> values;  // points * components, dequantized
};

struct Mesh {
    size_t points = 0;
    std::vector<uint32_t> indices;  // 3 per triangle, into the points
    std::vector<Attribute> attributes;
};

// Decodes a Draco mesh. False with a message on malformed data (never a crash on bad input that
// Draco itself detects).
YAFRID_DRACO_API bool decode(const uint8_t* data, size_t size, Mesh* out, std::string* error);

// Encodes a mesh (tests and tools): sequentially (points and faces keep their order, lossless)
// when position_bits is 0, else with Edgebreaker and positions quantized to that many bits. Sets
// each attribute's unique_id.
YAFRID_DRACO_API bool encode(Mesh* mesh, int position_bits, std::vector<uint8_t>* out,
                             std::string* error);

}  // namespace yafrid::draco_codec
