// Tests of load_obj() (OBJ geometry, MTL materials, the asset sandbox) and load_texture_file().
#include <gtest/gtest.h>
#include <stb/stb_image_write.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>

#include "core/image.h"
#include "scene/importers.h"
#include "test_util.h"
#include "util/files.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

using testing::contains;
using testing::message_of;
using testing::TempDir;

// A 2x3 RGB image with distinct texels.
std::vector<uint8_t> test_texels(int channels) {
    std::vector<uint8_t> texels(2 * 3 * channels);
    for (size_t i = 0; i < texels.size(); ++i) texels[i] = static_cast<uint8_t>(17 * i + 3);
    return texels;
}

void write_png(const fs::path& path, int channels) {
    fs::create_directories(path.parent_path());
    std::vector<uint8_t> texels = test_texels(channels);
    ASSERT_NE(stbi_write_png(path.c_str(), 2, 3, channels, texels.data(), 2 * channels), 0);
}

const char* kSquare =
    "v 0 0 0\n"
    "v 1 0 0\n"
    "v 1 1 0\n"
    "v 0 1 0\n";

class ObjTest : public ::testing::Test {
  protected:
    // Writes scene.obj (and optionally m.mtl) into the temporary folder and loads it.
    Result<SceneDesc> load(const std::string& obj, const std::string& mtl = "",
                           bool strict = false) {
        if (!mtl.empty()) dir_.write("m.mtl", mtl);
        return load_obj(dir_.write("scene.obj", obj), strict);
    }

    // The one material of a one-triangle scene using material "m" from `mtl`.
    Result<MaterialDesc> material(const std::string& mtl, bool strict = false) {
        Result<SceneDesc> scene = load(std::string("mtllib m.mtl\n") + kSquare +
                                           "usemtl m\n"
                                           "f 1 2 3\n",
                                       mtl, strict);
        if (!scene.ok()) return scene.error();
        if (scene->materials.size() != 1 || scene->meshes[0].material != 0) {
            return Error(ErrorCode::kInternal, "expected one material");
        }
        return scene->materials[0];
    }

    TempDir dir_;
};

// Geometry

TEST_F(ObjTest, QuadFacesAreFanTriangulated) {
    Result<SceneDesc> scene = load(std::string(kSquare) + "f 1 2 3 4\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    ASSERT_EQ(scene->meshes.size(), 1u);
    const MeshDesc& mesh = scene->meshes[0];
    EXPECT_EQ(mesh.positions.size(), 4u);
    EXPECT_EQ(mesh.indices, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3}));
    ASSERT_EQ(mesh.normals.size(), 4u);  // generated
    EXPECT_EQ(mesh.normals[0], Vec3f(0, 0, 1));
    EXPECT_TRUE(mesh.uvs.empty());
    EXPECT_EQ(mesh.material, -1);
}

TEST_F(ObjTest, PolygonFacesAreFanTriangulated) {
    Result<SceneDesc> scene = load(std::string(kSquare) + "v 0.5 2 0\nf 1 2 3 5 4\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    EXPECT_EQ(scene->meshes[0].indices, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3, 0, 3, 4}));
}

TEST_F(ObjTest, NegativeIndicesCountBackFromTheLatestVertex) {
    Result<SceneDesc> scene = load(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
        "f -3 -2 -1\n"
        "v 5 5 5\nv 6 5 5\nv 5 6 5\n"
        "f -3 -2 -1\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    const MeshDesc& mesh = scene->meshes[0];
    ASSERT_EQ(mesh.positions.size(), 6u);
    EXPECT_EQ(mesh.indices, (std::vector<uint32_t>{0, 1, 2, 3, 4, 5}));
    EXPECT_EQ(mesh.positions[3], Vec3f(5, 5, 5));
    EXPECT_EQ(mesh.positions[5], Vec3f(5, 6, 5));
}

TEST_F(ObjTest, PositionNormalFormKeepsTheFileNormals) {
    // The normal faces away from the winding's normal: it must be kept, not regenerated.
    Result<SceneDesc> scene = load(std::string(kSquare) + "vn 0 0 -2\nf 1//1 2//1 3//1\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    const MeshDesc& mesh = scene->meshes[0];
    ASSERT_EQ(mesh.normals.size(), 3u);
    for (const Vec3f& n : mesh.normals) EXPECT_EQ(n, Vec3f(0, 0, -1));
    EXPECT_TRUE(mesh.uvs.empty());
}

TEST_F(ObjTest, FullVertexFormReadsTexcoordsWithATopLeftOrigin) {
    Result<SceneDesc> scene = load(std::string(kSquare) +
                                   "vt 0 0\nvt 1 0.25\nvt 1 1\n"
                                   "vn 0 0 1\n"
                                   "f 1/1/1 2/2/1 3/3/1\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    const MeshDesc& mesh = scene->meshes[0];
    ASSERT_EQ(mesh.uvs.size(), 3u);
    EXPECT_FLOAT_EQ(mesh.uvs[0].y, 1.0f);
    EXPECT_FLOAT_EQ(mesh.uvs[1].x, 1.0f);
    EXPECT_FLOAT_EQ(mesh.uvs[1].y, 0.75f);
}

TEST_F(ObjTest, VerticesAreSharedOnlyWhenAllIndicesMatch) {
    Result<SceneDesc> scene = load(std::string(kSquare) +
                                   "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\n"
                                   "f 1/1 2/2 3/3\n"
                                   "f 1/1 3/3 4/4\n"
                                   "f 1/5 2/2 3/3\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    const MeshDesc& mesh = scene->meshes[0];
    EXPECT_EQ(mesh.positions.size(), 5u);
    EXPECT_EQ(mesh.indices, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3, 4, 1, 2}));
}

TEST_F(ObjTest, VerticesWithoutNormalsGetFaceNormalsBesideGivenOnes) {
    Result<SceneDesc> scene = load(std::string(kSquare) +
                                   "vn 0 1 0\n"
                                   "f 1//1 2//1 3//1\n"
                                   "f 1 3 4\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    const MeshDesc& mesh = scene->meshes[0];
    ASSERT_EQ(mesh.positions.size(), 6u);
    EXPECT_EQ(mesh.normals[0], Vec3f(0, 1, 0));
    EXPECT_EQ(mesh.normals[3], Vec3f(0, 0, 1));
}

TEST_F(ObjTest, EachGroupAndMaterialPairIsOneMesh) {
    Result<SceneDesc> scene = load(std::string("mtllib m.mtl\n") + kSquare +
                                       "f 1 2 3\n"  // before any o/g/usemtl: default material
                                       "o box\n"
                                       "g a\n"
                                       "usemtl red\n"
                                       "f 1 2 3\n"
                                       "usemtl blue\n"
                                       "f 1 2 3\n"
                                       "g b\n"
                                       "f 1 3 4\n"
                                       "g a\n"
                                       "usemtl red\n"
                                       "f 1 3 4\n",
                                   "newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    ASSERT_EQ(scene->meshes.size(), 4u);
    const std::vector<MeshDesc>& m = scene->meshes;
    EXPECT_EQ(m[0].name, "scene");
    EXPECT_EQ(m[0].material, -1);
    EXPECT_EQ(m[1].name, "box/a");
    EXPECT_EQ(m[1].indices.size(), 6u);  // the second "g a / usemtl red" run joins it
    EXPECT_EQ(m[2].name, "box/a");
    EXPECT_EQ(m[3].name, "box/b");
    EXPECT_EQ(m[2].material, m[3].material);
    ASSERT_EQ(scene->materials.size(), 2u);
    EXPECT_EQ(scene->materials[m[1].material].name, "red");
    EXPECT_EQ(scene->materials[m[2].material].name, "blue");
}

TEST_F(ObjTest, OneRootNodeHoldsEveryMesh) {
    Result<SceneDesc> scene = load(std::string(kSquare) + "g a\nf 1 2 3\ng b\nf 1 3 4\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    ASSERT_EQ(scene->nodes.size(), 1u);
    EXPECT_EQ(scene->roots, std::vector<int>{0});
    EXPECT_EQ(scene->nodes[0].meshes, (std::vector<int>{0, 1}));
    EXPECT_FALSE(scene->nodes[0].matrix.has_value());
    EXPECT_EQ(scene->nodes[0].translation, Vec3f(0.0f));
    EXPECT_TRUE(scene->cameras.empty());
    EXPECT_EQ(scene->source, dir_.path() / "scene.obj");
}

TEST_F(ObjTest, UnknownDirectivesCommentsAndContinuationsAreHandled) {
    Result<SceneDesc> scene = load(
        "# a comment\r\n"
        "v 0 0 0 1\r\n"            // w is ignored
        "v 1 0 0 0.5 0.5 0.5\r\n"  // so are vertex colours
        "v 0 1 0\r\n"
        "vp 0.5 0.5\r\n"
        "s 1\r\n"
        "s off\r\n"
        "l 1 2\r\n"
        "cstype bezier\r\n"
        "frobnicate 1 2 3\r\n"
        "f 1 2 \\\r\n"
        "  3 # the last corner\r\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    EXPECT_EQ(scene->meshes[0].indices, (std::vector<uint32_t>{0, 1, 2}));
}

TEST_F(ObjTest, OutOfRangeFaceIndexNamesFileAndLine) {
    Result<SceneDesc> scene = load(std::string(kSquare) + kSquare + "\nf 1 2 9\n");
    EXPECT_TRUE(contains(message_of(scene),
                         "scene.obj:10: face index 9 is out of range (the file has 8 vertices so "
                         "far)"));
    EXPECT_EQ(scene.error().code, ErrorCode::kParse);
}

TEST_F(ObjTest, ZeroFaceIndexIsRejected) {
    Result<SceneDesc> scene = load(std::string(kSquare) + "f 0 1 2\n");
    EXPECT_TRUE(contains(message_of(scene), "scene.obj:5: face index 0 is invalid"));
}

TEST_F(ObjTest, NegativeIndexBeforeTheFirstVertexIsRejected) {
    Result<SceneDesc> scene = load(std::string(kSquare) + "f -1 -2 -5\n");
    EXPECT_TRUE(contains(message_of(scene), "face index -5 is out of range"));
}

TEST_F(ObjTest, TexcoordAndNormalIndicesAreChecked) {
    Result<SceneDesc> uv = load(std::string(kSquare) + "vt 0 0\nf 1/1 2/2 3/1\n");
    EXPECT_TRUE(contains(message_of(uv),
                         "scene.obj:6: texture coordinate index 2 is out of range (the file has 1 "
                         "texture coordinates so far)"));
    Result<SceneDesc> n = load(std::string(kSquare) + "f 1//1 2//1 3//1\n");
    EXPECT_TRUE(contains(message_of(n), "scene.obj:5: normal index 1 is out of range"));
}

TEST_F(ObjTest, BadNumberNamesTheLine) {
    Result<SceneDesc> scene = load("v 0 0 0\nv 1 zero 0\n");
    EXPECT_TRUE(contains(message_of(scene), "scene.obj:2: bad number 'zero' in 'v'"));
    Result<SceneDesc> index = load(std::string(kSquare) + "f 1 2 3.5\n");
    EXPECT_TRUE(contains(message_of(index), "scene.obj:5: bad face index '3.5'"));
    Result<SceneDesc> few = load("v 0 0\n");
    EXPECT_TRUE(contains(message_of(few), "scene.obj:1: 'v' needs 3 numbers, found 2"));
}

TEST_F(ObjTest, MalformedFacesAreRejected) {
    Result<SceneDesc> two = load(std::string(kSquare) + "f 1 2\n");
    EXPECT_TRUE(contains(message_of(two), "scene.obj:5: a face needs at least 3 vertices"));
    Result<SceneDesc> slashes = load(std::string(kSquare) + "f 1/1/1/1 2 3\n");
    EXPECT_TRUE(contains(message_of(slashes), "bad face vertex '1/1/1/1'"));
    Result<SceneDesc> empty = load(std::string(kSquare) + "f 1/ 2 3\n");
    EXPECT_TRUE(contains(message_of(empty), "bad face vertex '1/'"));
}

TEST_F(ObjTest, FileWithoutFacesIsRejected) {
    Result<SceneDesc> scene = load(kSquare);
    EXPECT_TRUE(contains(message_of(scene), "has no faces"));
}

TEST_F(ObjTest, UndefinedMaterialIsAWarningOrUnderStrictAnError) {
    const std::string obj = std::string("mtllib m.mtl\n") + kSquare +
                            "usemtl nothing\n"
                            "f 1 2 3\n";
    Result<SceneDesc> lenient = load(obj, "newmtl something\nKd 1 1 1\n");
    ASSERT_TRUE(lenient.ok()) << message_of(lenient);
    ASSERT_EQ(lenient->warnings.size(), 1u);
    EXPECT_TRUE(contains(lenient->warnings[0],
                         "scene.obj:6: material 'nothing' is not defined by "
                         "any mtllib; the default material is used"));
    EXPECT_EQ(lenient->meshes.at(0).material, -1);  // the renderer's grey diffuse default
    Result<SceneDesc> scene = load(obj, "newmtl something\nKd 1 1 1\n", true);
    EXPECT_TRUE(contains(message_of(scene),
                         "scene.obj:6: material 'nothing' is not defined by any mtllib"));
    Result<SceneDesc> no_lib = load(std::string(kSquare) + "usemtl red\nf 1 2 3\n", "", true);
    EXPECT_TRUE(contains(message_of(no_lib), "no mtllib was given"));
}

TEST_F(ObjTest, MissingMtllibIsAWarningOrUnderStrictAnError) {
    const std::string obj = std::string("mtllib gone.mtl\n") + kSquare + "usemtl m\nf 1 2 3\n";
    Result<SceneDesc> lenient = load(obj);
    ASSERT_TRUE(lenient.ok()) << message_of(lenient);
    ASSERT_EQ(lenient->warnings.size(), 2u);
    EXPECT_TRUE(contains(lenient->warnings[0], "scene.obj:1: mtllib 'gone.mtl' not found"));
    EXPECT_TRUE(contains(lenient->warnings[1], "material 'm' is not defined"));
    Result<SceneDesc> scene = load(obj, "", true);
    EXPECT_TRUE(contains(message_of(scene),
                         "scene.obj:1: mtllib 'gone.mtl': asset 'gone.mtl' "
                         "not found"));
}

TEST_F(ObjTest, MtllibNamingAFolderIsRefused) {
    fs::create_directories(dir_.path() / "folder.mtl");
    Result<SceneDesc> scene = load(std::string("mtllib folder.mtl\n") + kSquare + "f 1 2 3\n");
    EXPECT_TRUE(contains(message_of(scene), "scene.obj:1: mtllib 'folder.mtl'"));
    EXPECT_TRUE(contains(message_of(scene), "not a regular file"));
}

TEST_F(ObjTest, SeveralMtllibsAreSearched) {
    dir_.write("a.mtl", "newmtl a\nKd 1 0 0\n");
    dir_.write("b.mtl", "newmtl b\nKd 0 1 0\n");
    dir_.write("c.mtl", "newmtl c\nKd 0 0 1\n");
    Result<SceneDesc> scene = load(std::string("mtllib a.mtl b.mtl\nmtllib c.mtl\n") + kSquare +
                                   "usemtl b\nf 1 2 3\nusemtl c\nf 1 3 4\n");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    ASSERT_EQ(scene->materials.size(), 2u);  // only the materials in use
    EXPECT_EQ(scene->materials[0].base_color, Rgb(0, 1, 0));
    EXPECT_EQ(scene->materials[1].base_color, Rgb(0, 0, 1));
}

TEST_F(ObjTest, CorruptedTextGivesAnErrorOrAMeshNeverACrash) {
    const std::string obj = std::string(kSquare) +
                            "vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n"
                            "f 1/1/1 2/2/1 3/3/1 4/1/1\nf -4//1 -3//1 -2//1\n";
    const std::string chars = "0123456789/- \n.fvntg#\\";
    std::mt19937 random(11);
    for (int trial = 0; trial < 300; ++trial) {
        std::string bad = obj;
        for (int k = 0; k < 3; ++k) bad[random() % bad.size()] = chars[random() % chars.size()];
        Result<SceneDesc> scene = load(bad);
        if (scene.ok()) {
            EXPECT_FALSE(scene->meshes.empty());
        }
    }
}

// MTL Mapping

TEST_F(ObjTest, MtlDiffuseMapsToALambertianSurface) {
    Result<MaterialDesc> m = material("newmtl m\nKd 0.5 0.25 0.125\nKs 0 0 0\nNs 10\nillum 2\n");
    ASSERT_TRUE(m.ok()) << message_of(m);
    EXPECT_EQ(m->base_color, Rgb(0.5f, 0.25f, 0.125f));
    EXPECT_EQ(m->metallic, 0.0f);
    EXPECT_EQ(m->specular, 0.0f);
    EXPECT_EQ(m->transmission, 0.0f);
    EXPECT_TRUE(m->double_sided);
    EXPECT_FALSE(m->base_color_texture.valid());

    Result<MaterialDesc> illum1 = material("newmtl m\nKd 0.5 0.5 0.5\nKs 1 1 1\nillum 1\n");
    ASSERT_TRUE(illum1.ok()) << message_of(illum1);
    EXPECT_EQ(illum1->specular, 0.0f);
}

TEST_F(ObjTest, MtlSpecularTakesItsRoughnessFromNs) {
    Result<MaterialDesc> m = material("newmtl m\nKd 0.2 0.2 0.2\nKs 0.5 0.5 0.5\nNs 98\nillum 2\n");
    ASSERT_TRUE(m.ok()) << message_of(m);
    EXPECT_EQ(m->metallic, 0.0f);
    EXPECT_FLOAT_EQ(m->specular, 0.5f);
    // GGX alpha = sqrt(2 / (98 + 2)); perceptual roughness = sqrt(alpha).
    EXPECT_NEAR(m->roughness, std::sqrt(std::sqrt(0.02f)), 1e-6f);
    EXPECT_EQ(m->base_color, Rgb(0.2f));
}

TEST_F(ObjTest, MtlEmissionAboveOneIsPreserved) {
    Result<MaterialDesc> bright = material("newmtl m\nKd 0 0 0\nKe 8 4 2\n");
    ASSERT_TRUE(bright.ok()) << message_of(bright);
    EXPECT_EQ(bright->emissive, Rgb(1.0f, 0.5f, 0.25f));
    EXPECT_FLOAT_EQ(bright->emissive_strength, 8.0f);

    Result<MaterialDesc> dim = material("newmtl m\nKe 0.5 0.25 0\n");
    ASSERT_TRUE(dim.ok()) << message_of(dim);
    EXPECT_EQ(dim->emissive, Rgb(0.5f, 0.25f, 0.0f));
    EXPECT_FLOAT_EQ(dim->emissive_strength, 1.0f);
}

TEST_F(ObjTest, MtlGlassIsATransmissiveVolume) {
    Result<MaterialDesc> glass = material("newmtl m\nKd 0 0 0\nKs 1 1 1\nNi 1.45\nd 1\nillum 7\n");
    ASSERT_TRUE(glass.ok()) << message_of(glass);
    EXPECT_FLOAT_EQ(glass->transmission, 1.0f);
    EXPECT_FLOAT_EQ(glass->ior, 1.45f);
    EXPECT_GT(glass->thickness, 0.0f);
    EXPECT_EQ(glass->metallic, 0.0f);
    EXPECT_EQ(glass->roughness, 0.0f);
    EXPECT_EQ(glass->base_color, Rgb(1.0f));  // black Kd, no Tf: untinted

    Result<MaterialDesc> dissolved = material("newmtl m\nKd 0.8 0.8 0.8\nd 0.25\n");
    ASSERT_TRUE(dissolved.ok()) << message_of(dissolved);
    EXPECT_FLOAT_EQ(dissolved->transmission, 0.75f);
    EXPECT_FLOAT_EQ(dissolved->ior, 1.5f);
    EXPECT_GT(dissolved->thickness, 0.0f);

    Result<MaterialDesc> tr = material("newmtl m\nTr 0.4\n");
    ASSERT_TRUE(tr.ok()) << message_of(tr);
    EXPECT_FLOAT_EQ(tr->transmission, 0.4f);
}

TEST_F(ObjTest, MtlMirrorIsAConductor) {
    Result<MaterialDesc> mirror = material("newmtl m\nKd 0 0 0\nKs 0.9 0.8 0.7\nillum 3\n");
    ASSERT_TRUE(mirror.ok()) << message_of(mirror);
    EXPECT_EQ(mirror->metallic, 1.0f);
    EXPECT_EQ(mirror->base_color, Rgb(0.9f, 0.8f, 0.7f));
    EXPECT_EQ(mirror->roughness, 0.0f);
    EXPECT_EQ(mirror->transmission, 0.0f);

    Result<MaterialDesc> rough = material("newmtl m\nKd 0 0 0\nKs 1 1 1\nNs 0\nillum 5\n");
    ASSERT_TRUE(rough.ok()) << message_of(rough);
    EXPECT_EQ(rough->metallic, 1.0f);
    EXPECT_FLOAT_EQ(rough->roughness, 1.0f);
}

TEST_F(ObjTest, MtlBadNumberNamesTheMtlFileAndLine) {
    Result<MaterialDesc> m = material("newmtl m\nKd 1 1 1\nNs shiny\n");
    EXPECT_TRUE(contains(message_of(m), "m.mtl:3: bad number 'shiny' in Ns"));
    Result<MaterialDesc> illum = material("newmtl m\nillum 2.5\n");
    EXPECT_TRUE(contains(message_of(illum), "m.mtl:2: illum needs an illumination model"));
    Result<MaterialDesc> orphan = material("Kd 1 1 1\nnewmtl m\n");
    EXPECT_TRUE(contains(message_of(orphan), "m.mtl:1: 'Kd' comes before any newmtl"));
}

// Textures

TEST_F(ObjTest, MapKdLoadsTheTexture) {
    write_png(dir_.path() / "wood.png", 3);
    Result<MaterialDesc> m = material("newmtl m\nmap_Kd -s 1 1 1 -clamp on wood.png\n");
    ASSERT_TRUE(m.ok()) << message_of(m);
    EXPECT_EQ(m->base_color_texture.texture, 0);
    EXPECT_EQ(m->base_color, Rgb(1.0f));  // the texture is not darkened by a default Kd

    Result<SceneDesc> scene = load_obj(dir_.path() / "scene.obj");
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    ASSERT_EQ(scene->textures.size(), 1u);
    const TextureDesc& tex = scene->textures[0];
    EXPECT_EQ(tex.width, 2);
    EXPECT_EQ(tex.height, 3);
    EXPECT_EQ(tex.channels, 3);
    EXPECT_EQ(tex.texels, test_texels(3));
    EXPECT_TRUE(tex.texels_f.empty());
    EXPECT_EQ(tex.wrap_s, WrapMode::kClampToEdge);
    EXPECT_EQ(tex.name, "wood.png");
}

TEST_F(ObjTest, MapKdBesideAnMtlInASubfolderIsFound) {
    write_png(dir_.path() / "materials" / "wood.png", 4);
    write_png(dir_.path() / "top.png", 1);
    dir_.write("materials/m.mtl",
               "newmtl a\nmap_Kd wood.png\n"
               "newmtl b\nmap_Kd ..\\top.png\n");  // Windows separators, still inside the scene
    Result<SceneDesc> scene =
        load_obj(dir_.write("scene.obj", std::string("mtllib materials/m.mtl\n") + kSquare +
                                             "usemtl a\nf 1 2 3\nusemtl b\nf 1 3 4\n"));
    ASSERT_TRUE(scene.ok()) << message_of(scene);
    ASSERT_EQ(scene->textures.size(), 2u);
    EXPECT_EQ(scene->textures[0].channels, 4);
    EXPECT_EQ(scene->textures[1].channels, 1);
}

TEST_F(ObjTest, MissingMapKdIsAWarningOrUnderStrictAnError) {
    const std::string mtl = "newmtl m\nKd 1 0.5 1\nmap_Kd nothere.png\n";
    Result<SceneDesc> lenient =
        load(std::string("mtllib m.mtl\n") + kSquare + "usemtl m\nf 1 2 3\n", mtl);
    ASSERT_TRUE(lenient.ok()) << message_of(lenient);
    ASSERT_EQ(lenient->warnings.size(), 1u);
    EXPECT_TRUE(contains(lenient->warnings[0],
                         "m.mtl:3: map_Kd 'nothere.png' not found; the material has no texture"));
    EXPECT_FALSE(lenient->materials.at(0).base_color_texture.valid());
    EXPECT_FLOAT_EQ(lenient->materials.at(0).base_color.y, 0.5f);
    Result<MaterialDesc> m = material(mtl, true);
    EXPECT_TRUE(contains(message_of(m), "m.mtl:3: map_Kd 'nothere.png'"));
    EXPECT_TRUE(contains(message_of(m), "not found"));
}

TEST_F(ObjTest, UndecodableMapKdIsAnError) {
    dir_.write("broken.png", "this is not a png");
    Result<MaterialDesc> m = material("newmtl m\nmap_Kd broken.png\n");
    EXPECT_TRUE(contains(message_of(m), "broken.png: cannot decode image:"));
}

// The Sandbox

TEST_F(ObjTest, MtllibOutsideTheSceneFolderIsRefused) {
    TempDir outer;
    outer.write("x.mtl", "newmtl m\nKd 1 1 1\n");
    fs::path obj = outer.write("scene/scene.obj",
                               std::string("mtllib ../x.mtl\n") + kSquare + "usemtl m\nf 1 2 3\n");
    Result<SceneDesc> scene = load_obj(obj);
    EXPECT_TRUE(contains(message_of(scene), "scene.obj:1: mtllib '../x.mtl'"));
    EXPECT_TRUE(contains(message_of(scene), "leaves the scene's folder"));
    EXPECT_EQ(scene.error().code, ErrorCode::kPermission);
}

TEST_F(ObjTest, AbsoluteMtllibIsRefused) {
    fs::path mtl = dir_.write("m.mtl", "newmtl m\nKd 1 1 1\n");
    Result<SceneDesc> scene =
        load("mtllib " + mtl.string() + "\n" + kSquare + "usemtl m\nf 1 2 3\n");
    EXPECT_TRUE(contains(message_of(scene), "is absolute"));
    EXPECT_EQ(scene.error().code, ErrorCode::kPermission);
}

TEST_F(ObjTest, MapKdOutsideTheSceneFolderIsRefused) {
    TempDir outer;
    write_png(outer.path() / "secret.png", 3);
    outer.write("scene/m.mtl", "newmtl m\nmap_Kd ../secret.png\n");
    fs::path obj = outer.write("scene/scene.obj",
                               std::string("mtllib m.mtl\n") + kSquare + "usemtl m\nf 1 2 3\n");
    Result<SceneDesc> scene = load_obj(obj);
    EXPECT_TRUE(contains(message_of(scene), "m.mtl:2: map_Kd '../secret.png'"));
    EXPECT_TRUE(contains(message_of(scene), "leaves the scene's folder"));
}

TEST_F(ObjTest, SymlinkOutOfTheSceneFolderIsRefused) {
    TempDir outer;
    fs::path secret = outer.write("secret.mtl", "newmtl m\nKd 1 1 1\n");
    fs::path obj = outer.write("scene/scene.obj",
                               std::string("mtllib link.mtl\n") + kSquare + "usemtl m\nf 1 2 3\n");
    fs::create_symlink(secret, outer.path() / "scene" / "link.mtl");
    Result<SceneDesc> scene = load_obj(obj);
    EXPECT_TRUE(contains(message_of(scene), "scene.obj:1: mtllib 'link.mtl'"));
    EXPECT_TRUE(contains(message_of(scene), "outside the scene's folder"));
    EXPECT_EQ(scene.error().code, ErrorCode::kPermission);
}

TEST_F(ObjTest, SymlinkInsideTheSceneFolderIsAccepted) {
    dir_.write("real.mtl", "newmtl m\nKd 1 1 1\n");
    fs::create_symlink(dir_.path() / "real.mtl", dir_.path() / "link.mtl");
    Result<SceneDesc> scene =
        load(std::string("mtllib link.mtl\n") + kSquare + "usemtl m\nf 1 2 3\n");
    EXPECT_TRUE(scene.ok()) << message_of(scene);
}

// load_texture_file()

class ObjTextureFileTest : public ::testing::Test {
  protected:
    TempDir dir_;
};

TEST_F(ObjTextureFileTest, PngKeepsItsBytesAndChannelCount) {
    for (int channels : {1, 2, 4}) {
        fs::path png = dir_.path() / fmt::format("c{}.png", channels);
        write_png(png, channels);
        Result<TextureDesc> tex = load_texture_file(png);
        ASSERT_TRUE(tex.ok()) << message_of(tex);
        EXPECT_EQ(tex->channels, channels);
        EXPECT_EQ(tex->texels, test_texels(channels));
        EXPECT_EQ(tex->name, png.filename().string());
    }
}

TEST_F(ObjTextureFileTest, JpegIsDecodedToEightBits) {
    std::vector<uint8_t> grey(4 * 4 * 3, 128);
    fs::path jpg = dir_.path() / "grey.jpg";
    ASSERT_NE(stbi_write_jpg(jpg.c_str(), 4, 4, 3, grey.data(), 95), 0);
    Result<TextureDesc> tex = load_texture_file(jpg);
    ASSERT_TRUE(tex.ok()) << message_of(tex);
    EXPECT_EQ(tex->width, 4);
    EXPECT_EQ(tex->channels, 3);
    ASSERT_EQ(tex->texels.size(), grey.size());
    EXPECT_NEAR(tex->texels[0], 128, 2);
}

TEST_F(ObjTextureFileTest, HdrLoadsLinearFloats) {
    const float pixels[] = {1.0f, 0.5f, 0.25f, 4.0f, 2.0f, 8.0f};
    fs::path hdr = dir_.path() / "sky.hdr";
    ASSERT_NE(stbi_write_hdr(hdr.c_str(), 2, 1, 3, pixels), 0);
    Result<TextureDesc> tex = load_texture_file(hdr);
    ASSERT_TRUE(tex.ok()) << message_of(tex);
    EXPECT_EQ(tex->width, 2);
    EXPECT_EQ(tex->height, 1);
    EXPECT_EQ(tex->channels, 3);
    EXPECT_TRUE(tex->texels.empty());
    ASSERT_EQ(tex->texels_f.size(), 6u);
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(tex->texels_f[i], pixels[i], pixels[i] * 0.01f);
}

TEST_F(ObjTextureFileTest, ExrLoadsThreeChannelFloats) {
    Image image(3, 2);
    image.at(0, 0) = Rgb(10.0f, 0.5f, 0.25f);
    image.at(2, 1) = Rgb(0.0f, 3.0f, 1.0f);
    fs::path exr = dir_.path() / "sky.exr";
    ASSERT_TRUE(write_exr(exr, image).ok());
    Result<TextureDesc> tex = load_texture_file(exr);
    ASSERT_TRUE(tex.ok()) << message_of(tex);
    EXPECT_EQ(tex->width, 3);
    EXPECT_EQ(tex->height, 2);
    EXPECT_EQ(tex->channels, 3);
    ASSERT_EQ(tex->texels_f.size(), 18u);
    EXPECT_EQ(tex->texels_f[0], 10.0f);
    EXPECT_EQ(tex->texels_f[15 + 1], 3.0f);
}

// Lossy EXR compression leaves small negative values: clamped to 0 with a warning that says how
// many and how low. A NaN or an infinity is still refused.
TEST_F(ObjTextureFileTest, NegativeHdrTexelsAreClampedWithAWarningAndNanIsRefused) {
    Image image(2, 1);
    image.at(0, 0) = Rgb(-0.002f, 0.5f, 1.0f);
    image.at(1, 0) = Rgb(2.0f, -0.0005f, 0.0f);
    fs::path exr = dir_.path() / "lossy.exr";
    ASSERT_TRUE(write_exr(exr, image).ok());
    Result<TextureDesc> tex = load_texture_file(exr);
    ASSERT_TRUE(tex.ok()) << message_of(tex);
    EXPECT_EQ(tex->texels_f[0], 0.0f);
    EXPECT_EQ(tex->texels_f[4], 0.0f);
    EXPECT_EQ(tex->texels_f[1], 0.5f);
    EXPECT_TRUE(contains(tex->warning, "lossy.exr: 2 negative texel values (down to -0.002"));
    EXPECT_TRUE(contains(tex->warning, "clamped to 0"));
    image.at(1, 0).y = std::numeric_limits<float>::quiet_NaN();
    ASSERT_TRUE(write_exr(exr, image).ok());
    EXPECT_TRUE(contains(message_of(load_texture_file(exr)), "pixel (1, 0) channel 1 is nan"));
}

TEST_F(ObjTextureFileTest, UndecodableFileNamesTheFileAndTheReason) {
    fs::path bad = dir_.write("bad.png", "not an image at all");
    Result<TextureDesc> tex = load_texture_file(bad);
    EXPECT_TRUE(contains(message_of(tex), "bad.png: cannot decode image: "));
    EXPECT_EQ(tex.error().code, ErrorCode::kParse);
    Result<TextureDesc> missing = load_texture_file(dir_.path() / "missing.png");
    EXPECT_TRUE(contains(message_of(missing), "missing.png: no such file"));
}

// A small file that declares a huge image is refused from its header, before any texel is
// allocated (20000 x 20000 would take 4.7 GB as floats).
TEST_F(ObjTextureFileTest, AHugeDeclaredSizeIsRefusedBeforeDecoding) {
    // An EXR whose header says 20000 x 20000: its data window patched in a 4 x 4 file.
    fs::path exr = dir_.path() / "huge.exr";
    ASSERT_TRUE(write_exr(exr, Image(4, 4)).ok());
    auto bytes = read_binary_file(exr);
    ASSERT_TRUE(bytes.ok());
    std::string data(bytes->begin(), bytes->end());
    size_t at = data.find(std::string("dataWindow\0box2i\0", 17));
    ASSERT_NE(at, std::string::npos);
    int32_t box[4] = {0, 0, 19999, 19999};
    std::memcpy(&data[at + 17 + 4], box, sizeof(box));
    ASSERT_TRUE(write_binary_file(exr, data.data(), data.size()).ok());
    ASSERT_LT(fs::file_size(exr), 10000u);
    // Its offset table alone would be larger than the file (a true 20000 x 20000 file is refused
    // by the texel limit, TextureSizeTest).
    Result<TextureDesc> tex = load_texture_file(exr);
    ASSERT_FALSE(tex.ok());
    EXPECT_EQ(tex.error().code, ErrorCode::kParse);
    EXPECT_TRUE(contains(message_of(tex),
                         "huge.exr: cannot read EXR: 1250 chunks declared, but "
                         "the file has room for the offsets of 3"))
        << message_of(tex);

    // A PNG whose IHDR says 20000 x 20000 (stb reads the size before any pixel).
    fs::path png = dir_.path() / "huge.png";
    write_png(png, 3);
    auto pbytes = read_binary_file(png);
    ASSERT_TRUE(pbytes.ok());
    std::string p(pbytes->begin(), pbytes->end());
    size_t ihdr = p.find("IHDR");
    ASSERT_NE(ihdr, std::string::npos);
    // 10000 x 10000 x 3 bytes (300 MB from a file of a few hundred bytes): under stb's own limit
    // of 1 GiB, over ours.
    const unsigned char side[4] = {0x00, 0x00, 0x27, 0x10};  // big-endian
    std::memcpy(&p[ihdr + 4], side, 4);
    std::memcpy(&p[ihdr + 8], side, 4);
    ASSERT_TRUE(write_binary_file(png, p.data(), p.size()).ok());
    Result<TextureDesc> ptex = load_texture_file(png);
    ASSERT_FALSE(ptex.ok());
    EXPECT_TRUE(contains(message_of(ptex), "huge.png: 10000 x 10000 texels would take"))
        << message_of(ptex);
}

// OpenEXR allocates an attribute of a type it does not know at the size the header declares:
// a 400-byte file could make it take 2 GB. Every declared size is checked against the file's.
TEST_F(ObjTextureFileTest, AnExrAttributeLargerThanTheFileIsRefusedBeforeOpenExrReadsIt) {
    fs::path exr = dir_.path() / "opaque.exr";
    ASSERT_TRUE(write_exr(exr, Image(4, 4)).ok());
    auto bytes = read_binary_file(exr);
    ASSERT_TRUE(bytes.ok());
    std::string data(bytes->begin(), bytes->end());
    // An attribute of an unknown type, declaring 2^30 bytes, first in the header (after the magic
    // number and version).
    std::string attribute("junk\0mystery\0", 13);
    const int32_t declared = int32_t(1) << 30;
    attribute.append(reinterpret_cast<const char*>(&declared), 4);
    attribute += "xyz";
    data.insert(8, attribute);
    ASSERT_TRUE(write_binary_file(exr, data.data(), data.size()).ok());
    for (const std::string& message :
         {message_of(load_texture_file(exr)), message_of(read_exr(exr))}) {
        EXPECT_TRUE(contains(message,
                             "opaque.exr: cannot read EXR: header attribute 'junk' "
                             "declares 1073741824 bytes, the file has"))
            << message;
    }
    // The file as OpenEXR wrote it (every attribute walked) reads.
    ASSERT_TRUE(write_exr(exr, Image(4, 4)).ok());
    Result<Image> image = read_exr(exr);
    ASSERT_TRUE(image.ok()) << message_of(image);
    EXPECT_EQ(image->width(), 4);
}

TEST(TextureSizeTest, LimitsTexelsAndTheRatioToTheFileSize) {
    EXPECT_TRUE(check_texture_size("t", 8192, 8192, 4, 100).ok());  // 256 MiB: the floor
    EXPECT_FALSE(check_texture_size("t", 8192, 8193, 4, 100).ok());
    EXPECT_TRUE(check_texture_size("t", 8192, 8192, 12, 1 << 20).ok());             // 1 MiB x 1024
    EXPECT_FALSE(check_texture_size("t", 16384, 16384, 1, int64_t(1) << 30).ok());  // 2^28 texels
    EXPECT_FALSE(check_texture_size("t", 0, 4, 3, 100).ok());
    EXPECT_FALSE(check_texture_size("t", int64_t(1) << 40, int64_t(1) << 40, 3, 100).ok());
}

}  // namespace
}  // namespace yafrid
