#!/usr/bin/env bash
# MAgArRO's deadline mode at farm scale (issue 13), by `yafrid simulate` (the server's own
# Distributor and auctions, virtual providers): for N providers, the samples per pixel that the
# Analyst's prediction fits into 50 %, 100 % and 200 % of T0 (the predicted finish at the trace's
# samples), and the simulated finish against that deadline. On the cost density of a measured
# trace of the paper-like example, its providers' speed scaled so that one provider takes about
# TARGET seconds (as bench/scaling_bench.sh does); level 3 tasks by auction and uniform 16-px
# tiles by the queue, cut again as splatted tiles that hand in edge sums (TILE_EDGES: sums or
# ring).
# Usage: bench/deadline_sim_bench.sh [TARGET_SECONDS] [TRACE] [COUNTS] [FRACTIONS] [TILE_EDGES]
#   TRACE: a saved trace (yafrid simulate --save-trace); without one, a project is measured on a
#   local grid: 512x384, 16 spp, 4 light samples, depth 8, uniform 16-px tiles, one provider.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
source bench/lib.sh
target=${1:-7000}
trace=${2:-}
counts=${3:-1,2,4,8,64,256,1024}
fractions=${4:-0.5,1,2}
edges=${5:-sums}
paper_trace "$trace"
scale_speed "$trace" "$target"
echo "machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores; trace: ${settings[*]}, one provider ${one} s at speed ${speed}; scaled to speed ${scaled} (one provider's render time ${target} s); tile edges: $edges"
for cut in "--levels 3 --scheduling auction" "--workunit 16 --scheduling queue"; do
    echo
    # shellcheck disable=SC2086  # the cut's flags are words
    "$yafrid" simulate --trace "$trace" --speed "$scaled" --providers "$counts" \
        --deadline-fractions "$fractions" --pixel-filter splat --tile-edges "$edges" $cut
done
