// The metallic-roughness BSDF: lobes, evaluation, densities and sampling.
#include "render/bsdf.h"

#include <array>

#include "core/detmath.h"
#include "render/sampling.h"

namespace yafrid {

namespace {

inline bool same_hemisphere(const Vec3f& a, const Vec3f& b) { return a.z * b.z > 0; }
inline float sqr(float v) { return v * v; }
inline Vec3f face_up(const Vec3f& v) { return v.z < 0 ? -v : v; }

}  // namespace

// GgxDistribution Methods

float GgxDistribution::d(const Vec3f& wm) const {
    float cos2 = wm.z * wm.z;
    if (cos2 <= 0) return 0;
    float a2 = alpha_ * alpha_;
    // 1 / (pi a2 cos^4 (1 + tan^2 / a2)^2), written so that cos^4 cannot underflow while
    // tan^4 overflows (0 * inf = NaN) for normals near the horizon.
    float t = a2 * cos2 + std::max(1 - cos2, 0.0f);
    return a2 / (kPi * t * t);
}

float GgxDistribution::lambda(const Vec3f& w) const {
    float cos2 = w.z * w.z;
    if (cos2 <= 0) return kInfinity;
    float tan2 = std::max(1 - cos2, 0.0f) / cos2;
    return (std::sqrt(1 + alpha_ * alpha_ * tan2) - 1) / 2;
}

float GgxDistribution::d_visible(const Vec3f& w, const Vec3f& wm) const {
    float cos_w = std::abs(w.z);
    if (cos_w == 0) return 0;
    return g1(w) / cos_w * d(wm) * std::abs(dot(w, wm));
}

Vec3f GgxDistribution::sample_wm(const Vec3f& w, Vec2f u) const {
    // Heitz 2018, "Sampling the GGX Distribution of Visible Normals".
    Vec3f wh = normalize(Vec3f(alpha_ * w.x, alpha_ * w.y, w.z));
    if (wh.z < 0) wh = -wh;
    Vec3f t1 = wh.z < 0.99999f ? normalize(cross(Vec3f(0, 0, 1), wh)) : Vec3f(1, 0, 0);
    Vec3f t2 = cross(wh, t1);
    float r = std::sqrt(u.x), phi = 2 * kPi * u.y;
    float sin_phi, cos_phi;
    det::sincos(phi, &sin_phi, &cos_phi);
    float px = r * cos_phi, py = r * sin_phi;
    float h = safe_sqrt(1 - px * px);
    float s = (1 + wh.z) / 2;
    py = (1 - s) * h + s * py;
    float pz = safe_sqrt(1 - px * px - py * py);
    Vec3f nh = px * t1 + py * t2 + pz * wh;
    return normalize(Vec3f(alpha_ * nh.x, alpha_ * nh.y, std::max(1e-6f, nh.z)));
}

float fresnel_dielectric(float cos_i, float eta) {
    cos_i = clamp(cos_i, -1.0f, 1.0f);
    if (cos_i < 0) {
        eta = 1 / eta;
        cos_i = -cos_i;
    }
    float sin2_i = 1 - cos_i * cos_i;
    float sin2_t = sin2_i / (eta * eta);
    if (sin2_t >= 1) return 1;
    float cos_t = safe_sqrt(1 - sin2_t);
    float r_parl = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    float r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    return (r_parl * r_parl + r_perp * r_perp) / 2;
}

bool refract(const Vec3f& wi, Vec3f n, float eta, Vec3f* wt) {
    float cos_i = dot(n, wi);
    if (cos_i < 0) {
        eta = 1 / eta;
        cos_i = -cos_i;
        n = -n;
    }
    float sin2_i = std::max(0.0f, 1 - cos_i * cos_i);
    float sin2_t = sin2_i / (eta * eta);
    if (sin2_t >= 1) return false;
    float cos_t = safe_sqrt(1 - sin2_t);
    *wt = -wi / eta + (cos_i / eta - cos_t) * n;
    return true;
}

// Bsdf Methods

namespace {

// Schlick's (1 - |cos|)^5.
inline float schlick_weight(float cos_theta) {
    float m = clamp(1 - std::abs(cos_theta), 0.0f, 1.0f);
    return (m * m) * (m * m) * m;
}

// The clear coat's Fresnel term: a fixed ior of 1.5 (F0 = 0.04), at N.V as the extension says.
inline float coat_fresnel(float cos_theta) { return 0.04f + 0.96f * schlick_weight(cos_theta); }

// GGX with the separable Smith term, without the Fresnel factor: D G1(wo) G1(wi) / (4 cos cos).
inline float microfacet(const GgxDistribution& dist, const Vec3f& wm, const Vec3f& wo,
                        const Vec3f& wi) {
    return dist.d(wm) * dist.g1(wo) * dist.g1(wi) / (4 * std::abs(wo.z) * std::abs(wi.z));
}

// Estevez and Kulla's fit of the Charlie distribution's Lambda, as KHR_materials_sheen gives it.
float charlie_l(float x, float alpha) {
    const float t = (1 - alpha) * (1 - alpha);
    const float a = 21.5473f + (25.3245f - 21.5473f) * t;
    const float b = 3.82987f + (3.32435f - 3.82987f) * t;
    const float c = 0.19823f + (0.16801f - 0.19823f) * t;
    const float d = -1.97760f + (-1.27393f + 1.97760f) * t;
    const float e = -4.32054f + (-4.85967f + 4.32054f) * t;
    return a / (1 + b * det::pow(std::max(x, 1e-6f), c)) + d * x + e;
}
float charlie_lambda(float cos_theta, float alpha) {
    const float x = std::abs(cos_theta);
    if (x < 0.5f) return det::exp(charlie_l(x, alpha));
    return det::exp(2 * charlie_l(0.5f, alpha) - charlie_l(1 - x, alpha));
}
float sheen_alpha(float roughness) { return std::max(sqr(clamp(roughness, 0.0f, 1.0f)), 1e-3f); }

// E(cos, roughness) on a grid: kSheenMu cosines (cell centres of [0, 1]) by kSheenRough
// roughnesses (0 to 1), each integrated over the hemisphere by the midpoint rule.
constexpr int kSheenMu = 48, kSheenRough = 24;
const std::array<float, kSheenMu * kSheenRough>& sheen_table() {
    static const std::array<float, kSheenMu* kSheenRough> table = [] {
        std::array<float, kSheenMu * kSheenRough> t{};
        constexpr int kTheta = 48, kPhi = 24;  // phi over [0, pi]: the lobe is symmetric
        for (int r = 0; r < kSheenRough; ++r) {
            const float roughness = float(r) / (kSheenRough - 1);
            for (int i = 0; i < kSheenMu; ++i) {
                const float mu = (i + 0.5f) / kSheenMu;
                const Vec3f wo(safe_sqrt(1 - mu * mu), 0, mu);
                double sum = 0;
                for (int a = 0; a < kTheta; ++a) {
                    const float ci = (a + 0.5f) / kTheta, si = safe_sqrt(1 - ci * ci);
                    for (int b = 0; b < kPhi; ++b) {
                        float sp, cp;
                        det::sincos(kPi * (b + 0.5f) / kPhi, &sp, &cp);
                        sum += sheen_lobe(roughness, wo, Vec3f(si * cp, si * sp, ci)) * ci;
                    }
                }
                t[size_t(r * kSheenMu + i)] =
                    float(sum * (1.0 / kTheta) * (2 * kPi / (2 * kPhi)) * 2);
            }
        }
        return t;
    }();
    return table;
}

}  // namespace

float sheen_lobe(float roughness, const Vec3f& wo, const Vec3f& wi) {
    if (wo.z <= 0 || wi.z <= 0) return 0;
    const float alpha = sheen_alpha(roughness);
    Vec3f sum = wo + wi;
    if (!(dot(sum, sum) > 0)) return 0;
    const Vec3f wm = normalize(sum);
    const float sin2 = std::max(0.0f, 1 - wm.z * wm.z);
    if (sin2 <= 0) return 0;
    const float d = (2 + 1 / alpha) * det::pow(sin2, 0.5f / alpha) / (2 * kPi);
    const float v =
        1 / ((1 + charlie_lambda(wo.z, alpha) + charlie_lambda(wi.z, alpha)) * 4 * wo.z * wi.z);
    return d * v;
}

float sheen_albedo(float roughness, float cos_theta) {
    const auto& table = sheen_table();
    const float x = clamp(std::abs(cos_theta) * kSheenMu - 0.5f, 0.0f, float(kSheenMu - 1));
    const float y = clamp(roughness, 0.0f, 1.0f) * (kSheenRough - 1);
    const int x0 = std::min(int(x), kSheenMu - 2), y0 = std::min(int(y), kSheenRough - 2);
    const float fx = x - x0, fy = y - y0;
    auto at = [&](int i, int r) { return table[size_t(r * kSheenMu + i)]; };
    return (at(x0, y0) * (1 - fx) + at(x0 + 1, y0) * fx) * (1 - fy) +
           (at(x0, y0 + 1) * (1 - fx) + at(x0 + 1, y0 + 1) * fx) * fy;
}

Bsdf::Bsdf(const BsdfParams& params)
    : p_(params),
      dist_(sqr(clamp(params.roughness, 0.0f, 1.0f))),
      coat_dist_(sqr(clamp(params.clearcoat_roughness, 0.0f, 1.0f))),
      smooth_(false),
      coat_smooth_(false) {
    p_.metallic = clamp(p_.metallic, 0.0f, 1.0f);
    p_.specular = clamp(p_.specular, 0.0f, 1.0f);
    p_.transmission = clamp(p_.transmission, 0.0f, 1.0f);
    p_.clearcoat = clamp(p_.clearcoat, 0.0f, 1.0f);
    for (int c = 0; c < 3; ++c) {
        if (!(p_.specular_color[c] >= 0)) p_.specular_color[c] = 0;  // also NaN
    }
    if (!(p_.ior > 0)) p_.ior = 1.5f;
    f0_ = sqr((p_.ior - 1) / (p_.ior + 1));
    smooth_ = dist_.effectively_smooth();
    coat_smooth_ = coat_dist_.effectively_smooth();
    if (p_.clearcoat > 0) {
        Vec3f nc = p_.clearcoat_normal;
        if (!is_finite(nc) || !(nc.z > 0)) nc = Vec3f(0, 0, 1);
        p_.clearcoat_normal = normalize(nc);
        coat_frame_ = Frame(p_.clearcoat_normal);
    } else {
        // No coat: its normal and frame are never used (every use is behind clearcoat > 0).
        p_.clearcoat_normal = Vec3f(0, 0, 1);
        coat_frame_.s = Vec3f(1, 0, 0);
        coat_frame_.t = Vec3f(0, 1, 0);
        coat_frame_.n = Vec3f(0, 0, 1);
    }
    for (int c = 0; c < 3; ++c) {
        if (!(p_.sheen_color[c] >= 0)) p_.sheen_color[c] = 0;
        p_.sheen_color[c] = std::min(p_.sheen_color[c], 1.0f);
    }
    sheen_max_ = max_component(p_.sheen_color);
    sharp_ = dist_.alpha() < kSharpAlpha && (p_.metallic >= 1 || p_.transmission >= 1) &&
             (p_.clearcoat <= 0 || coat_dist_.alpha() < kSharpAlpha) && sheen_max_ <= 0;
}

float Bsdf::sheen_scaling(const Vec3f& wo, const Vec3f& wi) const {
    if (sheen_max_ <= 0 || wo.z <= 0) return 1;
    float scale = 1 - sheen_max_ * sheen_albedo(p_.sheen_roughness, wo.z);
    if (wi.z > 0) scale = std::min(scale, 1 - sheen_max_ * sheen_albedo(p_.sheen_roughness, wi.z));
    return scale;
}

Rgb Bsdf::layer_fresnel(float cos_h) const {
    Rgb f0 = min(p_.specular_color * f0_, Rgb(1.0f));
    float shape;
    if (p_.transmission > 0) {
        // The exact equations' shape (with total internal reflection), scaled to F0.
        float exact = fresnel_dielectric(p_.thin_walled ? std::abs(cos_h) : cos_h, p_.ior);
        shape = f0_ < 1 ? clamp((exact - f0_) / (1 - f0_), 0.0f, 1.0f) : 1.0f;
    } else {
        shape = schlick_weight(cos_h);
    }
    return f0 + (Rgb(1.0f) - f0) * shape;
}

float Bsdf::coat_transmittance(const Vec3f& wo) const {
    if (p_.clearcoat <= 0 || wo.z <= 0) return 1;
    return 1 - p_.clearcoat * coat_fresnel(std::max(dot(wo, p_.clearcoat_normal), 0.0f));
}

float Bsdf::eta_seen_from(const Vec3f& wo) const {
    if (p_.thin_walled) return 1;
    return wo.z > 0 ? p_.ior : 1 / p_.ior;
}

Bsdf::LobeWeights Bsdf::lobe_weights(const Vec3f& wo) const {
    // Lobe choice only needs a consistent function of wo: the layer's reflectance at wm = n.
    float f_o = p_.specular > 0 ? p_.specular * max_component(layer_fresnel(wo.z)) : 0.0f;
    LobeWeights w;
    w.metal = p_.metallic;
    w.dielectric = (1 - p_.metallic) * (f_o + p_.transmission * (1 - f_o));
    // Inside a volume (wo below the surface) there is no diffuse base to scatter from.
    w.diffuse = wo.z > 0 ? (1 - p_.metallic) * (1 - p_.transmission) * (1 - f_o) : 0;
    if (sheen_max_ > 0 && wo.z > 0) {
        float e = sheen_max_ * sheen_albedo(p_.sheen_roughness, wo.z);
        w.metal *= 1 - e;
        w.dielectric *= 1 - e;
        w.diffuse *= 1 - e;
        w.sheen = e;
    }
    if (p_.clearcoat > 0 && wo.z > 0) {
        float through = coat_transmittance(wo);
        w.metal *= through;
        w.dielectric *= through;
        w.diffuse *= through;
        w.sheen *= through;
        w.coat = dot(wo, p_.clearcoat_normal) > 0 ? 1 - through : 0;
    }
    float total = w.metal + w.dielectric + w.diffuse + w.coat + w.sheen;
    if (total <= 0) return LobeWeights{1, 0, 0, 0, 0};
    w.metal /= total;
    w.dielectric /= total;
    w.diffuse /= total;
    w.coat /= total;
    w.sheen /= total;
    return w;
}

float Bsdf::reflect_probability(float layer_reflectance) const {
    if (p_.transmission <= 0) return 1;
    float r = layer_reflectance;
    float t = (1 - r) * p_.transmission;
    return r + t > 0 ? r / (r + t) : 1;
}

bool Bsdf::has_non_delta() const {
    return !smooth_ || (p_.metallic < 1 && p_.transmission < 1) ||
           (p_.clearcoat > 0 && !coat_smooth_) || sheen_max_ > 0;
}

Rgb Bsdf::coat_eval(const Vec3f& wo, const Vec3f& wi) const {
    if (coat_smooth_) return Rgb(0.0f);
    Vec3f lo = coat_frame_.to_local(wo), li = coat_frame_.to_local(wi);
    if (lo.z <= 0 || li.z <= 0) return Rgb(0.0f);
    Vec3f wm = normalize(lo + li);
    return Rgb(p_.clearcoat * coat_fresnel(lo.z) * microfacet(coat_dist_, wm, lo, li));
}

float Bsdf::coat_pdf(const Vec3f& wo, const Vec3f& wi) const {
    if (coat_smooth_) return 0;
    Vec3f lo = coat_frame_.to_local(wo), li = coat_frame_.to_local(wi);
    if (lo.z <= 0 || li.z <= 0) return 0;
    Vec3f wm = normalize(lo + li);
    return coat_dist_.d_visible(lo, wm) / (4 * std::abs(dot(lo, wm)));
}

Rgb Bsdf::eval(const Vec3f& wo, const Vec3f& wi) const {
    Rgb f = base_eval(wo, wi);
    if (sheen_max_ > 0 && wo.z > 0) {
        f *= sheen_scaling(wo, wi);
        if (wi.z > 0) f += p_.sheen_color * sheen_lobe(p_.sheen_roughness, wo, wi);
    }
    if (p_.clearcoat > 0 && wo.z > 0) {
        f *= coat_transmittance(wo);
        if (wi.z > 0) f += coat_eval(wo, wi);
    }
    return f;
}

Rgb Bsdf::base_eval(const Vec3f& wo, const Vec3f& wi) const {
    float cos_o = std::abs(wo.z), cos_i = std::abs(wi.z);
    if (cos_o == 0 || cos_i == 0) return Rgb(0.0f);
    Rgb f(0.0f);
    if (same_hemisphere(wo, wi)) {
        Vec3f sum = wo + wi;
        bool has_wm = dot(sum, sum) > 0;
        Vec3f wm = has_wm ? face_up(normalize(sum)) : Vec3f(0, 0, 1);
        Rgb fresnel = p_.specular > 0 ? layer_fresnel(dot(wo, wm)) : Rgb(0.0f);
        if (!smooth_ && has_wm && (p_.metallic > 0 || p_.specular > 0)) {
            float dg = microfacet(dist_, wm, wo, wi);
            if (p_.metallic > 0) {
                f += p_.metallic * fresnel_schlick(p_.base_color, std::abs(dot(wo, wm))) * dg;
            }
            if (p_.specular > 0 && p_.metallic < 1) {
                f += fresnel * ((1 - p_.metallic) * p_.specular * dg);
            }
        }
        if (wo.z > 0 && p_.transmission < 1 && p_.metallic < 1) {
            // fresnel_mix: the base gets what the layer does not reflect at this half vector.
            float layer = p_.specular * max_component(fresnel);
            f += p_.base_color * ((1 - p_.metallic) * (1 - p_.transmission) * (1 - layer) * kInvPi);
        }
        return f;
    }
    // Transmission.
    if (smooth_ || p_.transmission <= 0 || p_.metallic >= 1) return f;
    if (p_.thin_walled) {
        // The specification's thin-walled BTDF: the reflection lobe about the mirrored wi.
        Vec3f wi_r(wi.x, wi.y, -wi.z);
        Vec3f sum = wo + wi_r;
        if (dot(sum, sum) == 0) return f;
        Vec3f wm = face_up(normalize(sum));
        float layer = p_.specular * max_component(layer_fresnel(dot(wo, wm)));
        float t = (1 - layer) * p_.transmission;
        return p_.base_color * ((1 - p_.metallic) * t * microfacet(dist_, wm, wo, wi));
    }
    float etap = eta_seen_from(wo);
    Vec3f wm = wi * etap + wo;
    if (dot(wm, wm) == 0) return f;
    wm = face_up(normalize(wm));
    // Microfacets that face away from either direction carry no light.
    if (dot(wm, wi) * wi.z < 0 || dot(wm, wo) * wo.z < 0) return f;
    float layer = p_.specular * max_component(layer_fresnel(dot(wo, wm)));
    float t = (1 - layer) * p_.transmission;
    float denom = sqr(dot(wi, wm) + dot(wo, wm) / etap);
    float ft = t * dist_.d(wm) * dist_.g1(wo) * dist_.g1(wi) *
               std::abs(dot(wi, wm) * dot(wo, wm) / (wi.z * wo.z * denom));
    ft /= etap * etap;  // radiance is compressed entering a denser medium
    return p_.base_color * ((1 - p_.metallic) * ft);
}

float Bsdf::pdf(const Vec3f& wo, const Vec3f& wi) const {
    if (wo.z == 0 || wi.z == 0) return 0;
    LobeWeights lw = lobe_weights(wo);
    float pdf = base_pdf(wo, wi, lw);
    if (lw.coat > 0 && wi.z > 0) pdf += lw.coat * coat_pdf(wo, wi);
    if (lw.sheen > 0 && wi.z > 0) pdf += lw.sheen * wi.z * kInvPi;
    return pdf;
}

float Bsdf::base_pdf(const Vec3f& wo, const Vec3f& wi, const LobeWeights& lw) const {
    float pdf = 0;
    if (same_hemisphere(wo, wi)) {
        Vec3f sum = wo + wi;
        if (!smooth_ && (lw.metal > 0 || lw.dielectric > 0) && dot(sum, sum) > 0) {
            Vec3f wm = face_up(normalize(sum));
            float reflect_pdf = dist_.d_visible(wo, wm) / (4 * std::abs(dot(wo, wm)));
            pdf += lw.metal * reflect_pdf;
            if (lw.dielectric > 0) {
                float layer = p_.specular * max_component(layer_fresnel(dot(wo, wm)));
                pdf += lw.dielectric * reflect_probability(layer) * reflect_pdf;
            }
        }
        if (wo.z > 0) pdf += lw.diffuse * (std::max(wi.z, 0.0f) * kInvPi);
        return pdf;
    }
    if (smooth_ || lw.dielectric <= 0 || p_.transmission <= 0) return 0;
    if (p_.thin_walled) {
        Vec3f wi_r(wi.x, wi.y, -wi.z);
        Vec3f sum = wo + wi_r;
        if (dot(sum, sum) == 0) return 0;
        Vec3f wm = face_up(normalize(sum));
        float layer = p_.specular * max_component(layer_fresnel(dot(wo, wm)));
        float reflect_pdf = dist_.d_visible(wo, wm) / (4 * std::abs(dot(wo, wm)));
        return lw.dielectric * (1 - reflect_probability(layer)) * reflect_pdf;
    }
    float etap = eta_seen_from(wo);
    Vec3f wm = wi * etap + wo;
    if (dot(wm, wm) == 0) return 0;
    wm = face_up(normalize(wm));
    if (dot(wm, wi) * wi.z < 0 || dot(wm, wo) * wo.z < 0) return 0;
    float layer = p_.specular * max_component(layer_fresnel(dot(wo, wm)));
    float denom = sqr(dot(wi, wm) + dot(wo, wm) / etap);
    float dwm_dwi = std::abs(dot(wi, wm)) / denom;
    return lw.dielectric * (1 - reflect_probability(layer)) * dist_.d_visible(wo, wm) * dwm_dwi;
}

std::optional<BsdfSample> Bsdf::sample(const Vec3f& wo, float u_lobe, Vec2f u) const {
    if (wo.z == 0) return std::nullopt;
    LobeWeights lw = lobe_weights(wo);
    auto non_delta = [&](const Vec3f& wi, bool transmission) -> std::optional<BsdfSample> {
        if (wi.z == 0) return std::nullopt;
        BsdfSample s;
        s.wi = wi;
        s.f = eval(wo, wi);
        s.pdf = pdf(wo, wi);
        s.transmission = transmission;
        if (s.pdf <= 0 || !std::isfinite(s.pdf)) return std::nullopt;
        return s;
    };

    if (u_lobe < lw.coat) {
        const Vec3f& nc = p_.clearcoat_normal;
        if (coat_smooth_) {
            float cos_c = dot(wo, nc);
            Vec3f wi = nc * (2 * cos_c) - wo;
            if (cos_c <= 0 || wi.z <= 0) return std::nullopt;
            BsdfSample s;
            s.wi = wi;
            s.f = Rgb(p_.clearcoat * coat_fresnel(cos_c) / wi.z);
            s.pdf = lw.coat;
            s.delta = true;
            return s;
        }
        Vec3f lo = coat_frame_.to_local(wo);
        Vec3f li = reflect(lo, coat_dist_.sample_wm(lo, u));
        if (li.z <= 0) return std::nullopt;
        Vec3f wi = coat_frame_.to_world(li);
        if (wi.z <= 0) return std::nullopt;
        return non_delta(wi, false);
    }
    u_lobe -= lw.coat;
    if (u_lobe < lw.sheen) {
        if (wo.z <= 0) return std::nullopt;
        return non_delta(sample_cosine_hemisphere(u), false);
    }
    u_lobe -= lw.sheen;
    // Delta lobes of the base lose what the coat reflects and what the sheen takes (non-delta
    // ones have both in eval()); a mirror direction has the same cosine, so the sheen's factor
    // is that of wo alone.
    const float through = coat_transmittance(wo) * sheen_scaling(wo, Vec3f(0, 0, -1));

    if (u_lobe < lw.diffuse) {
        if (wo.z <= 0) return std::nullopt;
        return non_delta(sample_cosine_hemisphere(u), false);
    }
    if (u_lobe < lw.diffuse + lw.metal) {
        if (smooth_) {
            BsdfSample s;
            s.wi = Vec3f(-wo.x, -wo.y, wo.z);
            s.f = p_.metallic * fresnel_schlick(p_.base_color, std::abs(wo.z)) *
                  (through / std::abs(wo.z));
            s.pdf = lw.metal;
            s.delta = true;
            return s;
        }
        Vec3f wm = dist_.sample_wm(wo, u);
        Vec3f wi = reflect(wo, wm);
        if (!same_hemisphere(wo, wi)) return std::nullopt;
        return non_delta(wi, false);
    }
    if (lw.dielectric <= 0) return std::nullopt;
    // Reuse the lobe choice's leftover to choose reflection or transmission.
    float u_rt = clamp((u_lobe - lw.diffuse - lw.metal) / lw.dielectric, 0.0f, 0x1.fffffep-1f);

    if (smooth_) {
        Rgb fresnel = layer_fresnel(wo.z);
        float r = p_.specular * max_component(fresnel);
        float pr = reflect_probability(r);
        BsdfSample s;
        s.delta = true;
        if (u_rt < pr) {
            s.wi = Vec3f(-wo.x, -wo.y, wo.z);
            s.f = fresnel * ((1 - p_.metallic) * p_.specular * through / std::abs(wo.z));
            s.pdf = lw.dielectric * pr;
            return s;
        }
        float t = (1 - r) * p_.transmission * through;
        if (p_.thin_walled) {
            s.wi = -wo;
            s.f = p_.base_color * ((1 - p_.metallic) * t / std::abs(wo.z));
        } else {
            Vec3f wi;
            if (!refract(wo, Vec3f(0, 0, 1), p_.ior, &wi)) return std::nullopt;
            float etap = eta_seen_from(wo);
            s.wi = wi;
            s.f = p_.base_color * ((1 - p_.metallic) * t / std::abs(wi.z) / (etap * etap));
            s.eta = etap;
        }
        s.pdf = lw.dielectric * (1 - pr);
        s.transmission = true;
        if (s.pdf <= 0) return std::nullopt;
        return s;
    }

    Vec3f wm = dist_.sample_wm(wo, u);
    float pr = reflect_probability(p_.specular * max_component(layer_fresnel(dot(wo, wm))));
    if (u_rt < pr) {
        Vec3f wi = reflect(wo, wm);
        if (!same_hemisphere(wo, wi)) return std::nullopt;
        return non_delta(wi, false);
    }
    Vec3f wi;
    if (p_.thin_walled) {
        wi = reflect(wo, wm);
        wi.z = -wi.z;
    } else if (!refract(wo, wm, p_.ior, &wi)) {
        return std::nullopt;
    }
    if (same_hemisphere(wo, wi)) return std::nullopt;
    auto sample = non_delta(wi, true);
    if (sample) sample->eta = eta_seen_from(wo);
    return sample;
}

}  // namespace yafrid
