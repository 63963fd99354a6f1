// The caustic photon map (Jensen; Yafray's "photon map" of the paper's test scene): photons shot
// from the lights, kept where they reach a surface with a rough part (diffuse, glossy) after one or
// more caustic bounces (smooth mirror or glass, or any surface of a sharp BSDF: near-mirror metal
// and glass, Bsdf::is_sharp), and a density estimate of the light they bring there.
//
// The map is a function of (scene, photon count, radius, seed, frame, max depth) alone: photon i
// draws its numbers from the Sobol sampler keyed by i, and the photons are kept in index order,
// so the map and every estimate from it are the same for any thread count and any tile.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/photon_data.h"
#include "render/bsdf.h"
#include "util/error.h"

namespace yafrid {

class RenderScene;

class PhotonMap {
  public:
    // The most photons one map may shoot.
    static constexpr int kMaxPhotons = kMaxMapPhotons;
    // What `radius = 0` gives: 0.5 % of the scene's bounding-sphere diameter at 200,000 photons
    // shot without aiming, falling as 1/sqrt(photons x the scene's aiming gain) (the density of
    // photons on the casters grows with both: RenderScene::photon_density_gain).
    static float automatic_radius(const RenderScene& scene, int photons);

    // Shoots the photons (on `threads` threads, 0: all) and builds the map.
    static Result<PhotonMap> build(const RenderScene& scene, const PhotonMapSettings& settings,
                                   int threads = 0);

    // Radiance towards wo (local to `frame`) from the caustic photons within the radius of x on
    // this side of the surface (geometric normal n, facing wo): sum f(wo, wi) flux / (pi r^2).
    Rgb estimate(const Vec3f& x, const Vec3f& n, const Bsdf& bsdf, const Frame& frame,
                 const Vec3f& wo_local) const;

    // The map as bytes and back (core/photon_data.h): a provider's upload or a download is
    // checked there, so it cannot feed the estimate garbage.
    std::string serialize() const;
    static Result<PhotonMap> deserialize(std::string_view bytes);

    const PhotonMapSettings& settings() const { return settings_; }
    size_t size() const { return photons_.size(); }
    int shot() const { return shot_; }
    float radius() const { return radius_; }
    const std::vector<Photon>& photons() const { return photons_; }

  private:
    void build_grid();
    uint32_t bucket_of(int cx, int cy, int cz) const;

    std::vector<Photon> photons_;         // grouped by grid bucket, index order within one
    std::vector<uint32_t> bucket_start_;  // buckets + 1 offsets into photons_
    float radius_ = 0;
    float cell_ = 1;  // the grid's cell size: twice the radius
    Vec3f origin_;    // the grid's corner
    Bounds3f reach_;  // the photons' box grown by the radius: no estimate outside it
    int shot_ = 0;
    PhotonMapSettings settings_;  // what it was built with (radius: as asked, 0 automatic)
};

}  // namespace yafrid
