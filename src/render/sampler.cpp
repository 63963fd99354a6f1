// Owen-scrambled Sobol samples.
#include "render/sampler.h"

namespace yafrid {

namespace {

inline uint32_t reverse_bits(uint32_t x) {
    x = __builtin_bswap32(x);
    x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);
    x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);
    return ((x >> 4) & 0x0f0f0f0fu) | ((x & 0x0f0f0f0fu) << 4);
}

// Laine-Karras style permutation: an Owen scramble of a bit-reversed integer.
inline uint32_t laine_karras_permutation(uint32_t x, uint32_t seed) {
    x += seed;
    x ^= x * 0x6c50b47cu;
    x ^= x * 0xb82f1e52u;
    x ^= x * 0xc7afe638u;
    x ^= x * 0x8d22f6e6u;
    return x;
}

inline uint32_t nested_uniform_scramble(uint32_t x, uint32_t seed) {
    return reverse_bits(laine_karras_permutation(reverse_bits(x), seed));
}

// The second Sobol dimension, the (0,2)-sequence partner of van der Corput: the XOR of the
// direction numbers of the index's set bits, looked up a byte at a time.
struct SobolDim1Tables {
    uint32_t byte[4][256];
    SobolDim1Tables() {
        uint32_t direction[32];
        uint32_t v = 1u << 31;
        for (int bit = 0; bit < 32; ++bit, v ^= v >> 1) direction[bit] = v;
        for (int b = 0; b < 4; ++b) {
            for (uint32_t value = 0; value < 256; ++value) {
                uint32_t r = 0;
                for (int bit = 0; bit < 8; ++bit)
                    if (value & (1u << bit)) r ^= direction[b * 8 + bit];
                byte[b][value] = r;
            }
        }
    }
};
const SobolDim1Tables kSobolDim1;

inline uint32_t sobol_dim1(uint32_t index) {
    return kSobolDim1.byte[0][index & 0xff] ^ kSobolDim1.byte[1][(index >> 8) & 0xff] ^
           kSobolDim1.byte[2][(index >> 16) & 0xff] ^ kSobolDim1.byte[3][index >> 24];
}

inline float to_unit_float(uint32_t x) {
    // Top 24 bits, so the result is exactly representable and strictly below 1.
    return float(x >> 8) * 0x1p-24f;
}

inline uint32_t random_bits(uint32_t pixel_seed, uint32_t index, uint32_t dimension) {
    return hash_u32(pixel_seed ^ (index * 0x9e3779b1u) ^ (dimension * 0x85ebca77u));
}

}  // namespace

PixelSampler::PixelSampler(int px, int py, uint32_t frame, uint32_t seed)
    : pixel_seed_(hash_combine(
          hash_combine(hash_combine(hash_u32(seed), uint32_t(px)), uint32_t(py)), frame)) {
    for (uint32_t d = 0; d < kSobolDimensions; ++d) {
        uint32_t dim_seed = hash_combine(pixel_seed_, d);
        seeds_[d][0] = hash_combine(dim_seed, 0x51ed270bu);
        seeds_[d][1] = hash_combine(dim_seed, 1);
        seeds_[d][2] = hash_combine(dim_seed, 2);
    }
}

float PixelSampler::get_1d_at(uint32_t dim, uint32_t sample) const {
    if (dim >= kSobolDimensions) return to_unit_float(random_bits(pixel_seed_, sample, dim));
    uint32_t index = nested_uniform_scramble(sample, seeds_[dim][0]);
    // Sobol dimension 0 is the bit-reversed index, so scrambling it needs one reversal.
    return to_unit_float(reverse_bits(laine_karras_permutation(index, seeds_[dim][1])));
}

Vec2f PixelSampler::get_2d_at(uint32_t dim, uint32_t sample) const {
    if (dim >= kSobolDimensions) {
        return {to_unit_float(random_bits(pixel_seed_, sample, dim)),
                to_unit_float(random_bits(pixel_seed_, sample, dim + 1))};
    }
    uint32_t index = nested_uniform_scramble(sample, seeds_[dim][0]);
    uint32_t x = reverse_bits(laine_karras_permutation(index, seeds_[dim][1]));
    uint32_t y = nested_uniform_scramble(sobol_dim1(index), seeds_[dim][2]);
    return {to_unit_float(x), to_unit_float(y)};
}

}  // namespace yafrid
