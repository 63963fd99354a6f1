#!/usr/bin/env bash
# Total time against work-unit size on the paper-like example (the paper's Figure 6, left), on a
# local grid of 2 providers x 1 thread. Prints a table; the median of RUNS runs per size.
# Usage: bench/workunit_bench.sh [RUNS] [extra render flags...]
set -euo pipefail
cd "$(dirname "$0")/.."
source bench/lib.sh
runs=${1:-3}
shift || true
yafrid=build/yafrid
scene=build/examples/mirror-glass/mirror-glass.glb
common=(--width 512 --height 384 --spp 16 --max-depth 8 --providers 2 --threads 1 -q "$@")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "| work unit (px) | units | runs (s) | median (s) |"
echo "|---:|---:|---|---:|"
for size in 16 32 64 128 256 512; do
    times=()
    for _ in $(seq 1 "$runs"); do
        t0=$(date +%s.%N)
        "$yafrid" render "$scene" -o "$out/x.png" --workunit "$size" "${common[@]}" > /dev/null
        t1=$(date +%s.%N)
        times+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.2f", b - a}')")
    done
    units=$(( ((512 + size - 1) / size) * ((384 + size - 1) / size) ))
    m=$(printf '%s\n' "${times[@]}" | median)
    echo "| $size | $units | ${times[*]} | $m |"
done
