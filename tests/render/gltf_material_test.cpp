// Renders of what glTF materials and meshes carry besides the BSDF: texture transforms, alpha
// blending, back-face culling, vertex colours and unlit surfaces. Each scene is built in code and
// each check is analytic: a known texel, a known fraction of the background, a known colour.
#include <gtest/gtest.h>

#include <memory>
#include <vector>

#include "render/render.h"
#include "test_scenes.h"

namespace yafrid {
namespace {

using testing::add_camera;
using testing::add_point_light;
using testing::add_root;
using testing::lambert;
using testing::make_quad;

std::unique_ptr<Renderer> make_renderer(const SceneDesc& scene) {
    SceneOptions options;
    options.threads = 2;
    auto r = Renderer::create(scene, options);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return std::move(r.value());
}

// A camera on +Z looking at a 2 x 2 quad in the plane z = 0 that fills the whole view.
SceneDesc facing_quad(const MaterialDesc& material, bool front_towards_camera = true) {
    SceneDesc scene;
    scene.materials.push_back(material);
    if (front_towards_camera) {
        scene.meshes.push_back(make_quad(Vec3f(-1, -1, 0), Vec3f(2, 0, 0), Vec3f(0, 2, 0), 0));
    } else {
        scene.meshes.push_back(make_quad(Vec3f(-1, -1, 0), Vec3f(0, 2, 0), Vec3f(2, 0, 0), 0));
    }
    add_root(scene);
    // tan(fov / 2) = 0.5: the view at distance 1.5 is 1.5 wide, inside the quad.
    add_camera(scene, Vec3f(0, 0, 1.5f), Vec3f(0.0f), 2 * std::atan(0.5f));
    return scene;
}

MaterialDesc unlit(Rgb colour) {
    MaterialDesc m = lambert(colour);
    m.unlit = true;
    return m;
}

Image render(const SceneDesc& scene, int size, int spp, int depth = 4) {
    RenderSettings s;
    s.width = s.height = size;
    s.spp = spp;
    s.max_depth = depth;
    auto image = make_renderer(scene)->render(s);
    EXPECT_TRUE(image.ok()) << (image.ok() ? "" : image.error().message);
    return image.ok() ? std::move(*image) : Image(size, size);
}

// A 2 x 2 checker, nearest-filtered: top-left and bottom-right white, the others black.
TextureDesc checker() {
    TextureDesc t;
    t.name = "checker";
    t.width = t.height = 2;
    t.channels = 3;
    t.texels = {255, 255, 255, 0, 0, 0, 0, 0, 0, 255, 255, 255};
    t.nearest = true;
    return t;
}

// KHR_materials_unlit: the surface shows its base colour whatever lights the scene, and its own
// colour is all it sends (a point light in front changes nothing).
TEST(GltfMaterialRenderTest, UnlitShowsItsBaseColourAndReflectsNothing) {
    SceneDesc scene = facing_quad(unlit(Rgb(0.2f, 0.4f, 0.6f)));
    scene.environment.color = Rgb(3.0f);
    add_point_light(scene, Vec3f(0, 0, 0.5f), 50);
    Image image = render(scene, 8, 4);
    for (int y = 0; y < 8; ++y) {
        for (int x = 0; x < 8; ++x) {
            EXPECT_FLOAT_EQ(image.at(x, y).x, 0.2f) << x << "," << y;
            EXPECT_FLOAT_EQ(image.at(x, y).y, 0.4f) << x << "," << y;
            EXPECT_FLOAT_EQ(image.at(x, y).z, 0.6f) << x << "," << y;
        }
    }
}

// KHR_texture_transform: an offset of half the texture in u swaps the checker's columns; a scale
// of 2 repeats it twice across the quad; a rotation of 90 degrees maps (u, v) to (v, -u).
TEST(GltfMaterialRenderTest, TextureTransformMovesTheCheckerByItsOffsetScaleAndRotation) {
    MaterialDesc m = unlit(Rgb(1.0f));
    m.base_color_texture.texture = 0;
    SceneDesc scene = facing_quad(m);
    scene.textures.push_back(checker());
    // The view spans u, v in [0.125, 0.875]; sample pixel centres well inside each quarter.
    auto texel_at = [](const Image& img, float u, float v) {
        int size = img.width();
        int x = int((u - 0.125f) / 0.75f * size), y = int((1 - v - 0.125f) / 0.75f * size);
        return img.at(x, y).x;
    };
    // (uv (0,0) is the quad's corner at (-1, -1): the bottom-left; v = 0 is the texture's top row.)
    Image plain = render(scene, 32, 1);
    EXPECT_FLOAT_EQ(texel_at(plain, 0.3f, 0.3f), 1.0f);  // texel (0, 0): white
    EXPECT_FLOAT_EQ(texel_at(plain, 0.7f, 0.3f), 0.0f);  // texel (1, 0): black
    EXPECT_FLOAT_EQ(texel_at(plain, 0.3f, 0.7f), 0.0f);
    EXPECT_FLOAT_EQ(texel_at(plain, 0.7f, 0.7f), 1.0f);

    TextureRef& ref = scene.materials[0].base_color_texture;
    ref.transformed = true;
    ref.offset = Vec2f(0.5f, 0);
    Image shifted = render(scene, 32, 1);
    EXPECT_FLOAT_EQ(texel_at(shifted, 0.3f, 0.3f), 0.0f);
    EXPECT_FLOAT_EQ(texel_at(shifted, 0.7f, 0.3f), 1.0f);
    EXPECT_FLOAT_EQ(texel_at(shifted, 0.3f, 0.7f), 1.0f);

    ref.offset = Vec2f(0, 0);
    ref.m00 = ref.m11 = 2;  // scale 2: u in [0.25, 0.5) is the second texel column
    Image scaled = render(scene, 32, 1);
    EXPECT_FLOAT_EQ(texel_at(scaled, 0.2f, 0.2f), 1.0f);
    EXPECT_FLOAT_EQ(texel_at(scaled, 0.35f, 0.2f), 0.0f);
    EXPECT_FLOAT_EQ(texel_at(scaled, 0.6f, 0.2f), 1.0f);  // repeated

    // rotation 90 degrees: u' = v, v' = -u (+1 to stay in the texture).
    ref.m00 = 0;
    ref.m01 = 1;
    ref.m10 = -1;
    ref.m11 = 0;
    ref.offset = Vec2f(0, 1);
    Image rotated = render(scene, 32, 1);
    // (u, v) = (0.3, 0.7) -> (0.7, 0.7): white; (0.7, 0.7) -> (0.7, 0.3): black.
    EXPECT_FLOAT_EQ(texel_at(rotated, 0.3f, 0.7f), 1.0f);
    EXPECT_FLOAT_EQ(texel_at(rotated, 0.7f, 0.7f), 0.0f);
    EXPECT_FLOAT_EQ(texel_at(rotated, 0.3f, 0.3f), 0.0f);
}

// alphaMode BLEND: a black plane of alpha 0.3 in front of a background of radiance 1 shows 70 %
// of the background, in the mean of many stochastic samples (and in every pixel within noise).
TEST(GltfMaterialRenderTest, BlendedPlaneOfAlphaPointThreeTransmitsSeventyPercent) {
    MaterialDesc m = lambert(Rgb(0.0f));
    m.alpha_mode = AlphaMode::kBlend;
    m.base_alpha = 0.3f;
    SceneDesc scene = facing_quad(m);
    scene.environment.color = Rgb(1.0f);
    Image image = render(scene, 16, 256);
    Rgb mean = image.mean();
    // Each pixel is a mean of 256 Bernoulli(0.7) draws: sigma 0.029; the image's mean 0.0018.
    EXPECT_NEAR(mean.x, 0.7f, 0.01f);
    for (int y = 0; y < 16; ++y) {
        for (int x = 0; x < 16; ++x) EXPECT_NEAR(image.at(x, y).x, 0.7f, 0.15f) << x << "," << y;
    }
    // MASK with the cut-off above alpha removes the plane entirely; below it keeps it whole.
    scene.materials[0].alpha_mode = AlphaMode::kMask;
    scene.materials[0].alpha_cutoff = 0.5f;
    EXPECT_NEAR(render(scene, 8, 4).mean().x, 1.0f, 1e-6f);
    scene.materials[0].alpha_cutoff = 0.2f;
    EXPECT_NEAR(render(scene, 8, 4).mean().x, 0.0f, 1e-6f);
}

// A blended plane also lets through that share of the light in shadow rays: a point light behind
// a plane of alpha 0.25 lights a Lambertian floor with 75 % of its unshadowed irradiance.
TEST(GltfMaterialRenderTest, BlendedPlaneCastsAPartialShadow) {
    auto floor_radiance = [](bool with_plane) {
        SceneDesc scene;
        scene.materials.push_back(lambert(Rgb(1.0f)));
        MaterialDesc veil = lambert(Rgb(0.0f));
        veil.alpha_mode = AlphaMode::kBlend;
        veil.base_alpha = 0.25f;
        scene.materials.push_back(veil);
        scene.meshes.push_back(make_quad(Vec3f(-4, 0, 4), Vec3f(8, 0, 0), Vec3f(0, 0, -8), 0));
        if (with_plane)
            scene.meshes.push_back(
                make_quad(Vec3f(-4, 0.5f, 4), Vec3f(8, 0, 0), Vec3f(0, 0, -8), 1));
        add_root(scene);
        add_camera(scene, Vec3f(0, 0.25f, 0.01f), Vec3f(0, 0, 0.0f), 0.2f);
        // Camera under the veil looking down: it sees the floor directly.
        scene.nodes.back().matrix =
            Mat4::look_at(Vec3f(0, 0.25f, 0), Vec3f(0, 0, 0), Vec3f(0, 0, -1));
        add_point_light(scene, Vec3f(0, 2, 0), 10);
        return render(scene, 8, 1024, 1).mean().x;
    };
    float open = floor_radiance(false), veiled = floor_radiance(true);
    ASSERT_GT(open, 0.0f);
    EXPECT_NEAR(veiled / open, 0.75f, 0.02f);
}

// doubleSided false: a quad seen from its back is culled (the background shows); seen from its
// front, or double-sided, it is there.
TEST(GltfMaterialRenderTest, SingleSidedBackFacesAreInvisible) {
    MaterialDesc m = unlit(Rgb(0.5f));
    m.double_sided = false;
    SceneDesc back = facing_quad(m, false);
    back.environment.color = Rgb(1.0f);
    EXPECT_NEAR(render(back, 8, 1).mean().x, 1.0f, 1e-6f);
    SceneDesc front = facing_quad(m, true);
    front.environment.color = Rgb(1.0f);
    EXPECT_NEAR(render(front, 8, 1).mean().x, 0.5f, 1e-6f);
    back.materials[0].double_sided = true;
    EXPECT_NEAR(render(back, 8, 1).mean().x, 0.5f, 1e-6f);
}

// COLOR_0 multiplies the base colour: a Lambertian plane of base 0.8 under a uniform environment
// of radiance 1 reflects its albedo, 0.8 times the vertex colour (1, 0.5, 0.25).
TEST(GltfMaterialRenderTest, VertexColoursMultiplyTheBaseColour) {
    SceneDesc scene = facing_quad(lambert(Rgb(0.8f)));
    scene.meshes[0].colors.assign(4, Vec4f(1.0f, 0.5f, 0.25f, 1.0f));
    scene.environment.color = Rgb(1.0f);
    Rgb mean = render(scene, 8, 256, 1).mean();
    EXPECT_NEAR(mean.x, 0.8f, 0.01f);
    EXPECT_NEAR(mean.y, 0.4f, 0.005f);
    EXPECT_NEAR(mean.z, 0.2f, 0.003f);
}

// Morph targets reach the renderer: a target that moves the quad out of view, at weight 1, shows
// the background; at weight 0 the quad.
TEST(GltfMaterialRenderTest, MorphTargetsMoveWhatIsRendered) {
    SceneDesc scene = facing_quad(unlit(Rgb(0.5f)));
    scene.environment.color = Rgb(1.0f);
    MorphTargetDesc away;
    away.positions.assign(4, Vec3f(10, 0, 0));
    scene.meshes[0].targets = {away};
    scene.meshes[0].weights = {0};
    EXPECT_NEAR(render(scene, 8, 1).mean().x, 0.5f, 1e-6f);
    scene.meshes[0].weights = {1};
    EXPECT_NEAR(render(scene, 8, 1).mean().x, 1.0f, 1e-6f);
}

}  // namespace
}  // namespace yafrid
