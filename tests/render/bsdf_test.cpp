// Tests of the metallic-roughness BSDF: chi-square fits of sample() against pdf(), energy
// conservation, reciprocity, smooth-glass Fresnel selection, and the Fresnel and GGX parts.
#include "render/bsdf.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "render/sampling.h"

namespace yafrid {
namespace {

// Test Random Source

// PCG32 (O'Neill 2014), seeded per test so that every run draws the same samples.
class Pcg32 {
  public:
    explicit Pcg32(uint64_t seed, uint64_t stream = 0xda3e39cb94b95bdbull)
        : inc_((stream << 1) | 1) {
        next_u32();
        state_ += seed;
        next_u32();
    }
    uint32_t next_u32() {
        uint64_t old = state_;
        state_ = old * 6364136223846793005ull + inc_;
        uint32_t xorshifted = uint32_t(((old >> 18) ^ old) >> 27);
        uint32_t rot = uint32_t(old >> 59);
        return (xorshifted >> rot) | (xorshifted << ((32 - rot) & 31));
    }
    // In [0, 1), 24 bits, so it never rounds up to 1.
    float uniform() { return float(next_u32() >> 8) * 0x1p-24f; }
    Vec2f uniform_2d() {
        float x = uniform();
        return {x, uniform()};
    }

  private:
    uint64_t state_ = 0;
    uint64_t inc_;
};

// Numerical Helpers

constexpr double kPiD = 3.14159265358979323846;

// Regularized upper incomplete gamma Q(a, x): series below a + 1, Lentz's continued fraction
// above (Numerical Recipes, 6.2).
double gamma_q(double a, double x) {
    if (x <= 0) return 1;
    double log_prefactor = -x + a * std::log(x) - std::lgamma(a);
    if (x < a + 1) {
        double ap = a, del = 1 / a, sum = del;
        for (int n = 0; n < 100000; ++n) {
            ap += 1;
            del *= x / ap;
            sum += del;
            if (std::abs(del) < std::abs(sum) * 1e-15) break;
        }
        return 1 - sum * std::exp(log_prefactor);
    }
    constexpr double kTiny = 1e-300;
    double b = x + 1 - a, c = 1 / kTiny, d = 1 / b, h = d;
    for (int i = 1; i < 100000; ++i) {
        double an = -i * (i - a);
        b += 2;
        d = an * d + b;
        if (std::abs(d) < kTiny) d = kTiny;
        c = b + an / c;
        if (std::abs(c) < kTiny) c = kTiny;
        d = 1 / d;
        double del = d * c;
        h *= del;
        if (std::abs(del - 1) < 1e-15) break;
    }
    return std::exp(log_prefactor) * h;
}

double chi2_p_value(double chi2, int dof) { return gamma_q(dof / 2.0, chi2 / 2.0); }

template <typename F>
double simpson_step(const F& f, double a, double b, double fa, double fm, double fb, double whole,
                    double eps, int depth) {
    double m = (a + b) / 2, q = (b - a) / 4;
    double flm = f(a + q), frm = f(b - q);
    double left = (m - a) / 6 * (fa + 4 * flm + fm);
    double right = (b - m) / 6 * (fm + 4 * frm + fb);
    double delta = left + right - whole;
    if (depth <= 0 || std::abs(delta) <= 15 * eps) return left + right + delta / 15;
    return simpson_step(f, a, m, fa, flm, fm, left, eps / 2, depth - 1) +
           simpson_step(f, m, b, fm, frm, fb, right, eps / 2, depth - 1);
}

// Adaptive Simpson quadrature of f over [a, b] to absolute tolerance eps, started from several
// panels so that a peak narrower than [a, b] is not missed by the first five points.
template <typename F>
double integrate(const F& f, double a, double b, double eps, int panels = 4, int depth = 14) {
    double sum = 0, w = (b - a) / panels;
    for (int i = 0; i < panels; ++i) {
        double pa = a + i * w, pb = a + (i + 1) * w, pm = (pa + pb) / 2;
        double fa = f(pa), fm = f(pm), fb = f(pb);
        double whole = w / 6 * (fa + 4 * fm + fb);
        sum += simpson_step(f, pa, pb, fa, fm, fb, whole, eps / panels, depth);
    }
    return sum;
}

Vec3f spherical_direction(double cos_theta, double phi) {
    double r = std::sqrt(std::max(0.0, 1 - cos_theta * cos_theta));
    return Vec3f(float(r * std::cos(phi)), float(r * std::sin(phi)), float(cos_theta));
}

Vec3f direction_from_degrees(float theta_deg, float phi, bool below) {
    float theta = theta_deg * kPi / 180;
    float z = std::cos(theta);
    return Vec3f(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), below ? -z : z);
}

Vec3f uniform_upper_hemisphere(Pcg32& rng) {
    Vec3f w = sample_uniform_sphere(rng.uniform_2d());
    return Vec3f(w.x, w.y, std::abs(w.z));
}

float max_abs(const Rgb& c) {
    return std::max(std::abs(c.x), std::max(std::abs(c.y), std::abs(c.z)));
}

// Test Configurations

struct BsdfCase {
    std::string name;
    BsdfParams params;
    float theta_deg = 45;
    bool inside = false;  // wo below the surface (wo.z < 0)
    Vec3f wo() const { return direction_from_degrees(theta_deg, 0.7f, inside); }
};

BsdfParams lambertian() {
    BsdfParams p;
    p.metallic = 0;
    p.specular = 0;
    return p;
}
BsdfParams plastic(float roughness) {
    BsdfParams p;
    p.metallic = 0;
    p.specular = 1;
    p.roughness = roughness;
    return p;
}
BsdfParams conductor(float roughness) {
    BsdfParams p;
    p.metallic = 1;
    p.roughness = roughness;
    p.base_color = Rgb(0.9f, 0.6f, 0.3f);
    return p;
}
BsdfParams gltf_mix() {
    BsdfParams p;
    p.metallic = 0.5f;
    p.roughness = 0.4f;
    return p;
}
BsdfParams glass(float roughness, bool thin_walled) {
    BsdfParams p;
    p.base_color = Rgb(1.0f);
    p.metallic = 0;
    p.specular = 1;
    p.transmission = 1;
    p.roughness = roughness;
    p.ior = 1.5f;
    p.thin_walled = thin_walled;
    return p;
}

// KHR_materials_clearcoat over a rough red plastic; the coat's normal may differ from the base's.
BsdfParams coated(float coat_roughness, const Vec3f& coat_normal) {
    BsdfParams p = plastic(0.5f);
    p.base_color = Rgb(0.8f, 0.2f, 0.1f);
    p.clearcoat = 0.8f;
    p.clearcoat_roughness = coat_roughness;
    p.clearcoat_normal = coat_normal;
    return p;
}
// KHR_materials_specular with a coloured F0 and a weight below one.
BsdfParams specular_colour() {
    BsdfParams p = plastic(0.3f);
    p.specular = 0.7f;
    p.specular_color = Rgb(1.0f, 0.5f, 4.0f);  // F0 = min(0.04 c, 1): the blue is 0.16
    return p;
}
// KHR_materials_sheen over a rough red plastic.
BsdfParams sheened(float sheen_roughness) {
    BsdfParams p = plastic(0.5f);
    p.base_color = Rgb(0.8f, 0.2f, 0.1f);
    p.sheen_color = Rgb(0.9f, 0.7f, 0.5f);
    p.sheen_roughness = sheen_roughness;
    return p;
}
// Whether the specification's BRDF conserves energy for these parameters: its dielectric layer
// over a diffuse base does not (see the furnace tests below).
bool spec_conserves_energy(const BsdfParams& p) {
    return p.metallic >= 1 || p.transmission >= 1 || p.specular <= 0;
}

std::vector<BsdfCase> all_cases() {
    std::vector<BsdfCase> cases;
    auto add = [&](const std::string& name, const BsdfParams& p, std::vector<float> thetas,
                   bool inside = false) {
        for (float t : thetas) cases.push_back({name, p, t, inside});
    };
    add("Lambertian", lambertian(), {10, 45, 75});
    add("PlasticRough05", plastic(0.5f), {10, 45, 75});
    add("PlasticRough02", plastic(0.2f), {10, 45, 75});
    add("PlasticSmooth", plastic(0.0f), {10, 75});
    add("Conductor03", conductor(0.3f), {10, 45, 75});
    add("Conductor07", conductor(0.7f), {10, 45, 75});
    add("GltfMix", gltf_mix(), {10, 45, 75});
    add("RoughGlass", glass(0.3f, false), {10, 45, 75});
    add("RoughGlass", glass(0.3f, false), {10, 30, 60}, true);  // 60 deg: beyond critical angle
    add("RoughThinGlass", glass(0.3f, true), {10, 45, 75});
    add("RoughThinGlass", glass(0.3f, true), {45}, true);
    add("SmoothGlass", glass(0.0f, false), {10, 45, 75});
    add("SmoothGlass", glass(0.0f, false), {20, 60}, true);
    add("RoughCoat", coated(0.3f, Vec3f(0, 0, 1)), {10, 45, 75});
    add("TiltedRoughCoat", coated(0.3f, normalize(Vec3f(0.3f, -0.2f, 1))), {10, 45, 75});
    add("SmoothCoat", coated(0.0f, Vec3f(0, 0, 1)), {10, 75});
    add("SpecularColour", specular_colour(), {10, 45, 75});
    add("Sheen", sheened(0.5f), {10, 45, 75});
    add("SheenSmoothCoat",
        [] {
            BsdfParams p = sheened(0.3f);
            p.clearcoat = 0.5f;
            return p;
        }(),
        {10, 75});
    return cases;
}

std::string case_name(const BsdfCase& c) {
    return c.name + (c.inside ? "_Inside" : "_Outside") + std::to_string(int(c.theta_deg)) + "deg";
}
std::string case_label(const testing::TestParamInfo<BsdfCase>& info) {
    return case_name(info.param);
}
// So that a failure names the case rather than dumping its bytes.
void PrintTo(const BsdfCase& c, std::ostream* os) { *os << case_name(c); }

uint64_t case_seed(const BsdfCase& c, uint64_t salt) {
    uint64_t h = 1469598103934665603ull ^ salt;
    for (char ch : c.name) h = (h ^ uint8_t(ch)) * 1099511628211ull;
    h = (h ^ uint64_t(c.theta_deg * 16)) * 1099511628211ull;
    return (h ^ uint64_t(c.inside)) * 1099511628211ull;
}

// Relative index of refraction seen from wo, as the BSDF uses it for radiance scaling.
float etap_from(const BsdfParams& p, const Vec3f& wo) {
    if (p.thin_walled) return 1;
    return wo.z > 0 ? p.ior : 1 / p.ior;
}

// Chi-Square Test

constexpr int kThetaBins = 20;  // in cos(theta), so that the horizon is a bin edge
constexpr int kPhiBins = 40;
constexpr int kChi2Samples = 500000;
constexpr double kMinExpected = 5;
constexpr double kSignificance = 0.01;

int bin_of(const Vec3f& w) {
    Vec3f d = normalize(w);
    int t = std::clamp(int((d.z + 1) / 2 * kThetaBins), 0, kThetaBins - 1);
    double phi = std::atan2(double(d.y), double(d.x));
    if (phi < 0) phi += 2 * kPiD;
    int p = std::clamp(int(phi / (2 * kPiD) * kPhiBins), 0, kPhiBins - 1);
    return t * kPhiBins + p;
}

struct Chi2Outcome {
    double chi2 = 0;
    int dof = 0;
    double p_value = 1;
    double pdf_integral = 0;        // integral of pdf() over the sphere
    double non_delta_fraction = 0;  // fraction of sample() calls giving a non-delta sample
};

// Bins sample() in (cos theta, phi) against the integral of pdf() over each bin; one extra cell
// counts the draws that give no non-delta sample (none, or a delta lobe), so a pdf() that does not
// integrate to the probability of a non-delta sample also shows in chi2.
Chi2Outcome run_chi2(const Bsdf& bsdf, const Vec3f& wo, uint64_t seed) {
    const int bins = kThetaBins * kPhiBins;
    std::vector<double> observed(bins + 1, 0), expected(bins + 1, 0);
    Pcg32 rng(seed);
    int non_delta = 0;
    for (int i = 0; i < kChi2Samples; ++i) {
        float u_lobe = rng.uniform();
        Vec2f u = rng.uniform_2d();
        std::optional<BsdfSample> s = bsdf.sample(wo, u_lobe, u);
        if (!s || s->delta) {
            observed[bins] += 1;
            continue;
        }
        ++non_delta;
        observed[bin_of(s->wi)] += 1;
    }

    // Expected counts: adaptive Simpson in cos(theta) of adaptive Simpson in phi. Each bin needs
    // its probability to a small fraction of its count's standard deviation, sqrt(p / N): an
    // 8x8 midpoint estimate of p sets that tolerance (a tight absolute one would chase float
    // round-off in the bins that hold most of a peaked lobe).
    const double dz = 2.0 / kThetaBins, dphi = 2 * kPiD / kPhiBins;
    double total = 0;
    for (int t = 0; t < kThetaBins; ++t) {
        double z0 = -1 + t * dz, z1 = z0 + dz;
        bool upper = z0 >= 0;
        for (int p = 0; p < kPhiBins; ++p) {
            double phi0 = p * dphi, phi1 = phi0 + dphi;
            auto pdf_at = [&](double z, double phi) {
                // pdf() is zero exactly on the horizon; sample its limit from this bin's side.
                z = upper ? std::max(z, 1e-7) : std::min(z, -1e-7);
                return double(bsdf.pdf(wo, spherical_direction(z, phi)));
            };
            double coarse = 0;
            for (int i = 0; i < 8; ++i) {
                for (int j = 0; j < 8; ++j) {
                    coarse += pdf_at(z0 + (i + 0.5) * dz / 8, phi0 + (j + 0.5) * dphi / 8);
                }
            }
            coarse *= dz * dphi / 64;
            double tolerance = std::max(1e-8, 0.03 * std::sqrt(coarse / kChi2Samples));
            auto row = [&](double z) {
                auto at = [&](double phi) { return pdf_at(z, phi); };
                return integrate(at, phi0, phi1, tolerance / dz / 2);
            };
            double prob = integrate(row, z0, z1, tolerance);
            expected[t * kPhiBins + p] = prob * kChi2Samples;
            total += prob;
        }
    }
    expected[bins] = std::max(0.0, 1 - total) * kChi2Samples;

    // Pool the cells expected to hold fewer than kMinExpected samples (Mitsuba's chi2 test).
    std::vector<int> order(bins + 1);
    for (int i = 0; i <= bins; ++i) order[i] = i;
    std::sort(order.begin(), order.end(), [&](int a, int b) { return expected[a] < expected[b]; });
    Chi2Outcome out;
    double pooled_obs = 0, pooled_exp = 0;
    for (int i : order) {
        if (expected[i] == 0 && observed[i] == 0) continue;
        if (expected[i] < kMinExpected || (pooled_exp > 0 && pooled_exp < kMinExpected)) {
            pooled_obs += observed[i];
            pooled_exp += expected[i];
            continue;
        }
        out.chi2 += (observed[i] - expected[i]) * (observed[i] - expected[i]) / expected[i];
        ++out.dof;
    }
    if (pooled_obs > 0 || pooled_exp > 0) {
        // A pool that expects nothing but holds samples fails loudly.
        double e = std::max(pooled_exp, 1e-12);
        out.chi2 += (pooled_obs - pooled_exp) * (pooled_obs - pooled_exp) / e;
        ++out.dof;
    }
    out.dof = std::max(out.dof - 1, 1);
    out.p_value = chi2_p_value(out.chi2, out.dof);
    out.pdf_integral = total;
    out.non_delta_fraction = double(non_delta) / kChi2Samples;
    return out;
}

// Albedo Estimates

struct Estimate {
    Rgb mean{0.0f};
    Rgb std_error{0.0f};
};

class MeanAccumulator {
  public:
    void add(const Rgb& v) {
        for (int c = 0; c < 3; ++c) {
            sum_[c] += v[c];
            sum_sq_[c] += double(v[c]) * v[c];
        }
    }
    Estimate finish(int n) const {
        Estimate e;
        for (int c = 0; c < 3; ++c) {
            double mean = sum_[c] / n;
            double var = std::max(0.0, sum_sq_[c] / n - mean * mean);
            e.mean[c] = float(mean);
            e.std_error[c] = float(std::sqrt(var / (n - 1)));
        }
        return e;
    }

  private:
    double sum_[3] = {0, 0, 0}, sum_sq_[3] = {0, 0, 0};
};

struct SampledAlbedo {
    Estimate radiance;   // mean of f |cos| / pdf over all samples, as a path tracer weighs them
    Estimate power;      // the same with the radiance scaling 1/etap^2 of refraction undone
    Estimate non_delta;  // only non-delta samples: an estimate of the integral of eval() |cos|
};

constexpr int kAlbedoSamples = 200000;
constexpr int kUniformSamples = 400000;

SampledAlbedo sampled_albedo(const Bsdf& bsdf, const Vec3f& wo, uint64_t seed) {
    MeanAccumulator radiance, power, non_delta;
    Pcg32 rng(seed);
    float etap2 = etap_from(bsdf.params(), wo) * etap_from(bsdf.params(), wo);
    for (int i = 0; i < kAlbedoSamples; ++i) {
        float u_lobe = rng.uniform();
        Vec2f u = rng.uniform_2d();
        std::optional<BsdfSample> s = bsdf.sample(wo, u_lobe, u);
        Rgb w(0.0f);
        bool refracted = false;
        if (s && s->pdf > 0) {
            w = s->f * (std::abs(s->wi.z) / s->pdf);
            refracted = s->wi.z * wo.z < 0;
        }
        radiance.add(w);
        power.add(refracted ? w * etap2 : w);
        non_delta.add(s && !s->delta ? w : Rgb(0.0f));
    }
    return {radiance.finish(kAlbedoSamples), power.finish(kAlbedoSamples),
            non_delta.finish(kAlbedoSamples)};
}

// Integral of eval() |cos| over the sphere by uniform sampling: independent of sample() and pdf().
Estimate uniform_albedo(const Bsdf& bsdf, const Vec3f& wo, uint64_t seed) {
    MeanAccumulator acc;
    Pcg32 rng(seed);
    for (int i = 0; i < kUniformSamples; ++i) {
        Vec3f wi = sample_uniform_sphere(rng.uniform_2d());
        acc.add(bsdf.eval(wo, wi) * (std::abs(wi.z) / kUniformSpherePdf));
    }
    return acc.finish(kUniformSamples);
}

// Statistical Tests over All Configurations

class BsdfStatisticsTest : public testing::TestWithParam<BsdfCase> {};

TEST_P(BsdfStatisticsTest, SampledDirectionsFollowPdf) {
    const BsdfCase& c = GetParam();
    Bsdf bsdf(c.params);
    Chi2Outcome r = run_chi2(bsdf, c.wo(), case_seed(c, 1));
    // Sidak correction: the family of all chi-square tests keeps a 1% false-alarm rate.
    double alpha = 1 - std::pow(1 - kSignificance, 1.0 / double(all_cases().size()));
    std::printf(
        "[chi2] %-16s %s %4.0f deg: chi2 %9.1f dof %4d p %.4f  int pdf %.5f  "
        "non-delta %.5f\n",
        c.name.c_str(), c.inside ? "inside " : "outside", c.theta_deg, r.chi2, r.dof, r.p_value,
        r.pdf_integral, r.non_delta_fraction);
    EXPECT_GT(r.p_value, alpha) << "chi2 " << r.chi2 << " with " << r.dof << " dof";
    EXPECT_NEAR(r.pdf_integral, r.non_delta_fraction, 1e-2)
        << "pdf() does not integrate to the probability that sample() gives a non-delta sample";
}

// Power, not radiance, is conserved: refraction into a denser medium compresses radiance by
// etap^2, so the radiance albedo seen from inside glass may reach ior^2. The specification's
// dielectric layer over a diffuse base gains energy at grazing views (the furnace tests below hold
// it to the specification's own values), so only the other configurations are bounded by one.
TEST(BsdfEnergyTest, AlbedoOfEnergyConservingConfigurationsDoesNotExceedOne) {
    int checked = 0;
    for (const BsdfCase& c : all_cases()) {
        if (!spec_conserves_energy(c.params)) continue;
        ++checked;
        Bsdf bsdf(c.params);
        SampledAlbedo a = sampled_albedo(bsdf, c.wo(), case_seed(c, 2));
        std::printf(
            "[albedo] %-16s %s %4.0f deg: radiance (%.4f %.4f %.4f)  power (%.4f %.4f %.4f)"
            " +- %.4f\n",
            c.name.c_str(), c.inside ? "inside " : "outside", c.theta_deg, a.radiance.mean.x,
            a.radiance.mean.y, a.radiance.mean.z, a.power.mean.x, a.power.mean.y, a.power.mean.z,
            max_component(a.power.std_error));
        for (int ch = 0; ch < 3; ++ch) {
            EXPECT_LE(a.power.mean[ch], 1 + 3 * a.power.std_error[ch] + 1e-5f)
                << case_name(c) << " channel " << ch;
            EXPECT_LE(a.power.mean[ch], 1.01f) << case_name(c) << " channel " << ch;
            EXPECT_GE(a.power.mean[ch], 0.0f) << case_name(c) << " channel " << ch;
        }
    }
    EXPECT_GE(checked, 20);
}

TEST_P(BsdfStatisticsTest, SampleWeightsMatchUniformEstimateOfEval) {
    const BsdfCase& c = GetParam();
    Bsdf bsdf(c.params);
    SampledAlbedo a = sampled_albedo(bsdf, c.wo(), case_seed(c, 3));
    Estimate u = uniform_albedo(bsdf, c.wo(), case_seed(c, 4));
    std::printf("[eval] %-16s %s %4.0f deg: sample() %.4f +- %.4f  uniform %.4f +- %.4f\n",
                c.name.c_str(), c.inside ? "inside " : "outside", c.theta_deg, a.non_delta.mean.y,
                a.non_delta.std_error.y, u.mean.y, u.std_error.y);
    for (int ch = 0; ch < 3; ++ch) {
        float se = std::sqrt(a.non_delta.std_error[ch] * a.non_delta.std_error[ch] +
                             u.std_error[ch] * u.std_error[ch]);
        EXPECT_NEAR(a.non_delta.mean[ch], u.mean[ch], 3 * se + 1e-3f) << "channel " << ch;
    }
}

TEST_P(BsdfStatisticsTest, SampleReturnsTotalEvalAndPdfOfItsDirection) {
    const BsdfCase& c = GetParam();
    Bsdf bsdf(c.params);
    Vec3f wo = c.wo();
    Pcg32 rng(case_seed(c, 5));
    for (int i = 0; i < 20000; ++i) {
        float u_lobe = rng.uniform();
        Vec2f u = rng.uniform_2d();
        std::optional<BsdfSample> s = bsdf.sample(wo, u_lobe, u);
        if (!s) continue;
        ASSERT_NEAR(length(s->wi), 1.0f, 1e-4f);
        ASSERT_TRUE(is_finite(s->f));
        ASSERT_GT(s->pdf, 0);
        EXPECT_EQ(s->transmission, s->wi.z * wo.z < 0) << "sample " << i;
        if (s->delta) {
            ASSERT_LE(s->pdf, 1 + 1e-6f);
            continue;
        }
        Rgb f = bsdf.eval(wo, s->wi);
        float pdf = bsdf.pdf(wo, s->wi);
        ASSERT_NEAR(s->pdf, pdf, 1e-5f * pdf) << "sample " << i;
        ASSERT_LE(max_abs(s->f - f), 1e-5f * max_abs(f) + 1e-12f) << "sample " << i;
    }
}

INSTANTIATE_TEST_SUITE_P(AllConfigurations, BsdfStatisticsTest, testing::ValuesIn(all_cases()),
                         case_label);

// Furnace Tests against the Specification

// glTF 2.0's Appendix B integrated numerically, in double precision and independently of the code
// under test: the directional albedo of a white dielectric (baseColor 1, metallic 0, ior 1.5),
//   (1 - F(V.H)) / pi + F(V.H) D V_GGX,   F = 0.04 + 0.96 (1 - |V.H|)^5,
// with the specification's separable visibility V_GGX = 1 / ((|N.L| + sqrt(a2 + (1 - a2) N.L^2))
// (|N.V| + sqrt(a2 + (1 - a2) N.V^2))). The diffuse part is smooth and integrated on a midpoint
// grid over the hemisphere; the specular part is integrated over microfacet normals drawn by the
// inverse of D cos (a midpoint grid in that CDF), where its peak is resolved at any roughness.
struct SpecAlbedo {
    double diffuse = 0;                // the (1 - F) / pi term
    double specular = 0;               // the F D V term
    double fresnel_free_specular = 0;  // the D V term alone (a coat's lobe before its Fresnel)
    double total() const { return diffuse + specular; }
};

SpecAlbedo spec_white_dielectric_albedo(double roughness, double theta_deg) {
    const double a = roughness * roughness, a2 = a * a;
    const double th = theta_deg * kPiD / 180;
    const double vx = std::sin(th), vz = std::cos(th);  // V in the xz plane
    auto schlick = [](double c) { return 0.04 + 0.96 * std::pow(1 - std::abs(c), 5); };
    auto vis_half = [&](double c) { return 1 / (std::abs(c) + std::sqrt(a2 + (1 - a2) * c * c)); };
    SpecAlbedo out;
    constexpr int kMu = 600;
    for (int i = 0; i < kMu; ++i) {
        double mu = (i + 0.5) / kMu, s = std::sqrt(1 - mu * mu);
        for (int j = 0; j < 2 * kMu; ++j) {
            double phi = (j + 0.5) / (2 * kMu) * 2 * kPiD;
            double lx = s * std::cos(phi), ly = s * std::sin(phi), lz = mu;
            double hx = vx + lx, hy = ly, hz = vz + lz;
            double hl = std::sqrt(hx * hx + hy * hy + hz * hz);
            double vh = (vx * hx + vz * hz) / hl;
            out.diffuse += (1 - schlick(vh)) / kPiD * mu;
        }
    }
    out.diffuse *= (1.0 / kMu) * (2 * kPiD / (2 * kMu));
    constexpr int kXi = 1500;
    for (int i = 0; i < kXi; ++i) {
        double xi = (i + 0.5) / kXi;
        double tm = std::atan(a * std::sqrt(xi / (1 - xi)));  // D(m) cos(m) dm is uniform in xi
        double st = std::sin(tm), ct = std::cos(tm);
        for (int j = 0; j < kXi; ++j) {
            double phi = (j + 0.5) / kXi * 2 * kPiD;
            double mx = st * std::cos(phi), my = st * std::sin(phi), mz = ct;
            double vm = vx * mx + vz * mz;
            if (vm <= 0) continue;
            double lz = 2 * vm * mz - vz;  // L = reflect(V, m)
            if (lz <= 0) continue;
            (void)my;
            // f cos dL = (F D V_GGX) lz 4 (V.m) dm, and dm = d(xi phi) / (D cos m).
            double w = vis_half(lz) * vis_half(vz) * lz * 4 * vm / ct;
            out.specular += schlick(vm) * w;
            out.fresnel_free_specular += w;
        }
    }
    out.specular /= double(kXi) * kXi;
    out.fresnel_free_specular /= double(kXi) * kXi;
    return out;
}

// The reference integrator itself: a Lambertian-only albedo is 1 minus the mean layer Fresnel, and
// the Fresnel-free GGX lobe of the separable Smith term at normal view is known to lose energy to
// masking at high roughness (below 1) and to keep nearly all of it when smooth.
TEST(SpecFurnaceTest, ReferenceIntegratorBehaves) {
    SpecAlbedo smooth = spec_white_dielectric_albedo(0.05, 0);
    EXPECT_NEAR(smooth.fresnel_free_specular, 1.0, 2e-3);
    EXPECT_NEAR(smooth.specular, 0.04, 1e-3);  // a mirror at normal incidence reflects F0
    SpecAlbedo rough = spec_white_dielectric_albedo(1.0, 0);
    EXPECT_LT(rough.fresnel_free_specular, 0.9);
    EXPECT_GT(rough.diffuse, 0.85);
    EXPECT_LT(rough.diffuse, 1.0);
}

// The furnace: a white rough dielectric under a uniform white environment returns the
// specification's albedo within 1 %, at normal and grazing views; also for the lobes sampled
// (sample()) and evaluated (eval() under uniform directions), so neither hides the other.
TEST(SpecFurnaceTest, WhiteDielectricMatchesTheSpecificationsAlbedo) {
    for (float roughness : {0.25f, 0.5f, 1.0f}) {
        BsdfParams params = plastic(roughness);
        params.base_color = Rgb(1.0f);
        Bsdf bsdf(params);
        for (float theta : {0.0f, 45.0f, 75.0f, 85.0f}) {
            double reference = spec_white_dielectric_albedo(roughness, theta).total();
            BsdfCase c{"WhiteDielectric", params, theta, false};
            Vec3f wo = direction_from_degrees(theta, 0.7f, false);
            SampledAlbedo a = sampled_albedo(bsdf, wo, case_seed(c, 6));
            Estimate u = uniform_albedo(bsdf, wo, case_seed(c, 7));
            std::printf(
                "[furnace] roughness %.2f %4.0f deg: spec %.4f  sample() %.4f +- %.4f  eval() "
                "%.4f +- %.4f\n",
                roughness, theta, reference, a.radiance.mean.y, a.radiance.std_error.y, u.mean.y,
                u.std_error.y);
            EXPECT_NEAR(a.radiance.mean.y, reference, 0.01 * reference)
                << "roughness " << roughness << " theta " << theta;
            EXPECT_LT(a.radiance.std_error.y, 0.003 * reference);
            if (u.std_error.y < 0.003 * reference) {
                EXPECT_NEAR(u.mean.y, reference, 0.01 * reference)
                    << "roughness " << roughness << " theta " << theta;
            }
        }
    }
}

// KHR_materials_clearcoat over the same white dielectric: (1 - c Fc(N.V)) base + c Fc(N.V) times
// the coat's Fresnel-free GGX lobe, Fc at ior 1.5.
TEST(SpecFurnaceTest, ClearcoatMixesByItsFresnelAtTheView) {
    const float coat = 0.7f, coat_roughness = 0.5f, base_roughness = 1.0f;
    BsdfParams params = plastic(base_roughness);
    params.base_color = Rgb(1.0f);
    params.clearcoat = coat;
    params.clearcoat_roughness = coat_roughness;
    Bsdf bsdf(params);
    for (float theta : {0.0f, 60.0f, 80.0f}) {
        double fc = 0.04 + 0.96 * std::pow(1 - std::cos(theta * kPiD / 180), 5);
        double base = spec_white_dielectric_albedo(base_roughness, theta).total();
        double lobe = spec_white_dielectric_albedo(coat_roughness, theta).fresnel_free_specular;
        double reference = (1 - coat * fc) * base + coat * fc * lobe;
        BsdfCase c{"Clearcoat", params, theta, false};
        SampledAlbedo a = sampled_albedo(bsdf, c.wo(), case_seed(c, 8));
        std::printf("[furnace] clearcoat %4.0f deg: spec %.4f  sample() %.4f +- %.4f\n", theta,
                    reference, a.radiance.mean.y, a.radiance.std_error.y);
        EXPECT_NEAR(a.radiance.mean.y, reference, 0.01 * reference) << "theta " << theta;
    }
}

// KHR_materials_sheen, integrated here from the extension's formulas in double precision: the
// Charlie distribution D = (2 + 1/a) sin(h)^(1/a) / (2 pi), a = roughness^2, and the visibility
// 1 / ((1 + Lambda(N.V) + Lambda(N.L)) 4 N.V N.L) with Estevez and Kulla's fit of Lambda.
double charlie_lambda_ref(double x, double a) {
    auto l = [a](double y) {
        double t = (1 - a) * (1 - a);
        double A = 21.5473 + (25.3245 - 21.5473) * t, B = 3.82987 + (3.32435 - 3.82987) * t;
        double C = 0.19823 + (0.16801 - 0.19823) * t, D = -1.97760 + (-1.27393 + 1.97760) * t;
        double E = -4.32054 + (-4.85967 + 4.32054) * t;
        return A / (1 + B * std::pow(std::max(y, 1e-6), C)) + D * y + E;
    };
    return x < 0.5 ? std::exp(l(x)) : std::exp(2 * l(0.5) - l(1 - x));
}
double sheen_ref(double roughness, double vz, double lx, double ly, double lz) {
    const double a = std::max(roughness * roughness, 1e-3), vx = std::sqrt(1 - vz * vz);
    double hx = vx + lx, hy = ly, hz = vz + lz, hl = std::sqrt(hx * hx + hy * hy + hz * hz);
    double sin2 = std::max(0.0, 1 - (hz / hl) * (hz / hl));
    double d = (2 + 1 / a) * std::pow(sin2, 0.5 / a) / (2 * kPiD);
    return d / ((1 + charlie_lambda_ref(vz, a) + charlie_lambda_ref(lz, a)) * 4 * vz * lz);
}
// The sheen's directional albedo E(mu) and, with `base`, the albedo of a white sheen over a white
// Lambertian base scaled by min(1 - E(mu), 1 - E(mu_l)).
double sheen_albedo_ref(double roughness, double mu, bool base) {
    constexpr int kN = 120;
    auto e_of = [&](double m) {
        double sum = 0;
        for (int i = 0; i < kN; ++i) {
            double lz = (i + 0.5) / kN, ls = std::sqrt(1 - lz * lz);
            for (int j = 0; j < kN; ++j) {
                double phi = (j + 0.5) / kN * kPiD;
                sum += sheen_ref(roughness, m, ls * std::cos(phi), ls * std::sin(phi), lz) * lz;
            }
        }
        return sum * (1.0 / kN) * (kPiD / kN) * 2;
    };
    const double e_v = e_of(mu);
    if (!base) return e_v;
    double diffuse = 0;
    constexpr int kM = 64;
    for (int i = 0; i < kM; ++i) {
        double lz = (i + 0.5) / kM;
        diffuse += std::min(1 - e_v, 1 - e_of(lz)) / kPiD * lz * (2 * kPiD) * (1.0 / kM);
    }
    return e_v + diffuse;
}

TEST(SpecFurnaceTest, SheenMatchesItsIntegratedAlbedoAloneAndOverAWhiteBase) {
    for (float roughness : {0.3f, 0.7f, 1.0f}) {
        for (float theta : {0.0f, 45.0f, 75.0f}) {
            const double mu = std::cos(theta * kPiD / 180);
            for (bool base : {false, true}) {
                BsdfParams params = lambertian();
                params.base_color = Rgb(base ? 1.0f : 0.0f);
                params.sheen_color = Rgb(1.0f);
                params.sheen_roughness = roughness;
                Bsdf bsdf(params);
                double reference = sheen_albedo_ref(roughness, mu, base);
                BsdfCase c{"Sheen", params, theta, false};
                SampledAlbedo a = sampled_albedo(bsdf, c.wo(), case_seed(c, base ? 11 : 10));
                std::printf(
                    "[furnace] sheen roughness %.1f %4.0f deg%s: spec %.4f  sample() "
                    "%.4f +- %.4f\n",
                    roughness, theta, base ? " over white" : "", reference, a.radiance.mean.y,
                    a.radiance.std_error.y);
                EXPECT_NEAR(a.radiance.mean.y, reference, 0.01 * reference + 1e-3)
                    << "roughness " << roughness << " theta " << theta << " base " << base;
            }
        }
    }
}

// A conductor of white base colour is the Fresnel-free lobe: it conserves energy, losing only
// what the separable masking term drops.
TEST(SpecFurnaceTest, WhiteConductorIsTheMaskedGgxLobe) {
    for (float roughness : {0.25f, 0.5f, 1.0f}) {
        BsdfParams params = conductor(roughness);
        params.base_color = Rgb(1.0f);
        Bsdf bsdf(params);
        for (float theta : {0.0f, 75.0f}) {
            double reference = spec_white_dielectric_albedo(roughness, theta).fresnel_free_specular;
            BsdfCase c{"WhiteConductor", params, theta, false};
            SampledAlbedo a = sampled_albedo(bsdf, c.wo(), case_seed(c, 9));
            EXPECT_NEAR(a.radiance.mean.y, reference, 0.01 * reference)
                << "roughness " << roughness << " theta " << theta;
        }
    }
}

// Reciprocity

TEST(BsdfReciprocityTest, ReflectionIsSymmetricInItsDirections) {
    const std::vector<std::pair<const char*, BsdfParams>> configs = {
        {"Lambertian", lambertian()},      {"PlasticRough05", plastic(0.5f)},
        {"PlasticRough02", plastic(0.2f)}, {"Conductor03", conductor(0.3f)},
        {"Conductor07", conductor(0.7f)},  {"GltfMix", gltf_mix()},
    };
    for (const auto& [name, params] : configs) {
        Bsdf bsdf(params);
        Pcg32 rng(17);
        int nonzero = 0;
        for (int i = 0; i < 20000; ++i) {
            Vec3f wo = uniform_upper_hemisphere(rng), wi = uniform_upper_hemisphere(rng);
            if (wo.z < 1e-3f || wi.z < 1e-3f) continue;
            Rgb a = bsdf.eval(wo, wi), b = bsdf.eval(wi, wo);
            nonzero += max_abs(a) > 0;
            ASSERT_LE(max_abs(a - b), 1e-4f * std::max(max_abs(a), max_abs(b)) + 1e-9f)
                << name << " wo (" << wo.x << " " << wo.y << " " << wo.z << ") wi (" << wi.x << " "
                << wi.y << " " << wi.z << ")";
        }
        EXPECT_GT(nonzero, 10000) << name;
    }
}

// The code scales refraction by 1/etap(wo)^2 for radiance, so f(wo, wi) etap(wo)^2 = f(wi, wo):
// with n_o, n_i the indices on the sides of wo and wi, f(wo, wi) / n_o^2 = f(wi, wo) / n_i^2
// (Veach 1997, 5.2; f(wo, wi) carries light from wi to wo).
TEST(BsdfReciprocityTest, VolumeTransmissionScalesByRelativeEtaSquared) {
    Bsdf bsdf(glass(0.3f, false));
    Pcg32 rng(23);
    int nonzero = 0;
    for (int i = 0; i < 40000; ++i) {
        Vec3f wo = uniform_upper_hemisphere(rng), wi = uniform_upper_hemisphere(rng);
        if (wo.z < 1e-3f || wi.z < 1e-3f) continue;
        if (i % 2)
            wo.z = -wo.z;  // half the pairs seen from inside
        else
            wi.z = -wi.z;
        float etap = etap_from(bsdf.params(), wo);
        Rgb a = bsdf.eval(wo, wi) * (etap * etap), b = bsdf.eval(wi, wo);
        nonzero += max_abs(a) > 0;
        ASSERT_LE(max_abs(a - b), 1e-3f * std::max(max_abs(a), max_abs(b)) + 1e-5f)
            << "wo (" << wo.x << " " << wo.y << " " << wo.z << ") wi (" << wi.x << " " << wi.y
            << " " << wi.z << ")";
    }
    EXPECT_GT(nonzero, 5000);
}

TEST(BsdfReciprocityTest, ThinWalledTransmissionIsSymmetric) {
    Bsdf bsdf(glass(0.3f, true));
    Pcg32 rng(29);
    int nonzero = 0;
    for (int i = 0; i < 20000; ++i) {
        Vec3f wo = uniform_upper_hemisphere(rng), wi = uniform_upper_hemisphere(rng);
        if (wo.z < 1e-3f || wi.z < 1e-3f) continue;
        wi.z = -wi.z;
        Rgb a = bsdf.eval(wo, wi), b = bsdf.eval(wi, wo);
        nonzero += max_abs(a) > 0;
        ASSERT_LE(max_abs(a - b), 1e-4f * std::max(max_abs(a), max_abs(b)) + 1e-9f);
    }
    EXPECT_GT(nonzero, 10000);
}

// Smooth Glass

constexpr int kGlassSamples = 200000;

TEST(SmoothGlassTest, ReflectsWithFresnelProbability) {
    Bsdf bsdf(glass(0.0f, false));
    const std::vector<std::pair<float, bool>> views = {
        {10, false}, {45, false}, {75, false}, {89, false}, {20, true}, {35, true}, {41, true}};
    for (const auto& [theta, inside] : views) {
        Vec3f wo = direction_from_degrees(theta, 0.3f, inside);
        float fresnel = fresnel_dielectric(wo.z, 1.5f);
        Pcg32 rng(uint64_t(theta * 10) + inside);
        int reflected = 0;
        for (int i = 0; i < kGlassSamples; ++i) {
            float u_lobe = rng.uniform();
            std::optional<BsdfSample> s = bsdf.sample(wo, u_lobe, rng.uniform_2d());
            ASSERT_TRUE(s.has_value()) << theta;
            ASSERT_TRUE(s->delta);
            bool reflect = s->wi.z * wo.z > 0;
            reflected += reflect;
            EXPECT_NEAR(s->pdf, reflect ? fresnel : 1 - fresnel, 1e-5f);
        }
        double fraction = double(reflected) / kGlassSamples;
        double se = std::sqrt(fresnel * (1 - fresnel) / kGlassSamples);
        EXPECT_NEAR(fraction, fresnel, 0.01) << "theta " << theta << (inside ? " inside" : "");
        EXPECT_NEAR(fraction, fresnel, 4 * se + 1e-6)
            << "theta " << theta << (inside ? " inside" : "");
    }
}

TEST(SmoothGlassTest, RefractionObeysSnellsLaw) {
    Bsdf bsdf(glass(0.0f, false));
    for (bool inside : {false, true}) {
        for (float theta : {5.0f, 30.0f, 40.0f, 60.0f, 85.0f}) {
            if (inside && theta >= 41.8f) continue;  // total internal reflection
            Vec3f wo = direction_from_degrees(theta, 1.1f, inside);
            float fresnel = fresnel_dielectric(wo.z, 1.5f);
            // u_lobe above the reflection probability picks refraction.
            std::optional<BsdfSample> s =
                bsdf.sample(wo, fresnel + (1 - fresnel) / 2, {0.5f, 0.5f});
            ASSERT_TRUE(s.has_value());
            ASSERT_TRUE(s->delta && s->transmission);
            float eta_o = inside ? 1.5f : 1.0f, eta_i = inside ? 1.0f : 1.5f;
            float sin_o = std::sqrt(wo.x * wo.x + wo.y * wo.y);
            float sin_i = std::sqrt(s->wi.x * s->wi.x + s->wi.y * s->wi.y);
            EXPECT_NEAR(eta_o * sin_o, eta_i * sin_i, 1e-5f) << theta;
            EXPECT_LT(s->wi.z * wo.z, 0) << theta;
            EXPECT_NEAR(length(s->wi), 1.0f, 1e-5f);
            // In the plane of incidence, on the other side of the normal.
            EXPECT_NEAR(s->wi.x * eta_i, -wo.x * eta_o, 1e-5f);
            EXPECT_NEAR(s->wi.y * eta_i, -wo.y * eta_o, 1e-5f);
        }
    }
}

TEST(SmoothGlassTest, ReflectsEverythingBeyondCriticalAngle) {
    Bsdf bsdf(glass(0.0f, false));
    for (float theta : {42.5f, 50.0f, 65.0f, 80.0f, 89.0f}) {
        Vec3f wo = direction_from_degrees(theta, 2.0f, true);
        EXPECT_EQ(fresnel_dielectric(wo.z, 1.5f), 1.0f);
        Pcg32 rng{uint64_t(theta)};
        for (int i = 0; i < 20000; ++i) {
            float u_lobe = rng.uniform();
            std::optional<BsdfSample> s = bsdf.sample(wo, u_lobe, rng.uniform_2d());
            ASSERT_TRUE(s.has_value()) << theta;
            ASSERT_FALSE(s->transmission) << theta;
            ASSERT_TRUE(s->delta);
            EXPECT_EQ(s->wi, Vec3f(-wo.x, -wo.y, wo.z));
            EXPECT_NEAR(s->f.y * std::abs(s->wi.z) / s->pdf, 1.0f, 1e-5f);
        }
    }
}

// Selecting reflection with probability F makes the white glass's weight f |cos| / pdf exactly
// 1 for reflection, and 1 / etap^2 for refraction: the radiance scaling, nothing else.
TEST(SmoothGlassTest, SampleWeightIsOneUpToRadianceScaling) {
    Bsdf bsdf(glass(0.0f, false));
    for (bool inside : {false, true}) {
        for (float theta : {0.5f, 10.0f, 30.0f, 40.0f, 60.0f, 80.0f}) {
            Vec3f wo = direction_from_degrees(theta, 0.4f, inside);
            float etap = etap_from(bsdf.params(), wo);
            Pcg32 rng(uint64_t(theta * 3) + inside);
            for (int i = 0; i < 5000; ++i) {
                float u_lobe = rng.uniform();
                std::optional<BsdfSample> s = bsdf.sample(wo, u_lobe, rng.uniform_2d());
                ASSERT_TRUE(s.has_value());
                Rgb weight = s->f * (std::abs(s->wi.z) / s->pdf);
                float expected = s->transmission ? 1 / (etap * etap) : 1.0f;
                for (int ch = 0; ch < 3; ++ch) {
                    ASSERT_NEAR(weight[ch], expected, 1e-5f * expected)
                        << "theta " << theta << (inside ? " inside" : "")
                        << (s->transmission ? " refracted" : " reflected");
                }
            }
        }
    }
}

TEST(SmoothGlassTest, ThinWalledTransmitsStraightThroughWithWeightOne) {
    Bsdf bsdf(glass(0.0f, true));
    for (float theta : {10.0f, 45.0f, 80.0f}) {
        Vec3f wo = direction_from_degrees(theta, 0.4f, false);
        float fresnel = fresnel_dielectric(wo.z, 1.5f);
        Pcg32 rng{uint64_t(theta)};
        int reflected = 0;
        for (int i = 0; i < 20000; ++i) {
            float u_lobe = rng.uniform();
            std::optional<BsdfSample> s = bsdf.sample(wo, u_lobe, rng.uniform_2d());
            ASSERT_TRUE(s.has_value());
            if (s->transmission) {
                EXPECT_EQ(s->wi, -wo);
            }
            reflected += !s->transmission;
            EXPECT_NEAR(s->f.y * std::abs(s->wi.z) / s->pdf, 1.0f, 1e-5f);
        }
        EXPECT_NEAR(reflected / 20000.0, fresnel, 0.01) << theta;
    }
}

// Sharp BSDFs: photons pass through them and the path tracer leaves their caustics to the map.

TEST(SharpBsdfTest, MirrorsGlassAndNearMirrorMetalAreSharpAndNothingWithARoughPartIs) {
    EXPECT_TRUE(Bsdf(conductor(0)).is_sharp());
    EXPECT_TRUE(Bsdf(conductor(0.05f)).is_sharp());  // the mirror-glass example's knot
    EXPECT_TRUE(Bsdf(glass(0, false)).is_sharp());
    EXPECT_TRUE(Bsdf(glass(0.08f, false)).is_sharp());
    EXPECT_TRUE(Bsdf(glass(0, true)).is_sharp());
    EXPECT_FALSE(Bsdf(conductor(0.1f)).is_sharp());  // roughness 0.1 is alpha 0.01: rough
    EXPECT_FALSE(Bsdf(conductor(0.3f)).is_sharp());
    EXPECT_FALSE(Bsdf(glass(0.3f, false)).is_sharp());
    EXPECT_FALSE(Bsdf(lambertian()).is_sharp());
    EXPECT_FALSE(Bsdf(plastic(0)).is_sharp());  // a smooth coat of a diffuse base
    EXPECT_FALSE(Bsdf(gltf_mix()).is_sharp());
    BsdfParams coated_mirror = conductor(0);
    coated_mirror.clearcoat = 1;
    coated_mirror.clearcoat_roughness = 0.5f;
    EXPECT_FALSE(Bsdf(coated_mirror).is_sharp());
    coated_mirror.clearcoat_roughness = 0;
    EXPECT_TRUE(Bsdf(coated_mirror).is_sharp());
    BsdfParams velvet_mirror = conductor(0);
    velvet_mirror.sheen_color = Rgb(0.2f);
    EXPECT_FALSE(Bsdf(velvet_mirror).is_sharp());
}

// Fresnel

TEST(FresnelTest, NormalIncidenceOnGlassReflectsFourPercent) {
    EXPECT_NEAR(fresnel_dielectric(1, 1.5f), 0.04f, 1e-6f);
    EXPECT_NEAR(fresnel_dielectric(-1, 1.5f), 0.04f, 1e-6f);
    EXPECT_NEAR(fresnel_dielectric(1, 1.0f), 0.0f, 1e-7f);
}

TEST(FresnelTest, NegativeCosineSeesInverseEta) {
    for (float c = 0.02f; c <= 1; c += 0.07f) {
        EXPECT_FLOAT_EQ(fresnel_dielectric(-c, 1.5f), fresnel_dielectric(c, 1 / 1.5f)) << c;
        EXPECT_FLOAT_EQ(fresnel_dielectric(-c, 1.33f), fresnel_dielectric(c, 1 / 1.33f)) << c;
    }
}

// Reflectance of an interface is the same whether the ray arrives from outside at theta_i or
// from inside along the refracted direction.
TEST(FresnelTest, ReflectanceIsTheSameFromBothSidesOfARefraction) {
    for (float c = 0.02f; c <= 1; c += 0.07f) {
        float sin2_t = (1 - c * c) / (1.5f * 1.5f);
        float cos_t = std::sqrt(1 - sin2_t);
        EXPECT_NEAR(fresnel_dielectric(c, 1.5f), fresnel_dielectric(-cos_t, 1.5f), 1e-5f) << c;
    }
}

TEST(FresnelTest, TotalInternalReflectionReflectsEverything) {
    float critical_cos = std::sqrt(1 - 1 / (1.5f * 1.5f));  // cos(41.8 deg)
    for (float c : {0.01f, 0.3f, 0.6f, critical_cos - 1e-3f}) {
        EXPECT_EQ(fresnel_dielectric(-c, 1.5f), 1.0f) << c;
        EXPECT_EQ(fresnel_dielectric(c, 1 / 1.5f), 1.0f) << c;
    }
    EXPECT_LT(fresnel_dielectric(-(critical_cos + 1e-2f), 1.5f), 1.0f);
    EXPECT_NEAR(fresnel_dielectric(1e-6f, 1.5f), 1.0f, 1e-4f);  // grazing from outside
}

// GGX

TEST(GgxTest, ProjectedMicrofacetAreaIsOne) {
    for (float alpha : {0.02f, 0.04f, 0.09f, 0.25f, 0.49f, 1.0f}) {
        GgxDistribution ggx(alpha);
        // Over cos(theta_m): the integral of D(wm) cos(theta_m) over the hemisphere.
        auto integrand = [&](double cos_m) {
            return double(ggx.d(spherical_direction(cos_m, 0.0))) * cos_m * 2 * kPiD;
        };
        EXPECT_NEAR(integrate(integrand, 0, 1, 1e-7, 64), 1.0, 1e-3) << alpha;
    }
}

// GGX's D tends to alpha^2 / pi at the horizon. Near it, cos^4 underflows while
// (1 + tan^2 / alpha^2)^2 overflows; D may round to 0 there, but must not become NaN.
TEST(GgxTest, DensityIsFiniteForNearlyHorizontalNormals) {
    for (float alpha : {0.01f, 0.09f, 0.5f, 1.0f}) {
        GgxDistribution ggx(alpha);
        float limit = alpha * alpha / kPi;
        for (float z : {1e-3f, 1e-6f}) {
            float d = ggx.d(normalize(Vec3f(1, 0, z)));
            EXPECT_NEAR(d, limit, 1e-3f * limit) << "alpha " << alpha << " wm.z " << z;
        }
        for (float z : {1e-9f, 1e-11f, 1e-13f, 1e-20f}) {
            float d = ggx.d(normalize(Vec3f(1, 0, z)));
            EXPECT_TRUE(std::isfinite(d)) << "alpha " << alpha << " wm.z " << z;
            EXPECT_LE(d, limit * 1.001f) << "alpha " << alpha << " wm.z " << z;
        }
    }
    // Both directions at grazing incidence, as at a silhouette.
    Bsdf bsdf(plastic(0.5f));
    Vec3f wo = normalize(Vec3f(1, 0, 1e-13f)), wi = normalize(Vec3f(0.6f, 0.8f, 1e-13f));
    EXPECT_TRUE(is_finite(bsdf.eval(wo, wi)));
    EXPECT_TRUE(std::isfinite(bsdf.pdf(wo, wi)));
}

// d_visible(w, wm) = G1(w) / cos(w) D(wm) |w . wm|. It is the density of sample_wm() on the
// normals w can see (w . wm > 0); callers only pass those, so the integral is over them.
TEST(GgxTest, VisibleNormalsIntegrateToOne) {
    for (float alpha : {0.09f, 0.25f, 0.6f}) {
        GgxDistribution ggx(alpha);
        for (float theta : {0.0f, 30.0f, 60.0f, 80.0f}) {
            Vec3f w = direction_from_degrees(theta, 0.5f, false);
            auto row = [&](double cos_m) {
                auto at = [&](double phi) {
                    Vec3f wm = spherical_direction(cos_m, phi);
                    return dot(w, wm) > 0 ? double(ggx.d_visible(w, wm)) : 0.0;
                };
                return integrate(at, 0, 2 * kPiD, 1e-6, 8);
            };
            EXPECT_NEAR(integrate(row, 0, 1, 1e-5, 16), 1.0, 2e-3)
                << "alpha " << alpha << " theta " << theta;
        }
    }
}

// Test Helpers

TEST(ChiSquareHelperTest, PValueMatchesClosedForms) {
    // Two degrees of freedom: Q(1, x / 2) = exp(-x / 2).
    for (double x : {0.1, 1.0, 5.0, 20.0}) EXPECT_NEAR(chi2_p_value(x, 2), std::exp(-x / 2), 1e-10);
    // Large dof: the Wilson-Hilferty normal approximation is good to a few percent.
    for (double x : {700.0, 799.0, 850.0, 1000.0}) {
        double dof = 799, v = 2 / (9 * dof);
        double z = (std::cbrt(x / dof) - (1 - v)) / std::sqrt(v);
        double approx = 0.5 * std::erfc(z / std::sqrt(2.0));
        EXPECT_NEAR(chi2_p_value(x, int(dof)), approx, 0.05 * approx) << x;
    }
}

}  // namespace
}  // namespace yafrid
