// Strict number parsing (see parse.h).
#include "util/parse.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>

namespace yafrid {

namespace {
std::string shown(std::string_view text) {
    constexpr size_t kShown = 40;
    std::string s(text.substr(0, kShown));
    if (text.size() > kShown) s += "...";
    return s;
}
}  // namespace

Result<int64_t> parse_integer(std::string_view text, const std::string& field, int64_t lo,
                              int64_t hi) {
    int64_t v = 0;
    auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (text.empty() || ec == std::errc::invalid_argument || end != text.data() + text.size())
        return make_error(ErrorCode::kInvalidArgument, "{}: expected an integer, got '{}'", field,
                          shown(text));
    if (ec == std::errc::result_out_of_range || v < lo || v > hi)
        return make_error(ErrorCode::kInvalidArgument, "{}: must be between {} and {} (got '{}')",
                          field, lo, hi, shown(text));
    return v;
}

Result<double> parse_number(std::string_view text, const std::string& field, double lo, double hi) {
    double v = 0;
    auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v,
                                     std::chars_format::fixed | std::chars_format::scientific);
    if (text.empty() || ec == std::errc::invalid_argument || end != text.data() + text.size() ||
        !std::isfinite(v))
        return make_error(ErrorCode::kInvalidArgument, "{}: expected a finite number, got '{}'",
                          field, shown(text));
    if (ec == std::errc::result_out_of_range || v < lo || v > hi)
        return make_error(ErrorCode::kInvalidArgument, "{}: must be between {} and {} (got '{}')",
                          field, lo, hi, shown(text));
    return v;
}

int json_nesting_depth(std::string_view text) {
    int depth = 0, deepest = 0;
    bool in_string = false, escaped = false;
    for (char c : text) {
        if (in_string) {
            if (escaped) {
                escaped = false;
            } else if (c == '\\') {
                escaped = true;
            } else if (c == '"') {
                in_string = false;
            }
            continue;
        }
        if (c == '"') {
            in_string = true;
        } else if (c == '[' || c == '{') {
            deepest = std::max(deepest, ++depth);
        } else if ((c == ']' || c == '}') && depth > 0) {
            --depth;
        }
    }
    return deepest;
}

std::string terminal_safe(std::string_view text) {
    std::string out;
    out.reserve(text.size());
    for (size_t i = 0; i < text.size(); ++i) {
        auto c = static_cast<unsigned char>(text[i]);
        bool c1 = c == 0xc2 && i + 1 < text.size() &&
                  static_cast<unsigned char>(text[i + 1]) >= 0x80 &&
                  static_cast<unsigned char>(text[i + 1]) <= 0x9f;
        if (c1) {
            out += fmt::format("\\x{:02x}", static_cast<unsigned char>(text[++i]));
        } else if (c < 0x20 || c == 0x7f) {
            out += fmt::format("\\x{:02x}", c);
        } else {
            out.push_back(char(c));
        }
    }
    return out;
}

}  // namespace yafrid
