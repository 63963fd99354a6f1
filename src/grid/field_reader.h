// Strict reading of one JSON object's fields, for the wire codecs: wrong types, out-of-range or
// non-finite numbers and oversized strings are errors that name the field as `where.name`.
#pragma once

#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "util/error.h"

namespace yafrid {

class FieldReader {
  public:
    FieldReader(const nlohmann::json& j, std::string where) : j_(j), where_(std::move(where)) {}
    Status object() const {
        if (!j_.is_object())
            return make_error(ErrorCode::kInvalidArgument, "{}: expected an object", where_);
        return {};
    }
    bool has(const char* name) const { return j_.is_object() && j_.contains(name); }
    template <typename T>
    Status integer(const char* name, T* out, long long lo, long long hi, bool required) const {
        if (!has(name)) return missing(name, required);
        const nlohmann::json& v = j_.at(name);
        if (!v.is_number_integer())
            return make_error(ErrorCode::kInvalidArgument, "{}.{}: expected an integer", where_,
                              name);
        // Unsigned values beyond int64 compare as out of range too.
        if (v.is_number_unsigned() && v.get<unsigned long long>() > (unsigned long long)(hi))
            return range(name, lo, hi, v.dump());
        long long x = v.get<long long>();
        if (x < lo || x > hi) return range(name, lo, hi, v.dump());
        *out = static_cast<T>(x);
        return {};
    }
    // An optional integer, left unset when the field is absent.
    Status integer(const char* name, std::optional<int>* out, int lo, int hi) const {
        if (!has(name)) return {};
        int v = 0;
        YAFRID_TRY(integer(name, &v, lo, hi, true));
        *out = v;
        return {};
    }
    Status number(const char* name, double* out, double lo, double hi, bool required) const {
        if (!has(name)) return missing(name, required);
        const nlohmann::json& v = j_.at(name);
        if (!v.is_number() || !std::isfinite(v.get<double>()))
            return make_error(ErrorCode::kInvalidArgument, "{}.{}: expected a finite number",
                              where_, name);
        double x = v.get<double>();
        if (x < lo || x > hi) return range(name, lo, hi, v.dump());
        *out = x;
        return {};
    }
    Status boolean(const char* name, std::optional<bool>* out, bool required) const {
        if (!has(name)) return missing(name, required);
        const nlohmann::json& v = j_.at(name);
        if (!v.is_boolean())
            return make_error(ErrorCode::kInvalidArgument, "{}.{}: expected true or false", where_,
                              name);
        *out = v.get<bool>();
        return {};
    }
    Status string(const char* name, std::string* out, size_t max_size, bool required) const {
        if (!has(name)) return missing(name, required);
        const nlohmann::json& v = j_.at(name);
        if (!v.is_string())
            return make_error(ErrorCode::kInvalidArgument, "{}.{}: expected a string", where_,
                              name);
        if (v.get_ref<const std::string&>().size() > max_size)
            return make_error(ErrorCode::kInvalidArgument, "{}.{}: at most {} characters", where_,
                              name, max_size);
        *out = v.get<std::string>();
        return {};
    }
    const nlohmann::json& at(const char* name) const { return j_.at(name); }
    std::string where(const char* name) const { return where_ + "." + name; }

  private:
    Status missing(const char* name, bool required) const {
        if (!required) return {};
        return make_error(ErrorCode::kInvalidArgument, "{}.{}: missing", where_, name);
    }
    template <typename V>
    Status range(const char* name, V lo, V hi, const std::string& got) const {
        return make_error(ErrorCode::kInvalidArgument, "{}.{}: must be between {} and {} (got {})",
                          where_, name, lo, hi, got);
    }
    const nlohmann::json& j_;
    std::string where_;
};

}  // namespace yafrid
