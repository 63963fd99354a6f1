#!/usr/bin/env bash
# `yafrid simulate` against real runs, then the paper's Figure 6 by simulation.
#  1. Validation: real projects on a local grid of 1 and 2 providers x 1 thread (uniform 64-px
#     tiles by the queue, and MAgArRO's partition by auction); each run's render span (first
#     lease to last result) against the simulation of its own trace, and against the simulation
#     from the 1-provider run's trace (a prediction for 2 providers made before running them).
#  2. Figure 6, left: total time against work-unit size for 1 to 128 providers, from the cost
#     density of a measured trace. Figure 6, right: time against the number of agents for each
#     partition level (auctions), uniform tiles for reference. Tables and PNG plots (gnuplot).
# Usage: bench/simulate_bench.sh [RUNS] [FIGURES_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
source bench/lib.sh
runs=${1:-3}
figures=${2:-bench/figures}
yafrid=$PWD/build/yafrid
scene=$PWD/build/examples/mirror-glass/mirror-glass.glb
settings=(--width 512 --height 384 --spp 16 --max-depth 8)
grid_scratch
command -v gnuplot > /dev/null || apt-get install -y -qq gnuplot-nox > /dev/null
field() { sed -n "s/.*\"$1\":\([0-9.e+-]*\).*/\1/p"; }

echo "## Validation: simulated against measured render span (seconds)"
echo
echo "| partition | providers | run | measured | simulated (own trace) | error | predicted from 1-provider trace | error |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|"
declare -A errs
for mode in uniform magarro; do
    if [ "$mode" = uniform ]; then flags=(--workunit 64); else flags=(--partition magarro); fi
    for r in $(seq 1 "$runs"); do
        one=$(grid_trace 1 "${flags[@]}")
        two=$(grid_trace 2 "${flags[@]}")
        [ "$mode" = uniform ] && [ "$r" = 1 ] && cp "$one" "$work/density-trace.json"
        for n in 1 2; do
            t=$one
            [ "$n" = 2 ] && t=$two
            own=$("$yafrid" simulate --trace "$t" --json)
            measured=$(field measured_s <<<"$own")
            simulated=$(field simulated_s <<<"$own")
            cross=$("$yafrid" simulate --trace "$one" --providers "$n" --json | field simulated_s)
            e1=$(awk -v s="$simulated" -v m="$measured" 'BEGIN {printf "%+.1f", (s / m - 1) * 100}')
            e2=$(awk -v s="$cross" -v m="$measured" 'BEGIN {printf "%+.1f", (s / m - 1) * 100}')
            errs[$mode-$n-own]+="${e1#+} "
            errs[$mode-$n-cross]+="${e2#+} "
            printf '| %s | %d | %d | %.2f | %.2f | %s %% | %.2f | %s %% |\n' "$mode" "$n" "$r" \
                "$measured" "$simulated" "$e1" "$cross" "$e2"
        done
    done
done
echo
echo "| partition | providers | median error, own trace | median error, predicted |"
echo "|---|---:|---:|---:|"
for mode in uniform magarro; do
    for n in 1 2; do
        m1=$(tr ' ' '\n' <<<"${errs[$mode-$n-own]}" | grep . | median)
        m2=$(tr ' ' '\n' <<<"${errs[$mode-$n-cross]}" | grep . | median)
        printf '| %s | %d | %+.1f %% | %+.1f %% |\n' "$mode" "$n" "$m1" "$m2"
    done
done

# Figure 6 by simulation, from the cost density of the first 1-provider uniform trace.
trace=$work/density-trace.json
counts=1,2,4,8,16,32,64,128
mkdir -p "$figures"
echo
echo "## Figure 6, left: total time (s) against work-unit size, by providers (queue)"
echo
header="| work unit (px) |"
sep="|---:|"
for n in ${counts//,/ }; do header+=" $n |"; sep+="---:|"; done
echo "$header"
echo "$sep"
: > "$work/left.dat"
for size in 16 32 64 128 256 512; do
    row="| $size |"
    line="$size"
    out=$("$yafrid" simulate --trace "$trace" --workunit "$size" --scheduling queue --providers "$counts" --json)
    while read -r s; do
        row+=" $(printf '%.2f' "$s") |"
        line+=" $s"
    done < <(grep -o '"simulated_s":[0-9.e+-]*' <<<"$out" | cut -d: -f2)
    echo "$row"
    echo "$line" >> "$work/left.dat"
done
echo
echo "## Figure 6, right: total time (s) against agents, by partition level (auctions)"
echo
echo "| agents | level 1 | level 2 | level 3 | level-3 tasks | uniform 64 px (queue) |"
echo "|---:|---:|---:|---:|---:|---:|"
l1=$("$yafrid" simulate --trace "$trace" --levels 1 --scheduling auction --providers "$counts" --json)
l2=$("$yafrid" simulate --trace "$trace" --levels 2 --scheduling auction --providers "$counts" --json)
l3=$("$yafrid" simulate --trace "$trace" --levels 3 --scheduling auction --providers "$counts" --json)
u=$("$yafrid" simulate --trace "$trace" --workunit 64 --scheduling queue --providers "$counts" --json)
tasks() { sed -n 's/.*"tasks":\([0-9]*\).*/\1/p' <<<"$1"; }
times() { grep -o '"simulated_s":[0-9.e+-]*' <<<"$1" | cut -d: -f2; }
ntasks() { grep -o '"tasks":[0-9]*' <<<"$1" | cut -d: -f2 | head -n -1; }
paste <(tr ',' '\n' <<<"$counts") <(times "$l1") <(times "$l2") <(times "$l3") <(times "$u") <(ntasks "$l3") > "$work/right.dat"
awk '{printf "| %d | %.2f | %.2f | %.2f | %d | %.2f |\n", $1, $2, $3, $4, $6, $5}' "$work/right.dat"
echo
echo "Tasks: level 1 $(tasks "$l1"), level 2 $(tasks "$l2"), level 3 as in the table (at least 2 per agent, within the minimum zone size), uniform 64 px $(tasks "$u")."

gnuplot <<EOF
set terminal pngcairo size 900,600 noenhanced font "sans,11"
set output "$figures/figure6-left.png"
set title "Total time against work-unit size (simulated, paper-like scene 512x384, 16 spp)"
set xlabel "work unit (pixels per side)"
set ylabel "total time (s)"
set logscale xy 2
set key outside right
set grid
plot for [i=2:9] "$work/left.dat" using 1:i with linespoints title word("1 2 4 8 16 32 64 128", i - 1) . " providers"
set output "$figures/figure6-right.png"
set title "Total time against number of agents, by partition level (simulated auctions)"
set xlabel "agents"
set logscale xy 2
plot "$work/right.dat" using 1:2 with linespoints title "level 1 (split)", \
     "" using 1:3 with linespoints title "level 2 (+ join)", \
     "" using 1:4 with linespoints title "level 3 (+ balance)", \
     "" using 1:5 with linespoints dashtype 2 title "uniform 64 px, queue"
EOF
echo
echo "Plots: $figures/figure6-left.png, $figures/figure6-right.png"
