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
            if (channel.path == AnimationPath::kWeights) continue;  // evaluate_node_weights()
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
                case AnimationPath::kWeights:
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

std::vector<std::vector<float>> evaluate_node_weights(const SceneDesc& scene, float time) {
    std::vector<std::vector<float>> weights(scene.nodes.size());
    for (size_t i = 0; i < scene.nodes.size(); ++i) weights[i] = scene.nodes[i].weights;
    for (const AnimationDesc& animation : scene.animations) {
        for (const AnimationChannel& channel : animation.channels) {
            if (channel.path != AnimationPath::kWeights || channel.width <= 0) continue;
            if (channel.node < 0 || size_t(channel.node) >= scene.nodes.size()) continue;
            std::vector<float> v(size_t(channel.width));
            if (sample_channel(channel, time, channel.width, v.data()))
                weights[size_t(channel.node)] = std::move(v);
        }
    }
    return weights;
}

namespace {

// The vertices of mesh `m` with its morph targets applied (weights: the node's, else the mesh's)
// and its skin (joint matrices: each joint's world transform times its inverse bind matrix), in
// world space when skinned (*skinned set); null when neither applies.
std::shared_ptr<const DeformedVertices> deform(const MeshDesc& m,
                                               const std::vector<float>& node_weights,
                                               const SkinDesc* skin, const std::vector<Mat4>& world,
                                               bool* skinned_out) {
    const std::vector<float>& weights = node_weights.empty() ? m.weights : node_weights;
    bool morphed = false;
    for (size_t t = 0; t < m.targets.size() && t < weights.size(); ++t) morphed |= weights[t] != 0;
    const bool skinned = skin && !m.joints.empty() && m.joint_weights.size() == m.joints.size();
    *skinned_out = false;
    if (!morphed && !skinned) return nullptr;
    std::vector<Vec3f> p = m.positions, n = m.normals;
    std::vector<Vec4f> tan = m.tangents;
    std::vector<uint32_t> indices;
    if (morphed) {
        for (size_t t = 0; t < m.targets.size() && t < weights.size(); ++t) {
            const float w = weights[t];
            if (w == 0) continue;
            const MorphTargetDesc& target = m.targets[t];
            for (size_t i = 0; i < target.positions.size() && i < p.size(); ++i)
                p[i] += target.positions[i] * w;
            for (size_t i = 0; i < target.normals.size() && i < n.size(); ++i)
                n[i] += target.normals[i] * w;
            for (size_t i = 0; i < target.tangents.size() && i < tan.size(); ++i) {
                Vec3f d = target.tangents[i] * w;
                tan[i] = Vec4f(tan[i].x + d.x, tan[i].y + d.y, tan[i].z + d.z, tan[i].w);
            }
        }
    }
    if (skinned) {
        std::vector<Mat4> joint(skin->joints.size());
        for (size_t j = 0; j < joint.size(); ++j) {
            const int node = skin->joints[j];
            const Mat4& w =
                node >= 0 && size_t(node) < world.size() ? world[size_t(node)] : Mat4::identity();
            joint[j] = w * skin->inverse_bind[j];
        }
        std::vector<char> mirrored(p.size(), 0);
        bool any_mirrored = false;
        for (size_t i = 0; i < p.size(); ++i) {
            const auto& js = m.joints[i];
            const Vec4f& ws = m.joint_weights[i];
            const float wk[4] = {ws.x, ws.y, ws.z, ws.w};
            Mat4 blend;  // zero
            float total = 0;
            for (int k = 0; k < 4; ++k) {
                if (wk[k] == 0 || js[k] >= joint.size()) continue;
                for (int c = 0; c < 4; ++c)
                    for (int r = 0; r < 4; ++r) blend.m[c][r] += joint[js[k]].m[c][r] * wk[k];
                total += wk[k];
            }
            if (!(total > 0)) blend = Mat4::identity();
            p[i] = blend.transform_point(p[i]);
            const bool mirror = blend.determinant3() < 0;
            mirrored[i] = mirror;
            any_mirrored |= mirror;
            if (i < n.size() || i < tan.size()) {
                if (i < n.size()) n[i] = blend.transform_normal(n[i]);
                if (i < tan.size()) {
                    // A mirror flips the bitangent too (as add_mesh does for a node's).
                    Vec3f t = blend.transform_vector(tan[i].xyz());
                    tan[i] = Vec4f(t.x, t.y, t.z, mirror ? -tan[i].w : tan[i].w);
                }
            }
        }
        if (any_mirrored) {
            // A triangle whose corners the joints mirror (most of them) turns its front face.
            indices = m.indices;
            for (size_t t = 0; t + 2 < indices.size(); t += 3) {
                int votes = 0;
                for (int k = 0; k < 3; ++k)
                    votes += indices[t + k] < mirrored.size() && mirrored[indices[t + k]];
                if (votes >= 2) std::swap(indices[t + 1], indices[t + 2]);
            }
        }
        *skinned_out = true;  // glTF: the skinned mesh's node transform is ignored
    }
    for (Vec3f& v : n) {
        float l = length(v);
        v = l > 0 && std::isfinite(l) ? v / l : Vec3f(0, 0, 1);
    }
    auto out = std::make_shared<DeformedVertices>();
    out->positions = std::move(p);
    out->normals = std::move(n);
    out->tangents = std::move(tan);
    out->indices = std::move(indices);
    return out;
}

// Every node's world transform, reachable from the displayed roots or not (a skin's joints may
// hang anywhere in the file's hierarchy).
std::vector<Mat4> world_transforms(const SceneDesc& scene, const std::vector<Mat4>& local) {
    const size_t n = scene.nodes.size();
    std::vector<int> parent(n, -1);
    for (size_t i = 0; i < n; ++i) {
        for (int c : scene.nodes[i].children) {
            if (c >= 0 && size_t(c) < n && parent[size_t(c)] < 0 && size_t(c) != i)
                parent[size_t(c)] = int(i);
        }
    }
    std::vector<Mat4> world(n);
    std::vector<char> done(n, 0);
    for (size_t i = 0; i < n; ++i) {
        // The chain up to a done node or a root (at most n long: a cycle stops there).
        std::vector<size_t> chain;
        size_t k = i;
        while (!done[k] && chain.size() <= n) {
            chain.push_back(k);
            if (parent[k] < 0) break;
            k = size_t(parent[k]);
        }
        for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
            const int p = parent[*it];
            world[*it] = p >= 0 && done[size_t(p)] ? world[size_t(p)] * local[*it] : local[*it];
            done[*it] = 1;
        }
    }
    return world;
}

}  // namespace

FlatScene flatten(const SceneDesc& scene, float time) {
    const std::vector<Mat4> local = evaluate_local_transforms(scene, time);
    const std::vector<std::vector<float>> node_weights = evaluate_node_weights(scene, time);
    bool any_skin = false;
    for (const NodeDesc& node : scene.nodes) any_skin |= node.skin >= 0;
    const std::vector<Mat4> world = any_skin ? world_transforms(scene, local) : std::vector<Mat4>{};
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
            if (mesh < 0 || size_t(mesh) >= scene.meshes.size()) continue;
            const SkinDesc* skin = node.skin >= 0 && size_t(node.skin) < scene.skins.size()
                                       ? &scene.skins[size_t(node.skin)]
                                       : nullptr;
            bool skinned = false;
            std::shared_ptr<const DeformedVertices> deformation = deform(
                scene.meshes[size_t(mesh)], node_weights[size_t(p.node)], skin, world, &skinned);
            const Mat4 mesh_to_world = skinned ? Mat4::identity() : to_world;
            if (node.instances.empty()) {
                flat.meshes.push_back({mesh, mesh_to_world, deformation});
                continue;
            }
            // EXT_mesh_gpu_instancing: the mesh once per instance transform, after the node's.
            for (const Mat4& instance : node.instances)
                flat.meshes.push_back({mesh, mesh_to_world * instance, deformation});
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
    // Each mesh's own bounding box (empty if a vertex is not finite: then every vertex is looked
    // at, and the bad one named).
    std::vector<Bounds3f> boxes(scene.meshes.size());
    std::vector<char> boxed(scene.meshes.size(), 0);
    for (const MeshInstance& inst : flat.meshes) {
        if (inst.mesh < 0 || inst.mesh >= int(scene.meshes.size())) continue;
        const MeshDesc& m = scene.meshes[size_t(inst.mesh)];
        const std::vector<Vec3f>& positions = inst.positions_of(m);
        if (!inst.deformed()) {
            const size_t k = size_t(inst.mesh);
            if (!boxed[k]) {
                boxed[k] = 1;
                for (const Vec3f& p : positions) {
                    if (!inside(p)) {
                        boxes[k] = Bounds3f{};
                        break;
                    }
                    boxes[k].extend(p);
                }
            }
            // An affine map takes the box to a parallelepiped spanned by its corners: if they
            // all lie inside, so does every vertex.
            bool corners_inside = !boxes[k].empty();
            for (int c = 0; c < 8 && corners_inside; ++c)
                corners_inside = inside(inst.to_world.transform_point(boxes[k].corner(c)));
            if (corners_inside) continue;
        }
        for (size_t i = 0; i < positions.size(); ++i) {
            Vec3f p = inst.to_world.transform_point(positions[i]);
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
