#!/usr/bin/env bash
# What a light sample costs next to the rest of a path, per scene: the engine renders each example
# at 1, 2 and 4 light samples (bench_render, median of RUNS), and a least-squares line through the
# seconds, T(L) = T0 + slope * L, gives the weight w = slope / T0 of one light sample (a shadow ray
# and its light evaluation) against a bounce's own cost (its closest-hit ray, shading, sampling).
# MAgArRO's cost model (cost_factor in src/optimize/task_plan.cpp) uses w to scale a task's cost
# when the fuzzy rules change its light samples.
# Usage: bench/shadow_ray_bench.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
echo "| scene | seconds at L = 1, 2, 4 (median of $runs) | T0 (s) | slope (s per light sample) | w |"
echo "|---|---|---:|---:|---:|"
for scene in cornell-box/cornell-box.gltf mirror-glass/mirror-glass.glb; do
    ts=()
    for l in 1 2 4; do
        t=$(build/bench_render --scene "build/examples/$scene" --width 256 --height 192 --spp 32 \
            --max-depth 8 --light-samples "$l" --threads 1 --runs "$runs" | awk -F'|' '$2 ~ /median/ {gsub(/ /, "", $3); print $3}')
        ts+=("$t")
    done
    awk -v s="${scene%%/*}" -v a="${ts[0]}" -v b="${ts[1]}" -v c="${ts[2]}" 'BEGIN {
        n = 3; x[1] = 1; x[2] = 2; x[3] = 4; y[1] = a; y[2] = b; y[3] = c
        for (i = 1; i <= n; ++i) { sx += x[i]; sy += y[i]; sxx += x[i] * x[i]; sxy += x[i] * y[i] }
        slope = (n * sxy - sx * sy) / (n * sxx - sx * sx); t0 = (sy - slope * sx) / n
        printf "| %s | %s %s %s | %.3f | %.3f | %.2f |\n", s, a, b, c, t0, slope, slope / t0 }'
done
