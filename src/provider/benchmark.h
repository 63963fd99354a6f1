// The provider's speed benchmark: million paths per second rendering a small built-in scene (a
// lit diffuse box) on `threads` threads (0: all), the best of repeated short runs, a third of a
// second at most. Work (a unit's, MAgArRO's predictions, kPhotonWork) is counted in these paths.
#pragma once

namespace yafrid {

double benchmark_speed(int threads);

}  // namespace yafrid
