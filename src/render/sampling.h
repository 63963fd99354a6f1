// Warps from the unit square to directions and shapes, and piecewise-constant distributions.
#pragma once

#include <vector>

#include "core/vecmath.h"

namespace yafrid {

Vec2f sample_uniform_disk_concentric(Vec2f u);
Vec3f sample_cosine_hemisphere(Vec2f u);
inline float cosine_hemisphere_pdf(float cos_theta) { return std::max(cos_theta, 0.0f) * kInvPi; }
Vec3f sample_uniform_sphere(Vec2f u);
constexpr float kUniformSpherePdf = 1.0f / (4.0f * kPi);
// Barycentrics (b0, b1) of a uniformly distributed point in a triangle.
Vec2f sample_uniform_triangle(Vec2f u);
// The pixel filter: Blackman-Harris as Cycles' default "1.5 px" one, which spans 3 pixels (Cycles
// doubles the width it is given), separable in x and y. Its standard deviation is 0.43 px, and its
// shifted copies sum to within 7 % of a constant, so a sharp bright edge keeps nearly its total
// whatever its sub-pixel position (with a 1.5-pixel span they vary ninefold, and 2.3 % of the
// Cornell box's light, its lamp's edges, went missing).
//
// Two ways to apply it (RenderSettings::pixel_filter):
// - splatted (the default): a sample falls uniformly in its pixel and counts, with the window's
//   weight, in the 3 x 3 pixels whose windows reach it; a pixel is the weighted mean of the
//   samples of its 3 x 3 neighbourhood. Every sample serves 9 pixels, and the Cornell box's relMSE
//   at 64 spp is 2.3 times lower (bench/RESULTS.md). A render of a region traces a ring of one
//   pixel around it too.
// - importance sampled: a sample falls as the window says and counts in its own pixel only. The
//   pixels' noise is independent, and a region traces nothing outside it: for very small work
//   units, where the ring would cost more than it gives.
inline constexpr float kBlackmanHarrisWidth = 3.0f;
float blackman_harris_filter(float x);  // the window at x pixels from the centre (unnormalized)
// An offset from the pixel centre, in x and y, distributed as the window (a tabulated inverse CDF).
Vec2f sample_blackman_harris_filter(Vec2f u);
// A sample at u in [0, 1) across its pixel (x or y): its weights in the pixel before (w[0]), its
// own (w[1]) and the next (w[2]), the window at u + 0.5, u - 0.5 and u - 1.5 pixels from their
// centres, interpolated from a table.
struct SplatWeights {
    float w[3];
};
SplatWeights blackman_harris_splat(float u);

inline float power_heuristic(float pdf_a, float pdf_b) {
    float a = pdf_a * pdf_a, b = pdf_b * pdf_b;
    if (std::isinf(a)) return 1;
    return a + b > 0 ? a / (a + b) : 0;
}

// A piecewise-constant 1D distribution over [0, 1) with a CDF and binary search.
class Distribution1D {
  public:
    Distribution1D() = default;
    explicit Distribution1D(std::vector<float> weights);
    size_t size() const { return weights_.size(); }
    float total() const { return total_; }
    // Picks a bin with probability weight / total. `pmf` receives that probability; `remapped`
    // (if non-null) the position of u within the bin, in [0, 1).
    size_t sample_discrete(float u, float* pmf, float* remapped = nullptr) const;
    float pmf(size_t i) const { return total_ > 0 ? weights_[i] / total_ : 0; }
    // Continuous: returns x in [0,1) and the density at x.
    float sample_continuous(float u, float* pdf, size_t* bin = nullptr) const;
    float pdf_continuous(float x) const;

  private:
    std::vector<float> weights_;
    std::vector<double> cdf_;
    float total_ = 0;
};

// A piecewise-constant 2D distribution over [0,1)^2 (rows are v, columns u).
class Distribution2D {
  public:
    Distribution2D() = default;
    Distribution2D(const std::vector<float>& weights, int nu, int nv);
    Vec2f sample(Vec2f u, float* pdf) const;
    float pdf(Vec2f p) const;

  private:
    std::vector<Distribution1D> conditional_;
    Distribution1D marginal_;
    int nu_ = 0, nv_ = 0;
};

}  // namespace yafrid
