// An explicit camera view (a pinhole at `from` looking at `at`), for scenes that have no camera or
// whose cameras do not show what the user wants: `--look-from`, `--look-at`, `--up`, `--fov`.
#pragma once

#include <cmath>

#include "core/vecmath.h"
#include "util/error.h"

namespace yafrid {

struct CameraView {
    Vec3f from{0, 0, 1};
    Vec3f at{0, 0, 0};
    Vec3f up{0, 1, 0};
    float fov_degrees = 40;  // vertical field of view
    bool operator==(const CameraView& o) const {
        return from.x == o.from.x && from.y == o.from.y && from.z == o.from.z && at.x == o.at.x &&
               at.y == o.at.y && at.z == o.at.z && up.x == o.up.x && up.y == o.up.y &&
               up.z == o.up.z && fov_degrees == o.fov_degrees;
    }
};

// Errors name the setting ("look-from and look-at are the same point").
inline Status validate_view(const CameraView& v) {
    if (!is_finite(v.from) || !is_finite(v.at) || !is_finite(v.up))
        return make_error(ErrorCode::kInvalidArgument, "view: coordinates must be finite");
    Vec3f dir = v.at - v.from;
    if (!(dot(dir, dir) > 0))
        return make_error(ErrorCode::kInvalidArgument,
                          "view: look-from and look-at are the same point");
    if (!(dot(v.up, v.up) > 0))
        return make_error(ErrorCode::kInvalidArgument, "view: up must not be zero");
    Vec3f side = cross(dir, v.up);
    if (!(dot(side, side) > 1e-12f * dot(dir, dir) * dot(v.up, v.up)))
        return make_error(ErrorCode::kInvalidArgument,
                          "view: up is parallel to the viewing direction");
    if (!(v.fov_degrees > 0 && v.fov_degrees < 180))
        return make_error(ErrorCode::kInvalidArgument,
                          "view: fov {} must be between 0 and 180 degrees", v.fov_degrees);
    return {};
}

}  // namespace yafrid
