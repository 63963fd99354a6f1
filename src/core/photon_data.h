// A caustic photon map as data (render/photon_map.h builds and queries it): its photons, the
// settings it was made with, and its bytes on the wire. The grid's photon unit uploads the bytes
// once per frame and every render unit of the frame downloads them; the server reads them to
// check an upload without linking the renderer.
//
// The bytes (all little-endian): "YAFPHOT1"; int32 photons shot, float32 radius asked for (0:
// automatic), float32 radius used, uint32 seed, int32 frame, int32 max depth, uint64 photons
// stored; then per photon 12 float32: position, direction back towards where it came from (unit),
// the surface's geometric normal on its side (unit), flux (RGB, watts).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/vecmath.h"
#include "util/error.h"

namespace yafrid {

struct Photon {
    Vec3f p;   // where it arrived
    Vec3f wi;  // unit, back towards where it came from
    Vec3f n;   // the surface's geometric normal, on the side it arrived at
    Rgb flux;  // watts it carries (of the whole light's power over the photon count)
};

struct PhotonMapSettings {
    int photons = 0;    // shot from the lights; 0: no map
    float radius = 0;   // of the density estimate, world units; 0: automatic
    uint32_t seed = 0;  // the render's
    int frame = 0;      // the render's
    int max_depth = 8;  // delta bounces a photon may take before it is stored
    bool operator==(const PhotonMapSettings&) const = default;
};

// The most photons one map may shoot.
inline constexpr int kMaxMapPhotons = 100'000'000;

struct PhotonMapData {
    PhotonMapSettings settings;
    float radius = 0;  // the one used (the one asked for, or the automatic one)
    std::vector<Photon> photons;
};

// The same map gives the same bytes, so maps made by two providers are compared by their hashes.
std::string encode_photon_map(const PhotonMapSettings& settings, float radius,
                              const std::vector<Photon>& photons);
// Anything but encode_photon_map's bytes (bad header, size, counts, a non-finite value, a
// direction that is not a unit vector, negative flux) is refused saying what is wrong and where.
Result<PhotonMapData> decode_photon_map(std::string_view bytes);

}  // namespace yafrid
