// The caustic photon map: its estimate against an analytic caustic, through perfect and near
// mirrors, agreement with path tracing (no path counted twice), and the same map and pixels for
// any thread count and tile.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "render/photon_map.h"
#include "render/render.h"
#include "render/render_scene.h"
#include "test_scenes.h"

namespace yafrid {
namespace {

using testing::add_camera_node;
using testing::lambert;
using testing::make_quad;

constexpr float kAlbedo = 0.5f;
const Vec3f kPoint(0.7f, 0, 0);  // the floor point the camera looks at

// A diffuse floor (y = 0, x < 1) and a perfect mirror standing on it (the plane x = 1, facing
// -x); an orthographic camera looks straight down at kPoint through a 0.04-unit window.
SceneDesc mirror_scene() {
    SceneDesc scene;
    scene.materials.push_back(lambert(Rgb(kAlbedo)));
    MaterialDesc mirror;
    mirror.base_color = Rgb(1.0f);
    mirror.metallic = 1;
    mirror.roughness = 0;
    scene.materials.push_back(mirror);
    scene.meshes.push_back(make_quad(Vec3f(-2, 0, 2), Vec3f(3, 0, 0), Vec3f(0, 0, -4), 0));
    scene.meshes.push_back(make_quad(Vec3f(1, 0, -2), Vec3f(0, 0, 4), Vec3f(0, 2, 0), 1));
    NodeDesc root;
    root.meshes = {0, 1};
    scene.nodes.push_back(root);
    scene.roots = {0};
    CameraDesc top;
    top.orthographic = true;
    top.ymag = 0.02f;
    add_camera_node(scene, top, Mat4::look_at(kPoint + Vec3f(0, 3, 0), kPoint, Vec3f(0, 0, -1)));
    return scene;
}

// The mirror scene lit by a point light at (0, 1, 0), its camera widened to see the whole caustic.
SceneDesc wide_lit_mirror_scene() {
    SceneDesc scene = mirror_scene();
    testing::add_point_light(scene, Vec3f(0, 1, 0), 10);
    scene.cameras[0].ymag = 1.5f;
    return scene;
}

RenderSettings small(int spp) {
    RenderSettings s;
    s.width = s.height = 4;
    s.spp = spp;
    s.max_depth = 1;  // direct light only from path tracing: the caustic is the map's
    s.threads = 2;
    return s;
}

// The mirror scene with near-mirror metal instead: roughness 0.05 (alpha 0.0025), a sharp BSDF.
SceneDesc near_mirror_scene() {
    SceneDesc scene = mirror_scene();
    scene.materials[1].roughness = 0.05f;
    return scene;
}

// The radiance at kPoint from a point light of 10 cd at `light` (or at its mirror image).
float point_light_radiance(Vec3f light) {
    Vec3f d = light - kPoint;
    float dist = length(d);
    return kAlbedo / kPi * 10 * (d.y / dist) / (dist * dist);
}

// How expect_map_caustic renders with the map and what it asks of it.
struct MapRun {
    int photons = 0;
    float radius = 0;
    int max_depth = 1;        // path tracing's (1: direct light only: the caustic is the map's)
    uint64_t min_stored = 0;  // photons the map must keep at least
    float min_gain = 0;       // the aiming's density gain must exceed it (0: not checked)
};

// Renders `scene` directly, then with the map: kPoint must get `direct` without it (no caustic),
// `direct + caustic` with it (within 3 %).
void expect_map_caustic(const SceneDesc& scene, float direct, float caustic, const MapRun& run) {
    auto renderer = Renderer::create(scene, SceneOptions{});
    ASSERT_TRUE(renderer.ok()) << renderer.error().message;
    if (run.min_gain > 0) {
        EXPECT_GT((*renderer)->scene().photon_density_gain(), run.min_gain);
    }
    auto plain = (*renderer)->render(small(4));
    ASSERT_TRUE(plain.ok());
    EXPECT_NEAR(plain->mean().x, direct, 1e-3f * direct);
    RenderSettings s = small(4);
    s.max_depth = run.max_depth;
    s.photons = run.photons;
    s.photon_radius = run.radius;
    RenderStats stats;
    auto with_map = (*renderer)->render(s, {}, &stats);
    ASSERT_TRUE(with_map.ok()) << with_map.error().message;
    EXPECT_GT(stats.photons_stored, run.min_stored);
    const float found = with_map->mean().x - direct;
    std::printf("caustic: %.5f found, %.5f expected (%.2f %%), %llu photons kept\n", found, caustic,
                100 * (found / caustic - 1), static_cast<unsigned long long>(stats.photons_stored));
    EXPECT_NEAR(found, caustic, 0.03f * caustic);
}

// A point light of intensity I at (0, 1, 0): the floor at kPoint receives I cos / d^2 directly
// and, through the mirror, I cos' / d'^2 from the light's image at (2, 1, 0). Checks that the
// map adds that caustic, once, to path tracing of `max_depth` (1: direct light only; 2: path
// tracing could also reach the light through the mirror, and must leave it to the map).
void expect_point_light_caustic(SceneDesc scene, int max_depth) {
    testing::add_point_light(scene, Vec3f(0, 1, 0), 10);
    expect_map_caustic(scene, point_light_radiance(Vec3f(0, 1, 0)),
                       point_light_radiance(Vec3f(2, 1, 0)), {400000, 0.1f, max_depth, 10000});
}

// With 100,000 photons aimed at the small mirror below: at least 20,000 kept (shot over the
// whole sphere, well under 1 % of them would reach it) and a density gain over `min_gain`.
MapRun aimed(float radius, float min_gain) { return {100000, radius, 1, 20000, min_gain}; }

// With an area light the path tracer finds the same caustic (floor, mirror, light), noisily; with
// the map those paths come from the map instead. Checks that both agree: counted twice, the
// caustic (30-40 % of the direct light here) would show.
void expect_map_and_path_tracing_to_agree(SceneDesc scene) {
    MaterialDesc light = lambert(Rgb(0.0f));
    light.emissive = Rgb(1.0f);
    light.emissive_strength = 40;
    scene.materials.push_back(light);
    scene.meshes.push_back(
        make_quad(Vec3f(-0.25f, 1, -0.25f), Vec3f(0.5f, 0, 0), Vec3f(0, 0, 0.5f), 2));
    scene.nodes[0].meshes.push_back(2);
    auto renderer = Renderer::create(scene, SceneOptions{});
    ASSERT_TRUE(renderer.ok()) << renderer.error().message;
    RenderSettings direct = small(16);
    RenderSettings traced = small(16384);
    traced.max_depth = 2;  // floor, mirror, light
    RenderSettings mapped = small(16);
    mapped.max_depth = 2;
    mapped.photons = 400000;
    mapped.photon_radius = 0.1f;
    auto d = (*renderer)->render(direct);
    auto t = (*renderer)->render(traced);
    auto m = (*renderer)->render(mapped);
    ASSERT_TRUE(d.ok() && t.ok() && m.ok());
    const float caustic_traced = t->mean().x - d->mean().x;
    const float caustic_mapped = m->mean().x - d->mean().x;
    std::printf("caustic: traced %.5f, mapped %.5f, direct %.5f\n", caustic_traced, caustic_mapped,
                d->mean().x);
    EXPECT_GT(caustic_traced, 0.3f * d->mean().x);
    EXPECT_NEAR(caustic_mapped, caustic_traced, 0.08f * caustic_traced);
}

// Path tracing cannot find a point light's caustic at all (a point light is never hit): the map
// must give it.
TEST(PhotonMapTest, CausticOfAPointLightInAMirrorMatchesItsMirrorImage) {
    expect_point_light_caustic(mirror_scene(), 1);
}

TEST(PhotonMapTest, MapAndPathTracingAgreeOnAnAreaLightsCaustic) {
    expect_map_and_path_tracing_to_agree(mirror_scene());
}

// The point light's caustic in a near-mirror: path tracing finds it only by light sampling at
// the metal after a floor bounce, where the metal's narrow lobe rarely points at the light (the
// fireflies of the mirror-glass example). Photons pass through the metal, so the map holds it, and
// path tracing leaves those paths out: the floor gets the mirror image's light (GGX this sharp
// reflects within 1 % of a mirror) once, from the map.
TEST(PhotonMapTest, NearMirrorMetalsCausticOfAPointLightComesFromTheMapOnce) {
    expect_point_light_caustic(near_mirror_scene(), 2);
}

// The same with an area light, which path tracing also finds by sampling the metal's lobe: map and
// path tracing agree, so no path is counted twice or lost.
TEST(PhotonMapTest, MapAndPathTracingAgreeOnANearMirrorsCaustic) {
    expect_map_and_path_tracing_to_agree(near_mirror_scene());
}

// The mirror scene with a small mirror instead (0.3 x 0.3, x = 1, y 0.1-0.4, z -0.15-0.15, facing
// -x), far from the light: photons are aimed at it, not shot over the whole sphere of directions.
// It still holds the reflection of kPoint towards the light images below.
SceneDesc small_mirror_scene() {
    SceneDesc scene = mirror_scene();
    scene.meshes[1] = make_quad(Vec3f(1, 0.1f, -0.15f), Vec3f(0, 0, 0.3f), Vec3f(0, 0.3f, 0), 1);
    return scene;
}

// A light on a root node placed by `to_world` (a spot or directional light points along its -z).
void add_light(SceneDesc& scene, const LightDesc& light, const Mat4& to_world) {
    NodeDesc node;
    node.matrix = to_world;
    testing::add_light(scene, light, node);
}

// A point light's caustic in a small mirror seen from afar (under 1 % of the light's directions
// meet it): aimed photons land on the floor by the tens of thousands, and their estimate is the
// mirror image's light, as with a mirror that fills half the sky.
TEST(PhotonMapTest, PhotonsAreAimedAtASmallMirrorAndItsCausticIsTheMirrorImagesLight) {
    SceneDesc scene = small_mirror_scene();
    testing::add_point_light(scene, Vec3f(0, 1, 0), 10);
    auto renderer = Renderer::create(scene, SceneOptions{});
    ASSERT_TRUE(renderer.ok()) << renderer.error().message;
    ASSERT_EQ((*renderer)->scene().caustic_casters().size(), 1u);  // the mirror, not the floor
    expect_map_caustic(scene, point_light_radiance(Vec3f(0, 1, 0)),
                       point_light_radiance(Vec3f(2, 1, 0)), aimed(0.1f, 50));
}

// Sunlight (a directional light, 2 lux, going down at 45 degrees towards +x) reflected by the
// small mirror onto the floor at kPoint: the mirror turns it down at 45 degrees the other way, so
// the caustic equals the direct light there. Photons start within the mirror's disk as the light
// sees it, not over the whole scene's.
TEST(PhotonMapTest, SunlightIsAimedAtASmallMirrorAndItsCausticEqualsTheDirectLight) {
    SceneDesc scene = small_mirror_scene();
    LightDesc sun;
    sun.type = LightType::kDirectional;
    sun.intensity = 2;
    const Vec3f from(-1, 3, 0);
    add_light(scene, sun, Mat4::look_at(from, from + Vec3f(1, -1, 0), Vec3f(0, 0, 1)));
    const float direct = kAlbedo / kPi * 2 * std::sqrt(0.5f);
    expect_map_caustic(scene, direct, direct, aimed(0.05f, 50));  // the caustic ends at x = 0.6
}

// The small mirror's caustic of a spot light (at the point light's place, aimed between the mirror
// and kPoint, whose inner cone holds both): the cones are cut to the spot's, and the caustic is the
// point light's. And of a mirror cut into 100 pieces: more casters than are aimed at one by one
// (RenderScene::kMaxCasters), merged into neighbours' spheres, give the same caustic.
TEST(PhotonMapTest, SpotLightsAndManyPieceMirrorsAreAimedAtToo) {
    const float direct = point_light_radiance(Vec3f(0, 1, 0));
    const float caustic = point_light_radiance(Vec3f(2, 1, 0));
    SceneDesc spot = small_mirror_scene();
    LightDesc light;
    light.type = LightType::kSpot;
    light.intensity = 10;
    light.inner_cone_angle = 30 * kPi / 180;
    light.outer_cone_angle = 40 * kPi / 180;
    const Vec3f at(0, 1, 0);
    add_light(spot, light, Mat4::look_at(at, at + Vec3f(0.8f, -0.6f, 0), Vec3f(0, 0, 1)));
    {
        SCOPED_TRACE("spot light");
        expect_map_caustic(spot, direct, caustic, aimed(0.1f, 10));
    }

    SceneDesc pieces = small_mirror_scene();
    pieces.meshes.resize(1);
    pieces.nodes[0].meshes = {0};
    for (int i = 0; i < 10; ++i)
        for (int j = 0; j < 10; ++j) {
            pieces.meshes.push_back(
                make_quad(Vec3f(1, 0.1f + 0.03f * float(j), -0.15f + 0.03f * float(i)),
                          Vec3f(0, 0, 0.03f), Vec3f(0, 0.03f, 0), 1));
            pieces.nodes[0].meshes.push_back(int(pieces.meshes.size()) - 1);
        }
    testing::add_point_light(pieces, Vec3f(0, 1, 0), 10);
    auto renderer = Renderer::create(pieces, SceneOptions{});
    ASSERT_TRUE(renderer.ok());
    EXPECT_EQ((*renderer)->scene().caustic_casters().size(), size_t(RenderScene::kMaxCasters));
    SCOPED_TRACE("a mirror in 100 pieces");
    expect_map_caustic(pieces, direct, caustic, aimed(0.1f, 10));
}

// An area light's caustic in the small mirror: the cones are drawn from each photon's own point
// of the light, and map and path tracing agree.
TEST(PhotonMapTest, MapAndPathTracingAgreeOnASmallMirrorsCausticFromAnAreaLight) {
    expect_map_and_path_tracing_to_agree(small_mirror_scene());
}

// The map is a function of its settings alone: built on one thread or two, the same photons in
// the same order; and a tile of a render with photons equals the same pixels of the whole frame.
TEST(PhotonMapTest, MapAndTilesAreTheSameForAnyThreadCount) {
    SceneDesc scene = wide_lit_mirror_scene();
    auto renderer = Renderer::create(scene, SceneOptions{});
    ASSERT_TRUE(renderer.ok());
    PhotonMapSettings ps;
    ps.photons = 30000;
    ps.seed = 7;
    auto one = PhotonMap::build((*renderer)->scene(), ps, 1);
    auto two = PhotonMap::build((*renderer)->scene(), ps, 2);
    ASSERT_TRUE(one.ok() && two.ok());
    ASSERT_GT(one->size(), 1000u);
    ASSERT_EQ(one->size(), two->size());
    EXPECT_EQ(
        std::memcmp(one->photons().data(), two->photons().data(), one->size() * sizeof(Photon)), 0);

    RenderSettings s;
    s.width = 48;
    s.height = 40;
    s.spp = 2;
    s.max_depth = 3;
    s.photons = 30000;
    auto full = (*renderer)->render(s);
    ASSERT_TRUE(full.ok());
    const Region region{9, 5, 37, 31};
    for (int threads : {1, 2}) {
        auto fresh = Renderer::create(scene, SceneOptions{});  // its own map, built anew
        ASSERT_TRUE(fresh.ok());
        RenderSettings st = s;
        st.threads = threads;
        auto tile = (*fresh)->render(st, region);
        ASSERT_TRUE(tile.ok());
        Image expected = full->crop(region);
        EXPECT_EQ(std::memcmp(tile->pixels().data(), expected.pixels().data(),
                              expected.pixels().size() * sizeof(Rgb)),
                  0)
            << threads << " threads";
    }
}

TEST(PhotonMapTest, BadSettingsAreRefusedSayingWhich) {
    SceneDesc scene = mirror_scene();
    testing::add_point_light(scene, Vec3f(0, 1, 0), 10);
    auto renderer = Renderer::create(scene, SceneOptions{});
    ASSERT_TRUE(renderer.ok());
    RenderSettings s = small(1);
    s.photons = 1000;
    s.photon_radius = -1;
    auto bad = (*renderer)->render(s);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("photon radius"), std::string::npos) << bad.error().message;
    s.photon_radius = 0;
    s.photons = PhotonMap::kMaxPhotons + 1;
    bad = (*renderer)->render(s);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("photons"), std::string::npos) << bad.error().message;
}

// The grid's photon unit ships a map as bytes: read back, it gives the same bytes, and a renderer
// that adopts it renders the same pixels, bit for bit, as one that built its own.
TEST(PhotonMapTest, ASerializedMapRendersTheSamePixelsAsTheBuiltOne) {
    SceneDesc scene = wide_lit_mirror_scene();
    auto builder = Renderer::create(scene, SceneOptions{});
    ASSERT_TRUE(builder.ok());
    RenderSettings s;
    s.width = 40;
    s.height = 32;
    s.spp = 2;
    s.max_depth = 3;
    s.photons = 20000;
    s.seed = 3;
    auto built = (*builder)->photon_map(s);
    ASSERT_TRUE(built.ok());
    const std::string bytes = (*built)->serialize();
    auto read = PhotonMap::deserialize(bytes);
    ASSERT_TRUE(read.ok()) << read.error().message;
    EXPECT_EQ(read->serialize(), bytes);
    EXPECT_EQ(read->settings(), (*built)->settings());
    EXPECT_EQ(read->size(), (*built)->size());
    auto direct = (*builder)->render(s);
    ASSERT_TRUE(direct.ok());

    auto adopter = Renderer::create(scene, SceneOptions{});
    ASSERT_TRUE(adopter.ok());
    auto shared = std::make_shared<const PhotonMap>(std::move(read.value()));
    ASSERT_TRUE((*adopter)->use_photon_map(shared).ok());
    RenderStats stats;
    auto adopted = (*adopter)->render(s, {}, &stats);
    ASSERT_TRUE(adopted.ok());
    EXPECT_EQ(stats.photon_seconds, 0.0) << "the adopted map was built again";
    EXPECT_EQ(std::memcmp(adopted->pixels().data(), direct->pixels().data(),
                          direct->pixels().size() * sizeof(Rgb)),
              0);

    // A map with an automatic radius from another scene (here, a larger one) is refused.
    SceneDesc larger = scene;
    larger.meshes.push_back(make_quad(Vec3f(-20, 0, 20), Vec3f(40, 0, 0), Vec3f(0, 0, -40), 0));
    larger.nodes[0].meshes.push_back(int(larger.meshes.size()) - 1);
    auto other = Renderer::create(larger, SceneOptions{});
    ASSERT_TRUE(other.ok());
    Status refused = (*other)->use_photon_map(shared);
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("not this scene's"), std::string::npos)
        << refused.error().message;
}

// Bytes from a provider may be anything: each kind of damage is refused, saying what is wrong.
TEST(PhotonMapTest, DamagedMapBytesAreRefusedSayingWhatIsWrong) {
    SceneDesc scene = mirror_scene();
    testing::add_point_light(scene, Vec3f(0, 1, 0), 10);
    auto renderer = Renderer::create(scene, SceneOptions{});
    ASSERT_TRUE(renderer.ok());
    PhotonMapSettings ps;
    ps.photons = 5000;
    ps.max_depth = 2;
    auto map = PhotonMap::build((*renderer)->scene(), ps, 2);
    ASSERT_TRUE(map.ok());
    ASSERT_GT(map->size(), 100u);
    const std::string good = map->serialize();
    ASSERT_TRUE(PhotonMap::deserialize(good).ok());
    constexpr size_t kHeader = 40, kPhoton = 48;
    ASSERT_EQ(good.size(), kHeader + map->size() * kPhoton);
    auto refused = [](const std::string& bytes, const std::string& says) {
        auto r = PhotonMap::deserialize(bytes);
        if (r.ok()) return ::testing::AssertionFailure() << "accepted";
        if (r.error().message.find(says) == std::string::npos)
            return ::testing::AssertionFailure() << r.error().message;
        return ::testing::AssertionSuccess();
    };
    auto with_float = [&](size_t at, float v) {
        std::string b = good;
        std::memcpy(b.data() + at, &v, 4);
        return b;
    };
    EXPECT_TRUE(refused("", "header"));
    EXPECT_TRUE(refused("P3\n1 1\n", "header"));
    EXPECT_TRUE(refused(good.substr(0, good.size() - 1), "bytes, expected"));
    EXPECT_TRUE(refused(good + "x", "bytes, expected"));
    std::string huge = good;
    const uint64_t count = uint64_t(1) << 40;
    std::memcpy(huge.data() + 32, &count, 8);
    EXPECT_TRUE(refused(huge, "more than 5000 shot"));
    std::string none = good;
    const int32_t zero = 0;
    std::memcpy(none.data() + 8, &zero, 4);
    EXPECT_TRUE(refused(none, "photons shot is 0"));
    EXPECT_TRUE(refused(with_float(16, -1.0f), "radius used"));
    EXPECT_TRUE(refused(with_float(16, std::nanf("")), "radius used"));
    const size_t photon = kHeader + 7 * kPhoton;
    EXPECT_TRUE(refused(with_float(photon, INFINITY), "photon 7: a value is not finite"));
    EXPECT_TRUE(refused(with_float(photon + 12, 2.0f), "photon 7: a direction"));
    EXPECT_TRUE(refused(with_float(photon + 24, 5.0f), "photon 7: a direction"));
    EXPECT_TRUE(refused(with_float(photon + 36, -1.0f), "photon 7: its flux is negative"));
    // Finite but absurd positions are kept (they only miss every estimate), without overflow.
    auto far = PhotonMap::deserialize(with_float(photon, 3e38f));
    ASSERT_TRUE(far.ok()) << far.error().message;
    EXPECT_EQ(far->size(), map->size());
}

}  // namespace
}  // namespace yafrid
