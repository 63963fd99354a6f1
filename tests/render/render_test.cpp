// Whole-renderer tests with analytic answers, and tile/thread determinism.
#include "render/render.h"

#include <gtest/gtest.h>

#include <cstring>

#include "core/edge_sums.h"
#include "render/sampling.h"
#include "test_scenes.h"

namespace yafrid {
namespace {

using testing::add_camera;
using testing::add_root;
using testing::lambert;
using testing::make_quad;
using testing::make_sphere;

std::unique_ptr<Renderer> make_renderer(const SceneDesc& scene, int threads = 0) {
    SceneOptions options;
    options.threads = threads;
    auto r = Renderer::create(scene, options);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return std::move(r.value());
}

// White furnace: a diffuse sphere of albedo 1 under a uniform environment of radiance 1
// reflects exactly what it receives, so every pixel, sphere or background, is 1.
TEST(RenderTest, WhiteFurnaceDiffuseSphereIsInvisible) {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(1.0f)));
    scene.meshes.push_back(make_sphere(Vec3f(0.0f), 1.0f, 256, 0));
    add_root(scene);
    add_camera(scene, Vec3f(0, 0, 3.2f), Vec3f(0.0f), 0.75f);
    scene.environment.color = Rgb(1.0f);
    auto renderer = make_renderer(scene);
    RenderSettings s;
    s.width = s.height = 16;
    s.spp = 4096;  // silhouette pixels see grazing hits, the noisiest case for MIS
    s.max_depth = 4;
    auto image = renderer->render(s);
    ASSERT_TRUE(image.ok());
    for (int y = 0; y < s.height; ++y) {
        for (int x = 0; x < s.width; ++x) {
            Rgb p = image->at(x, y);
            for (int c = 0; c < 3; ++c) EXPECT_NEAR(p[c], 1.0f, 0.01f) << "pixel " << x << "," << y;
        }
    }
    // With the sphere half as bright, its pixels must darken: the test sees the sphere.
    scene.materials[0].base_color = Rgb(0.5f);
    auto grey = make_renderer(scene)->render(s);
    ASSERT_TRUE(grey.ok());
    EXPECT_LT(grey->at(8, 8).x, 0.6f);
    EXPECT_NEAR(grey->at(0, 0).x, 1.0f, 0.01f);
}

// Lossless specular surfaces in the furnace vanish too: a perfect mirror (F0 = 1) and clear glass
// (Fresnel reflection plus refraction, no absorption) send every path on to the environment.
TEST(RenderTest, WhiteFurnaceMirrorAndGlassSpheresAreInvisible) {
    MaterialDesc mirror;
    mirror.metallic = 1;
    mirror.roughness = 0;
    mirror.base_color = Rgb(1.0f);
    MaterialDesc glass;
    glass.metallic = 0;
    glass.roughness = 0;
    glass.transmission = 1;
    glass.thickness = 1;
    glass.ior = 1.5f;
    for (const MaterialDesc& m : {mirror, glass}) {
        SceneDesc scene;
        scene.materials.push_back(m);
        scene.meshes.push_back(make_sphere(Vec3f(0.0f), 1.0f, 64, 0));
        add_root(scene);
        add_camera(scene, Vec3f(0, 0, 3.2f), Vec3f(0.0f), 0.75f);
        scene.environment.color = Rgb(1.0f);
        RenderSettings s;
        s.width = s.height = 16;
        // A few paths per thousand near the silhouette are caught inside the tessellated glass by
        // total internal reflection (its facets and interpolated normals are not a sphere's) and
        // end at the depth limit, however deep: one such sample among 64 costs a pixel 1.6 %,
        // among 256 only 0.4 %.
        s.spp = 256;
        s.max_depth = 64;
        auto image = make_renderer(scene)->render(s);
        ASSERT_TRUE(image.ok());
        for (int y = 0; y < s.height; ++y)
            for (int x = 0; x < s.width; ++x)
                EXPECT_NEAR(image->at(x, y).y, 1.0f, 0.01f) << "pixel " << x << "," << y;
    }
}

// Beer-Lambert: through 1 unit of a volume whose attenuation colour is 0.5 at distance 1, with
// an index of refraction of 1 (no refraction, no Fresnel), a uniform sky of 1 arrives as 0.5.
TEST(RenderTest, VolumeAttenuationFollowsBeerLambert) {
    SceneDesc scene;
    MaterialDesc glass;
    glass.metallic = 0;
    glass.roughness = 0;
    glass.transmission = 1;
    glass.ior = 1.0f;
    glass.thickness = 1;
    glass.attenuation_color = Rgb(0.5f, 0.25f, 1.0f);
    glass.attenuation_distance = 1;
    scene.materials.push_back(glass);
    // A closed box [-1,1] x [-1,1] x [-0.5,0.5], outward normals; the camera looks along -z.
    Vec3f lo(-1, -1, -0.5f);
    scene.meshes.push_back(make_quad(Vec3f(-1, -1, 0.5f), Vec3f(2, 0, 0), Vec3f(0, 2, 0), 0));
    scene.meshes.push_back(make_quad(lo, Vec3f(0, 2, 0), Vec3f(2, 0, 0), 0));
    scene.meshes.push_back(make_quad(lo, Vec3f(0, 0, 1), Vec3f(0, 2, 0), 0));
    scene.meshes.push_back(make_quad(Vec3f(1, -1, -0.5f), Vec3f(0, 2, 0), Vec3f(0, 0, 1), 0));
    scene.meshes.push_back(make_quad(lo, Vec3f(2, 0, 0), Vec3f(0, 0, 1), 0));
    scene.meshes.push_back(make_quad(Vec3f(-1, 1, -0.5f), Vec3f(0, 0, 1), Vec3f(2, 0, 0), 0));
    add_root(scene);
    add_camera(scene, Vec3f(0, 0, 20), Vec3f(0.0f), 0.02f);  // nearly orthographic
    scene.environment.color = Rgb(1.0f);
    RenderSettings s;
    s.width = s.height = 8;
    s.spp = 4;
    s.max_depth = 8;
    auto image = make_renderer(scene)->render(s);
    ASSERT_TRUE(image.ok());
    Rgb c = image->at(4, 4);
    EXPECT_NEAR(c.x, 0.5f, 0.005f);
    EXPECT_NEAR(c.y, 0.25f, 0.005f);
    EXPECT_NEAR(c.z, 1.0f, 0.005f);
}

// An environment map of constant texels is the same light as a constant colour: the importance
// sampled map must give the same furnace result.
TEST(RenderTest, ConstantEnvironmentMapMatchesConstantColour) {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(0.5f)));
    scene.meshes.push_back(make_sphere(Vec3f(0.0f), 1.0f, 64, 0));
    add_root(scene);
    add_camera(scene, Vec3f(0, 0, 3.2f), Vec3f(0.0f), 0.75f);
    TextureDesc map;
    map.name = "constant.hdr";
    map.width = 32;
    map.height = 16;
    map.channels = 3;
    map.texels_f.assign(size_t(map.width) * map.height * 3, 2.0f);
    scene.textures.push_back(map);
    scene.environment.texture = 0;
    RenderSettings s;
    s.width = s.height = 16;
    s.spp = 1024;
    s.max_depth = 4;
    auto image = make_renderer(scene)->render(s);
    ASSERT_TRUE(image.ok());
    // Sphere pixels reflect 0.5 * 2 = 1, background pixels show 2.
    EXPECT_NEAR(image->at(8, 8).x, 1.0f, 0.01f);
    EXPECT_NEAR(image->at(0, 0).x, 2.0f, 0.01f);
}

// A camera inside a closed sphere of Kd = 0.5 with a point light of intensity pi at its centre:
// direct irradiance pi / r^2 = pi gives radiance 0.5, and the closed interreflection sums to
// 0.5 / (1 - 0.5) = 1.
TEST(RenderTest, PointLightInsideDiffuseSphereGivesUnitRadiance) {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(0.5f)));
    scene.meshes.push_back(make_sphere(Vec3f(0.0f), 1.0f, 192, 0));
    add_root(scene);
    add_camera(scene, Vec3f(0.0f), Vec3f(0, 0, -1), 1.2f);
    LightDesc light;
    light.type = LightType::kPoint;
    light.intensity = kPi;
    scene.lights.push_back(light);
    NodeDesc light_node;
    light_node.light = 0;
    scene.nodes.push_back(light_node);
    scene.roots.push_back(int(scene.nodes.size()) - 1);
    auto renderer = make_renderer(scene);
    RenderSettings s;
    s.width = s.height = 32;
    s.spp = 64;
    s.max_depth = 200;
    auto image = renderer->render(s);
    ASSERT_TRUE(image.ok());
    Rgb mean = image->mean();
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(mean[c], 1.0f, 0.025f);
}

// Punctual lights in glTF units on a Lambertian floor (albedo 0.5, the plane y = 0) seen from
// straight above: L = albedo / pi * E, with E the illuminance the light gives the floor.
SceneDesc make_floor_scene() {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(0.5f)));
    scene.meshes.push_back(make_quad(Vec3f(-50, 0, 50), Vec3f(100, 0, 0), Vec3f(0, 0, -100), 0));
    add_root(scene);
    // Straight down, a narrow view: the centre pixel of a 5x5 image sees the floor at the origin.
    add_camera(scene, Vec3f(0, 10, 0.0f), Vec3f(0, 0, -0.0001f), 0.005f);
    return scene;
}

void add_light_node(SceneDesc& scene, const LightDesc& light, Vec3f position, Quat rotation) {
    scene.lights.push_back(light);
    NodeDesc node;
    node.light = int(scene.lights.size()) - 1;
    node.translation = position;
    node.rotation = rotation;
    scene.nodes.push_back(node);
    scene.roots.push_back(int(scene.nodes.size()) - 1);
}

// Rotation that turns the light's -Z onto -Y (pointing down): -90 degrees about +X.
constexpr Quat kPointDown{-0.70710678f, 0, 0, 0.70710678f};

TEST(RenderTest, DirectionalLightGivesLuxTimesAlbedoOverPi) {
    SceneDesc scene = make_floor_scene();
    LightDesc sun;
    sun.type = LightType::kDirectional;
    sun.intensity = 2;  // lux
    add_light_node(scene, sun, Vec3f(0.0f), kPointDown);
    RenderSettings s;
    s.width = s.height = 5;
    s.spp = 4;
    s.max_depth = 1;
    auto image = make_renderer(scene)->render(s);
    ASSERT_TRUE(image.ok());
    EXPECT_NEAR(image->at(2, 2).x, 0.5f / kPi * 2, 1e-4f);
}

TEST(RenderTest, SpotLightFallsOffBetweenItsConeAngles) {
    LightDesc spot;
    spot.type = LightType::kSpot;
    spot.intensity = 4;  // candela
    spot.inner_cone_angle = 0.2f;
    spot.outer_cone_angle = 0.4f;
    RenderSettings s;
    s.width = s.height = 5;
    s.spp = 4;
    s.max_depth = 1;
    // Straight below the light (inside the inner cone): E = I / d^2 at d = 2.
    SceneDesc scene = make_floor_scene();
    add_light_node(scene, spot, Vec3f(0, 2, 0), kPointDown);
    auto below = make_renderer(scene)->render(s);
    ASSERT_TRUE(below.ok());
    EXPECT_NEAR(below->at(2, 2).x, 0.5f / kPi * 4 / 4, 1e-3f);
    // The floor under the camera is 0.3 rad off the spot axis (between the cones): glTF's
    // smooth falloff ((cos a - cos outer) / (cos inner - cos outer))^2, and cos a for E.
    float a = 0.3f, d = 2 / std::cos(a);
    SceneDesc tilted = make_floor_scene();
    add_light_node(tilted, spot, Vec3f(2 * std::tan(a), 2, 0), kPointDown);
    auto side = make_renderer(tilted)->render(s);
    ASSERT_TRUE(side.ok());
    float t = (std::cos(a) - std::cos(0.4f)) / (std::cos(0.2f) - std::cos(0.4f));
    EXPECT_NEAR(side->at(2, 2).x, 0.5f / kPi * 4 / (d * d) * std::cos(a) * t * t, 1e-3f);
    // Outside the outer cone: dark.
    SceneDesc outside = make_floor_scene();
    add_light_node(outside, spot, Vec3f(2 * std::tan(0.5f), 2, 0), kPointDown);
    auto dark = make_renderer(outside)->render(s);
    ASSERT_TRUE(dark.ok());
    EXPECT_EQ(dark->at(2, 2).x, 0.0f);
}

// Light sampling (many area lights chosen by power, an importance-sampled environment map, MIS)
// and pure BSDF sampling are two unbiased estimators of the same image: their means agree.
TEST(RenderTest, LightSamplingAgreesWithBsdfSamplingOnManyLights) {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(0.6f)));
    MaterialDesc glossy;
    glossy.metallic = 1;
    glossy.roughness = 0.4f;
    glossy.base_color = Rgb(0.9f, 0.7f, 0.5f);
    scene.materials.push_back(glossy);
    scene.meshes.push_back(make_quad(Vec3f(-3, -1, 3), Vec3f(6, 0, 0), Vec3f(0, 0, -6), 0));
    scene.meshes.push_back(make_sphere(Vec3f(0, 0, 0), 0.8f, 48, 1));
    // 24 small emitters of different colours and strengths above the floor.
    for (int i = 0; i < 24; ++i) {
        MaterialDesc e = lambert(Rgb(0.0f));
        e.emissive = Rgb(0.2f + 0.8f * float(i % 3 == 0), 0.3f + 0.7f * float(i % 3 == 1), 0.5f);
        e.emissive_strength = 2.0f + float(i % 5) * 3;
        scene.materials.push_back(e);
        float angle = 2 * kPi * float(i) / 24;
        Vec3f c(2.2f * std::cos(angle), 1.5f + 0.3f * float(i % 4), 2.2f * std::sin(angle));
        // Facing down.
        scene.meshes.push_back(
            make_quad(c, Vec3f(0.4f, 0, 0), Vec3f(0, 0, 0.4f), int(scene.materials.size()) - 1));
    }
    add_root(scene);
    add_camera(scene, Vec3f(0, 1.5f, 4.5f), Vec3f(0, -0.2f, 0), 0.8f);
    // A sky with a bright spot, for the environment's importance sampling.
    TextureDesc sky;
    sky.name = "sky";
    sky.width = 64;
    sky.height = 32;
    sky.channels = 3;
    sky.texels_f.resize(size_t(sky.width) * sky.height * 3);
    for (int y = 0; y < sky.height; ++y)
        for (int x = 0; x < sky.width; ++x)
            for (int c = 0; c < 3; ++c) {
                bool spot = (x / 4 == 5 && y / 4 == 2);
                sky.texels_f[(size_t(y) * sky.width + x) * 3 + c] =
                    spot ? 40.0f : 0.1f + 0.2f * float(c) * float(y) / sky.height;
            }
    scene.textures.push_back(sky);
    scene.environment.texture = 0;
    auto renderer = make_renderer(scene);
    RenderSettings s;
    s.width = s.height = 24;
    s.spp = 1024;
    s.max_depth = 3;
    auto with_lights = renderer->render(s);
    s.light_samples = 0;
    auto bsdf_only = renderer->render(s);
    ASSERT_TRUE(with_lights.ok() && bsdf_only.ok());
    Rgb a = with_lights->mean(), b = bsdf_only->mean();
    for (int c = 0; c < 3; ++c) {
        EXPECT_GT(a[c], 0.05f);
        EXPECT_NEAR(a[c] / b[c], 1.0f, 0.02f) << "channel " << c << ": " << a[c] << " vs " << b[c];
    }
}

// A scene with every kind of surface: diffuse walls, a mirror, glass, an area light.
SceneDesc make_mixed_scene() {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(0.7f)));
    scene.materials.push_back(lambert(Rgb(0.7f, 0.1f, 0.1f)));
    MaterialDesc mirror;
    mirror.metallic = 1;
    mirror.roughness = 0.1f;
    mirror.base_color = Rgb(0.9f);
    scene.materials.push_back(mirror);
    MaterialDesc glass;
    glass.metallic = 0;
    glass.roughness = 0;
    glass.transmission = 1;
    glass.thickness = 1;
    glass.attenuation_color = Rgb(0.8f, 0.9f, 1.0f);
    glass.attenuation_distance = 1;
    scene.materials.push_back(glass);
    MaterialDesc light = lambert(Rgb(0.0f));
    light.emissive = Rgb(1.0f);
    light.emissive_strength = 8;
    scene.materials.push_back(light);
    scene.meshes.push_back(make_quad(Vec3f(-1, -1, -1), Vec3f(2, 0, 0), Vec3f(0, 2, 0), 0));
    scene.meshes.push_back(make_quad(Vec3f(-1, -1, 1), Vec3f(2, 0, 0), Vec3f(0, 0, -2), 0));
    scene.meshes.push_back(make_quad(Vec3f(-1, -1, 1), Vec3f(0, 0, -2), Vec3f(0, 2, 0), 1));
    scene.meshes.push_back(
        make_quad(Vec3f(-0.3f, 0.99f, -0.3f), Vec3f(0.6f, 0, 0), Vec3f(0, 0, 0.6f), 4));
    scene.meshes.push_back(make_sphere(Vec3f(-0.4f, -0.6f, -0.2f), 0.35f, 32, 2));
    scene.meshes.push_back(make_sphere(Vec3f(0.4f, -0.6f, 0.2f), 0.35f, 32, 3));
    add_root(scene);
    add_camera(scene, Vec3f(0, 0, 3.5f), Vec3f(0.0f), 0.7f);
    return scene;
}

void expect_bitwise_equal(const Image& a, const Image& b) {
    ASSERT_EQ(a.width(), b.width());
    ASSERT_EQ(a.height(), b.height());
    EXPECT_EQ(std::memcmp(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(Rgb)),
              0);
    int diffs = 0;
    for (int y = 0; y < a.height(); ++y)
        for (int x = 0; x < a.width(); ++x)
            if (!(a.at(x, y) == b.at(x, y)) && diffs++ < 5)
                ADD_FAILURE() << "pixel " << x << "," << y << " differs";
}

// More light samples at a vertex must lower the error at the same samples per pixel: the light
// samples of a vertex share one block of sampler dimensions (render/sampler.h). When each took
// dimensions of its own, the first bounce's direction fell out of the stratified ones, and on
// this box 4 light samples gave a higher relMSE than 1 (as on the Cornell box example, by 24 %).
TEST(RenderTest, MoreLightSamplesLowerTheErrorAtTheSameSamplesPerPixel) {
    // The box with Lambertian spheres: its noise is the lamp's direct light and one diffuse
    // bounce (the mirror and glass spheres' caustics would drown the light samples' effect).
    SceneDesc scene = make_mixed_scene();
    scene.materials[2] = lambert(Rgb(0.7f));
    scene.materials[3] = lambert(Rgb(0.4f, 0.5f, 0.7f));
    auto renderer = make_renderer(scene, 2);
    RenderSettings s;
    s.width = s.height = 32;
    s.spp = 16;
    s.max_depth = 4;
    s.threads = 2;
    RenderSettings ref = s;
    ref.spp = 1024;
    ref.light_samples = 4;
    ref.seed = 1000;
    auto reference = renderer->render(ref);
    ASSERT_TRUE(reference.ok());
    auto error_at = [&](int light_samples) {
        double sum = 0;
        for (uint32_t seed = 1; seed <= 4; ++seed) {
            RenderSettings r = s;
            r.light_samples = light_samples;
            r.seed = seed;
            auto image = renderer->render(r);
            EXPECT_TRUE(image.ok());
            if (!image.ok()) return 0.0;
            const DisplayedDifference d = compare_displayed(*image, *reference);
            sum += d.rel_mse / 4;
        }
        return sum;
    };
    const double one = error_at(1), two = error_at(2), four = error_at(4);
    EXPECT_GT(one, 0);
    EXPECT_LT(two, one * 0.97) << "1: " << one << ", 2: " << two;
    EXPECT_LT(four, two * 0.97) << "2: " << two << ", 4: " << four;
}

TEST(RenderTest, TileRenderMatchesFullFrameBitwise) {
    SceneDesc scene = make_mixed_scene();
    for (PixelFilter filter : {PixelFilter::kSplat, PixelFilter::kImportance}) {
        SCOPED_TRACE(pixel_filter_name(filter));
        RenderSettings s;
        s.width = 72;
        s.height = 56;
        s.spp = 6;
        s.max_depth = 6;
        s.threads = 2;
        s.pixel_filter = filter;
        auto two = make_renderer(scene, 2);
        auto full = two->render(s);
        ASSERT_TRUE(full.ok());
        EXPECT_GT(full->mean().x, 0.01f);  // the scene is lit
        // Regions on and off the renderer's 16-pixel grid, at the frame's edges and inside it,
        // down to a single pixel.
        for (Region region : {Region{13, 7, 45, 38}, Region{16, 16, 32, 48}, Region{0, 0, 72, 9},
                              Region{71, 55, 72, 56}, Region{31, 15, 33, 17}}) {
            for (int threads : {1, 2}) {
                auto renderer = make_renderer(scene, threads);
                RenderSettings st = s;
                st.threads = threads;
                RenderStats stats;
                auto tile = renderer->render(st, region, &stats);
                ASSERT_TRUE(tile.ok());
                SCOPED_TRACE(::testing::Message()
                             << region.to_string() << ", " << threads << " threads");
                expect_bitwise_equal(*tile, full->crop(region));
                // Splatted, the ring of one pixel around the region is traced too.
                EXPECT_EQ(stats.paths,
                          uint64_t(traced_region(region, s.width, s.height, filter).area()) *
                              uint64_t(s.spp));
            }
        }
        auto whole = make_renderer(scene, 1)->render(s);
        ASSERT_TRUE(whole.ok());
        expect_bitwise_equal(*whole, *full);
    }
    // The two filters make different pixels of the same picture.
    RenderSettings s;
    s.width = 32;
    s.height = 32;
    s.spp = 64;
    s.max_depth = 4;
    auto renderer = make_renderer(scene, 2);
    auto splat = renderer->render(s);
    s.pixel_filter = PixelFilter::kImportance;
    auto importance = renderer->render(s);
    ASSERT_TRUE(splat.ok() && importance.ok());
    EXPECT_NE(std::memcmp(splat->pixels().data(), importance->pixels().data(),
                          splat->pixels().size() * sizeof(Rgb)),
              0);
    EXPECT_NEAR(splat->mean().x, importance->mean().x, 0.03 * importance->mean().x);
}

// Tiles that trace only their own pixels and hand in edge sums: a tile's interior is the direct
// render's already; its edge pixels, made from the sums of every tile that reaches them, are the
// direct render's too, for any tiling (on and off the 16-pixel grid, down to 1-pixel strips) and
// thread count. No tile traces a pixel outside itself.
TEST(RenderTest, TilesWithEdgeSumsComposeToTheFullFrameBitwise) {
    SceneDesc scene = make_mixed_scene();
    RenderSettings s;
    s.width = 72;
    s.height = 56;
    s.spp = 6;
    s.max_depth = 6;
    s.threads = 2;
    auto full = make_renderer(scene, 2)->render(s);
    ASSERT_TRUE(full.ok());
    for (int size : {7, 16, 23, 1000}) {
        for (int threads : {1, 2}) {
            SCOPED_TRACE(::testing::Message() << size << " px tiles, " << threads << " threads");
            auto renderer = make_renderer(scene, threads);
            RenderSettings st = s;
            st.threads = threads;
            Image frame(s.width, s.height);
            std::vector<FixedPixel> sums(size_t(s.width) * s.height);
            std::vector<uint8_t> summed(sums.size(), 0);
            int edge_pixels_alone_differ = 0;
            // One-pixel strips too: a tile of width 1 has no interior.
            std::vector<Region> tiles;
            for (int y = 0; y < s.height; y += size)
                for (int x = 0; x < s.width; x += size)
                    tiles.push_back(
                        Region{x, y, std::min(x + size, s.width), std::min(y + size, s.height)});
            if (size == 7) {
                tiles.erase(tiles.begin());
                tiles.push_back(Region{0, 0, 1, 7});
                tiles.push_back(Region{1, 0, 7, 7});
            }
            for (const Region& r : tiles) {
                EdgeSums edges;
                RenderStats stats;
                auto tile = renderer->render(st, r, &stats, {}, nullptr, nullptr, {}, &edges);
                ASSERT_TRUE(tile.ok()) << tile.error().message;
                EXPECT_EQ(stats.paths, uint64_t(r.area()) * uint64_t(s.spp)) << r.to_string();
                EXPECT_EQ(edges.area(), grow_region(r, 1, s.width, s.height));
                for (int y = r.y0; y < r.y1; ++y)
                    for (int x = r.x0; x < r.x1; ++x) {
                        frame.at(x, y) = tile->at(x - r.x0, y - r.y0);
                        if (edges.contains(x, y) && !(frame.at(x, y) == full->at(x, y)))
                            ++edge_pixels_alone_differ;
                    }
                edges.for_each([&](int x, int y, const FixedPixel& p) {
                    sums[size_t(y) * s.width + x] += p;
                    summed[size_t(y) * s.width + x] = 1;
                });
            }
            for (int y = 0; y < s.height; ++y)
                for (int x = 0; x < s.width; ++x)
                    if (summed[size_t(y) * s.width + x])
                        frame.at(x, y) = pixel_from_sums(sums[size_t(y) * s.width + x]);
            expect_bitwise_equal(frame, *full);
            // Alone, a tile's edge pixels lack their neighbours' samples (the whole frame has
            // no edge).
            if (size < 1000) {
                EXPECT_GT(edge_pixels_alone_differ, 0);
            }
        }
    }
}

// A live preview copies each finished tile out while the others render: every pixel of the
// region comes in exactly one tile, and what the tile callback sees is already the final pixel.
TEST(RenderTest, TileCallbackHandsOverEachFinishedTileOnceWithItsFinalPixels) {
    SceneDesc scene = make_mixed_scene();
    RenderSettings s;
    s.width = 72;
    s.height = 56;
    s.spp = 4;
    s.max_depth = 4;
    s.threads = 2;
    auto renderer = make_renderer(scene, 2);
    Region region{5, 3, 61, 50};  // not aligned to the renderer's tiles
    Image copied(region.width(), region.height());
    std::vector<int> seen(size_t(region.area()), 0);
    int calls = 0, reports = 0;
    auto image = renderer->render(
        s, region, nullptr, [&](int, int) { ++reports; }, nullptr, nullptr,
        [&](const Region& tile, const Image& img) {
            ++calls;
            EXPECT_TRUE(tile.x0 >= region.x0 && tile.y0 >= region.y0 && tile.x1 <= region.x1 &&
                        tile.y1 <= region.y1)
                << tile.to_string();
            for (int y = tile.y0; y < tile.y1; ++y)
                for (int x = tile.x0; x < tile.x1; ++x) {
                    int lx = x - region.x0, ly = y - region.y0;
                    ++seen[size_t(ly) * size_t(region.width()) + size_t(lx)];
                    copied.at(lx, ly) = img.at(lx, ly);
                }
        });
    ASSERT_TRUE(image.ok());
    EXPECT_EQ(calls, reports);
    for (int n : seen) ASSERT_EQ(n, 1);
    expect_bitwise_equal(copied, *image);
}

// Embree runs at most its SSE4.2 kernels, so that a machine's CPU does not change its pixels. A
// machine without SSE4.2 gets the SSE2 kernels: the same pixels, bit for bit.
TEST(RenderTest, EmbreesSse2KernelsGiveTheSamePixelsAsItsSse42Ones) {
    SceneDesc scene = make_mixed_scene();
    RenderSettings s;
    s.width = 64;
    s.height = 48;
    s.spp = 8;
    s.max_depth = 8;
    std::vector<Image> images;
    for (const char* isa : {"sse4.2", "sse2"}) {
        SceneOptions o;
        o.embree_max_isa = isa;
        auto r = Renderer::create(scene, o);
        ASSERT_TRUE(r.ok()) << r.error().message;
        auto img = (*r)->render(s);
        ASSERT_TRUE(img.ok());
        images.push_back(std::move(img.value()));
    }
    EXPECT_GT(images[0].mean().x, 0.01f);
    expect_bitwise_equal(images[1], images[0]);
}

// The analysis output (the Analyst's raw importance map) records time and rays per pixel without
// changing the image; its deterministic channels (rays, variance) are the same whichever region is
// rendered.
TEST(RenderTest, AnalysisRecordsCostPerPixelWithoutChangingTheImage) {
    SceneDesc scene = make_mixed_scene();
    auto renderer = make_renderer(scene);
    RenderSettings s;
    s.width = 48;
    s.height = 36;
    s.spp = 8;
    s.max_depth = 6;
    Image analysis;
    auto with = renderer->render(s, {}, nullptr, {}, nullptr, &analysis);
    auto without = renderer->render(s);
    ASSERT_TRUE(with.ok() && without.ok());
    expect_bitwise_equal(*with, *without);
    ASSERT_EQ(analysis.width(), 48);
    double rays = 0, micros = 0;
    for (const Rgb& p : analysis.pixels()) {
        EXPECT_GE(p.x, 0.0f);
        EXPECT_GE(p.y, float(s.spp));  // at least the camera rays
        EXPECT_GE(p.z, 0.0f);
        rays += p.y;
        micros += p.x;
    }
    EXPECT_GT(rays, 48.0 * 36 * s.spp * 2);  // bounces and shadow rays are counted too
    EXPECT_GT(micros, 0.0);
    Image part;
    Region r{10, 5, 30, 20};
    ASSERT_TRUE(renderer->render(s, r, nullptr, {}, nullptr, &part).ok());
    Image full = analysis.crop(r);
    for (size_t i = 0; i < part.pixels().size(); ++i) {
        EXPECT_EQ(part.pixels()[i].y, full.pixels()[i].y);
        EXPECT_EQ(part.pixels()[i].z, full.pixels()[i].z);
    }
}

// Samples are splatted: a pixel is the window-weighted mean of the samples of its 3 x 3
// neighbourhood. An emitter fills the left half of the frame, its edge on the boundary between
// columns 7 and 8. Column 7 then holds the emitter's radiance times the share of the window that
// falls on the lit side, 1 - T (T the share beyond half a pixel from the centre), column 8 holds
// T, and every column further from the edge holds the radiance or nothing, exactly (the frame's
// first column too, whose neighbours outside the frame have no samples).
TEST(RenderTest, APixelIsTheWindowWeightedMeanOfItsNeighboursSamples) {
    SceneDesc scene;
    MaterialDesc glow = lambert(Rgb(0.0f));
    glow.emissive = Rgb(2.0f, 1.0f, 0.5f);
    scene.materials.push_back(glow);
    scene.meshes.push_back(
        make_quad(Vec3f(-10, -10, 0), Vec3f(10, 0, 0), Vec3f(0, 20, 0), 0));  // faces +z
    add_root(scene);
    add_camera(scene, Vec3f(0, 0, 3), Vec3f(0.0f), 0.5f);
    auto renderer = make_renderer(scene, 2);
    RenderSettings s;
    s.width = 16;
    s.height = 8;
    s.spp = 1024;
    s.max_depth = 0;
    auto image = renderer->render(s);
    ASSERT_TRUE(image.ok());
    double beyond = 0, whole = 0;
    constexpr int kSteps = 1 << 16;
    for (int i = 0; i < kSteps; ++i) {
        const double x = -0.5 * kBlackmanHarrisWidth + kBlackmanHarrisWidth * (i + 0.5) / kSteps;
        const double w = blackman_harris_filter(float(x));
        whole += w;
        if (x > 0.5) beyond += w;
    }
    const double t = beyond / whole;
    EXPECT_GT(t, 0.01);
    for (int y = 0; y < s.height; ++y) {
        for (int x = 0; x < s.width; ++x) {
            const Rgb p = image->at(x, y);
            SCOPED_TRACE(::testing::Message() << "pixel " << x << "," << y);
            if (x < 7) {
                EXPECT_EQ(p, glow.emissive);
            } else if (x > 8) {
                EXPECT_EQ(p, Rgb(0.0f));
            } else {
                const double share = x == 7 ? 1 - t : t;
                for (int c = 0; c < 3; ++c)
                    EXPECT_NEAR(p[c], glow.emissive[c] * share, 0.003 * glow.emissive[c]);
            }
        }
    }
}

TEST(RenderTest, DifferentSeedsGiveDifferentNoise) {
    SceneDesc scene = make_mixed_scene();
    auto renderer = make_renderer(scene);
    RenderSettings s;
    s.width = s.height = 16;
    s.spp = 2;
    auto a = renderer->render(s);
    s.seed = 7;
    auto b = renderer->render(s);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_NE(std::memcmp(a->pixels().data(), b->pixels().data(), a->pixels().size() * sizeof(Rgb)),
              0);
}

TEST(RenderTest, RegionOutsideTheFrameIsRefused) {
    SceneDesc scene = make_mixed_scene();
    auto renderer = make_renderer(scene);
    RenderSettings s;
    s.width = s.height = 16;
    auto r = renderer->render(s, Region{0, 0, 17, 4});
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("outside the 16x16 frame"), std::string::npos);
}

}  // namespace
}  // namespace yafrid
