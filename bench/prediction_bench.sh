#!/usr/bin/env bash
# MAgArRO's predictions against what happened: CPU time and finish time (the Analyst's plan on the
# providers online, scheduled as the auctions do), for both examples and three optimization
# levels, on a local grid of 2 providers x 1 thread. Prints every run's errors and their medians,
# and the analysis unit's CPU time as a share of the render's.
# Usage: bench/prediction_bench.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
source bench/lib.sh
runs=${1:-3}
yafrid=build/yafrid
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "| scene | level | CPU predicted / measured (s) | CPU errors | median | finish predicted / measured (s) | finish errors | median | analysis share (%) | median |"
echo "|---|---|---|---|---:|---|---|---:|---|---:|"
for scene in cornell-box/cornell-box.gltf mirror-glass/mirror-glass.glb; do
    for level in none normal very-big; do
        cpu_err=() fin_err=() cpu_pm=() fin_pm=() share=()
        for _ in $(seq 1 "$runs"); do
            line=$("$yafrid" render "build/examples/$scene" -o "$out/x.png" --width 512 --height 384 \
                --spp 16 --light-samples 2 --partition magarro --optimization "$level" --providers 2 \
                --threads 1 | grep '^predicted')
            read -r cp cm ce fp fm fe sh < <(sed -E 's/^predicted ([0-9.]+) CPU s, measured ([0-9.]+) CPU s \(error ([-+0-9.]+) %\); finish ([0-9.]+) s after the plan on [0-9]+ provider\(s\), measured ([0-9.]+) s \(error ([-+0-9.]+) %\); analysis [0-9.]+ CPU s \(([0-9.]+) % of the render\).*$/\1 \2 \3 \4 \5 \6 \7/' <<<"$line")
            cpu_err+=("$ce") fin_err+=("$fe") cpu_pm+=("$cp/$cm") fin_pm+=("$fp/$fm") share+=("$sh")
        done
        echo "| ${scene%%/*} | $level | ${cpu_pm[*]} | ${cpu_err[*]} | $(printf '%s\n' "${cpu_err[@]}" | median) | ${fin_pm[*]} | ${fin_err[*]} | $(printf '%s\n' "${fin_err[@]}" | median) | ${share[*]} | $(printf '%s\n' "${share[@]}" | median) |"
    done
done
