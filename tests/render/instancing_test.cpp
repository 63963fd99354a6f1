// Meshes drawn many times (EXT_mesh_gpu_instancing, or one mesh under many nodes) are stored once
// and placed by Embree instances: the same image as flattened copies, tiles bit-identical, and
// memory that does not grow with the number of copies.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <string>

#include "render/render.h"
#include "test_scenes.h"
#include "util/files.h"

namespace yafrid {
namespace {

using testing::add_camera;
using testing::lambert;
using testing::make_quad;
using testing::make_sphere;

// A floor and an area light drawn once; a glossy sphere under four nodes (moved, rotated,
// stretched, mirrored); a single-sided quad under two nodes, one turned away from the camera; an
// alpha-masked quad (a checker texture cuts out half its texels) under two nodes.
SceneDesc make_instanced_scene() {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(0.7f)));  // 0 floor
    MaterialDesc glossy = lambert(Rgb(0.8f, 0.3f, 0.2f));
    glossy.specular = 1;
    glossy.roughness = 0.3f;
    scene.materials.push_back(glossy);  // 1
    MaterialDesc one_sided = lambert(Rgb(0.2f, 0.8f, 0.2f));
    one_sided.double_sided = false;
    scene.materials.push_back(one_sided);  // 2
    MaterialDesc light = lambert(Rgb(0.0f));
    light.emissive = Rgb(1.0f);
    light.emissive_strength = 6;
    scene.materials.push_back(light);  // 3
    TextureDesc checker;
    checker.width = checker.height = 4;
    checker.channels = 4;
    for (int y = 0; y < 4; ++y)
        for (int x = 0; x < 4; ++x)
            checker.texels.insert(checker.texels.end(),
                                  {80, 80, 230, uint8_t((x + y) % 2 ? 255 : 0)});
    checker.nearest = true;
    scene.textures.push_back(checker);
    MaterialDesc masked = lambert(Rgb(1.0f));
    masked.base_color_texture.texture = 0;
    masked.alpha_mode = AlphaMode::kMask;
    masked.alpha_cutoff = 0.5f;
    scene.materials.push_back(masked);  // 4

    scene.meshes.push_back(make_quad(Vec3f(-3, -1, 3), Vec3f(6, 0, 0), Vec3f(0, 0, -6), 0));
    scene.meshes.push_back(
        make_quad(Vec3f(-0.5f, 2.5f, -0.5f), Vec3f(1, 0, 0), Vec3f(0, 0, 1), 3));  // faces down
    scene.meshes.push_back(make_sphere(Vec3f(0.0f), 0.4f, 24, 1));
    scene.meshes.push_back(make_quad(Vec3f(-0.3f, -0.3f, 0), Vec3f(0.6f, 0, 0), Vec3f(0, 0.6f, 0),
                                     2));  // faces +Z, the camera
    scene.meshes.push_back(
        make_quad(Vec3f(-0.4f, -0.4f, 0), Vec3f(0.8f, 0, 0), Vec3f(0, 0.8f, 0), 4));

    NodeDesc root;
    root.meshes = {0, 1};
    scene.nodes.push_back(root);
    auto add = [&](int mesh, Vec3f t, Quat r, Vec3f s) {
        NodeDesc node;
        node.meshes = {mesh};
        node.translation = t;
        node.rotation = r;
        node.scale = s;
        scene.nodes.push_back(node);
    };
    const float h = std::sqrt(0.5f);
    add(2, Vec3f(-1.2f, -0.5f, 0), Quat{}, Vec3f(1.0f));
    add(2, Vec3f(-0.3f, -0.5f, -0.5f), Quat{h, 0, 0, h}, Vec3f(1.0f));
    add(2, Vec3f(0.6f, -0.4f, 0), Quat{0, 0, 0.38268f, 0.92388f}, Vec3f(1.2f, 0.7f, 1));
    add(2, Vec3f(1.5f, -0.5f, 0.2f), Quat{}, Vec3f(-1, 1, 1));  // mirrored
    add(3, Vec3f(-0.8f, 0.8f, 0.5f), Quat{}, Vec3f(1.0f));
    add(3, Vec3f(0.8f, 0.8f, 0.5f), Quat{0, 1, 0, 0}, Vec3f(1.0f));  // turned away: culled
    // The masked quad by GPU instances of one node, one of them mirrored.
    NodeDesc masks;
    masks.meshes = {4};
    masks.translation = Vec3f(0, 0.3f, -1);
    masks.instances = {Mat4::translation(Vec3f(-1.5f, 0, 0)),
                       Mat4::translation(Vec3f(1.5f, 0, 0)) * Mat4::scale(Vec3f(-1, 1, 1))};
    scene.nodes.push_back(masks);
    for (size_t i = 0; i < scene.nodes.size(); ++i) scene.roots.push_back(int(i));
    scene.environment.color = Rgb(0.3f);
    add_camera(scene, Vec3f(0, 0.6f, 4.5f), Vec3f(0, 0, 0), 0.8f);
    return scene;
}

std::unique_ptr<Renderer> make(const SceneDesc& scene, bool instancing, int threads = 0) {
    SceneOptions options;
    options.instancing = instancing;
    options.threads = threads;
    auto r = Renderer::create(scene, options);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return r.ok() ? std::move(r.value()) : nullptr;
}

RenderSettings settings() {
    RenderSettings s;
    s.width = 80;
    s.height = 48;
    s.spp = 16;
    s.max_depth = 5;
    s.threads = 2;
    return s;
}

// Instanced, each mesh is stored once; the image is that of the flattened copies, up to the
// rounding of a transform applied to the ray instead of the vertices (which may turn a path at
// a grazing edge, so a few pixels differ by a sample's worth).
TEST(InstancingTest, InstancesRenderAsTheirFlattenedCopies) {
    SceneDesc scene = make_instanced_scene();
    auto instanced = make(scene, true);
    auto flattened = make(scene, false);
    ASSERT_TRUE(instanced && flattened);
    EXPECT_EQ(instanced->instance_count(), 8u);
    EXPECT_EQ(flattened->instance_count(), 0u);
    EXPECT_EQ(instanced->triangle_count(), flattened->triangle_count());
    const size_t sphere = scene.meshes[2].indices.size() / 3;
    EXPECT_EQ(flattened->stored_triangle_count() - instanced->stored_triangle_count(),
              3 * sphere + 2 + 2);
    RenderSettings s = settings();
    auto a = instanced->render(s);
    auto b = flattened->render(s);
    ASSERT_TRUE(a.ok() && b.ok());
    int far = 0;
    double sum_a = 0, sum_b = 0;
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) {
            Rgb pa = a->at(x, y), pb = b->at(x, y);
            sum_a += luminance(pa);
            sum_b += luminance(pb);
            if (std::abs(luminance(pa) - luminance(pb)) > 0.01f * (luminance(pb) + 0.1f)) ++far;
        }
    EXPECT_GT(sum_b, 0.05 * s.width * s.height);  // lit
    EXPECT_NEAR(sum_a / sum_b, 1.0, 0.005);
    EXPECT_LE(far, s.width * s.height / 50) << far << " pixels differ by more than 1 %";
    std::printf("instanced / flattened: mean %.6f, %d of %d pixels more than 1 %% apart\n",
                sum_a / sum_b, far, s.width * s.height);
}

// A single-sided quad placed four times before an orthographic camera on +Z, under a white sky:
// facing it, turned away, mirrored in X (still facing: a mirror reverses the winding and the
// side together, as glTF says) and mirrored in Z (now facing away). The two that face the camera
// show the quad; through the other two the sky is seen exactly.
TEST(InstancingTest, SingleSidedInstancesAreCulledByTheirPlacedWinding) {
    SceneDesc scene;
    MaterialDesc one_sided = lambert(Rgb(0.2f, 0.5f, 0.2f));
    one_sided.double_sided = false;
    scene.materials.push_back(one_sided);
    scene.meshes.push_back(
        make_quad(Vec3f(-0.4f, -0.4f, 0), Vec3f(0.8f, 0, 0), Vec3f(0, 0.8f, 0), 0));
    NodeDesc node;
    node.meshes = {0};
    node.instances = {Mat4::translation(Vec3f(-3, 0, 0)),
                      Mat4::translation(Vec3f(-1, 0, 0)) * Mat4::rotation(Quat{0, 1, 0, 0}),
                      Mat4::translation(Vec3f(1, 0, 0)) * Mat4::scale(Vec3f(-1, 1, 1)),
                      Mat4::translation(Vec3f(3, 0, 0)) * Mat4::scale(Vec3f(1, 1, -1))};
    scene.nodes.push_back(node);
    scene.roots = {0};
    scene.environment.color = Rgb(1.0f);
    CameraDesc ortho;
    ortho.orthographic = true;
    ortho.ymag = 1;
    testing::add_camera_node(scene, ortho, Mat4::translation(Vec3f(0, 0, 5)));
    auto renderer = make(scene, true);
    ASSERT_TRUE(renderer);
    EXPECT_EQ(renderer->instance_count(), 4u);
    RenderSettings s;
    s.width = 80;  // x in [-4, 4]: the quads' centres at columns 10, 30, 50 and 70
    s.height = 20;
    s.spp = 4;
    s.max_depth = 2;
    auto image = renderer->render(s);
    ASSERT_TRUE(image.ok());
    const int columns[4] = {10, 30, 50, 70};
    const bool seen[4] = {true, false, true, false};
    for (int k = 0; k < 4; ++k) {
        SCOPED_TRACE(::testing::Message() << "instance " << k);
        for (int dx = -2; dx <= 2; ++dx) {
            const Rgb c = image->at(columns[k] + dx, 10);
            if (seen[k]) {
                EXPECT_LT(c.x, 0.5f);
                EXPECT_GT(c.y, 2 * c.x);  // green
            } else {
                EXPECT_NEAR(c.x, 1.0f, 1e-5f);
                EXPECT_NEAR(c.y, 1.0f, 1e-5f);
            }
        }
    }
}

void expect_bitwise_equal(const Image& a, const Image& b) {
    ASSERT_EQ(a.width(), b.width());
    ASSERT_EQ(a.height(), b.height());
    EXPECT_EQ(std::memcmp(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(Rgb)),
              0);
}

TEST(InstancingTest, TilesOfAnInstancedSceneMatchTheFullFrameBitwise) {
    SceneDesc scene = make_instanced_scene();
    RenderSettings s = settings();
    s.spp = 4;
    auto full = make(scene, true, 2)->render(s);
    ASSERT_TRUE(full.ok());
    Region region{17, 9, 61, 40};
    for (int threads : {1, 2}) {
        auto renderer = make(scene, true, threads);
        RenderSettings st = s;
        st.threads = threads;
        auto tile = renderer->render(st, region);
        ASSERT_TRUE(tile.ok());
        SCOPED_TRACE(::testing::Message() << threads << " threads");
        expect_bitwise_equal(*tile, full->crop(region));
    }
}

// A grid of (n - 1)^2 quads, two triangles each, gently curved so the BVH is not trivial.
MeshDesc make_grid(int n) {
    MeshDesc m;
    m.name = "grid";
    m.material = 0;
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            float u = float(x) / float(n - 1), v = float(y) / float(n - 1);
            m.positions.push_back(
                Vec3f(u - 0.5f, 0.1f * std::sin(6 * u) * std::cos(6 * v), v - 0.5f));
            m.normals.push_back(Vec3f(0, 1, 0));
            m.uvs.push_back(Vec2f(u, v));
        }
    for (int y = 0; y + 1 < n; ++y)
        for (int x = 0; x + 1 < n; ++x) {
            uint32_t a = uint32_t(y * n + x), b = a + 1, c = a + uint32_t(n), d = c + 1;
            m.indices.insert(m.indices.end(), {a, c, b, b, c, d});
        }
    return m;
}

// The figure: 10,000 instances of a 100k-triangle mesh (a billion triangles in the
// world; flattened, some 100 GB) load and render in bounded memory.
TEST(InstancingTest, TenThousandInstancesOfAHundredThousandTrianglesFitInBoundedMemory) {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(0.6f)));
    scene.meshes.push_back(make_grid(225));  // 224^2 * 2 = 100,352 triangles
    NodeDesc node;
    node.meshes = {0};
    for (int i = 0; i < 100; ++i)
        for (int j = 0; j < 100; ++j)
            node.instances.push_back(
                Mat4::translation(
                    Vec3f(float(i) * 1.1f, float((i * 7 + j * 3) % 5) * 0.05f, float(j) * 1.1f)) *
                Mat4::rotation(normalize(
                    Quat{0, std::sin(0.1f * float(i + j)), 0, std::cos(0.1f * float(i + j))})));
    scene.nodes.push_back(node);
    scene.roots = {0};
    scene.environment.color = Rgb(1.0f);
    add_camera(scene, Vec3f(-10, 30, -10), Vec3f(55, 0, 55), 0.9f);

    reset_peak_memory();  // so the peak measures this scene alone
    const long before = process_memory_kb("VmRSS");
    auto renderer = make(scene, true, 2);
    ASSERT_TRUE(renderer);
    RenderSettings s;
    s.width = 48;
    s.height = 32;
    s.spp = 1;
    s.max_depth = 2;
    s.threads = 2;
    auto image = renderer->render(s);
    ASSERT_TRUE(image.ok()) << image.error().message;
    const long peak = process_memory_kb("VmHWM");
    ASSERT_GT(before, 0);
    ASSERT_GT(peak, 0);
    EXPECT_EQ(renderer->triangle_count(), size_t(10000) * 100352);
    EXPECT_EQ(renderer->stored_triangle_count(), 100352u);
    EXPECT_EQ(renderer->instance_count(), 10000u);
    // The middle of the frame looks at the grids (albedo 0.6 under a sky of 1), not the sky.
    const Rgb middle = image->at(24, 16);
    EXPECT_GT(middle.x, 0.1f);
    EXPECT_LT(middle.x, 0.8f);
    const double mb = double(peak - before) / 1024;
    std::printf("10,000 instances of 100,352 triangles: %.0f MB above the %.0f MB before\n", mb,
                double(before) / 1024);
    EXPECT_LT(mb, 400) << "MB for the scene";
}

}  // namespace
}  // namespace yafrid
