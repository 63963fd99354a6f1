// load_texture_file(): PNG/JPEG (8-bit) through stb_image, Radiance .hdr and OpenEXR as floats.
#include <stb_image.h>

#include <algorithm>
#include <cctype>
#include <climits>
#include <cmath>
#include <memory>

#include "core/image.h"
#include "scene/importers.h"
#include "util/files.h"

namespace yafrid {

namespace {

std::string lowercase_extension(const std::filesystem::path& path) {
    std::string ext = path.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return ext;
}

// read_text_file() and read_binary_file() expect a regular file: a directory or a FIFO would throw
// or block, so those are refused first.
Status check_regular_file(const std::filesystem::path& path) {
    std::error_code ec;
    if (std::filesystem::exists(path, ec) && !std::filesystem::is_regular_file(path, ec)) {
        return make_error(ErrorCode::kInvalidArgument, "{}: not a regular file", path.string());
    }
    return {};
}

const char* stb_reason() {
    const char* reason = stbi_failure_reason();
    return reason ? reason : "unknown error";
}

struct StbFree {
    void operator()(void* p) const { stbi_image_free(p); }
};

// HDR texels feed light-sampling distributions: one NaN or inf poisons them (the environment
// would vanish), so those are refused. Negative radiance is meaningless, but lossy EXR
// compression leaves small negative values beside dark texels: those become 0, with a warning.
Status check_float_texels(const std::filesystem::path& path, TextureDesc& tex) {
    size_t negative = 0;
    float lowest = 0;
    for (size_t i = 0; i < tex.texels_f.size(); ++i) {
        float& v = tex.texels_f[i];
        if (!std::isfinite(v)) {
            size_t pixel = i / size_t(tex.channels);
            return make_error(ErrorCode::kParse,
                              "{}: pixel ({}, {}) channel {} is {}; HDR texels must be finite",
                              path.string(), pixel % size_t(tex.width), pixel / size_t(tex.width),
                              i % size_t(tex.channels), v);
        }
        if (v < 0) {
            ++negative;
            lowest = std::min(lowest, v);
            v = 0;
        }
    }
    if (negative > 0) {
        tex.warning = fmt::format("{}: {} negative texel values (down to {:g}) clamped to 0",
                                  path.string(), negative, lowest);
    }
    return {};
}

}  // namespace

Status check_texture_size(const std::string& where, int64_t width, int64_t height,
                          int64_t bytes_per_texel, int64_t file_bytes) {
    if (width < 1 || height < 1)
        return make_error(ErrorCode::kParse, "{}: image of {} x {} texels", where, width, height);
    constexpr int64_t kFloor = int64_t(256) << 20;
    constexpr int64_t kRatio = 1024;
    // Below 2^27 texels of at most 16 bytes nothing overflows.
    if (width > kMaxTextureTexels || height > kMaxTextureTexels ||
        width * height > kMaxTextureTexels)
        return make_error(ErrorCode::kUnsupported,
                          "{}: {} x {} texels, over the limit of {} texels per texture", where,
                          width, height, kMaxTextureTexels);
    int64_t decoded = width * height * bytes_per_texel;
    int64_t allowed = std::max(kFloor, file_bytes > kFloor / kRatio ? file_bytes * kRatio : 0);
    if (decoded > allowed)
        return make_error(ErrorCode::kUnsupported,
                          "{}: {} x {} texels would take {} bytes from a file of {} bytes (at most "
                          "{} bytes, or {} times the file's size)",
                          where, width, height, decoded, file_bytes, kFloor, kRatio);
    return {};
}

Result<TextureDesc> load_texture_file(const std::filesystem::path& path) {
    TextureDesc tex;
    tex.name = path.filename().string();
    const std::string ext = lowercase_extension(path);
    YAFRID_TRY(check_regular_file(path));
    std::error_code size_ec;
    const int64_t file_bytes = int64_t(std::filesystem::file_size(path, size_ec));

    if (ext == ".exr") {
        // The header's data window, checked before a pixel is allocated.
        auto header = read_exr_header(path);
        if (!header.ok()) return header.error();
        YAFRID_TRY(check_texture_size(path.string(), header->width, header->height, 12,
                                      size_ec ? 0 : file_bytes));
        Result<Image> image = read_exr(path);
        if (!image.ok()) return image.error();
        tex.width = image->width();
        tex.height = image->height();
        tex.channels = 3;
        tex.texels_f.reserve(image->pixels().size() * 3);
        for (const Rgb& p : image->pixels()) {
            tex.texels_f.push_back(p.x);
            tex.texels_f.push_back(p.y);
            tex.texels_f.push_back(p.z);
        }
        YAFRID_TRY(check_float_texels(path, tex));
        return tex;
    }

    Result<std::vector<uint8_t>> bytes = read_binary_file(path);
    if (!bytes.ok()) return bytes.error();
    if (bytes->size() > static_cast<size_t>(INT_MAX)) {
        return make_error(ErrorCode::kUnsupported, "{}: image file of {} bytes is too large",
                          path.string(), bytes->size());
    }
    const auto* data = bytes->data();
    const int size = static_cast<int>(bytes->size());
    int w = 0, h = 0, file_channels = 0;

    // Radiance files keep linear floats; anything else stb decodes (PNG, JPEG, BMP, TGA) keeps
    // its 8-bit texels and channel count.
    int declared_channels = 0;
    if (!stbi_info_from_memory(data, size, &w, &h, &declared_channels)) {
        return make_error(ErrorCode::kParse, "{}: cannot decode image: {}", path.string(),
                          stb_reason());
    }
    const bool hdr = ext == ".hdr" || stbi_is_hdr_from_memory(data, size);
    YAFRID_TRY(check_texture_size(path.string(), w, h, hdr ? 12 : std::max(1, declared_channels),
                                  int64_t(bytes->size())));
    if (hdr) {
        std::unique_ptr<float, StbFree> pixels(
            stbi_loadf_from_memory(data, size, &w, &h, &file_channels, 3));
        if (!pixels) {
            return make_error(ErrorCode::kParse, "{}: cannot decode HDR image: {}", path.string(),
                              stb_reason());
        }
        tex.width = w;
        tex.height = h;
        tex.channels = 3;
        tex.texels_f.assign(pixels.get(), pixels.get() + size_t(w) * size_t(h) * 3);
        YAFRID_TRY(check_float_texels(path, tex));
        return tex;
    }

    std::unique_ptr<unsigned char, StbFree> pixels(
        stbi_load_from_memory(data, size, &w, &h, &file_channels, 0));
    if (!pixels) {
        return make_error(ErrorCode::kParse, "{}: cannot decode image: {}", path.string(),
                          stb_reason());
    }
    if (file_channels < 1 || file_channels > 4) {
        return make_error(ErrorCode::kUnsupported, "{}: image has {} channels (1 to 4 supported)",
                          path.string(), file_channels);
    }
    tex.width = w;
    tex.height = h;
    tex.channels = file_channels;
    tex.texels.assign(pixels.get(), pixels.get() + size_t(w) * size_t(h) * size_t(file_channels));
    return tex;
}

}  // namespace yafrid
