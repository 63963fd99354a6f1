// Image encodings: the 8-bit sRGB table equals the formula it replaces for every input, and the
// PNG and EXR encoders' bytes decode to the image (within 8-bit quantisation for the PNG).
#include "core/image.h"

#include <gtest/gtest.h>
#include <png.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>

namespace yafrid {
namespace {

uint8_t by_formula(float v) { return uint8_t(std::lround(linear_to_srgb(v) * 255.0f)); }

TEST(ImageTest, TheSrgbTableEqualsTheFormulaOnEveryFloatFromZeroToOne) {
    // Every 37th bit pattern of [0, 1] (~28 million floats), and both sides of every boundary.
    for (uint32_t bits = 0; bits <= 0x3f800000u; bits += 37) {
        float v;
        std::memcpy(&v, &bits, sizeof v);
        ASSERT_EQ(linear_to_srgb8(v), by_formula(v)) << v;
    }
    for (int k = 1; k < 256; ++k) {
        float mid = srgb_to_linear((float(k) - 0.5f) / 255.0f);
        for (float v = std::nextafter(mid, 0.0f), i = 0; i < 64; ++i, v = std::nextafter(v, 1.0f))
            ASSERT_EQ(linear_to_srgb8(v), by_formula(v)) << v;
    }
}

TEST(ImageTest, TheSrgbTableClampsAndMapsNonFiniteToBlack) {
    EXPECT_EQ(linear_to_srgb8(-1.0f), 0);
    EXPECT_EQ(linear_to_srgb8(0.0f), 0);
    EXPECT_EQ(linear_to_srgb8(1.0f), 255);
    EXPECT_EQ(linear_to_srgb8(7.5f), 255);
    EXPECT_EQ(linear_to_srgb8(std::numeric_limits<float>::infinity()), 255);
    EXPECT_EQ(linear_to_srgb8(std::numeric_limits<float>::quiet_NaN()), 0);
}

TEST(ImageTest, EncodedPngAndExrDecodeToTheImage) {
    Image im(37, 5);
    for (int y = 0; y < im.height(); ++y)
        for (int x = 0; x < im.width(); ++x)
            im.at(x, y) = Rgb(float(x) / 36.0f, float(y) / 4.0f, 0.25f);
    auto exr = encode_exr(im);
    ASSERT_TRUE(exr.ok());
    auto path = std::filesystem::temp_directory_path() /
                ("yafrid-image-test-" + std::to_string(::getpid()) + ".exr");
    {
        std::FILE* f = std::fopen(path.c_str(), "wb");
        ASSERT_NE(f, nullptr);
        ASSERT_EQ(std::fwrite(exr->data(), 1, exr->size(), f), exr->size());
        std::fclose(f);
    }
    auto back = read_exr(path);
    std::filesystem::remove(path);
    ASSERT_TRUE(back.ok()) << back.error().message;
    ASSERT_EQ(back->width(), 37);
    EXPECT_EQ(std::memcmp(back->pixels().data(), im.pixels().data(), im.pixels().size() * 12), 0);

    auto png = encode_png(im);
    ASSERT_TRUE(png.ok());
    png_image img;
    std::memset(&img, 0, sizeof img);
    img.version = PNG_IMAGE_VERSION;
    ASSERT_TRUE(png_image_begin_read_from_memory(&img, png->data(), png->size()));
    img.format = PNG_FORMAT_RGB;
    std::vector<uint8_t> rgb(PNG_IMAGE_SIZE(img));
    ASSERT_TRUE(png_image_finish_read(&img, nullptr, rgb.data(), 0, nullptr));
    ASSERT_EQ(img.width, 37u);
    for (int y = 0; y < im.height(); ++y)
        for (int x = 0; x < im.width(); ++x)
            for (int c = 0; c < 3; ++c)
                ASSERT_EQ(rgb[(size_t(y) * 37 + x) * 3 + c], by_formula(im.at(x, y)[c]));
}

}  // namespace
}  // namespace yafrid
