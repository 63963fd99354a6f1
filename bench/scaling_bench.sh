#!/usr/bin/env bash
# MAgArRO's scaling with the agents (issue 13): the efficiency T1 / (N x T_N) of the partition's
# levels 1-3 (tasks by auction) and of uniform tiles (the queue) for N = 1 to 1,024 providers,
# simulated by `yafrid simulate` (the server's own Distributor, virtual providers) on the cost
# density of a measured trace of the paper-like example. The providers' speed is scaled so that
# one provider takes about TARGET seconds (the paper's job took 121 min); the per-unit overhead
# and scene setup stay as measured. T1 is each row's own one-provider time.
# Usage: bench/scaling_bench.sh [TARGET_SECONDS] [TRACE] [COUNTS] [PIXEL_FILTER] [TILE_EDGES]
#   TRACE: a saved trace (yafrid simulate --save-trace); without one, a project is measured on a
#   local grid: 512x384, 16 spp, 4 light samples, depth 8, uniform 16-px tiles, one provider.
#   COUNTS: provider counts, default 1,2,4,...,1024.
#   PIXEL_FILTER: splat or importance, the filter of the tasks cut again (default: the trace's);
#   TILE_EDGES: sums or ring, how splatted tasks cut again make their edge pixels (default: the
#   trace's): with sums they trace their own pixels only, with ring the ring of one pixel around
#   them too.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
source bench/lib.sh
target=${1:-7000}
trace=${2:-}
counts=${3:-1,2,4,8,16,32,64,128,256,512,1024}
filter=()
filter_name=${4:-as in the trace}
[ -n "${4:-}" ] && filter=(--pixel-filter "$4")
if [ -n "${5:-}" ]; then
    filter+=(--tile-edges "$5")
    filter_name="$filter_name, tile edges: $5"
fi
paper_trace "$trace"
times() { grep -o '"simulated_s":[0-9.e+-]*' <<<"$1" | cut -d: -f2; }
ntasks() { grep -o '"tasks":[0-9]*' <<<"$1" | cut -d: -f2 | head -n -1; }

scale_speed "$trace" "$target"
echo "machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores; trace: ${settings[*]}, one provider ${one} s at speed ${speed} (${twice} s at twice it); scaled to speed ${scaled} (one provider's render time ${target} s); pixel filter of the tasks: $filter_name"
echo

declare -A out
run() {  # NAME SIMULATE-FLAGS...
    local name=$1
    shift
    out[$name]=$("$yafrid" simulate --trace "$trace" --speed "$scaled" --providers "$counts" --json \
        "${filter[@]}" "$@")
}
run level1 --levels 1 --scheduling auction
run level2 --levels 2 --scheduling auction
run level3 --levels 3 --scheduling auction
run uniform16 --workunit 16 --scheduling queue
run uniform8 --workunit 8 --scheduling queue

echo "| providers | level 1 s (eff.) | level 2 s (eff.) | level 3 s (eff.) | level-3 tasks | uniform 16 px s (eff.) | uniform 8 px s (eff.) |"
echo "|---:|---:|---:|---:|---:|---:|---:|"
paste -d' ' <(tr ',' '\n' <<<"$counts") \
    <(times "${out[level1]}") <(times "${out[level2]}") <(times "${out[level3]}") \
    <(ntasks "${out[level3]}") <(times "${out[uniform16]}") <(times "${out[uniform8]}") |
    awk 'NR == 1 {for (i = 2; i <= 7; i++) t1[i] = $i}
         {printf "| %d |", $1
          for (i = 2; i <= 7; i++) {
              if (i == 5) {printf " %d |", $i; continue}
              printf " %.1f (%.3f) |", $i, t1[i] / ($1 * $i)
          }
          printf "\n"}'
echo
echo "Tasks by provider count: level 1 $(ntasks "${out[level1]}" | tr '\n' ' '); level 2 $(ntasks "${out[level2]}" | tr '\n' ' ')"
