// Strict number parsing (see parse.h).
#include "util/parse.h"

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

}  // namespace yafrid
