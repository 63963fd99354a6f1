#!/usr/bin/env bash
# What edge sums save: the paper-like example on a local grid of 2 providers x 1 thread, its
# splatted tiles handing in edge sums (tracing their own pixels only) or tracing the ring of one
# pixel around them (--tile-edges ring), for several tile sizes. Runs alternate between the two;
# prints the median wall time and the units' summed CPU time of each, their ratio, and checks
# that both frames are the same bits (yafrid compare).
# Usage: [WIDTH=256 HEIGHT=192] bench/edge_sums_bench.sh [RUNS] [SIZES] [extra render flags...]
set -euo pipefail
cd "$(dirname "$0")/.."
source bench/lib.sh
runs=${1:-3}
sizes=${2:-16 32 64}
shift 2 || shift $#
yafrid=build/yafrid
scene=build/examples/mirror-glass/mirror-glass.glb
common=(--width "${WIDTH:-256}" --height "${HEIGHT:-192}" --spp 16 --light-samples 4 --max-depth 8 --providers 2
    --threads 1 "$@")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores; ${common[*]}; $runs runs each"
echo
echo "| tile (px) | units | sums: wall s (median) | ring: wall s (median) | sums: CPU s | ring: CPU s | CPU ring / sums | wall ring / sums | same bits |"
echo "|---:|---:|---:|---:|---:|---:|---:|---:|---|"
for size in $sizes; do
    declare -A wall=() cpu=()
    for r in $(seq 1 "$runs"); do
        order=(sums ring)
        [ $((r % 2)) -eq 0 ] && order=(ring sums)
        for edges in "${order[@]}"; do
            line=$("$yafrid" render "$scene" -o "$out/$edges.png" --exr "$out/$edges.exr" \
                --workunit "$size" --tile-edges "$edges" "${common[@]}" 2>&1 | grep 'rendered ')
            wall[$edges]+="$(sed -n 's/.* in \([0-9.]*\)s:.*/\1/p' <<<"$line") "
            cpu[$edges]+="$(sed -n 's/.* \([0-9.]*\) CPU s.*/\1/p' <<<"$line") "
            units=$(sed -n 's/.*: \([0-9]*\) work units.*/\1/p' <<<"$line")
        done
    done
    same=no
    "$yafrid" compare "$out/sums.exr" "$out/ring.exr" > /dev/null 2>&1 && same=yes
    m() { tr ' ' '\n' <<<"$1" | sed '/^$/d' | median; }
    ws=$(m "${wall[sums]}")
    wr=$(m "${wall[ring]}")
    cs=$(m "${cpu[sums]}")
    cr=$(m "${cpu[ring]}")
    echo "| $size | $units | $ws | $wr | $cs | $cr | $(awk -v a="$cr" -v b="$cs" 'BEGIN {printf "%.3f", a / b}') | $(awk -v a="$wr" -v b="$ws" 'BEGIN {printf "%.3f", a / b}') | $same |"
    unset wall cpu
done
