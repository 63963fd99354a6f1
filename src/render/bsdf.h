// The surface scattering model: glTF 2.0's metallic-roughness material as its specification's
// Appendix B defines it, with the ratified extensions that change the BSDF:
//
//   material   = mix(dielectric, metal, metallic)
//   metal      = specular_brdf * (baseColor + (1 - baseColor) (1 - |V.H|)^5)
//   dielectric = (1 - w max(F)) base + w F specular_brdf           (KHR_materials_specular: w, F0)
//   base       = mix(diffuse_brdf(baseColor), specular_btdf * baseColor, transmission)
//   F          = F0 + (1 - F0) (1 - |V.H|)^5,  F0 = min(((ior - 1) / (ior + 1))^2 specularColor, 1)
//   sheened    = sheenColor D_charlie V_sheen + material (1 - max(sheenColor) E)   (E: min of
//                the sheen's directional albedo at V and at L; KHR_materials_sheen)
//   coated     = mix(sheened, clearcoat specular_brdf, clearcoat Fc(Nc.V))
//
// specular_brdf is GGX with the separable Smith masking-shadowing G1(L) G1(V), as the spec says.
// The one departure: a transmissive surface takes the shape of the exact dielectric Fresnel
// equations instead of Schlick's (1 - |V.H|)^5, scaled to the same F0, because Schlick's form has
// no total internal reflection inside a volume; for a white specular colour it is the exact
// Fresnel reflectance. Pure configurations are the classic BSDFs: Lambertian (specular 0), rough
// conductor (metallic 1), smooth and rough glass (transmission 1).
//
// The specification's dielectric is not energy conserving: at grazing views a white base under
// its layer reflects more than it receives (1.17 at roughness 0.25 and 75 degrees; docs/gltf.md
// has the table). We keep the specification's values, so images match other glTF renderers.
//
// Everything is in the local shading frame: the normal is +z. Directions point away from the
// surface. eval() returns f(wo, wi) without the cosine.
#pragma once

#include <optional>

#include "core/vecmath.h"

namespace yafrid {

// Below this alpha (roughness 0.1) a microfacet lobe is sharp: what it reflects of a small light
// onto other surfaces is a caustic, which the photon map carries when there is one. Path tracing
// finds those paths only by hitting the light's small mirror image from a diffuse surface, and
// they are the fireflies of near-mirror metal (bench/RESULTS.md, issue 12).
constexpr float kSharpAlpha = 0.01f;

// GGX / Trowbridge-Reitz microfacet distribution (isotropic), with visible-normal sampling.
class GgxDistribution {
  public:
    explicit GgxDistribution(float alpha) : alpha_(std::max(alpha, 1e-4f)) {}
    float alpha() const { return alpha_; }
    // Treat as a perfect mirror / refractor below this roughness.
    bool effectively_smooth() const { return alpha_ < 1e-3f; }
    float d(const Vec3f& wm) const;
    float lambda(const Vec3f& w) const;
    float g1(const Vec3f& w) const { return 1 / (1 + lambda(w)); }
    float g(const Vec3f& wo, const Vec3f& wi) const { return 1 / (1 + lambda(wo) + lambda(wi)); }
    // Density of visible normals from direction w.
    float d_visible(const Vec3f& w, const Vec3f& wm) const;
    // Samples a visible normal (Heitz 2018), w in the upper hemisphere.
    Vec3f sample_wm(const Vec3f& w, Vec2f u) const;

  private:
    float alpha_;
};

// Unpolarised Fresnel reflectance of a dielectric interface; eta = n_transmitted / n_incident,
// cos_i may be negative (then the ray arrives from the other side).
float fresnel_dielectric(float cos_i, float eta);
inline Rgb fresnel_schlick(const Rgb& f0, float cos_theta) {
    float m = clamp(1 - cos_theta, 0.0f, 1.0f);
    float m5 = (m * m) * (m * m) * m;
    return f0 + (Rgb(1.0f) - f0) * m5;
}
// Refracts wi about n (same side as wi) with relative eta; false on total internal reflection.
bool refract(const Vec3f& wi, Vec3f n, float eta, Vec3f* wt);

struct BsdfParams {
    Rgb base_color{0.8f};
    float metallic = 0;
    float roughness = 0.5f;    // perceptual; alpha = roughness^2
    float specular = 1;        // weight of the dielectric specular layer
    Rgb specular_color{1.0f};  // tint of the layer's F0 (KHR_materials_specular)
    float transmission = 0;
    float ior = 1.5f;
    bool thin_walled = true;
    float clearcoat = 0;              // KHR_materials_clearcoat: weight of the coat
    float clearcoat_roughness = 0;    // perceptual
    Vec3f clearcoat_normal{0, 0, 1};  // in the local shading frame (unit, z > 0)
    Rgb sheen_color{0.0f};            // KHR_materials_sheen (black: no sheen)
    float sheen_roughness = 0;        // perceptual; the Charlie distribution's alpha is its square
};

// The Charlie sheen lobe of the extension (Estevez and Kulla 2017) for a white sheen colour:
// D(wm) V(wo, wi) without the cosine, and its directional albedo E(cos), which the extension uses
// to scale the material under the sheen. E comes from a table integrated once (deterministically)
// over cos and roughness, read bilinearly.
float sheen_lobe(float roughness, const Vec3f& wo, const Vec3f& wi);
float sheen_albedo(float roughness, float cos_theta);

struct BsdfSample {
    Vec3f wi;
    Rgb f;          // f(wo, wi), without the cosine
    float pdf = 0;  // solid-angle density; for delta lobes, the lobe's discrete probability
    bool delta = false;
    bool transmission = false;
    float eta = 1;  // relative index of refraction crossed (transmission into a volume), else 1
};

class Bsdf {
  public:
    explicit Bsdf(const BsdfParams& params);

    Rgb eval(const Vec3f& wo, const Vec3f& wi) const;
    float pdf(const Vec3f& wo, const Vec3f& wi) const;
    // u_lobe picks the lobe, u the direction.
    std::optional<BsdfSample> sample(const Vec3f& wo, float u_lobe, Vec2f u) const;
    // True if the BSDF has a non-delta part that light sampling can reach.
    bool has_non_delta() const;
    // True if all the BSDF's light goes into delta or sharp lobes (roughness below 0.1): mirrors,
    // glass, near-mirror metal and glass, with no diffuse base, sheen or rough coat. Photons pass
    // through such a surface instead of being kept on it, and a path through it stays a caustic
    // path.
    bool is_sharp() const { return sharp_; }
    // Relative index of refraction across the surface seen from wo (1 for thin or opaque).
    const BsdfParams& params() const { return p_; }

    // The dielectric layer's Fresnel reflectance at cos_h = wo . wm (negative inside a volume),
    // before the specular weight.
    Rgb layer_fresnel(float cos_h) const;
    // The share of light that passes the clear coat on its way out towards wo, 1 without a coat.
    float coat_transmittance(const Vec3f& wo) const;
    // The factor on the material under the sheen for these directions, 1 without sheen.
    float sheen_scaling(const Vec3f& wo, const Vec3f& wi) const;

  private:
    struct LobeWeights {
        // Selection probabilities, sum 1.
        float diffuse = 0, metal = 0, dielectric = 0, coat = 0, sheen = 0;
    };
    LobeWeights lobe_weights(const Vec3f& wo) const;
    // Probability of choosing reflection (vs transmission) in the dielectric lobe, given the
    // layer's reflectance.
    float reflect_probability(float layer_reflectance) const;
    float eta_seen_from(const Vec3f& wo) const;
    // The coat's own lobe, f and pdf (without the lobe choice), for wo and wi both above it.
    Rgb coat_eval(const Vec3f& wo, const Vec3f& wi) const;
    float coat_pdf(const Vec3f& wo, const Vec3f& wi) const;
    // The material under the coat.
    Rgb base_eval(const Vec3f& wo, const Vec3f& wi) const;
    float base_pdf(const Vec3f& wo, const Vec3f& wi, const LobeWeights& lw) const;

    BsdfParams p_;
    GgxDistribution dist_;
    GgxDistribution coat_dist_;
    Frame coat_frame_;
    float f0_ = 0.04f;  // ((ior - 1) / (ior + 1))^2
    bool smooth_;
    bool coat_smooth_;
    bool sharp_ = false;
    float sheen_max_ = 0;  // max component of the sheen colour
};

}  // namespace yafrid
