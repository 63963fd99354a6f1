#!/usr/bin/env bash
# One server under many provider machines (build/bench_load over loopback): a fresh `yafrid
# server` (SQLite, or PostgreSQL with --postgres: a server of the bench's own), a project of
# tiny 8-px units to work on, then PROVIDERS machines heartbeating every HEARTBEAT s of which
# WORKERS take work, for SECONDS. Prints bench_load's table. Validation copies are off: each unit
# is handed out once, so bench_load counts any unit handed out twice as given to two machines.
# The workers get their next unit in each upload's answer; LOAD_BENCH_SEPARATE=1 makes them ask the
# work route for every unit instead (as providers before 0.3.1 do). LOAD_BENCH_SERVER_THREADS sets
# the server's io threads (default 1). LOAD_BENCH_BATCH=N makes each worker lease N units at once
# and return them in one request (the results route). LOAD_BENCH_YAFRID runs another build.
# Usage: bench/load_bench.sh [--postgres] [PROVIDERS] [WORKERS] [SECONDS] [HEARTBEAT]
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
source bench/lib.sh
load_setup "$@"
providers=${rest[0]:-1000}
workers=${rest[1]:-64}
seconds=${rest[2]:-30}
heartbeat=${rest[3]:-10}
yafrid=${LOAD_BENCH_YAFRID:-build/yafrid}

load_admin
"$yafrid" server --listen 127.0.0.1:0 --data "$work/data" "${db[@]}" \
    --threads "${LOAD_BENCH_SERVER_THREADS:-1}" --registrations-per-hour 1000000 \
    --max-connections $((providers + 256)) --max-connections-per-address $((providers + 256)) \
    --poll-seconds 5 --lease-seconds 60 --online-seconds $((heartbeat * 3)) \
    --max-open-projects-per-client 100000 --validate-first 0 --validate-fraction 0 \
    > "$work/server.log" 2>&1 &
server_pid=$!
load_server_url
# Work for the workers: 512x512 in 8-px tiles, 4096 units per project, enough for 8,000 units a
# second (four projects, as this bench first had, ran out in 30 s at 578 a second).
for _ in $(seq 1 $(((seconds * 8000 + 4095) / 4096))); do
    YAFRID_TOKEN_FILE=$work/token "$yafrid" submit build/examples/cornell-box/cornell-box.gltf \
        --server "$url" --width 512 --height 512 --spp 1 --workunit 8 --overlap 0 > /dev/null
done
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); store: $([ "$postgres" = 1 ] && echo PostgreSQL || echo SQLite)"
flags=(--batch "${LOAD_BENCH_BATCH:-1}")
[ "${LOAD_BENCH_SEPARATE:-0}" = 1 ] && flags+=(--separate-requests)
build/bench_load --server "$url" --token-file "$work/token" --providers "$providers" \
    --workers "$workers" --seconds "$seconds" --heartbeat-seconds "$heartbeat" --poll-seconds 5 \
    "${flags[@]}"
# The store's operations over the run, from /metrics: how many a completed unit costs.
if [ "${LOAD_BENCH_STORE_OPS:-0}" = 1 ]; then
    curl -s -H "Authorization: Bearer $(cat "$work/token")" "$url/metrics" |
        grep '^yafrid_db_operation_duration_seconds_\(count\|sum\)\|^yafrid_database_' |
        sort -t' ' -k2 -g -r | head -40
fi
