// glTF 2.0 importer: .gltf (external or base64 buffers and images) and .glb, read with tinygltf.
//
// tinygltf parses the JSON, decodes data URIs and images; every external file it asks for goes
// through the callbacks below, which confine it to the scene's folder. tinygltf is lenient (it
// skips malformed optional fields and does not bound-check buffer views), so the raw JSON is
// checked first and every accessor is validated here before a byte of it is read.
#include <meshoptimizer.h>
#include <stb_image.h>
#include <tiny_gltf.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string_view>
#include <type_traits>

#include "core/detmath.h"
#include "draco_codec/codec.h"
#include "scene/importers.h"
#include "util/files.h"
#include "util/parse.h"

namespace yafrid {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

static_assert(std::endian::native == std::endian::little,
              "accessor decoding assumes little endian");

// Extensions we read, so a file may require them. Any other one in extensionsUsed is named in a
// warning: its effect is missing from the image.
constexpr std::array<std::string_view, 15> kSupportedExtensions = {
    "KHR_lights_punctual",        "KHR_materials_emissive_strength",
    "KHR_materials_transmission", "KHR_materials_ior",
    "KHR_materials_volume",       "KHR_materials_specular",
    "KHR_materials_clearcoat",    "KHR_materials_unlit",
    "KHR_texture_transform",      "KHR_materials_pbrSpecularGlossiness",
    "KHR_mesh_quantization",      "KHR_draco_mesh_compression",
    "EXT_meshopt_compression",    "KHR_materials_sheen",
    "EXT_mesh_gpu_instancing",
};

// An accessor without a buffer view (all zeros, maybe sparse) is allocated whole from a count a
// few bytes declare: it may hold no more elements than the file's largest accessor that has data
// behind it, or this many, whichever is more (so a 2-KB file cannot ask for gigabytes).
constexpr size_t kMaxZeroAccessorElements = size_t(1) << 20;

// EXT_mesh_gpu_instancing: the most placements a file's nodes may ask for together. Each costs a
// few hundred bytes in the renderer, so 4 Mi of them stay near a gigabyte; a few megabytes of
// instance data must not ask for more.
constexpr size_t kMaxGpuInstances = size_t(1) << 22;

// glTF Enumerations

const char* type_name(int type) {
    switch (type) {
        case TINYGLTF_TYPE_SCALAR:
            return "SCALAR";
        case TINYGLTF_TYPE_VEC2:
            return "VEC2";
        case TINYGLTF_TYPE_VEC3:
            return "VEC3";
        case TINYGLTF_TYPE_VEC4:
            return "VEC4";
        case TINYGLTF_TYPE_MAT2:
            return "MAT2";
        case TINYGLTF_TYPE_MAT3:
            return "MAT3";
        case TINYGLTF_TYPE_MAT4:
            return "MAT4";
    }
    return "unknown";
}

int component_count(int type) {
    switch (type) {
        case TINYGLTF_TYPE_SCALAR:
            return 1;
        case TINYGLTF_TYPE_VEC2:
            return 2;
        case TINYGLTF_TYPE_VEC3:
            return 3;
        case TINYGLTF_TYPE_VEC4:
            return 4;
        case TINYGLTF_TYPE_MAT2:
            return 4;
        case TINYGLTF_TYPE_MAT3:
            return 9;
        case TINYGLTF_TYPE_MAT4:
            return 16;
    }
    return 0;
}

const char* component_type_name(int component_type) {
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE:
            return "BYTE";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
            return "UNSIGNED_BYTE";
        case TINYGLTF_COMPONENT_TYPE_SHORT:
            return "SHORT";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
            return "UNSIGNED_SHORT";
        case TINYGLTF_COMPONENT_TYPE_INT:
            return "INT";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
            return "UNSIGNED_INT";
        case TINYGLTF_COMPONENT_TYPE_FLOAT:
            return "FLOAT";
        case TINYGLTF_COMPONENT_TYPE_DOUBLE:
            return "DOUBLE";
    }
    return "unknown";
}

size_t component_size(int component_type) {
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE:
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
            return 1;
        case TINYGLTF_COMPONENT_TYPE_SHORT:
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
            return 2;
        case TINYGLTF_COMPONENT_TYPE_INT:
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
        case TINYGLTF_COMPONENT_TYPE_FLOAT:
            return 4;
        case TINYGLTF_COMPONENT_TYPE_DOUBLE:
            return 8;
    }
    return 0;
}

// The triangles of a strip or a fan as glTF orders them (its section 3.7.2.1: strip triangle i
// is {v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]}, fan triangle i is {v[i + 1], v[i + 2], v[0]}),
// so that they face the way the file means.
std::vector<uint32_t> strip_or_fan_to_triangles(const std::vector<uint32_t>& v, bool fan) {
    std::vector<uint32_t> out;
    if (v.size() < 3) return out;
    out.reserve((v.size() - 2) * 3);
    for (size_t i = 0; i + 2 < v.size(); ++i) {
        if (fan) {
            out.insert(out.end(), {v[i + 1], v[i + 2], v[0]});
        } else {
            size_t odd = i % 2;
            out.insert(out.end(), {v[i], v[i + 1 + odd], v[i + 2 - odd]});
        }
    }
    return out;
}

const char* mode_name(int mode) {
    switch (mode) {
        case TINYGLTF_MODE_POINTS:
            return "POINTS";
        case TINYGLTF_MODE_LINE:
            return "LINES";
        case TINYGLTF_MODE_LINE_LOOP:
            return "LINE_LOOP";
        case TINYGLTF_MODE_LINE_STRIP:
            return "LINE_STRIP";
        case TINYGLTF_MODE_TRIANGLES:
            return "TRIANGLES";
        case TINYGLTF_MODE_TRIANGLE_STRIP:
            return "TRIANGLE_STRIP";
        case TINYGLTF_MODE_TRIANGLE_FAN:
            return "TRIANGLE_FAN";
    }
    return "unknown";
}

// Decodes one accessor component; normalized integers map to [0, 1] or [-1, 1] as the spec says.
double component_value(const uint8_t* p, int component_type, bool normalized) {
    auto load = [p]<typename T>(T) {
        T v;
        std::memcpy(&v, p, sizeof(T));
        return static_cast<double>(v);
    };
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
            double v = load(int8_t{});
            return normalized ? std::max(v / 127.0, -1.0) : v;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
            double v = load(uint8_t{});
            return normalized ? v / 255.0 : v;
        }
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
            double v = load(int16_t{});
            return normalized ? std::max(v / 32767.0, -1.0) : v;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
            double v = load(uint16_t{});
            return normalized ? v / 65535.0 : v;
        }
        case TINYGLTF_COMPONENT_TYPE_INT:
            return load(int32_t{});
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
            return load(uint32_t{});
        case TINYGLTF_COMPONENT_TYPE_FLOAT:
            return load(float{});
        case TINYGLTF_COMPONENT_TYPE_DOUBLE:
            return load(double{});
    }
    return 0;
}

std::string component_type_list(std::initializer_list<int> types) {
    std::string s;
    for (int t : types) {
        if (!s.empty()) s += ", ";
        s += component_type_name(t);
    }
    return s;
}

bool is_data_uri(const std::string& uri) { return uri.rfind("data:", 0) == 0; }

// The decoding tinygltf applies to a URI before asking for the file (its dlib::urldecode): '+'
// becomes a space and "%xy" a byte. We key our own URI table by it to find the URI as written.
std::string tinygltf_url_decode(const std::string& s) {
    auto hex = [](unsigned char c) -> unsigned char {
        if (c >= '0' && c <= '9') return c - '0';
        if (c >= 'a' && c <= 'f') return c - 'a' + 10;
        if (c >= 'A' && c <= 'F') return c - 'A' + 10;
        return 0;
    };
    std::string out;
    for (size_t i = 0; i < s.size(); ++i) {
        if (s[i] == '+') {
            out += ' ';
        } else if (s[i] == '%' && s.size() > i + 2) {
            out += static_cast<char>((hex(s[i + 1]) << 4) | hex(s[i + 2]));
            i += 2;
        } else {
            out += s[i];
        }
    }
    return out;
}

// tinygltf's messages end lines with '\n': join them into one line, and shorten the base64 data
// URIs it quotes (a whole buffer's worth).
std::string one_line(const std::string& s) {
    constexpr std::string_view kBase64 = "base64,";
    constexpr size_t kKeep = 16;
    auto is_base64 = [](char c) {
        return std::isalnum(static_cast<unsigned char>(c)) || c == '+' || c == '/' || c == '=';
    };
    std::string out;
    size_t start = 0;
    while (start < s.size()) {
        size_t end = s.find('\n', start);
        if (end == std::string::npos) end = s.size();
        std::string line;
        for (size_t i = start; i < end; ++i) {
            line += s[i];
            if (line.size() >= kBase64.size() &&
                line.compare(line.size() - kBase64.size(), kBase64.size(), kBase64) == 0) {
                size_t j = i + 1;
                while (j < end && is_base64(s[j])) ++j;
                if (j - (i + 1) > kKeep) {
                    line += s.substr(i + 1, kKeep) + "...";
                    i = j - 1;
                }
            }
        }
        while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
        if (!line.empty()) out += (out.empty() ? "" : "; ") + line;
        start = end + 1;
    }
    return out;
}

bool in_unit_interval(double v) { return v >= 0 && v <= 1; }

// Raw JSON Checks: fields that tinygltf would silently drop or replace by a default.

Status check_numbers(const json& obj, const char* key, size_t n, const std::string& where) {
    auto it = obj.find(key);
    if (it == obj.end()) return {};
    if (n == 1) {
        if (!it->is_number()) {
            return make_error(ErrorCode::kParse, "{}.{}: expected a number", where, key);
        }
        return {};
    }
    bool ok = it->is_array() && it->size() == n &&
              std::all_of(it->begin(), it->end(), [](const json& v) { return v.is_number(); });
    if (!ok) return make_error(ErrorCode::kParse, "{}.{}: expected {} numbers", where, key, n);
    return {};
}

const json* member_object(const json& obj, const char* key) {
    auto it = obj.find(key);
    return it != obj.end() && it->is_object() ? &*it : nullptr;
}

// Calls f(i, element) for each object in obj[key] (if that is an array).
template <typename F>
Status for_each_object(const json& obj, const char* key, F&& f) {
    auto it = obj.find(key);
    if (it == obj.end() || !it->is_array()) return {};
    for (size_t i = 0; i < it->size(); ++i) {
        if ((*it)[i].is_object()) YAFRID_TRY(f(i, (*it)[i]));
    }
    return {};
}

Status check_raw_json(const json& doc) {
    auto texture_info = [](const json& obj, const char* key, const std::string& where) -> Status {
        if (const json* info = member_object(obj, key)) {
            std::string w = where + "." + key;
            YAFRID_TRY(check_numbers(*info, "index", 1, w));
            YAFRID_TRY(check_numbers(*info, "texCoord", 1, w));
            YAFRID_TRY(check_numbers(*info, "scale", 1, w));
        }
        return {};
    };
    YAFRID_TRY(for_each_object(doc, "materials", [&](size_t i, const json& m) -> Status {
        std::string where = fmt::format("materials[{}]", i);
        if (const json* pbr = member_object(m, "pbrMetallicRoughness")) {
            std::string w = where + ".pbrMetallicRoughness";
            YAFRID_TRY(check_numbers(*pbr, "baseColorFactor", 4, w));
            YAFRID_TRY(check_numbers(*pbr, "metallicFactor", 1, w));
            YAFRID_TRY(check_numbers(*pbr, "roughnessFactor", 1, w));
            YAFRID_TRY(texture_info(*pbr, "baseColorTexture", w));
            YAFRID_TRY(texture_info(*pbr, "metallicRoughnessTexture", w));
        }
        YAFRID_TRY(check_numbers(m, "emissiveFactor", 3, where));
        YAFRID_TRY(check_numbers(m, "alphaCutoff", 1, where));
        YAFRID_TRY(texture_info(m, "normalTexture", where));
        YAFRID_TRY(texture_info(m, "emissiveTexture", where));
        if (auto it = m.find("alphaMode"); it != m.end() && !it->is_string()) {
            return make_error(ErrorCode::kParse, "{}.alphaMode: expected a string", where);
        }
        return {};
    }));
    YAFRID_TRY(for_each_object(doc, "nodes", [&](size_t i, const json& n) -> Status {
        std::string where = fmt::format("nodes[{}]", i);
        YAFRID_TRY(check_numbers(n, "translation", 3, where));
        YAFRID_TRY(check_numbers(n, "rotation", 4, where));
        YAFRID_TRY(check_numbers(n, "scale", 3, where));
        YAFRID_TRY(check_numbers(n, "matrix", 16, where));
        return {};
    }));
    YAFRID_TRY(for_each_object(doc, "cameras", [&](size_t i, const json& c) -> Status {
        std::string where = fmt::format("cameras[{}]", i);
        if (const json* o = member_object(c, "orthographic")) {
            for (const char* key : {"xmag", "ymag", "znear", "zfar"})
                YAFRID_TRY(check_numbers(*o, key, 1, where + ".orthographic"));
        }
        if (const json* p = member_object(c, "perspective")) {
            YAFRID_TRY(check_numbers(*p, "aspectRatio", 1, where + ".perspective"));
        }
        return {};
    }));
    if (const json* ext = member_object(doc, "extensions")) {
        if (const json* lights = member_object(*ext, "KHR_lights_punctual")) {
            YAFRID_TRY(for_each_object(*lights, "lights", [&](size_t i, const json& l) -> Status {
                std::string where = fmt::format("extensions.KHR_lights_punctual.lights[{}]", i);
                YAFRID_TRY(check_numbers(l, "color", 3, where));
                YAFRID_TRY(check_numbers(l, "intensity", 1, where));
                YAFRID_TRY(check_numbers(l, "range", 1, where));
                if (const json* spot = member_object(l, "spot")) {
                    YAFRID_TRY(check_numbers(*spot, "innerConeAngle", 1, where + ".spot"));
                    YAFRID_TRY(check_numbers(*spot, "outerConeAngle", 1, where + ".spot"));
                }
                return {};
            }));
        }
    }
    return {};
}

Status check_required_extensions(const std::vector<std::string>& required) {
    for (const std::string& name : required) {
        if (std::find(kSupportedExtensions.begin(), kSupportedExtensions.end(), name) ==
            kSupportedExtensions.end()) {
            std::string supported;
            for (std::string_view s : kSupportedExtensions) {
                supported += (supported.empty() ? "" : ", ") + std::string(s);
            }
            return make_error(ErrorCode::kUnsupported,
                              "extensionsRequired: '{}' is not supported (supported: {})", name,
                              supported);
        }
    }
    return {};
}

// Extension Values (tinygltf keeps extension objects as generic Values)

const tinygltf::Value* find_extension(const tinygltf::ExtensionMap& extensions, const char* name) {
    auto it = extensions.find(name);
    return it != extensions.end() && it->second.IsObject() ? &it->second : nullptr;
}

Result<float> value_number(const tinygltf::Value& obj, const char* key, float fallback,
                           const std::string& where) {
    if (!obj.Has(key)) return fallback;
    const tinygltf::Value& v = obj.Get(key);
    if (!v.IsNumber()) return make_error(ErrorCode::kParse, "{}.{}: expected a number", where, key);
    return static_cast<float>(v.GetNumberAsDouble());
}

Result<Rgb> value_rgb(const tinygltf::Value& obj, const char* key, Rgb fallback,
                      const std::string& where) {
    if (!obj.Has(key)) return fallback;
    const tinygltf::Value& v = obj.Get(key);
    bool ok = v.IsArray() && v.ArrayLen() == 3;
    for (int i = 0; ok && i < 3; ++i) ok = v.Get(i).IsNumber();
    if (!ok) return make_error(ErrorCode::kParse, "{}.{}: expected 3 numbers", where, key);
    return Rgb(static_cast<float>(v.Get(0).GetNumberAsDouble()),
               static_cast<float>(v.Get(1).GetNumberAsDouble()),
               static_cast<float>(v.Get(2).GetNumberAsDouble()));
}

// tinygltf's LoadImageDataOption, which its header declares only with the implementation: the
// default image loader reads its user pointer as this one-bool struct.
struct ImageOption {
    bool preserve_channels = false;
};

// The glTF file being imported: tinygltf's model and the SceneDesc built from it.
class GltfImporter {
  public:
    explicit GltfImporter(const fs::path& path)
        : path_(path), root_(path.parent_path()), file_(path.filename().string()) {
        if (root_.empty()) root_ = ".";
        scene_.source = path;
    }

    Result<SceneDesc> run() {
        YAFRID_TRY(parse());
        YAFRID_TRY(with_file(check_required_extensions(model_.extensionsRequired)));
        quantized_ = std::find(model_.extensionsUsed.begin(), model_.extensionsUsed.end(),
                               "KHR_mesh_quantization") != model_.extensionsUsed.end();
        YAFRID_TRY(decode_meshopt());
        for (const std::string& name : model_.extensionsUsed) {
            if (std::find(kSupportedExtensions.begin(), kSupportedExtensions.end(), name) ==
                kSupportedExtensions.end()) {
                scene_.warnings.push_back(fmt::format(
                    "{}: extensionsUsed: '{}' is not supported; what it adds is not rendered",
                    file_, name));
            }
        }
        YAFRID_TRY(read_materials());
        YAFRID_TRY(read_meshes());
        YAFRID_TRY(read_cameras());
        YAFRID_TRY(read_lights());
        YAFRID_TRY(read_skins());
        YAFRID_TRY(read_nodes());
        YAFRID_TRY(read_scene());
        YAFRID_TRY(read_animations());
        return std::move(scene_);
    }

  private:
    template <typename... Args>
    Error fail(ErrorCode code, fmt::format_string<Args...> f, Args&&... args) const {
        return Error(code, file_ + ": " + fmt::format(f, std::forward<Args>(args)...));
    }
    Status with_file(Status s) const {
        if (s.ok()) return s;
        return s.error().with_context(file_);
    }

    // Reading the File

    Status parse() {
        auto bytes = read_binary_file(path_);
        if (!bytes) return bytes.error();
        const std::vector<uint8_t>& data = *bytes;
        if (data.size() > std::numeric_limits<uint32_t>::max()) {
            return fail(ErrorCode::kUnsupported, "files of 4 GiB or more are not supported");
        }
        const bool binary = data.size() >= 4 && std::memcmp(data.data(), "glTF", 4) == 0;
        if (binary) YAFRID_TRY(check_container(data));
        std::string_view json_text;
        if (!binary) {
            json_text = std::string_view(reinterpret_cast<const char*>(data.data()), data.size());
        } else if (data.size() >= 20) {
            uint32_t json_length;
            std::memcpy(&json_length, data.data() + 12, 4);
            if (uint64_t(json_length) + 20 <= data.size()) {
                json_text =
                    std::string_view(reinterpret_cast<const char*>(data.data()) + 20, json_length);
            }
        }
        YAFRID_TRY(with_file(prescan(json_text, binary)));
        // tinygltf wants a buffer view behind every index accessor, which Draco primitives do
        // not have: theirs point at the compressed view (and are never read; the indices come
        // from the decoded mesh).
        std::vector<uint8_t> patched;
        if (json_text.find("KHR_draco_mesh_compression") != std::string_view::npos ||
            json_text.find("EXT_meshopt_compression") != std::string_view::npos) {
            if (auto text = compression_patch(json_text, binary)) {
                if (!binary) {
                    patched.assign(text->begin(), text->end());
                } else {
                    while (text->size() % 4) *text += ' ';
                    const size_t rest = 20 + json_text.size();
                    patched.assign(data.begin(), data.begin() + 12);
                    auto le32 = [&](uint32_t v) {
                        for (int b = 0; b < 32; b += 8) patched.push_back(uint8_t(v >> b));
                    };
                    le32(uint32_t(text->size()));
                    le32(0x4E4F534A);  // "JSON"
                    patched.insert(patched.end(), text->begin(), text->end());
                    patched.insert(patched.end(), data.begin() + rest, data.end());
                    const uint32_t total = uint32_t(patched.size());
                    std::memcpy(patched.data() + 8, &total, 4);
                }
            }
        }
        const std::vector<uint8_t>& input = patched.empty() ? data : patched;

        tinygltf::TinyGLTF loader;
        loader.SetFsCallbacks(tinygltf::FsCallbacks{&file_exists, &expand_file_path,
                                                    &read_whole_file, &write_whole_file, this});
        loader.SetImageLoader(&load_image_data, this);
        std::string err, warn;
        bool ok = false;
        try {
            const auto size = static_cast<unsigned int>(input.size());
            ok = binary ? loader.LoadBinaryFromMemory(&model_, &err, &warn, input.data(), size, "")
                        : loader.LoadASCIIFromString(&model_, &err, &warn,
                                                     reinterpret_cast<const char*>(input.data()),
                                                     size, "");
        } catch (const std::exception& e) {
            ok = false;
            err = e.what();
        }
        // Our own message (a refused or missing file) says more than tinygltf's.
        if (callback_error_) return *callback_error_;
        if (!ok) {
            std::string message = one_line(err);
            return fail(ErrorCode::kParse, "{}", message.empty() ? "cannot be parsed" : message);
        }
        return {};
    }

    // A .glb's container, before tinygltf reads it: the length its header gives is the file's,
    // and each chunk lies inside the file. (Found by fuzz_gltf: a truncated BIN chunk went through
    // the Draco/meshopt patch, which writes the real length into the header, and tinygltf read
    // past the end of the buffer.)
    Status check_container(const std::vector<uint8_t>& data) const {
        auto le32 = [&](size_t at) {
            uint32_t v;
            std::memcpy(&v, data.data() + at, 4);
            return v;
        };
        if (data.size() < 20)
            return fail(ErrorCode::kParse, "a .glb of {} bytes, shorter than its headers (20)",
                        data.size());
        if (le32(8) != data.size())
            return fail(ErrorCode::kParse,
                        "the .glb header gives a length of {} bytes, the file has {} (truncated?)",
                        le32(8), data.size());
        size_t at = 12;
        for (int chunk = 0; at < data.size(); ++chunk) {
            if (data.size() - at < 8)
                return fail(ErrorCode::kParse,
                            "chunk {} of the .glb at byte {}: {} bytes left for its 8-byte header",
                            chunk, at, data.size() - at);
            const uint64_t length = le32(at);
            if (length > data.size() - at - 8)
                return fail(ErrorCode::kParse,
                            "chunk {} of the .glb at byte {}: {} bytes, {} left in the file", chunk,
                            at, length, data.size() - at - 8);
            if (chunk == 0 && le32(at + 4) != 0x4E4F534A)  // "JSON"
                return fail(ErrorCode::kParse, "the first chunk of the .glb is not its JSON");
            at += 8 + size_t(length);
        }
        return {};
    }

    // Parses the JSON once more with nlohmann (what tinygltf uses) to check what tinygltf is
    // lenient about and to note each external URI as written. A parse failure is left to tinygltf
    // to report.
    Status prescan(std::string_view text, bool binary) {
        if (text.empty()) return {};
        // tinygltf turns extras and extensions into its own values recursively: a file nested
        // thousands deep would overflow the stack of whoever loads it (the server included).
        constexpr int kMaxDepth = 256;
        if (int depth = json_nesting_depth(text); depth > kMaxDepth)
            return fail(ErrorCode::kParse, "JSON nested {} levels deep (at most {})", depth,
                        kMaxDepth);
        // Data URIs are not needed here: keep just their "data:" so they need no second copy.
        json::parser_callback_t shorten_data_uris = [](int, json::parse_event_t event, json& v) {
            if (event == json::parse_event_t::value && v.is_string() &&
                is_data_uri(v.get_ref<const std::string&>())) {
                v = "data:";
            }
            return true;
        };
        json doc = json::parse(text.begin(), text.end(), shorten_data_uris, false);
        if (doc.is_discarded() || !doc.is_object()) return {};
        // glTF 1.0 is another format under the same name (ids instead of indices, techniques):
        // tinygltf reads only 2.0, and would give an empty scene or a puzzling message.
        if (auto asset = doc.find("asset"); asset != doc.end() && asset->is_object()) {
            auto version = asset->find("version");
            if (version != asset->end() && version->is_string() &&
                version->get_ref<const std::string&>().rfind("2", 0) != 0)
                return fail(ErrorCode::kUnsupported,
                            "asset.version: glTF {} is not supported; Yafrid reads glTF 2.0 "
                            "(convert the file, e.g. with Blender or the Khronos glTF tools)",
                            version->get<std::string>());
        }
        if (auto it = doc.find("extensionsRequired"); it != doc.end() && it->is_array()) {
            std::vector<std::string> required;
            for (const json& e : *it) {
                if (e.is_string()) required.push_back(e.get<std::string>());
            }
            YAFRID_TRY(check_required_extensions(required));
        }
        YAFRID_TRY(check_raw_json(doc));
        for (const char* array : {"buffers", "images"}) {
            YAFRID_TRY(for_each_object(doc, array, [&](size_t i, const json& o) -> Status {
                auto uri = o.find("uri");
                if (uri == o.end() || !uri->is_string()) {
                    // Only a .glb's first buffer (its BIN chunk) may do without a URI, and an
                    // EXT_meshopt_compression fallback, whose views are decoded from another.
                    const json* ext = member_object(o, "extensions");
                    const bool fallback = ext && member_object(*ext, "EXT_meshopt_compression");
                    if (std::string_view(array) == "buffers" && (!binary || i > 0) && !fallback) {
                        return make_error(ErrorCode::kParse,
                                          "buffers[{}]: has no uri (only the first buffer of a "
                                          ".glb may omit it)",
                                          i);
                    }
                    return {};
                }
                const std::string& raw = uri->get_ref<const std::string&>();
                if (!is_data_uri(raw)) {
                    uris_.emplace(
                        tinygltf_url_decode(raw),
                        UriEntry{raw, percent_decode(raw), fmt::format("{}[{}]", array, i)});
                }
                return {};
            }));
        }
        return {};
    }

    // tinygltf Callbacks: the sandbox. tinygltf asks for "<uri>" (base folder "") and then, if that
    // fails, for "./<uri>"; the first answer is final.

    static std::string expand_file_path(const std::string& path, void*) { return path; }

    static bool file_exists(const std::string& path, void* user) {
        auto* self = static_cast<GltfImporter*>(user);
        if (path.empty()) return false;  // no URI: tinygltf says so itself
        if (!self->last_refused_.empty() && path == "./" + self->last_refused_) return false;
        auto entry = self->uris_.find(path);
        const bool known = entry != self->uris_.end();
        const std::string& relative = known ? entry->second.decoded : path;
        auto resolved = resolve_asset_path(self->root_, relative);
        if (!resolved) {
            self->last_refused_ = path;
            if (!self->callback_error_) {
                self->callback_error_ =
                    self->fail(resolved.error().code, "{}uri '{}': {}",
                               known ? entry->second.where + " " : std::string(),
                               known ? entry->second.raw : path, resolved.error().message);
            }
            return false;
        }
        self->last_refused_.clear();
        self->resolved_[path] = *resolved;
        return true;
    }

    static bool read_whole_file(std::vector<unsigned char>* out, std::string* err,
                                const std::string& path, void* user) {
        auto* self = static_cast<GltfImporter*>(user);
        auto it = self->resolved_.find(path);
        if (it == self->resolved_.end()) {
            // Only paths that passed file_exists are read.
            if (err) *err = "not checked against the scene folder";
            return false;
        }
        auto data = read_binary_file(it->second);
        if (!data) {
            if (!self->callback_error_)
                self->callback_error_ = self->fail(data.error().code, "{}", data.error().message);
            if (err) *err = data.error().message;
            return false;
        }
        *out = std::move(*data);
        return true;
    }

    static bool write_whole_file(std::string* err, const std::string&,
                                 const std::vector<unsigned char>&, void*) {
        if (err) *err = "the importer does not write files";
        return false;
    }

    // Decodes an image with tinygltf's stb loader, keeping its channel count. A decode failure is
    // kept and reported only if a material uses the image (it may be an extension's fallback).
    static bool load_image_data(tinygltf::Image* image, int index, std::string* err,
                                std::string* warn, int req_width, int req_height,
                                const unsigned char* bytes, int size, void* user) {
        auto* self = static_cast<GltfImporter*>(user);
        if (image->bufferView >= 0) {
            // tinygltf hands over the view's bytes without checking they lie in the buffer.
            auto view = self->view_data(image->bufferView, fmt::format("images[{}]", index));
            if (!view) {
                if (!self->callback_error_) self->callback_error_ = view.error();
                if (err) *err += view.error().message + "\n";
                return false;
            }
        }
        // The declared size first: a small file may claim a huge image.
        int w = 0, h = 0, channels = 0;
        if (stbi_info_from_memory(bytes, size, &w, &h, &channels)) {
            Status st =
                check_texture_size(fmt::format("images[{}]", index), w, h,
                                   stbi_is_hdr_from_memory(bytes, size) ? 12 : channels, size);
            if (!st.ok()) {
                self->image_errors_[index] = st.error().message;
                image->image.clear();
                return true;
            }
        }
        ImageOption option;
        option.preserve_channels = true;
        std::string decode_error;
        if (!tinygltf::LoadImageData(image, index, &decode_error, warn, req_width, req_height,
                                     bytes, size, &option)) {
            self->image_errors_[index] = one_line(decode_error);
            image->image.clear();
        }
        return true;
    }

    // Accessors

    // The bytes of buffer view `index`, checked to lie inside its buffer.
    Result<const uint8_t*> view_data(int index, const std::string& user) const {
        if (index < 0 || size_t(index) >= model_.bufferViews.size()) {
            return fail(ErrorCode::kParse, "{}: bufferView {} does not exist (the file has {})",
                        user, index, model_.bufferViews.size());
        }
        const tinygltf::BufferView& view = model_.bufferViews[index];
        if (view.buffer < 0 || size_t(view.buffer) >= model_.buffers.size()) {
            return fail(ErrorCode::kParse,
                        "bufferViews[{}]: buffer {} does not exist (the file has {})", index,
                        view.buffer, model_.buffers.size());
        }
        if (auto it = decoded_views_.find(index); it != decoded_views_.end()) {
            return it->second.data();  // EXT_meshopt_compression, decoded (its byteLength long)
        }
        const std::vector<unsigned char>& data = model_.buffers[view.buffer].data;
        if (view.byteOffset > data.size() || view.byteLength > data.size() - view.byteOffset) {
            return fail(ErrorCode::kParse,
                        "bufferViews[{}]: bytes {}..{} lie outside buffers[{}], which has {} bytes",
                        index, view.byteOffset, uint64_t(view.byteOffset) + view.byteLength,
                        view.buffer, data.size());
        }
        return data.data() + view.byteOffset;
    }

    // Reads accessor `index` (of `type`, with one of `component_types`) for `where`: a float per
    // component (normalized integers converted) or, for Out = uint32_t, unnormalized integers.
    template <typename Out>
    Result<std::vector<Out>> read_accessor(int index, int type,
                                           std::initializer_list<int> component_types,
                                           const std::string& where,
                                           bool integers_as_floats = false) const {
        if (index < 0 || size_t(index) >= model_.accessors.size()) {
            return fail(ErrorCode::kParse, "{}: accessor {} does not exist (the file has {})",
                        where, index, model_.accessors.size());
        }
        const tinygltf::Accessor& acc = model_.accessors[index];
        if (acc.type != type) {
            return fail(ErrorCode::kParse, "{}: accessors[{}] has type {}, expected {}", where,
                        index, type_name(acc.type), type_name(type));
        }
        if (std::find(component_types.begin(), component_types.end(), acc.componentType) ==
            component_types.end()) {
            return fail(ErrorCode::kParse, "{}: accessors[{}] has component type {}, expected {}",
                        where, index, component_type_name(acc.componentType),
                        component_type_list(component_types));
        }
        const bool integer = acc.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT;
        if constexpr (std::is_floating_point_v<Out>) {
            if (integer && !acc.normalized && !integers_as_floats) {
                return fail(ErrorCode::kParse,
                            "{}: accessors[{}] holds {} values that are not normalized", where,
                            index, component_type_name(acc.componentType));
            }
        } else if (acc.normalized) {
            return fail(ErrorCode::kParse, "{}: accessors[{}] must not be normalized", where,
                        index);
        }
        const size_t n = component_count(type);
        const size_t csize = component_size(acc.componentType);
        const size_t elem = n * csize;
        const std::string context = fmt::format(" (read for {})", where);
        if (acc.count == 0) {
            return fail(ErrorCode::kParse, "accessors[{}]: count must be at least 1{}", index,
                        context);
        }

        const uint8_t* base = nullptr;
        size_t stride = elem;
        if (acc.bufferView >= 0) {
            auto view = view_data(acc.bufferView, fmt::format("accessors[{}]", index));
            if (!view) return view.error();
            const tinygltf::BufferView& bv = model_.bufferViews[acc.bufferView];
            if (bv.byteStride != 0) {
                if (bv.byteStride < elem) {
                    return fail(ErrorCode::kParse,
                                "accessors[{}]: bufferViews[{}] has byteStride {} but an element "
                                "takes {} bytes{}",
                                index, acc.bufferView, bv.byteStride, elem, context);
                }
                stride = bv.byteStride;
            }
            // Below 2^40 (count and offset) the byte count cannot overflow; beyond, it cannot fit.
            constexpr uint64_t kHuge = uint64_t(1) << 40;
            const bool huge = acc.count > kHuge || acc.byteOffset > kHuge;
            const uint64_t needed =
                huge ? 0 : uint64_t(acc.byteOffset) + uint64_t(stride) * (acc.count - 1) + elem;
            if (huge || needed > bv.byteLength) {
                if (huge) {
                    return fail(
                        ErrorCode::kParse,
                        "accessors[{}]: {} elements at byte {} do not fit in bufferViews[{}], "
                        "which has {} bytes{}",
                        index, acc.count, acc.byteOffset, acc.bufferView, bv.byteLength, context);
                }
                return fail(ErrorCode::kParse,
                            "accessors[{}]: needs {} bytes but bufferViews[{}] has {}{}", index,
                            needed, acc.bufferView, bv.byteLength, context);
            }
            base = *view + acc.byteOffset;
        } else if (acc.count > std::max(kMaxZeroAccessorElements, largest_backed_count())) {
            return fail(ErrorCode::kUnsupported,
                        "accessors[{}]: count {} without a bufferView is larger than any accessor "
                        "with data in this file (and than {}){}",
                        index, acc.count, kMaxZeroAccessorElements, context);
        }

        std::vector<Out> out(acc.count * n, Out(0));
        if (base) {
            for (size_t i = 0; i < acc.count; ++i) {
                const uint8_t* p = base + i * stride;
                for (size_t c = 0; c < n; ++c) {
                    out[i * n + c] = static_cast<Out>(
                        component_value(p + c * csize, acc.componentType, acc.normalized));
                }
            }
        }
        if (acc.sparse.isSparse) {
            YAFRID_TRY(apply_sparse(index, acc, n, csize, context, out));
        }
        return out;
    }

    template <typename Out>
    Status apply_sparse(int index, const tinygltf::Accessor& acc, size_t n, size_t csize,
                        const std::string& context, std::vector<Out>& out) const {
        const auto& sparse = acc.sparse;
        const std::string where = fmt::format("accessors[{}].sparse", index);
        if (sparse.count < 1 || size_t(sparse.count) > acc.count) {
            return fail(ErrorCode::kParse, "{}: count {} must be between 1 and the accessor's {}{}",
                        where, sparse.count, acc.count, context);
        }
        const int itype = sparse.indices.componentType;
        if (itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
            itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
            itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
            return fail(ErrorCode::kParse,
                        "{}.indices: component type {} is not UNSIGNED_BYTE, UNSIGNED_SHORT or "
                        "UNSIGNED_INT{}",
                        where, component_type_name(itype), context);
        }
        const size_t count = size_t(sparse.count);
        const size_t elem = n * csize;
        auto section = [&](int view, int offset, size_t element_size,
                           const char* name) -> Result<const uint8_t*> {
            auto data = view_data(view, where + "." + name);
            if (!data) return data.error();
            const size_t length = model_.bufferViews[view].byteLength;
            if (offset < 0) {
                return fail(ErrorCode::kParse, "{}.{}.byteOffset: {} is negative", where, name,
                            offset);
            }
            uint64_t needed = uint64_t(offset) + uint64_t(count) * element_size;
            if (needed > length) {
                return fail(ErrorCode::kParse, "{}.{}: needs {} bytes but bufferViews[{}] has {}{}",
                            where, name, needed, view, length, context);
            }
            return *data + offset;
        };
        auto indices = section(sparse.indices.bufferView, sparse.indices.byteOffset,
                               component_size(itype), "indices");
        if (!indices) return indices.error();
        auto values = section(sparse.values.bufferView, sparse.values.byteOffset, elem, "values");
        if (!values) return values.error();
        for (size_t i = 0; i < count; ++i) {
            auto target = static_cast<uint64_t>(
                component_value(*indices + i * component_size(itype), itype, false));
            if (target >= acc.count) {
                return fail(ErrorCode::kParse,
                            "{}.indices[{}]: {} is out of range (the accessor has {} elements){}",
                            where, i, target, acc.count, context);
            }
            for (size_t c = 0; c < n; ++c) {
                out[target * n + c] = static_cast<Out>(component_value(
                    *values + i * elem + c * csize, acc.componentType, acc.normalized));
            }
        }
        return {};
    }

    // Textures

    // A material slot's texture; converts the glTF texture (image + sampler) on first use.
    Result<TextureRef> texture_ref(int index, int texcoord, const std::string& where) {
        if (index < 0) return TextureRef{};
        if (size_t(index) >= model_.textures.size()) {
            return fail(ErrorCode::kParse, "{}.index: texture {} does not exist (the file has {})",
                        where, index, model_.textures.size());
        }
        if (texcoord < 0 || texcoord > 1) {
            return fail(ErrorCode::kUnsupported,
                        "{}.texCoord: TEXCOORD_{} is not supported (only TEXCOORD_0 and "
                        "TEXCOORD_1)",
                        where, texcoord);
        }
        if (auto it = texture_map_.find(index); it != texture_map_.end()) {
            return TextureRef{it->second, texcoord};
        }
        const tinygltf::Texture& tex = model_.textures[index];
        if (tex.source < 0) {
            return fail(ErrorCode::kUnsupported,
                        "textures[{}]: has no source image (images given only by extensions such "
                        "as KHR_texture_basisu or EXT_texture_webp are not supported)",
                        index);
        }
        if (size_t(tex.source) >= model_.images.size()) {
            return fail(ErrorCode::kParse,
                        "textures[{}].source: image {} does not exist (the file has {})", index,
                        tex.source, model_.images.size());
        }
        const tinygltf::Image& image = model_.images[tex.source];
        if (image.image.empty()) {
            auto e = image_errors_.find(tex.source);
            return fail(ErrorCode::kParse,
                        "images[{}]{}: cannot be decoded (PNG and JPEG are supported){}",
                        tex.source, image.uri.empty() ? "" : " '" + image.uri + "'",
                        e != image_errors_.end() ? ": " + e->second : "");
        }
        TextureDesc desc;
        desc.name = !image.name.empty()  ? image.name
                    : !image.uri.empty() ? image.uri
                                         : fmt::format("images[{}]", tex.source);
        desc.width = image.width;
        desc.height = image.height;
        desc.channels = image.component;
        if (desc.width < 1 || desc.height < 1 || desc.channels < 1 || desc.channels > 4) {
            return fail(ErrorCode::kParse, "images[{}]: invalid size {}x{} with {} channels",
                        tex.source, desc.width, desc.height, desc.channels);
        }
        const size_t texels = size_t(desc.width) * desc.height * desc.channels;
        if (image.bits == 8 && image.image.size() == texels) {
            desc.texels.assign(image.image.begin(), image.image.end());
        } else if (image.bits == 16 && image.image.size() == texels * 2) {
            // 16-bit PNG: round to 8 bits, as every texture slot we have is 8-bit.
            desc.texels.resize(texels);
            for (size_t i = 0; i < texels; ++i) {
                uint16_t v;
                std::memcpy(&v, image.image.data() + 2 * i, 2);
                desc.texels[i] = static_cast<uint8_t>((uint32_t(v) * 255 + 32767) / 65535);
            }
        } else {
            return fail(ErrorCode::kUnsupported,
                        "images[{}]: {}-bit images are not supported (8 and 16 bits are)",
                        tex.source, image.bits);
        }
        if (tex.sampler >= 0) {
            if (size_t(tex.sampler) >= model_.samplers.size()) {
                return fail(ErrorCode::kParse,
                            "textures[{}].sampler: sampler {} does not exist (the file has {})",
                            index, tex.sampler, model_.samplers.size());
            }
            const tinygltf::Sampler& s = model_.samplers[tex.sampler];
            auto wrap = [&](int mode, const char* name) -> Result<WrapMode> {
                switch (mode) {
                    case TINYGLTF_TEXTURE_WRAP_REPEAT:
                        return WrapMode::kRepeat;
                    case TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE:
                        return WrapMode::kClampToEdge;
                    case TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT:
                        return WrapMode::kMirroredRepeat;
                }
                return fail(ErrorCode::kParse, "samplers[{}].{}: {} is not a wrap mode",
                            tex.sampler, name, mode);
            };
            auto ws = wrap(s.wrapS, "wrapS");
            if (!ws) return ws.error();
            auto wt = wrap(s.wrapT, "wrapT");
            if (!wt) return wt.error();
            desc.wrap_s = *ws;
            desc.wrap_t = *wt;
            desc.nearest = s.magFilter == TINYGLTF_TEXTURE_FILTER_NEAREST;
        }
        const int id = static_cast<int>(scene_.textures.size());
        scene_.textures.push_back(std::move(desc));
        texture_map_[index] = id;
        return TextureRef{id, texcoord};
    }

    Result<TextureRef> value_texture(const tinygltf::Value& obj, const char* key,
                                     const std::string& where) {
        if (!obj.Has(key)) return TextureRef{};
        const tinygltf::Value& info = obj.Get(key);
        const std::string w = where + "." + key;
        if (!info.IsObject() || !info.Get("index").IsInt()) {
            return fail(ErrorCode::kParse, "{}: expected an object with an integer 'index'", w);
        }
        int texcoord = 0;
        if (info.Has("texCoord")) {
            if (!info.Get("texCoord").IsInt()) {
                return fail(ErrorCode::kParse, "{}.texCoord: expected an integer", w);
            }
            texcoord = info.Get("texCoord").GetNumberAsInt();
        }
        const tinygltf::Value* transform = nullptr;
        if (info.Has("extensions") && info.Get("extensions").IsObject()) {
            const tinygltf::Value& e = info.Get("extensions").Get("KHR_texture_transform");
            if (e.IsObject()) transform = &e;
        }
        return transformed_ref(info.Get("index").GetNumberAsInt(), texcoord, transform, w);
    }

    // A texture slot from tinygltf's TextureInfo, NormalTextureInfo or OcclusionTextureInfo.
    template <typename Info>
    Result<TextureRef> slot(const Info& info, const std::string& where) {
        return transformed_ref(info.index, info.texCoord,
                               find_extension(info.extensions, "KHR_texture_transform"), where);
    }

    // texture_ref() with a KHR_texture_transform object (or none), whose texCoord overrides.
    Result<TextureRef> transformed_ref(int index, int texcoord, const tinygltf::Value* ext,
                                       const std::string& where) {
        if (index < 0 || !ext) return texture_ref(index, texcoord, where);
        const std::string w = where + ".extensions.KHR_texture_transform";
        auto pair = [&](const char* key, Vec2f fallback) -> Result<Vec2f> {
            if (!ext->Has(key)) return fallback;
            const tinygltf::Value& v = ext->Get(key);
            if (!v.IsArray() || v.ArrayLen() != 2 || !v.Get(0).IsNumber() || !v.Get(1).IsNumber())
                return fail(ErrorCode::kParse, "{}.{}: expected 2 numbers", w, key);
            Vec2f out(float(v.Get(0).GetNumberAsDouble()), float(v.Get(1).GetNumberAsDouble()));
            if (!std::isfinite(out.x) || !std::isfinite(out.y))
                return fail(ErrorCode::kParse, "{}.{}: must be finite", w, key);
            return out;
        };
        auto offset = pair("offset", Vec2f(0, 0));
        if (!offset) return offset.error();
        auto scale = pair("scale", Vec2f(1, 1));
        if (!scale) return scale.error();
        auto rotation = value_number(*ext, "rotation", 0.0f, w);
        if (!rotation) return rotation.error().with_context(file_);
        if (!std::isfinite(*rotation))
            return fail(ErrorCode::kParse, "{}.rotation: must be finite", w);
        if (ext->Has("texCoord")) {
            if (!ext->Get("texCoord").IsInt())
                return fail(ErrorCode::kParse, "{}.texCoord: expected an integer", w);
            texcoord = ext->Get("texCoord").GetNumberAsInt();
        }
        auto ref = texture_ref(index, texcoord, where);
        if (!ref) return ref;
        float sin_r, cos_r;
        det::sincos(*rotation, &sin_r, &cos_r);
        ref->transformed = true;
        ref->m00 = cos_r * scale->x;
        ref->m01 = sin_r * scale->y;
        ref->m10 = -sin_r * scale->x;
        ref->m11 = cos_r * scale->y;
        ref->offset = *offset;
        return ref;
    }

    // Materials

    Status read_materials() {
        for (size_t i = 0; i < model_.materials.size(); ++i) {
            const tinygltf::Material& m = model_.materials[i];
            const std::string where = fmt::format("materials[{}]", i);
            const std::string pbr_where = where + ".pbrMetallicRoughness";
            const tinygltf::PbrMetallicRoughness& pbr = m.pbrMetallicRoughness;
            MaterialDesc d;
            d.name = m.name;
            if (pbr.baseColorFactor.size() != 4) {
                return fail(ErrorCode::kParse, "{}.baseColorFactor: expected 4 numbers", pbr_where);
            }
            d.base_color = Rgb(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]),
                               float(pbr.baseColorFactor[2]));
            d.base_alpha = float(pbr.baseColorFactor[3]);
            for (int c = 0; c < 4; ++c) {
                if (!in_unit_interval(pbr.baseColorFactor[c])) {
                    return fail(ErrorCode::kParse, "{}.baseColorFactor: {} is outside [0, 1]",
                                pbr_where, pbr.baseColorFactor[c]);
                }
            }
            if (!in_unit_interval(pbr.metallicFactor)) {
                return fail(ErrorCode::kParse, "{}.metallicFactor: {} is outside [0, 1]", pbr_where,
                            pbr.metallicFactor);
            }
            if (!in_unit_interval(pbr.roughnessFactor)) {
                return fail(ErrorCode::kParse, "{}.roughnessFactor: {} is outside [0, 1]",
                            pbr_where, pbr.roughnessFactor);
            }
            d.metallic = float(pbr.metallicFactor);
            d.roughness = float(pbr.roughnessFactor);
            auto set = [](TextureRef& slot, Result<TextureRef> r) -> Status {
                if (!r) return r.error();
                slot = *r;
                return {};
            };
            YAFRID_TRY(set(d.base_color_texture,
                           slot(pbr.baseColorTexture, pbr_where + ".baseColorTexture")));
            YAFRID_TRY(
                set(d.metallic_roughness_texture,
                    slot(pbr.metallicRoughnessTexture, pbr_where + ".metallicRoughnessTexture")));
            YAFRID_TRY(set(d.normal_texture, slot(m.normalTexture, where + ".normalTexture")));
            d.normal_scale = float(m.normalTexture.scale);
            if (m.emissiveFactor.size() != 3) {
                return fail(ErrorCode::kParse, "{}.emissiveFactor: expected 3 numbers", where);
            }
            d.emissive = Rgb(float(m.emissiveFactor[0]), float(m.emissiveFactor[1]),
                             float(m.emissiveFactor[2]));
            if (!is_finite(d.emissive) || d.emissive.x < 0 || d.emissive.y < 0 ||
                d.emissive.z < 0) {
                return fail(ErrorCode::kParse, "{}.emissiveFactor: must be non-negative", where);
            }
            YAFRID_TRY(
                set(d.emissive_texture, slot(m.emissiveTexture, where + ".emissiveTexture")));
            if (m.alphaMode == "OPAQUE") {
                d.alpha_mode = AlphaMode::kOpaque;
            } else if (m.alphaMode == "MASK") {
                d.alpha_mode = AlphaMode::kMask;
            } else if (m.alphaMode == "BLEND") {
                d.alpha_mode = AlphaMode::kBlend;
            } else {
                return fail(ErrorCode::kParse, "{}.alphaMode: '{}' is not OPAQUE, MASK or BLEND",
                            where, m.alphaMode);
            }
            if (!(m.alphaCutoff >= 0)) {
                return fail(ErrorCode::kParse, "{}.alphaCutoff: {} is negative", where,
                            m.alphaCutoff);
            }
            d.alpha_cutoff = float(m.alphaCutoff);
            d.double_sided = m.doubleSided;
            YAFRID_TRY(read_material_extensions(m, where + ".extensions", d));
            scene_.materials.push_back(std::move(d));
        }
        return {};
    }

    Status read_material_extensions(const tinygltf::Material& m, const std::string& where,
                                    MaterialDesc& d) {
        auto number = [&](const tinygltf::Value& ext, const char* key, float fallback,
                          const std::string& w, float lo, float hi, float& out) -> Status {
            auto v = value_number(ext, key, fallback, w);
            if (!v) return v.error().with_context(file_);
            if (!(*v >= lo && *v <= hi)) {
                return fail(ErrorCode::kParse, "{}.{}: {} is outside [{}, {}]", w, key, *v, lo, hi);
            }
            out = *v;
            return {};
        };
        if (const auto* ext = find_extension(m.extensions, "KHR_materials_emissive_strength")) {
            YAFRID_TRY(number(*ext, "emissiveStrength", 1.0f,
                              where + ".KHR_materials_emissive_strength", 0.0f, kInfinity,
                              d.emissive_strength));
        }
        if (const auto* ext = find_extension(m.extensions, "KHR_materials_transmission")) {
            const std::string w = where + ".KHR_materials_transmission";
            YAFRID_TRY(number(*ext, "transmissionFactor", 0.0f, w, 0.0f, 1.0f, d.transmission));
            auto tex = value_texture(*ext, "transmissionTexture", w);
            if (!tex) return tex.error();
            d.transmission_texture = *tex;
        }
        if (const auto* ext = find_extension(m.extensions, "KHR_materials_ior")) {
            const std::string w = where + ".KHR_materials_ior";
            // The spec lets 0 switch on a specular-glossiness compatibility mode (Fresnel = 1),
            // which MaterialDesc cannot express.
            if (ext->Has("ior") && ext->Get("ior").IsNumber() &&
                ext->Get("ior").GetNumberAsDouble() == 0) {
                return fail(ErrorCode::kUnsupported,
                            "{}.ior: 0 (the specular-glossiness compatibility mode) is not "
                            "supported; give an index of refraction of at least 1",
                            w);
            }
            YAFRID_TRY(number(*ext, "ior", 1.5f, w, 1.0f, kInfinity, d.ior));
        }
        if (const auto* ext = find_extension(m.extensions, "KHR_materials_volume")) {
            const std::string w = where + ".KHR_materials_volume";
            YAFRID_TRY(number(*ext, "thicknessFactor", 0.0f, w, 0.0f, kInfinity, d.thickness));
            auto color = value_rgb(*ext, "attenuationColor", Rgb(1.0f), w);
            if (!color) return color.error().with_context(file_);
            if (!is_finite(*color) || color->x < 0 || color->y < 0 || color->z < 0) {
                return fail(ErrorCode::kParse, "{}.attenuationColor: must be non-negative", w);
            }
            d.attenuation_color = *color;
            // Absent means infinitely far (no absorption); a value must be positive.
            if (ext->Has("attenuationDistance")) {
                auto dist = value_number(*ext, "attenuationDistance", kInfinity, w);
                if (!dist) return dist.error().with_context(file_);
                if (!(*dist > 0)) {
                    return fail(ErrorCode::kParse, "{}.attenuationDistance: {} must be positive", w,
                                *dist);
                }
                d.attenuation_distance = *dist;
            }
        }
        auto texture = [&](const tinygltf::Value& ext, const char* key, const std::string& w,
                           TextureRef& out) -> Status {
            auto tex = value_texture(ext, key, w);
            if (!tex) return tex.error();
            out = *tex;
            return {};
        };
        if (const auto* ext = find_extension(m.extensions, "KHR_materials_specular")) {
            const std::string w = where + ".KHR_materials_specular";
            YAFRID_TRY(number(*ext, "specularFactor", 1.0f, w, 0.0f, 1.0f, d.specular));
            YAFRID_TRY(texture(*ext, "specularTexture", w, d.specular_texture));
            auto color = value_rgb(*ext, "specularColorFactor", Rgb(1.0f), w);
            if (!color) return color.error().with_context(file_);
            // Above 1 is allowed (F0 = min(0.04 colour, 1) may reach 1), below 0 is not.
            if (!is_finite(*color) || color->x < 0 || color->y < 0 || color->z < 0) {
                return fail(ErrorCode::kParse, "{}.specularColorFactor: must be non-negative", w);
            }
            d.specular_color = *color;
            YAFRID_TRY(texture(*ext, "specularColorTexture", w, d.specular_color_texture));
        }
        if (const auto* ext = find_extension(m.extensions, "KHR_materials_clearcoat")) {
            const std::string w = where + ".KHR_materials_clearcoat";
            YAFRID_TRY(number(*ext, "clearcoatFactor", 0.0f, w, 0.0f, 1.0f, d.clearcoat));
            YAFRID_TRY(texture(*ext, "clearcoatTexture", w, d.clearcoat_texture));
            YAFRID_TRY(number(*ext, "clearcoatRoughnessFactor", 0.0f, w, 0.0f, 1.0f,
                              d.clearcoat_roughness));
            YAFRID_TRY(
                texture(*ext, "clearcoatRoughnessTexture", w, d.clearcoat_roughness_texture));
            YAFRID_TRY(texture(*ext, "clearcoatNormalTexture", w, d.clearcoat_normal_texture));
            if (ext->Has("clearcoatNormalTexture")) {
                auto scale = value_number(ext->Get("clearcoatNormalTexture"), "scale", 1.0f,
                                          w + ".clearcoatNormalTexture");
                if (!scale) return scale.error().with_context(file_);
                d.clearcoat_normal_scale = *scale;
            }
        }
        if (const auto* ext = find_extension(m.extensions, "KHR_materials_sheen")) {
            const std::string w = where + ".KHR_materials_sheen";
            auto color = value_rgb(*ext, "sheenColorFactor", Rgb(0.0f), w);
            if (!color) return color.error().with_context(file_);
            for (int c = 0; c < 3; ++c) {
                if (!in_unit_interval((*color)[c]))
                    return fail(ErrorCode::kParse, "{}.sheenColorFactor: {} is outside [0, 1]", w,
                                (*color)[c]);
            }
            d.sheen_color = *color;
            YAFRID_TRY(texture(*ext, "sheenColorTexture", w, d.sheen_color_texture));
            YAFRID_TRY(
                number(*ext, "sheenRoughnessFactor", 0.0f, w, 0.0f, 1.0f, d.sheen_roughness));
            YAFRID_TRY(texture(*ext, "sheenRoughnessTexture", w, d.sheen_roughness_texture));
        }
        if (find_extension(m.extensions, "KHR_materials_unlit")) d.unlit = true;
        if (const auto* ext = find_extension(m.extensions, "KHR_materials_pbrSpecularGlossiness")) {
            YAFRID_TRY(convert_specular_glossiness(*ext, where, d));
        }
        return {};
    }

    // KHR_materials_pbrSpecularGlossiness (archived) converted to metallic-roughness with
    // KHR_materials_specular: metallic 0, base colour = diffuse, F0 = specular (specularColor =
    // specular / 0.04), roughness = 1 - glossiness. The conversion keeps the diffuse colour and the
    // reflectance at normal incidence; the diffuse base then loses 1 - F instead of 1 - max(F0), so
    // a warning says it is approximate.
    Status convert_specular_glossiness(const tinygltf::Value& ext, const std::string& where,
                                       MaterialDesc& d) {
        const std::string w = where + ".KHR_materials_pbrSpecularGlossiness";
        Rgb diffuse(1.0f);
        float alpha = 1;
        if (ext.Has("diffuseFactor")) {
            const tinygltf::Value& v = ext.Get("diffuseFactor");
            bool ok = v.IsArray() && v.ArrayLen() == 4;
            for (int i = 0; ok && i < 4; ++i) ok = v.Get(i).IsNumber();
            if (!ok) return fail(ErrorCode::kParse, "{}.diffuseFactor: expected 4 numbers", w);
            for (int i = 0; i < 4; ++i) {
                double c = v.Get(i).GetNumberAsDouble();
                if (!in_unit_interval(c))
                    return fail(ErrorCode::kParse, "{}.diffuseFactor: {} is outside [0, 1]", w, c);
                if (i < 3) diffuse[i] = float(c);
            }
            alpha = float(v.Get(3).GetNumberAsDouble());
        }
        auto specular = value_rgb(ext, "specularFactor", Rgb(1.0f), w);
        if (!specular) return specular.error().with_context(file_);
        for (int i = 0; i < 3; ++i) {
            if (!in_unit_interval((*specular)[i]))
                return fail(ErrorCode::kParse, "{}.specularFactor: {} is outside [0, 1]", w,
                            (*specular)[i]);
        }
        auto gloss = value_number(ext, "glossinessFactor", 1.0f, w);
        if (!gloss) return gloss.error().with_context(file_);
        if (!in_unit_interval(*gloss))
            return fail(ErrorCode::kParse, "{}.glossinessFactor: {} is outside [0, 1]", w, *gloss);
        auto diffuse_tex = value_texture(ext, "diffuseTexture", w);
        if (!diffuse_tex) return diffuse_tex.error();
        auto sg_tex = value_texture(ext, "specularGlossinessTexture", w);
        if (!sg_tex) return sg_tex.error();
        d.base_color = diffuse;
        d.base_alpha = alpha;
        d.base_color_texture = *diffuse_tex;
        d.metallic = 0;
        d.metallic_roughness_texture = {};
        d.roughness = 1 - *gloss;
        d.specular = 1;
        d.specular_color = *specular / 0.04f;
        if (sg_tex->valid()) {
            // RGB is the specular colour (sRGB), A the glossiness: roughness goes into a new
            // texture's G channel (metallic B = 0) with the factor baked in.
            const TextureDesc& src = scene_.textures[sg_tex->texture];
            TextureDesc mr;
            mr.name = src.name + " (roughness from glossiness)";
            mr.width = src.width;
            mr.height = src.height;
            mr.channels = 3;
            mr.wrap_s = src.wrap_s;
            mr.wrap_t = src.wrap_t;
            mr.nearest = src.nearest;
            const size_t n = size_t(src.width) * size_t(src.height);
            mr.texels.assign(n * 3, 0);
            const bool has_alpha = src.channels == 4;
            for (size_t i = 0; i < n; ++i) {
                float a = 1;
                if (has_alpha && src.texels.size() == n * 4) a = src.texels[i * 4 + 3] / 255.0f;
                if (has_alpha && src.texels_f.size() == n * 4) a = src.texels_f[i * 4 + 3];
                float rough = 1 - *gloss * a;
                mr.texels[i * 3 + 1] = uint8_t(std::lround(clamp(rough, 0.0f, 1.0f) * 255));
            }
            TextureRef ref = *sg_tex;
            ref.texture = int(scene_.textures.size());
            scene_.textures.push_back(std::move(mr));
            d.metallic_roughness_texture = ref;
            d.roughness = 1;
            d.specular_color_texture = *sg_tex;
        }
        scene_.warnings.push_back(fmt::format(
            "{}: {}: KHR_materials_pbrSpecularGlossiness converted to metallic-roughness "
            "(approximate)",
            file_, w));
        return {};
    }

    // KHR_draco_mesh_compression

    // The document with each Draco primitive's index accessor given the compressed view as its
    // buffer view (see parse()), or nothing if none needs it. The text was prescanned.
    // Also gives EXT_meshopt_compression's fallback buffers (which have no data, only a length)
    // a one-byte data URI, since tinygltf wants data behind every buffer; the views in them are
    // decoded from the compressed buffer instead (decode_meshopt()).
    static std::optional<std::string> compression_patch(std::string_view text, bool binary) {
        json doc = json::parse(text, nullptr, false);
        if (doc.is_discarded() || !doc.is_object()) return std::nullopt;
        bool changed = false;
        if (doc.contains("buffers") && doc["buffers"].is_array()) {
            json& buffers = doc["buffers"];
            for (size_t i = 0; i < buffers.size(); ++i) {
                json& b = buffers[i];
                if (!b.is_object() || b.contains("uri") || (binary && i == 0)) continue;
                if (!b.contains("extensions") || !b["extensions"].is_object() ||
                    !b["extensions"].contains("EXT_meshopt_compression"))
                    continue;
                b["uri"] = "data:application/octet-stream;base64,AA==";  // one zero byte
                b["byteLength"] = 1;
                changed = true;
            }
        }
        if (!doc.contains("meshes") || !doc["meshes"].is_array() || !doc.contains("accessors") ||
            !doc["accessors"].is_array())
            return changed ? std::optional<std::string>(doc.dump()) : std::nullopt;
        json& accessors = doc["accessors"];
        for (json& mesh : doc["meshes"]) {
            if (!mesh.is_object() || !mesh.contains("primitives") || !mesh["primitives"].is_array())
                continue;
            for (json& prim : mesh["primitives"]) {
                if (!prim.is_object() || !prim.contains("indices") ||
                    !prim["indices"].is_number_unsigned())
                    continue;
                const json* ext = nullptr;
                if (prim.contains("extensions") && prim["extensions"].is_object() &&
                    prim["extensions"].contains("KHR_draco_mesh_compression"))
                    ext = &prim["extensions"]["KHR_draco_mesh_compression"];
                if (!ext || !ext->is_object() || !ext->contains("bufferView") ||
                    !(*ext)["bufferView"].is_number_unsigned())
                    continue;
                const size_t index = prim["indices"].get<size_t>();
                if (index >= accessors.size() || !accessors[index].is_object() ||
                    accessors[index].contains("bufferView"))
                    continue;
                accessors[index]["bufferView"] = (*ext)["bufferView"];
                changed = true;
            }
        }
        if (!changed) return std::nullopt;
        return doc.dump();
    }

    // A decoded Draco primitive: each named attribute as floats, and the triangle indices.
    struct DracoPrimitive {
        std::map<std::string, int> attributes;  // glTF attribute name -> Draco unique id
        std::map<std::string, std::vector<float>> values;
        std::vector<uint32_t> indices;
        size_t points = 0;
    };

    Result<DracoPrimitive> decode_draco(const tinygltf::Value& ext, const tinygltf::Primitive& prim,
                                        const std::string& where) const {
        const std::string w = where + ".extensions.KHR_draco_mesh_compression";
        if (!ext.Get("bufferView").IsInt() || !ext.Get("attributes").IsObject()) {
            return fail(ErrorCode::kParse,
                        "{}: expected an integer 'bufferView' and an 'attributes' object", w);
        }
        if (prim.mode != TINYGLTF_MODE_TRIANGLES) {
            return fail(ErrorCode::kParse, "{}: Draco primitives must be TRIANGLES", w);
        }
        const int view_index = ext.Get("bufferView").GetNumberAsInt();
        if (view_index < 0 || size_t(view_index) >= model_.bufferViews.size()) {
            return fail(ErrorCode::kParse, "{}.bufferView: {} does not exist (the file has {})", w,
                        view_index, model_.bufferViews.size());
        }
        auto data = view_data(view_index, fmt::format("bufferViews[{}]", view_index));
        if (!data) return data.error();
        const size_t length = model_.bufferViews[view_index].byteLength;
        DracoPrimitive out;
        const tinygltf::Value& attrs = ext.Get("attributes");
        for (const std::string& key : attrs.Keys()) {
            if (!attrs.Get(key).IsInt()) {
                return fail(ErrorCode::kParse, "{}.attributes.{}: expected an integer", w, key);
            }
            out.attributes[key] = attrs.Get(key).GetNumberAsInt();
        }
        draco_codec::Mesh mesh;
        std::string message;
        if (!draco_codec::decode(*data, length, &mesh, &message)) {
            return fail(ErrorCode::kParse, "{}: the Draco data does not decode ({})", w, message);
        }
        out.points = mesh.points;
        out.indices = std::move(mesh.indices);
        for (const auto& [name, id] : out.attributes) {
            const int wanted = id;  // (clang 14 cannot capture a structured binding)
            auto it = std::find_if(
                mesh.attributes.begin(), mesh.attributes.end(),
                [wanted](const draco_codec::Attribute& a) { return a.unique_id == wanted; });
            if (it == mesh.attributes.end()) {
                return fail(ErrorCode::kParse,
                            "{}.attributes.{}: the Draco data has no attribute {}", w, name, id);
            }
            out.values[name] = std::move(it->values);
        }
        for (uint32_t index : out.indices) {
            if (index >= out.points) {
                return fail(ErrorCode::kParse, "{}: a Draco face uses point {} of {}", w, index,
                            out.points);
            }
        }
        // The accessors keep the counts and types: they must agree with what was decoded.
        if (prim.indices >= 0 && size_t(prim.indices) < model_.accessors.size() &&
            model_.accessors[prim.indices].count != out.indices.size()) {
            return fail(ErrorCode::kParse,
                        "{}: the Draco data has {} indices but accessors[{}] says {}", w,
                        out.indices.size(), prim.indices, model_.accessors[prim.indices].count);
        }
        return out;
    }

    Result<std::vector<float>> draco_attribute(DracoPrimitive& d, const std::string& name,
                                               int accessor, int type,
                                               const std::string& where) const {
        if (accessor < 0 || size_t(accessor) >= model_.accessors.size()) {
            return fail(ErrorCode::kParse, "{}: accessor {} does not exist (the file has {})",
                        where, accessor, model_.accessors.size());
        }
        const tinygltf::Accessor& acc = model_.accessors[accessor];
        if (acc.type != type) {
            return fail(ErrorCode::kParse, "{}: accessors[{}] has type {}, expected {}", where,
                        accessor, type_name(acc.type), type_name(type));
        }
        std::vector<float>& values = d.values[name];
        const size_t n = component_count(type);
        if (values.size() != d.points * n || acc.count != d.points) {
            return fail(ErrorCode::kParse,
                        "{}: the Draco data has {} values of {} for {} points; accessors[{}] says "
                        "{} {}",
                        where, values.size(), n, d.points, accessor, acc.count, type_name(type));
        }
        return std::move(values);
    }

    // EXT_meshopt_compression

    // Decodes every compressed buffer view into decoded_views_ (view_data() then serves them).
    Status decode_meshopt() {
        for (size_t i = 0; i < model_.bufferViews.size(); ++i) {
            const tinygltf::BufferView& view = model_.bufferViews[i];
            const auto* ext = find_extension(view.extensions, "EXT_meshopt_compression");
            if (!ext) continue;
            const std::string w =
                fmt::format("bufferViews[{}].extensions.EXT_meshopt_compression", i);
            auto integer = [&](const char* key, int64_t lo, int64_t hi, bool required,
                               int64_t fallback) -> Result<int64_t> {
                if (!ext->Has(key)) {
                    if (required) return fail(ErrorCode::kParse, "{}.{}: missing", w, key);
                    return fallback;
                }
                const tinygltf::Value& v = ext->Get(key);
                if (!v.IsNumber() || v.GetNumberAsDouble() != std::floor(v.GetNumberAsDouble()) ||
                    v.GetNumberAsDouble() < double(lo) || v.GetNumberAsDouble() > double(hi))
                    return fail(ErrorCode::kParse, "{}.{}: expected an integer in [{}, {}]", w, key,
                                lo, hi);
                return int64_t(v.GetNumberAsDouble());
            };
            auto buffer = integer("buffer", 0, int64_t(model_.buffers.size()) - 1, true, 0);
            if (!buffer) return buffer.error();
            auto offset = integer("byteOffset", 0, int64_t(1) << 40, false, 0);
            if (!offset) return offset.error();
            auto length = integer("byteLength", 1, int64_t(1) << 40, true, 0);
            if (!length) return length.error();
            auto stride = integer("byteStride", 1, 256, true, 0);
            if (!stride) return stride.error();
            auto count = integer("count", 1, int64_t(1) << 32, true, 0);
            if (!count) return count.error();
            std::string mode =
                ext->Get("mode").IsString() ? ext->Get("mode").Get<std::string>() : "";
            std::string filter =
                ext->Get("filter").IsString() ? ext->Get("filter").Get<std::string>() : "NONE";
            const std::vector<unsigned char>& src = model_.buffers[size_t(*buffer)].data;
            if (uint64_t(*offset) + uint64_t(*length) > src.size()) {
                return fail(ErrorCode::kParse,
                            "{}: bytes {}..{} lie outside buffers[{}], which has {} bytes", w,
                            *offset, *offset + *length, *buffer, src.size());
            }
            const uint64_t size = uint64_t(*count) * uint64_t(*stride);
            if (size != view.byteLength) {
                return fail(ErrorCode::kParse,
                            "{}: count {} times byteStride {} is not the view's byteLength {}", w,
                            *count, *stride, view.byteLength);
            }
            // The codecs expand by a bounded factor: a view that claims more from so few bytes
            // is refused before anything is allocated.
            if (size > uint64_t(*length) * 256 + (uint64_t(1) << 20)) {
                return fail(ErrorCode::kParse, "{}: {} bytes cannot decode into {} bytes", w,
                            *length, size);
            }
            std::vector<uint8_t> out(size);
            const unsigned char* data = src.data() + *offset;
            int rc = -1;
            if (mode == "ATTRIBUTES") {
                if (*stride % 4 != 0)
                    return fail(ErrorCode::kParse, "{}.byteStride: {} is not a multiple of 4", w,
                                *stride);
                rc = meshopt_decodeVertexBuffer(out.data(), size_t(*count), size_t(*stride), data,
                                                size_t(*length));
            } else if (mode == "TRIANGLES" || mode == "INDICES") {
                if (*stride != 2 && *stride != 4)
                    return fail(ErrorCode::kParse, "{}.byteStride: {} must be 2 or 4 for {}", w,
                                *stride, mode);
                if (mode == "TRIANGLES" && *count % 3 != 0)
                    return fail(ErrorCode::kParse, "{}.count: {} is not a multiple of 3", w,
                                *count);
                rc = mode == "TRIANGLES"
                         ? meshopt_decodeIndexBuffer(out.data(), size_t(*count), size_t(*stride),
                                                     data, size_t(*length))
                         : meshopt_decodeIndexSequence(out.data(), size_t(*count), size_t(*stride),
                                                       data, size_t(*length));
            } else {
                return fail(ErrorCode::kParse,
                            "{}.mode: '{}' is not ATTRIBUTES, TRIANGLES or INDICES", w, mode);
            }
            if (rc != 0) {
                return fail(ErrorCode::kParse, "{}: the compressed data does not decode (error {})",
                            w, rc);
            }
            if (filter == "OCTAHEDRAL" && mode == "ATTRIBUTES" && (*stride == 4 || *stride == 8)) {
                meshopt_decodeFilterOct(out.data(), size_t(*count), size_t(*stride));
            } else if (filter == "QUATERNION" && mode == "ATTRIBUTES" && *stride == 8) {
                meshopt_decodeFilterQuat(out.data(), size_t(*count), size_t(*stride));
            } else if (filter == "EXPONENTIAL" && mode == "ATTRIBUTES") {
                meshopt_decodeFilterExp(out.data(), size_t(*count), size_t(*stride));
            } else if (filter != "NONE") {
                return fail(ErrorCode::kParse,
                            "{}.filter: '{}' does not apply to mode {} with byteStride {}", w,
                            filter, mode, *stride);
            }
            decoded_views_[int(i)] = std::move(out);
        }
        return {};
    }

    // Skins and Morph Targets

    // JOINTS_0 and WEIGHTS_0, the primitive's morph targets and the mesh's default weights.
    template <typename Attribute>
    Status read_skinning_and_targets(const tinygltf::Mesh& mesh, const tinygltf::Primitive& prim,
                                     const std::string& where, Attribute& attribute, MeshDesc& m) {
        constexpr int kFloat = TINYGLTF_COMPONENT_TYPE_FLOAT;
        if (prim.attributes.count("JOINTS_0")) {
            std::vector<uint32_t> joints;
            if (auto it = prim.attributes.find("JOINTS_0"); it != prim.attributes.end()) {
                auto floats = attribute("JOINTS_0", TINYGLTF_TYPE_VEC4, {kFloat});
                // Draco hands joints over as floats; an accessor holds unsigned integers.
                if (floats.ok() && !floats->empty()) {
                    for (float f : *floats) joints.push_back(uint32_t(std::max(0.0f, f)));
                } else {
                    auto ints = read_accessor<uint32_t>(it->second, TINYGLTF_TYPE_VEC4,
                                                        {TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                                         TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
                                                        where + ".attributes.JOINTS_0");
                    if (!ints) return ints.error();
                    joints = std::move(*ints);
                }
            }
            auto weights = attribute("WEIGHTS_0", TINYGLTF_TYPE_VEC4,
                                     {kFloat, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                      TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT});
            if (!weights) return weights.error();
            if (weights->size() != joints.size()) {
                return fail(ErrorCode::kParse,
                            "{}.attributes: JOINTS_0 has {} entries but WEIGHTS_0 {}", where,
                            joints.size() / 4, weights->size() / 4);
            }
            for (size_t k = 0; k + 3 < joints.size(); k += 4) {
                std::array<uint16_t, 4> j{};
                for (int c = 0; c < 4; ++c) {
                    if (joints[k + c] > 65535)
                        return fail(ErrorCode::kParse,
                                    "{}.attributes.JOINTS_0: joint {} is too "
                                    "large",
                                    where, joints[k + c]);
                    j[c] = uint16_t(joints[k + c]);
                }
                m.joints.push_back(j);
                const std::vector<float>& w = *weights;
                m.joint_weights.emplace_back(w[k], w[k + 1], w[k + 2], w[k + 3]);
            }
        }
        for (size_t t = 0; t < prim.targets.size(); ++t) {
            const std::string tw = fmt::format("{}.targets[{}]", where, t);
            MorphTargetDesc target;
            for (const auto& [name, accessor] : prim.targets[t]) {
                std::vector<Vec3f>* out = name == "POSITION"  ? &target.positions
                                          : name == "NORMAL"  ? &target.normals
                                          : name == "TANGENT" ? &target.tangents
                                                              : nullptr;
                if (!out) continue;  // TEXCOORD_n and COLOR_n targets are allowed; not applied
                auto v = read_accessor<float>(
                    accessor, TINYGLTF_TYPE_VEC3,
                    {kFloat, TINYGLTF_COMPONENT_TYPE_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                     TINYGLTF_COMPONENT_TYPE_SHORT, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
                    tw + "." + name, quantized_);
                if (!v) return v.error();
                for (size_t k = 0; k + 2 < v->size(); k += 3)
                    out->emplace_back((*v)[k], (*v)[k + 1], (*v)[k + 2]);
            }
            m.targets.push_back(std::move(target));
        }
        for (double w : mesh.weights) {
            if (!std::isfinite(w))
                return fail(ErrorCode::kParse, "{}: the mesh's weights must be finite", where);
            m.weights.push_back(float(w));
        }
        if (!m.weights.empty() && m.weights.size() != m.targets.size()) {
            return fail(ErrorCode::kParse, "{}: the mesh has {} weights for {} morph targets",
                        where, m.weights.size(), m.targets.size());
        }
        return {};
    }

    Status read_skins() {
        for (size_t i = 0; i < model_.skins.size(); ++i) {
            const tinygltf::Skin& skin = model_.skins[i];
            const std::string where = fmt::format("skins[{}]", i);
            SkinDesc d;
            d.name = skin.name;
            for (int j : skin.joints) {
                if (j < 0 || size_t(j) >= model_.nodes.size()) {
                    return fail(ErrorCode::kParse,
                                "{}.joints: node {} does not exist (the file has {})", where, j,
                                model_.nodes.size());
                }
                d.joints.push_back(j);
            }
            d.inverse_bind.assign(d.joints.size(), Mat4::identity());
            if (skin.inverseBindMatrices >= 0) {
                auto m = read_accessor<float>(skin.inverseBindMatrices, TINYGLTF_TYPE_MAT4,
                                              {TINYGLTF_COMPONENT_TYPE_FLOAT},
                                              where + ".inverseBindMatrices");
                if (!m) return m.error();
                if (m->size() != 16 * d.joints.size()) {
                    return fail(ErrorCode::kParse,
                                "{}.inverseBindMatrices: {} matrices for {} joints", where,
                                m->size() / 16, d.joints.size());
                }
                for (size_t j = 0; j < d.joints.size(); ++j) {
                    std::array<float, 16> v;
                    std::copy_n(m->begin() + 16 * j, 16, v.begin());
                    for (float f : v) {
                        if (!std::isfinite(f))
                            return fail(ErrorCode::kParse,
                                        "{}.inverseBindMatrices: matrix {} is not finite", where,
                                        j);
                    }
                    d.inverse_bind[j] = Mat4::from_column_major(v.data());
                }
            }
            scene_.skins.push_back(std::move(d));
        }
        return {};
    }

    // A skinned node's mesh: its primitives have joints and weights, each joint within the skin.
    Status check_skin_of(const tinygltf::Node& node, const std::string& where) const {
        if (size_t(node.skin) >= scene_.skins.size()) {
            return fail(ErrorCode::kParse, "{}.skin: skin {} does not exist (the file has {})",
                        where, node.skin, scene_.skins.size());
        }
        const size_t joints = scene_.skins[size_t(node.skin)].joints.size();
        if (size_t(node.mesh) >= mesh_primitives_.size()) return {};
        for (int id : mesh_primitives_[size_t(node.mesh)]) {
            const MeshDesc& m = scene_.meshes[size_t(id)];
            for (const auto& j : m.joints) {
                for (uint16_t k : j) {
                    if (k >= joints) {
                        return fail(ErrorCode::kParse,
                                    "{}: mesh '{}' uses joint {} but skins[{}] has {} joints",
                                    where, m.name, k, node.skin, joints);
                    }
                }
            }
        }
        return {};
    }

    // Meshes

    Status read_meshes() {
        using Floats = std::vector<float>;
        constexpr int kFloat = TINYGLTF_COMPONENT_TYPE_FLOAT;
        for (size_t i = 0; i < model_.meshes.size(); ++i) {
            const tinygltf::Mesh& mesh = model_.meshes[i];
            std::vector<int> ids;
            for (size_t j = 0; j < mesh.primitives.size(); ++j) {
                const tinygltf::Primitive& prim = mesh.primitives[j];
                const std::string where = fmt::format("meshes[{}].primitives[{}]", i, j);
                MeshDesc m;
                m.name = mesh.name.empty() ? fmt::format("meshes[{}]", i) : mesh.name;
                if (mesh.primitives.size() > 1) m.name += fmt::format(".primitives[{}]", j);

                int mode = prim.mode;
                if (mode == TINYGLTF_MODE_POINTS || mode == TINYGLTF_MODE_LINE ||
                    mode == TINYGLTF_MODE_LINE_LOOP || mode == TINYGLTF_MODE_LINE_STRIP) {
                    // Points and lines have no area to hit: the rest of the file still renders.
                    scene_.warnings.push_back(
                        fmt::format("{}: {} (mesh '{}'): {} skipped (only triangles are rendered)",
                                    file_, where, m.name, mode_name(mode)));
                    continue;
                }
                if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
                    mode != TINYGLTF_MODE_TRIANGLE_FAN) {
                    return fail(ErrorCode::kParse,
                                "{}.mode: {} is not a glTF primitive mode (0 to 6)", where, mode);
                }

                // KHR_draco_mesh_compression: the attributes it names (and the indices) come from
                // the decoded Draco mesh; the rest from their accessors.
                std::optional<DracoPrimitive> draco;
                if (const auto* ext =
                        find_extension(prim.extensions, "KHR_draco_mesh_compression")) {
                    auto decoded = decode_draco(*ext, prim, where);
                    if (!decoded) return decoded.error();
                    draco = std::move(*decoded);
                }
                auto attribute = [&](const char* name, int type,
                                     std::initializer_list<int> types) -> Result<Floats> {
                    auto it = prim.attributes.find(name);
                    if (it == prim.attributes.end()) return Floats{};
                    const std::string w = where + ".attributes." + name;
                    if (draco && draco->attributes.count(name)) {
                        return draco_attribute(*draco, name, it->second, type, w);
                    }
                    // KHR_mesh_quantization: integer positions, normals, tangents and texture
                    // coordinates, normalized or not (the node transform scales them back).
                    if (quantized_ && (std::string_view(name) == "POSITION" ||
                                       std::string_view(name) == "NORMAL" ||
                                       std::string_view(name) == "TANGENT" ||
                                       std::string_view(name).starts_with("TEXCOORD_"))) {
                        return read_accessor<float>(
                            it->second, type,
                            {kFloat, TINYGLTF_COMPONENT_TYPE_BYTE,
                             TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_SHORT,
                             TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
                            w, true);
                    }
                    return read_accessor<float>(it->second, type, types, w);
                };
                if (!prim.attributes.count("POSITION")) {
                    return fail(ErrorCode::kParse, "{}.attributes: POSITION is missing", where);
                }
                auto positions = attribute("POSITION", TINYGLTF_TYPE_VEC3, {kFloat});
                if (!positions) return positions.error();
                auto normals = attribute("NORMAL", TINYGLTF_TYPE_VEC3, {kFloat});
                if (!normals) return normals.error();
                auto tangents = attribute("TANGENT", TINYGLTF_TYPE_VEC4, {kFloat});
                if (!tangents) return tangents.error();
                // COLOR_0: RGB or RGBA, float or normalized unsigned byte or short.
                Floats colors;
                int color_channels = 0;
                if (auto it = prim.attributes.find("COLOR_0"); it != prim.attributes.end()) {
                    int type = it->second >= 0 && size_t(it->second) < model_.accessors.size()
                                   ? model_.accessors[it->second].type
                                   : TINYGLTF_TYPE_VEC4;
                    color_channels = type == TINYGLTF_TYPE_VEC3 ? 3 : 4;
                    auto c = attribute(
                        "COLOR_0", color_channels == 3 ? TINYGLTF_TYPE_VEC3 : TINYGLTF_TYPE_VEC4,
                        {kFloat, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                         TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT});
                    if (!c) return c.error();
                    colors = std::move(*c);
                }
                std::array<Floats, 2> uvs;
                for (int set = 0; set < 2; ++set) {
                    auto uv = attribute(set == 0 ? "TEXCOORD_0" : "TEXCOORD_1", TINYGLTF_TYPE_VEC2,
                                        {kFloat, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                         TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT});
                    if (!uv) return uv.error();
                    uvs[set] = std::move(*uv);
                }
                for (size_t k = 0; k + 2 < positions->size(); k += 3) {
                    const Floats& p = *positions;
                    m.positions.emplace_back(p[k], p[k + 1], p[k + 2]);
                }
                for (size_t k = 0; k + 2 < normals->size(); k += 3) {
                    const Floats& nn = *normals;
                    m.normals.emplace_back(nn[k], nn[k + 1], nn[k + 2]);
                }
                for (size_t k = 0; k + 3 < tangents->size(); k += 4) {
                    const Floats& t = *tangents;
                    m.tangents.emplace_back(t[k], t[k + 1], t[k + 2], t[k + 3]);
                }
                for (size_t k = 0; color_channels > 0 && k + color_channels <= colors.size();
                     k += color_channels) {
                    float a = color_channels == 4 ? colors[k + 3] : 1.0f;
                    m.colors.emplace_back(colors[k], colors[k + 1], colors[k + 2], a);
                }
                for (int set = 0; set < 2; ++set) {
                    auto& dst = set == 0 ? m.uvs : m.uvs1;
                    for (size_t k = 0; k + 1 < uvs[set].size(); k += 2) {
                        dst.emplace_back(uvs[set][k], uvs[set][k + 1]);
                    }
                }
                YAFRID_TRY(read_skinning_and_targets(mesh, prim, where, attribute, m));
                if (draco) {
                    if (prim.indices < 0) {
                        return fail(ErrorCode::kParse,
                                    "{}.indices: a Draco-compressed primitive needs an indices "
                                    "accessor",
                                    where);
                    }
                    m.indices = std::move(draco->indices);
                } else if (prim.indices >= 0) {
                    auto indices = read_accessor<uint32_t>(prim.indices, TINYGLTF_TYPE_SCALAR,
                                                           {TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                                            TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                                                            TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT},
                                                           where + ".indices");
                    if (!indices) return indices.error();
                    m.indices = std::move(*indices);
                } else {
                    m.indices.resize(m.positions.size());
                    for (size_t k = 0; k < m.indices.size(); ++k) m.indices[k] = uint32_t(k);
                }
                if (mode != TINYGLTF_MODE_TRIANGLES)
                    m.indices =
                        strip_or_fan_to_triangles(m.indices, mode == TINYGLTF_MODE_TRIANGLE_FAN);
                if (prim.material >= 0) {
                    if (size_t(prim.material) >= model_.materials.size()) {
                        return fail(ErrorCode::kParse,
                                    "{}.material: material {} does not exist (the file has {})",
                                    where, prim.material, model_.materials.size());
                    }
                    m.material = prim.material;
                }
                // glTF: "When normals are not specified, client implementations MUST calculate
                // flat normals."
                if (m.normals.empty()) YAFRID_TRY(make_flat_shaded(m, file_ + ": " + where));
                YAFRID_TRY(finish_mesh(m, file_ + ": " + where));
                ids.push_back(static_cast<int>(scene_.meshes.size()));
                scene_.meshes.push_back(std::move(m));
            }
            mesh_primitives_.push_back(std::move(ids));
        }
        return {};
    }

    // Cameras and Lights

    Status read_cameras() {
        for (size_t i = 0; i < model_.cameras.size(); ++i) {
            const tinygltf::Camera& c = model_.cameras[i];
            const std::string where = fmt::format("cameras[{}]", i);
            if (c.type == "orthographic") {
                const tinygltf::OrthographicCamera& o = c.orthographic;
                if (!(o.ymag != 0) || !std::isfinite(o.ymag) || !(o.xmag != 0) ||
                    !std::isfinite(o.xmag)) {
                    return fail(ErrorCode::kParse,
                                "{}.orthographic: xmag and ymag must be finite and not zero",
                                where);
                }
                CameraDesc d;
                d.name = c.name;
                d.orthographic = true;
                d.ymag = float(std::abs(o.ymag));
                d.aspect = float(std::abs(o.xmag / o.ymag));
                scene_.cameras.push_back(d);
                continue;
            }
            if (c.type != "perspective") {
                return fail(ErrorCode::kParse, "{}.type: '{}' is not perspective or orthographic",
                            where, c.type);
            }
            const tinygltf::PerspectiveCamera& p = c.perspective;
            if (!(p.yfov > 0 && p.yfov < kPi)) {
                return fail(ErrorCode::kParse,
                            "{}.perspective.yfov: {} must be between 0 and pi radians", where,
                            p.yfov);
            }
            if (!(p.znear > 0)) {
                return fail(ErrorCode::kParse, "{}.perspective.znear: {} must be positive", where,
                            p.znear);
            }
            if (!(p.aspectRatio >= 0)) {
                return fail(ErrorCode::kParse, "{}.perspective.aspectRatio: {} must be positive",
                            where, p.aspectRatio);
            }
            CameraDesc d;
            d.name = c.name;
            d.yfov = float(p.yfov);
            d.aspect = float(p.aspectRatio);
            d.znear = float(p.znear);
            scene_.cameras.push_back(d);
        }
        return {};
    }

    Status read_lights() {
        for (size_t i = 0; i < model_.lights.size(); ++i) {
            const tinygltf::Light& l = model_.lights[i];
            const std::string where = fmt::format("extensions.KHR_lights_punctual.lights[{}]", i);
            LightDesc d;
            d.name = l.name;
            if (l.type == "point") {
                d.type = LightType::kPoint;
            } else if (l.type == "spot") {
                d.type = LightType::kSpot;
            } else if (l.type == "directional") {
                d.type = LightType::kDirectional;
            } else {
                return fail(ErrorCode::kParse, "{}.type: '{}' is not point, spot or directional",
                            where, l.type);
            }
            if (!l.color.empty()) {
                if (l.color.size() != 3) {
                    return fail(ErrorCode::kParse, "{}.color: expected 3 numbers", where);
                }
                d.color = Rgb(float(l.color[0]), float(l.color[1]), float(l.color[2]));
                if (!is_finite(d.color) || d.color.x < 0 || d.color.y < 0 || d.color.z < 0) {
                    return fail(ErrorCode::kParse, "{}.color: must be non-negative", where);
                }
            }
            if (!(l.intensity >= 0 && std::isfinite(l.intensity))) {
                return fail(ErrorCode::kParse, "{}.intensity: {} must be non-negative", where,
                            l.intensity);
            }
            d.intensity = float(l.intensity);
            if (!(l.range >= 0)) {
                return fail(ErrorCode::kParse, "{}.range: {} must be positive", where, l.range);
            }
            d.range = float(l.range);
            if (d.type == LightType::kSpot) {
                const double inner = l.spot.innerConeAngle, outer = l.spot.outerConeAngle;
                // inner == outer is allowed: exporters write it for a hard-edged spot.
                if (!(outer > 0 && outer <= kPi / 2 + 1e-6)) {
                    return fail(ErrorCode::kParse,
                                "{}.spot.outerConeAngle: {} must be in (0, pi/2]", where, outer);
                }
                if (!(inner >= 0 && inner <= outer)) {
                    return fail(ErrorCode::kParse,
                                "{}.spot.innerConeAngle: {} must be in [0, outerConeAngle = {}]",
                                where, inner, outer);
                }
                d.inner_cone_angle = float(inner);
                d.outer_cone_angle = float(outer);
            }
            scene_.lights.push_back(d);
        }
        return {};
    }

    // Nodes and Scene

    // EXT_mesh_gpu_instancing: TRANSLATION, ROTATION and SCALE accessors of one count, each
    // optional; instance k is T(k) * R(k) * S(k).
    Status read_gpu_instances(const tinygltf::Value& ext, const std::string& where, NodeDesc* d) {
        const tinygltf::Value& attributes = ext.Get("attributes");
        // (tinygltf keeps an empty object as a null value: "names none" below says it.)
        if (!attributes.IsObject() && attributes.Type() != tinygltf::NULL_TYPE)
            return fail(ErrorCode::kParse, "{}.attributes: expected an object", where);
        if (d->meshes.empty()) {
            scene_.warnings.push_back(
                fmt::format("{}: {}: the node has no mesh to instance; skipped", file_, where));
            return {};
        }
        const std::initializer_list<int> kRotationTypes = {TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                           TINYGLTF_COMPONENT_TYPE_BYTE,
                                                           TINYGLTF_COMPONENT_TYPE_SHORT};
        std::vector<float> columns[3];  // translation, rotation, scale
        const char* names[3] = {"TRANSLATION", "ROTATION", "SCALE"};
        size_t count = 0;
        bool any = false;
        for (int k = 0; k < 3; ++k) {
            const tinygltf::Value& index = attributes.Get(names[k]);
            if (!index.IsNumber() && !index.IsInt()) {
                if (index.Type() != tinygltf::NULL_TYPE)
                    return fail(ErrorCode::kParse, "{}.attributes.{}: expected an accessor index",
                                where, names[k]);
                continue;
            }
            const std::string w = fmt::format("{}.attributes.{}", where, names[k]);
            const int type = k == 1 ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3;
            auto v = k == 1 ? read_accessor<float>(index.GetNumberAsInt(), type, kRotationTypes, w)
                            : read_accessor<float>(index.GetNumberAsInt(), type,
                                                   {TINYGLTF_COMPONENT_TYPE_FLOAT}, w);
            if (!v) return v.error();
            const size_t n = v->size() / (k == 1 ? 4 : 3);
            if (any && n != count)
                return fail(ErrorCode::kParse,
                            "{}: has {} instances but the other attributes have {}; all must "
                            "have the same count",
                            w, n, count);
            for (float x : *v) {
                if (!std::isfinite(x))
                    return fail(ErrorCode::kParse, "{}: values must be finite", w);
            }
            count = n;
            any = true;
            columns[k] = std::move(*v);
        }
        if (!any)
            return fail(ErrorCode::kParse,
                        "{}.attributes: names none of TRANSLATION, ROTATION and SCALE", where);
        gpu_instances_ += count * d->meshes.size();
        if (gpu_instances_ > kMaxGpuInstances)
            return fail(ErrorCode::kUnsupported,
                        "{}: the file's nodes place meshes {} times by EXT_mesh_gpu_instancing, "
                        "more than the {} supported",
                        where, gpu_instances_, kMaxGpuInstances);
        d->instances.reserve(count);
        for (size_t i = 0; i < count; ++i) {
            Vec3f t(0.0f), s(1.0f);
            Quat r{};
            if (!columns[0].empty())
                t = {columns[0][3 * i], columns[0][3 * i + 1], columns[0][3 * i + 2]};
            if (!columns[1].empty()) {
                const float* q = &columns[1][4 * i];
                if (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] < 1e-12f)
                    return fail(ErrorCode::kParse,
                                "{}.attributes.ROTATION: instance {} has a zero quaternion", where,
                                i);
                r = normalize(Quat{q[0], q[1], q[2], q[3]});
            }
            if (!columns[2].empty())
                s = {columns[2][3 * i], columns[2][3 * i + 1], columns[2][3 * i + 2]};
            d->instances.push_back(Mat4::trs(t, r, s));
        }
        if (count == 0) {
            scene_.warnings.push_back(fmt::format(
                "{}: {}: has no instances, so the node's mesh is not drawn", file_, where));
            d->meshes.clear();
        }
        return {};
    }

    Status read_nodes() {
        const size_t n = model_.nodes.size();
        parent_.assign(n, -1);
        for (size_t i = 0; i < n; ++i) {
            const tinygltf::Node& node = model_.nodes[i];
            const std::string where = fmt::format("nodes[{}]", i);
            NodeDesc d;
            d.name = node.name;
            if (node.skin >= 0 && node.mesh >= 0) YAFRID_TRY(check_skin_of(node, where));
            if (node.skin >= 0) d.skin = node.skin;
            for (double w : node.weights) {
                if (!std::isfinite(w))
                    return fail(ErrorCode::kParse, "{}.weights: must be finite", where);
                d.weights.push_back(float(w));
            }
            if (!node.matrix.empty()) {
                if (node.matrix.size() != 16) {
                    return fail(ErrorCode::kParse, "{}.matrix: expected 16 numbers", where);
                }
                std::array<float, 16> v;
                for (int k = 0; k < 16; ++k) v[k] = float(node.matrix[k]);
                d.matrix = Mat4::from_column_major(v.data());
            } else {
                auto check = [&](const std::vector<double>& v, size_t size, const char* name) {
                    return v.empty() || v.size() == size
                               ? Status{}
                               : Status(fail(ErrorCode::kParse, "{}.{}: expected {} numbers", where,
                                             name, size));
                };
                YAFRID_TRY(check(node.translation, 3, "translation"));
                YAFRID_TRY(check(node.rotation, 4, "rotation"));
                YAFRID_TRY(check(node.scale, 3, "scale"));
                const auto& t = node.translation;
                const auto& r = node.rotation;
                const auto& s = node.scale;
                if (!t.empty()) d.translation = Vec3f(float(t[0]), float(t[1]), float(t[2]));
                if (!r.empty())
                    d.rotation = Quat{float(r[0]), float(r[1]), float(r[2]), float(r[3])};
                if (!s.empty()) d.scale = Vec3f(float(s[0]), float(s[1]), float(s[2]));
            }
            for (int c : node.children) {
                if (c < 0 || size_t(c) >= n) {
                    return fail(ErrorCode::kParse,
                                "{}.children: node {} does not exist (the file has {})", where, c,
                                n);
                }
                if (parent_[c] != -1) {
                    return fail(ErrorCode::kParse,
                                "nodes[{}] is a child of both nodes[{}] and nodes[{}]; a node may "
                                "have only one parent",
                                c, parent_[c], i);
                }
                parent_[c] = static_cast<int>(i);
                d.children.push_back(c);
            }
            if (node.mesh >= 0) {
                if (size_t(node.mesh) >= model_.meshes.size()) {
                    return fail(ErrorCode::kParse,
                                "{}.mesh: mesh {} does not exist (the file has {})", where,
                                node.mesh, model_.meshes.size());
                }
                d.meshes = mesh_primitives_[node.mesh];
            }
            if (node.camera >= 0) {
                if (size_t(node.camera) >= scene_.cameras.size()) {
                    return fail(ErrorCode::kParse,
                                "{}.camera: camera {} does not exist (the file has {})", where,
                                node.camera, scene_.cameras.size());
                }
                d.camera = node.camera;
            }
            if (const auto* ext = find_extension(node.extensions, "KHR_lights_punctual")) {
                const tinygltf::Value& light = ext->Get("light");
                if (!light.IsInt() || light.GetNumberAsInt() < 0 ||
                    size_t(light.GetNumberAsInt()) >= scene_.lights.size()) {
                    return fail(
                        ErrorCode::kParse,
                        "{}.extensions.KHR_lights_punctual.light: expected the index of one "
                        "of the file's {} lights",
                        where, scene_.lights.size());
                }
                d.light = light.GetNumberAsInt();
            }
            if (const auto* ext = find_extension(node.extensions, "EXT_mesh_gpu_instancing"))
                YAFRID_TRY(
                    read_gpu_instances(*ext, where + ".extensions.EXT_mesh_gpu_instancing", &d));
            scene_.nodes.push_back(std::move(d));
        }
        // Each node has at most one parent now, so a node is on or under a cycle exactly when its
        // chain of parents never ends. flatten() relies on there being none.
        std::vector<char> state(n, 0);  // 0 unseen, 1 on the current chain, 2 ends at a root
        for (size_t start = 0; start < n; ++start) {
            std::vector<int> chain;
            int x = static_cast<int>(start);
            while (x != -1 && state[x] == 0) {
                state[x] = 1;
                chain.push_back(x);
                x = parent_[x];
            }
            if (x != -1 && state[x] == 1) {
                std::string cycle = fmt::format("nodes[{}]", x);
                for (int y = parent_[x]; y != x; y = parent_[y]) {
                    cycle = fmt::format("nodes[{}] -> ", y) + cycle;
                }
                cycle = fmt::format("nodes[{}] -> ", x) + cycle;
                return fail(ErrorCode::kParse,
                            "the node hierarchy has a cycle ({}, each the parent of the next)",
                            cycle);
            }
            for (int y : chain) state[y] = 2;
        }
        return {};
    }

    Status read_scene() {
        if (model_.scenes.empty()) {
            // No scene: show every root node.
            for (size_t i = 0; i < parent_.size(); ++i) {
                if (parent_[i] == -1) scene_.roots.push_back(static_cast<int>(i));
            }
            return {};
        }
        const int index = model_.defaultScene >= 0 ? model_.defaultScene : 0;
        if (size_t(index) >= model_.scenes.size()) {
            return fail(ErrorCode::kParse, "scene: scene {} does not exist (the file has {})",
                        index, model_.scenes.size());
        }
        for (int r : model_.scenes[index].nodes) {
            if (r < 0 || size_t(r) >= parent_.size()) {
                return fail(ErrorCode::kParse,
                            "scenes[{}].nodes: node {} does not exist (the file has {})", index, r,
                            parent_.size());
            }
            if (parent_[r] != -1) {
                return fail(ErrorCode::kParse,
                            "scenes[{}].nodes: nodes[{}] is not a root (it is a child of "
                            "nodes[{}])",
                            index, r, parent_[r]);
            }
            scene_.roots.push_back(r);
        }
        return {};
    }

    // Animations

    Status read_animations() {
        for (size_t a = 0; a < model_.animations.size(); ++a) {
            const tinygltf::Animation& anim = model_.animations[a];
            AnimationDesc d;
            d.name = anim.name;
            for (size_t c = 0; c < anim.channels.size(); ++c) {
                const tinygltf::AnimationChannel& ch = anim.channels[c];
                const std::string where = fmt::format("animations[{}].channels[{}]", a, c);
                AnimationChannel out;
                if (ch.target_path == "translation") {
                    out.path = AnimationPath::kTranslation;
                } else if (ch.target_path == "rotation") {
                    out.path = AnimationPath::kRotation;
                } else if (ch.target_path == "scale") {
                    out.path = AnimationPath::kScale;
                } else if (ch.target_path == "weights") {
                    out.path = AnimationPath::kWeights;
                } else {
                    return fail(ErrorCode::kParse,
                                "{}.target.path: '{}' is not translation, rotation, scale or "
                                "weights",
                                where, ch.target_path);
                }
                if (ch.target_node < 0) continue;  // the spec says to ignore such a channel
                if (size_t(ch.target_node) >= scene_.nodes.size()) {
                    return fail(ErrorCode::kParse,
                                "{}.target.node: node {} does not exist (the file has {})", where,
                                ch.target_node, scene_.nodes.size());
                }
                if (scene_.nodes[ch.target_node].matrix && out.path != AnimationPath::kWeights) {
                    return fail(
                        ErrorCode::kParse,
                        "{}: targets nodes[{}], which has a matrix; animated nodes must use "
                        "translation, rotation and scale",
                        where, ch.target_node);
                }
                out.node = ch.target_node;
                if (ch.sampler < 0 || size_t(ch.sampler) >= anim.samplers.size()) {
                    return fail(ErrorCode::kParse,
                                "{}.sampler: sampler {} does not exist (the animation has {})",
                                where, ch.sampler, anim.samplers.size());
                }
                const tinygltf::AnimationSampler& s = anim.samplers[ch.sampler];
                const std::string sw = fmt::format("animations[{}].samplers[{}]", a, ch.sampler);
                if (s.interpolation == "LINEAR") {
                    out.interpolation = Interpolation::kLinear;
                } else if (s.interpolation == "STEP") {
                    out.interpolation = Interpolation::kStep;
                } else if (s.interpolation == "CUBICSPLINE") {
                    out.interpolation = Interpolation::kCubicSpline;
                } else {
                    return fail(ErrorCode::kParse,
                                "{}.interpolation: '{}' is not LINEAR, STEP or CUBICSPLINE", sw,
                                s.interpolation);
                }
                auto times = read_accessor<float>(s.input, TINYGLTF_TYPE_SCALAR,
                                                  {TINYGLTF_COMPONENT_TYPE_FLOAT}, sw + ".input");
                if (!times) return times.error();
                for (size_t k = 0; k < times->size(); ++k) {
                    const float t = (*times)[k];
                    if (!std::isfinite(t) || (k > 0 && !(t > (*times)[k - 1]))) {
                        return fail(ErrorCode::kParse,
                                    "{}.input: key times must be finite and increasing (key {} is "
                                    "at {} s)",
                                    sw, k, t);
                    }
                }
                const bool rotation = out.path == AnimationPath::kRotation;
                const bool weights = out.path == AnimationPath::kWeights;
                // A weights channel has one value per morph target of the node's mesh.
                size_t targets = 0;
                for (int m : scene_.nodes[ch.target_node].meshes)
                    targets = std::max(targets, scene_.meshes[size_t(m)].targets.size());
                if (weights && targets == 0) {
                    scene_.warnings.push_back(fmt::format(
                        "{}: {}: animates the weights of nodes[{}], whose mesh has no morph "
                        "targets; skipped",
                        file_, where, ch.target_node));
                    continue;
                }
                auto values =
                    weights
                        ? read_accessor<float>(
                              s.output, TINYGLTF_TYPE_SCALAR,
                              {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                               TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_SHORT,
                               TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
                              sw + ".output")
                    : rotation
                        ? read_accessor<float>(
                              s.output, TINYGLTF_TYPE_VEC4,
                              {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                               TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_SHORT,
                               TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
                              sw + ".output")
                        : read_accessor<float>(s.output, TINYGLTF_TYPE_VEC3,
                                               {TINYGLTF_COMPONENT_TYPE_FLOAT}, sw + ".output");
                if (!values) return values.error();
                const size_t per_key = out.interpolation == Interpolation::kCubicSpline ? 3 : 1;
                const size_t width = weights ? targets : rotation ? 4 : 3;
                out.width = int(width);
                if (values->size() != times->size() * per_key * width) {
                    return fail(ErrorCode::kParse,
                                "{}.output: has {} elements but {} keys{} need {}", sw,
                                values->size() / width, times->size(),
                                per_key == 3 ? " (in-tangent, value, out-tangent each)" : "",
                                times->size() * per_key);
                }
                for (float v : *values) {
                    if (!std::isfinite(v)) {
                        return fail(ErrorCode::kParse, "{}.output: has a non-finite value", sw);
                    }
                }
                out.times = std::move(*times);
                out.values = std::move(*values);
                d.channels.push_back(std::move(out));
            }
            scene_.animations.push_back(std::move(d));
        }
        return {};
    }

    // The largest count of an accessor whose elements are all in its buffer view's bytes.
    size_t largest_backed_count() const {
        if (largest_backed_) return *largest_backed_;
        size_t largest = 0;
        for (const tinygltf::Accessor& a : model_.accessors) {
            if (a.bufferView < 0 || size_t(a.bufferView) >= model_.bufferViews.size()) continue;
            const tinygltf::BufferView& bv = model_.bufferViews[size_t(a.bufferView)];
            size_t elem = component_count(a.type) * component_size(a.componentType);
            if (elem == 0 || a.count == 0 || a.byteOffset > bv.byteLength) continue;
            if ((bv.byteLength - a.byteOffset) / elem >= a.count)
                largest = std::max(largest, a.count);
        }
        largest_backed_ = largest;
        return largest;
    }

    // Importer Members

    struct UriEntry {
        std::string raw;      // as written in the file
        std::string decoded;  // percent-decoded, relative to the scene's folder
        std::string where;    // "buffers[2]"
    };

    fs::path path_;
    fs::path root_;
    std::string file_;  // the file's name, starting every message
    tinygltf::Model model_;
    mutable std::optional<size_t> largest_backed_;  // of largest_backed_count()
    SceneDesc scene_;
    std::map<std::string, UriEntry> uris_;  // keyed by tinygltf's decoding of the URI
    std::map<std::string, fs::path> resolved_;
    std::string last_refused_;
    std::optional<Error> callback_error_;
    std::map<int, std::string> image_errors_;
    std::map<int, int> texture_map_;                 // glTF texture -> SceneDesc::textures
    std::vector<std::vector<int>> mesh_primitives_;  // glTF mesh -> SceneDesc::meshes
    std::vector<int> parent_;
    size_t gpu_instances_ = 0;  // placements asked for by EXT_mesh_gpu_instancing so far
    bool quantized_ = false;    // KHR_mesh_quantization is used
    std::map<int, std::vector<uint8_t>> decoded_views_;  // EXT_meshopt_compression views
};

}  // namespace

Result<SceneDesc> load_gltf(const std::filesystem::path& path) {
    try {
        return GltfImporter(path).run();
    } catch (const std::bad_alloc&) {
        return make_error(ErrorCode::kIo, "{}: out of memory while importing",
                          path.filename().string());
    } catch (const std::exception& e) {
        return make_error(ErrorCode::kInternal, "{}: {}", path.filename().string(), e.what());
    }
}

}  // namespace yafrid
