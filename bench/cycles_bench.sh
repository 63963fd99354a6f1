#!/usr/bin/env bash
# Time to the same error, yafrid against Blender Cycles (Debian's `blender`, through Blender's own
# glTF importer; bench/cycles_render.py gives both the same BRDF and settings). Per example scene:
# each engine renders a converged reference (REF_FACTOR times the largest sample count, another
# seed), then each sample count RUNS times, each run with its own seed; the mean relMSE of the runs
# against the engine's own reference (yafrid compare) times their median seconds is the engine's
# cost to that error (for an unbiased render, relMSE x time stays constant). The mean over seeds
# is what makes a scene of rare caustic fireflies comparable: one run's relMSE says whether it met
# one. The median relMSE of the runs is printed too: the error of a typical image, which a single
# very bright sample in one run does not move. Cycles' ratio to yafrid's is how many times
# faster yafrid reaches the same error. yafrid's seconds are the whole process (load, BVH,
# render); Cycles' only its render call. Each scene is also rendered by yafrid with the pixel
# filter importance-sampled (--pixel-filter importance, as Cycles does; yafrid's default splats),
# against a reference of its own; and the mirror-glass scene with a photon map (--photons),
# against the same path-traced reference.
# Usage: bench/cycles_bench.sh [RUNS] [REF_FACTOR] [SCENES]   (needs build/yafrid; installs
# blender; SCENES: cornell, mirror-glass or both, the default). SPPS="64 128" replaces the sample
# counts of every scene; IMPORTANCE=0 leaves out the importance-sampled filter's renders (many
# seeds of the few that matter, when rare fireflies decide the mean).

set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
source bench/lib.sh
runs=${1:-3}
factor=${2:-16}
only=${3:-both}
if ! command -v blender > /dev/null; then
    apt-get install -y --no-install-recommends blender python3-numpy > /dev/null
fi
yafrid=build/yafrid
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
size=128
depth=8

# relmse A.exr REF.exr (compare exits 1 when the images differ, as they do)
relmse() { { "$yafrid" compare "$1" "$2" || true; } | sed -n 's/.*relMSE \([0-9.e+-]*\);.*/\1/p'; }
mean_ratio() { { "$yafrid" compare "$1" "$2" || true; } | sed -n 's/.*mean A\/B \([0-9.]*\).*/\1/p'; }
now() { date +%s.%N; }

yafrid_render() {  # OUT SPP SEED [EXTRA...]: prints the process's seconds
    local out=$1 spp=$2 seed=$3
    shift 3
    local t0 t1
    t0=$(now)
    "$yafrid" render "$scene" --direct --exr "$out" --width $size --height $size --spp "$spp" \
        --max-depth $depth --seed "$seed" --threads 2 -q "$@"
    t1=$(now)
    awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.3f\n", b - a}'
}
cycles_render() {  # OUT SPP SEED: prints the render call's seconds
    blender -b --factory-startup --python bench/cycles_render.py -- "$scene" "$1" $size $size "$2" \
        "$3" 2 $depth 2> /dev/null | sed -n 's/^CYCLES_SECONDS //p'
}

echo "machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores; $(blender --version | head -n 1)"
echo "size ${size}x${size}, max depth $depth, 2 threads, $runs runs of seeds 1..$runs (median seconds, mean relMSE), references at $factor x the largest spp"
# measure ENGINE SPP [EXTRA...]: "median-seconds mean-relMSE median-relMSE" over the runs, each
# with its seed
measure() {
    local engine=$1 spp=$2 seed t e
    shift 2
    for seed in $(seq "$runs"); do
        if [ "$engine" = cycles ]; then
            t=$(cycles_render "$work/c.exr" "$spp" "$seed")
            e=$(relmse "$work/c.exr" "$work/c-ref.exr")
        else
            t=$(yafrid_render "$work/y.exr" "$spp" "$seed" "$@")
            e=$(relmse "$work/y.exr" "$work/$yref.exr")
        fi
        echo "$t $e"
    done > "$work/runs"
    echo "$(cut -d' ' -f1 "$work/runs" | median) $(awk '{s += $2} END {printf "%.6g", s / NR}' "$work/runs") $(cut -d' ' -f2 "$work/runs" | median)"
}
# ratio E1 S1 E2 S2: (E1 x S1) / (E2 x S2), how many times less time the second takes to the error
ratio() { awk -v a="$1" -v b="$2" -v c="$3" -v d="$4" 'BEGIN {printf "%.2f", (a * b) / (c * d)}'; }
entries=()
[ "$only" != mirror-glass ] && entries+=("cornell-box/cornell-box.gltf:32 64 128 256")
[ "$only" != cornell ] && entries+=("mirror-glass/mirror-glass.glb:64 128 256 512")
for entry in "${entries[@]}"; do
    scene=build/examples/${entry%%:*}
    read -r -a spps <<< "${SPPS:-${entry#*:}}"
    largest=${spps[${#spps[@]} - 1]}
    ref_spp=$((largest * factor))
    yafrid_render "$work/y-ref.exr" "$ref_spp" 1000 > /dev/null
    [ "${IMPORTANCE:-1}" = 0 ] ||
        yafrid_render "$work/fis-ref.exr" "$ref_spp" 1000 --pixel-filter importance > /dev/null
    cycles_render "$work/c-ref.exr" "$ref_spp" 1000 > /dev/null
    yref=y-ref
    echo
    echo "### ${entry%%/*} (references: $ref_spp spp; Cycles' mean over yafrid's: $(mean_ratio "$work/c-ref.exr" "$work/y-ref.exr"))"
    echo
    echo "| spp | yafrid s | yafrid relMSE: mean, median | Cycles s | Cycles relMSE: mean, median | time to the same error, Cycles / yafrid: mean, median |"
    echo "|---:|---:|---:|---:|---:|---:|"
    ratios=() medians=()
    declare -A y_s y_e y_m c_s c_e c_m
    for spp in "${spps[@]}"; do
        read -r ys ye ym < <(measure yafrid "$spp")
        read -r cs ce cm < <(measure cycles "$spp")
        y_s[$spp]=$ys y_e[$spp]=$ye y_m[$spp]=$ym c_s[$spp]=$cs c_e[$spp]=$ce c_m[$spp]=$cm
        ratios+=("$(ratio "$ce" "$cs" "$ye" "$ys")")
        medians+=("$(ratio "$cm" "$cs" "$ym" "$ys")")
        echo "| $spp | $ys | $ye, $ym | $cs | $ce, $cm | ${ratios[-1]}, ${medians[-1]} |"
    done
    echo
    echo "median ratio: $(printf '%s\n' "${ratios[@]}" | median) (mean relMSE), $(printf '%s\n' "${medians[@]}" | median) (median relMSE)"
    if [ "${IMPORTANCE:-1}" != 0 ]; then
        echo
        echo "yafrid with the pixel filter importance-sampled (\`--pixel-filter importance\`), against its own reference:"
        echo
        echo "| spp | seconds | relMSE: mean, median | relMSE x s, importance-sampled / splatted: mean, median | Cycles / yafrid importance-sampled: mean, median |"
        echo "|---:|---:|---:|---:|---:|"
        ratios=() medians=()
        yref=fis-ref
        for spp in "${spps[@]}"; do
            read -r fs fe fm < <(measure yafrid "$spp" --pixel-filter importance)
            ratios+=("$(ratio "${c_e[$spp]}" "${c_s[$spp]}" "$fe" "$fs")")
            medians+=("$(ratio "${c_m[$spp]}" "${c_s[$spp]}" "$fm" "$fs")")
            echo "| $spp | $fs | $fe, $fm | $(ratio "$fe" "$fs" "${y_e[$spp]}" "${y_s[$spp]}"), $(ratio "$fm" "$fs" "${y_m[$spp]}" "${y_s[$spp]}") | ${ratios[-1]}, ${medians[-1]} |"
        done
        yref=y-ref
        echo
        echo "median ratio importance-sampled: $(printf '%s\n' "${ratios[@]}" | median) (mean relMSE), $(printf '%s\n' "${medians[@]}" | median) (median relMSE)"
    fi
    if [[ $scene == *mirror-glass* ]]; then
        echo
        echo "yafrid with a photon map (200,000 photons), against the same path-traced reference:"
        echo
        echo "| spp | seconds | relMSE: mean, median | relMSE x s, path tracing alone / with photons: mean, median | Cycles / yafrid with photons: mean, median |"
        echo "|---:|---:|---:|---:|---:|"
        ratios=() medians=()
        for spp in "${spps[@]}"; do
            read -r ps pe pm < <(measure yafrid "$spp" --photons 200000)
            ratios+=("$(ratio "${c_e[$spp]}" "${c_s[$spp]}" "$pe" "$ps")")
            medians+=("$(ratio "${c_m[$spp]}" "${c_s[$spp]}" "$pm" "$ps")")
            echo "| $spp | $ps | $pe, $pm | $(ratio "${y_e[$spp]}" "${y_s[$spp]}" "$pe" "$ps"), $(ratio "${y_m[$spp]}" "${y_s[$spp]}" "$pm" "$ps") | ${ratios[-1]}, ${medians[-1]} |"
        done
        echo
        echo "median ratio with photons: $(printf '%s\n' "${ratios[@]}" | median) (mean relMSE), $(printf '%s\n' "${medians[@]}" | median) (median relMSE)"
    fi
done
