// Warps and piecewise-constant distributions.
#include "render/sampling.h"

#include <algorithm>
#include <array>

#include "core/detmath.h"
#include "render/sampler.h"

namespace yafrid {

Vec2f sample_uniform_disk_concentric(Vec2f u) {
    Vec2f o(2 * u.x - 1, 2 * u.y - 1);
    if (o.x == 0 && o.y == 0) return {0, 0};
    float r, theta;
    if (std::abs(o.x) > std::abs(o.y)) {
        r = o.x;
        theta = (kPi / 4) * (o.y / o.x);
    } else {
        r = o.y;
        theta = kPi / 2 - (kPi / 4) * (o.x / o.y);
    }
    float s, c;
    det::sincos(theta, &s, &c);
    return {r * c, r * s};
}

Vec3f sample_cosine_hemisphere(Vec2f u) {
    Vec2f d = sample_uniform_disk_concentric(u);
    float z = safe_sqrt(1 - d.x * d.x - d.y * d.y);
    return {d.x, d.y, z};
}

Vec3f sample_uniform_sphere(Vec2f u) {
    float z = 1 - 2 * u.x;
    float r = safe_sqrt(1 - z * z);
    float phi = 2 * kPi * u.y;
    float s, c;
    det::sincos(phi, &s, &c);
    return {r * c, r * s, z};
}

Vec2f sample_uniform_triangle(Vec2f u) {
    // Heitz 2019, "A Low-Distortion Map Between Triangle and Square".
    float b0, b1;
    if (u.x < u.y) {
        b0 = u.x / 2;
        b1 = u.y - b0;
    } else {
        b1 = u.y / 2;
        b0 = u.x - b1;
    }
    return {b0, b1};
}

namespace {

constexpr int kBlackmanHarrisTable = 1024;

// The Blackman-Harris window's integral from the left end to t (in [0, 1] across the window),
// over its whole integral (0.35875): its CDF.
float blackman_harris_cdf(float t) {
    constexpr float k2Pi = 2 * kPi;
    const float a = 0.35875f * t - 0.48829f * det::sin(k2Pi * t) / k2Pi +
                    0.14128f * det::sin(2 * k2Pi * t) / (2 * k2Pi) -
                    0.01168f * det::sin(3 * k2Pi * t) / (3 * k2Pi);
    return a / 0.35875f;
}

// The inverse CDF at u = i / kBlackmanHarrisTable, by bisection in the deterministic sine (the
// same table on every machine).
const std::array<float, kBlackmanHarrisTable + 1>& blackman_harris_inverse() {
    static const std::array<float, kBlackmanHarrisTable + 1> table = [] {
        std::array<float, kBlackmanHarrisTable + 1> t{};
        for (int i = 0; i <= kBlackmanHarrisTable; ++i) {
            const float u = float(i) / kBlackmanHarrisTable;
            float lo = 0, hi = 1;
            for (int k = 0; k < 40; ++k) {
                const float mid = 0.5f * (lo + hi);
                (blackman_harris_cdf(mid) < u ? lo : hi) = mid;
            }
            t[size_t(i)] = 0.5f * (lo + hi);
        }
        t[0] = 0;
        t[kBlackmanHarrisTable] = 1;
        return t;
    }();
    return table;
}

float sample_blackman_harris(float u) {
    const auto& table = blackman_harris_inverse();
    const float pos = clamp(u, 0.0f, 1.0f) * kBlackmanHarrisTable;
    const int i = std::min(int(pos), kBlackmanHarrisTable - 1);
    const float f = pos - float(i);
    const float t = table[size_t(i)] * (1 - f) + table[size_t(i) + 1] * f;
    return (t - 0.5f) * kBlackmanHarrisWidth;
}

constexpr int kSplatTable = 1024;

// The weights at u = i / kSplatTable, from the deterministic cosine (the same table on every
// machine).
const std::array<SplatWeights, kSplatTable + 1>& splat_table() {
    static const std::array<SplatWeights, kSplatTable + 1> table = [] {
        std::array<SplatWeights, kSplatTable + 1> t{};
        for (int i = 0; i <= kSplatTable; ++i) {
            const float u = float(i) / kSplatTable;
            t[size_t(i)] = {{blackman_harris_filter(u + 0.5f), blackman_harris_filter(u - 0.5f),
                             blackman_harris_filter(u - 1.5f)}};
        }
        return t;
    }();
    return table;
}

}  // namespace

float blackman_harris_filter(float x) {
    if (!(std::abs(x) <= 0.5f * kBlackmanHarrisWidth)) return 0;
    constexpr float k2Pi = 2 * kPi;
    const float t = x / kBlackmanHarrisWidth + 0.5f;
    return std::max(0.0f, 0.35875f - 0.48829f * det::cos(k2Pi * t) +
                              0.14128f * det::cos(2 * k2Pi * t) -
                              0.01168f * det::cos(3 * k2Pi * t));
}

Vec2f sample_blackman_harris_filter(Vec2f u) {
    return {sample_blackman_harris(u.x), sample_blackman_harris(u.y)};
}

SplatWeights blackman_harris_splat(float u) {
    const auto& table = splat_table();
    const float pos = clamp(u, 0.0f, 1.0f) * kSplatTable;
    const int i = std::min(int(pos), kSplatTable - 1);
    const float f = pos - float(i);
    const SplatWeights& a = table[size_t(i)];
    const SplatWeights& b = table[size_t(i) + 1];
    return {{a.w[0] * (1 - f) + b.w[0] * f, a.w[1] * (1 - f) + b.w[1] * f,
             a.w[2] * (1 - f) + b.w[2] * f}};
}

Distribution1D::Distribution1D(std::vector<float> weights) : weights_(std::move(weights)) {
    cdf_.resize(weights_.size() + 1);
    cdf_[0] = 0;
    for (size_t i = 0; i < weights_.size(); ++i) {
        weights_[i] = std::max(weights_[i], 0.0f);
        cdf_[i + 1] = cdf_[i] + weights_[i];
    }
    total_ = float(cdf_.back());
}

size_t Distribution1D::sample_discrete(float u, float* pmf_out, float* remapped) const {
    double target = double(u) * cdf_.back();
    // The first bin whose upper CDF edge exceeds the target (skips empty bins).
    size_t i = size_t(std::upper_bound(cdf_.begin() + 1, cdf_.end(), target) - (cdf_.begin() + 1));
    i = std::min(i, weights_.size() - 1);
    while (i > 0 && weights_[i] == 0) --i;
    if (pmf_out) *pmf_out = pmf(i);
    if (remapped) {
        double w = weights_[i];
        float r = w > 0 ? float((target - cdf_[i]) / w) : 0.0f;
        *remapped = std::min(std::max(r, 0.0f), kOneMinusEpsilon);
    }
    return i;
}

float Distribution1D::sample_continuous(float u, float* pdf_out, size_t* bin) const {
    float remapped;
    float p;
    size_t i = sample_discrete(u, &p, &remapped);
    if (bin) *bin = i;
    if (pdf_out) *pdf_out = p * float(weights_.size());
    return std::min((float(i) + remapped) / float(weights_.size()), kOneMinusEpsilon);
}

float Distribution1D::pdf_continuous(float x) const {
    if (weights_.empty()) return 0;
    size_t i = std::min(size_t(std::max(x, 0.0f) * weights_.size()), weights_.size() - 1);
    return pmf(i) * float(weights_.size());
}

Distribution2D::Distribution2D(const std::vector<float>& weights, int nu, int nv)
    : nu_(nu), nv_(nv) {
    std::vector<float> row_sums(nv);
    conditional_.reserve(nv);
    for (int v = 0; v < nv; ++v) {
        std::vector<float> row(weights.begin() + size_t(v) * nu,
                               weights.begin() + size_t(v + 1) * nu);
        conditional_.emplace_back(std::move(row));
        row_sums[v] = conditional_.back().total();
    }
    marginal_ = Distribution1D(std::move(row_sums));
}

Vec2f Distribution2D::sample(Vec2f u, float* pdf_out) const {
    float pdf_v, pdf_u;
    size_t row;
    float v = marginal_.sample_continuous(u.y, &pdf_v, &row);
    float uu = conditional_[row].sample_continuous(u.x, &pdf_u);
    if (pdf_out) *pdf_out = pdf_v * pdf_u;
    return {uu, v};
}

float Distribution2D::pdf(Vec2f p) const {
    if (nv_ == 0) return 0;
    int row = std::min(int(std::max(p.y, 0.0f) * nv_), nv_ - 1);
    return marginal_.pdf_continuous(p.y) * conditional_[row].pdf_continuous(p.x);
}

}  // namespace yafrid
