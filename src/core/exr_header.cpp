// read_exr_header(): walks an OpenEXR file's header the way OpenEXR 3.1 reads it, before OpenEXR
// opens the file. OpenEXR reads an attribute of a type it knows by the type's own layout, not by
// the size the header gives (a "box2i" declared as 1 byte is still read as 16), allocates an
// attribute of a type it does not know, a preview image and each string of a string vector at
// the size the bytes declare, and sizes its offset table and line or tile buffers from the data
// window, compression and tile description. So every attribute is checked here against its
// type's layout and the bytes the file has, and what OpenEXR will allocate is bounded by the
// file's size, or by a fixed limit for its working buffers.
#include <fmt/format.h>

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <map>
#include <optional>
#include <string>

#include "core/image.h"

namespace yafrid {
namespace {

// The largest line or tile buffer (uncompressed, all channels) OpenEXR may be made to allocate.
constexpr int64_t kMaxChunkBytes = int64_t(256) << 20;
constexpr int kMaxChannels = 1024;

// The fixed sizes of the types OpenEXR 3.1 registers (ImfHeader.cpp); the others of its types
// ("string", "stringvector", "floatvector", "chlist", "preview") are checked by their contents,
// and "idmanifest" (a zlib stream with its declared unpacked size) is refused.
const std::map<std::string, int32_t>& fixed_sizes() {
    static const std::map<std::string, int32_t> sizes = {
        {"box2i", 16},
        {"box2f", 16},
        {"v2i", 8},
        {"v2f", 8},
        {"v2d", 16},
        {"v3i", 12},
        {"v3f", 12},
        {"v3d", 24},
        {"int", 4},
        {"float", 4},
        {"double", 8},
        {"m33f", 36},
        {"m33d", 72},
        {"m44f", 64},
        {"m44d", 128},
        {"compression", 1},
        {"lineOrder", 1},
        {"envmap", 1},
        {"deepImageState", 1},
        {"tiledesc", 9},
        {"chromaticities", 32},
        {"keycode", 28},
        {"timecode", 8},
        {"rational", 8},
    };
    return sizes;
}

// Scan lines per chunk of each compression (NO, RLE, ZIPS, ZIP, PIZ, PXR24, B44, B44A, DWAA,
// DWAB).
constexpr int kLinesPerChunk[] = {1, 1, 1, 16, 32, 16, 32, 32, 32, 256};

class HeaderReader {
  public:
    HeaderReader(const std::filesystem::path& path, int64_t file_bytes)
        : in_(path, std::ios::binary), file_bytes_(file_bytes) {}
    bool is_open() const { return bool(in_); }
    int64_t left() const { return file_bytes_ - at_; }

    bool u8(uint8_t& v) {
        char c;
        if (!in_.get(c)) return false;
        ++at_;
        v = uint8_t(c);
        return true;
    }
    bool le32(int32_t& v) {
        unsigned char b[4];
        if (!in_.read(reinterpret_cast<char*>(b), 4)) return false;
        at_ += 4;
        v = int32_t(uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 |
                    uint32_t(b[3]) << 24);
        return true;
    }
    // A NUL-terminated name of at most `max` characters (OpenEXR's limit: 31, or 255 with the
    // long-names flag).
    bool name(std::string& s, size_t max) {
        s.clear();
        for (uint8_t c; u8(c);) {
            if (c == 0) return true;
            if (s.size() >= max) return false;
            s.push_back(char(c));
        }
        return false;
    }
    bool skip(int64_t n) {
        if (n > left()) return false;
        in_.seekg(n, std::ios::cur);
        at_ += n;
        return bool(in_);
    }
    int64_t at() const { return at_; }

  private:
    std::ifstream in_;
    int64_t file_bytes_;
    int64_t at_ = 0;
};

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

// Levels of a mip- or rip-map side (OpenEXR's rounding: 0 down, 1 up).
int levels_of(int64_t side, int rounding) {
    int levels = 1;
    for (int64_t s = side; s > 1; ++levels) s = rounding ? (s + 1) / 2 : s / 2;
    return levels;
}

int64_t level_side(int64_t side, int level, int rounding) {
    int64_t s = rounding ? (side + (int64_t(1) << level) - 1) >> level : side >> level;
    return std::max<int64_t>(1, s);
}

}  // namespace

Result<ExrHeader> read_exr_header(const std::filesystem::path& path) {
    auto bad = [&](const std::string& why) -> Error {
        return Error(ErrorCode::kParse, fmt::format("{}: cannot read EXR: {}", path.string(), why));
    };
    std::error_code ec;
    const int64_t file_bytes = int64_t(std::filesystem::file_size(path, ec));
    if (ec) return bad("cannot read its size");
    HeaderReader in(path, file_bytes);
    if (!in.is_open()) return bad("cannot open the file");

    int32_t magic = 0, version = 0;
    if (!in.le32(magic) || magic != 20000630) return bad("not an OpenEXR file");
    if (!in.le32(version)) return bad("truncated header");
    if ((version & 0xff) != 2) return bad(fmt::format("file format version {}", version & 0xff));
    if (version & 0x1800) return bad("multi-part and deep files are not supported");
    const bool tiled = version & 0x200;
    // OpenEXR 3.1 reads names of up to 255 characters whatever the long-names flag says.
    const size_t max_name = 255;

    std::optional<std::pair<int64_t, int64_t>> window;
    std::optional<int> compression;
    std::optional<std::pair<int64_t, int64_t>> tile;
    int level_mode = 0, rounding = 0;
    int bytes_per_pixel = -1;
    for (int attributes = 0;; ++attributes) {
        if (attributes == 10000) return bad("over 10000 header attributes");
        std::string name, type;
        if (!in.name(name, max_name)) return bad("truncated header or too long a name");
        if (name.empty()) break;
        int32_t size = 0;
        if (!in.name(type, max_name) || !in.le32(size) || size < 0)
            return bad("truncated header or too long a type name");
        if (size > in.left())
            return bad(fmt::format("header attribute '{}' declares {} bytes, the file has {} left",
                                   name, size, in.left()));
        auto wrong = [&](const std::string& what) {
            return bad(fmt::format("header attribute '{}' of type {}: {}", name, type, what));
        };
        const int64_t end = in.at() + size;
        if (auto fixed = fixed_sizes().find(type); fixed != fixed_sizes().end()) {
            if (size != fixed->second)
                return wrong(fmt::format("{} bytes, the type has {}", size, fixed->second));
            if (name == "dataWindow" && type == "box2i") {
                int32_t box[4];
                for (int32_t& v : box)
                    if (!in.le32(v)) return bad("truncated header");
                window = {int64_t(box[2]) - box[0] + 1, int64_t(box[3]) - box[1] + 1};
            } else if (name == "compression" && type == "compression") {
                uint8_t c = 0;
                if (!in.u8(c)) return bad("truncated header");
                if (c >= std::size(kLinesPerChunk))
                    return wrong(fmt::format("unknown value {}", c));
                compression = c;
            } else if (name == "tiles" && type == "tiledesc") {
                int32_t x = 0, y = 0;
                uint8_t mode = 0;
                if (!in.le32(x) || !in.le32(y) || !in.u8(mode)) return bad("truncated header");
                level_mode = mode & 0xf;
                rounding = mode >> 4;
                if (x < 1 || y < 1 || level_mode > 2 || rounding > 1)
                    return wrong(fmt::format("tiles of {} x {}, mode {}", x, y, int(mode)));
                tile = {x, y};
            }
        } else if (type == "chlist") {
            // name, pixel type (int), pLinear (byte), 3 reserved bytes, x and y sampling (ints);
            // an empty name ends the list.
            int channels = 0, bytes = 0;
            for (std::string channel;;) {
                if (!in.name(channel, 255) || in.at() > end) return wrong("truncated list");
                if (channel.empty()) break;
                int32_t pixel_type = 0, xs = 0, ys = 0;
                if (!in.le32(pixel_type) || !in.skip(4) || !in.le32(xs) || !in.le32(ys) ||
                    in.at() > end)
                    return wrong("truncated list");
                if (pixel_type < 0 || pixel_type > 2 || xs < 1 || ys < 1)
                    return wrong(fmt::format("channel '{}' of type {}, sampling {} x {}", channel,
                                             pixel_type, xs, ys));
                if (++channels > kMaxChannels)
                    return wrong(fmt::format("over {} channels", kMaxChannels));
                bytes += pixel_type == 1 ? 2 : 4;
            }
            if (in.at() != end)
                return wrong(
                    fmt::format("{} bytes, the list has {}", size, size - (end - in.at())));
            if (name == "channels") bytes_per_pixel = bytes;
        } else if (type == "preview") {
            int32_t w = 0, h = 0;
            if (size < 8 || !in.le32(w) || !in.le32(h)) return wrong("truncated preview");
            const int64_t texels = (int64_t(size) - 8) / 4;  // what the bytes hold
            if (w < 0 || h < 0 || (int64_t(size) - 8) % 4 != 0 ||
                (h == 0 ? texels != 0 : (w > texels / h || int64_t(w) * h != texels)))
                return wrong(
                    fmt::format("a {} x {} preview in {} bytes", uint32_t(w), uint32_t(h), size));
        } else if (type == "stringvector") {
            while (in.at() < end) {
                int32_t n = 0;
                if (!in.le32(n) || n < 0 || n > end - in.at() || !in.skip(n))
                    return wrong("a string longer than the attribute");
            }
            if (in.at() != end) return wrong("truncated string");
        } else if (type == "floatvector") {
            if (size % 4) return wrong(fmt::format("{} bytes, not a whole number of floats", size));
        } else if (type == "idmanifest") {
            return wrong("ID manifests are not supported");
        }
        // "string" and types OpenEXR does not know (kept as opaque bytes) take `size` bytes.
        if (in.at() > end) return bad("truncated header");
        if (!in.skip(end - in.at())) return bad("truncated header");
    }

    if (!window) return bad("no dataWindow in the header");
    if (!compression) return bad("no compression in the header");
    if (bytes_per_pixel < 0) return bad("no channels in the header");
    ExrHeader header;
    header.width = window->first;
    header.height = window->second;
    header.bytes_per_pixel = std::max(1, bytes_per_pixel);
    if (header.width < 1 || header.height < 1 || header.width > INT32_MAX ||
        header.height > INT32_MAX)
        return bad(fmt::format("data window of {} x {} pixels", header.width, header.height));

    // The offset table (8 bytes a chunk) follows the header: its size is bounded by the file's.
    const int64_t max_chunks = std::max<int64_t>(0, in.left()) / 8;
    if (tiled) {
        if (!tile) return bad("a tiled file without a tile description");
        auto tiles_of = [&](int64_t w, int64_t h) {
            return ceil_div(w, tile->first) * ceil_div(h, tile->second);
        };
        int64_t chunks = 0;
        if (level_mode == 0) {
            chunks = tiles_of(header.width, header.height);
        } else if (level_mode == 1) {
            const int levels = levels_of(std::max(header.width, header.height), rounding);
            for (int l = 0; l < levels && chunks <= max_chunks; ++l)
                chunks += tiles_of(level_side(header.width, l, rounding),
                                   level_side(header.height, l, rounding));
        } else {
            int64_t across = 0, down = 0;
            for (int l = 0; l < levels_of(header.width, rounding); ++l)
                across += ceil_div(level_side(header.width, l, rounding), tile->first);
            for (int l = 0; l < levels_of(header.height, rounding); ++l)
                down += ceil_div(level_side(header.height, l, rounding), tile->second);
            chunks = across > max_chunks || down > max_chunks || across > max_chunks / down
                         ? max_chunks + 1
                         : across * down;
        }
        header.chunks = chunks;
        const int64_t texels = tile->first * tile->second;
        header.chunk_bytes = texels > kMaxChunkBytes ? texels : texels * header.bytes_per_pixel;
        // Reading a tiled file through InputFile (read_exr) caches a whole row of tiles for each
        // of the frame buffer's channels (three floats a pixel).
        const int64_t row = header.width * tile->second;
        header.chunk_bytes = std::max(
            header.chunk_bytes, row > kMaxChunkBytes ? row : row * int64_t(3 * sizeof(float)));
    } else {
        const int lines = kLinesPerChunk[*compression];
        header.chunks = ceil_div(header.height, lines);
        header.chunk_bytes = header.width * lines * header.bytes_per_pixel;
    }
    if (header.chunks > max_chunks)
        return bad(fmt::format("{} chunks declared, but the file has room for the offsets of {}",
                               header.chunks, max_chunks));
    if (header.chunk_bytes > kMaxChunkBytes)
        return bad(fmt::format("a chunk of {} bytes uncompressed, over the limit of {}",
                               header.chunk_bytes, kMaxChunkBytes));
    return header;
}

}  // namespace yafrid
