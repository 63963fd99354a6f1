// Float RGB images, pixel regions, and the EXR/PNG writers.
#pragma once

#include <algorithm>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/vecmath.h"
#include "util/error.h"

namespace yafrid {

// A half-open pixel rectangle [x0, x1) x [y0, y1); y grows downwards, (0,0) is top-left.
struct Region {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    int width() const { return x1 - x0; }
    int height() const { return y1 - y0; }
    long long area() const { return static_cast<long long>(width()) * height(); }
    bool empty() const { return x1 <= x0 || y1 <= y0; }
    bool contains(int x, int y) const { return x >= x0 && x < x1 && y >= y0 && y < y1; }
    bool operator==(const Region&) const = default;
    std::string to_string() const;
};

// Parses "X0,Y0,X1,Y1".
Result<Region> parse_region(const std::string& text);

// The pixels in both (empty when they do not overlap).
inline Region intersect_regions(const Region& a, const Region& b) {
    return {std::max(a.x0, b.x0), std::max(a.y0, b.y0), std::min(a.x1, b.x1), std::min(a.y1, b.y1)};
}

// `r` grown by `by` pixels on every side, within a width x height frame.
inline Region grow_region(const Region& r, int by, int width, int height) {
    return {std::max(0, r.x0 - by), std::max(0, r.y0 - by), std::min(width, r.x1 + by),
            std::min(height, r.y1 + by)};
}

// How a render's samples become pixels (render/sampling.h): splatted into the 3 x 3 pixels
// around each (the default), or importance sampled, each sample in its own pixel.
enum class PixelFilter { kSplat, kImportance };
const char* pixel_filter_name(PixelFilter f);  // "splat", "importance"
std::optional<PixelFilter> parse_pixel_filter(std::string_view name);

// The pixels a render of `r` traces: with splatting, r and the ring of one pixel around it, whose
// samples reach r's pixels through the filter; else r.
inline Region traced_region(const Region& r, int width, int height, PixelFilter f) {
    return grow_region(r, f == PixelFilter::kSplat ? 1 : 0, width, height);
}

// Linear float RGB pixels, row-major, top row first.
class Image {
  public:
    Image() = default;
    Image(int width, int height)
        : width_(width), height_(height), pixels_(size_t(width) * height) {}

    int width() const { return width_; }
    int height() const { return height_; }
    Rgb& at(int x, int y) { return pixels_[size_t(y) * width_ + x]; }
    const Rgb& at(int x, int y) const { return pixels_[size_t(y) * width_ + x]; }
    const std::vector<Rgb>& pixels() const { return pixels_; }
    std::vector<Rgb>& pixels() { return pixels_; }

    // The pixels of `region` (in this image's coordinates) as a new image.
    Image crop(const Region& region) const;
    Rgb mean() const;

  private:
    int width_ = 0, height_ = 0;
    std::vector<Rgb> pixels_;
};

// OpenEXR, half-free: 32-bit float RGB, ZIP compression; in memory or to a file.
Result<std::string> encode_exr(const Image& image);
Status write_exr(const std::filesystem::path& path, const Image& image);
Result<Image> read_exr(const std::filesystem::path& path);
// What an OpenEXR file's header declares, read and checked before OpenEXR opens the file
// (exr_header.cpp): OpenEXR 3.1 allocates what a header declares (attributes, the offset table,
// line and tile buffers) before it reads the bytes, so a file of a few hundred bytes could make
// it take gigabytes. read_exr() calls this first.
struct ExrHeader {
    int64_t width = 0, height = 0;  // of the data window
    int bytes_per_pixel = 0;        // all channels together
    int64_t chunks = 0;             // entries of the offset table (lines or tiles)
    int64_t chunk_bytes = 0;        // the largest chunk, uncompressed
};
Result<ExrHeader> read_exr_header(const std::filesystem::path& path);

// 8-bit sRGB PNG. `exposure` is in stops (pixel * 2^exposure before the sRGB curve).
Result<std::string> encode_png(const Image& image, float exposure = 0);
Status write_png(const std::filesystem::path& path, const Image& image, float exposure = 0);

// The floor under a reference value's square in relative errors: relMSE weighs each squared
// error by 1 / (reference² + kRelMseFloor), so black pixels do not divide by zero.
inline constexpr double kRelMseFloor = 0.01;

// Two renders of one frame compared as displayed: clamped to [0, 1] and sRGB-encoded (as the PNG),
// so that a few unbounded fireflies do not decide the figures by themselves. PSNR in dB (infinite
// when equal), relMSE = mean of (a - ref)^2 / (ref^2 + kRelMseFloor), and the largest difference.
struct DisplayedDifference {
    double psnr = 0, rel_mse = 0, max_abs = 0;
};
// a and ref must have the same size.
DisplayedDifference compare_displayed(const Image& a, const Image& ref);
// |a - b| of the displayed values times `scale`, stored so that its PNG shows it: a PNG value of
// 255 is a displayed difference of 1 / scale or more (the paper's Figure 7 f).
Image difference_image(const Image& a, const Image& b, float scale);

float linear_to_srgb(float v);
float srgb_to_linear(float v);
// lround(linear_to_srgb(v) * 255) by table: the 8-bit code of a PNG's channel.
uint8_t linear_to_srgb8(float v);

}  // namespace yafrid
