// load_obj(): Wavefront OBJ geometry with its MTL material libraries.
//
// Geometry: v, vt, vn and f (triangles and polygons, fan-triangulated; v, v/vt, v//vn, v/vt/vn;
// negative indices count back from the latest element). o and g name meshes, usemtl picks the
// material; there is one MeshDesc per (object/group, material) pair (a pair that comes back later
// in the file adds to its earlier mesh), its vertices de-duplicated by the (v, vt, vn) triple. OBJ
// puts the texture origin at the bottom left and glTF at the top left, so v becomes 1 - v. Vertices
// without vn in a mesh where others have one get area-weighted face normals. mtllib names one or
// more files (whitespace-separated, so no spaces in names) relative to the OBJ's folder, which is
// also the sandbox root for every asset. s, l, p, curves and other directives are ignored.
//
// MTL -> MaterialDesc (a glTF metallic-roughness superset; OBJ has no physical convention):
//   every material         double_sided = true (OBJ has no winding convention), metallic = 0,
//                          base_color = Kd clamped to [0,1] (Kd absent: 0.8 grey, or white when
//                          map_Kd is given since the texture is multiplied by Kd).
//   Ns -> roughness        Phong to GGX: alpha = sqrt(2 / (Ns + 2)), roughness = sqrt(alpha).
// then the first of these four that matches:
//   1. glass: illum 4/6/7, d < 1 or Tr > 0
//                          transmission = 1 - d (d wins over Tr) or Tr, and 1 for illum 4/6/7
//                          when d and Tr let nothing through (d 1, as exporters write); thickness
//                          = 1 so the renderer treats it as a refracting volume, not a thin sheet;
//                          specular = 1; roughness from Ns (absent: 0); a black Kd takes Tf (or
//                          white) as the tint.
//   2. mirror: illum 3/5, Kd black, Ks > 0
//                          conductor: metallic = 1, base_color = Ks, roughness from Ns (absent: 0,
//                          a perfect mirror, as ray-traced reflection means).
//   3. Lambert: illum 0/1 or Ks black
//                          specular = 0: a pure Lambertian surface.
//   4. plastic: Ks > 0 (illum 2, the default)
//                          specular = max component of Ks clamped to [0,1] (so the layer fades out
//                          continuously as Ks goes to black), roughness from Ns (absent: Ns = 0).
// and for every material:
//   Ni                     ior = Ni when Ni > 1, else 1.5 (many exporters write a meaningless
//                          Ni 1, which would remove every reflection).
//   Ke                     emissive = Ke / m and emissive_strength = m, m = the max component of
//                          Ke, when m > 1 (values above 1 are preserved); otherwise emissive = Ke.
//   map_Kd                 base_color_texture; resolved relative to the MTL's folder (then the
//                          OBJ's), inside the sandbox; a missing file is an error. -clamp on sets
//                          clamp-to-edge wrapping; other options are skipped. Only the textures
//                          of materials in use are decoded.
// Ka, Tf (except as above), the other maps and the PBR extension (Pr, Pm, ...) are ignored.
// Keywords in MTL files are matched case-insensitively; backslashes in paths become slashes.
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string_view>
#include <unordered_map>
#include <utility>

#include "scene/importers.h"
#include "scene/text.h"
#include "util/files.h"

namespace yafrid {

namespace {

namespace fs = std::filesystem;

// Text Helpers

// Splits a file into logical lines: strips a UTF-8 byte order mark, "\r", and "#" comments, and
// joins a line that ends in a backslash with the next.
class LineReader {
  public:
    explicit LineReader(std::string_view text) : text_(text) {
        if (text_.substr(0, 3) == "\xEF\xBB\xBF") text_.remove_prefix(3);
    }

    // The next logical line into `out`; false at the end of the text.
    bool next(std::string& out) {
        out.clear();
        bool any = false;
        while (pos_ < text_.size()) {
            size_t end = text_.find('\n', pos_);
            if (end == std::string_view::npos) end = text_.size();
            std::string_view line = text_.substr(pos_, end - pos_);
            pos_ = end + 1;
            ++physical_line_;
            if (!any) line_ = physical_line_;
            any = true;
            if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
            if (size_t hash = line.find('#'); hash != std::string_view::npos) {
                line = line.substr(0, hash);
            }
            if (!line.empty() && line.back() == '\\') {
                line.remove_suffix(1);
                out.append(line);
                out.push_back(' ');
                continue;
            }
            out.append(line);
            return true;
        }
        return any;
    }

    // The 1-based number of the first physical line of the latest logical line.
    int line() const { return line_; }

  private:
    std::string_view text_;
    size_t pos_ = 0;
    int physical_line_ = 0;
    int line_ = 0;
};

using text::is_space;
using text::split_tokens;

// Calls directive(line, tokens) for every non-blank logical line of an OBJ or MTL text, keeping
// *line_number at that line for error messages; stops at the first error.
template <typename Directive>
Status for_each_directive(const std::string& text, int* line_number, Directive&& directive) {
    LineReader lines(text);
    std::string line;
    std::vector<std::string_view> tokens;
    while (lines.next(line)) {
        split_tokens(line, tokens);
        if (tokens.empty()) continue;
        *line_number = lines.line();
        YAFRID_TRY(directive(line, tokens));
    }
    return {};
}

std::string_view trim(std::string_view s) {
    while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
    while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
    return s;
}

// The text of `line` after its first token (the keyword), trimmed: names may contain spaces.
std::string rest_of_line(std::string_view line) {
    line = trim(line);
    size_t i = 0;
    while (i < line.size() && !is_space(line[i])) ++i;
    return std::string(trim(line.substr(i)));
}

std::string lowercase(std::string_view s) {
    std::string out(s);
    std::transform(out.begin(), out.end(), out.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return out;
}

bool parse_float(std::string_view s, float& out) {
    if (!s.empty() && s.front() == '+') s.remove_prefix(1);
    if (s.empty() || s.front() == '+') return false;
    auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
    return ec == std::errc() && end == s.data() + s.size() && std::isfinite(out);
}

bool parse_int(std::string_view s, long long& out) {
    if (!s.empty() && s.front() == '+') s.remove_prefix(1);
    if (s.empty() || s.front() == '+') return false;
    auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
    return ec == std::errc() && end == s.data() + s.size();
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

std::string to_slashes(std::string s) {
    std::replace(s.begin(), s.end(), '\\', '/');
    return s;
}

// MTL Parsing

struct MtlTexture {
    std::string written;  // as written in the MTL file, for names and messages
    fs::path resolved;    // canonical, inside the sandbox
    WrapMode wrap = WrapMode::kRepeat;
};

struct MtlMaterial {
    std::string name;
    std::optional<Rgb> kd, ks, ke, tf;
    std::optional<float> ns, ni, d, tr;
    int illum = 2;
    std::optional<MtlTexture> map_kd;
};

float roughness_from_ns(float ns) {
    float alpha = std::sqrt(2.0f / (std::max(ns, 0.0f) + 2.0f));
    return std::sqrt(alpha);
}

Rgb clamp01(const Rgb& c) {
    return {clamp(c.x, 0.0f, 1.0f), clamp(c.y, 0.0f, 1.0f), clamp(c.z, 0.0f, 1.0f)};
}

// The mapping documented at the top of this file.
MaterialDesc to_material_desc(const MtlMaterial& m) {
    MaterialDesc out;
    out.name = m.name;
    out.double_sided = true;
    out.metallic = 0.0f;
    const Rgb kd = clamp01(m.kd.value_or(Rgb(m.map_kd ? 1.0f : 0.8f)));
    const Rgb ks = clamp01(m.ks.value_or(Rgb(0.0f)));
    out.base_color = kd;

    float see_through = 0.0f;
    if (m.d) {
        see_through = 1.0f - *m.d;
    } else if (m.tr) {
        see_through = *m.tr;
    }
    see_through = clamp(see_through, 0.0f, 1.0f);
    const bool glass_illum = m.illum == 4 || m.illum == 6 || m.illum == 7;
    const bool glass = glass_illum || see_through > 0.0f;
    const bool mirror = (m.illum == 3 || m.illum == 5) && is_black(kd) && !is_black(ks);

    if (glass) {
        out.transmission = glass_illum && see_through == 0.0f ? 1.0f : see_through;
        out.thickness = 1.0f;
        out.specular = 1.0f;
        out.roughness = m.ns ? roughness_from_ns(*m.ns) : 0.0f;
        if (is_black(kd)) out.base_color = m.tf ? clamp01(*m.tf) : Rgb(1.0f);
    } else if (mirror) {
        out.metallic = 1.0f;
        out.base_color = ks;
        out.specular = 1.0f;
        out.roughness = m.ns ? roughness_from_ns(*m.ns) : 0.0f;
    } else if (m.illum == 0 || m.illum == 1 || is_black(ks)) {
        out.specular = 0.0f;
        out.roughness = 1.0f;
    } else {
        out.specular = max_component(ks);
        out.roughness = roughness_from_ns(m.ns.value_or(0.0f));
    }
    out.ior = m.ni && *m.ni > 1.0f ? *m.ni : 1.5f;

    const Rgb ke = max(m.ke.value_or(Rgb(0.0f)), Rgb(0.0f));
    const float peak = max_component(ke);
    if (peak > 1.0f) {
        out.emissive = ke / peak;
        out.emissive_strength = peak;
    } else {
        out.emissive = ke;
        out.emissive_strength = 1.0f;
    }
    return out;
}

// Reads one MTL library into `out` (a later newmtl of the same name, in this library or a later
// one, replaces an earlier one). `root` is the sandbox (the OBJ's folder); textures are resolved
// inside it.
class MtlReader {
  public:
    // `file` is the canonical path, `name` the one shown in messages.
    MtlReader(const fs::path& file, const std::string& name, const fs::path& root,
              std::map<std::string, MtlMaterial>& out, std::vector<std::string>* warnings,
              bool strict)
        : file_(file), name_(name), root_(root), out_(out), warnings_(warnings), strict_(strict) {}

    Status read() {
        YAFRID_TRY(check_regular_file(file_));
        Result<std::string> text = read_text_file(file_);
        if (!text.ok()) return text.error();
        std::error_code ec;
        fs::path canonical_root = fs::weakly_canonical(root_, ec);
        if (!ec) {
            folder_ = file_.parent_path().lexically_relative(canonical_root);
            if (folder_ == ".") folder_.clear();
        }
        YAFRID_TRY(for_each_directive(
            *text, &line_,
            [this](const std::string& line, const std::vector<std::string_view>& tokens) {
                return directive(line, tokens);
            }));
        flush();
        return {};
    }

  private:
    template <typename... Args>
    Error fail(fmt::format_string<Args...> f, Args&&... args) const {
        return Error(ErrorCode::kParse, fmt::format("{}:{}: ", name_, line_) +
                                            fmt::format(f, std::forward<Args>(args)...));
    }

    void flush() {
        if (current_) out_.insert_or_assign(current_->name, std::move(*current_));
        current_.reset();
    }

    Status directive(std::string_view line, const std::vector<std::string_view>& tokens) {
        const std::string key = lowercase(tokens[0]);
        if (key == "newmtl") {
            flush();
            std::string name = rest_of_line(line);
            if (name.empty()) return fail("newmtl needs a material name");
            current_.emplace();
            current_->name = std::move(name);
            return {};
        }
        static const std::set<std::string, std::less<>> kKnown = {
            "kd", "ks", "ke", "tf", "ns", "ni", "d", "tr", "illum", "map_kd"};
        if (!kKnown.count(key)) return {};  // Ka, other maps, PBR extensions: ignored
        if (!current_) return fail("'{}' comes before any newmtl", tokens[0]);
        MtlMaterial& m = *current_;
        if (key == "kd") return color(tokens, m.kd);
        if (key == "ks") return color(tokens, m.ks);
        if (key == "ke") return color(tokens, m.ke);
        if (key == "tf") return color(tokens, m.tf);
        if (key == "ns") return scalar(tokens, m.ns);
        if (key == "ni") return scalar(tokens, m.ni);
        if (key == "d") return scalar(tokens, m.d);
        if (key == "tr") return scalar(tokens, m.tr);
        if (key == "illum") {
            long long illum = 0;
            if (tokens.size() < 2 || !parse_int(tokens[1], illum) || illum < 0 || illum > 10) {
                return fail("illum needs an illumination model from 0 to 10, found '{}'",
                            tokens.size() < 2 ? std::string_view() : tokens[1]);
            }
            m.illum = static_cast<int>(illum);
            return {};
        }
        return texture(tokens, m.map_kd);
    }

    // "Kd r g b" or "Kd r" (grey).
    Status color(const std::vector<std::string_view>& tokens, std::optional<Rgb>& out) {
        if (tokens.size() >= 2 && (tokens[1] == "spectral" || tokens[1] == "xyz")) {
            return Error(ErrorCode::kUnsupported,
                         fmt::format("{}:{}: '{} {}' colours are not supported; give RGB values",
                                     name_, line_, tokens[0], tokens[1]));
        }
        if (tokens.size() != 2 && tokens.size() != 4) {
            return fail("{} needs 1 or 3 numbers, found {}", tokens[0], tokens.size() - 1);
        }
        float v[3];
        for (size_t i = 1; i < tokens.size(); ++i) {
            if (!parse_float(tokens[i], v[i - 1])) {
                return fail("bad number '{}' in {}", tokens[i], tokens[0]);
            }
        }
        out = tokens.size() == 2 ? Rgb(v[0]) : Rgb(v[0], v[1], v[2]);
        return {};
    }

    // "Ns 96", also "d -halo 0.5" (the halo option is ignored).
    Status scalar(const std::vector<std::string_view>& tokens, std::optional<float>& out) {
        size_t i = 1;
        if (i < tokens.size() && tokens[i] == "-halo") ++i;
        if (i + 1 != tokens.size()) return fail("{} needs one number", tokens[0]);
        float v = 0;
        if (!parse_float(tokens[i], v)) return fail("bad number '{}' in {}", tokens[i], tokens[0]);
        out = v;
        return {};
    }

    // "map_Kd [-options] file name.png": the options have fixed argument counts (-o, -s and -t
    // take one to three numbers); whatever follows them is the file name.
    Status texture(const std::vector<std::string_view>& tokens, std::optional<MtlTexture>& out) {
        static const std::map<std::string, int, std::less<>> kOptionArgs = {
            {"-blendu", 1}, {"-blendv", 1},  {"-bm", 1}, {"-boost", 1},  {"-cc", 1},
            {"-clamp", 1},  {"-imfchan", 1}, {"-mm", 2}, {"-texres", 1}, {"-type", 1},
            {"-o", 3},      {"-s", 3},       {"-t", 3}};
        MtlTexture tex;
        size_t i = 1;
        while (i < tokens.size() && tokens[i].size() > 1 && tokens[i][0] == '-') {
            auto it = kOptionArgs.find(tokens[i]);
            if (it == kOptionArgs.end()) break;  // not an option: a file name starting with '-'
            const bool numeric = it->first == "-o" || it->first == "-s" || it->first == "-t";
            if (it->first == "-clamp" && i + 1 < tokens.size()) {
                tex.wrap =
                    lowercase(tokens[i + 1]) == "on" ? WrapMode::kClampToEdge : WrapMode::kRepeat;
            }
            ++i;
            for (int n = 0; n < it->second && i < tokens.size(); ++n) {
                float ignored = 0;
                if (numeric && n > 0 && !parse_float(tokens[i], ignored)) break;
                ++i;
            }
        }
        if (i >= tokens.size()) return fail("{} needs a file name", tokens[0]);
        std::string written;
        for (size_t k = i; k < tokens.size(); ++k) {
            if (!written.empty()) written.push_back(' ');
            written.append(tokens[k]);
        }
        written = to_slashes(std::move(written));
        Result<fs::path> resolved = resolve(written);
        Status regular = resolved.ok() ? check_regular_file(*resolved) : Status(resolved.error());
        if (!regular.ok() && regular.error().code == ErrorCode::kNotFound && !strict_) {
            // A texture that did not travel with the file: the material keeps its colour.
            warnings_->push_back(
                fmt::format("{}:{}: {} '{}' not found; the material has no texture", name_, line_,
                            tokens[0], written));
            return {};
        }
        if (!regular.ok()) {
            return regular.error().with_context(
                fmt::format("{}:{}: {} '{}'", name_, line_, tokens[0], written));
        }
        tex.written = written;
        tex.resolved = std::move(*resolved);
        out = std::move(tex);
        return {};
    }

    // Relative to the MTL's folder first (the MTL convention), then to the OBJ's folder.
    Result<fs::path> resolve(const std::string& written) const {
        if (folder_.empty() || fs::path(written).is_absolute()) {
            return resolve_asset_path(root_, written);
        }
        Result<fs::path> beside =
            resolve_asset_path(root_, (folder_ / written).lexically_normal().string());
        if (beside.ok() || beside.error().code != ErrorCode::kNotFound) return beside;
        Result<fs::path> at_root = resolve_asset_path(root_, written);
        if (at_root.ok()) return at_root;
        return beside;
    }

    fs::path file_;
    std::string name_;
    fs::path root_;
    fs::path folder_;  // the MTL's folder relative to root_ ("" when the same)
    std::map<std::string, MtlMaterial>& out_;
    std::vector<std::string>* warnings_;
    bool strict_;
    std::optional<MtlMaterial> current_;
    int line_ = 0;
};

// OBJ Parsing

struct VertexKey {
    long long v = -1, vt = -1, vn = -1;
    bool operator==(const VertexKey&) const = default;
};

struct VertexKeyHash {
    size_t operator()(const VertexKey& k) const {
        size_t h = std::hash<long long>()(k.v);
        h ^= std::hash<long long>()(k.vt) + 0x9e3779b97f4a7c15ull + (h << 6) + (h >> 2);
        h ^= std::hash<long long>()(k.vn) + 0x9e3779b97f4a7c15ull + (h << 6) + (h >> 2);
        return h;
    }
};

struct MeshBuilder {
    MeshDesc mesh;
    std::string material;  // "" for the default material
    std::unordered_map<VertexKey, uint32_t, VertexKeyHash> vertex_of;
    std::vector<uint8_t> has_normal;
    size_t with_uv = 0, with_normal = 0;
};

// Gives the vertices of `mesh` that have no normal (has_normal[i] == 0) the area-weighted normal
// of their faces, keeping the normals the file gave.
void complete_normals(MeshDesc& mesh, const std::vector<uint8_t>& has_normal) {
    std::vector<Vec3f> acc(mesh.positions.size(), Vec3f(0.0f));
    for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
        uint32_t a = mesh.indices[t], b = mesh.indices[t + 1], c = mesh.indices[t + 2];
        Vec3f fn =
            cross(mesh.positions[b] - mesh.positions[a], mesh.positions[c] - mesh.positions[a]);
        for (uint32_t i : {a, b, c}) {
            if (!has_normal[i]) acc[i] += fn;
        }
    }
    for (size_t i = 0; i < acc.size(); ++i) {
        if (has_normal[i]) continue;
        float l = length(acc[i]);
        mesh.normals[i] = l > 0 ? acc[i] / l : Vec3f(0, 0, 1);
    }
}

class ObjReader {
  public:
    ObjReader(const fs::path& path, bool strict)
        : path_(path),
          root_(path.parent_path().empty() ? fs::path(".") : path.parent_path()),
          strict_(strict) {}

    Result<SceneDesc> read() {
        YAFRID_TRY(check_regular_file(path_));
        Result<std::string> text = read_text_file(path_);
        if (!text.ok()) return text.error();
        YAFRID_TRY(for_each_directive(
            *text, &line_,
            [this](const std::string& line, const std::vector<std::string_view>& tokens) {
                return directive(line, tokens);
            }));
        return finish();
    }

  private:
    template <typename... Args>
    Error fail(fmt::format_string<Args...> f, Args&&... args) const {
        return Error(ErrorCode::kParse, fmt::format("{}:{}: ", path_.string(), line_) +
                                            fmt::format(f, std::forward<Args>(args)...));
    }

    Status directive(std::string_view line, const std::vector<std::string_view>& tokens) {
        const std::string_view key = tokens[0];
        if (key == "v") {
            float p[3];
            YAFRID_TRY(numbers(tokens, 3, 3, p));
            positions_.push_back(Vec3f(p[0], p[1], p[2]));
        } else if (key == "vt") {
            float uv[2] = {0, 0};
            YAFRID_TRY(numbers(tokens, 1, 2, uv));
            texcoords_.push_back(Vec2f(uv[0], 1.0f - uv[1]));
        } else if (key == "vn") {
            float n[3];
            YAFRID_TRY(numbers(tokens, 3, 3, n));
            normals_.push_back(Vec3f(n[0], n[1], n[2]));
        } else if (key == "f") {
            return face(tokens);
        } else if (key == "o") {
            object_ = rest_of_line(line);
            group_.clear();
            current_ = -1;
        } else if (key == "g") {
            group_ = rest_of_line(line);
            current_ = -1;
        } else if (key == "usemtl") {
            material_ = rest_of_line(line);
            if (material_.empty()) return fail("usemtl needs a material name");
            first_use_.emplace(material_, line_);
            current_ = -1;
        } else if (key == "mtllib") {
            if (tokens.size() < 2) return fail("mtllib needs a file name");
            for (size_t i = 1; i < tokens.size(); ++i) YAFRID_TRY(mtllib(tokens[i]));
        }
        // s, l, p, curves, surfaces and anything else: nothing to do.
        return {};
    }

    // Reads `min`..`max` numbers after the keyword into out[] (extra values, such as w or vertex
    // colours, are ignored).
    Status numbers(const std::vector<std::string_view>& tokens, size_t min, size_t max,
                   float* out) {
        if (tokens.size() - 1 < min) {
            return fail("'{}' needs {} numbers, found {}", tokens[0], min, tokens.size() - 1);
        }
        for (size_t i = 0; i < max && i + 1 < tokens.size(); ++i) {
            if (!parse_float(tokens[i + 1], out[i])) {
                return fail("bad number '{}' in '{}'", tokens[i + 1], tokens[0]);
            }
        }
        return {};
    }

    Status mtllib(std::string_view name) {
        const std::string written = to_slashes(std::string(name));
        Result<fs::path> file = resolve_asset_path(root_, written);
        Status regular = file.ok() ? check_regular_file(*file) : Status(file.error());
        if (!regular.ok() && regular.error().code == ErrorCode::kNotFound && !strict_) {
            // The library did not travel with the file: its materials become the default one
            // (finish() names each).
            scene_.warnings.push_back(
                fmt::format("{}:{}: mtllib '{}' not found", path_.string(), line_, written));
            return {};
        }
        if (!regular.ok()) {
            return regular.error().with_context(
                fmt::format("{}:{}: mtllib '{}'", path_.string(), line_, written));
        }
        if (!mtl_files_.insert(file->string()).second) return {};
        MtlReader reader(*file, (path_.parent_path() / written).string(), root_, mtl_,
                         &scene_.warnings, strict_);
        return reader.read();
    }

    // One index of a face vertex, 1-based or negative (relative), as a 0-based index.
    Result<long long> index(std::string_view text, size_t count, const char* what,
                            const char* plural) const {
        long long i = 0;
        if (!parse_int(text, i)) return fail("bad {} index '{}' in 'f'", what, text);
        const long long n = static_cast<long long>(count);
        if (i == 0) return fail("{} index 0 is invalid (OBJ indices start at 1)", what);
        if (i > n || i < -n) {
            return fail("{} index {} is out of range (the file has {} {} so far)", what, i, n,
                        plural);
        }
        return i > 0 ? i - 1 : n + i;
    }

    // "v", "v/vt", "v//vn" or "v/vt/vn".
    Result<VertexKey> face_vertex(std::string_view text) const {
        std::string_view parts[3];
        size_t count = 0;
        size_t start = 0;
        while (true) {
            size_t slash = text.find('/', start);
            if (count == 3) return fail("bad face vertex '{}' (more than two '/')", text);
            parts[count++] =
                text.substr(start, slash == std::string_view::npos ? slash : slash - start);
            if (slash == std::string_view::npos) break;
            start = slash + 1;
        }
        if (parts[0].empty() || (count == 2 && parts[1].empty()) ||
            (count == 3 && parts[2].empty())) {
            return fail("bad face vertex '{}' (expected v, v/vt, v//vn or v/vt/vn)", text);
        }
        VertexKey key;
        Result<long long> v = index(parts[0], positions_.size(), "face", "vertices");
        if (!v.ok()) return v.error();
        key.v = *v;
        if (count >= 2 && !parts[1].empty()) {
            Result<long long> vt =
                index(parts[1], texcoords_.size(), "texture coordinate", "texture coordinates");
            if (!vt.ok()) return vt.error();
            key.vt = *vt;
        }
        if (count == 3) {
            Result<long long> vn = index(parts[2], normals_.size(), "normal", "normals");
            if (!vn.ok()) return vn.error();
            key.vn = *vn;
        }
        return key;
    }

    Status face(const std::vector<std::string_view>& tokens) {
        if (tokens.size() < 4) {
            return fail("a face needs at least 3 vertices, found {}", tokens.size() - 1);
        }
        MeshBuilder& b = builder();
        corners_.clear();
        for (size_t i = 1; i < tokens.size(); ++i) {
            Result<VertexKey> key = face_vertex(tokens[i]);
            if (!key.ok()) return key.error();
            auto [it, inserted] =
                b.vertex_of.try_emplace(*key, static_cast<uint32_t>(b.mesh.positions.size()));
            if (inserted) {
                if (b.mesh.positions.size() >= UINT32_MAX) {
                    return fail("mesh has more than {} vertices", UINT32_MAX);
                }
                b.mesh.positions.push_back(positions_[key->v]);
                b.mesh.uvs.push_back(key->vt >= 0 ? texcoords_[key->vt] : Vec2f());
                b.mesh.normals.push_back(key->vn >= 0 ? normals_[key->vn] : Vec3f(0.0f));
                b.has_normal.push_back(key->vn >= 0);
                b.with_uv += key->vt >= 0;
                b.with_normal += key->vn >= 0;
            }
            corners_.push_back(it->second);
        }
        for (size_t i = 1; i + 1 < corners_.size(); ++i) {
            b.mesh.indices.insert(b.mesh.indices.end(),
                                  {corners_[0], corners_[i], corners_[i + 1]});
        }
        return {};
    }

    std::string mesh_name() const {
        if (!object_.empty() && !group_.empty() && object_ != group_) {
            return object_ + "/" + group_;
        }
        if (!group_.empty()) return group_;
        if (!object_.empty()) return object_;
        return path_.stem().string();
    }

    MeshBuilder& builder() {
        if (current_ < 0) {
            std::string name = mesh_name();
            auto key = std::make_pair(name, material_);
            auto it = builder_of_.find(key);
            if (it == builder_of_.end()) {
                it = builder_of_.emplace(key, builders_.size()).first;
                builders_.emplace_back();
                builders_.back().mesh.name = std::move(name);
                builders_.back().material = material_;
            }
            current_ = static_cast<long long>(it->second);
        }
        return builders_[current_];
    }

    Result<int> material_index(const std::string& name) {
        if (auto it = material_of_.find(name); it != material_of_.end()) return it->second;
        MaterialDesc desc = to_material_desc(mtl_.at(name));
        if (const auto& tex = mtl_.at(name).map_kd) {
            Result<int> texture = texture_index(*tex);
            if (!texture.ok()) return texture.error();
            desc.base_color_texture.texture = *texture;
        }
        int index = static_cast<int>(scene_.materials.size());
        scene_.materials.push_back(std::move(desc));
        material_of_.emplace(name, index);
        return index;
    }

    Result<int> texture_index(const MtlTexture& tex) {
        // The same file with other wrapping is another texture.
        const std::string key =
            tex.resolved.string() + (tex.wrap == WrapMode::kRepeat ? "" : "#clamp");
        if (auto it = texture_of_.find(key); it != texture_of_.end()) return it->second;
        Result<TextureDesc> desc = load_texture_file(tex.resolved);
        if (!desc.ok()) return desc.error();
        if (!desc->warning.empty()) scene_.warnings.push_back(desc->warning);
        desc->name = tex.written;
        desc->wrap_s = desc->wrap_t = tex.wrap;
        int index = static_cast<int>(scene_.textures.size());
        scene_.textures.push_back(std::move(*desc));
        texture_of_.emplace(key, index);
        return index;
    }

    Result<SceneDesc> finish() {
        // Report the undefined material that is used first.
        const std::pair<const std::string, int>* undefined = nullptr;
        for (const auto& use : first_use_) {
            if (!mtl_.count(use.first) && (!undefined || use.second < undefined->second)) {
                undefined = &use;
            }
        }
        if (undefined && !strict_) {
            // Meshes of undefined materials render with the default (grey, diffuse) material.
            for (const auto& use : first_use_) {
                if (mtl_.count(use.first)) continue;
                scene_.warnings.push_back(fmt::format(
                    "{}:{}: material '{}' is not defined by any mtllib; the default material is "
                    "used",
                    path_.string(), use.second, use.first));
            }
            undefined = nullptr;
        }
        if (undefined) {
            const std::string defined = mtl_files_.empty()
                                            ? std::string("no mtllib was given")
                                            : fmt::format("{} materials in {} mtllib files",
                                                          mtl_.size(), mtl_files_.size());
            return Error(ErrorCode::kNotFound,
                         fmt::format("{}:{}: material '{}' is not defined by any mtllib ({})",
                                     path_.string(), undefined->second, undefined->first, defined));
        }
        scene_.source = path_;
        NodeDesc root;
        root.name = path_.stem().string();
        for (MeshBuilder& b : builders_) {
            MeshDesc& mesh = b.mesh;
            if (mesh.indices.empty()) continue;
            if (b.with_uv == 0) mesh.uvs.clear();
            if (b.with_normal == 0) {
                mesh.normals.clear();
            } else if (b.with_normal < mesh.positions.size()) {
                complete_normals(mesh, b.has_normal);
            }
            if (!b.material.empty() && mtl_.count(b.material)) {
                Result<int> material = material_index(b.material);
                if (!material.ok()) return material.error();
                mesh.material = *material;
            }
            YAFRID_TRY(finish_mesh(mesh, fmt::format("{}: mesh '{}'", path_.string(), mesh.name)));
            root.meshes.push_back(static_cast<int>(scene_.meshes.size()));
            scene_.meshes.push_back(std::move(mesh));
        }
        if (scene_.meshes.empty()) {
            return make_error(ErrorCode::kParse, "{}: the file has no faces, so nothing to render",
                              path_.string());
        }
        scene_.nodes.push_back(std::move(root));
        scene_.roots = {0};
        return std::move(scene_);
    }

    fs::path path_;
    fs::path root_;  // the sandbox for mtllib and textures
    bool strict_;    // a missing mtllib, texture or material is an error, not a warning
    int line_ = 0;

    std::vector<Vec3f> positions_;
    std::vector<Vec2f> texcoords_;
    std::vector<Vec3f> normals_;
    std::vector<uint32_t> corners_;  // scratch for one face

    std::string object_, group_, material_;
    std::map<std::string, int> first_use_;  // usemtl name -> the line of its first use
    std::vector<MeshBuilder> builders_;
    std::map<std::pair<std::string, std::string>, size_t> builder_of_;
    long long current_ = -1;  // index into builders_, -1 after o, g or usemtl

    std::set<std::string> mtl_files_;
    std::map<std::string, MtlMaterial> mtl_;
    std::map<std::string, int> material_of_;
    std::map<std::string, int> texture_of_;
    SceneDesc scene_;
};

}  // namespace

Result<SceneDesc> load_obj(const std::filesystem::path& path, bool strict) {
    ObjReader reader(path, strict);
    return reader.read();
}

}  // namespace yafrid
