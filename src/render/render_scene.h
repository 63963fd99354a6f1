// The renderer's own scene: world-space triangles in an Embree BVH, materials, lights and the
// camera, with the queries the integrator needs.
#pragma once

#include <embree3/rtcore.h>

#include <memory>
#include <vector>

#include "render/bsdf.h"
#include "render/render.h"
#include "render/sampling.h"
#include "scene/flatten.h"
#include "scene/scene.h"

namespace yafrid {

struct Ray {
    Vec3f o, d;
    float tmax = kInfinity;
};

// Moves p off the surface along the unit normal n by a few ULPs (Wächter & Binder, Ray Tracing
// Gems ch. 6), so the new ray does not hit the surface it leaves, at any scene scale.
Vec3f offset_ray_origin(const Vec3f& p, const Vec3f& n);

// One mesh instance flattened to world space, or a mesh in its own space that RenderInstances
// place in the world.
struct RenderMesh {
    std::vector<Vec3f> p, n;
    std::vector<Vec2f> uv, uv1;  // TEXCOORD_0 and TEXCOORD_1 (each may be empty)
    std::vector<Vec4f> tangent;  // empty if the mesh has none
    std::vector<Vec4f> color;    // COLOR_0, empty if the mesh has none
    std::vector<uint32_t> idx;
    int material = -1;             // index into RenderScene::materials (always valid)
    int light_offset = -1;         // first emissive-triangle light, or -1
    bool flip_winding = false;     // negative-determinant transform
    bool cull_back_faces = false;  // single-sided (glTF doubleSided false) and not a volume
    bool alpha_tested = false;     // MASK or BLEND
    bool object_space = false;     // placed by RenderInstances, not in the world itself
};

// A placement of an object-space mesh (an Embree instance of the mesh's own BVH): how meshes
// drawn many times (EXT_mesh_gpu_instancing, or one mesh under many nodes) stay one copy.
struct RenderInstance {
    int mesh = -1;  // the object-space mesh, in RenderScene's meshes
    Mat4 to_world, to_object;
    Mat4 normal_to_world;       // inverse transpose of to_world
    bool flip_winding = false;  // negative determinant
};

struct SurfaceHit {
    float t = kInfinity;
    int mesh = -1, prim = -1;
    int instance = -1;     // the RenderInstance hit, or -1 for a world-space mesh
    float b1 = 0, b2 = 0;  // barycentrics of vertices 1 and 2
    Vec3f p;
    Vec3f ng;                 // geometric normal (unit), on the side of the vertex normals
    Vec3f ns;                 // interpolated shading normal (unit), same side as ng
    Vec2f uv, uv1;            // TEXCOORD_0, TEXCOORD_1
    Vec4f color{1, 1, 1, 1};  // COLOR_0, white without one
    Vec2f uv_for(const TextureRef& ref) const { return ref.apply(ref.texcoord == 1 ? uv1 : uv); }
};

enum class LightKind { kTriangle, kPoint, kSpot, kDirectional, kEnvironment };

struct Light {
    LightKind kind = LightKind::kPoint;
    int mesh = -1, prim = -1;   // kTriangle
    float area = 0;             // kTriangle
    Vec3f p0, e1, e2, normal;   // kTriangle: vertex 0, edges to 1 and 2, front-facing normal
    Rgb emission{0.0f};         // kTriangle: factor * strength (texture applied per sample)
    bool double_sided = false;  // kTriangle
    bool textured = false;      // kTriangle: has an emissive texture
    Rgb intensity{0.0f};        // point/spot: colour * candela; directional: colour * lux
    Vec3f position, direction;  // punctual
    float range = 0;
    float cos_inner = 1, cos_outer = 0;
};

struct LightSample {
    Rgb li{0.0f};    // incident radiance (or irradiance for delta lights)
    Vec3f wi;        // towards the light
    float dist = 0;  // to the light point (infinite lights: kInfinity)
    float pdf = 0;   // solid angle, including the light selection; delta: pmf only
    bool delta = false;
    bool photons = false;  // the light shoots photons (every light but the environment)
};

// KHR_lights_punctual's smooth cut-off at `range` (0: none), at squared distance dist2.
inline float range_attenuation(float range, float dist2) {
    if (range <= 0) return 1;
    float r = dist2 / (range * range);
    float w = clamp(1 - r * r, 0.0f, 1.0f);
    return w * w;
}

// Where a photon leaves a light: its first ray and the flux it carries (for one photon of one:
// the photon pass divides by how many it shoots). `range` is a punctual light's (0: none).
struct PhotonStart {
    Ray ray;
    Rgb flux{0.0f};
    float range = 0;
};

// A sphere around geometry that can turn a photon onto a caustic path: a material with a smooth
// or sharp lobe somewhere (RenderScene::turns_photons). A caustic photon's first hit is on one, so
// photons are aimed at these spheres (Jensen's projection maps, with bounding cones), and none is
// shot where it could only land on a rough surface first and be lost.
struct CausticCaster {
    Vec3f center;
    float radius = 0;
};

struct Camera {
    Mat4 to_world;
    float tan_half_fov = 0.35f;
    float aspect = 1;
    bool orthographic = false;
    float ymag = 1;  // orthographic: half the view's height
};

struct ShadingPoint {
    Bsdf bsdf{BsdfParams{}};
    Frame frame;
    Rgb emission{0.0f};
    bool has_volume = false;  // a refracting volume with attenuation
    Rgb sigma_a{0.0f};        // absorption coefficient of that volume
};

class RenderScene {
  public:
    static Result<std::unique_ptr<RenderScene>> build(const SceneDesc& desc,
                                                      const SceneOptions& options);
    ~RenderScene();

    // Closest hit along the ray, skipping culled back faces and alpha-masked or blended-through
    // texels. False if it escapes.
    bool intersect(const Ray& ray, SurfaceHit* hit) const;
    // True if anything that intersect() would stop at lies on the ray before tmax.
    bool occluded(const Ray& ray) const;

    // Material at a hit, seen from direction wo (world, away from the surface).
    ShadingPoint shade(const SurfaceHit& hit, const Vec3f& wo) const;
    // Light emitted from a hit towards wo.
    Rgb emitted(const SurfaceHit& hit, const Vec3f& wo) const;
    Rgb environment(const Vec3f& dir) const;

    // Picks a light in proportion to its power and samples a direction to it from p.
    bool sample_light(const Vec3f& p, float u_select, Vec2f u, LightSample* out) const;
    // Density (solid angle, with selection) that sample_light gives a ray from p that hits the
    // emissive triangle of `hit`, or escapes to the environment in `dir`.
    float light_pdf_hit(const Vec3f& p, const SurfaceHit& hit) const;
    float light_pdf_environment(const Vec3f& dir) const;
    // A photon from a light (every light but the environment), with its first ray, aimed at the
    // caustic casters: the direction is drawn within the cones that bound them as seen from the
    // light's point (uniformly, a cone chosen by its solid angle; the flux divides by that
    // density), or as the light emits where no cone helps (the point lies inside a caster's
    // sphere, or the cones cover more than the emission would). A light is chosen in proportion to
    // its power times the share of it that the cones take (at least kMinAimShare of the largest
    // light's share). False if the
    // sample carries nothing or misses every cone's front.
    bool sample_photon(float u_select, Vec2f u_pos, Vec2f u_dir, PhotonStart* out) const;
    // How many times denser caustic photons fall than they would shot without aiming (>= 1): the
    // automatic photon radius shrinks by its square root.
    float photon_density_gain() const { return photon_gain_; }
    const std::vector<CausticCaster>& caustic_casters() const { return casters_; }
    // The most casters aimed at: more are merged, in groups of neighbours, into this many.
    static constexpr int kMaxCasters = 64;
    // The least share of a light's power photons are chosen by, as a part of the largest share
    // (its cones, seen from its centre, may miss casters that other points of it see).
    static constexpr float kMinAimShare = 0.02f;
    // Whether a material can turn a photon onto a caustic path somewhere on it (a lobe that may
    // be smooth or sharp at some texel: roughness, or a clear coat's, that may fall below
    // Bsdf's sharp limit).
    static bool turns_photons(const MaterialDesc& mat);
    // Whether the light a BSDF ray found at `hit` is one that photons leave (a triangle light).
    bool emits_photons(const SurfaceHit& hit) const {
        return meshes_[size_t(hit.mesh)].light_offset >= 0;
    }
    float scene_radius() const { return scene_radius_; }

    const Camera& camera() const { return camera_; }
    // Triangles in the world (each instance counted) and triangles stored (each mesh once).
    size_t instance_count() const { return instances_.size(); }
    size_t stored_triangle_count() const;
    Ray camera_ray(float px, float py, int width, int height) const;
    size_t triangle_count() const;
    size_t light_count() const { return lights_.size(); }
    bool has_environment() const { return env_index_ >= 0; }

  private:
    RenderScene() = default;
    // Adds the mesh of `inst` to meshes_ and to Embree's `target` scene as geometry `id`: in world
    // space, or in its own space (object_space) for instances to place. Returns the mesh's index,
    // or -1 if it has nothing to show.
    Result<int> add_mesh(const SceneDesc& desc, const MeshInstance& inst, RTCScene target,
                         unsigned id, bool object_space);
    // Places object-space mesh `mesh` (Embree scene `own`) in the world by the transform.
    Status add_instance(int mesh, RTCScene own, const Mat4& to_world);
    // Whether meshes drawn several times become Embree instances (SceneOptions::instancing): not
    // emitters, whose triangles are lights in world space.
    bool emits_light(const MaterialDesc& mat) const;
    // Per instance of `flat`: whether it becomes an Embree instance.
    std::vector<char> instanced_of(const SceneDesc& desc, const FlatScene& flat,
                                   const SceneOptions& options) const;
    // The world bounding box that building `flat` gives (bounds_ at that time).
    static Bounds3f world_box(const SceneDesc& desc, const FlatScene& flat,
                              const std::vector<char>& instanced);
    int material_of(const MeshDesc& mesh) const;
    Status choose_camera(const SceneDesc& desc, const FlatScene& flat, const SceneOptions& options);
    void build_lights(const SceneDesc& desc, const FlatScene& flat);
    // The casters' spheres, from every mesh and instance whose material turns photons.
    void build_casters();
    // The share of light `l`'s photons (as it emits them) that start within the casters' cones,
    // seen from its centre; 1 where it is not aimed.
    float aim_share(const Light& l) const;
    // Whether a ray stops at a hit on an alpha-tested mesh (mesh, prim and barycentrics set; fills
    // the hit's texture coordinates and colour): not at a cut-out texel or at a blended surface
    // that the ray's hash lets through.
    bool passes_alpha(const Ray& ray, const RenderMesh& m, SurfaceHit* hit) const;
    static bool is_volume(const MaterialDesc& mat);
    // Embree's filter for meshes whose hits may not count: culled back faces, alpha tests.
    static void embree_filter(const RTCFilterFunctionNArguments* args);
    static Vec4f mesh_color(const RenderMesh& m, int prim, float b1, float b2);
    static float blend_uniform(const Ray& ray, const SurfaceHit& hit);
    void fill_hit(const Ray& ray, int mesh, int prim, int instance, SurfaceHit* hit) const;
    // The mesh and instance an Embree hit names (geomID, instID[0]).
    void resolve_geometry(unsigned geom_id, unsigned inst_id, int* mesh, int* instance) const;
    // A direction of the hit mesh's space (object space for an instance) in world space.
    Vec3f vector_to_world(const SurfaceHit& hit, const Vec3f& v) const;
    // The bitangent sign of the hit triangle's first vertex tangent, in world space.
    float tangent_sign(const RenderMesh& m, const SurfaceHit& hit) const;
    float material_alpha(const MaterialDesc& m, const SurfaceHit& hit) const;
    Vec2f mesh_uv(const std::vector<Vec2f>& uv, const RenderMesh& m, int prim, float b1,
                  float b2) const;
    Vec3f triangle_dpdu(const RenderMesh& m, int prim) const;
    // ns bent by a tangent-space normal map.
    Vec3f perturbed_normal(const TextureRef& map, float scale, const RenderMesh& m,
                           const SurfaceHit& hit, const Vec3f& tangent, const Vec3f& ns) const;
    // The emission of triangle light `l` at barycentrics b, leaving at cos_l to its normal (false
    // where a cut-out texel emits nothing).
    bool triangle_emission(const Light& l, Vec2f b, float cos_l, Rgb* out) const;
    // The share of emission that passes the material's clear coat at this angle (1 without one).
    float coat_on_emission(const MaterialDesc& mat, const SurfaceHit& hit, float cos_theta) const;

    RTCDevice device_ = nullptr;
    RTCScene rtc_scene_ = nullptr;
    std::vector<RTCScene> prototype_scenes_;  // one per object-space mesh
    std::vector<RenderMesh> meshes_;
    std::vector<RenderInstance> instances_;  // Embree geometry IDs instance_base_ + index
    std::vector<Bounds3f> object_bounds_;    // per mesh (object-space ones only)
    unsigned instance_base_ = 0;
    std::vector<MaterialDesc> materials_;
    std::vector<TextureDesc> textures_;

    std::vector<Light> lights_;
    Distribution1D light_distribution_;
    Distribution1D photon_distribution_;  // power times aim share, the environment's 0
    std::vector<CausticCaster> casters_;
    float photon_gain_ = 1;
    int env_index_ = -1;
    Rgb env_color_{0.0f};
    int env_texture_ = -1;
    float env_intensity_ = 1;
    Distribution2D env_distribution_;

    Bounds3f bounds_;
    float scene_radius_ = 1;
    Vec3f scene_center_;
    Camera camera_;
};

}  // namespace yafrid
