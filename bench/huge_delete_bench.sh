#!/usr/bin/env bash
# Deleting a huge project on a live server: a fresh `yafrid server` (SQLite, or PostgreSQL with
# --postgres) gets a project of WIDTHxWIDTH pixels in 8-px units; once the queue holds its
# units (Distributor::kQueuedAhead of them are stored ahead), the project is deleted while
# another client asks GET /api/v1/system every 20 ms. Prints how long the DELETE took to answer,
# when the server had deleted its rows (its log says so), and the other client's latencies
# meanwhile (median, p99, max): whether the server stalled.
# Usage: bench/huge_delete_bench.sh [--postgres] [WIDTH] [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
source bench/lib.sh
load_setup "$@"
width=${rest[0]:-16384}
runs=${rest[1]:-3}
yafrid=build/yafrid
ms() { date +%s%3N; }
load_admin
export YAFRID_TOKEN_FILE=$work/token
"$yafrid" server --listen 127.0.0.1:0 --data "$work/data" "${db[@]}" --threads 1 \
    --max-units-per-project 100000000 --max-queued-units-per-client 100000000 \
    > "$work/server.log" 2>&1 &
server_pid=$!
load_server_url
auth=(-H "Authorization: Bearer $(cat "$work/token")")
scene=build/examples/cornell-box/cornell-box.gltf
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); store: $([ "$postgres" = 1 ] && echo PostgreSQL || echo SQLite)"
echo
echo "| run | units stored | DELETE answered, s | rows gone, s | others' latency meanwhile: median / p99 / max ms | requests |"
echo "|---:|---:|---:|---:|---|---:|"
for run in $(seq 1 "$runs"); do
    id=$("$yafrid" submit "$scene" --server "$url" --width "$width" --height "$width" --spp 1 --workunit 8 --overlap 0)
    stored=0
    for _ in $(seq 1 600); do
        f=$(curl -s "${auth[@]}" "$url/api/v1/projects/$id")
        total=$(sed -n 's/.*"units_total":\([0-9]*\).*/\1/p' <<<"$f")
        pending=$(sed -n 's/.*"units_pending":\([0-9]*\).*/\1/p' <<<"$f")
        stored=$((total - pending))
        [ "$stored" -ge 65536 ] || [ "$pending" = 0 ] && break
        sleep 0.2
    done
    : > "$work/probe.txt"
    (while [ ! -f "$work/stop" ]; do
        curl -s -o /dev/null -w '%{time_total}\n' "${auth[@]}" "$url/api/v1/system" >> "$work/probe.txt"
        sleep 0.02
    done) &
    probe=$!
    sleep 0.5
    t0=$(ms)
    curl -s -o /dev/null -X DELETE "${auth[@]}" "$url/api/v1/projects/$id"
    t1=$(ms)
    # Its rows go in the background: until the server says so.
    for _ in $(seq 1 3000); do
        grep -q "project $id deleted" "$work/server.log" && break
        sleep 0.02
    done
    t2=$(ms)
    touch "$work/stop"
    wait "$probe"
    rm -f "$work/stop"
    n=$(wc -l < "$work/probe.txt")
    p() { sort -g "$work/probe.txt" | awk -v q="$1" '{a[NR] = $1} END {i = int(NR * q); if (i < 1) i = 1; printf "%.1f", a[i] * 1000}'; }
    echo "| $run | $stored | $(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.2f", (b - a) / 1000}') | $(awk -v a="$t0" -v b="$t2" 'BEGIN {printf "%.2f", (b - a) / 1000}') | $(median < "$work/probe.txt" | awk '{printf "%.1f", $1 * 1000}') / $(p 0.99) / $(p 1.0) | $n |"
done
