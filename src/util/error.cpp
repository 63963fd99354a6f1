// Names of error codes.
#include "util/error.h"

namespace yafrid {

const char* error_code_name(ErrorCode code) {
    switch (code) {
        case ErrorCode::kInvalidArgument:
            return "invalid_argument";
        case ErrorCode::kNotFound:
            return "not_found";
        case ErrorCode::kParse:
            return "parse_error";
        case ErrorCode::kUnsupported:
            return "unsupported";
        case ErrorCode::kPermission:
            return "permission_denied";
        case ErrorCode::kIo:
            return "io_error";
        case ErrorCode::kConflict:
            return "conflict";
        case ErrorCode::kUnauthenticated:
            return "unauthenticated";
        case ErrorCode::kExhausted:
            return "resource_exhausted";
        case ErrorCode::kInternal:
            return "internal";
    }
    return "unknown";
}

}  // namespace yafrid
