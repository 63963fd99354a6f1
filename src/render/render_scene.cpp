// Building the renderer's scene (Embree BVH, lights, camera) and its queries.
#include "render/render_scene.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <map>

#include "core/detmath.h"
#include "render/sampler.h"
#include "render/texture.h"

namespace yafrid {

Vec3f offset_ray_origin(const Vec3f& p, const Vec3f& n) {
    constexpr float kOrigin = 1.0f / 32.0f;
    constexpr float kFloatScale = 1.0f / 65536.0f;
    constexpr float kIntScale = 256.0f;
    Vec3f out;
    for (int i = 0; i < 3; ++i) {
        int of = int(kIntScale * n[i]);
        float pi = p[i];
        int32_t bits;
        std::memcpy(&bits, &pi, sizeof bits);
        bits += (pi < 0) ? -of : of;
        float moved;
        std::memcpy(&moved, &bits, sizeof moved);
        out[i] = std::abs(p[i]) < kOrigin ? p[i] + kFloatScale * n[i] : moved;
    }
    return out;
}

namespace {

// Ray/triangle intersection in our own scalar arithmetic (Möller-Trumbore), so a hit's position
// and barycentrics do not depend on which SIMD kernel Embree picked on this machine.
bool intersect_triangle(const Ray& ray, const Vec3f& p0, const Vec3f& p1, const Vec3f& p2, float* t,
                        float* b1, float* b2) {
    Vec3f e1 = p1 - p0, e2 = p2 - p0;
    Vec3f pv = cross(ray.d, e2);
    float det = dot(e1, pv);
    if (det == 0 || !std::isfinite(det)) return false;
    float inv = 1 / det;
    Vec3f tv = ray.o - p0;
    float u = dot(tv, pv) * inv;
    Vec3f qv = cross(tv, e1);
    float v = dot(ray.d, qv) * inv;
    *t = dot(e2, qv) * inv;
    // Embree found the triangle; clamp tiny excursions at edges rather than miss it.
    u = clamp(u, 0.0f, 1.0f);
    v = clamp(v, 0.0f, 1.0f - u);
    *b1 = u;
    *b2 = v;
    return true;
}

float spot_attenuation(const Light& l, const Vec3f& to_point) {
    float cd = dot(l.direction, to_point);
    float scale = 1.0f / std::max(0.001f, l.cos_inner - l.cos_outer);
    float offset = -l.cos_outer * scale;
    float a = clamp(cd * scale + offset, 0.0f, 1.0f);
    return a * a;
}

Vec2f direction_to_equirect(const Vec3f& d) {
    float u = 0.5f + det::atan2(d.x, -d.z) / (2 * kPi);
    float v = det::acos(clamp(d.y, -1.0f, 1.0f)) / kPi;
    return {u - std::floor(u), v};
}

Vec3f equirect_to_direction(Vec2f uv) {
    float phi = (uv.x - 0.5f) * 2 * kPi;
    float theta = uv.y * kPi;
    float s, c, sp, cp;
    det::sincos(theta, &s, &c);
    det::sincos(phi, &sp, &cp);
    return {s * sp, c, -s * cp};
}

// The solid angle a point or spot light emits into: the sphere, or the spot's outer cone.
float punctual_solid_angle(const Light& l) {
    return l.kind == LightKind::kPoint ? 4 * kPi : 2 * kPi * (1 - l.cos_outer);
}

// A cone of directions from a light's point that holds a caster's sphere.
struct AimCone {
    Vec3f axis;           // unit, towards the sphere's centre
    float one_minus = 0;  // 1 - the cosine of its half-angle
    float solid_angle = 0;
};
using AimCones = std::array<AimCone, RenderScene::kMaxCasters>;

// The cones from q that hold the casters' spheres, and their total solid angle. With a normal n
// (single-sided emitters), cones wholly behind the plane are left out. -1: q lies inside (or on) a
// sphere, which no cone holds.
int caster_cones(const std::vector<CausticCaster>& casters, const Vec3f& q, const Vec3f* n,
                 AimCones* cones, float* total) {
    int count = 0;
    float sum = 0;
    for (const CausticCaster& c : casters) {
        const Vec3f v = c.center - q;
        const float d2 = dot(v, v);
        const float r2 = c.radius * c.radius;
        if (!(d2 > r2 * 1.0001f)) return -1;
        const float d = std::sqrt(d2);
        const float sin2 = r2 / d2;
        const Vec3f axis = v * (1 / d);
        if (n && dot(axis, *n) < -std::sqrt(sin2)) continue;  // behind the emitter
        const float one_minus = sin2 / (1 + std::sqrt(std::max(0.0f, 1 - sin2)));
        AimCone& cone = (*cones)[size_t(count++)];
        cone.axis = axis;
        cone.one_minus = one_minus;
        cone.solid_angle = 2 * kPi * one_minus;
        sum += cone.solid_angle;
    }
    *total = sum;
    return count;
}

// A direction uniform within one of the cones (chosen by u_pick in proportion to its solid
// angle), and its density over all of them: the cones that hold it over their total.
Vec3f sample_cones(const AimCones& cones, int count, float total, float u_pick, Vec2f u,
                   float* pdf) {
    int k = 0;
    float below = 0;
    const float target = u_pick * total;
    for (; k < count - 1; ++k) {
        if (target < below + cones[size_t(k)].solid_angle) break;
        below += cones[size_t(k)].solid_angle;
    }
    const AimCone& c = cones[size_t(k)];
    const float a = u.x * c.one_minus;  // 1 - cos
    const float cos_t = 1 - a;
    const float sin_t = std::sqrt(std::max(0.0f, a * (2 - a)));
    float sp, cp;
    det::sincos(2 * kPi * u.y, &sp, &cp);
    const Vec3f d = normalize(Frame(c.axis).to_world(Vec3f(sin_t * cp, sin_t * sp, cos_t)));
    int holding = 1;
    for (int j = 0; j < count; ++j)
        if (j != k && 1 - dot(d, cones[size_t(j)].axis) <= cones[size_t(j)].one_minus) ++holding;
    *pdf = float(holding) / total;
    return d;
}

}  // namespace

RenderScene::~RenderScene() {
    if (rtc_scene_) rtcReleaseScene(rtc_scene_);
    for (RTCScene own : prototype_scenes_) rtcReleaseScene(own);
    if (device_) rtcReleaseDevice(device_);
}

int RenderScene::material_of(const MeshDesc& mesh) const {
    return mesh.material >= 0 && mesh.material < int(materials_.size()) - 1
               ? mesh.material
               : int(materials_.size()) - 1;
}

bool RenderScene::emits_light(const MaterialDesc& mat) const {
    Rgb e = mat.emissive * mat.emissive_strength;
    return !mat.unlit && !is_black(e) && luminance(e) > 0;
}

Result<int> RenderScene::add_mesh(const SceneDesc& desc, const MeshInstance& inst, RTCScene target,
                                  unsigned id, bool object_space) {
    const MeshDesc& src = desc.meshes[inst.mesh];
    if (src.indices.empty()) return -1;
    RenderMesh m;
    const Mat4 xf = object_space ? Mat4::identity() : inst.to_world;
    float det = inst.to_world.determinant3();
    if (det == 0) return -1;  // scaled to nothing (e.g. an animation hiding it): invisible
    if (!std::isfinite(det)) {
        return make_error(ErrorCode::kInvalidArgument,
                          "{}: mesh '{}' has a singular world transform", desc.source.string(),
                          src.name);
    }
    if (object_space) det = 1;
    Mat4 normal_xf = xf.inverse().transpose();
    // A morphed or skinned instance brings its own vertices (flatten()).
    const std::vector<Vec3f>& positions = inst.positions_of(src);
    const std::vector<Vec3f>& normals = inst.normals_of(src);
    const std::vector<Vec4f>& tangents = inst.tangents_of(src);
    Bounds3f box;
    m.p.resize(positions.size());
    for (size_t i = 0; i < positions.size(); ++i) {
        m.p[i] = xf.transform_point(positions[i]);
        box.extend(m.p[i]);
    }
    // Without normals (scene.h allows it) the face normal is the shading normal: see fill_hit().
    if (normals.size() == positions.size()) {
        m.n.resize(normals.size());
        for (size_t i = 0; i < normals.size(); ++i)
            m.n[i] = normalize(normal_xf.transform_vector(normals[i]));
    }
    m.uv = src.uvs;
    m.uv1 = src.uvs1;
    if (src.colors.size() == src.positions.size()) {
        m.color.resize(src.colors.size());
        for (size_t i = 0; i < src.colors.size(); ++i) {
            const Vec4f& c = src.colors[i];
            m.color[i] = Vec4f(clamp(c.x, 0.0f, 1.0f), clamp(c.y, 0.0f, 1.0f),
                               clamp(c.z, 0.0f, 1.0f), clamp(c.w, 0.0f, 1.0f));
        }
    }
    if (!tangents.empty()) {
        m.tangent.resize(tangents.size());
        for (size_t i = 0; i < tangents.size(); ++i) {
            Vec3f t = normalize(xf.transform_vector(tangents[i].xyz()));
            m.tangent[i] = Vec4f(t.x, t.y, t.z, tangents[i].w * (det < 0 ? -1.0f : 1.0f));
        }
    }
    m.idx = inst.indices_of(src);
    m.flip_winding = det < 0;
    m.object_space = object_space;
    m.material = material_of(src);

    RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(
        geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), m.p.size()));
    auto* ib = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(
        geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), m.idx.size() / 3));
    if (!vb || !ib) {
        rtcReleaseGeometry(geom);
        return make_error(ErrorCode::kInternal, "Embree could not allocate buffers for mesh '{}'",
                          src.name);
    }
    for (size_t i = 0; i < m.p.size(); ++i) {
        vb[3 * i] = m.p[i].x;
        vb[3 * i + 1] = m.p[i].y;
        vb[3 * i + 2] = m.p[i].z;
    }
    std::memcpy(ib, m.idx.data(), m.idx.size() * sizeof(uint32_t));
    const MaterialDesc& mat = materials_[m.material];
    m.cull_back_faces = !mat.double_sided && !is_volume(mat);
    m.alpha_tested = mat.alpha_mode != AlphaMode::kOpaque;
    if (m.cull_back_faces || m.alpha_tested) {
        // Hits that may not count (culled back faces, cut-out or blended texels) are judged
        // during traversal, so a shadow ray stays an any-hit query.
        rtcSetGeometryUserData(geom, this);
        rtcSetGeometryIntersectFilterFunction(geom, &RenderScene::embree_filter);
        rtcSetGeometryOccludedFilterFunction(geom, &RenderScene::embree_filter);
    }
    rtcCommitGeometry(geom);
    rtcAttachGeometryByID(target, geom, id);
    rtcReleaseGeometry(geom);
    const int index = int(meshes_.size());
    meshes_.push_back(std::move(m));
    object_bounds_.resize(meshes_.size());
    if (object_space) {
        object_bounds_[size_t(index)] = box;
    } else {
        bounds_.extend(box.lo);
        bounds_.extend(box.hi);
    }
    return index;
}

std::vector<char> RenderScene::instanced_of(const SceneDesc& desc, const FlatScene& flat,
                                            const SceneOptions& options) const {
    std::map<std::pair<int, const DeformedVertices*>, int> uses;
    for (const MeshInstance& inst : flat.meshes)
        if (inst.mesh >= 0 && inst.mesh < int(desc.meshes.size()))
            ++uses[{inst.mesh, inst.deformation.get()}];
    std::vector<char> out(flat.meshes.size(), 0);
    for (size_t i = 0; i < flat.meshes.size() && options.instancing; ++i) {
        const MeshInstance& inst = flat.meshes[i];
        if (inst.mesh < 0 || inst.mesh >= int(desc.meshes.size())) continue;
        const MeshDesc& mesh = desc.meshes[size_t(inst.mesh)];
        out[i] = uses[{inst.mesh, inst.deformation.get()}] > 1 &&
                 !emits_light(materials_[size_t(material_of(mesh))]);
    }
    return out;
}

Bounds3f RenderScene::world_box(const SceneDesc& desc, const FlatScene& flat,
                                const std::vector<char>& instanced) {
    // The arithmetic of add_mesh() and add_instance(): the same box for the same instances.
    Bounds3f world;
    std::map<std::pair<int, const DeformedVertices*>, Bounds3f> object;
    for (size_t i = 0; i < flat.meshes.size(); ++i) {
        const MeshInstance& inst = flat.meshes[i];
        if (inst.mesh < 0 || inst.mesh >= int(desc.meshes.size())) continue;
        const MeshDesc& src = desc.meshes[size_t(inst.mesh)];
        const float det = inst.to_world.determinant3();
        if (src.indices.empty() || det == 0 || !std::isfinite(det)) continue;
        const std::vector<Vec3f>& positions = inst.positions_of(src);
        if (!instanced[i]) {
            for (const Vec3f& p : positions) world.extend(inst.to_world.transform_point(p));
            continue;
        }
        auto [it, fresh] = object.try_emplace({inst.mesh, inst.deformation.get()});
        if (fresh)
            for (const Vec3f& p : positions) it->second.extend(p);
        const Bounds3f& box = it->second;
        for (int c = 0; c < 8 && !box.empty(); ++c)
            world.extend(inst.to_world.transform_point(box.corner(c)));
    }
    return world;
}

Status RenderScene::add_instance(int mesh, RTCScene own, const Mat4& to_world) {
    RenderInstance in;
    in.mesh = mesh;
    in.to_world = to_world;
    in.to_object = to_world.inverse();
    in.normal_to_world = in.to_object.transpose();
    in.flip_winding = to_world.determinant3() < 0;
    // The world box of the instance: its object box's corners, placed.
    const Bounds3f& box = object_bounds_[size_t(mesh)];
    for (int c = 0; c < 8 && !box.empty(); ++c)
        bounds_.extend(to_world.transform_point(box.corner(c)));
    RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_INSTANCE);
    rtcSetGeometryInstancedScene(geom, own);
    rtcSetGeometryTimeStepCount(geom, 1);
    float xfm[12];  // 3x4, column-major: Mat4 stores m[column][row]
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 3; ++r) xfm[3 * c + r] = to_world.m[c][r];
    rtcSetGeometryTransform(geom, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, xfm);
    rtcCommitGeometry(geom);
    rtcAttachGeometryByID(rtc_scene_, geom, instance_base_ + unsigned(instances_.size()));
    rtcReleaseGeometry(geom);
    RTCError err = rtcGetDeviceError(device_);
    if (err != RTC_ERROR_NONE)
        return make_error(ErrorCode::kInternal, "Embree could not place instance {} (error {})",
                          instances_.size(), int(err));
    instances_.push_back(in);
    return {};
}

void RenderScene::build_lights(const SceneDesc& desc, const FlatScene& flat) {
    std::vector<float> power;
    for (size_t mi = 0; mi < meshes_.size(); ++mi) {
        RenderMesh& m = meshes_[mi];
        const MaterialDesc& mat = materials_[m.material];
        Rgb e = mat.emissive * mat.emissive_strength;
        // An unlit surface shows its base colour; it is found by rays, not sampled as a light.
        if (!emits_light(mat)) continue;
        m.light_offset = int(lights_.size());
        for (size_t t = 0; t < m.idx.size() / 3; ++t) {
            Light l;
            l.kind = LightKind::kTriangle;
            l.mesh = int(mi);
            l.prim = int(t);
            Vec3f a = m.p[m.idx[3 * t]], b = m.p[m.idx[3 * t + 1]], c = m.p[m.idx[3 * t + 2]];
            l.area = 0.5f * length(cross(b - a, c - a));
            l.p0 = a;
            l.e1 = b - a;
            l.e2 = c - a;
            // Front side as fill_hit() orients it: the side of the vertex normals.
            Vec3f ng = normalize(cross(l.e1, l.e2));
            if (m.flip_winding) ng = -ng;
            if (!m.n.empty()) {
                Vec3f nsum = m.n[m.idx[3 * t]] + m.n[m.idx[3 * t + 1]] + m.n[m.idx[3 * t + 2]];
                if (dot(ng, nsum) < 0) ng = -ng;
            }
            l.normal = ng;
            l.emission = e;
            l.double_sided = mat.double_sided;
            l.textured = mat.emissive_texture.valid() &&
                         mat.emissive_texture.texture < int(textures_.size());
            lights_.push_back(l);
            power.push_back(luminance(e) * l.area * kPi * (mat.double_sided ? 2 : 1));
        }
    }
    for (const LightInstance& li : flat.lights) {
        Light l;
        l.intensity = li.light.color * li.light.intensity;
        l.position = li.position;
        l.direction = li.direction;
        l.range = li.light.range;
        float lum = luminance(l.intensity);
        switch (li.light.type) {
            case LightType::kPoint:
                l.kind = LightKind::kPoint;
                power.push_back(4 * kPi * lum);
                break;
            case LightType::kSpot:
                l.kind = LightKind::kSpot;
                l.cos_inner = det::cos(li.light.inner_cone_angle);
                l.cos_outer = det::cos(li.light.outer_cone_angle);
                power.push_back(2 * kPi * (1 - 0.5f * (l.cos_inner + l.cos_outer)) * lum);
                break;
            case LightType::kDirectional:
                l.kind = LightKind::kDirectional;
                power.push_back(kPi * scene_radius_ * scene_radius_ * lum);
                break;
        }
        lights_.push_back(l);
    }
    const EnvironmentDesc& env = desc.environment;
    env_color_ = env.color * env.intensity;
    env_intensity_ = env.intensity;
    env_texture_ = (env.texture >= 0 && env.texture < int(textures_.size())) ? env.texture : -1;
    if (env_texture_ >= 0) {
        // Equirect: wraps around in u, but v = 0 and v = 1 are the poles, not neighbours.
        textures_[env_texture_].wrap_s = WrapMode::kRepeat;
        textures_[env_texture_].wrap_t = WrapMode::kClampToEdge;
    }
    float env_lum = luminance(env_color_);
    if (env_texture_ >= 0) {
        const TextureDesc& tex = textures_[env_texture_];
        std::vector<float> w(size_t(tex.width) * tex.height);
        double sum = 0;
        for (int y = 0; y < tex.height; ++y) {
            float sin_theta = det::sin(kPi * (y + 0.5f) / tex.height);
            for (int x = 0; x < tex.width; ++x) {
                Vec2f uv((x + 0.5f) / tex.width, (y + 0.5f) / tex.height);
                float lum = luminance(texture_lookup(tex, uv, false).xyz());
                w[size_t(y) * tex.width + x] = lum * sin_theta;
                sum += lum * sin_theta;
            }
        }
        env_distribution_ = Distribution2D(w, tex.width, tex.height);
        env_lum = float(sum / std::max<size_t>(w.size(), 1)) * env.intensity * kPi / 2;
    }
    if (env_lum > 0) {
        env_index_ = int(lights_.size());
        Light l;
        l.kind = LightKind::kEnvironment;
        lights_.push_back(l);
        power.push_back(kPi * kPi * scene_radius_ * scene_radius_ * env_lum);
    }
    // Photons leave every light but the environment (its caustics stay path traced), chosen by
    // the power they aim at the casters (at least kMinAimShare of the largest share, as a share is
    // measured from one point of a light).
    // Photons of every light then fall on the casters as densely, 1 / sum(pmf * share) times as
    // densely as without aiming.
    std::vector<float> photon_power = power;
    if (env_index_ >= 0) photon_power[size_t(env_index_)] = 0;
    std::vector<float> shares(photon_power.size(), 0.0f);
    float most = 0;
    for (size_t i = 0; i < photon_power.size(); ++i) {
        if (photon_power[i] > 0) shares[i] = aim_share(lights_[i]);
        most = std::max(most, shares[i]);
    }
    double all = 0, aimed = 0;
    for (size_t i = 0; i < photon_power.size(); ++i) {
        if (!(photon_power[i] > 0)) continue;
        const float share = std::max(shares[i], kMinAimShare * most);
        all += photon_power[i];
        aimed += double(photon_power[i]) * share;
        photon_power[i] *= share;
    }
    photon_gain_ = aimed > 0 ? float(std::max(1.0, all / aimed)) : 1.0f;
    photon_distribution_ = Distribution1D(std::move(photon_power));
    light_distribution_ = Distribution1D(std::move(power));
}

bool RenderScene::turns_photons(const MaterialDesc& mat) {
    // The least roughness any texel may give (a texture scales the factor by [0, 1]).
    auto least = [](float factor, const TextureRef& texture) {
        return texture.valid() ? 0.0f : clamp(factor, 0.0f, 1.0f);
    };
    const float rough = least(mat.roughness, mat.metallic_roughness_texture);
    if (rough * rough < kSharpAlpha) return true;
    const bool coat = mat.clearcoat > 0;
    const float coat_rough = least(mat.clearcoat_roughness, mat.clearcoat_roughness_texture);
    return coat && coat_rough * coat_rough < kSharpAlpha;
}

void RenderScene::build_casters() {
    std::vector<Bounds3f> boxes;
    for (const RenderMesh& m : meshes_) {
        if (m.object_space || !turns_photons(materials_[size_t(m.material)])) continue;
        Bounds3f box;
        for (const Vec3f& p : m.p) box.extend(p);
        if (!box.empty()) boxes.push_back(box);
    }
    for (const RenderInstance& in : instances_) {
        const RenderMesh& m = meshes_[size_t(in.mesh)];
        const Bounds3f& object = object_bounds_[size_t(in.mesh)];
        if (object.empty() || !turns_photons(materials_[size_t(m.material)])) continue;
        Bounds3f box;
        for (int c = 0; c < 8; ++c) box.extend(in.to_world.transform_point(object.corner(c)));
        boxes.push_back(box);
    }
    if (boxes.size() > size_t(kMaxCasters)) {
        // Neighbours merged: sorted along the axis their centres spread most on, cut into
        // kMaxCasters runs of (nearly) equal length.
        Bounds3f centres;
        for (const Bounds3f& b : boxes) centres.extend(b.center());
        const Vec3f spread = centres.diagonal();
        const int axis =
            spread.x >= spread.y && spread.x >= spread.z ? 0 : (spread.y >= spread.z ? 1 : 2);
        std::stable_sort(boxes.begin(), boxes.end(), [axis](const Bounds3f& a, const Bounds3f& b) {
            return a.center()[axis] < b.center()[axis];
        });
        std::vector<Bounds3f> merged(static_cast<size_t>(kMaxCasters), Bounds3f{});
        for (size_t i = 0; i < boxes.size(); ++i) {
            Bounds3f& into = merged[i * size_t(kMaxCasters) / boxes.size()];
            into.extend(boxes[i].lo);
            into.extend(boxes[i].hi);
        }
        boxes = std::move(merged);
    }
    casters_.clear();
    for (const Bounds3f& b : boxes) {
        // A margin of a millionth of the scene, so rounding never leaves a corner outside.
        const float r = 0.5f * length(b.diagonal()) * 1.0001f + 1e-6f * scene_radius_;
        casters_.push_back(CausticCaster{b.center(), r});
    }
}

float RenderScene::aim_share(const Light& l) const {
    if (casters_.empty()) return 1;
    AimCones cones;
    float total = 0;
    switch (l.kind) {
        case LightKind::kTriangle: {
            const Vec3f q = l.p0 + (l.e1 + l.e2) * (1.0f / 3);
            const int n =
                caster_cones(casters_, q, l.double_sided ? nullptr : &l.normal, &cones, &total);
            if (n < 0 || total > kPi) return 1;
            // The cosine-weighted emission's share in each (small) cone: its solid angle times
            // the cosine at its axis over pi, per side.
            float share = 0;
            for (int k = 0; k < n; ++k) {
                const float c = dot(cones[size_t(k)].axis, l.normal);
                share += cones[size_t(k)].solid_angle *
                         (l.double_sided ? std::abs(c) * 0.5f : std::max(c, 0.0f));
            }
            return clamp(share / kPi, 0.0f, 1.0f);
        }
        case LightKind::kPoint:
        case LightKind::kSpot: {
            const float full = punctual_solid_angle(l);
            const int n = caster_cones(casters_, l.position, nullptr, &cones, &total);
            if (n < 0 || total >= full) return 1;
            return clamp(total / full, 0.0f, 1.0f);
        }
        case LightKind::kDirectional: {
            float area = 0;
            for (const CausticCaster& c : casters_) area += c.radius * c.radius;
            const float full = scene_radius_ * scene_radius_;
            return area >= full ? 1 : area / full;
        }
        case LightKind::kEnvironment:
            return 1;
    }
    return 1;
}

Result<std::unique_ptr<RenderScene>> RenderScene::build(const SceneDesc& desc,
                                                        const SceneOptions& options) {
    std::unique_ptr<RenderScene> s(new RenderScene());
    FlatScene flat = flatten(desc, options.time);
    // A coordinate Embree cannot take would abort the process in the middle of a render.
    YAFRID_TRY(check_world_bounds(desc, flat));
    s->materials_ = desc.materials;
    MaterialDesc fallback;  // meshes without a material: a neutral grey diffuse
    fallback.name = "default";
    fallback.base_color = Rgb(0.8f);
    fallback.metallic = 0;
    fallback.specular = 0;
    fallback.double_sided = true;
    s->materials_.push_back(fallback);
    s->textures_ = desc.textures;
    // The sheen albedo table is integrated once per process: here, not inside the first pixel
    // that needs it (that pixel's measured cost would be the Analyst's hot spot).
    for (const MaterialDesc& m : s->materials_)
        if (!is_black(m.sheen_color)) {
            (void)sheen_albedo(0.5f, 0.5f);
            break;
        }

    // Pin Embree's kernels: which triangle wins a tie or a grazing edge depends on the ISA (AVX2
    // builds differ from SSE/AVX ones), and pixels must not depend on the machine.
    std::string config = "max_isa=" + options.embree_max_isa;
    if (options.threads > 0) config += fmt::format(",threads={}", options.threads);
    s->device_ = rtcNewDevice(config.c_str());
    if (!s->device_) {
        return make_error(ErrorCode::kInternal, "Embree device creation failed (error {})",
                          int(rtcGetDeviceError(nullptr)));
    }
    s->rtc_scene_ = rtcNewScene(s->device_);
    rtcSetSceneFlags(s->rtc_scene_, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(s->rtc_scene_, RTC_BUILD_QUALITY_HIGH);
    // A mesh drawn more than once with the same vertices is stored once, in its own space, and
    // placed by Embree instances (so 10,000 copies cost 10,000 transforms, not 10,000 meshes).
    // Emitters stay in world space: each of their triangles is a light.
    const std::vector<char> instanced = s->instanced_of(desc, flat, options);
    std::map<std::pair<int, const DeformedVertices*>, int> prototype;  // -> object-space mesh
    std::vector<std::pair<int, Mat4>> placements;
    std::map<int, RTCScene> own_scene;  // object-space mesh -> its Embree scene
    for (size_t i = 0; i < flat.meshes.size(); ++i) {
        const MeshInstance& inst = flat.meshes[i];
        if (inst.mesh < 0 || inst.mesh >= int(desc.meshes.size())) continue;
        const MeshDesc& mesh = desc.meshes[size_t(inst.mesh)];
        const std::pair<int, const DeformedVertices*> key{inst.mesh, inst.deformation.get()};
        if (!instanced[i]) {
            YAFRID_TRY(s->add_mesh(desc, inst, s->rtc_scene_, unsigned(s->meshes_.size()), false));
            continue;
        }
        const float det = inst.to_world.determinant3();
        if (det == 0) continue;  // invisible
        if (!std::isfinite(det))
            return make_error(ErrorCode::kInvalidArgument,
                              "{}: mesh '{}' has a singular world transform", desc.source.string(),
                              mesh.name);
        auto found = prototype.find(key);
        if (found == prototype.end()) {
            RTCScene own = rtcNewScene(s->device_);
            s->prototype_scenes_.push_back(own);
            rtcSetSceneFlags(own, RTC_SCENE_FLAG_ROBUST);
            rtcSetSceneBuildQuality(own, RTC_BUILD_QUALITY_HIGH);
            auto index = s->add_mesh(desc, inst, own, 0, true);
            if (!index) return index.error();
            rtcCommitScene(own);
            if (*index >= 0) own_scene[*index] = own;
            found = prototype.emplace(key, *index).first;
        }
        if (found->second >= 0) placements.emplace_back(found->second, inst.to_world);
    }
    // Instances take the geometry IDs after every mesh's (flattened meshes keep their index).
    s->instance_base_ = unsigned(s->meshes_.size());
    for (const auto& [mesh, to_world] : placements)
        YAFRID_TRY(s->add_instance(mesh, own_scene.at(mesh), to_world));
    rtcCommitScene(s->rtc_scene_);
    RTCError err = rtcGetDeviceError(s->device_);
    if (err != RTC_ERROR_NONE) {
        return make_error(ErrorCode::kInternal, "Embree failed to build the BVH (error {})",
                          int(err));
    }
    if (s->bounds_.empty()) s->bounds_.extend(Vec3f(0.0f));
    s->scene_center_ = s->bounds_.center();
    s->scene_radius_ = std::max(0.5f * length(s->bounds_.diagonal()), 1e-3f);
    s->build_casters();
    s->build_lights(desc, flat);

    // Camera: an explicit view, else by name or "#index", else the first, else the default view.
    YAFRID_TRY(s->choose_camera(desc, flat, options));
    return s;
}

Status RenderScene::choose_camera(const SceneDesc& desc, const FlatScene& flat,
                                  const SceneOptions& options) {
    if (options.view) {
        if (!options.camera.empty()) {
            return make_error(
                ErrorCode::kInvalidArgument,
                "give either a camera ('{}') or a view (look-from, look-at), not both",
                options.camera);
        }
        YAFRID_TRY(validate_view(*options.view));
        camera_.to_world = Mat4::look_at(options.view->from, options.view->at, options.view->up);
        camera_.tan_half_fov = det::tan(options.view->fov_degrees * kPi / 360.0f);
        return {};
    }
    const CameraInstance* cam = nullptr;
    const int wanted = options.camera.empty() ? -1 : find_camera(desc, options.camera);
    for (const CameraInstance& c : flat.cameras) {
        if (options.camera.empty() || (wanted >= 0 && c.index == wanted)) {
            cam = &c;
            break;
        }
    }
    if (!options.camera.empty() && !cam) {
        return make_error(ErrorCode::kNotFound, "{}: no camera '{}' (cameras: {})",
                          desc.source.string(), options.camera, camera_list(desc));
    }
    if (cam) {
        camera_.to_world = cam->to_world;
        camera_.tan_half_fov = det::tan(cam->camera.yfov / 2);
        camera_.orthographic = cam->camera.orthographic;
        camera_.ymag = cam->camera.ymag;
        return {};
    }
    // The default view: from +Z (glTF's front), at the centre of the bounding box, far enough that
    // the bounding sphere fills a 40-degree vertical field of view. For an animation the box holds
    // the scene at time 0 and at its key times (at most kFramingTimes of them, evenly chosen), so
    // that every frame is seen from the same place and what moves stays in the picture.
    Vec3f center = scene_center_;
    float radius = scene_radius_;
    if (!desc.animations.empty()) {
        constexpr size_t kFramingTimes = 32;
        std::vector<float> times = {0.0f};
        for (const AnimationDesc& a : desc.animations)
            for (const AnimationChannel& c : a.channels)
                for (float t : c.times)
                    if (std::isfinite(t)) times.push_back(t);
        std::sort(times.begin(), times.end());
        times.erase(std::unique(times.begin(), times.end()), times.end());
        std::vector<float> chosen = times;
        if (times.size() > kFramingTimes) {
            chosen.clear();
            for (size_t k = 0; k < kFramingTimes; ++k)
                chosen.push_back(times[k * (times.size() - 1) / (kFramingTimes - 1)]);
        }
        Bounds3f box;
        for (float t : chosen) {
            const FlatScene at = flatten(desc, t);
            SceneOptions at_options = options;
            at_options.time = t;
            const Bounds3f b = world_box(desc, at, instanced_of(desc, at, at_options));
            if (!b.empty()) {
                box.extend(b.lo);
                box.extend(b.hi);
            }
        }
        if (box.empty()) box.extend(Vec3f(0.0f));
        center = box.center();
        radius = std::max(0.5f * length(box.diagonal()), 1e-3f);
    }
    float fov = 40.0f * kPi / 180.0f;
    float dist = radius / det::sin(fov / 2) * 1.05f;
    Vec3f eye = center + Vec3f(0, 0, dist);
    camera_.to_world = Mat4::look_at(eye, center, Vec3f(0, 1, 0));
    camera_.tan_half_fov = det::tan(fov / 2);
    return {};
}

size_t RenderScene::triangle_count() const {
    size_t n = 0;
    for (size_t i = 0; i < meshes_.size(); ++i)
        if (!meshes_[i].object_space) n += meshes_[i].idx.size() / 3;
    for (const RenderInstance& in : instances_) n += meshes_[size_t(in.mesh)].idx.size() / 3;
    return n;
}

size_t RenderScene::stored_triangle_count() const {
    size_t n = 0;
    for (const RenderMesh& m : meshes_) n += m.idx.size() / 3;
    return n;
}

Ray RenderScene::camera_ray(float px, float py, int width, int height) const {
    float aspect = float(width) / float(height);
    Ray r;
    if (camera_.orthographic) {
        float x = (2 * px / width - 1) * camera_.ymag * aspect;
        float y = (1 - 2 * py / height) * camera_.ymag;
        r.o = camera_.to_world.transform_point(Vec3f(x, y, 0));
        r.d = normalize(camera_.to_world.transform_vector(Vec3f(0, 0, -1)));
        return r;
    }
    float x = (2 * px / width - 1) * camera_.tan_half_fov * aspect;
    float y = (1 - 2 * py / height) * camera_.tan_half_fov;
    r.o = camera_.to_world.transform_point(Vec3f(0.0f));
    r.d = normalize(camera_.to_world.transform_vector(Vec3f(x, y, -1)));
    return r;
}

Vec2f RenderScene::mesh_uv(const std::vector<Vec2f>& uv, const RenderMesh& m, int prim, float b1,
                           float b2) const {
    if (uv.empty()) return {0, 0};
    const uint32_t* t = &m.idx[3 * size_t(prim)];
    return uv[t[0]] * (1 - b1 - b2) + uv[t[1]] * b1 + uv[t[2]] * b2;
}

float RenderScene::material_alpha(const MaterialDesc& mat, const SurfaceHit& hit) const {
    float a = mat.base_alpha * hit.color.w;
    if (mat.base_color_texture.valid() && mat.base_color_texture.texture < int(textures_.size()))
        a *= texture_lookup(textures_[mat.base_color_texture.texture],
                            hit.uv_for(mat.base_color_texture), true)
                 .w;
    return a;
}

void RenderScene::embree_filter(const RTCFilterFunctionNArguments* args) {
    const auto* scene = static_cast<const RenderScene*>(args->geometryUserPtr);
    const unsigned n = args->N;
    for (unsigned i = 0; i < n; ++i) {
        if (args->valid[i] != -1) continue;
        int mesh = -1, instance = -1;
        scene->resolve_geometry(RTCHitN_geomID(args->hit, n, i), RTCHitN_instID(args->hit, n, i, 0),
                                &mesh, &instance);
        const RenderMesh& m = scene->meshes_[size_t(mesh)];
        Vec3f d(RTCRayN_dir_x(args->ray, n, i), RTCRayN_dir_y(args->ray, n, i),
                RTCRayN_dir_z(args->ray, n, i));
        // Embree's Ng is (v1 - v0) x (v2 - v0) in the mesh's space, as is the ray here (an
        // instance's ray is in object space): the winding's front. A world-space mesh mirrored
        // by its transform has its winding flipped; an instance's mirror does not change the
        // sign of this object-space product.
        Vec3f ng(RTCHitN_Ng_x(args->hit, n, i), RTCHitN_Ng_y(args->hit, n, i),
                 RTCHitN_Ng_z(args->hit, n, i));
        bool back_face = (dot(d, ng) > 0) != m.flip_winding;
        if (back_face && m.cull_back_faces) {
            args->valid[i] = 0;
            continue;
        }
        if (!m.alpha_tested) continue;
        Ray ray;
        ray.o = Vec3f(RTCRayN_org_x(args->ray, n, i), RTCRayN_org_y(args->ray, n, i),
                      RTCRayN_org_z(args->ray, n, i));
        ray.d = d;
        SurfaceHit hit;
        hit.mesh = mesh;
        hit.instance = instance;
        hit.prim = int(RTCHitN_primID(args->hit, n, i));
        hit.b1 = RTCHitN_u(args->hit, n, i);
        hit.b2 = RTCHitN_v(args->hit, n, i);
        if (!scene->passes_alpha(ray, m, &hit)) args->valid[i] = 0;
    }
}

bool RenderScene::passes_alpha(const Ray& ray, const RenderMesh& m, SurfaceHit* hit) const {
    hit->uv = mesh_uv(m.uv, m, hit->prim, hit->b1, hit->b2);
    hit->uv1 = mesh_uv(m.uv1, m, hit->prim, hit->b1, hit->b2);
    if (!m.color.empty()) hit->color = mesh_color(m, hit->prim, hit->b1, hit->b2);
    const MaterialDesc& mat = materials_[m.material];
    switch (mat.alpha_mode) {
        case AlphaMode::kOpaque:
            return true;
        case AlphaMode::kMask:
            return material_alpha(mat, *hit) >= mat.alpha_cutoff;
        case AlphaMode::kBlend:
            // Stochastic transparency: the surface is there with probability alpha. The choice is
            // a hash of the ray and the triangle, so it depends on nothing but the ray (the same
            // pixels for any tiling or thread count) and is independent between rays.
            return blend_uniform(ray, *hit) < material_alpha(mat, *hit);
    }
    return true;
}

Vec4f RenderScene::mesh_color(const RenderMesh& m, int prim, float b1, float b2) {
    const uint32_t* t = &m.idx[3 * size_t(prim)];
    const Vec4f &c0 = m.color[t[0]], &c1 = m.color[t[1]], &c2 = m.color[t[2]];
    float b0 = 1 - b1 - b2;
    return Vec4f(c0.x * b0 + c1.x * b1 + c2.x * b2, c0.y * b0 + c1.y * b1 + c2.y * b2,
                 c0.z * b0 + c1.z * b1 + c2.z * b2, c0.w * b0 + c1.w * b1 + c2.w * b2);
}

bool RenderScene::is_volume(const MaterialDesc& mat) {
    // Refracting volumes are entered and left through both sides of their boundary, whatever
    // doubleSided says (KHR_materials_volume).
    return mat.thickness > 0 && (mat.transmission > 0 || mat.transmission_texture.valid());
}

void RenderScene::resolve_geometry(unsigned geom_id, unsigned inst_id, int* mesh,
                                   int* instance) const {
    if (inst_id != RTC_INVALID_GEOMETRY_ID) {
        *instance = int(inst_id - instance_base_);
        *mesh = instances_[size_t(*instance)].mesh;
    } else {
        *instance = -1;
        *mesh = int(geom_id);
    }
}

float RenderScene::blend_uniform(const Ray& ray, const SurfaceHit& hit) {
    uint32_t h = hash_u32(uint32_t(hit.mesh));
    // Each placement of an instanced mesh decides for itself (its ray here is in object space).
    if (hit.instance >= 0) h = hash_combine(h, uint32_t(hit.instance));
    for (float v : {ray.o.x, ray.o.y, ray.o.z, ray.d.x, ray.d.y, ray.d.z})
        h = hash_combine(h, std::bit_cast<uint32_t>(v));
    h = hash_combine(h, uint32_t(hit.prim));
    return float(h >> 8) * 0x1p-24f;
}

void RenderScene::fill_hit(const Ray& ray, int mesh, int prim, int instance,
                           SurfaceHit* hit) const {
    const RenderMesh& m = meshes_[mesh];
    const RenderInstance* in = instance >= 0 ? &instances_[size_t(instance)] : nullptr;
    const uint32_t* t = &m.idx[3 * size_t(prim)];
    const Vec3f &p0 = m.p[t[0]], &p1 = m.p[t[1]], &p2 = m.p[t[2]];
    // An instance is intersected in its own space: the ray's parameter t is the same there.
    Ray local = ray;
    if (in) {
        local.o = in->to_object.transform_point(ray.o);
        local.d = in->to_object.transform_vector(ray.d);
    }
    float tt = 0, b1 = 0, b2 = 0;
    intersect_triangle(local, p0, p1, p2, &tt, &b1, &b2);
    float b0 = 1 - b1 - b2;
    hit->t = tt;
    hit->mesh = mesh;
    hit->prim = prim;
    hit->instance = instance;
    hit->b1 = b1;
    hit->b2 = b2;
    hit->p = p0 * b0 + p1 * b1 + p2 * b2;
    Vec3f ng = cross(p1 - p0, p2 - p0);
    Vec3f ns = m.n.empty() ? ng : m.n[t[0]] * b0 + m.n[t[1]] * b1 + m.n[t[2]] * b2;
    if (in) {
        // Normals go by the inverse transpose. The placed cross product of the edges is
        // det * M^-T * (object cross): a mirror flips the winding and this sign together, so
        // the geometric normal needs no flip.
        hit->p = in->to_world.transform_point(hit->p);
        ng = in->normal_to_world.transform_vector(ng);
        if (!m.n.empty()) ns = in->normal_to_world.transform_vector(ns);
    } else if (m.flip_winding) {
        ng = -ng;
    }
    ng = normalize(ng);
    ns = m.n.empty() ? ng : normalize(ns);
    if (!is_finite(ns) || dot(ns, ns) == 0) ns = ng;
    // Vertex normals say which side is the front; keep the geometric normal on their side.
    if (dot(ng, ns) < 0) ng = -ng;
    hit->ng = ng;
    hit->ns = ns;
    hit->uv = mesh_uv(m.uv, m, prim, b1, b2);
    hit->uv1 = mesh_uv(m.uv1, m, prim, b1, b2);
    if (!m.color.empty()) hit->color = mesh_color(m, prim, b1, b2);
}

Vec3f RenderScene::vector_to_world(const SurfaceHit& hit, const Vec3f& v) const {
    return hit.instance >= 0 ? instances_[size_t(hit.instance)].to_world.transform_vector(v) : v;
}

float RenderScene::tangent_sign(const RenderMesh& m, const SurfaceHit& hit) const {
    if (m.tangent.empty()) return 1;
    float sign = m.tangent[m.idx[3 * size_t(hit.prim)]].w < 0 ? -1.0f : 1.0f;
    // A mirroring placement flips the bitangent, as add_mesh() does for world-space meshes.
    if (hit.instance >= 0 && instances_[size_t(hit.instance)].flip_winding) sign = -sign;
    return sign;
}

Vec3f RenderScene::triangle_dpdu(const RenderMesh& m, int prim) const {
    // dp/du from the triangle's UV parametrisation (for normal maps without tangents).
    if (m.uv.empty()) return Vec3f(0.0f);
    const uint32_t* t = &m.idx[3 * size_t(prim)];
    Vec2f d1 = m.uv[t[1]] - m.uv[t[0]], d2 = m.uv[t[2]] - m.uv[t[0]];  // (TEXCOORD_0 only)
    float det = d1.x * d2.y - d1.y * d2.x;
    if (std::abs(det) <= 1e-12f) return Vec3f(0.0f);
    return ((m.p[t[1]] - m.p[t[0]]) * d2.y - (m.p[t[2]] - m.p[t[0]]) * d1.y) / det;
}

bool RenderScene::intersect(const Ray& ray, SurfaceHit* hit) const {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    RTCRayHit rh;
    rh.ray.org_x = ray.o.x;
    rh.ray.org_y = ray.o.y;
    rh.ray.org_z = ray.o.z;
    rh.ray.dir_x = ray.d.x;
    rh.ray.dir_y = ray.d.y;
    rh.ray.dir_z = ray.d.z;
    rh.ray.tnear = 0;
    rh.ray.tfar = ray.tmax;
    rh.ray.mask = 0xffffffffu;
    rh.ray.flags = 0;
    rh.ray.time = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(rtc_scene_, &ctx, &rh);
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
    int mesh = -1, instance = -1;
    resolve_geometry(rh.hit.geomID, rh.hit.instID[0], &mesh, &instance);
    fill_hit(ray, mesh, int(rh.hit.primID), instance, hit);
    return true;
}

bool RenderScene::occluded(const Ray& ray) const {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    RTCRay r;
    r.org_x = ray.o.x;
    r.org_y = ray.o.y;
    r.org_z = ray.o.z;
    r.dir_x = ray.d.x;
    r.dir_y = ray.d.y;
    r.dir_z = ray.d.z;
    r.tnear = 0;
    r.tfar = ray.tmax;
    r.mask = 0xffffffffu;
    r.flags = 0;
    r.time = 0;
    rtcOccluded1(rtc_scene_, &ctx, &r);
    return r.tfar < 0;  // Embree sets tfar to -inf on a hit
}

ShadingPoint RenderScene::shade(const SurfaceHit& hit, const Vec3f& wo) const {
    const RenderMesh& m = meshes_[hit.mesh];
    const MaterialDesc& mat = materials_[m.material];
    auto tex = [&](const TextureRef& ref, bool srgb) {
        if (!ref.valid() || ref.texture >= int(textures_.size())) return Vec4f(1, 1, 1, 1);
        return texture_lookup(textures_[ref.texture], hit.uv_for(ref), srgb);
    };
    BsdfParams p;
    Vec4f base = tex(mat.base_color_texture, true);
    p.base_color = mat.base_color * base.xyz() * hit.color.xyz();
    Vec4f mr = tex(mat.metallic_roughness_texture, false);
    p.metallic = mat.metallic * (mat.metallic_roughness_texture.valid() ? mr.z : 1.0f);
    p.roughness = mat.roughness * (mat.metallic_roughness_texture.valid() ? mr.y : 1.0f);
    p.specular = mat.specular * tex(mat.specular_texture, false).w;
    p.specular_color = mat.specular_color * tex(mat.specular_color_texture, true).xyz();
    p.transmission = mat.transmission * tex(mat.transmission_texture, false).x;
    if (!is_black(mat.sheen_color)) {
        p.sheen_color = mat.sheen_color * tex(mat.sheen_color_texture, true).xyz();
        p.sheen_roughness = mat.sheen_roughness * tex(mat.sheen_roughness_texture, false).w;
    }
    p.ior = mat.ior;
    p.thin_walled = !(mat.thickness > 0);

    Vec3f ng = hit.ng, ns = hit.ns;
    bool normal_mapped =
        mat.normal_texture.valid() && mat.normal_texture.texture < int(textures_.size());
    bool coat_mapped = mat.clearcoat > 0 && mat.clearcoat_normal_texture.valid();
    Vec3f tangent(0.0f);
    if ((normal_mapped || coat_mapped) && m.tangent.empty())
        tangent = vector_to_world(hit, triangle_dpdu(m, hit.prim));
    if ((normal_mapped || coat_mapped) && !m.tangent.empty()) {
        const uint32_t* t = &m.idx[3 * size_t(hit.prim)];
        float b0 = 1 - hit.b1 - hit.b2;
        tangent = vector_to_world(hit, m.tangent[t[0]].xyz() * b0 + m.tangent[t[1]].xyz() * hit.b1 +
                                           m.tangent[t[2]].xyz() * hit.b2);
    }
    if (normal_mapped && dot(tangent, tangent) > 0)
        ns = perturbed_normal(mat.normal_texture, mat.normal_scale, m, hit, tangent, ns);
    // The clear coat has its own normal map; without one it follows the interpolated normal.
    Vec3f coat_normal = hit.ns;
    p.clearcoat = mat.clearcoat * tex(mat.clearcoat_texture, false).x;
    if (p.clearcoat > 0) {
        p.clearcoat_roughness =
            mat.clearcoat_roughness * tex(mat.clearcoat_roughness_texture, false).y;
        if (coat_mapped && dot(tangent, tangent) > 0) {
            coat_normal = perturbed_normal(mat.clearcoat_normal_texture, mat.clearcoat_normal_scale,
                                           m, hit, tangent, hit.ns);
        }
    }
    bool volume = !p.thin_walled && p.transmission > 0;
    if (!volume && dot(wo, ng) < 0) {
        // Opaque and thin surfaces shade the same from both sides.
        ng = -ng;
        ns = -ns;
        coat_normal = -coat_normal;
    }
    // A shading normal that puts wo on the other side than the geometry would leak light.
    if (dot(wo, ns) * dot(wo, ng) <= 0) ns = ng;
    const Frame frame(tangent, ns);
    if (p.clearcoat > 0) p.clearcoat_normal = frame.to_local(coat_normal);  // Bsdf checks it
    if (mat.unlit) {
        // Nothing is reflected: the surface's colour is its emission (emitted()).
        p = BsdfParams{};
        p.base_color = Rgb(0.0f);
        p.specular = 0;
    }
    // Built once, here (a default ShadingPoint would build a Bsdf of its own first).
    ShadingPoint sp{Bsdf(p), frame};
    if (volume && std::isfinite(mat.attenuation_distance) && mat.attenuation_distance > 0) {
        sp.has_volume = true;
        for (int c = 0; c < 3; ++c) {
            float a = clamp(mat.attenuation_color[c], 1e-6f, 1.0f);
            sp.sigma_a[c] = -det::log(a) / mat.attenuation_distance;
        }
    }
    sp.emission = emitted(hit, wo);
    return sp;
}

Vec3f RenderScene::perturbed_normal(const TextureRef& map, float scale, const RenderMesh& m,
                                    const SurfaceHit& hit, const Vec3f& tangent,
                                    const Vec3f& ns) const {
    if (!map.valid() || map.texture >= int(textures_.size())) return ns;
    Vec3f tn =
        texture_lookup(textures_[map.texture], hit.uv_for(map), false).xyz() * 2.0f - Vec3f(1.0f);
    tn.x *= scale;
    tn.y *= scale;
    const float sign = tangent_sign(m, hit);
    Frame f(normalize(tangent), ns);
    Vec3f mapped = normalize(f.s * tn.x + f.t * (tn.y * sign) + f.n * tn.z);
    return is_finite(mapped) && dot(mapped, mapped) > 0 ? mapped : ns;
}

float RenderScene::coat_on_emission(const MaterialDesc& mat, const SurfaceHit& hit,
                                    float cos_theta) const {
    if (!(mat.clearcoat > 0)) return 1;
    float coat = mat.clearcoat;
    if (mat.clearcoat_texture.valid() && mat.clearcoat_texture.texture < int(textures_.size()))
        coat *= texture_lookup(textures_[mat.clearcoat_texture.texture],
                               hit.uv_for(mat.clearcoat_texture), false)
                    .x;
    float m = clamp(1 - std::abs(cos_theta), 0.0f, 1.0f);
    return 1 - coat * (0.04f + 0.96f * (m * m) * (m * m) * m);
}

Rgb RenderScene::emitted(const SurfaceHit& hit, const Vec3f& wo) const {
    const MaterialDesc& mat = materials_[meshes_[hit.mesh].material];
    if (mat.unlit) {
        // KHR_materials_unlit: the base colour (and vertex colour) is what the surface shows.
        Rgb c = mat.base_color * hit.color.xyz();
        if (mat.base_color_texture.valid() &&
            mat.base_color_texture.texture < int(textures_.size()))
            c *= texture_lookup(textures_[mat.base_color_texture.texture],
                                hit.uv_for(mat.base_color_texture), true)
                     .xyz();
        return c;
    }
    Rgb e = mat.emissive * mat.emissive_strength;
    if (is_black(e)) return e;
    if (!mat.double_sided && dot(wo, hit.ng) <= 0) return Rgb(0.0f);
    if (mat.emissive_texture.valid() && mat.emissive_texture.texture < int(textures_.size()))
        e *= texture_lookup(textures_[mat.emissive_texture.texture],
                            hit.uv_for(mat.emissive_texture), true)
                 .xyz();
    // Light emitted under a clear coat loses what the coat reflects (the extension's rule).
    return e * coat_on_emission(mat, hit, dot(wo, hit.ng));
}

Rgb RenderScene::environment(const Vec3f& dir) const {
    if (env_texture_ >= 0) {
        Vec2f uv = direction_to_equirect(dir);
        return texture_lookup(textures_[env_texture_], uv, false).xyz() * env_intensity_;
    }
    return env_color_;
}

bool RenderScene::sample_light(const Vec3f& p, float u_select, Vec2f u, LightSample* out) const {
    if (lights_.empty() || light_distribution_.total() <= 0) return false;
    float pmf;
    size_t index = light_distribution_.sample_discrete(u_select, &pmf);
    const Light& l = lights_[index];
    switch (l.kind) {
        case LightKind::kTriangle: {
            Vec2f b = sample_uniform_triangle(u);
            Vec3f q = l.p0 + l.e1 * b.x + l.e2 * b.y;
            Vec3f d = q - p;
            float dist2 = dot(d, d);
            if (dist2 <= 0) return false;
            float dist = std::sqrt(dist2);
            Vec3f wi = d / dist;
            float cos_l = -dot(wi, l.normal);
            if (cos_l == 0 || (!l.double_sided && cos_l < 0)) return false;
            Rgb e;
            if (!triangle_emission(l, b, cos_l, &e)) return false;
            out->li = e;
            out->wi = wi;
            out->dist = dist;
            out->pdf = pmf * dist2 / (std::abs(cos_l) * l.area);
            out->delta = false;
            out->photons = true;
            return out->pdf > 0 && std::isfinite(out->pdf);
        }
        case LightKind::kPoint:
        case LightKind::kSpot: {
            Vec3f d = l.position - p;
            float dist2 = dot(d, d);
            if (dist2 <= 0) return false;
            float dist = std::sqrt(dist2);
            Vec3f wi = d / dist;
            Rgb li = l.intensity * (range_attenuation(l.range, dist2) / dist2);
            if (l.kind == LightKind::kSpot) li *= spot_attenuation(l, -wi);
            out->li = li;
            out->wi = wi;
            out->dist = dist;
            out->pdf = pmf;
            out->delta = true;
            out->photons = true;
            return !is_black(li);
        }
        case LightKind::kDirectional:
            out->li = l.intensity;
            out->wi = -l.direction;
            out->dist = kInfinity;
            out->pdf = pmf;
            out->delta = true;
            out->photons = true;
            return true;
        case LightKind::kEnvironment: {
            if (env_texture_ >= 0) {
                float pdf_uv;
                Vec2f uv = env_distribution_.sample(u, &pdf_uv);
                float sin_theta = det::sin(uv.y * kPi);
                if (pdf_uv <= 0 || sin_theta <= 0) return false;
                out->wi = equirect_to_direction(uv);
                out->pdf = pmf * pdf_uv / (2 * kPi * kPi * sin_theta);
            } else {
                out->wi = sample_uniform_sphere(u);
                out->pdf = pmf * kUniformSpherePdf;
            }
            out->li = environment(out->wi);
            out->dist = kInfinity;
            out->delta = false;
            out->photons = false;
            return out->pdf > 0;
        }
    }
    return false;
}

bool RenderScene::triangle_emission(const Light& l, Vec2f b, float cos_l, Rgb* out) const {
    Rgb e = l.emission;
    const RenderMesh& m = meshes_[l.mesh];
    const MaterialDesc& mat = materials_[m.material];
    SurfaceHit at;  // the sampled point, for its texture coordinates
    at.uv = mesh_uv(m.uv, m, l.prim, b.x, b.y);
    at.uv1 = mesh_uv(m.uv1, m, l.prim, b.x, b.y);
    if (!m.color.empty()) at.color = mesh_color(m, l.prim, b.x, b.y);
    // A cut-out texel emits nothing: intersect() never returns it to BSDF rays either.
    if (mat.alpha_mode == AlphaMode::kMask && material_alpha(mat, at) < mat.alpha_cutoff)
        return false;
    // A blended emitter is there with probability alpha: its expected emission.
    if (mat.alpha_mode == AlphaMode::kBlend) e *= material_alpha(mat, at);
    e *= coat_on_emission(mat, at, cos_l);
    if (l.textured)
        e *= texture_lookup(textures_[mat.emissive_texture.texture],
                            at.uv_for(mat.emissive_texture), true)
                 .xyz();
    *out = e;
    return true;
}

bool RenderScene::sample_photon(float u_select, Vec2f u_pos, Vec2f u_dir, PhotonStart* out) const {
    // No surface can turn a photon: none would ever be kept.
    if (casters_.empty()) return false;
    if (photon_distribution_.size() == 0 || !(photon_distribution_.total() > 0)) return false;
    float pmf;
    float u_side = 0;
    const size_t index = photon_distribution_.sample_discrete(u_select, &pmf, &u_side);
    if (!(pmf > 0)) return false;
    const Light& l = lights_[index];
    out->range = 0;
    AimCones cones;
    float total = 0;
    switch (l.kind) {
        case LightKind::kTriangle: {
            Vec2f b = sample_uniform_triangle(u_pos);
            Vec3f q = l.p0 + l.e1 * b.x + l.e2 * b.y;
            const int aimed =
                caster_cones(casters_, q, l.double_sided ? nullptr : &l.normal, &cones, &total);
            if (aimed == 0) return false;  // every caster is behind this point
            if (aimed > 0 && total <= kPi) {
                // Within the cones: the side the direction leaves by, the cosine there, and
                // radiance x cos x area / (pmf x density).
                float pdf;
                const Vec3f d = sample_cones(cones, aimed, total, u_side, u_dir, &pdf);
                const float c = dot(d, l.normal);
                if (!(c > 0) && !(l.double_sided && c < 0)) return false;
                const Vec3f n = c > 0 ? l.normal : -l.normal;
                Rgb e;
                if (!triangle_emission(l, b, std::abs(c), &e)) return false;
                out->ray.o = offset_ray_origin(q, n);
                out->ray.d = d;
                out->ray.tmax = kInfinity;
                out->flux = e * (std::abs(c) * l.area / (pmf * pdf));
                return is_finite(out->flux) && !is_black(out->flux);
            }
            // As it emits: a cosine-weighted direction on the front (or on either side of a
            // double-sided emitter, chosen by what is left of u_select).
            Vec3f local = sample_cosine_hemisphere(u_dir);
            Vec3f n = l.normal;
            float sides = 1;
            if (l.double_sided) {
                sides = 2;
                if (u_side >= 0.5f) n = -n;
            }
            Vec3f d = normalize(Frame(n).to_world(local));
            Rgb e;
            if (local.z <= 0 || !triangle_emission(l, b, local.z, &e)) return false;
            out->ray.o = offset_ray_origin(q, n);
            out->ray.d = d;
            out->ray.tmax = kInfinity;
            out->flux = e * (kPi * l.area * sides / pmf);
            return !is_black(out->flux);
        }
        case LightKind::kPoint:
        case LightKind::kSpot: {
            Vec3f d;
            const float solid_angle = punctual_solid_angle(l);
            const int aimed = caster_cones(casters_, l.position, nullptr, &cones, &total);
            Rgb flux;
            if (aimed > 0 && total < solid_angle) {
                float pdf;
                d = sample_cones(cones, aimed, total, u_side, u_dir, &pdf);
                flux = l.intensity * (1 / (pdf * pmf));
            } else {
                if (l.kind == LightKind::kPoint) {
                    d = sample_uniform_sphere(u_dir);
                } else {
                    // Uniform in the outer cone.
                    float cos_t = 1 - u_dir.x * (1 - l.cos_outer);
                    float sin_t = std::sqrt(std::max(0.0f, 1 - cos_t * cos_t));
                    float sp, cp;
                    det::sincos(2 * kPi * u_dir.y, &sp, &cp);
                    d = normalize(
                        Frame(l.direction).to_world(Vec3f(sin_t * cp, sin_t * sp, cos_t)));
                }
                flux = l.intensity * (solid_angle / pmf);
            }
            if (l.kind == LightKind::kSpot) flux *= spot_attenuation(l, d);
            out->ray.o = l.position;
            out->ray.d = d;
            out->ray.tmax = kInfinity;
            out->flux = flux;
            out->range = l.range;
            return is_finite(flux) && !is_black(flux);
        }
        case LightKind::kDirectional: {
            // From before the scene, within the casters' disks as the light sees them (a disk
            // chosen by its area; the flux divides by the density of points over all of them),
            // or from a disk as wide as the scene's bounding sphere where those cover more.
            Frame f(l.direction);
            float area = 0;
            for (const CausticCaster& c : casters_) area += c.radius * c.radius;
            Vec2f at;
            float pdf_area;
            if (area < scene_radius_ * scene_radius_) {
                const float target = u_side * area;
                float below = 0;
                size_t k = 0;
                for (; k + 1 < casters_.size(); ++k) {
                    const float a = casters_[k].radius * casters_[k].radius;
                    if (target < below + a) break;
                    below += a;
                }
                auto centre_of = [&](const CausticCaster& c) {
                    const Vec3f v = c.center - scene_center_;
                    return Vec2f(dot(v, f.s), dot(v, f.t));
                };
                at = centre_of(casters_[k]) +
                     sample_uniform_disk_concentric(u_pos) * casters_[k].radius;
                int holding = 1;
                for (size_t j = 0; j < casters_.size(); ++j) {
                    if (j == k) continue;
                    const Vec2f v = at - centre_of(casters_[j]);
                    if (v.x * v.x + v.y * v.y <= casters_[j].radius * casters_[j].radius) ++holding;
                }
                pdf_area = float(holding) / (kPi * area);
            } else {
                at = sample_uniform_disk_concentric(u_pos) * scene_radius_;
                pdf_area = 1 / (kPi * scene_radius_ * scene_radius_);
            }
            out->ray.o =
                scene_center_ - l.direction * (2 * scene_radius_) + f.s * at.x + f.t * at.y;
            out->ray.d = l.direction;
            out->ray.tmax = kInfinity;
            out->flux = l.intensity * (1 / (pdf_area * pmf));
            return is_finite(out->flux) && !is_black(out->flux);
        }
        case LightKind::kEnvironment:
            return false;
    }
    return false;
}

float RenderScene::light_pdf_hit(const Vec3f& p, const SurfaceHit& hit) const {
    const RenderMesh& m = meshes_[hit.mesh];
    if (m.light_offset < 0) return 0;
    size_t index = size_t(m.light_offset) + size_t(hit.prim);
    const Light& l = lights_[index];
    Vec3f d = hit.p - p;
    float dist2 = dot(d, d);
    float cos_l = std::abs(dot(normalize(d), hit.ng));
    if (cos_l == 0 || l.area == 0) return 0;
    return light_distribution_.pmf(index) * dist2 / (cos_l * l.area);
}

float RenderScene::light_pdf_environment(const Vec3f& dir) const {
    if (env_index_ < 0) return 0;
    float pmf = light_distribution_.pmf(size_t(env_index_));
    if (env_texture_ >= 0) {
        Vec2f uv = direction_to_equirect(dir);
        float sin_theta = det::sin(uv.y * kPi);
        if (sin_theta <= 0) return 0;
        return pmf * env_distribution_.pdf(uv) / (2 * kPi * kPi * sin_theta);
    }
    return pmf * kUniformSpherePdf;
}

}  // namespace yafrid
