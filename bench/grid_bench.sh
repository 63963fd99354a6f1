#!/usr/bin/env bash
# Grid benchmarks: overhead of the local grid against the engine alone, and the speed-up of two
# providers over one. Prints a table of wall seconds per run and the medians.
# Usage: bench/grid_bench.sh [RUNS] [extra render flags...]  (default: Cornell box 512x512, 64 spp)
set -euo pipefail
cd "$(dirname "$0")/.."
source bench/lib.sh
runs=${1:-3}
shift || true
yafrid=build/yafrid
scene=build/examples/cornell-box/cornell-box.gltf
common=(--width 512 --height 512 --spp 64 --max-depth 8 --workunit 64 --overlap 0 -q "$@")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

time_run() {  # prints wall seconds of one command
    local t0 t1
    t0=$(date +%s.%N)
    "$@" > /dev/null
    t1=$(date +%s.%N)
    awk -v a="$t0" -v b="$t1" 'BEGIN {print b - a}'
}

declare -A results
configs=("direct-1t" "grid-1p-1t" "grid-2p-1t")
for c in "${configs[@]}"; do results[$c]=""; done
echo "| run | direct, 1 thread (s) | grid, 1 provider x 1 thread (s) | grid, 2 providers x 1 thread (s) |"
echo "|----:|-----:|-----:|-----:|"
for i in $(seq 1 "$runs"); do
    a=$(time_run "$yafrid" render "$scene" --direct --threads 1 --exr "$out/d.exr" "${common[@]}")
    b=$(time_run "$yafrid" render "$scene" --providers 1 --threads 1 --exr "$out/g1.exr" "${common[@]}")
    c=$(time_run "$yafrid" render "$scene" --providers 2 --threads 1 --exr "$out/g2.exr" "${common[@]}")
    results[direct-1t]+="$a "
    results[grid-1p-1t]+="$b "
    results[grid-2p-1t]+="$c "
    printf "| %d | %.2f | %.2f | %.2f |\n" "$i" "$a" "$b" "$c"
done
md=$(tr ' ' '\n' <<<"${results[direct-1t]}" | grep . | median)
m1=$(tr ' ' '\n' <<<"${results[grid-1p-1t]}" | grep . | median)
m2=$(tr ' ' '\n' <<<"${results[grid-2p-1t]}" | grep . | median)
printf "| median | %.2f | %.2f | %.2f |\n\n" "$md" "$m1" "$m2"
printf "grid overhead (1 provider vs direct, 1 thread): %+.1f %%\n" "$(awk -v a="$m1" -v b="$md" 'BEGIN {print (a / b - 1) * 100}')"
printf "speed-up (2 providers vs 1 provider, 1 thread each): %.2fx\n" "$(awk -v a="$m1" -v b="$m2" 'BEGIN {print a / b}')"
"$yafrid" compare "$out/g2.exr" "$out/d.exr"
