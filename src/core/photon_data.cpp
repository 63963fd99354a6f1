// The photon map's bytes (see photon_data.h).
#include "core/photon_data.h"

#include <bit>
#include <cmath>
#include <cstring>

namespace yafrid {

namespace {

// serialize()'s layout: a header, then 12 floats per photon (position, direction, normal, flux),
// all little-endian.
constexpr char kMagic[8] = {'Y', 'A', 'F', 'P', 'H', 'O', 'T', '1'};
constexpr size_t kHeaderBytes = sizeof(kMagic) + 6 * 4 + 8;
constexpr size_t kPhotonFloats = 12;
static_assert(std::endian::native == std::endian::little, "the map's bytes are little-endian");

template <typename T>
void put(std::string* out, T v) {
    static_assert(sizeof(T) == 4 || sizeof(T) == 8);
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    out->append(b, sizeof(T));
}

template <typename T>
T take(std::string_view bytes, size_t* at) {
    T v;
    std::memcpy(&v, bytes.data() + *at, sizeof(T));
    *at += sizeof(T);
    return v;
}

}  // namespace

std::string encode_photon_map(const PhotonMapSettings& settings, float radius,
                              const std::vector<Photon>& photons) {
    std::string out;
    out.reserve(kHeaderBytes + photons.size() * kPhotonFloats * sizeof(float));
    out.append(kMagic, sizeof(kMagic));
    put<int32_t>(&out, settings.photons);
    put<float>(&out, settings.radius);
    put<float>(&out, radius);
    put<uint32_t>(&out, settings.seed);
    put<int32_t>(&out, settings.frame);
    put<int32_t>(&out, settings.max_depth);
    put<uint64_t>(&out, uint64_t(photons.size()));
    for (const Photon& p : photons)
        for (const Vec3f* v : {&p.p, &p.wi, &p.n, &p.flux})
            for (int k = 0; k < 3; ++k) put<float>(&out, (*v)[k]);
    return out;
}

Result<PhotonMapData> decode_photon_map(std::string_view bytes) {
    if (bytes.size() < kHeaderBytes || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
        return make_error(ErrorCode::kInvalidArgument,
                          "photon map: {} bytes without the header of a Yafrid photon map "
                          "(expected '{}' and {} header bytes)",
                          bytes.size(), std::string_view(kMagic, sizeof(kMagic)), kHeaderBytes);
    size_t at = sizeof(kMagic);
    PhotonMapData map;
    map.settings.photons = take<int32_t>(bytes, &at);
    map.settings.radius = take<float>(bytes, &at);
    map.radius = take<float>(bytes, &at);
    map.settings.seed = take<uint32_t>(bytes, &at);
    map.settings.frame = take<int32_t>(bytes, &at);
    map.settings.max_depth = take<int32_t>(bytes, &at);
    const uint64_t count = take<uint64_t>(bytes, &at);
    const PhotonMapSettings& s = map.settings;
    if (s.photons < 1 || s.photons > kMaxMapPhotons)
        return make_error(ErrorCode::kInvalidArgument,
                          "photon map: photons shot is {}, expected 1 to {}", s.photons,
                          kMaxMapPhotons);
    if (!std::isfinite(s.radius) || s.radius < 0)
        return make_error(ErrorCode::kInvalidArgument,
                          "photon map: the radius asked for is {}, expected a finite length >= 0",
                          s.radius);
    if (!std::isfinite(map.radius) || !(map.radius > 0) || (s.radius > 0 && map.radius != s.radius))
        return make_error(ErrorCode::kInvalidArgument,
                          "photon map: the radius used is {}, expected a finite length > 0 (the "
                          "one asked for, if any: {})",
                          map.radius, s.radius);
    if (s.max_depth < 0 || s.max_depth > 1024)
        return make_error(ErrorCode::kInvalidArgument,
                          "photon map: max depth {} is not in [0, 1024]", s.max_depth);
    // A photon is stored at most once per delta bounce.
    const uint64_t most = uint64_t(s.photons) * uint64_t(s.max_depth);
    if (count > most)
        return make_error(ErrorCode::kInvalidArgument,
                          "photon map: {} photons stored, more than {} shot x {} bounces", count,
                          s.photons, s.max_depth);
    const uint64_t expected = kHeaderBytes + count * kPhotonFloats * sizeof(float);
    if (bytes.size() != expected)
        return make_error(ErrorCode::kInvalidArgument,
                          "photon map: {} bytes, expected {} for {} photons", bytes.size(),
                          expected, count);
    map.photons.resize(size_t(count));
    for (size_t i = 0; i < map.photons.size(); ++i) {
        Photon& p = map.photons[i];
        for (Vec3f* v : {&p.p, &p.wi, &p.n, &p.flux})
            for (int k = 0; k < 3; ++k) (*v)[k] = take<float>(bytes, &at);
        const char* wrong = nullptr;
        if (!is_finite(p.p) || !is_finite(p.wi) || !is_finite(p.n) || !is_finite(p.flux))
            wrong = "a value is not finite";
        else if (std::abs(length(p.wi) - 1) > 1e-3f || std::abs(length(p.n) - 1) > 1e-3f)
            wrong = "a direction is not a unit vector";
        else if (p.flux.x < 0 || p.flux.y < 0 || p.flux.z < 0)
            wrong = "its flux is negative";
        if (wrong)
            return make_error(ErrorCode::kInvalidArgument, "photon map: photon {}: {}", i, wrong);
    }
    return map;
}

}  // namespace yafrid
