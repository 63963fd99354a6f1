// Strict parsing of numbers from text (query parameters, headers, path segments): the whole text
// must be the number, within bounds, finite; errors name the field.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "util/error.h"

namespace yafrid {

// A decimal integer in [lo, hi] ("unit id: expected an integer, got '12x'").
Result<int64_t> parse_integer(std::string_view text, const std::string& field, int64_t lo,
                              int64_t hi);
// A finite decimal number in [lo, hi] (no NaN, no infinity, no hex).
Result<double> parse_number(std::string_view text, const std::string& field, double lo, double hi);

// A duration in seconds: a number of seconds ("90", "2.5"), or numbers each followed by h, m or
// s ("90s", "5m", "1h30m"); finite, non-negative, at most a year.
Result<double> parse_duration(std::string_view text, const std::string& field);

// How deeply JSON text nests arrays and objects (brackets inside strings do not count), found
// without parsing: parsers and the code that walks their trees recurse, so untrusted JSON is
// measured before it is parsed. Malformed text gives a number too; the parser then refuses it.
int json_nesting_depth(std::string_view text);

// Text from others (a provider's error message, a project's name) made safe to print on a
// terminal: control characters (C0, DEL, and C1 as UTF-8), which could move the cursor or retitle
// the window, become \xNN; everything else, UTF-8 included, is kept.
std::string terminal_safe(std::string_view text);

}  // namespace yafrid
