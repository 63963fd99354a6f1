// The engine's public interface: build a renderable scene once, then render any rectangle of any
// frame with given parameters into a float tile.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "core/image.h"
#include "core/view.h"
#include "scene/scene.h"
#include "util/error.h"

namespace yafrid {

// The knobs of one render call. Pixels depend only on these and the scene, never on the
// thread count or on which rectangle is rendered.
struct RenderSettings {
    int width = 512;
    int height = 512;
    int spp = 16;           // samples (paths) per pixel
    int light_samples = 1;  // next-event-estimation samples per shading point
    int max_depth = 8;      // maximum number of bounces after the camera hit
    uint32_t seed = 0;
    int frame = 0;    // keys the samples, with the seed
    int threads = 0;  // 0: all hardware threads
    // Caustics from a photon map (render/photon_map.h): photons shot from the lights for this
    // frame (0: none, caustics are path traced), and the estimate's radius (0: automatic).
    int photons = 0;
    float photon_radius = 0;
    int photon_depth = -1;  // delta bounces a photon may take (-1: max_depth)
    // Samples splatted into the 3 x 3 pixels around them, or importance sampled, each in its own
    // pixel (render/sampling.h).
    PixelFilter pixel_filter = PixelFilter::kSplat;
};

struct RenderStats {
    uint64_t photons_stored = 0;  // caustic photons in the map (0 without one)
    double photon_seconds = 0;    // building it, when this render did
    uint64_t camera_rays = 0;
    uint64_t bounce_rays = 0;
    uint64_t shadow_rays = 0;
    uint64_t paths = 0;  // pixels traced * spp
    double seconds = 0;
    uint64_t rays() const { return camera_rays + bounce_rays + shadow_rays; }
    double mrays_per_second() const { return seconds > 0 ? rays() / seconds * 1e-6 : 0; }
    double mpaths_per_second() const { return seconds > 0 ? paths / seconds * 1e-6 : 0; }
};

// Called as tiles finish (from worker threads, serialised): tiles done, tiles in all.
using ProgressCallback = std::function<void(int done, int total)>;
// Called as each of the renderer's own tiles finishes, with its rectangle (full-frame pixel
// coordinates, inside the rendered region) and the region's image: the pixels inside that
// rectangle are final and may be read; others may still be being written. Serialised with the
// progress reports (a live preview copies the rectangle out).
using TileCallback = std::function<void(const Region& tile, const Image& image)>;

class RenderScene;
class PhotonMap;
class EdgeSums;

struct SceneOptions {
    float time = 0;  // seconds: animations are evaluated here
    // A camera's name, or "#N" for the scene's Nth camera (unnamed ones too); empty: the first
    // camera, or the default view (docs/gltf.md).
    std::string camera;
    std::optional<CameraView> view;  // instead of the scene's cameras
    int threads = 0;                 // for the BVH build
    // A mesh drawn more than once (not deformed differently, not an emitter) is stored once and
    // placed by Embree instances; false flattens every copy into world space (tests compare).
    bool instancing = true;
    // Embree's highest instruction set. Pixels are the same on every machine only with one
    // choice (docs/validation.md): tests alone change it, to show which others agree.
    std::string embree_max_isa = "sse4.2";
};

// Owns the Embree device and BVH, world-space geometry, materials, textures and lights.
class Renderer {
  public:
    static Result<std::unique_ptr<Renderer>> create(const SceneDesc& scene,
                                                    const SceneOptions& options);
    ~Renderer();
    Renderer(const Renderer&) = delete;
    Renderer& operator=(const Renderer&) = delete;

    // Renders `region` (full-frame pixel coordinates; empty: the whole frame) into an image of
    // the region's size. `cancel`, if non-null and set, stops early with an error.
    // `analysis`, if non-null, receives per pixel (region-sized): R = microseconds of thread CPU
    // time spent on the pixel (all samples; the cost the Analyst's importance map is made of — it
    // is measured, so not deterministic), G = rays traced, B = relative variance of the samples'
    // luminance clamped to [0, 1] as displayed (their variance over mean² + kRelMseFloor: the
    // noise MAgArRO spends samples on).
    // `edge_sums`, if non-null, makes this a tile that traces its own pixels only, not the ring
    // around it: it receives the sums of the tile's samples over the pixels they reach that the
    // tile cannot make alone (EdgeSums(region, width, height)), and the image holds the
    // interior's pixels exactly and the edge pixels from the tile's samples alone. With the
    // neighbours' edge sums added, the edge pixels are the direct render's (core/edge_sums.h).
    Result<Image> render(const RenderSettings& settings, const Region& region = {},
                         RenderStats* stats = nullptr, const ProgressCallback& progress = {},
                         const std::atomic<bool>* cancel = nullptr, Image* analysis = nullptr,
                         const TileCallback& on_tile = {}, EdgeSums* edge_sums = nullptr) const;

    const RenderScene& scene() const { return *scene_; }
    size_t triangle_count() const;  // in the world: each instance's counted
    // Each mesh once (instanced meshes are stored once), and the Embree instances placing them.
    size_t stored_triangle_count() const;
    size_t instance_count() const;
    size_t light_count() const;

    // The caustic photon map of these settings (photons, radius, seed, frame, max depth): built
    // on first use and kept for the renders that follow with the same ones.
    Result<std::shared_ptr<const PhotonMap>> photon_map(const RenderSettings& settings,
                                                        double* seconds = nullptr) const;
    // A map made elsewhere (the grid's photon unit, downloaded): the renders whose settings it
    // was built with use it instead of building their own. Refused if it cannot be this scene's
    // (an automatic radius that is not this scene's): the pixels would not be a direct render's.
    Status use_photon_map(std::shared_ptr<const PhotonMap> map) const;
    // The map renders with photons use now (built or adopted; null: none yet).
    std::shared_ptr<const PhotonMap> photon_map_in_use() const;

  private:
    explicit Renderer(std::unique_ptr<RenderScene> scene);
    std::unique_ptr<RenderScene> scene_;
    mutable std::mutex photon_mutex_;
    mutable std::shared_ptr<const PhotonMap> photon_map_;
    mutable std::array<int64_t, 5> photon_key_{};  // photons, radius bits, seed, frame, depth
};

}  // namespace yafrid
