// Vector math: Vec2f, Vec3f, Vec4f, Mat4 (column-major, as glTF), quaternions, frames, bounds.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

namespace yafrid {

constexpr float kPi = 3.14159265358979323846f;
constexpr float kInvPi = 0.31830988618379067154f;
constexpr float kInfinity = std::numeric_limits<float>::infinity();

struct Vec2f {
    float x = 0, y = 0;
    constexpr Vec2f() = default;
    constexpr Vec2f(float x_, float y_) : x(x_), y(y_) {}
    constexpr Vec2f operator+(Vec2f o) const { return {x + o.x, y + o.y}; }
    constexpr Vec2f operator-(Vec2f o) const { return {x - o.x, y - o.y}; }
    constexpr Vec2f operator*(float s) const { return {x * s, y * s}; }
};

struct Vec3f {
    float x = 0, y = 0, z = 0;
    constexpr Vec3f() = default;
    constexpr explicit Vec3f(float s) : x(s), y(s), z(s) {}
    constexpr Vec3f(float x_, float y_, float z_) : x(x_), y(y_), z(z_) {}

    constexpr float operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
    constexpr float& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
    constexpr Vec3f operator-() const { return {-x, -y, -z}; }
    constexpr Vec3f operator+(const Vec3f& o) const { return {x + o.x, y + o.y, z + o.z}; }
    constexpr Vec3f operator-(const Vec3f& o) const { return {x - o.x, y - o.y, z - o.z}; }
    constexpr Vec3f operator*(const Vec3f& o) const { return {x * o.x, y * o.y, z * o.z}; }
    constexpr Vec3f operator/(const Vec3f& o) const { return {x / o.x, y / o.y, z / o.z}; }
    constexpr Vec3f operator*(float s) const { return {x * s, y * s, z * s}; }
    constexpr Vec3f operator/(float s) const { return {x / s, y / s, z / s}; }
    constexpr Vec3f& operator+=(const Vec3f& o) {
        x += o.x;
        y += o.y;
        z += o.z;
        return *this;
    }
    constexpr Vec3f& operator-=(const Vec3f& o) {
        x -= o.x;
        y -= o.y;
        z -= o.z;
        return *this;
    }
    constexpr Vec3f& operator*=(const Vec3f& o) {
        x *= o.x;
        y *= o.y;
        z *= o.z;
        return *this;
    }
    constexpr Vec3f& operator*=(float s) {
        x *= s;
        y *= s;
        z *= s;
        return *this;
    }
    constexpr bool operator==(const Vec3f& o) const = default;
};

constexpr Vec3f operator*(float s, const Vec3f& v) { return v * s; }
constexpr float dot(const Vec3f& a, const Vec3f& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
constexpr Vec3f cross(const Vec3f& a, const Vec3f& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline float length(const Vec3f& v) { return std::sqrt(dot(v, v)); }
inline Vec3f normalize(const Vec3f& v) {
    float l = length(v);
    return l > 0 ? v / l : v;
}
inline Vec3f min(const Vec3f& a, const Vec3f& b) {
    return {std::min(a.x, b.x), std::min(a.y, b.y), std::min(a.z, b.z)};
}
inline Vec3f max(const Vec3f& a, const Vec3f& b) {
    return {std::max(a.x, b.x), std::max(a.y, b.y), std::max(a.z, b.z)};
}
constexpr float max_component(const Vec3f& v) { return std::max(v.x, std::max(v.y, v.z)); }
constexpr float luminance(const Vec3f& c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }
inline bool is_black(const Vec3f& c) { return c.x == 0 && c.y == 0 && c.z == 0; }
inline bool is_finite(const Vec3f& c) {
    return std::isfinite(c.x) && std::isfinite(c.y) && std::isfinite(c.z);
}
inline Vec3f lerp(const Vec3f& a, const Vec3f& b, float t) { return a * (1 - t) + b * t; }
inline Vec3f reflect(const Vec3f& wo, const Vec3f& n) { return 2.0f * dot(wo, n) * n - wo; }

using Rgb = Vec3f;

struct Vec4f {
    float x = 0, y = 0, z = 0, w = 0;
    constexpr Vec4f() = default;
    constexpr Vec4f(float x_, float y_, float z_, float w_) : x(x_), y(y_), z(z_), w(w_) {}
    constexpr Vec3f xyz() const { return {x, y, z}; }
};

// Unit quaternion (x, y, z, w) as glTF stores rotations.
struct Quat {
    float x = 0, y = 0, z = 0, w = 1;
};
Quat normalize(const Quat& q);
// Spherical linear interpolation along the shortest arc.
Quat slerp(const Quat& a, const Quat& b, float t);

// 4x4 matrix, column-major storage: m[col][row], as glTF and OpenGL.
struct Mat4 {
    std::array<std::array<float, 4>, 4> m{};

    static Mat4 identity();
    static Mat4 translation(const Vec3f& t);
    static Mat4 scale(const Vec3f& s);
    static Mat4 rotation(const Quat& q);
    // T * R * S, the glTF node transform.
    static Mat4 trs(const Vec3f& t, const Quat& r, const Vec3f& s);
    static Mat4 from_column_major(const float* v);
    static Mat4 look_at(const Vec3f& eye, const Vec3f& target, const Vec3f& up);

    Mat4 operator*(const Mat4& o) const;
    Vec3f transform_point(const Vec3f& p) const;
    Vec3f transform_vector(const Vec3f& v) const;
    Mat4 inverse() const;
    Mat4 transpose() const;
    // Normals transform by the inverse transpose of the upper 3x3.
    Vec3f transform_normal(const Vec3f& n) const;
    float determinant3() const;
};

// Orthonormal frame around a unit normal; local z is the normal.
struct Frame {
    Vec3f s, t, n;
    Frame() = default;
    explicit Frame(const Vec3f& normal);
    Frame(const Vec3f& tangent, const Vec3f& normal);
    Vec3f to_local(const Vec3f& v) const { return {dot(v, s), dot(v, t), dot(v, n)}; }
    Vec3f to_world(const Vec3f& v) const { return s * v.x + t * v.y + n * v.z; }
};

struct Bounds3f {
    Vec3f lo{kInfinity}, hi{-kInfinity};
    void extend(const Vec3f& p) {
        lo = min(lo, p);
        hi = max(hi, p);
    }
    bool empty() const { return lo.x > hi.x; }
    Vec3f center() const { return (lo + hi) * 0.5f; }
    Vec3f diagonal() const { return hi - lo; }
    // Corner c of 8: bit 0 picks hi.x over lo.x, bit 1 hi.y, bit 2 hi.z.
    Vec3f corner(int c) const {
        return {(c & 1) ? hi.x : lo.x, (c & 2) ? hi.y : lo.y, (c & 4) ? hi.z : lo.z};
    }
};

inline float clamp(float v, float lo, float hi) { return std::min(std::max(v, lo), hi); }
inline float safe_sqrt(float v) { return std::sqrt(std::max(v, 0.0f)); }

}  // namespace yafrid
