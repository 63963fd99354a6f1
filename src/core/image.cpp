// Float RGB images and their EXR/PNG files.
#include "core/image.h"

#include <ImfArray.h>
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfIO.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <png.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "core/detmath.h"
#include "util/check.h"
#include "util/files.h"

namespace yafrid {

std::string Region::to_string() const { return fmt::format("{},{},{},{}", x0, y0, x1, y1); }

const char* pixel_filter_name(PixelFilter f) {
    return f == PixelFilter::kImportance ? "importance" : "splat";
}

std::optional<PixelFilter> parse_pixel_filter(std::string_view name) {
    if (name == "splat") return PixelFilter::kSplat;
    if (name == "importance") return PixelFilter::kImportance;
    return std::nullopt;
}

Result<Region> parse_region(const std::string& text) {
    Region r;
    char extra = 0;
    if (std::sscanf(text.c_str(), "%d,%d,%d,%d%c", &r.x0, &r.y0, &r.x1, &r.y1, &extra) != 4) {
        return make_error(ErrorCode::kInvalidArgument,
                          "region '{}' is not X0,Y0,X1,Y1 (four integers)", text);
    }
    if (r.x0 < 0 || r.y0 < 0 || r.empty()) {
        return make_error(ErrorCode::kInvalidArgument,
                          "region '{}' is empty or negative: need 0 <= X0 < X1 and 0 <= Y0 < Y1",
                          text);
    }
    return r;
}

Image Image::crop(const Region& region) const {
    Image out(region.width(), region.height());
    for (int y = 0; y < region.height(); ++y)
        for (int x = 0; x < region.width(); ++x) out.at(x, y) = at(region.x0 + x, region.y0 + y);
    return out;
}

Rgb Image::mean() const {
    double r = 0, g = 0, b = 0;
    for (const Rgb& p : pixels_) {
        r += p.x;
        g += p.y;
        b += p.z;
    }
    double n = pixels_.empty() ? 1.0 : double(pixels_.size());
    return Rgb(float(r / n), float(g / n), float(b / n));
}

float linear_to_srgb(float v) {
    if (!(v > 0)) return 0;  // also maps NaN to 0
    if (v >= 1) return 1;
    return v <= 0.0031308f ? 12.92f * v : 1.055f * det::pow(v, 1.0f / 2.4f) - 0.055f;
}

float srgb_to_linear(float v) {
    return v <= 0.04045f ? v / 12.92f : det::pow((v + 0.055f) / 1.055f, 2.4f);
}

uint8_t linear_to_srgb8(float v) {
    // thresholds[k]: the least float whose 8-bit sRGB code is k + 1 or more, found once by
    // bisection over the bit patterns of positive floats (which order like the floats), so the
    // table gives exactly what lround(linear_to_srgb(v) * 255) gives, without a pow per channel.
    static const std::array<float, 255> thresholds = [] {
        std::array<float, 255> t{};
        auto code = [](float x) { return std::lround(linear_to_srgb(x) * 255.0f); };
        for (int k = 1; k <= 255; ++k) {
            uint32_t lo = 0, hi = 0x3f800000u;  // 0 and 1.0f: code(1) = 255
            while (lo < hi) {
                uint32_t mid = lo + (hi - lo) / 2;
                float x;
                std::memcpy(&x, &mid, sizeof x);
                if (code(x) >= k) {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            std::memcpy(&t[size_t(k - 1)], &lo, sizeof lo);
        }
        return t;
    }();
    if (!(v > 0)) return 0;  // also NaN
    return uint8_t(std::upper_bound(thresholds.begin(), thresholds.end(), v) - thresholds.begin());
}

namespace {

// An EXR written into memory.
class StringOStream : public Imf::OStream {
  public:
    StringOStream() : Imf::OStream("memory") {}
    void write(const char c[], int n) override {
        if (pos_ + size_t(n) > out_.size()) out_.resize(pos_ + size_t(n));
        std::memcpy(out_.data() + pos_, c, size_t(n));
        pos_ += size_t(n);
    }
    uint64_t tellp() override { return pos_; }
    void seekp(uint64_t pos) override { pos_ = size_t(pos); }
    std::string take() { return std::move(out_); }

  private:
    std::string out_;
    size_t pos_ = 0;
};

void append_png_bytes(png_structp png, png_bytep data, png_size_t n) {
    static_cast<std::string*>(png_get_io_ptr(png))->append(reinterpret_cast<char*>(data), n);
}
void flush_png_bytes(png_structp) {}

}  // namespace

Result<std::string> encode_exr(const Image& image) {
    try {
        Imf::Header header(image.width(), image.height());
        header.compression() = Imf::ZIP_COMPRESSION;
        for (const char* c : {"R", "G", "B"}) header.channels().insert(c, Imf::Channel(Imf::FLOAT));
        StringOStream out;
        {
            Imf::OutputFile file(out, header);
            Imf::FrameBuffer fb;
            char* base = reinterpret_cast<char*>(const_cast<Rgb*>(image.pixels().data()));
            size_t xs = sizeof(Rgb), ys = sizeof(Rgb) * image.width();
            fb.insert("R", Imf::Slice(Imf::FLOAT, base, xs, ys));
            fb.insert("G", Imf::Slice(Imf::FLOAT, base + sizeof(float), xs, ys));
            fb.insert("B", Imf::Slice(Imf::FLOAT, base + 2 * sizeof(float), xs, ys));
            file.setFrameBuffer(fb);
            file.writePixels(image.height());
        }  // the file's destructor writes the line offset table
        return out.take();
    } catch (const std::exception& e) {
        return make_error(ErrorCode::kInternal, "cannot encode EXR: {}", e.what());
    }
}

Status write_exr(const std::filesystem::path& path, const Image& image) {
    auto bytes = encode_exr(image);
    if (!bytes.ok()) return bytes.error().with_context(path.string());
    return write_binary_file(path, bytes->data(), bytes->size());
}

Result<Image> read_exr(const std::filesystem::path& path) {
    if (auto header = read_exr_header(path); !header.ok()) return header.error();
    try {
        Imf::InputFile file(path.c_str());
        Imath::Box2i dw = file.header().dataWindow();
        int64_t w64 = int64_t(dw.max.x) - dw.min.x + 1, h64 = int64_t(dw.max.y) - dw.min.y + 1;
        // 2^30 pixels (12 GiB as floats) is beyond any frame we render or texture we take.
        if (w64 < 1 || h64 < 1 || w64 * h64 > (int64_t(1) << 30))
            return make_error(ErrorCode::kUnsupported,
                              "{}: EXR data window of {} x {} pixels is empty or too large",
                              path.string(), w64, h64);
        int w = int(w64), h = int(h64);
        Image image(w, h);
        Imf::FrameBuffer fb;
        // Slice::Make offsets the base pointer by the data window's origin without the pointer
        // arithmetic overflowing (a window at -1 once did, which UBSan reports).
        char* base = reinterpret_cast<char*>(image.pixels().data());
        const size_t xs = sizeof(Rgb), ys = sizeof(Rgb) * size_t(w);
        auto slice = [&](int channel) {
            return Imf::Slice::Make(Imf::FLOAT, base + channel * sizeof(float), dw, xs, ys);
        };
        const Imf::ChannelList& channels = file.header().channels();
        bool has_rgb =
            channels.findChannel("R") && channels.findChannel("G") && channels.findChannel("B");
        if (has_rgb) {
            fb.insert("R", slice(0));
            fb.insert("G", slice(1));
            fb.insert("B", slice(2));
        } else if (channels.findChannel("Y")) {
            fb.insert("Y", slice(0));
        } else {
            return make_error(ErrorCode::kUnsupported, "{}: EXR has no R,G,B or Y channels",
                              path.string());
        }
        file.setFrameBuffer(fb);
        file.readPixels(dw.min.y, dw.max.y);
        if (!has_rgb)
            for (Rgb& p : image.pixels()) p = Rgb(p.x);
        return image;
    } catch (const std::exception& e) {
        return make_error(ErrorCode::kParse, "{}: cannot read EXR: {}", path.string(), e.what());
    }
}

Result<std::string> encode_png(const Image& image, float exposure) {
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png ? png_create_info_struct(png) : nullptr;
    if (!png || !info) {
        png_destroy_write_struct(&png, &info);
        return make_error(ErrorCode::kInternal, "libpng: out of memory");
    }
    std::string out;
    std::vector<uint8_t> row(size_t(image.width()) * 3);
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        return make_error(ErrorCode::kInternal, "cannot encode PNG");
    }
    png_set_write_fn(png, &out, &append_png_bytes, &flush_png_bytes);
    png_set_IHDR(png, info, image.width(), image.height(), 8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_set_sRGB(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
    png_write_info(png, info);
    float scale = det::pow(2.0f, exposure);
    for (int y = 0; y < image.height(); ++y) {
        for (int x = 0; x < image.width(); ++x) {
            const Rgb& p = image.at(x, y);
            for (int c = 0; c < 3; ++c) row[size_t(x) * 3 + c] = linear_to_srgb8(p[c] * scale);
        }
        png_write_row(png, row.data());
    }
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    return out;
}

Status write_png(const std::filesystem::path& path, const Image& image, float exposure) {
    auto bytes = encode_png(image, exposure);
    if (!bytes.ok()) return bytes.error().with_context(path.string());
    return write_binary_file(path, bytes->data(), bytes->size());
}

DisplayedDifference compare_displayed(const Image& a, const Image& ref) {
    YAFRID_CHECK(a.width() == ref.width() && a.height() == ref.height());
    double se = 0, rel = 0, max_abs = 0;
    size_t n = a.pixels().size() * 3;
    for (size_t i = 0; i < a.pixels().size(); ++i) {
        for (int c = 0; c < 3; ++c) {
            double x = linear_to_srgb(a.pixels()[i][c]);
            double r = linear_to_srgb(ref.pixels()[i][c]);
            se += (x - r) * (x - r);
            rel += (x - r) * (x - r) / (r * r + kRelMseFloor);
            max_abs = std::max(max_abs, std::abs(x - r));
        }
    }
    DisplayedDifference d;
    double mse = n ? se / double(n) : 0.0;
    d.psnr = mse > 0 ? 10 * std::log10(1.0 / mse) : INFINITY;
    d.rel_mse = n ? rel / double(n) : 0.0;
    d.max_abs = max_abs;
    return d;
}

Image difference_image(const Image& a, const Image& b, float scale) {
    YAFRID_CHECK(a.width() == b.width() && a.height() == b.height());
    Image diff(a.width(), a.height());
    for (size_t i = 0; i < diff.pixels().size(); ++i) {
        for (int c = 0; c < 3; ++c) {
            float d = std::abs(linear_to_srgb(a.pixels()[i][c]) - linear_to_srgb(b.pixels()[i][c]));
            diff.pixels()[i][c] = srgb_to_linear(std::min(d * scale, 1.0f));
        }
    }
    return diff;
}

}  // namespace yafrid
