// Error and Result<T>: the value-or-error type used at every I/O, parsing and network boundary.
#pragma once

#include <fmt/format.h>

#include <string>
#include <utility>
#include <variant>

namespace yafrid {

enum class ErrorCode {
    kInvalidArgument,  // the caller gave something malformed
    kNotFound,         // a file, object or name does not exist
    kParse,            // an input file is malformed
    kUnsupported,      // well-formed but uses a feature we do not implement
    kPermission,       // refused by policy (e.g. a path leaving the scene folder)
    kIo,               // the operating system failed a read or write
    kConflict,         // the request does not fit the object's state (a closed round, not done)
    kUnauthenticated,  // no credentials, or credentials that name no one (HTTP 401)
    kExhausted,        // a limit was reached: too many requests, too much at once (HTTP 429)
    kInternal,         // a bug: should not happen
};

const char* error_code_name(ErrorCode code);

struct Error {
    ErrorCode code = ErrorCode::kInternal;
    std::string message;

    Error() = default;
    Error(ErrorCode c, std::string m) : code(c), message(std::move(m)) {}

    // A copy of this error whose message starts with `context: `.
    Error with_context(const std::string& context) const {
        return Error(code, context + ": " + message);
    }
};

template <typename... Args>
Error make_error(ErrorCode code, fmt::format_string<Args...> f, Args&&... args) {
    return Error(code, fmt::format(f, std::forward<Args>(args)...));
}

// Holds a T or an Error. Cheap to move; check ok() before value().
template <typename T>
class [[nodiscard]] Result {
  public:
    Result(T value) : v_(std::move(value)) {}
    Result(Error error) : v_(std::move(error)) {}

    bool ok() const { return v_.index() == 0; }
    explicit operator bool() const { return ok(); }

    T& value() & { return std::get<0>(v_); }
    const T& value() const& { return std::get<0>(v_); }
    T&& value() && { return std::get<0>(std::move(v_)); }
    T& operator*() & { return value(); }
    const T& operator*() const& { return value(); }
    T* operator->() { return &value(); }
    const T* operator->() const { return &value(); }

    const Error& error() const { return std::get<1>(v_); }

  private:
    std::variant<T, Error> v_;
};

// Result<void>: success or an Error.
template <>
class [[nodiscard]] Result<void> {
  public:
    Result() = default;
    Result(Error error) : error_(std::move(error)), ok_(false) {}
    bool ok() const { return ok_; }
    explicit operator bool() const { return ok_; }
    const Error& error() const { return error_; }

  private:
    Error error_;
    bool ok_ = true;
};

using Status = Result<void>;

}  // namespace yafrid

// Returns the error of `expr` (a Result) from the enclosing function if it failed.
#define YAFRID_TRY(expr)                   \
    do {                                   \
        auto _yafrid_status = (expr);      \
        if (!_yafrid_status.ok()) {        \
            return _yafrid_status.error(); \
        }                                  \
    } while (0)
