#!/usr/bin/env bash
# MAgArRO's deadline mode against the clock: for N providers (one thread each) on a local grid,
# the level-none render's predicted finish T0 is taken from a plain MAgArRO run, then the render
# is asked to finish by 50 %, 100 % and 200 % of T0 (`yafrid render --deadline`). Prints what the
# Analyst chose (level, samples), its predicted finish and the measured one, both from
# submission, and the measured finish over the deadline (the goal: within 10 %).
# Usage: bench/deadline_bench.sh [RUNS] [PROVIDERS...]   (defaults: 1 run; 1 2 4 providers)
set -euo pipefail
cd "$(dirname "$0")/.."
source bench/lib.sh
runs=${1:-1}
shift || true
counts=("$@")
[ ${#counts[@]} -gt 0 ] || counts=(1 2 4)
yafrid=build/yafrid
scene=build/examples/cornell-box/cornell-box.gltf
settings=(--width 256 --height 192 --spp 192 --light-samples 4 --max-depth 8 --threads 1)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "scene: $scene (${settings[*]}); $(nproc) CPUs"
echo
echo "| providers | T0: level none, predicted finish (s) | deadline (s) | level (last run) | spp | predicted finish (s) | measured finish (s) | measured / deadline, each run | median |"
echo "|---:|---:|---:|---|---:|---:|---:|---|---:|"
for n in "${counts[@]}"; do
    t0=$("$yafrid" render "$scene" -o "$out/none.png" "${settings[@]}" --partition magarro \
        --optimization none --providers "$n" | grep -o 'finish [0-9.]* s after the plan' | grep -o '[0-9.]*' | head -1)
    for fraction in 0.5 1 2; do
        deadline=$(awk -v t="$t0" -v f="$fraction" 'BEGIN {printf "%.1f", t * f}')
        ratios=() level="" spp="" predicted="" measured=""
        for _ in $(seq 1 "$runs"); do
            line=$("$yafrid" render "$scene" -o "$out/d.png" "${settings[@]}" --providers "$n" \
                --deadline "$deadline" | grep '^deadline')
            read -r level spp predicted measured < <(sed -E 's/.*: level ([a-z-]+) at ([0-9]+) spp .*predicted finish ([0-9.]+) s.*finished ([0-9.]+) s after submission.*/\1 \2 \3 \4/' <<<"$line")
            ratios+=("$(awk -v m="$measured" -v d="$deadline" 'BEGIN {printf "%.3f", m / d}')")
        done
        echo "| $n | $t0 | $deadline | $level | $spp | $predicted | $measured | ${ratios[*]} | $(printf '%s\n' "${ratios[@]}" | median) |"
    done
done
