// Animation sampling (glTF 2.0 rules) and the walk from root nodes to world-space instances.
#include "scene/flatten.h"

#include <algorithm>
#include <array>

namespace yafrid {

namespace {

// The value of `channel` at `time` into out[0..width): clamped outside the keys, then by the
// channel's interpolation. Returns false for a malformed channel (left unapplied).
bool sample_channel(const AnimationChannel& channel, float time, int width, float* out) {
    const std::vector<float>& times = channel.times;
    const size_t keys = times.size();
    const bool cubic = channel.interpolation == Interpolation::kCubicSpline;
    const size_t per_key = cubic ? 3 * width : width;
    if (keys == 0 || channel.values.size() < keys * per_key) return false;
    // The key value itself (for cubic splines the middle of in-tangent, value, out-tangent).
    auto value = [&](size_t key) {
        return channel.values.data() + key * per_key + (cubic ? width : 0);
    };
    auto copy = [&](const float* v) { std::copy(v, v + width, out); };

    if (keys == 1 || !(time > times.front())) {
        copy(value(0));
        return true;
    }
    if (time >= times.back()) {
        copy(value(keys - 1));
        return true;
    }
    // times[k] <= time < times[k + 1]
    const size_t k = size_t(std::upper_bound(times.begin(), times.end(), time) - times.begin()) - 1;
    const float t0 = times[k], t1 = times[k + 1];
    const float dt = t1 - t0;
    const float u = dt > 0 ? (time - t0) / dt : 0.0f;
    const bool rotation = channel.path == AnimationPath::kRotation;

    switch (channel.interpolation) {
        case Interpolation::kStep:
            copy(value(k));
            break;
        case Interpolation::kLinear: {
            const float* a = value(k);
            const float* b = value(k + 1);
            if (rotation) {
                Quat q = slerp(Quat{a[0], a[1], a[2], a[3]}, Quat{b[0], b[1], b[2], b[3]}, u);
                out[0] = q.x, out[1] = q.y, out[2] = q.z, out[3] = q.w;
            } else {
                for (int c = 0; c < width; ++c) out[c] = a[c] * (1 - u) + b[c] * u;
            }
            break;
        }
        case Interpolation::kCubicSpline: {
            // Hermite spline; the stored tangents are per second, so scale by the key interval.
            const float* p0 = value(k);
            const float* m0 = channel.values.data() + k * per_key + 2 * width;  // out-tangent of k
            const float* p1 = value(k + 1);
            const float* m1 = channel.values.data() + (k + 1) * per_key;  // in-tangent of k + 1
            const float u2 = u * u, u3 = u2 * u;
            const float h00 = 2 * u3 - 3 * u2 + 1;
            const float h10 = u3 - 2 * u2 + u;
            const float h01 = -2 * u3 + 3 * u2;
            const float h11 = u3 - u2;
            for (int c = 0; c < width; ++c) {
                out[c] = h00 * p0[c] + h10 * dt * m0[c] + h01 * p1[c] + h11 * dt * m1[c];
            }
            if (rotation) {
                Quat q = normalize(Quat{out[0], out[1], out[2], out[3]});
                out[0] = q.x, out[1] = q.y, out[2] = q.z, out[3] = q.w;
            }
            break;
        }
    }
    return true;
}

}  // namespace

std::vector<Mat4> evaluate_local_transforms(const SceneDesc& scene, float time) {
    const size_t n = scene.nodes.size();
    std::vector<Vec3f> translation(n), scale(n);
    std::vector<Quat> rotation(n);
    for (size_t i = 0; i < n; ++i) {
        translation[i] = scene.nodes[i].translation;
        rotation[i] = scene.nodes[i].rotation;
        scale[i] = scene.nodes[i].scale;
    }
    // All animations play together; a later channel on the same node and path wins.
    for (const AnimationDesc& animation : scene.animations) {
        for (const AnimationChannel& channel : animation.channels) {
            if (channel.node < 0 || size_t(channel.node) >= n) continue;
            const size_t node = size_t(channel.node);
            std::array<float, 4> v{};
            const int width = channel.path == AnimationPath::kRotation ? 4 : 3;
            if (!sample_channel(channel, time, width, v.data())) continue;
            switch (channel.path) {
                case AnimationPath::kTranslation:
                    translation[node] = {v[0], v[1], v[2]};
                    break;
                case AnimationPath::kRotation:
                    rotation[node] = {v[0], v[1], v[2], v[3]};
                    break;
                case AnimationPath::kScale:
                    scale[node] = {v[0], v[1], v[2]};
                    break;
            }
        }
    }
    std::vector<Mat4> local(n);
    for (size_t i = 0; i < n; ++i) {
        const NodeDesc& node = scene.nodes[i];
        local[i] = node.matrix ? *node.matrix : Mat4::trs(translation[i], rotation[i], scale[i]);
    }
    return local;
}

FlatScene flatten(const SceneDesc& scene, float time) {
    const std::vector<Mat4> local = evaluate_local_transforms(scene, time);
    const size_t n = scene.nodes.size();
    FlatScene flat;
    std::vector<std::pair<int, CameraInstance>> cameras;

    struct Pending {
        int node;
        Mat4 parent;
        size_t depth;
    };
    std::vector<Pending> stack;
    for (auto it = scene.roots.rbegin(); it != scene.roots.rend(); ++it) {
        stack.push_back({*it, Mat4::identity(), 0});
    }
    // Depth-first, children in order. load_gltf refuses cycles; a path longer than the node count
    // must still contain one, so the walk stops there rather than loop for a hand-made scene.
    while (!stack.empty()) {
        Pending p = stack.back();
        stack.pop_back();
        if (p.node < 0 || size_t(p.node) >= n || p.depth >= n) continue;
        const NodeDesc& node = scene.nodes[p.node];
        const Mat4 to_world = p.parent * local[p.node];
        for (int mesh : node.meshes) {
            if (mesh >= 0 && size_t(mesh) < scene.meshes.size()) {
                flat.meshes.push_back(MeshInstance{mesh, to_world});
            }
        }
        if (node.camera >= 0 && size_t(node.camera) < scene.cameras.size()) {
            cameras.emplace_back(p.node,
                                 CameraInstance{scene.cameras[node.camera], node.camera, to_world});
        }
        if (node.light >= 0 && size_t(node.light) < scene.lights.size()) {
            LightInstance light;
            light.light = scene.lights[node.light];
            light.position = to_world.transform_point(Vec3f(0.0f));
            light.direction = normalize(to_world.transform_vector(Vec3f(0, 0, -1)));
            flat.lights.push_back(light);
        }
        for (auto it = node.children.rbegin(); it != node.children.rend(); ++it) {
            stack.push_back({*it, to_world, p.depth + 1});
        }
    }
    std::stable_sort(cameras.begin(), cameras.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    for (auto& [node, camera] : cameras) flat.cameras.push_back(std::move(camera));
    return flat;
}

namespace {

bool inside(const Vec3f& p) {
    for (int k = 0; k < 3; ++k)
        if (!(std::fabs(p[k]) <= kMaxWorldCoordinate)) return false;  // also NaN
    return true;
}

}  // namespace

Status check_world_bounds(const SceneDesc& scene, const FlatScene& flat) {
    for (const MeshInstance& inst : flat.meshes) {
        if (inst.mesh < 0 || inst.mesh >= int(scene.meshes.size())) continue;
        const MeshDesc& m = scene.meshes[size_t(inst.mesh)];
        for (size_t i = 0; i < m.positions.size(); ++i) {
            Vec3f p = inst.to_world.transform_point(m.positions[i]);
            if (!inside(p))
                return make_error(
                    ErrorCode::kUnsupported,
                    "{}: mesh '{}' vertex {} lies at ({:g}, {:g}, {:g}) in the world: "
                    "coordinates beyond +-{:g} (or not finite) are not supported",
                    scene.source.string(), m.name, i, p.x, p.y, p.z, kMaxWorldCoordinate);
        }
    }
    for (const CameraInstance& c : flat.cameras) {
        Vec3f eye = c.to_world.transform_point(Vec3f(0.0f));
        if (!inside(eye))
            return make_error(ErrorCode::kUnsupported,
                              "{}: camera '{}' lies at ({:g}, {:g}, {:g}): coordinates beyond "
                              "+-{:g} (or not finite) are not supported",
                              scene.source.string(), c.camera.name, eye.x, eye.y, eye.z,
                              kMaxWorldCoordinate);
    }
    return {};
}

}  // namespace yafrid
