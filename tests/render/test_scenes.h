// Small scenes built in code for the render tests: spheres, boxes and quads with chosen materials.
#pragma once

#include "scene/importers.h"
#include "scene/scene.h"

namespace yafrid::testing {

// A UV sphere (`segments` around, segments/2 from pole to pole) with outward normals.
inline MeshDesc make_sphere(Vec3f center, float radius, int segments, int material) {
    MeshDesc m;
    m.name = "sphere";
    m.material = material;
    int rings = segments / 2;
    for (int r = 0; r <= rings; ++r) {
        float theta = kPi * r / rings;
        for (int s = 0; s <= segments; ++s) {
            float phi = 2 * kPi * s / segments;
            Vec3f n(std::sin(theta) * std::cos(phi), std::cos(theta),
                    std::sin(theta) * std::sin(phi));
            m.positions.push_back(center + n * radius);
            m.normals.push_back(n);
            m.uvs.push_back(Vec2f(float(s) / segments, float(r) / rings));
        }
    }
    int row = segments + 1;
    for (int r = 0; r < rings; ++r) {
        for (int s = 0; s < segments; ++s) {
            uint32_t a = r * row + s, b = a + 1, c = a + row, d = c + 1;
            // Counter-clockwise seen from outside.
            if (r != 0) m.indices.insert(m.indices.end(), {a, b, c});
            if (r != rings - 1) m.indices.insert(m.indices.end(), {b, d, c});
        }
    }
    return m;
}

// A quad with corners p, p+u, p+u+v, p+v; its front faces along cross(u, v).
inline MeshDesc make_quad(Vec3f p, Vec3f u, Vec3f v, int material) {
    MeshDesc m;
    m.name = "quad";
    m.material = material;
    Vec3f n = normalize(cross(u, v));
    m.positions = {p, p + u, p + u + v, p + v};
    m.normals = {n, n, n, n};
    m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
    m.indices = {0, 1, 2, 0, 2, 3};
    return m;
}

inline MaterialDesc lambert(Rgb albedo) {
    MaterialDesc m;
    m.base_color = albedo;
    m.metallic = 0;
    m.specular = 0;
    return m;
}

// Adds every mesh to one root node.
inline void add_root(SceneDesc& scene) {
    NodeDesc root;
    for (size_t i = 0; i < scene.meshes.size(); ++i) root.meshes.push_back(int(i));
    scene.nodes.push_back(root);
    scene.roots = {int(scene.nodes.size()) - 1};
}

// `light` on a new root node placed as `node` says (a spot or directional light points along
// the node's -z).
inline void add_light(SceneDesc& scene, const LightDesc& light, NodeDesc node) {
    scene.lights.push_back(light);
    node.light = int(scene.lights.size()) - 1;
    scene.nodes.push_back(node);
    scene.roots.push_back(int(scene.nodes.size()) - 1);
}

// A point light of `candela` (colour white) on a root node at `position`.
inline void add_point_light(SceneDesc& scene, Vec3f position, float candela) {
    LightDesc light;
    light.type = LightType::kPoint;
    light.intensity = candela;
    NodeDesc node;
    node.translation = position;
    add_light(scene, light, node);
}

// A root node holding `cam` with its world transform.
inline void add_camera_node(SceneDesc& scene, const CameraDesc& cam, const Mat4& to_world) {
    scene.cameras.push_back(cam);
    NodeDesc node;
    node.matrix = to_world;
    node.camera = int(scene.cameras.size()) - 1;
    scene.nodes.push_back(node);
    scene.roots.push_back(int(scene.nodes.size()) - 1);
}

// A camera node at `eye` looking at `target`.
inline void add_camera(SceneDesc& scene, Vec3f eye, Vec3f target, float yfov) {
    CameraDesc cam;
    cam.name = "camera";
    cam.yfov = yfov;
    add_camera_node(scene, cam, Mat4::look_at(eye, target, Vec3f(0, 1, 0)));
}

}  // namespace yafrid::testing
