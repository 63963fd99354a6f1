// Deterministic sample generation keyed by (pixel, sample index, frame, seed), never by thread or
// tile: a pixel's samples are the same whichever rectangle of the frame is rendered.
//
// The points are Owen-scrambled Sobol (0,2)-sequences, one 2D pair of dimensions at a time, with
// per-pixel, per-dimension hashed scrambles and index shuffling (Burley 2020, "Practical
// Hash-based Owen Scrambling").
#pragma once

#include <cstdint>

#include "core/vecmath.h"

namespace yafrid {

// Integer hash (a 32-bit finaliser in the style of MurmurHash3).
constexpr uint32_t hash_u32(uint32_t x) {
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}
constexpr uint32_t hash_combine(uint32_t seed, uint32_t v) {
    return hash_u32(seed ^ (v + 0x9e3779b9u + (seed << 6) + (seed >> 2)));
}

class PixelSampler {
  public:
    // Dimensions past this many are plain hashed random numbers: stratification matters most for
    // the pixel, the first light sample and the first bounce, and hashing is several times cheaper.
    static constexpr uint32_t kSobolDimensions = 8;

    PixelSampler(int px, int py, uint32_t frame, uint32_t seed);

    void start_sample(uint32_t index) {
        index_ = index;
        dimension_ = 0;
    }
    float get_1d() { return get_1d_at(dimension_++, index_); }
    Vec2f get_2d() {
        const uint32_t dim = dimension_;
        dimension_ += 2;
        return get_2d_at(dim, index_);
    }

    // Several draws of one kind at one path vertex (its n light samples): they take `count`
    // dimensions once, not once each, and draw i of n reads them at index index·n + i, so that the
    // n·spp points of the pixel are one stratified (0,2)-sequence. One draw (n = 1) is exactly
    // get_1d/get_2d. Without this, light samples past the first pushed the first bounce's
    // direction out of the Sobol dimensions: 2 or 4 light samples gave a noisier image than 1.
    uint32_t reserve(uint32_t count) {
        const uint32_t first = dimension_;
        dimension_ += count;
        return first;
    }
    uint32_t index() const { return index_; }
    float get_1d_at(uint32_t dim, uint32_t index) const;
    Vec2f get_2d_at(uint32_t dim, uint32_t index) const;

  private:
    uint32_t pixel_seed_;
    // Per-dimension scramble seeds (they depend on the pixel, not on the sample index):
    // [0] shuffles the index, [1] and [2] scramble the two coordinates.
    uint32_t seeds_[kSobolDimensions][3];
    uint32_t index_ = 0;
    uint32_t dimension_ = 0;
};

// Largest float below 1, so u * n never reaches n.
constexpr float kOneMinusEpsilon = 0x1.fffffep-1f;

}  // namespace yafrid
