// Tests of the glTF importer, the node-hierarchy flattening and animation sampling. Every test
// writes its own glTF (JSON, .bin, base64, .glb and PNGs assembled here) into a fresh folder.
#include <gtest/gtest.h>
#include <meshoptimizer.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "draco_codec/codec.h"
#include "scene/flatten.h"
#include "scene/importers.h"
#include "scene/scene.h"
#include "test_util.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::contains;

constexpr int kFloat = 5126;
constexpr int kUnsignedByte = 5121;
constexpr int kUnsignedShort = 5123;
constexpr int kUnsignedInt = 5125;
constexpr float kEps = 1e-5f;

// Encodings Built by Hand

std::string base64(const std::vector<uint8_t>& data) {
    static const char* kAlphabet =
        "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    for (size_t i = 0; i < data.size(); i += 3) {
        uint32_t v = uint32_t(data[i]) << 16;
        if (i + 1 < data.size()) v |= uint32_t(data[i + 1]) << 8;
        if (i + 2 < data.size()) v |= data[i + 2];
        out += kAlphabet[(v >> 18) & 63];
        out += kAlphabet[(v >> 12) & 63];
        out += i + 1 < data.size() ? kAlphabet[(v >> 6) & 63] : '=';
        out += i + 2 < data.size() ? kAlphabet[v & 63] : '=';
    }
    return out;
}

uint32_t crc32(const uint8_t* p, size_t n, uint32_t crc = 0) {
    crc = ~crc;
    for (size_t i = 0; i < n; ++i) {
        crc ^= p[i];
        for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1)));
    }
    return ~crc;
}

void put_be32(std::vector<uint8_t>& out, uint32_t v) {
    for (int s = 24; s >= 0; s -= 8) out.push_back(uint8_t(v >> s));
}

// A PNG with stored (uncompressed) deflate blocks: `samples` holds width*height*channels values
// of `bits` (8 or 16) bits, row-major, top row first.
std::vector<uint8_t> encode_png(int width, int height, int channels, int bits,
                                const std::vector<uint16_t>& samples) {
    const uint8_t color_type[] = {0, 0, 4, 2, 6};
    std::vector<uint8_t> raw;
    size_t i = 0;
    for (int y = 0; y < height; ++y) {
        raw.push_back(0);  // filter: none
        for (int x = 0; x < width * channels; ++x, ++i) {
            if (bits == 16) raw.push_back(uint8_t(samples[i] >> 8));
            raw.push_back(uint8_t(samples[i]));
        }
    }
    std::vector<uint8_t> z = {0x78, 0x01};
    for (size_t off = 0; off < raw.size() || off == 0; off += 65535) {
        size_t len = std::min<size_t>(65535, raw.size() - off);
        z.push_back(off + len >= raw.size() ? 1 : 0);
        z.push_back(uint8_t(len));
        z.push_back(uint8_t(len >> 8));
        z.push_back(uint8_t(~len));
        z.push_back(uint8_t(~len >> 8));
        z.insert(z.end(), raw.begin() + off, raw.begin() + off + len);
        if (raw.empty()) break;
    }
    uint32_t a = 1, b = 0;
    for (uint8_t c : raw) {
        a = (a + c) % 65521;
        b = (b + a) % 65521;
    }
    put_be32(z, (b << 16) | a);

    std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
    auto chunk = [&](const char* type, const std::vector<uint8_t>& data) {
        put_be32(png, uint32_t(data.size()));
        std::vector<uint8_t> body(type, type + 4);
        body.insert(body.end(), data.begin(), data.end());
        png.insert(png.end(), body.begin(), body.end());
        put_be32(png, crc32(body.data(), body.size()));
    };
    std::vector<uint8_t> ihdr;
    put_be32(ihdr, uint32_t(width));
    put_be32(ihdr, uint32_t(height));
    ihdr.insert(ihdr.end(), {uint8_t(bits), color_type[channels], 0, 0, 0});
    chunk("IHDR", ihdr);
    chunk("IDAT", z);
    chunk("IEND", {});
    return png;
}

template <typename T>
std::vector<uint8_t> bytes_of(const std::vector<T>& v) {
    std::vector<uint8_t> out(v.size() * sizeof(T));
    if (!v.empty()) std::memcpy(out.data(), v.data(), out.size());
    return out;
}

// Builds a glTF document with one binary buffer.
class GltfBuilder {
  public:
    GltfBuilder() { doc_ = {{"asset", {{"version", "2.0"}}}}; }

    json& doc() { return doc_; }

    int add_view(const std::vector<uint8_t>& bytes, int stride = 0) {
        while (bin_.size() % 4) bin_.push_back(0);
        json view = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes.size()}};
        if (stride) view["byteStride"] = stride;
        bin_.insert(bin_.end(), bytes.begin(), bytes.end());
        return push("bufferViews", view);
    }
    int add_accessor(int view, int component_type, size_t count, const std::string& type,
                     size_t offset = 0, bool normalized = false) {
        json a = {{"componentType", component_type}, {"count", count}, {"type", type}};
        if (view >= 0) a["bufferView"] = view;
        if (offset) a["byteOffset"] = offset;
        if (normalized) a["normalized"] = true;
        return push("accessors", a);
    }
    int add_floats(const std::vector<float>& v, const std::string& type) {
        size_t n = type == "SCALAR" ? 1 : type == "VEC2" ? 2 : type == "VEC3" ? 3 : 4;
        return add_accessor(add_view(bytes_of(v)), kFloat, v.size() / n, type);
    }
    template <typename T>
    int add_scalars(const std::vector<T>& v, int component_type) {
        return add_accessor(add_view(bytes_of(v)), component_type, v.size(), "SCALAR");
    }
    // One mesh with one triangle primitive; returns the mesh index.
    int add_mesh(json attributes, int indices = -1, int material = -1) {
        json prim = {{"attributes", attributes}};
        if (indices >= 0) prim["indices"] = indices;
        if (material >= 0) prim["material"] = material;
        return push("meshes", {{"primitives", json::array({prim})}});
    }
    int add_node(json node) { return push("nodes", node); }
    void set_scene(const std::vector<int>& roots) {
        doc_["scenes"] = json::array({{{"nodes", roots}}});
        doc_["scene"] = 0;
    }
    int push(const char* array, json value) {
        doc_[array].push_back(std::move(value));
        return int(doc_[array].size()) - 1;
    }

    std::vector<uint8_t> bin() const {
        std::vector<uint8_t> b = bin_;
        while (b.size() % 4) b.push_back(0);
        return b;
    }
    // The document with buffers[0] given by `uri` (an external file or a data URI).
    json gltf(const std::string& uri) const {
        json d = doc_;
        if (!bin_.empty())
            d["buffers"] = json::array({{{"byteLength", bin().size()}, {"uri", uri}}});
        return d;
    }
    json gltf_base64() const {
        return gltf("data:application/octet-stream;base64," + base64(bin()));
    }
    // A .glb: 12-byte header, JSON chunk (space padded), BIN chunk (zero padded).
    std::vector<uint8_t> glb() const {
        json d = doc_;
        std::vector<uint8_t> b = bin();
        if (!b.empty()) d["buffers"] = json::array({{{"byteLength", b.size()}}});
        std::string text = d.dump();
        while (text.size() % 4) text += ' ';
        std::vector<uint8_t> out;
        auto le32 = [&](uint32_t v) {
            for (int s = 0; s < 32; s += 8) out.push_back(uint8_t(v >> s));
        };
        uint32_t total = 12 + 8 + uint32_t(text.size()) + (b.empty() ? 0 : 8 + uint32_t(b.size()));
        out.insert(out.end(), {'g', 'l', 'T', 'F'});
        le32(2);
        le32(total);
        le32(uint32_t(text.size()));
        le32(0x4E4F534A);
        out.insert(out.end(), text.begin(), text.end());
        if (!b.empty()) {
            le32(uint32_t(b.size()));
            le32(0x004E4942);
            out.insert(out.end(), b.begin(), b.end());
        }
        return out;
    }

  private:
    json doc_;
    std::vector<uint8_t> bin_;
};

// A triangle in the XY plane, counter-clockwise seen from +Z.
const std::vector<float> kTriangle = {0, 0, 0, 1, 0, 0, 0, 1, 0};

// Checks that `r` failed with `code` and a message containing every one of `parts`.
::testing::AssertionResult fails_with(const Result<SceneDesc>& r, ErrorCode code,
                                      std::initializer_list<std::string> parts) {
    if (r.ok()) return ::testing::AssertionFailure() << "loaded without an error";
    const std::string& m = r.error().message;
    if (r.error().code != code) {
        return ::testing::AssertionFailure()
               << "code " << error_code_name(r.error().code) << " instead of "
               << error_code_name(code) << ": " << m;
    }
    for (const std::string& p : parts) {
        if (m.find(p) == std::string::npos) {
            return ::testing::AssertionFailure() << "message lacks '" << p << "': " << m;
        }
    }
    return ::testing::AssertionSuccess() << m;
}

void expect_vec(const Vec3f& v, float x, float y, float z, float eps = kEps) {
    EXPECT_NEAR(v.x, x, eps);
    EXPECT_NEAR(v.y, y, eps);
    EXPECT_NEAR(v.z, z, eps);
}

class GltfTest : public ::testing::Test {
  protected:
    void SetUp() override {
        std::string pattern = (fs::temp_directory_path() / "yafrid-gltf-XXXXXX").string();
        ASSERT_NE(mkdtemp(pattern.data()), nullptr);
        dir_ = pattern;
    }
    void TearDown() override {
        std::error_code ec;
        fs::remove_all(dir_, ec);
    }

    fs::path write(const std::string& name, const std::string& text) {
        fs::path p = dir_ / name;
        fs::create_directories(p.parent_path());
        std::ofstream(p, std::ios::binary) << text;
        return p;
    }
    fs::path write(const std::string& name, const std::vector<uint8_t>& bytes) {
        return write(name, std::string(bytes.begin(), bytes.end()));
    }
    // scene.gltf with its buffer in scene.bin.
    Result<SceneDesc> load_with_bin(const GltfBuilder& b) {
        write("scene.bin", b.bin());
        return load_gltf(write("scene.gltf", b.gltf("scene.bin").dump()));
    }
    Result<SceneDesc> load_json(const json& doc, const std::string& name = "scene.gltf") {
        return load_gltf(write(name, doc.dump()));
    }

    fs::path dir_;
};

// A loaded scene, or the test stops with the error's message.
#define ASSERT_LOADED(result) ASSERT_TRUE((result).ok()) << (result).error().message
#define LOAD_OR_FAIL(var, expr)  \
    auto var##_result = (expr);  \
    ASSERT_LOADED(var##_result); \
    const SceneDesc& var = *var##_result

// Meshes and Buffers

TEST_F(GltfTest, ReadsTriangleFromGltfWithExternalBin) {
    GltfBuilder b;
    int pos = b.add_floats(kTriangle, "VEC3");
    int nrm = b.add_floats({0, 0, 1, 0, 0, 1, 0, 0, 1}, "VEC3");
    int idx = b.add_scalars<uint16_t>({0, 1, 2}, kUnsignedShort);
    b.add_mesh({{"POSITION", pos}, {"NORMAL", nrm}}, idx);
    b.add_node({{"mesh", 0}, {"name", "tri"}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.meshes.size(), 1u);
    const MeshDesc& m = scene.meshes[0];
    ASSERT_EQ(m.positions.size(), 3u);
    expect_vec(m.positions[1], 1, 0, 0);
    expect_vec(m.normals[2], 0, 0, 1);
    EXPECT_EQ(m.indices, (std::vector<uint32_t>{0, 1, 2}));
    EXPECT_EQ(m.material, -1);
    ASSERT_EQ(scene.nodes.size(), 1u);
    EXPECT_EQ(scene.nodes[0].name, "tri");
    EXPECT_EQ(scene.nodes[0].meshes, (std::vector<int>{0}));
    EXPECT_EQ(scene.roots, (std::vector<int>{0}));
    EXPECT_EQ(scene.source.filename(), "scene.gltf");
}

TEST_F(GltfTest, GlbGltfBinAndBase64GiveTheSameMesh) {
    GltfBuilder b;
    int pos = b.add_floats({0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0}, "VEC3");
    int uv = b.add_floats({0, 1, 1, 1, 1, 0, 0, 0}, "VEC2");
    int idx = b.add_scalars<uint32_t>({0, 1, 2, 0, 2, 3}, kUnsignedInt);
    b.add_mesh({{"POSITION", pos}, {"TEXCOORD_0", uv}}, idx);
    b.add_node({{"mesh", 0}});
    b.set_scene({0});

    write("scene.bin", b.bin());
    auto from_bin = load_gltf(write("scene.gltf", b.gltf("scene.bin").dump()));
    auto from_base64 = load_gltf(write("embedded.gltf", b.gltf_base64().dump()));
    auto from_glb = load_gltf(write("scene.glb", b.glb()));
    ASSERT_LOADED(from_bin);
    ASSERT_LOADED(from_base64);
    ASSERT_LOADED(from_glb);
    for (const auto* other : {&from_base64, &from_glb}) {
        const MeshDesc& a = from_bin->meshes.at(0);
        const MeshDesc& o = (*other)->meshes.at(0);
        // Two triangles without NORMAL: flat shading gives each its own three vertices.
        ASSERT_EQ(a.positions.size(), 6u);
        ASSERT_EQ(o.positions.size(), 6u);
        ASSERT_EQ(o.uvs.size(), 6u);
        for (size_t i = 0; i < 6; ++i) {
            EXPECT_EQ(a.positions[i], o.positions[i]);
            EXPECT_EQ(a.normals[i], o.normals[i]);
            EXPECT_EQ(a.uvs[i].x, o.uvs[i].x);
            EXPECT_EQ(a.uvs[i].y, o.uvs[i].y);
        }
        EXPECT_EQ(a.indices, o.indices);
    }
    // Indices {0, 1, 2, 0, 2, 3} read, then unwelded for flat shading: corner 3 is vertex 0 again.
    EXPECT_EQ(from_glb->meshes[0].indices, (std::vector<uint32_t>{0, 1, 2, 3, 4, 5}));
    EXPECT_EQ(from_glb->meshes[0].positions[3], from_glb->meshes[0].positions[0]);
    EXPECT_EQ(from_glb->meshes[0].positions[4], from_glb->meshes[0].positions[2]);
    EXPECT_FLOAT_EQ(from_glb->meshes[0].uvs[2].x, 1.0f);
    EXPECT_FLOAT_EQ(from_glb->meshes[0].uvs[2].y, 0.0f);
}

TEST_F(GltfTest, GeneratesMissingNormals) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    const MeshDesc& m = scene.meshes.at(0);
    ASSERT_EQ(m.normals.size(), 3u);
    for (const Vec3f& n : m.normals) expect_vec(n, 0, 0, 1);
    // No indices: 0..n-1.
    EXPECT_EQ(m.indices, (std::vector<uint32_t>{0, 1, 2}));
}

// glTF requires flat normals when NORMAL is missing: a folded pair of triangles sharing an edge
// keeps one normal per face, not an average at the shared vertices.
TEST_F(GltfTest, MissingNormalsAreFlatPerFace) {
    GltfBuilder b;
    std::vector<float> fold = {0, 0, 0, 1, 0, 0,
                               0, 1, 0, 0, 0, 1};  // (0,0,0) (1,0,0) (0,1,0) (0,0,1)
    int pos = b.add_floats(fold, "VEC3");
    b.add_mesh({{"POSITION", pos}}, b.add_scalars<uint16_t>({0, 1, 2, 0, 3, 1}, kUnsignedShort));
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    const MeshDesc& m = scene.meshes.at(0);
    ASSERT_EQ(m.positions.size(), 6u);
    ASSERT_EQ(m.normals.size(), 6u);
    for (int k = 0; k < 3; ++k) expect_vec(m.normals[k], 0, 0, 1);
    for (int k = 3; k < 6; ++k) expect_vec(m.normals[k], 0, 1, 0);
}

TEST_F(GltfTest, ReadsEveryIndexTypeAndOnePrimitivePerMeshDesc) {
    GltfBuilder b;
    int pos = b.add_floats(kTriangle, "VEC3");
    json prims = json::array();
    prims.push_back({{"attributes", {{"POSITION", pos}}},
                     {"indices", b.add_scalars<uint8_t>({2, 1, 0}, kUnsignedByte)}});
    prims.push_back({{"attributes", {{"POSITION", pos}}},
                     {"indices", b.add_scalars<uint16_t>({1, 2, 0}, kUnsignedShort)}});
    prims.push_back({{"attributes", {{"POSITION", pos}}},
                     {"indices", b.add_scalars<uint32_t>({0, 2, 1}, kUnsignedInt)}});
    prims.push_back({{"attributes", {{"POSITION", pos}}}, {"mode", 4}});
    b.push("meshes", {{"name", "multi"}, {"primitives", prims}});
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.meshes.size(), 4u);
    // Without NORMAL the triangles are flat shaded (one vertex per corner), so the decoded
    // indices show as the order of the corners' positions.
    auto expect_order = [&](const MeshDesc& m, std::vector<int> order) {
        ASSERT_EQ(m.positions.size(), order.size());
        for (size_t k = 0; k < order.size(); ++k)
            expect_vec(m.positions[k], kTriangle[3 * order[k]], kTriangle[3 * order[k] + 1],
                       kTriangle[3 * order[k] + 2]);
    };
    expect_order(scene.meshes[0], {2, 1, 0});
    expect_order(scene.meshes[1], {1, 2, 0});
    expect_order(scene.meshes[2], {0, 2, 1});
    expect_order(scene.meshes[3], {0, 1, 2});
    EXPECT_EQ(scene.meshes[1].name, "multi.primitives[1]");
    EXPECT_EQ(scene.nodes[0].meshes, (std::vector<int>{0, 1, 2, 3}));
}

TEST_F(GltfTest, HonoursByteStrideAndNormalizedTexcoords) {
    // Interleaved: position (3 floats) then TEXCOORD_0 as normalized u16, 16 bytes per vertex.
    std::vector<uint8_t> interleaved;
    const float pos[3][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    const uint16_t uv[3][2] = {{0, 65535}, {65535, 65535}, {0, 32768}};
    for (int v = 0; v < 3; ++v) {
        const auto* p = reinterpret_cast<const uint8_t*>(pos[v]);
        const auto* t = reinterpret_cast<const uint8_t*>(uv[v]);
        interleaved.insert(interleaved.end(), p, p + 12);
        interleaved.insert(interleaved.end(), t, t + 4);
    }
    GltfBuilder b;
    int view = b.add_view(interleaved, 16);
    int p = b.add_accessor(view, kFloat, 3, "VEC3");
    int t0 = b.add_accessor(view, kUnsignedShort, 3, "VEC2", 12, true);
    int t1 =
        b.add_accessor(b.add_view({0, 255, 255, 255, 51, 102}), kUnsignedByte, 3, "VEC2", 0, true);
    int tan = b.add_floats({1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, -1}, "VEC4");
    b.add_mesh({{"POSITION", p}, {"TEXCOORD_0", t0}, {"TEXCOORD_1", t1}, {"TANGENT", tan}});
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    const MeshDesc& m = scene.meshes.at(0);
    expect_vec(m.positions[1], 1, 0, 0);
    expect_vec(m.positions[2], 0, 1, 0);
    ASSERT_EQ(m.uvs.size(), 3u);
    EXPECT_FLOAT_EQ(m.uvs[1].x, 1.0f);
    EXPECT_FLOAT_EQ(m.uvs[1].y, 1.0f);
    EXPECT_NEAR(m.uvs[2].y, 32768.0f / 65535.0f, 1e-6);
    ASSERT_EQ(m.uvs1.size(), 3u);
    EXPECT_FLOAT_EQ(m.uvs1[0].y, 1.0f);
    EXPECT_NEAR(m.uvs1[2].x, 0.2f, 1e-6);
    EXPECT_NEAR(m.uvs1[2].y, 0.4f, 1e-6);
    ASSERT_EQ(m.tangents.size(), 3u);
    EXPECT_EQ(m.tangents[2].w, -1.0f);
}

TEST_F(GltfTest, AppliesSparseAccessorOverBufferViewAndOverZeros) {
    GltfBuilder b;
    int base = b.add_view(bytes_of(kTriangle));
    int sparse_indices = b.add_view(bytes_of(std::vector<uint16_t>{2}));
    int sparse_values = b.add_view(bytes_of(std::vector<float>{0, 5, 0}));
    int pos = b.add_accessor(base, kFloat, 3, "VEC3");
    b.doc()["accessors"][pos]["sparse"] = {
        {"count", 1},
        {"indices", {{"bufferView", sparse_indices}, {"componentType", kUnsignedShort}}},
        {"values", {{"bufferView", sparse_values}}}};
    // No bufferView: zeros, then the sparse values.
    int nrm = b.add_accessor(-1, kFloat, 3, "VEC3");
    int nrm_values = b.add_view(bytes_of(std::vector<float>{0, 0, 1, 0, 0, 1, 0, 0, 1}));
    int nrm_indices = b.add_view({0, 1, 2});
    b.doc()["accessors"][nrm]["sparse"] = {
        {"count", 3},
        {"indices", {{"bufferView", nrm_indices}, {"componentType", kUnsignedByte}}},
        {"values", {{"bufferView", nrm_values}}}};
    b.add_mesh({{"POSITION", pos}, {"NORMAL", nrm}});
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    const MeshDesc& m = scene.meshes.at(0);
    expect_vec(m.positions[0], 0, 0, 0);
    expect_vec(m.positions[1], 1, 0, 0);
    expect_vec(m.positions[2], 0, 5, 0);
    expect_vec(m.normals[1], 0, 0, 1);
}

// A few bytes may declare an accessor of 2^28 zeros (3 GB as floats, twice that once copied):
// an accessor without data may be no larger than the file's largest one with data (or 2^20).
TEST_F(GltfTest, RefusesAnAccessorOfZerosLargerThanAnyWithData) {
    GltfBuilder b;
    int pos = b.add_floats(kTriangle, "VEC3");
    int zeros = b.add_accessor(-1, kFloat, 3, "VEC3");
    b.doc()["accessors"][zeros]["count"] = 1 << 28;
    b.add_mesh({{"POSITION", pos}, {"NORMAL", zeros}},
               b.add_scalars<uint16_t>({0, 1, 2}, kUnsignedShort));
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    write("scene.bin", b.bin());
    std::string text = b.gltf("scene.bin").dump();
    EXPECT_LT(text.size(), 2048u);
    auto r = load_gltf(write("scene.gltf", text));
    EXPECT_TRUE(fails_with(r, ErrorCode::kUnsupported,
                           {"scene.gltf", "count 268435456 without a bufferView"}));
    // As many zeros as a backed accessor holds is fine.
    b.doc()["accessors"][zeros]["count"] = 3;
    EXPECT_TRUE(load_gltf(write("ok.gltf", b.gltf("scene.bin").dump())).ok());
}

// Cameras and Lights

TEST_F(GltfTest, ReadsPerspectiveCameraYfovAndAspect) {
    json doc = {{"asset", {{"version", "2.0"}}},
                {"cameras",
                 {{{"type", "perspective"},
                   {"name", "cam"},
                   {"perspective", {{"yfov", 0.8}, {"aspectRatio", 1.5}, {"znear", 0.1}}}},
                  {{"type", "perspective"}, {"perspective", {{"yfov", 0.5}, {"znear", 0.01}}}}}},
                {"nodes", {{{"camera", 1}}, {{"camera", 0}, {"translation", {0, 1, 5}}}}},
                {"scenes", {{{"nodes", {1, 0}}}}}};
    LOAD_OR_FAIL(scene, load_json(doc));
    ASSERT_EQ(scene.cameras.size(), 2u);
    EXPECT_EQ(scene.cameras[0].name, "cam");
    EXPECT_FLOAT_EQ(scene.cameras[0].yfov, 0.8f);
    EXPECT_FLOAT_EQ(scene.cameras[0].aspect, 1.5f);
    EXPECT_FLOAT_EQ(scene.cameras[0].znear, 0.1f);
    EXPECT_FLOAT_EQ(scene.cameras[1].aspect, 0.0f);  // absent: from the image size
    FlatScene flat = flatten(scene, 0);
    // In node order, though the scene lists node 1 first.
    ASSERT_EQ(flat.cameras.size(), 2u);
    EXPECT_FLOAT_EQ(flat.cameras[0].camera.yfov, 0.5f);
    EXPECT_FLOAT_EQ(flat.cameras[1].camera.yfov, 0.8f);
    expect_vec(flat.cameras[1].to_world.transform_point(Vec3f(0.0f)), 0, 1, 5);
}

TEST_F(GltfTest, KeepsLightUnitsConeAnglesAndPointsDownLocalMinusZ) {
    const float h = std::sqrt(0.5f);
    json lights = {
        {{"type", "point"},
         {"name", "bulb"},
         {"color", {1, 0.5, 0.25}},
         {"intensity", 100},
         {"range", 10}},
        {{"type", "directional"}, {"intensity", 3}},
        {{"type", "spot"},
         {"intensity", 50},
         {"spot", {{"innerConeAngle", 0.2}, {"outerConeAngle", 0.6}}}},
    };
    json doc = {
        {"asset", {{"version", "2.0"}}},
        {"extensionsUsed", {"KHR_lights_punctual"}},
        {"extensions", {{"KHR_lights_punctual", {{"lights", lights}}}}},
        {"nodes",
         {{{"translation", {1, 2, 3}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}},
          {{"rotation", {h, 0, 0, h}}, {"extensions", {{"KHR_lights_punctual", {{"light", 1}}}}}},
          {{"rotation", {0, h, 0, h}}, {"extensions", {{"KHR_lights_punctual", {{"light", 2}}}}}}}},
        {"scenes", {{{"nodes", {0, 1, 2}}}}}};
    LOAD_OR_FAIL(scene, load_json(doc));
    ASSERT_EQ(scene.lights.size(), 3u);
    const LightDesc& point = scene.lights[0];
    EXPECT_EQ(point.type, LightType::kPoint);
    EXPECT_EQ(point.name, "bulb");
    EXPECT_FLOAT_EQ(point.intensity, 100.0f);  // candela, unchanged
    expect_vec(point.color, 1, 0.5f, 0.25f);
    EXPECT_FLOAT_EQ(point.range, 10.0f);
    EXPECT_EQ(scene.lights[1].type, LightType::kDirectional);
    EXPECT_FLOAT_EQ(scene.lights[1].intensity, 3.0f);  // lux, unchanged
    EXPECT_FLOAT_EQ(scene.lights[1].range, 0.0f);
    const LightDesc& spot = scene.lights[2];
    EXPECT_EQ(spot.type, LightType::kSpot);
    EXPECT_FLOAT_EQ(spot.inner_cone_angle, 0.2f);
    EXPECT_FLOAT_EQ(spot.outer_cone_angle, 0.6f);
    EXPECT_EQ(scene.nodes[2].light, 2);

    FlatScene flat = flatten(scene, 0);
    ASSERT_EQ(flat.lights.size(), 3u);
    expect_vec(flat.lights[0].position, 1, 2, 3);
    // +90 degrees about X turns -Z into +Y; +90 degrees about Y turns -Z into -X.
    expect_vec(flat.lights[1].direction, 0, 1, 0);
    expect_vec(flat.lights[2].direction, -1, 0, 0);
    EXPECT_FLOAT_EQ(flat.lights[2].light.outer_cone_angle, 0.6f);
}

// Materials and Textures

TEST_F(GltfTest, ReadsMaterialFactorsTexturesAndSamplers) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    // Image 0: base64 RGBA 2x1. Image 1: a file whose name needs percent-encoding, RGB 1x1.
    std::vector<uint8_t> rgba = encode_png(2, 1, 4, 8, {255, 0, 0, 255, 0, 0, 255, 128});
    write("my textures/mr 1.png", encode_png(1, 1, 3, 8, {10, 20, 30}));
    json& d = b.doc();
    d["images"] = {{{"uri", "data:image/png;base64," + base64(rgba)}},
                   {{"uri", "my%20textures/mr%201.png"}}};
    d["samplers"] = {{{"wrapS", 33071}, {"wrapT", 33648}, {"magFilter", 9728}}};
    d["textures"] = {{{"source", 0}, {"sampler", 0}}, {{"source", 1}}};
    d["materials"] = {{{"name", "painted"},
                       {"pbrMetallicRoughness",
                        {{"baseColorFactor", {0.5, 0.25, 1.0, 0.8}},
                         {"baseColorTexture", {{"index", 0}, {"texCoord", 1}}},
                         {"metallicFactor", 0.3},
                         {"roughnessFactor", 0.7},
                         {"metallicRoughnessTexture", {{"index", 1}}}}},
                       {"normalTexture", {{"index", 0}, {"scale", 0.5}}},
                       {"emissiveFactor", {1.0, 0.5, 0.0}},
                       {"emissiveTexture", {{"index", 1}}},
                       {"alphaMode", "MASK"},
                       {"alphaCutoff", 0.3},
                       {"doubleSided", true}}};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.materials.size(), 1u);
    const MaterialDesc& m = scene.materials[0];
    EXPECT_EQ(m.name, "painted");
    expect_vec(m.base_color, 0.5f, 0.25f, 1.0f);
    EXPECT_FLOAT_EQ(m.base_alpha, 0.8f);
    EXPECT_FLOAT_EQ(m.metallic, 0.3f);
    EXPECT_FLOAT_EQ(m.roughness, 0.7f);
    EXPECT_FLOAT_EQ(m.normal_scale, 0.5f);
    expect_vec(m.emissive, 1.0f, 0.5f, 0.0f);
    EXPECT_EQ(m.alpha_mode, AlphaMode::kMask);
    EXPECT_FLOAT_EQ(m.alpha_cutoff, 0.3f);
    EXPECT_TRUE(m.double_sided);
    EXPECT_EQ(scene.meshes[0].material, 0);
    // Two glTF textures, each converted once however many slots use it.
    ASSERT_EQ(scene.textures.size(), 2u);
    ASSERT_TRUE(m.base_color_texture.valid());
    EXPECT_EQ(m.base_color_texture.texcoord, 1);
    EXPECT_EQ(m.normal_texture.texture, m.base_color_texture.texture);
    EXPECT_EQ(m.emissive_texture.texture, m.metallic_roughness_texture.texture);
    const TextureDesc& base = scene.textures[m.base_color_texture.texture];
    EXPECT_EQ(base.width, 2);
    EXPECT_EQ(base.height, 1);
    EXPECT_EQ(base.channels, 4);
    EXPECT_EQ(base.texels, (std::vector<uint8_t>{255, 0, 0, 255, 0, 0, 255, 128}));
    EXPECT_EQ(base.wrap_s, WrapMode::kClampToEdge);
    EXPECT_EQ(base.wrap_t, WrapMode::kMirroredRepeat);
    EXPECT_TRUE(base.nearest);
    const TextureDesc& mr = scene.textures[m.metallic_roughness_texture.texture];
    EXPECT_EQ(mr.channels, 3);
    EXPECT_EQ(mr.texels, (std::vector<uint8_t>{10, 20, 30}));
    EXPECT_EQ(mr.wrap_s, WrapMode::kRepeat);
    EXPECT_FALSE(mr.nearest);
}

TEST_F(GltfTest, ReadsKhrMaterialExtensions) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    json& d = b.doc();
    d["extensionsUsed"] = {"KHR_materials_emissive_strength", "KHR_materials_transmission",
                           "KHR_materials_ior", "KHR_materials_volume"};
    d["extensionsRequired"] = {"KHR_materials_transmission", "KHR_materials_volume"};
    d["images"] = {{{"uri", "data:image/png;base64," + base64(encode_png(1, 1, 1, 8, {200}))}}};
    d["textures"] = {{{"source", 0}}};
    d["materials"] = {{{"emissiveFactor", {1, 1, 1}},
                       {"extensions",
                        {{"KHR_materials_emissive_strength", {{"emissiveStrength", 5.0}}},
                         {"KHR_materials_transmission",
                          {{"transmissionFactor", 0.9}, {"transmissionTexture", {{"index", 0}}}}},
                         {"KHR_materials_ior", {{"ior", 1.33}}},
                         {"KHR_materials_volume",
                          {{"thicknessFactor", 0.2},
                           {"attenuationColor", {0.9, 0.8, 0.7}},
                           {"attenuationDistance", 3.0}}}}}},
                      {{"name", "defaults"}}};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.materials.size(), 2u);
    const MaterialDesc& m = scene.materials[0];
    EXPECT_FLOAT_EQ(m.emissive_strength, 5.0f);
    EXPECT_FLOAT_EQ(m.transmission, 0.9f);
    ASSERT_TRUE(m.transmission_texture.valid());
    EXPECT_EQ(scene.textures[m.transmission_texture.texture].texels, (std::vector<uint8_t>{200}));
    EXPECT_FLOAT_EQ(m.ior, 1.33f);
    EXPECT_FLOAT_EQ(m.thickness, 0.2f);
    expect_vec(m.attenuation_color, 0.9f, 0.8f, 0.7f);
    EXPECT_FLOAT_EQ(m.attenuation_distance, 3.0f);
    // Without the extensions: the glTF defaults.
    const MaterialDesc& plain = scene.materials[1];
    EXPECT_FLOAT_EQ(plain.emissive_strength, 1.0f);
    EXPECT_FLOAT_EQ(plain.transmission, 0.0f);
    EXPECT_FLOAT_EQ(plain.ior, 1.5f);
    EXPECT_FLOAT_EQ(plain.thickness, 0.0f);
    EXPECT_TRUE(std::isinf(plain.attenuation_distance));
    expect_vec(plain.base_color, 1, 1, 1);
    EXPECT_FLOAT_EQ(plain.metallic, 1.0f);
    EXPECT_FLOAT_EQ(plain.roughness, 1.0f);
}

TEST_F(GltfTest, ReadsClearcoatSpecularColourUnlitAndTextureTransforms) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
    b.set_scene({b.add_node({{"mesh", 0}})});
    json& d = b.doc();
    d["extensionsUsed"] = {"KHR_materials_clearcoat", "KHR_materials_specular",
                           "KHR_materials_unlit", "KHR_texture_transform", "KHR_materials_sheen"};
    d["images"] = {{{"uri", "data:image/png;base64," + base64(encode_png(1, 1, 3, 8, {1, 2, 3}))}}};
    d["textures"] = {{{"source", 0}}};
    json transform = {{"offset", {0.25, -0.5}},
                      {"rotation", 1.5707963267948966},
                      {"scale", {2.0, 3.0}},
                      {"texCoord", 1}};
    d["materials"] = {
        {{"pbrMetallicRoughness",
          {{"baseColorTexture",
            {{"index", 0}, {"extensions", {{"KHR_texture_transform", transform}}}}}}},
         {"extensions",
          {{"KHR_materials_clearcoat",
            {{"clearcoatFactor", 0.6},
             {"clearcoatRoughnessFactor", 0.2},
             {"clearcoatTexture", {{"index", 0}}},
             {"clearcoatNormalTexture",
              {{"index", 0},
               {"scale", 0.5},
               {"extensions", {{"KHR_texture_transform", {{"offset", {0.5, 0.5}}}}}}}}}},
           {"KHR_materials_sheen",
            {{"sheenColorFactor", {0.9, 0.5, 0.1}},
             {"sheenRoughnessFactor", 0.4},
             {"sheenRoughnessTexture", {{"index", 0}}}}},
           {"KHR_materials_specular",
            {{"specularFactor", 0.7},
             {"specularColorFactor", {2.0, 1.0, 0.5}},
             {"specularColorTexture", {{"index", 0}}}}}}}},
        {{"extensions", {{"KHR_materials_unlit", json::object()}}}}};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    EXPECT_TRUE(scene.warnings.empty()) << scene.warnings.front();
    const MaterialDesc& m = scene.materials.at(0);
    EXPECT_FLOAT_EQ(m.clearcoat, 0.6f);
    EXPECT_FLOAT_EQ(m.clearcoat_roughness, 0.2f);
    EXPECT_TRUE(m.clearcoat_texture.valid());
    EXPECT_FLOAT_EQ(m.clearcoat_normal_scale, 0.5f);
    ASSERT_TRUE(m.clearcoat_normal_texture.transformed);
    Vec2f moved = m.clearcoat_normal_texture.apply(Vec2f(0.1f, 0.2f));
    EXPECT_FLOAT_EQ(moved.x, 0.6f);
    EXPECT_FLOAT_EQ(moved.y, 0.7f);
    EXPECT_FLOAT_EQ(m.specular, 0.7f);
    expect_vec(m.specular_color, 2.0f, 1.0f, 0.5f);
    EXPECT_TRUE(m.specular_color_texture.valid());
    EXPECT_FALSE(m.unlit);
    expect_vec(m.sheen_color, 0.9f, 0.5f, 0.1f);
    EXPECT_FLOAT_EQ(m.sheen_roughness, 0.4f);
    EXPECT_TRUE(m.sheen_roughness_texture.valid());
    EXPECT_FALSE(m.sheen_color_texture.valid());
    // offset + R(90 degrees) (scale * uv): (1, 0) -> (0.25, -0.5) + (0, -2); (0, 1) -> + (3, 0).
    const TextureRef& base = m.base_color_texture;
    EXPECT_EQ(base.texcoord, 1);  // the transform's texCoord overrides
    Vec2f a = base.apply(Vec2f(1, 0)), c = base.apply(Vec2f(0, 1));
    EXPECT_NEAR(a.x, 0.25f, 1e-6f);
    EXPECT_NEAR(a.y, -2.5f, 1e-6f);
    EXPECT_NEAR(c.x, 3.25f, 1e-6f);
    EXPECT_NEAR(c.y, -0.5f, 1e-6f);
    EXPECT_TRUE(scene.materials.at(1).unlit);
    // Without a transform the coordinates pass unchanged.
    EXPECT_FALSE(m.clearcoat_texture.transformed);
    EXPECT_FLOAT_EQ(m.clearcoat_texture.apply(Vec2f(0.3f, 0.4f)).y, 0.4f);

    // A malformed transform names its field.
    d["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"]
     ["KHR_texture_transform"]["scale"] = {1.0};
    auto bad = load_with_bin(b);
    EXPECT_TRUE(fails_with(
        bad, ErrorCode::kParse,
        {"baseColorTexture.extensions.KHR_texture_transform.scale", "expected 2 numbers"}));
}

TEST_F(GltfTest, ConvertsSpecularGlossinessToMetallicRoughnessWithAWarning) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
    b.set_scene({b.add_node({{"mesh", 0}})});
    json& d = b.doc();
    d["extensionsUsed"] = {"KHR_materials_pbrSpecularGlossiness"};
    // Specular-glossiness texture: RGB specular, A glossiness (2 texels: gloss 1 and 0.2).
    d["images"] = {
        {{"uri", "data:image/png;base64," +
                     base64(encode_png(2, 1, 4, 8, {10, 20, 30, 255, 40, 50, 60, 51}))}}};
    d["textures"] = {{{"source", 0}}};
    d["materials"] = {
        {{"name", "gold"},
         {"extensions",
          {{"KHR_materials_pbrSpecularGlossiness",
            {{"diffuseFactor", {0.5, 0.4, 0.3, 0.9}},
             {"specularFactor", {1.0, 0.766, 0.336}},
             {"glossinessFactor", 0.5},
             {"specularGlossinessTexture", {{"index", 0}}}}}}}},
        {{"extensions", {{"KHR_materials_pbrSpecularGlossiness", {{"glossinessFactor", 0.75}}}}}}};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.warnings.size(), 2u);
    EXPECT_TRUE(contains(scene.warnings[0], "materials[0]"));
    EXPECT_TRUE(contains(scene.warnings[0], "converted to metallic-roughness"));
    const MaterialDesc& m = scene.materials.at(0);
    expect_vec(m.base_color, 0.5f, 0.4f, 0.3f);
    EXPECT_FLOAT_EQ(m.base_alpha, 0.9f);
    EXPECT_FLOAT_EQ(m.metallic, 0.0f);
    // F0 = min(0.04 specularColor, 1) = the specular factor.
    expect_vec(m.specular_color * 0.04f, 1.0f, 0.766f, 0.336f, 1e-6f);
    EXPECT_TRUE(m.specular_color_texture.valid());
    // Roughness 1 - glossinessFactor * A in a new texture's G channel.
    ASSERT_TRUE(m.metallic_roughness_texture.valid());
    EXPECT_FLOAT_EQ(m.roughness, 1.0f);
    const TextureDesc& mr = scene.textures.at(m.metallic_roughness_texture.texture);
    ASSERT_EQ(mr.texels.size(), 6u);
    EXPECT_EQ(mr.texels[1], 128);  // 1 - 0.5 * 1
    EXPECT_EQ(mr.texels[4], 230);  // 1 - 0.5 * 0.2 = 0.9
    EXPECT_EQ(mr.texels[2], 0);    // metallic 0
    EXPECT_FLOAT_EQ(scene.materials.at(1).roughness, 0.25f);
}

TEST_F(GltfTest, WarnsAboutEveryUsedExtensionItDoesNotRender) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.set_scene({b.add_node({{"mesh", 0}})});
    b.doc()["extensionsUsed"] = {"KHR_materials_iridescence", "KHR_materials_ior",
                                 "KHR_materials_variants"};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.warnings.size(), 2u);
    EXPECT_TRUE(contains(scene.warnings[0], "'KHR_materials_iridescence' is not supported"));
    EXPECT_TRUE(contains(scene.warnings[1], "'KHR_materials_variants'"));
}

// A small grid mesh (positions, normals, uvs) to compress: (k + 1)^2 vertices, 2 k^2 triangles.
struct PlainMesh {
    std::vector<float> positions, normals, uvs;
    std::vector<uint32_t> indices;
};
PlainMesh grid_mesh(int k) {
    PlainMesh m;
    for (int y = 0; y <= k; ++y) {
        for (int x = 0; x <= k; ++x) {
            float fx = float(x) / k, fy = float(y) / k;
            m.positions.insert(m.positions.end(), {fx, fy, 0.1f * std::sin(7 * fx + 3 * fy)});
            m.normals.insert(m.normals.end(), {0, 0, 1});
            m.uvs.insert(m.uvs.end(), {fx, 1 - fy});
        }
    }
    for (int y = 0; y < k; ++y) {
        for (int x = 0; x < k; ++x) {
            uint32_t a = y * (k + 1) + x, b = a + 1, c = a + k + 1, d = c + 1;
            m.indices.insert(m.indices.end(), {a, b, d, a, d, c});
        }
    }
    return m;
}

// The mesh as Draco bytes: sequential (keeps the order of points and faces), optionally quantized.
std::vector<uint8_t> draco_encode(const PlainMesh& plain, int position_bits, int* pos_id,
                                  int* normal_id, int* uv_id) {
    draco_codec::Mesh mesh;
    mesh.points = plain.positions.size() / 3;
    mesh.indices = plain.indices;
    mesh.attributes = {{"POSITION", -1, 3, plain.positions},
                       {"NORMAL", -1, 3, plain.normals},
                       {"TEXCOORD_0", -1, 2, plain.uvs}};
    std::vector<uint8_t> bytes;
    std::string error;
    EXPECT_TRUE(draco_codec::encode(&mesh, position_bits, &bytes, &error)) << error;
    *pos_id = mesh.attributes[0].unique_id;
    *normal_id = mesh.attributes[1].unique_id;
    *uv_id = mesh.attributes[2].unique_id;
    return bytes;
}

// A glTF of the mesh, plain or with its primitive in KHR_draco_mesh_compression.
GltfBuilder draco_gltf(const PlainMesh& plain, int position_bits) {
    GltfBuilder b;
    const size_t n = plain.positions.size() / 3;
    int pos_id = 0, normal_id = 0, uv_id = 0;
    std::vector<uint8_t> bytes = draco_encode(plain, position_bits, &pos_id, &normal_id, &uv_id);
    int view = b.add_view(bytes);
    int pos = b.add_accessor(-1, kFloat, n, "VEC3");
    b.doc()["accessors"][pos]["min"] = {0, 0, -0.1};
    b.doc()["accessors"][pos]["max"] = {1, 1, 0.1};
    int nrm = b.add_accessor(-1, kFloat, n, "VEC3");
    int uv = b.add_accessor(-1, kFloat, n, "VEC2");
    int idx = b.add_accessor(-1, kUnsignedInt, plain.indices.size(), "SCALAR");
    b.add_mesh({{"POSITION", pos}, {"NORMAL", nrm}, {"TEXCOORD_0", uv}}, idx);
    b.doc()["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"] = {
        {"bufferView", view},
        {"attributes", {{"POSITION", pos_id}, {"NORMAL", normal_id}, {"TEXCOORD_0", uv_id}}}};
    b.doc()["extensionsUsed"] = {"KHR_draco_mesh_compression"};
    b.doc()["extensionsRequired"] = {"KHR_draco_mesh_compression"};
    b.set_scene({b.add_node({{"mesh", 0}})});
    return b;
}

TEST_F(GltfTest, DracoCompressedMeshEqualsTheSameMeshUncompressed) {
    PlainMesh plain = grid_mesh(12);
    GltfBuilder ref;
    ref.add_mesh({{"POSITION", ref.add_floats(plain.positions, "VEC3")},
                  {"NORMAL", ref.add_floats(plain.normals, "VEC3")},
                  {"TEXCOORD_0", ref.add_floats(plain.uvs, "VEC2")}},
                 ref.add_scalars<uint32_t>(plain.indices, kUnsignedInt));
    ref.set_scene({ref.add_node({{"mesh", 0}})});
    LOAD_OR_FAIL(expected, load_with_bin(ref));
    write("draco.bin", draco_gltf(plain, 0).bin());
    auto draco_result =
        load_gltf(write("draco.gltf", draco_gltf(plain, 0).gltf("draco.bin").dump()));
    ASSERT_LOADED(draco_result);
    const MeshDesc &a = expected.meshes.at(0), &b = draco_result->meshes.at(0);
    // Bit for bit: the same floats in the same order, so the same pixels.
    ASSERT_EQ(a.positions.size(), b.positions.size());
    for (size_t i = 0; i < a.positions.size(); ++i) {
        EXPECT_EQ(a.positions[i].x, b.positions[i].x) << i;
        EXPECT_EQ(a.positions[i].y, b.positions[i].y) << i;
        EXPECT_EQ(a.positions[i].z, b.positions[i].z) << i;
        EXPECT_EQ(a.uvs[i].x, b.uvs[i].x) << i;
        EXPECT_EQ(a.uvs[i].y, b.uvs[i].y) << i;
        EXPECT_EQ(a.normals[i].z, b.normals[i].z) << i;
    }
    EXPECT_EQ(a.indices, b.indices);
    // The same in a .glb (whose JSON chunk the importer rewrites for tinygltf).
    auto glb = load_gltf(write("draco.glb", draco_gltf(plain, 0).glb()));
    ASSERT_LOADED(glb);
    EXPECT_EQ(glb->meshes.at(0).indices, a.indices);
    EXPECT_EQ(glb->meshes.at(0).positions.back().z, a.positions.back().z);
}

TEST_F(GltfTest, QuantizedDracoMeshIsWithinItsQuantizationAndBadDataIsNamed) {
    PlainMesh plain = grid_mesh(8);
    GltfBuilder b = draco_gltf(plain, 11);
    LOAD_OR_FAIL(scene, load_with_bin(b));
    const MeshDesc& m = scene.meshes.at(0);
    ASSERT_EQ(m.indices.size(), plain.indices.size());
    // Edgebreaker reorders: every decoded vertex is within 2^-11 of the range of some original.
    for (const Vec3f& p : m.positions) {
        float best = 1e9f;
        for (size_t i = 0; i < plain.positions.size(); i += 3) {
            Vec3f q(plain.positions[i], plain.positions[i + 1], plain.positions[i + 2]);
            best = std::min(best, length(p - q));
        }
        EXPECT_LT(best, 2.0f / 2048);
    }
    // Corrupt bytes are a clear error naming the primitive, never a crash.
    std::vector<uint8_t> bin = b.bin();
    for (size_t i = 0; i < 32 && i < bin.size(); ++i) bin[i] ^= 0x5a;
    write("broken.bin", bin);
    auto broken = load_gltf(write("broken.gltf", b.gltf("broken.bin").dump()));
    EXPECT_TRUE(fails_with(broken, ErrorCode::kParse,
                           {"meshes[0].primitives[0].extensions.KHR_draco_mesh_compression"}));
    // An accessor count that disagrees with the decoded points is refused.
    b.doc()["accessors"][0]["count"] = 3;
    EXPECT_TRUE(fails_with(load_with_bin(b), ErrorCode::kParse, {"POSITION", "Draco data has"}));
}

// KHR_mesh_quantization: integer positions (here unnormalized shorts, scaled back by the node) and
// normalized byte normals; without the extension the same file is refused.
TEST_F(GltfTest, QuantizedAttributesAreReadWithTheExtensionAndRefusedWithout) {
    GltfBuilder b;
    std::vector<int16_t> pos = {0, 0, 0, 1000, 0, 0, 0, 1000, 0};
    int p = b.add_accessor(b.add_view(bytes_of(pos)), 5122, 3, "VEC3");
    // Normals as normalized bytes, each padded to 4 bytes as the specification requires.
    std::vector<int8_t> nrm = {0, 0, 127, 0, 0, 0, 127, 0, 0, 0, 127, 0};
    int n = b.add_accessor(b.add_view(bytes_of(nrm), 4), 5120, 3, "VEC3", 0, true);
    b.add_mesh({{"POSITION", p}, {"NORMAL", n}});
    b.set_scene({b.add_node({{"mesh", 0}, {"scale", {0.001, 0.001, 0.001}}})});
    b.doc()["extensionsUsed"] = {"KHR_mesh_quantization"};
    b.doc()["extensionsRequired"] = {"KHR_mesh_quantization"};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    const MeshDesc& m = scene.meshes.at(0);
    expect_vec(m.positions[1], 1000, 0, 0);
    expect_vec(m.normals[2], 0, 0, 1);
    b.doc().erase("extensionsUsed");
    b.doc().erase("extensionsRequired");
    EXPECT_TRUE(
        fails_with(load_with_bin(b), ErrorCode::kParse, {"POSITION", "component type SHORT"}));
}

// EXT_meshopt_compression as gltfpack writes it: the compressed streams in buffer 0, the views in
// a fallback buffer that has only a length (no data).
json meshopt_gltf(GltfBuilder& b, const PlainMesh& plain, bool corrupt) {
    struct Stream {
        std::vector<uint8_t> raw;
        size_t count, stride;
        std::string mode;
    };
    const size_t n = plain.positions.size() / 3;
    std::vector<Stream> streams = {{bytes_of(plain.positions), n, 12, "ATTRIBUTES"},
                                   {bytes_of(plain.normals), n, 12, "ATTRIBUTES"},
                                   {bytes_of(plain.uvs), n, 8, "ATTRIBUTES"},
                                   {bytes_of(plain.indices), plain.indices.size(), 4, "TRIANGLES"}};
    json views = json::array();
    size_t fallback_offset = 0;
    for (const Stream& st : streams) {
        std::vector<uint8_t> enc;
        if (st.mode == "ATTRIBUTES") {
            enc.resize(meshopt_encodeVertexBufferBound(st.count, st.stride));
            enc.resize(meshopt_encodeVertexBuffer(enc.data(), enc.size(), st.raw.data(), st.count,
                                                  st.stride));
        } else {
            enc.resize(meshopt_encodeIndexBufferBound(st.count, n));
            enc.resize(
                meshopt_encodeIndexBuffer(enc.data(), enc.size(), plain.indices.data(), st.count));
        }
        if (corrupt && st.mode == "TRIANGLES") enc.resize(enc.size() / 2);
        int compressed = b.add_view(enc);
        const json& cv = b.doc()["bufferViews"][compressed];
        views.push_back({{"buffer", 1},
                         {"byteOffset", fallback_offset},
                         {"byteLength", st.raw.size()},
                         {"extensions",
                          {{"EXT_meshopt_compression",
                            {{"buffer", 0},
                             {"byteOffset", cv["byteOffset"]},
                             {"byteLength", cv["byteLength"]},
                             {"byteStride", st.stride},
                             {"count", st.count},
                             {"mode", st.mode}}}}}});
        fallback_offset += (st.raw.size() + 3) / 4 * 4;
    }
    json d = b.gltf("meshopt.bin");
    const int first = int(d["bufferViews"].size());
    for (json& v : views) d["bufferViews"].push_back(v);
    d["buffers"].push_back({{"byteLength", fallback_offset},
                            {"extensions", {{"EXT_meshopt_compression", {{"fallback", true}}}}}});
    d["accessors"] = {
        {{"bufferView", first}, {"componentType", kFloat}, {"count", n}, {"type", "VEC3"}},
        {{"bufferView", first + 1}, {"componentType", kFloat}, {"count", n}, {"type", "VEC3"}},
        {{"bufferView", first + 2}, {"componentType", kFloat}, {"count", n}, {"type", "VEC2"}},
        {{"bufferView", first + 3},
         {"componentType", kUnsignedInt},
         {"count", plain.indices.size()},
         {"type", "SCALAR"}}};
    d["meshes"] = {{{"primitives",
                     {{{"attributes", {{"POSITION", 0}, {"NORMAL", 1}, {"TEXCOORD_0", 2}}},
                       {"indices", 3}}}}}};
    d["nodes"] = {{{"mesh", 0}}};
    d["scenes"] = {{{"nodes", {0}}}};
    d["scene"] = 0;
    d["extensionsUsed"] = {"EXT_meshopt_compression"};
    d["extensionsRequired"] = {"EXT_meshopt_compression"};
    return d;
}

TEST_F(GltfTest, MeshoptCompressedMeshEqualsTheSameMeshUncompressed) {
    PlainMesh plain = grid_mesh(10);
    GltfBuilder b;
    json d = meshopt_gltf(b, plain, false);
    write("meshopt.bin", b.bin());
    auto r = load_gltf(write("meshopt.gltf", d.dump()));
    ASSERT_LOADED(r);
    const MeshDesc& m = r->meshes.at(0);
    ASSERT_EQ(m.positions.size(), plain.positions.size() / 3);
    for (size_t i = 0; i < m.positions.size(); ++i) {
        EXPECT_EQ(m.positions[i].x, plain.positions[3 * i]) << i;
        EXPECT_EQ(m.positions[i].z, plain.positions[3 * i + 2]) << i;
        EXPECT_EQ(m.uvs[i].y, plain.uvs[2 * i + 1]) << i;
    }
    // The same triangles in the same order and winding; the index codec may rotate each one's
    // corners (its choice, for compression).
    auto rotated = [](std::vector<uint32_t> idx) {
        for (size_t t = 0; t + 2 < idx.size(); t += 3) {
            while (idx[t] > idx[t + 1] || idx[t] > idx[t + 2])
                std::rotate(idx.begin() + t, idx.begin() + t + 1, idx.begin() + t + 3);
        }
        return idx;
    };
    EXPECT_EQ(rotated(m.indices), rotated(plain.indices));

    // Hostile fields are named: a stride the codec cannot take, a size that is not the view's,
    // and a view that claims far more than its compressed bytes can hold.
    auto ext_of = [](json& doc) -> json& {
        return doc["bufferViews"][doc["bufferViews"].size() - 4]["extensions"]
                  ["EXT_meshopt_compression"];
    };
    json stride = d;
    ext_of(stride)["byteStride"] = 6;
    stride["bufferViews"][stride["bufferViews"].size() - 4]["byteLength"] =
        6 * ext_of(stride)["count"].get<int>();
    EXPECT_TRUE(fails_with(load_gltf(write("stride.gltf", stride.dump())), ErrorCode::kParse,
                           {"EXT_meshopt_compression.byteStride: 6 is not a multiple of 4"}));
    json size = d;
    ext_of(size)["count"] = 3;
    EXPECT_TRUE(fails_with(load_gltf(write("size.gltf", size.dump())), ErrorCode::kParse,
                           {"count 3 times byteStride 12 is not the view's byteLength"}));
    json huge = d;
    ext_of(huge)["count"] = 100000000;
    huge["bufferViews"][huge["bufferViews"].size() - 4]["byteLength"] = 1200000000;
    EXPECT_TRUE(fails_with(load_gltf(write("huge.gltf", huge.dump())), ErrorCode::kParse,
                           {"cannot decode into 1200000000 bytes"}));
    json mode = d;
    ext_of(mode)["mode"] = "POINTS";
    EXPECT_TRUE(fails_with(load_gltf(write("mode.gltf", mode.dump())), ErrorCode::kParse,
                           {"mode: 'POINTS' is not ATTRIBUTES, TRIANGLES or INDICES"}));

    GltfBuilder bad;
    json broken = meshopt_gltf(bad, plain, true);
    write("meshopt.bin", bad.bin());
    EXPECT_TRUE(fails_with(load_gltf(write("broken.gltf", broken.dump())), ErrorCode::kParse,
                           {"extensions.EXT_meshopt_compression: the compressed data does not "
                            "decode"}));
}

// Morph targets: the mesh's default weights, a node's own, and an animated weights channel.
TEST_F(GltfTest, MorphTargetsFollowTheirWeightsAndTheirAnimation) {
    GltfBuilder b;
    int pos = b.add_floats(kTriangle, "VEC3");
    int up = b.add_floats({0, 0, 0, 0, 1, 0, 0, 0, 0}, "VEC3");   // vertex 1 up by 1
    int out = b.add_floats({0, 0, 0, 0, 0, 0, 0, 0, 2}, "VEC3");  // vertex 2 out by 2
    b.add_mesh({{"POSITION", pos}});
    b.doc()["meshes"][0]["primitives"][0]["targets"] = {{{"POSITION", up}}, {{"POSITION", out}}};
    b.doc()["meshes"][0]["weights"] = {0.5, 0.0};
    int still = b.add_node({{"mesh", 0}});
    int own = b.add_node({{"mesh", 0}, {"weights", {0.0, 0.25}}});
    int animated = b.add_node({{"mesh", 0}});
    b.set_scene({still, own, animated});
    int times = b.add_floats({0, 1}, "SCALAR");
    int values = b.add_floats({0, 0, 1, 1}, "SCALAR");  // two keys of two weights
    b.doc()["animations"] = {
        {{"samplers", {{{"input", times}, {"output", values}}}},
         {"channels", {{{"sampler", 0}, {"target", {{"node", animated}, {"path", "weights"}}}}}}}};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_TRUE(scene.warnings.empty()) << scene.warnings.front();
    ASSERT_EQ(scene.meshes.at(0).targets.size(), 2u);
    FlatScene flat = flatten(scene, 0.25f);
    ASSERT_EQ(flat.meshes.size(), 3u);
    // The mesh's weights: vertex 1 half way up.
    expect_vec(flat.meshes[0].positions_of(scene.meshes[0])[1], 1, 0.5f, 0);
    // The node's weights replace them: vertex 2 a quarter of 2 out, vertex 1 down again.
    expect_vec(flat.meshes[1].positions_of(scene.meshes[0])[1], 1, 0, 0);
    expect_vec(flat.meshes[1].positions_of(scene.meshes[0])[2], 0, 1, 0.5f);
    // Animated: at 0.25 s both weights are 0.25.
    expect_vec(flat.meshes[2].positions_of(scene.meshes[0])[1], 1, 0.25f, 0);
    expect_vec(flat.meshes[2].positions_of(scene.meshes[0])[2], 0, 1, 0.5f);
    // A weights count that is not the targets' is refused.
    b.doc()["meshes"][0]["weights"] = {0.5};
    EXPECT_TRUE(fails_with(load_with_bin(b), ErrorCode::kParse, {"1 weights for 2 morph targets"}));
}

// Skins: a bar along x from 0 to 2, its far half bound to a joint at x = 1 that turns 90 degrees
// about z. The bar bends by the joint's angle: (2, 0, 0) goes to (1, 1, 0); the near half stays.
TEST_F(GltfTest, ASkinnedBarBendsByItsJointsAngle) {
    GltfBuilder b;
    int pos = b.add_floats({0, 0, 0, 1, 0, 0, 2, 0, 0, 2, 0.1f, 0}, "VEC3");
    std::vector<uint8_t> joints = {0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
    int j = b.add_accessor(b.add_view(joints), kUnsignedByte, 4, "VEC4");
    int w = b.add_floats({1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0}, "VEC4");
    int idx = b.add_scalars<uint16_t>({0, 1, 3, 1, 2, 3}, kUnsignedShort);
    int nrm = b.add_floats({0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1}, "VEC3");
    b.add_mesh({{"POSITION", pos}, {"NORMAL", nrm}, {"JOINTS_0", j}, {"WEIGHTS_0", w}}, idx);
    // Inverse bind matrices: joint 0 at the origin, joint 1 at x = 1.
    std::vector<float> matrices = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0,  0, 0, 1,
                                   1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -1, 0, 0, 1};
    int ibm = b.add_accessor(b.add_view(bytes_of(matrices)), kFloat, 2, "MAT4");
    const float h = std::sqrt(0.5f);
    int root = b.add_node({{"name", "root"}, {"children", {1}}});
    b.add_node({{"name", "elbow"}, {"translation", {1, 0, 0}}, {"rotation", {0, 0, h, h}}});
    // The skinned node's own transform is ignored, as glTF says.
    int bar = b.add_node({{"mesh", 0}, {"skin", 0}, {"translation", {100, 0, 0}}});
    b.doc()["skins"] = {{{"joints", {root, 1}}, {"inverseBindMatrices", ibm}}};
    b.set_scene({root, bar});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.skins.size(), 1u);
    FlatScene flat = flatten(scene, 0);
    ASSERT_EQ(flat.meshes.size(), 1u);
    const std::vector<Vec3f>& p = flat.meshes[0].positions_of(scene.meshes[0]);
    expect_vec(p[0], 0, 0, 0);
    expect_vec(p[1], 1, 0, 0);
    expect_vec(p[2], 1, 1, 0, 1e-5f);
    expect_vec(p[3], 0.9f, 1, 0, 1e-5f);
    EXPECT_FLOAT_EQ(flat.meshes[0].to_world.m[3][0], 0.0f);
    // Normals turn with their joint (the plane's normal +z stays +z under a turn about z).
    expect_vec(flat.meshes[0].normals_of(scene.meshes[0])[2], 0, 0, 1, 1e-5f);
    // A joint index past the skin's joints is refused, naming the mesh.
    b.doc()["skins"][0]["joints"] = {root};
    b.doc()["skins"][0].erase("inverseBindMatrices");
    EXPECT_TRUE(fails_with(load_with_bin(b), ErrorCode::kParse,
                           {"nodes[2]", "uses joint 1 but skins[0] has 1 joints"}));
}

// A joint that mirrors (scale -1 in x) reverses the winding of what it moves, as a mirroring node
// transform does: the front face stays the side the normals point to, so a single-sided surface
// is not culled from the front. The unmirrored triangle keeps its corners.
TEST_F(GltfTest, AMirroringJointKeepsTheFrontFaceWithTheNormals) {
    GltfBuilder b;
    // Two triangles in the XY plane facing +Z: the first bound to joint 1 (mirrored), the
    // second to joint 0 (the identity).
    int pos = b.add_floats({0, 0, 0, 1, 0, 0, 0, 1, 0, 3, 0, 0, 4, 0, 0, 3, 1, 0}, "VEC3");
    int nrm = b.add_floats({0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1}, "VEC3");
    std::vector<uint8_t> joints = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0,
                                   0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
    int j = b.add_accessor(b.add_view(joints), kUnsignedByte, 6, "VEC4");
    std::vector<float> weights(24, 0);
    for (int v = 0; v < 6; ++v) weights[size_t(4 * v)] = 1;
    int w = b.add_floats(weights, "VEC4");
    b.add_mesh({{"POSITION", pos}, {"NORMAL", nrm}, {"JOINTS_0", j}, {"WEIGHTS_0", w}});
    int root = b.add_node({{"name", "root"}, {"children", {1}}});
    b.add_node({{"name", "mirror"}, {"scale", {-1, 1, 1}}});
    int skinned = b.add_node({{"mesh", 0}, {"skin", 0}});
    b.doc()["skins"] = {{{"joints", {root, 1}}}};
    b.set_scene({root, skinned});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    FlatScene flat = flatten(scene, 0);
    ASSERT_EQ(flat.meshes.size(), 1u);
    const MeshInstance& inst = flat.meshes[0];
    const std::vector<Vec3f>& p = inst.positions_of(scene.meshes[0]);
    const std::vector<Vec3f>& n = inst.normals_of(scene.meshes[0]);
    const std::vector<uint32_t>& idx = inst.indices_of(scene.meshes[0]);
    expect_vec(p[1], -1, 0, 0);  // mirrored
    expect_vec(n[1], 0, 0, 1);   // a mirror in x keeps the normal +z
    ASSERT_EQ(idx.size(), 6u);
    for (size_t t = 0; t < 2; ++t) {
        Vec3f face = cross(p[idx[3 * t + 1]] - p[idx[3 * t]], p[idx[3 * t + 2]] - p[idx[3 * t]]);
        EXPECT_GT(dot(face, n[idx[3 * t]]), 0) << "triangle " << t;
    }
    EXPECT_EQ(std::vector<uint32_t>(idx.begin() + 3, idx.end()), (std::vector<uint32_t>{3, 4, 5}));
}

TEST_F(GltfTest, ReadsVertexColoursAsFloatsAndNormalizedIntegers) {
    GltfBuilder b;
    int pos = b.add_floats(kTriangle, "VEC3");
    int rgb_float = b.add_floats({1, 0.5f, 0.25f, 0, 0, 0, 1, 1, 1}, "VEC3");
    int rgba_u8 = b.add_accessor(b.add_view({255, 0, 51, 102, 0, 0, 0, 255, 255, 255, 255, 0}),
                                 kUnsignedByte, 3, "VEC4", 0, true);
    std::vector<uint16_t> u16 = {65535, 0, 32768, 0, 0, 0, 0, 0, 65535};
    int rgb_u16 = b.add_accessor(b.add_view(bytes_of(u16)), kUnsignedShort, 3, "VEC3", 0, true);
    for (int c : {rgb_float, rgba_u8, rgb_u16}) b.add_mesh({{"POSITION", pos}, {"COLOR_0", c}});
    b.set_scene({b.add_node({{"mesh", 0}}), b.add_node({{"mesh", 1}}), b.add_node({{"mesh", 2}})});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.meshes.size(), 3u);
    for (const MeshDesc& m : scene.meshes) ASSERT_EQ(m.colors.size(), 3u) << m.name;
    const Vec4f& f = scene.meshes[0].colors[0];
    EXPECT_FLOAT_EQ(f.y, 0.5f);
    EXPECT_FLOAT_EQ(f.w, 1.0f);  // RGB: opaque
    const Vec4f& u8 = scene.meshes[1].colors[0];
    EXPECT_FLOAT_EQ(u8.x, 1.0f);
    EXPECT_NEAR(u8.z, 0.2f, 1e-6f);
    EXPECT_NEAR(u8.w, 0.4f, 1e-6f);
    EXPECT_FLOAT_EQ(scene.meshes[1].colors[2].w, 0.0f);
    EXPECT_NEAR(scene.meshes[2].colors[0].z, 32768.0 / 65535.0, 1e-6);
    EXPECT_FLOAT_EQ(scene.meshes[2].colors[2].z, 1.0f);
    // A colour accessor of the wrong length is refused with the attribute's name (also when the
    // mesh has no normals and is flat-shaded first).
    b.doc()["accessors"][rgb_float]["count"] = 2;
    EXPECT_TRUE(fails_with(load_with_bin(b), ErrorCode::kParse,
                           {"meshes[0].primitives[0]", "COLOR_0 has 2 entries but there are 3"}));
}

TEST_F(GltfTest, ConvertsSixteenBitImagesToEightBit) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
    b.set_scene({b.add_node({{"mesh", 0}})});
    write("deep.png", encode_png(3, 1, 1, 16, {0, 65535, 32896}));
    b.doc()["images"] = {{{"uri", "deep.png"}}};
    b.doc()["textures"] = {{{"source", 0}}};
    b.doc()["materials"] = {{{"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}}}}};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.textures.size(), 1u);
    EXPECT_EQ(scene.textures[0].channels, 1);
    EXPECT_EQ(scene.textures[0].texels, (std::vector<uint8_t>{0, 255, 128}));
}

TEST_F(GltfTest, ReadsImageFromGlbBufferView) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
    b.set_scene({b.add_node({{"mesh", 0}})});
    int view = b.add_view(encode_png(1, 2, 2, 8, {1, 2, 3, 4}));
    b.doc()["images"] = {{{"bufferView", view}, {"mimeType", "image/png"}}};
    b.doc()["textures"] = {{{"source", 0}}};
    b.doc()["materials"] = {{{"emissiveTexture", {{"index", 0}}}}};
    LOAD_OR_FAIL(scene, load_gltf(write("scene.glb", b.glb())));
    ASSERT_EQ(scene.textures.size(), 1u);
    EXPECT_EQ(scene.textures[0].width, 1);
    EXPECT_EQ(scene.textures[0].height, 2);
    EXPECT_EQ(scene.textures[0].texels, (std::vector<uint8_t>{1, 2, 3, 4}));
}

// Rejected Inputs

TEST_F(GltfTest, RejectsMalformedJson) {
    auto r = load_gltf(write("scene.gltf", std::string("{ \"asset\": { \"version\": \"2.0\" }, ")));
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse, {"scene.gltf: ", "parse error"}));
}

// tinygltf walks extras and extensions recursively: a file nested 20,000 deep used to overflow
// the stack of whatever loaded it (the server too, which parses every uploaded scene).
TEST_F(GltfTest, RejectsJsonNestedThousandsOfLevelsDeep) {
    std::string deep = R"({"asset": {"version": "2.0"}, "extras": )" + std::string(20000, '[') +
                       std::string(20000, ']') + "}";
    auto r = load_gltf(write("scene.gltf", deep));
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse, {"scene.gltf: ", "nested 20001 levels deep"}));
    // A bracket inside a string is not nesting.
    std::string text =
        R"({"asset": {"version": "2.0", "generator": ")" + std::string(5000, '[') + R"("}})";
    EXPECT_TRUE(load_gltf(write("strings.gltf", text)).ok());
}

// Embree aborts the process on a ray it cannot take (a vertex or camera near 1e19 makes them):
// such scenes are refused when they load, naming what lies where.
TEST_F(GltfTest, RefusesWorldCoordinatesTheRayTracerCannotTake) {
    auto far = load_scene(write("far.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1e19 0 0\nf 1 4 3\n"));
    EXPECT_TRUE(fails_with(far, ErrorCode::kUnsupported, {"far.obj", "vertex 1 ", "1e+19"}));
    // A camera far away makes every camera ray one Embree refuses.
    GltfBuilder b;
    int pos = b.add_floats(kTriangle, "VEC3");
    b.add_mesh({{"POSITION", pos}}, b.add_scalars<uint16_t>({0, 1, 2}, kUnsignedShort));
    b.add_node({{"mesh", 0}});
    b.push("cameras", {{"type", "perspective"}, {"perspective", {{"yfov", 0.5}, {"znear", 0.1}}}});
    b.add_node({{"camera", 0}, {"translation", {0, 3e19, 0}}});
    b.set_scene({0, 1});
    write("scene.bin", b.bin());
    auto far_camera = load_scene(write("scene.gltf", b.gltf("scene.bin").dump()));
    EXPECT_TRUE(fails_with(far_camera, ErrorCode::kUnsupported, {"scene.gltf", "camera", "3e+19"}));
    auto nan = load_scene(write("nan.obj", "v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n"));
    EXPECT_FALSE(nan.ok());
    EXPECT_TRUE(load_scene(write("near.obj", "v 0 0 0\nv 1e14 0 0\nv 0 1 0\nf 1 2 3\n")).ok());
}

TEST_F(GltfTest, RejectsMissingBin) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    auto r = load_json(b.gltf("missing.bin"));
    EXPECT_TRUE(
        fails_with(r, ErrorCode::kNotFound, {"scene.gltf: ", "buffers[0]", "'missing.bin'"}));
}

TEST_F(GltfTest, RejectsBufferWithoutUriOrWithBadBase64) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    json doc = b.gltf("unused.bin");
    doc["buffers"][0].erase("uri");
    EXPECT_TRUE(
        fails_with(load_json(doc), ErrorCode::kParse, {"scene.gltf: buffers[0]: has no uri"}));
    // tinygltf quotes the data URI; the message keeps only its start.
    const std::string payload(4000, 'A');
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + payload + "@@";
    auto r = load_json(doc);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse, {"scene.gltf: ", "base64,AAAAAAAAAAAAAAAA..."}));
    EXPECT_LT(r.error().message.size(), 300u);
}

TEST_F(GltfTest, RejectsUriLeavingTheSceneFolder) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    write("outside.bin", b.bin());
    for (const std::string uri :
         {"../outside.bin", "%2E%2E/outside.bin", "sub/../../outside.bin"}) {
        auto r = load_gltf(write("scene/scene.gltf", b.gltf(uri).dump()));
        EXPECT_TRUE(fails_with(r, ErrorCode::kPermission, {"scene.gltf: ", "'" + uri + "'", ".."}));
    }
}

TEST_F(GltfTest, RejectsAbsoluteUri) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    fs::path bin = write("scene.bin", b.bin());
    auto r = load_json(b.gltf(bin.string()));
    EXPECT_TRUE(fails_with(r, ErrorCode::kPermission, {"scene.gltf: ", bin.string(), "absolute"}));
}

TEST_F(GltfTest, RejectsSymlinkLeavingTheSceneFolder) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    fs::path outside = write("outside.bin", b.bin());
    fs::create_directories(dir_ / "scene");
    fs::create_symlink(outside, dir_ / "scene" / "link.bin");
    auto r = load_gltf(write("scene/scene.gltf", b.gltf("link.bin").dump()));
    EXPECT_TRUE(fails_with(r, ErrorCode::kPermission, {"scene.gltf: ", "'link.bin'", "outside"}));
}

TEST_F(GltfTest, RejectsAccessorOutOfBounds) {
    GltfBuilder b;
    int view = b.add_view(bytes_of(kTriangle));  // 36 bytes
    int pos = b.add_accessor(view, kFloat, 100, "VEC3");
    b.add_mesh({{"POSITION", pos}});
    auto r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse,
                           {"scene.gltf: accessors[0]: needs 1200 bytes but bufferViews[0] has 36",
                            "meshes[0].primitives[0].attributes.POSITION"}));
}

TEST_F(GltfTest, RejectsBufferViewOutsideItsBuffer) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.doc()["bufferViews"][0]["byteOffset"] = 8;  // 8 + 36 > the buffer's 36 bytes
    auto r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse,
                           {"scene.gltf: bufferViews[0]: bytes 8..44 lie outside buffers[0]"}));
}

TEST_F(GltfTest, RejectsAccessorOfTheWrongType) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats({0, 0, 1, 0, 0, 1}, "VEC2")}});
    auto r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse,
                           {"meshes[0].primitives[0].attributes.POSITION: accessors[0] has type "
                            "VEC2, expected VEC3"}));
}

// glTF 3.7.2.1: strip triangle i is {v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]}, fan triangle i
// is {v[i + 1], v[i + 2], v[0]}: every one counter-clockwise here, as the file means. Points and
// lines have no area: they are skipped with a warning naming them, and the rest renders.
TEST_F(GltfTest, StripsAndFansBecomeTrianglesAndPointsAndLinesAreSkippedWithAWarning) {
    GltfBuilder b;
    // A unit quad in the XY plane: 0 (0,0), 1 (1,0), 2 (0,1), 3 (1,1); normals +Z.
    int pos = b.add_floats({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}, "VEC3");
    int nrm = b.add_floats({0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1}, "VEC3");
    json attributes = {{"POSITION", pos}, {"NORMAL", nrm}};
    json prims = json::array();
    prims.push_back({{"attributes", attributes}, {"mode", 5}});  // strip 0 1 2 3
    prims.push_back({{"attributes", attributes},
                     {"indices", b.add_scalars<uint16_t>({0, 1, 3, 2}, kUnsignedShort)},
                     {"mode", 6}});  // fan
    prims.push_back({{"attributes", attributes}, {"mode", 0}});
    prims.push_back({{"attributes", attributes}, {"mode", 1}});
    b.push("meshes", {{"name", "quad"}, {"primitives", prims}});
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.meshes.size(), 2u);
    EXPECT_EQ(scene.meshes[0].indices, (std::vector<uint32_t>{0, 1, 2, 1, 3, 2}));
    EXPECT_EQ(scene.meshes[1].indices, (std::vector<uint32_t>{1, 3, 0, 3, 2, 0}));
    for (const MeshDesc& m : scene.meshes) {
        for (size_t t = 0; t < m.indices.size(); t += 3) {  // all face +Z
            Vec3f a = m.positions[m.indices[t]], e1 = m.positions[m.indices[t + 1]] - a,
                  e2 = m.positions[m.indices[t + 2]] - a;
            EXPECT_GT(cross(e1, e2).z, 0.0f) << m.name << " triangle " << t / 3;
        }
    }
    ASSERT_EQ(scene.warnings.size(), 2u);
    EXPECT_NE(scene.warnings[0].find("meshes[0].primitives[2]"), std::string::npos);
    EXPECT_NE(scene.warnings[0].find("POINTS skipped"), std::string::npos) << scene.warnings[0];
    EXPECT_NE(scene.warnings[1].find("LINES skipped"), std::string::npos) << scene.warnings[1];
    EXPECT_EQ(scene.nodes[0].meshes, (std::vector<int>{0, 1}));
}

TEST_F(GltfTest, RefusesAModeThatIsNone) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.doc()["meshes"][0]["primitives"][0]["mode"] = 9;
    auto r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse,
                           {"meshes[0].primitives[0].mode: 9 is not a glTF primitive mode"}));
}

TEST_F(GltfTest, RefusesGltfOneSayingSo) {
    json doc = {{"asset", {{"version", "1.0"}}}, {"meshes", json::object()}};
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kUnsupported,
                           {"scene.gltf", "asset.version: glTF 1.0 is not supported", "2.0"}));
}

// A scene whose displayed nodes have no triangle would render an empty picture: refused, with
// what was skipped.
TEST_F(GltfTest, ASceneWithoutTrianglesIsAnError) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.doc()["meshes"][0]["primitives"][0]["mode"] = 3;  // a line strip
    b.add_node({{"mesh", 0}});
    b.set_scene({0});
    write("scene.bin", b.bin());
    auto r = load_scene(write("scene.gltf", b.gltf("scene.bin").dump()));
    EXPECT_TRUE(
        fails_with(r, ErrorCode::kParse,
                   {"scene.gltf: the scene has no triangles to render", "LINE_STRIP skipped"}));
    GltfBuilder unused;  // a mesh no node of the scene uses
    unused.add_mesh({{"POSITION", unused.add_floats(kTriangle, "VEC3")}});
    unused.add_node({{"name", "empty"}});
    unused.set_scene({0});
    write("scene.bin", unused.bin());
    EXPECT_TRUE(fails_with(load_scene(write("scene.gltf", unused.gltf("scene.bin").dump())),
                           ErrorCode::kParse, {"no triangles"}));
}

// A scene with no light of any kind would render black with exit code 0: it gets a white sky,
// and a warning says so. A punctual light, an emissive or an unlit material is light enough.
TEST_F(GltfTest, ASceneWithoutLightIsLitByAWhiteSkyWithAWarning) {
    auto load = [&](const std::function<void(GltfBuilder&)>& edit) {
        GltfBuilder b;
        b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
        b.doc()["materials"] = {json::object()};
        b.add_node({{"mesh", 0}});
        edit(b);
        b.set_scene({0});
        write("scene.bin", b.bin());
        return load_scene(write("scene.gltf", b.gltf("scene.bin").dump()));
    };
    LOAD_OR_FAIL(dark, load([](GltfBuilder&) {}));
    EXPECT_EQ(dark.environment.color, Rgb(1.0f));
    ASSERT_EQ(dark.warnings.size(), 1u);
    EXPECT_TRUE(contains(dark.warnings[0], "scene.gltf: the scene has no light"));
    EXPECT_TRUE(contains(dark.warnings[0], "uniform white sky"));

    LOAD_OR_FAIL(emissive, load([](GltfBuilder& b) {
                     b.doc()["materials"][0]["emissiveFactor"] = {1, 1, 1};
                 }));
    LOAD_OR_FAIL(
        unlit, load([](GltfBuilder& b) {
            b.doc()["materials"][0]["extensions"] = {{"KHR_materials_unlit", json::object()}};
            b.doc()["extensionsUsed"] = {"KHR_materials_unlit"};
        }));
    LOAD_OR_FAIL(
        punctual, load([](GltfBuilder& b) {
            b.doc()["extensionsUsed"] = {"KHR_lights_punctual"};
            b.doc()["extensions"] = {{"KHR_lights_punctual", {{"lights", {{{"type", "point"}}}}}}};
            b.doc()["nodes"][0]["extensions"] = {{"KHR_lights_punctual", {{"light", 0}}}};
        }));
    for (const SceneDesc* lit : {&emissive, &unlit, &punctual}) {
        EXPECT_TRUE(is_black(lit->environment.color));
        EXPECT_TRUE(lit->warnings.empty()) << lit->warnings.front();
    }
}

TEST_F(GltfTest, ReadsOrthographicCameraAndRefusesAZeroMagnification) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.doc()["cameras"] = {
        {{"type", "orthographic"},
         {"name", "top"},
         {"orthographic", {{"xmag", 3.0}, {"ymag", 1.5}, {"zfar", 10}, {"znear", 0.1}}}},
        {{"type", "perspective"}, {"perspective", {{"yfov", 0.5}, {"znear", 0.1}}}}};
    b.set_scene(
        {b.add_node({{"mesh", 0}}), b.add_node({{"camera", 0}}), b.add_node({{"camera", 1}})});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.cameras.size(), 2u);
    EXPECT_TRUE(scene.cameras[0].orthographic);
    EXPECT_FLOAT_EQ(scene.cameras[0].ymag, 1.5f);
    EXPECT_FLOAT_EQ(scene.cameras[0].aspect, 2.0f);
    EXPECT_FALSE(scene.cameras[1].orthographic);
    // --camera takes a name or "#index"; the list names unnamed cameras by index.
    EXPECT_EQ(find_camera(scene, "top"), 0);
    EXPECT_EQ(find_camera(scene, "#1"), 1);
    EXPECT_EQ(find_camera(scene, "#2"), -1);
    EXPECT_EQ(find_camera(scene, "side"), -1);
    EXPECT_EQ(camera_list(scene), "#0 'top', #1 (unnamed)");
    b.doc()["cameras"][0]["orthographic"]["ymag"] = 0;
    EXPECT_TRUE(fails_with(load_with_bin(b), ErrorCode::kParse,
                           {"scene.gltf: cameras[0].orthographic", "xmag and ymag"}));
}

TEST_F(GltfTest, RejectsUnsupportedRequiredExtension) {
    json doc = {{"asset", {{"version", "2.0"}}},
                {"extensionsUsed", {"KHR_lights_punctual", "KHR_texture_basisu"}},
                {"extensionsRequired", {"KHR_lights_punctual", "KHR_texture_basisu"}}};
    auto r = load_json(doc);
    EXPECT_TRUE(fails_with(r, ErrorCode::kUnsupported,
                           {"scene.gltf: extensionsRequired", "'KHR_texture_basisu'"}));
    // Extensions we read may be required.
    doc["extensionsRequired"] = {"KHR_lights_punctual", "KHR_materials_ior"};
    EXPECT_TRUE(load_json(doc).ok());
}

TEST_F(GltfTest, RejectsMissingImageFile) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
    b.doc()["images"] = {{{"uri", "textures/albedo.png"}}};
    b.doc()["textures"] = {{{"source", 0}}};
    b.doc()["materials"] = {{{"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}}}}};
    auto r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kNotFound,
                           {"scene.gltf: images[0] uri 'textures/albedo.png'", "not found"}));
}

TEST_F(GltfTest, RejectsUndecodableImageThatAMaterialUses) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}}, -1, 0);
    write("albedo.png", std::string("not a png at all"));
    b.doc()["images"] = {{{"uri", "albedo.png"}}};
    b.doc()["textures"] = {{{"source", 0}}};
    b.doc()["materials"] = {{{"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}}}}};
    auto r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse,
                           {"scene.gltf: images[0] 'albedo.png': cannot be decoded"}));
}

TEST_F(GltfTest, RejectsIndexOutOfRange) {
    GltfBuilder b;
    int pos = b.add_floats(kTriangle, "VEC3");
    b.add_mesh({{"POSITION", pos}}, b.add_scalars<uint16_t>({0, 1, 5}, kUnsignedShort));
    auto r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse,
                           {"scene.gltf: meshes[0].primitives[0]", "index 5", "out of range"}));
}

TEST_F(GltfTest, RejectsReferencesToMissingObjects) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.add_node({{"mesh", 3}});
    auto r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse,
                           {"scene.gltf: nodes[0].mesh: mesh 3 does not exist (the file has 1)"}));

    b.doc()["nodes"][0] = {{"mesh", 0}};
    b.doc()["meshes"][0]["primitives"][0]["material"] = 2;
    r = load_with_bin(b);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse, {"meshes[0].primitives[0].material: material 2"}));
}

TEST_F(GltfTest, RejectsNodeCycle) {
    // 0 is a root; 1 -> 2 -> 3 -> 1 has no root.
    json doc = {
        {"asset", {{"version", "2.0"}}},
        {"nodes",
         {{{"name", "root"}}, {{"children", {2}}}, {{"children", {3}}}, {{"children", {1}}}}}};
    auto r = load_json(doc);
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse,
                           {"scene.gltf: the node hierarchy has a cycle (nodes[1] -> nodes[2] -> "
                            "nodes[3] -> nodes[1]"}));
    doc["nodes"] = {{{"children", {0}}}};
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kParse, {"cycle (nodes[0] -> nodes[0]"}));
    // Two parents make a graph that is not a tree either.
    doc["nodes"] = {{{"children", {2}}}, {{"children", {2}}}, {{"name", "shared"}}};
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kParse,
                           {"nodes[2] is a child of both nodes[0] and nodes[1]"}));
}

TEST_F(GltfTest, RejectsMalformedMaterialFactors) {
    json doc = {{"asset", {{"version", "2.0"}}},
                {"materials",
                 {{{"name", "ok"}},
                  {{"name", "ok"}},
                  {{"pbrMetallicRoughness", {{"baseColorFactor", {1, 1, 1}}}}}}}};
    EXPECT_TRUE(fails_with(
        load_json(doc), ErrorCode::kParse,
        {"scene.gltf: materials[2].pbrMetallicRoughness.baseColorFactor: expected 4 numbers"}));
    doc["materials"][2] = {{"emissiveFactor", {1, "x", 1}}};
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kParse,
                           {"materials[2].emissiveFactor: expected 3 numbers"}));
    doc["materials"][2] = {{"extensions", {{"KHR_materials_ior", {{"ior", "glass"}}}}}};
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kParse,
                           {"materials[2].extensions.KHR_materials_ior.ior: expected a number"}));
    doc["materials"][2]["extensions"]["KHR_materials_ior"]["ior"] = 0.5;
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kParse,
                           {"materials[2].extensions.KHR_materials_ior.ior: 0.5 is outside [1, "}));
    doc["materials"][2]["extensions"]["KHR_materials_ior"]["ior"] = 0;
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kUnsupported,
                           {"KHR_materials_ior.ior: 0 (the specular-glossiness"}));
    // The newer material extensions check their ranges too.
    doc["materials"][2] = {
        {"extensions", {{"KHR_materials_sheen", {{"sheenColorFactor", {0.5, -1, 0.5}}}}}}};
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kParse,
                           {"KHR_materials_sheen.sheenColorFactor: -1 is outside [0, 1]"}));
    doc["materials"][2] = {
        {"extensions", {{"KHR_materials_clearcoat", {{"clearcoatFactor", 1.5}}}}}};
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kParse,
                           {"KHR_materials_clearcoat.clearcoatFactor: 1.5 is outside [0, 1]"}));
    doc["materials"][2] = {
        {"extensions", {{"KHR_materials_specular", {{"specularColorFactor", {1, 1, -0.5}}}}}}};
    EXPECT_TRUE(fails_with(load_json(doc), ErrorCode::kParse,
                           {"specularColorFactor: must be non-negative"}));
}

TEST_F(GltfTest, RejectsTruncatedGlbWithTheFileName) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    const std::vector<uint8_t> glb = b.glb();
    const std::vector<uint8_t> truncated(glb.begin(), glb.begin() + std::ptrdiff_t(glb.size() / 2));
    auto r = load_gltf(write("scene.glb", truncated));
    EXPECT_TRUE(fails_with(r, ErrorCode::kParse, {"scene.glb: "}));
}

// A .glb whose header or chunk lengths do not fit the file is refused before tinygltf reads it
// (found by fuzz_gltf: a Draco .glb cut short, whose JSON the importer rewrites, had tinygltf
// read past the end of its BIN chunk; tests/fuzz/regressions/fuzz_gltf).
TEST_F(GltfTest, AGlbWhoseChunksDoNotFitTheFileIsRefusedSayingWhich) {
    std::vector<uint8_t> glb = draco_gltf(grid_mesh(4), 0).glb();
    ASSERT_LOADED(load_gltf(write("whole.glb", glb)));
    std::vector<uint8_t> cut(glb.begin(), glb.end() - 3);
    EXPECT_TRUE(fails_with(load_gltf(write("cut.glb", cut)), ErrorCode::kParse,
                           {"cut.glb: ", "header gives a length of", "(truncated?)"}));
    // The header made to agree: the BIN chunk still says more than the file holds.
    const uint32_t size = uint32_t(cut.size());
    std::memcpy(cut.data() + 8, &size, 4);
    EXPECT_TRUE(fails_with(load_gltf(write("cut.glb", cut)), ErrorCode::kParse,
                           {"cut.glb: ", "chunk 1 of the .glb", "left in the file"}));
    std::vector<uint8_t> no_json = glb;
    no_json[16] = 'X';
    EXPECT_TRUE(fails_with(load_gltf(write("odd.glb", no_json)), ErrorCode::kParse,
                           {"the first chunk of the .glb is not its JSON"}));
}

// Flattening the Node Hierarchy

class FlattenTest : public GltfTest {};

TEST_F(FlattenTest, ComposesParentTranslateRotateWithChildScale) {
    const float h = std::sqrt(0.5f);
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    json& d = b.doc();
    d["extensions"] = {{"KHR_lights_punctual", {{"lights", {{{"type", "point"}}}}}}};
    // Parent: translate (1,2,3) after +90 degrees about Z. Child: T(1,0,0) * S(2).
    b.add_node({{"translation", {1, 2, 3}}, {"rotation", {0, 0, h, h}}, {"children", {1}}});
    b.add_node({{"translation", {1, 0, 0}},
                {"scale", {2, 2, 2}},
                {"mesh", 0},
                {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    FlatScene flat = flatten(scene, 0);
    ASSERT_EQ(flat.meshes.size(), 1u);
    EXPECT_EQ(flat.meshes[0].mesh, 0);
    // (1,0,0): scale -> (2,0,0), child T -> (3,0,0), rotate -> (0,3,0), parent T -> (1,5,3).
    Vec3f v = flat.meshes[0].to_world.transform_point(scene.meshes[0].positions[1]);
    expect_vec(v, 1, 5, 3);
    // (0,1,0) -> (0,2,0) -> (1,2,0) -> (-2,1,0) -> (-1,3,3).
    expect_vec(flat.meshes[0].to_world.transform_point(scene.meshes[0].positions[2]), -1, 3, 3);
    ASSERT_EQ(flat.lights.size(), 1u);
    expect_vec(flat.lights[0].position, 1, 3, 3);
    expect_vec(flat.lights[0].direction, 0, 0, -1);  // a rotation about Z keeps -Z
}

TEST_F(FlattenTest, UsesNodeMatrixColumnMajor) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    // Scale x by 3, then translate by (4,5,6); glTF matrices are column-major.
    b.add_node({{"matrix", {3, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 4, 5, 6, 1}}, {"mesh", 0}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_TRUE(scene.nodes[0].matrix.has_value());
    FlatScene flat = flatten(scene, 0);
    ASSERT_EQ(flat.meshes.size(), 1u);
    expect_vec(flat.meshes[0].to_world.transform_point(Vec3f(1, 1, 1)), 7, 6, 7);
}

TEST_F(FlattenTest, InstancesOnlyTheDisplayedScene) {
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.add_node({{"mesh", 0}});
    b.add_node({{"mesh", 0}, {"translation", {0, 0, 9}}});
    b.doc()["scenes"] = {{{"nodes", {0}}}, {{"nodes", {1}}}};
    b.doc()["scene"] = 1;
    LOAD_OR_FAIL(scene, load_with_bin(b));
    EXPECT_EQ(scene.roots, (std::vector<int>{1}));
    FlatScene flat = flatten(scene, 0);
    ASSERT_EQ(flat.meshes.size(), 1u);
    expect_vec(flat.meshes[0].to_world.transform_point(Vec3f(0.0f)), 0, 0, 9);
}

// EXT_mesh_gpu_instancing: each instance is T * R * S, placed after the node's own transform.
TEST_F(FlattenTest, GpuInstancesPlaceTheMeshAfterTheNodeTransform) {
    const float h = std::sqrt(0.5f);
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    json& d = b.doc();
    d["extensionsUsed"] = {"EXT_mesh_gpu_instancing"};
    d["extensionsRequired"] = {"EXT_mesh_gpu_instancing"};
    const int t = b.add_floats({1, 0, 0, 0, 2, 0, 0, 0, 3}, "VEC3");
    const int r = b.add_floats({0, 0, 0, 1, 0, 0, h, h, 0, 0, 0, 1}, "VEC4");
    const int s = b.add_floats({1, 1, 1, 1, 1, 1, 2, 2, 2}, "VEC3");
    b.add_node({{"translation", {0, 0, 10}},
                {"mesh", 0},
                {"extensions",
                 {{"EXT_mesh_gpu_instancing",
                   {{"attributes", {{"TRANSLATION", t}, {"ROTATION", r}, {"SCALE", s}}}}}}}});
    b.set_scene({0});
    LOAD_OR_FAIL(scene, load_with_bin(b));
    EXPECT_TRUE(scene.warnings.empty()) << scene.warnings.front();
    ASSERT_EQ(scene.nodes[0].instances.size(), 3u);
    FlatScene flat = flatten(scene, 0);
    ASSERT_EQ(flat.meshes.size(), 3u);
    const Vec3f corner(1, 0, 0);  // the triangle's vertex 1
    // Instance 0: T(1,0,0), then the node's T(0,0,10).
    expect_vec(flat.meshes[0].to_world.transform_point(corner), 2, 0, 10);
    // Instance 1: +90 degrees about Z takes (1,0,0) to (0,1,0); then T(0,2,0) and the node's.
    expect_vec(flat.meshes[1].to_world.transform_point(corner), 0, 3, 10);
    // Instance 2: scale 2, T(0,0,3), the node's.
    expect_vec(flat.meshes[2].to_world.transform_point(corner), 2, 0, 13);
    for (const MeshInstance& inst : flat.meshes) EXPECT_EQ(inst.mesh, 0);
}

TEST_F(FlattenTest, GpuInstancingNeedsOneCountAndTellsWhatIsWrong) {
    auto load = [&](json attributes) {
        GltfBuilder b;
        b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
        b.doc()["extensionsUsed"] = {"EXT_mesh_gpu_instancing"};
        json resolved = json::object();
        for (auto& [name, values] : attributes.items()) {
            const std::vector<float> v = values.get<std::vector<float>>();
            resolved[name] = b.add_floats(v, name == "ROTATION" ? "VEC4" : "VEC3");
        }
        if (attributes.empty()) resolved = json::object();
        b.add_node({{"mesh", 0},
                    {"extensions", {{"EXT_mesh_gpu_instancing", {{"attributes", resolved}}}}}});
        b.set_scene({0});
        return load_with_bin(b);
    };
    EXPECT_TRUE(fails_with(load({{"TRANSLATION", {0, 0, 0, 1, 1, 1}}, {"SCALE", {1, 1, 1}}}),
                           ErrorCode::kParse,
                           {"nodes[0].extensions.EXT_mesh_gpu_instancing.attributes.SCALE",
                            "has 1 instances but the other attributes have 2"}));
    EXPECT_TRUE(fails_with(load({{"ROTATION", {0, 0, 0, 0}}}), ErrorCode::kParse,
                           {"ROTATION", "instance 0 has a zero quaternion"}));
    EXPECT_TRUE(fails_with(load(json::object()), ErrorCode::kParse,
                           {"names none of TRANSLATION, ROTATION and SCALE"}));
    EXPECT_TRUE(fails_with(load({{"TRANSLATION", {0, 0, std::nanf("")}}}), ErrorCode::kParse,
                           {"TRANSLATION", "must be finite"}));

    // A few kilobytes may not ask for millions of placements: 1,000 instances of a mesh of
    // 5,000 primitives is 5 million.
    GltfBuilder many;
    json prims = json::array();
    const int pos = many.add_floats(kTriangle, "VEC3");
    for (int i = 0; i < 5000; ++i) prims.push_back({{"attributes", {{"POSITION", pos}}}});
    many.push("meshes", {{"primitives", prims}});
    many.doc()["extensionsUsed"] = {"EXT_mesh_gpu_instancing"};
    const int t = many.add_floats(std::vector<float>(3000, 0.0f), "VEC3");
    many.add_node(
        {{"mesh", 0},
         {"extensions", {{"EXT_mesh_gpu_instancing", {{"attributes", {{"TRANSLATION", t}}}}}}}});
    many.set_scene({0});
    EXPECT_TRUE(fails_with(load_with_bin(many), ErrorCode::kUnsupported,
                           {"nodes[0]", "5000000 times", "more than the 4194304 supported"}));
}

TEST(FlattenHandMadeTest, StopsAtACycleInAHandMadeScene) {
    SceneDesc scene;
    scene.nodes.resize(2);
    scene.nodes[0].children = {1};
    scene.nodes[1].children = {0};
    scene.nodes[1].meshes = {0};
    scene.meshes.resize(1);
    scene.roots = {0};
    FlatScene flat = flatten(scene, 0);
    EXPECT_EQ(flat.meshes.size(), 1u);  // terminates; node 1 is visited once before the depth cap
}

// Animation Sampling

AnimationChannel channel(AnimationPath path, Interpolation interp, std::vector<float> times,
                         std::vector<float> values) {
    AnimationChannel c;
    c.node = 0;
    c.path = path;
    c.interpolation = interp;
    c.times = std::move(times);
    c.values = std::move(values);
    return c;
}

// The node-0 translation (or the image of `p`) after animating a one-node scene at `time`.
Vec3f animated_point(const AnimationChannel& c, float time, Vec3f p = Vec3f(0.0f)) {
    SceneDesc scene;
    scene.nodes.resize(1);
    scene.animations.push_back({"a", {c}});
    return evaluate_local_transforms(scene, time).at(0).transform_point(p);
}

TEST(AnimationTest, LinearTranslationIsInterpolatedMidway) {
    auto c =
        channel(AnimationPath::kTranslation, Interpolation::kLinear, {0, 2}, {0, 0, 0, 2, 4, 6});
    expect_vec(animated_point(c, 1.0f), 1, 2, 3);
    expect_vec(animated_point(c, 0.5f), 0.5f, 1, 1.5f);
}

TEST(AnimationTest, StepHoldsTheEarlierKey) {
    auto c = channel(AnimationPath::kTranslation, Interpolation::kStep, {0, 1, 2},
                     {0, 0, 0, 10, 0, 0, 20, 0, 0});
    expect_vec(animated_point(c, 0.99f), 0, 0, 0);
    expect_vec(animated_point(c, 1.0f), 10, 0, 0);
    expect_vec(animated_point(c, 1.5f), 10, 0, 0);
    expect_vec(animated_point(c, 2.0f), 20, 0, 0);
}

TEST(AnimationTest, RotationIsSlerped) {
    const float h = std::sqrt(0.5f);
    auto c = channel(AnimationPath::kRotation, Interpolation::kLinear, {0, 1},
                     {0, 0, 0, 1, 0, h, 0, h});  // identity to +90 degrees about Y
    // Halfway: 45 degrees about Y takes +X to (cos 45, 0, -sin 45).
    expect_vec(animated_point(c, 0.5f, Vec3f(1, 0, 0)), h, 0, -h);
    expect_vec(animated_point(c, 1.0f, Vec3f(1, 0, 0)), 0, 0, -1);
    // A quarter: 22.5 degrees, which a normalized lerp would not give exactly.
    const float a = kPi / 8;
    expect_vec(animated_point(c, 0.25f, Vec3f(1, 0, 0)), std::cos(a), 0, -std::sin(a));
}

TEST(AnimationTest, CubicSplineScalesTangentsByTheKeyInterval) {
    // Keys at 0 s and 2 s, value 0 -> 1 along x, out-tangent 1/s at key 0, in-tangent 0 at key 1.
    auto c = channel(AnimationPath::kTranslation, Interpolation::kCubicSpline, {0, 2},
                     {9, 9, 9, 0, 0, 0, 1, 0, 0,   /* key 0: in, value, out */
                      0, 0, 0, 1, 0, 0, 9, 9, 9}); /* key 1: in, value, out */
    // u = 0.5: h00 = 0.5, h10 = 0.125, h01 = 0.5, h11 = -0.125; m0 = 2 s * 1/s.
    expect_vec(animated_point(c, 1.0f), 0.75f, 0, 0);
    // The ends give the values, never the tangents.
    expect_vec(animated_point(c, 0.0f), 0, 0, 0);
    expect_vec(animated_point(c, 2.0f), 1, 0, 0);
}

TEST(AnimationTest, CubicSplineRotationIsNormalized) {
    const float h = std::sqrt(0.5f);
    auto c = channel(AnimationPath::kRotation, Interpolation::kCubicSpline, {0, 1},
                     {0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0,   /* key 0 */
                      0, 0, 0, 0, 0, h, 0, h, 0, 0, 0, 0}); /* key 1 */
    SceneDesc scene;
    scene.nodes.resize(1);
    scene.animations.push_back({"a", {c}});
    Mat4 m = evaluate_local_transforms(scene, 0.5f).at(0);
    EXPECT_NEAR(m.determinant3(), 1.0f, 1e-5);
    EXPECT_NEAR(length(m.transform_vector(Vec3f(1, 0, 0))), 1.0f, 1e-5);
}

TEST(AnimationTest, ClampsBeforeTheFirstAndAfterTheLastKey) {
    auto c = channel(AnimationPath::kScale, Interpolation::kLinear, {1, 2}, {5, 5, 5, 7, 7, 7});
    expect_vec(animated_point(c, 0.0f, Vec3f(1, 1, 1)), 5, 5, 5);
    expect_vec(animated_point(c, -3.0f, Vec3f(1, 1, 1)), 5, 5, 5);
    expect_vec(animated_point(c, 10.0f, Vec3f(1, 1, 1)), 7, 7, 7);
    expect_vec(animated_point(c, 1.5f, Vec3f(1, 1, 1)), 6, 6, 6);
}

TEST(AnimationTest, UnanimatedPathsKeepTheNodeValues) {
    SceneDesc scene;
    scene.nodes.resize(1);
    scene.nodes[0].translation = Vec3f(0, 0, 4);
    scene.nodes[0].scale = Vec3f(2.0f);
    scene.animations.push_back({"a",
                                {channel(AnimationPath::kTranslation, Interpolation::kLinear,
                                         {0, 1}, {0, 0, 0, 1, 0, 0})}});
    // Translation animated to (0.5,0,0); the scale of 2 stays.
    expect_vec(evaluate_local_transforms(scene, 0.5f).at(0).transform_point(Vec3f(1, 0, 0)), 2.5f,
               0, 0);
}

class AnimationGltfTest : public GltfTest {};

TEST_F(AnimationGltfTest, LoadsChannelsAndEvaluatesThemThroughFlatten) {
    const float h = std::sqrt(0.5f);
    GltfBuilder b;
    b.add_mesh({{"POSITION", b.add_floats(kTriangle, "VEC3")}});
    b.add_node({{"mesh", 0}, {"translation", {0, 0, 1}}});
    b.set_scene({0});
    int times = b.add_floats({0, 2}, "SCALAR");
    int moves = b.add_floats({0, 0, 0, 4, 0, 0}, "VEC3");
    int turns = b.add_floats({0, 0, 0, 1, 0, 0, h, h}, "VEC4");
    int grows = b.add_floats({0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 3, 3, 3, 0, 0, 0}, "VEC3");
    b.doc()["animations"] = {
        {{"name", "go"},
         {"samplers",
          {{{"input", times}, {"output", moves}},
           {{"input", times}, {"output", turns}, {"interpolation", "STEP"}},
           {{"input", times}, {"output", grows}, {"interpolation", "CUBICSPLINE"}}}},
         {"channels",
          {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "translation"}}}},
           {{"sampler", 1}, {"target", {{"node", 0}, {"path", "rotation"}}}},
           {{"sampler", 2}, {"target", {{"node", 0}, {"path", "scale"}}}},
           {{"sampler", 0}, {"target", {{"node", 0}, {"path", "weights"}}}}}}}};
    LOAD_OR_FAIL(scene, load_with_bin(b));
    ASSERT_EQ(scene.animations.size(), 1u);
    const AnimationDesc& anim = scene.animations[0];
    EXPECT_EQ(anim.name, "go");
    ASSERT_EQ(anim.channels.size(), 3u);  // the weights channel is skipped, with a warning
    ASSERT_EQ(scene.warnings.size(), 1u);
    EXPECT_TRUE(contains(scene.warnings[0], "whose mesh has no morph targets; skipped"));
    EXPECT_EQ(anim.channels[0].interpolation, Interpolation::kLinear);
    EXPECT_EQ(anim.channels[1].path, AnimationPath::kRotation);
    EXPECT_EQ(anim.channels[1].interpolation, Interpolation::kStep);
    EXPECT_EQ(anim.channels[2].interpolation, Interpolation::kCubicSpline);
    EXPECT_EQ(anim.channels[2].values.size(), 18u);
    EXPECT_EQ(anim.channels[0].times, (std::vector<float>{0, 2}));

    // t = 1: translation (2,0,0) (the node's own (0,0,1) is replaced), rotation still the identity
    // (STEP), scale halfway along a flat-tangent spline: 2.
    FlatScene flat = flatten(scene, 1.0f);
    ASSERT_EQ(flat.meshes.size(), 1u);
    expect_vec(flat.meshes[0].to_world.transform_point(Vec3f(1, 0, 0)), 4, 0, 0);
    // t = 3 (clamped to 2): translation (4,0,0), +90 degrees about Z, scale 3: (1,0,0) -> (4,3,0).
    flat = flatten(scene, 3.0f);
    expect_vec(flat.meshes[0].to_world.transform_point(Vec3f(1, 0, 0)), 4, 3, 0);
}

TEST_F(AnimationGltfTest, RejectsOutputOfTheWrongLength) {
    GltfBuilder b;
    b.add_node({{"translation", {0, 0, 1}}});
    int times = b.add_floats({0, 1, 2}, "SCALAR");
    int moves = b.add_floats({0, 0, 0, 4, 0, 0}, "VEC3");
    b.doc()["animations"] = {
        {{"samplers", {{{"input", times}, {"output", moves}}}},
         {"channels", {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "translation"}}}}}}}};
    EXPECT_TRUE(
        fails_with(load_with_bin(b), ErrorCode::kParse,
                   {"scene.gltf: animations[0].samplers[0].output: has 2 elements but 3 keys"}));
}

}  // namespace
}  // namespace yafrid
