// read_exr_header(): files OpenEXR itself writes (scan lines, tiles, mip- and rip-maps) pass and
// give their sizes; forged headers that would make OpenEXR 3.1 allocate far more than the file
// holds are refused, each with what is wrong, before OpenEXR opens them.
#include <ImfRgbaFile.h>
#include <ImfTiledRgbaFile.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "core/image.h"
#include "util/files.h"

namespace yafrid {
namespace {

namespace fs = std::filesystem;

class ExrHeaderTest : public ::testing::Test {
  protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("yafrid-exr-header-test-" + std::to_string(::getpid()));
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }

    fs::path write(const std::string& name, const std::string& bytes) {
        fs::path p = dir_ / name;
        EXPECT_TRUE(write_binary_file(p, bytes.data(), bytes.size()).ok());
        return p;
    }
    // The message read_exr_header() and read_exr() give for the file (they must agree).
    std::string refusal(const fs::path& p) {
        auto header = read_exr_header(p);
        auto image = read_exr(p);
        EXPECT_FALSE(header.ok());
        EXPECT_FALSE(image.ok());
        if (header.ok() || image.ok()) return "";
        EXPECT_EQ(header.error().message, image.error().message);
        return header.error().message;
    }
    fs::path dir_;
};

void put32(std::string& s, int32_t v) { s.append(reinterpret_cast<const char*>(&v), 4); }

// A scan-line header built by hand: magic, version, attributes, the end of the header, and room
// for `offsets` entries of the offset table.
struct Forged {
    int32_t version = 2;
    std::string attributes;
    void add(const std::string& name, const std::string& type, const std::string& value) {
        add_sized(name, type, int32_t(value.size()), value);
    }
    void add_sized(const std::string& name, const std::string& type, int32_t size,
                   const std::string& value) {
        attributes += name + '\0' + type + '\0';
        put32(attributes, size);
        attributes += value;
    }
    std::string bytes(int offsets = 4) const {
        std::string s;
        put32(s, 20000630);
        put32(s, version);
        s += attributes;
        s += '\0';
        s.append(size_t(offsets) * 8, '\0');
        return s;
    }
};

std::string box(int32_t x0, int32_t y0, int32_t x1, int32_t y1) {
    std::string s;
    for (int32_t v : {x0, y0, x1, y1}) put32(s, v);
    return s;
}

std::string rgb_channels() {
    std::string s;
    for (const char* name : {"B", "G", "R"}) {
        s += std::string(name) + '\0';
        put32(s, 2);  // FLOAT
        s.append(4, '\0');
        put32(s, 1);
        put32(s, 1);
    }
    return s + '\0';
}

// The attributes a valid 4 x 4 scan-line file needs.
Forged minimal(int32_t width = 4, int32_t height = 4, char compression = 0) {
    Forged f;
    f.add("channels", "chlist", rgb_channels());
    f.add("compression", "compression", std::string(1, compression));
    f.add("dataWindow", "box2i", box(0, 0, width - 1, height - 1));
    f.add("displayWindow", "box2i", box(0, 0, width - 1, height - 1));
    return f;
}

TEST_F(ExrHeaderTest, FilesOpenExrWritesPassWithTheirSizes) {
    fs::path scan = dir_ / "scan.exr";
    ASSERT_TRUE(write_exr(scan, Image(7, 5)).ok());
    auto header = read_exr_header(scan);
    ASSERT_TRUE(header.ok()) << header.error().message;
    EXPECT_EQ(header->width, 7);
    EXPECT_EQ(header->height, 5);
    EXPECT_EQ(header->bytes_per_pixel, 12);

    std::vector<Imf::Rgba> pixels(64 * 40, Imf::Rgba(0.5f, 0.25f, 1.0f, 1.0f));
    for (auto [mode, chunks] : {std::pair{Imf::ONE_LEVEL, 6}, std::pair{Imf::MIPMAP_LEVELS, 13},
                                std::pair{Imf::RIPMAP_LEVELS, 8 * 9}}) {
        fs::path tiled = dir_ / ("tiled" + std::to_string(int(mode)) + ".exr");
        {
            Imf::TiledRgbaOutputFile out(tiled.c_str(), 64, 40, 32, 16, mode, Imf::ROUND_DOWN,
                                         Imf::WRITE_RGBA);
            out.setFrameBuffer(pixels.data(), 1, 64);
            for (int ly = 0; ly < out.numYLevels(); ++ly)
                for (int lx = 0; lx < out.numXLevels(); ++lx) {
                    if (mode != Imf::RIPMAP_LEVELS && lx != ly) continue;
                    out.writeTiles(0, out.numXTiles(lx) - 1, 0, out.numYTiles(ly) - 1, lx, ly);
                }
        }
        auto t = read_exr_header(tiled);
        ASSERT_TRUE(t.ok()) << t.error().message;
        EXPECT_EQ(t->width, 64);
        EXPECT_EQ(t->height, 40);
        EXPECT_EQ(t->bytes_per_pixel, 8);  // RGBA halves
        EXPECT_EQ(t->chunks, chunks) << mode;
        auto image = read_exr(tiled);
        ASSERT_TRUE(image.ok()) << image.error().message;
        EXPECT_EQ(image->at(3, 3).x, 0.5f);
    }

    // The hand-made header is itself valid: OpenEXR reads it (zero offsets: its pixels fail).
    auto forged = read_exr_header(write("forged.exr", minimal().bytes()));
    ASSERT_TRUE(forged.ok()) << forged.error().message;
    EXPECT_EQ(forged->chunks, 4);
}

// A data window that does not start at the origin (here at -1, -2) reads into the image's own
// pixels (the base pointer offset once overflowed, found by fuzzing).
TEST_F(ExrHeaderTest, ADataWindowAtANegativeOriginReads) {
    fs::path p = dir_ / "shifted.exr";
    const Imath::Box2i window(Imath::V2i(-1, -2), Imath::V2i(2, 1));
    std::vector<Imf::Rgba> pixels(16);
    for (int i = 0; i < 16; ++i) pixels[i] = Imf::Rgba(float(i), 0.0f, 1.0f, 1.0f);
    {
        Imf::RgbaOutputFile out(p.c_str(), window, window, Imf::WRITE_RGBA);
        // The buffer's pixel (x, y) of the window is pixels[(y + 2) * 4 + (x + 1)].
        out.setFrameBuffer(pixels.data() + 1 + 2 * 4, 1, 4);
        out.writePixels(4);
    }
    auto image = read_exr(p);
    ASSERT_TRUE(image.ok()) << image.error().message;
    ASSERT_EQ(image->width(), 4);
    ASSERT_EQ(image->height(), 4);
    for (int i = 0; i < 16; ++i) EXPECT_EQ(image->at(i % 4, i / 4).x, float(i)) << i;
}

TEST_F(ExrHeaderTest, AKnownTypeMustHaveItsOwnSize) {
    // OpenEXR reads a box2i as 16 bytes whatever the header says, so the next attribute's bytes
    // would be read as something else than what a size-trusting walk sees.
    Forged f = minimal();
    f.add_sized("screenWindowCenter", "v2f", 1, "x");
    EXPECT_NE(
        refusal(write("short.exr", f.bytes()))
            .find("header attribute 'screenWindowCenter' of type v2f: 1 bytes, the type has 8"),
        std::string::npos);
}

TEST_F(ExrHeaderTest, DeclaredSizesBeyondTheFileAreRefused) {
    Forged opaque = minimal();
    opaque.add_sized("junk", "mystery", int32_t(1) << 30, "abc");
    EXPECT_NE(refusal(write("opaque.exr", opaque.bytes()))
                  .find("header attribute 'junk' declares 1073741824 bytes, the file has"),
              std::string::npos);

    // A 65535 x 65535 preview (16 GiB of RGBA bytes) in 8 bytes.
    Forged preview = minimal();
    std::string dims;
    put32(dims, 65535);
    put32(dims, 65535);
    preview.add("preview", "preview", dims);
    EXPECT_NE(refusal(write("preview.exr", preview.bytes()))
                  .find("header attribute 'preview' of type preview: a 65535 x 65535 preview in "
                        "8 bytes"),
              std::string::npos);

    // A string vector whose one string says it is 1 GiB long.
    Forged strings = minimal();
    std::string sv;
    put32(sv, int32_t(1) << 30);
    sv += "ab";
    strings.add("views", "stringvector", sv);
    EXPECT_NE(refusal(write("strings.exr", strings.bytes()))
                  .find("header attribute 'views' of type stringvector: a string longer than "
                        "the attribute"),
              std::string::npos);

    // A channel list longer than its declared size.
    Forged channels;
    channels.add_sized("channels", "chlist", 5, rgb_channels());
    EXPECT_NE(refusal(write("channels.exr", channels.bytes())).find("channels"), std::string::npos);
}

TEST_F(ExrHeaderTest, TablesAndBuffersLargerThanTheFileAllowsAreRefused) {
    // 2^24 lines, one a chunk: an offset table of 128 MiB in a file of a few hundred bytes.
    EXPECT_NE(refusal(write("tall.exr", minimal(1, 1 << 24).bytes()))
                  .find("16777216 chunks declared, but the file has room for the offsets of 4"),
              std::string::npos);

    // One line of 2^24 pixels in DWAB's chunks of 256 lines: a 48-GiB line buffer.
    EXPECT_NE(refusal(write("wide.exr", minimal(1 << 24, 1, 9).bytes(1)))
                  .find("a chunk of 51539607552 bytes uncompressed, over the limit"),
              std::string::npos);

    // Tiles of 1 x 1 in a rip-map of 4096 x 4096.
    Forged rip = minimal(4096, 4096);
    rip.version |= 0x200;
    std::string desc;
    put32(desc, 1);
    put32(desc, 1);
    desc += char(2);  // RIPMAP_LEVELS, rounding down
    rip.add("tiles", "tiledesc", desc);
    EXPECT_NE(refusal(write("rip.exr", rip.bytes())).find("chunks declared, but the file has"),
              std::string::npos);

    // One line of 2^21 pixels in tiles of 8192 x 1024: 256 tiles (their offsets fit), but reading
    // it caches a row of tiles, 2^31 pixels, for each channel.
    Forged row = minimal(1 << 21, 1);
    row.version |= 0x200;
    std::string wide_tiles;
    put32(wide_tiles, 8192);
    put32(wide_tiles, 1024);
    wide_tiles += char(0);  // ONE_LEVEL
    row.add("tiles", "tiledesc", wide_tiles);
    EXPECT_NE(refusal(write("row.exr", row.bytes(256))).find("uncompressed, over the limit"),
              std::string::npos);

    Forged untiled = minimal();
    untiled.version |= 0x200;
    EXPECT_NE(refusal(write("untiled.exr", untiled.bytes()))
                  .find("a tiled file without a tile description"),
              std::string::npos);

    Forged multi = minimal();
    multi.version |= 0x1000;
    EXPECT_NE(refusal(write("multi.exr", multi.bytes()))
                  .find("multi-part and deep files are not supported"),
              std::string::npos);
}

}  // namespace
}  // namespace yafrid
