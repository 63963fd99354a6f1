// The renderer's choice of camera: by name or index, an explicit view (--look-from, --look-at),
// orthographic projection, and the messages when the choice is wrong.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "render/render.h"
#include "test_scenes.h"

namespace yafrid {
namespace {

using testing::add_camera_node;
using testing::add_root;
using testing::lambert;
using testing::make_quad;

// An unlit unit square (white) at the origin, in the plane z = 0, under a black sky.
SceneDesc square_scene() {
    SceneDesc scene;
    MaterialDesc m = lambert(Rgb(1.0f));
    m.unlit = true;
    scene.materials.push_back(m);
    scene.meshes.push_back(make_quad(Vec3f(-0.5f, -0.5f, 0), Vec3f(1, 0, 0), Vec3f(0, 1, 0), 0));
    add_root(scene);
    return scene;
}

Result<Image> render(const SceneDesc& scene, const SceneOptions& options, int size = 32) {
    auto r = Renderer::create(scene, options);
    if (!r.ok()) return r.error();
    RenderSettings s;
    s.width = s.height = size;
    s.spp = 32;  // edge pixels are estimates: 32 samples keep a coverage within 1e-3
    s.max_depth = 1;
    return (*r)->render(s);
}

// Orthographic: with ymag 1 the view is 2 x 2 units, so the unit square covers a quarter of the
// image, from any distance.
TEST(CameraTest, OrthographicViewKeepsSizeAtAnyDistance) {
    for (float distance : {2.0f, 20.0f}) {
        SceneDesc scene = square_scene();
        CameraDesc ortho;
        ortho.name = "ortho";
        ortho.orthographic = true;
        ortho.ymag = 1;
        add_camera_node(scene, ortho,
                        Mat4::look_at(Vec3f(0, 0, distance), Vec3f(0.0f), Vec3f(0, 1, 0)));
        auto image = render(scene, SceneOptions{});
        ASSERT_TRUE(image.ok()) << image.error().message;
        EXPECT_NEAR(image->mean().x, 0.25f, 1e-3f) << "distance " << distance;
        EXPECT_FLOAT_EQ(image->at(16, 16).x, 1.0f);
        EXPECT_FLOAT_EQ(image->at(2, 2).x, 0.0f);
    }
}

// An explicit view renders, bit for bit, what a camera node with the same pose and field shows.
TEST(CameraTest, ExplicitViewEqualsTheSameCameraInTheScene) {
    SceneDesc with_camera = square_scene();
    CameraDesc cam;
    cam.name = "main";
    cam.yfov = 30 * kPi / 180;
    Vec3f from(0.3f, 0.4f, 2), at(0, 0.1f, 0), up(0, 1, 0);
    add_camera_node(with_camera, cam, Mat4::look_at(from, at, up));
    auto expected = render(with_camera, SceneOptions{});
    ASSERT_TRUE(expected.ok());

    SceneOptions options;
    options.view = CameraView{from, at, up, 30};
    auto viewed = render(square_scene(), options);
    ASSERT_TRUE(viewed.ok()) << viewed.error().message;
    EXPECT_EQ(viewed->pixels(), expected->pixels());  // bit for bit
    // A view overrides the scene's own camera too; farther away, the square covers less.
    options.view->from = Vec3f(0.6f, 0.8f, 4);
    auto farther = render(with_camera, options);
    ASSERT_TRUE(farther.ok());
    EXPECT_LT(farther->mean().x, 0.5f * expected->mean().x);
}

// Without a camera, every frame of an animation is seen from one default view, which frames the
// scene over the whole animation: the square moving right by a fifth of its size is left of the
// middle at the start and as far right of it at the end (framed anew, each frame would have it in
// the middle).
TEST(CameraTest, DefaultViewOfAnAnimationFramesItWholeFromOnePlace) {
    SceneDesc scene = square_scene();
    AnimationChannel move;
    move.node = 0;
    move.path = AnimationPath::kTranslation;
    move.times = {0, 1};
    move.values = {0, 0, 0, 0.2f, 0, 0};
    scene.animations.push_back(AnimationDesc{"move", {move}});
    auto halves = [&](float time) {
        SceneOptions options;
        options.time = time;
        auto image = render(scene, options);
        EXPECT_TRUE(image.ok());
        double left = 0, right = 0;
        for (int y = 0; y < image->height(); ++y)
            for (int x = 0; x < image->width(); ++x)
                (x < image->width() / 2 ? left : right) += image->at(x, y).x;
        return std::pair{left, right};
    };
    auto [left0, right0] = halves(0);
    auto [left1, right1] = halves(1);
    EXPECT_GT(left0, 1.2 * right0);            // left of the middle at the start
    EXPECT_GT(right1, 1.2 * left1);            // right of it at the end
    EXPECT_NEAR(left0, right1, 0.03 * left0);  // by as much: the same camera
    EXPECT_NEAR(right0, left1, 0.03 * left0);
}

TEST(CameraTest, ChoosesByNameOrIndexAndListsTheCamerasWhenWrong) {
    SceneDesc scene = square_scene();
    scene.source = "scene.gltf";
    CameraDesc near_cam, far_cam;
    near_cam.name = "near";
    add_camera_node(scene, near_cam, Mat4::look_at(Vec3f(0, 0, 1.5f), Vec3f(0.0f), Vec3f(0, 1, 0)));
    add_camera_node(scene, far_cam, Mat4::look_at(Vec3f(0, 0, 6), Vec3f(0.0f), Vec3f(0, 1, 0)));
    SceneOptions by_name;
    by_name.camera = "near";
    SceneOptions by_index;
    by_index.camera = "#1";
    auto near_image = render(scene, by_name), far_image = render(scene, by_index);
    ASSERT_TRUE(near_image.ok() && far_image.ok());
    EXPECT_GT(near_image->mean().x, 2 * far_image->mean().x);
    auto first = render(scene, SceneOptions{});
    ASSERT_TRUE(first.ok());
    EXPECT_EQ(first->pixels(), near_image->pixels());  // no choice: the first camera

    SceneOptions wrong;
    wrong.camera = "side";
    auto r = Renderer::create(scene, wrong);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().message, "scene.gltf: no camera 'side' (cameras: #0 'near', #1 (unnamed))");
    SceneOptions both;
    both.camera = "near";
    both.view = CameraView{};
    EXPECT_FALSE(Renderer::create(scene, both).ok());
    SceneOptions degenerate;
    degenerate.view = CameraView{Vec3f(0, 1, 0), Vec3f(0, 0, 0), Vec3f(0, 1, 0), 40};
    auto d = Renderer::create(scene, degenerate);
    ASSERT_FALSE(d.ok());
    EXPECT_NE(d.error().message.find("up is parallel to the viewing direction"), std::string::npos);
}

}  // namespace
}  // namespace yafrid
