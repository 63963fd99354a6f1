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

Result<double> parse_duration(std::string_view text, const std::string& field) {
    constexpr double kYear = 365.0 * 24 * 3600;
    auto bad = [&] {
        return make_error(ErrorCode::kInvalidArgument,
                          "{}: expected seconds or a duration such as 90s, 5m or 1h30m, got '{}'",
                          field, shown(text));
    };
    if (text.empty()) return bad();
    // A bare number is seconds.
    if (text.find_first_of("hms") == std::string_view::npos)
        return parse_number(text, field, 0, kYear);
    double total = 0;
    size_t at = 0;
    int last_unit = -1;  // h, m, s in that order, each at most once
    while (at < text.size()) {
        size_t unit = text.find_first_of("hms", at);
        if (unit == std::string_view::npos || unit == at) return bad();
        auto v = parse_number(text.substr(at, unit - at), field, 0, kYear);
        if (!v.ok()) return bad();
        int order = text[unit] == 'h' ? 0 : text[unit] == 'm' ? 1 : 2;
        if (order <= last_unit) return bad();
        last_unit = order;
        total += *v * (order == 0 ? 3600.0 : order == 1 ? 60.0 : 1.0);
        at = unit + 1;
    }
    if (total > kYear)
        return make_error(ErrorCode::kInvalidArgument, "{}: at most a year (got '{}')", field,
                          shown(text));
    return total;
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
