// Evaluates a SceneDesc's node hierarchy (and animations, at a time) into world-space instances.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "scene/scene.h"

namespace yafrid {

// A morphed or skinned mesh's vertices at one time (a skinned mesh's in world space).
struct DeformedVertices {
    std::vector<Vec3f> positions, normals;
    std::vector<Vec4f> tangents;
    // The mesh's triangles with the winding of those that joints mirror reversed (a negative
    // determinant flips the front face, as a node's does); empty when none is mirrored.
    std::vector<uint32_t> indices;
};

struct MeshInstance {
    int mesh = -1;
    Mat4 to_world;
    // A morphed or skinned mesh's own vertices (null: the mesh's). A skinned mesh's are in world
    // space already, and to_world is then the identity. The GPU instances of one node share them.
    std::shared_ptr<const DeformedVertices> deformation;
    bool deformed() const { return deformation != nullptr; }
    const std::vector<Vec3f>& positions_of(const MeshDesc& m) const {
        return deformed() ? deformation->positions : m.positions;
    }
    const std::vector<Vec3f>& normals_of(const MeshDesc& m) const {
        return deformed() ? deformation->normals : m.normals;
    }
    const std::vector<Vec4f>& tangents_of(const MeshDesc& m) const {
        return deformed() ? deformation->tangents : m.tangents;
    }
    const std::vector<uint32_t>& indices_of(const MeshDesc& m) const {
        return deformed() && !deformation->indices.empty() ? deformation->indices : m.indices;
    }
};

struct LightInstance {
    LightDesc light;
    Vec3f position;   // world space
    Vec3f direction;  // world space, unit: where the light points (its local -Z)
};

struct CameraInstance {
    CameraDesc camera;
    int index = -1;  // in SceneDesc::cameras
    Mat4 to_world;   // camera looks down local -Z, +Y up
};

struct FlatScene {
    std::vector<MeshInstance> meshes;
    std::vector<LightInstance> lights;
    std::vector<CameraInstance> cameras;  // in node order
};

// Node-local transforms at `time` seconds: every animation channel applies (all animations
// play together, each clamped to its own time range).
std::vector<Mat4> evaluate_local_transforms(const SceneDesc& scene, float time);
// Each node's morph weights at `time` (its own, animated; empty where it has none).
std::vector<std::vector<float>> evaluate_node_weights(const SceneDesc& scene, float time);

FlatScene flatten(const SceneDesc& scene, float time);

// World coordinates beyond this are refused: ray tracing needs finite rays well inside float
// range (Embree rejects rays past ~1.8e18), and no real scene spans 1e15 units.
inline constexpr float kMaxWorldCoordinate = 1e15f;
// Every used vertex and every camera of the scene at `time` inside +-kMaxWorldCoordinate and
// finite; the error names the mesh (or camera), the vertex and where it lies. An instance whose
// mesh's bounding box lies inside is not checked vertex by vertex (so 10,000 instances of a large
// mesh cost 10,000 box tests).
Status check_world_bounds(const SceneDesc& scene, const FlatScene& flat);

}  // namespace yafrid
