#!/usr/bin/env bash
# A huge project on a loaded server: a fresh `yafrid server` (SQLite, or PostgreSQL with
# --postgres) under PROVIDERS machines heartbeating every 10 s (build/bench_load, WORKERS of them
# taking work) for SECONDS twice: once alone, once with a project of WIDTHxWIDTH pixels in 8-px
# units (16384: 4.19 million units) submitted 2 s in. Its units are stored as the queue needs
# them (Distributor::kQueuedAhead ahead of the providers). Prints how long the submission took,
# how many of its units were stored by the end, the listings' latency with it, and bench_load's
# tables of both runs (whether the other requests kept their latency while it was made).
# Validation copies are off, as in bench/load_bench.sh.
# Usage: bench/huge_project_bench.sh [--postgres] [WIDTH] [PROVIDERS] [WORKERS] [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
source bench/lib.sh
load_setup "$@"
width=${rest[0]:-16384}
providers=${rest[1]:-1000}
workers=${rest[2]:-16}
seconds=${rest[3]:-30}
yafrid=build/yafrid
ms() { date +%s%3N; }

load_admin
export YAFRID_TOKEN_FILE=$work/token
"$yafrid" server --listen 127.0.0.1:0 --data "$work/data" "${db[@]}" --threads 1 \
    --registrations-per-hour 1000000 --max-connections $((providers + 256)) \
    --max-connections-per-address $((providers + 256)) --poll-seconds 5 --lease-seconds 60 \
    --online-seconds 30 --max-units-per-project 100000000 \
    --max-queued-units-per-client 100000000 --validate-first 0 --validate-fraction 0 \
    > "$work/server.log" 2>&1 &
server_pid=$!
load_server_url
auth=(-H "Authorization: Bearer $(cat "$work/token")")
scene=build/examples/cornell-box/cornell-box.gltf
# Work for the workers in both runs: 512x512 in 8-px tiles.
for _ in 1 2 3 4; do
    "$yafrid" submit "$scene" --server "$url" --width 512 --height 512 --spp 1 --workunit 8 --overlap 0 > /dev/null
done
load() {
    build/bench_load --server "$url" --token-file "$work/token" --providers "$providers" \
        --workers "$workers" --seconds "$seconds" --heartbeat-seconds 10 --poll-seconds 5
}
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); store: $([ "$postgres" = 1 ] && echo PostgreSQL || echo SQLite)"
echo
echo "## alone"
load
echo
echo "## with a ${width}x${width} project in 8-px units submitted 2 s in"
load > "$work/load.txt" &
load_pid=$!
sleep 2
t0=$(ms)
id=$("$yafrid" submit "$scene" --server "$url" --width "$width" --height "$width" --spp 1 --workunit 8 --overlap 0)
t1=$(ms)
figure() { curl -s "${auth[@]}" "$url/api/v1/projects/$id" | sed -n "s/.*\"$1\":\([0-9]*\).*/\1/p"; }
for _ in $(seq 1 5); do curl -s -o /dev/null -w '%{time_total}\n' "${auth[@]}" "$url/api/v1/projects"; done > "$work/list-during.txt"
for _ in $(seq 1 5); do curl -s -o /dev/null -w '%{time_total}\n' "${auth[@]}" "$url/api/v1/projects/$id"; done > "$work/one-during.txt"
wait "$load_pid"
t2=$(ms)
cat "$work/load.txt"
total=$(figure units_total)
pending=$(figure units_pending)
done_units=$(figure units_done)
echo
echo "| huge project | value |"
echo "|---|---:|"
echo "| units | $total |"
echo "| submission (scene upload and POST), s | $(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.3f", (b - a) / 1000}') |"
echo "| units stored $(awk -v a="$t1" -v b="$t2" 'BEGIN {printf "%.0f", (b - a) / 1000}') s after the answer (done $done_units) | $((total - pending)) |"
echo "| GET /projects while adding, median s | $(median < "$work/list-during.txt") |"
echo "| GET /projects/{id} while adding, median s | $(median < "$work/one-during.txt") |"
