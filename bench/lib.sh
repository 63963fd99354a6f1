# shellcheck shell=bash
# Shell helpers shared by the benchmark scripts (sourced, not run).

# The median of the numbers on standard input, one per line.
median() { sort -g | awk '{a[NR] = $1} END {if (NR % 2) print a[(NR + 1) / 2]; else print (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }

# grid_scratch: sets $work to a new scratch folder and $pids to an empty list of processes; when
# the script exits, those processes are killed and the folder removed.
grid_scratch() {
    work=$(mktemp -d)
    pids=()
    trap grid_cleanup EXIT
}
grid_cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -rf "$work"
}

# grid_trace N SUBMIT-FLAGS...: runs a project of $scene with ${settings[@]} on a fresh local
# grid (server, embedded SQLite, N one-thread providers, no validation copies) and prints the path
# of its trace (yafrid simulate --save-trace). Uses the caller's $yafrid, $scene, $settings (an
# array), $work (a scratch folder) and $pids (an array its processes are added to, for cleanup).
# shellcheck disable=SC2154  # the caller's globals, named above
grid_trace() {
    local n=$1
    shift
    local data=$work/data-$RANDOM
    mkdir -p "$data"
    "$yafrid" admin create-user admin --role administrator --no-password --data "$data" > /dev/null
    "$yafrid" admin create-token admin --data "$data" -o "$work/token" > /dev/null
    export YAFRID_TOKEN_FILE=$work/token
    # No validation copies: the simulator models each unit rendered once.
    "$yafrid" server --listen 127.0.0.1:0 --data "$data" --validate-first 0 --validate-fraction 0 > "$work/server.log" 2>&1 &
    local server=$!
    pids+=("$server")
    local url=""
    for _ in $(seq 1 100); do
        url=$(grep -o 'http://127.0.0.1:[0-9]*' "$work/server.log" | head -1 || true)
        [ -n "$url" ] && break
        sleep 0.05
    done
    local provs=()
    for i in $(seq 1 "$n"); do
        "$yafrid" provider --server "$url" --threads 1 --quiet --cache "$work/cache-$i" > /dev/null 2>&1 &
        provs+=($!)
        pids+=($!)
    done
    until [ "$(curl -s -H "Authorization: Bearer $(cat "$work/token")" "$url/api/v1/system" | sed -n 's/.*"online":\([0-9]*\).*/\1/p')" = "$n" ]; do sleep 0.1; done
    local id
    id=$("$yafrid" submit "$scene" --server "$url" "${settings[@]}" "$@")
    "$yafrid" status "$id" --server "$url" --watch > /dev/null
    local trace=$work/trace-$RANDOM.json
    "$yafrid" simulate --server "$url" --project "$id" --save-trace "$trace" --json > /dev/null
    kill "${provs[@]}" "$server" 2>/dev/null || true
    wait "${provs[@]}" "$server" 2>/dev/null || true
    echo "$trace"
}

# load_setup [--postgres] ARGS...: what the load benchmarks share. Sets $work (a scratch folder),
# $postgres (1 with --postgres, which it takes off the arguments: the rest are in $rest), $db (the
# server's --db flags: a durable PostgreSQL 15 server of the bench's own on a Unix socket, fsync
# and synchronous commits on, autovacuum looking every second, or none for SQLite) and the
# cleanup on exit (the server in $server_pid, PostgreSQL, the folder).
load_setup() {
    postgres=0
    if [ "${1:-}" = --postgres ]; then
        postgres=1
        shift
    fi
    rest=("$@")
    work=$(mktemp -d)
    chmod 755 "$work"
    pg_bin=$(find /usr/lib/postgresql -maxdepth 2 -name bin -type d 2> /dev/null | sort | tail -1)
    as_pg=()
    [ "$(id -u)" -eq 0 ] && as_pg=(runuser -u postgres --)
    server_pid=""
    trap load_cleanup EXIT
    db=()
    [ "$postgres" = 1 ] || return 0
    mkdir -p "$work/sock" "$work/pg"
    chmod 700 "$work/pg"
    [ "$(id -u)" -eq 0 ] && chown postgres "$work/sock" "$work/pg"
    "${as_pg[@]}" "$pg_bin/initdb" -D "$work/pg" -U yafrid -A trust -E UTF8 --no-locale --no-sync > /dev/null
    # Autovacuum every second: the default minute lets the queue's dead rows pile up (README).
    "${as_pg[@]}" "$pg_bin/pg_ctl" -D "$work/pg" -l "$work/sock/pg.log" -w \
        -o "-c listen_addresses='' -k $work/sock -c max_connections=50 -c autovacuum_naptime=1s" start > /dev/null
    psql -q -h "$work/sock" -U yafrid -d postgres -c "CREATE DATABASE grid"
    # shellcheck disable=SC2034  # the caller's, named above
    db=(--db "postgresql:///grid?host=$work/sock&user=yafrid")
}
# load_admin: an administrator and its token ($work/token) in the database of a server to be
# started on $work/data with ${db[@]}, for the caller's $yafrid.
# shellcheck disable=SC2154  # the caller's $yafrid
load_admin() {
    mkdir -p "$work/data"
    "$yafrid" admin create-user admin --role administrator --no-password --data "$work/data" "${db[@]}" > /dev/null
    "$yafrid" admin create-token admin --data "$work/data" "${db[@]}" -o "$work/token" > /dev/null
}
# load_server_url: waits for the server whose log is $work/server.log to listen and sets $url;
# without an address after 5 s, prints the log and exits.
load_server_url() {
    url=""
    for _ in $(seq 1 100); do
        url=$(grep -o 'http://127.0.0.1:[0-9]*' "$work/server.log" | head -1 || true)
        [ -n "$url" ] && break
        sleep 0.05
    done
    [ -n "$url" ] || { cat "$work/server.log"; exit 1; }
}
load_cleanup() {
    [ -n "$server_pid" ] && kill "$server_pid" 2> /dev/null && wait "$server_pid" 2> /dev/null
    [ "$postgres" = 1 ] && "${as_pg[@]}" "$pg_bin/pg_ctl" -D "$work/pg" -m immediate stop > /dev/null 2>&1
    rm -rf "$work"
}

# scale_speed TRACE TARGET_SECONDS: sets $speed (the trace's median provider speed), $one and
# $twice (one provider's simulated time on 16-px tiles at that speed and at twice it: the
# difference is half the render time, the rest overhead per unit and scene setup, which do not
# scale with the speed) and $scaled (the speed at which one provider's render time is TARGET).
# shellcheck disable=SC2034  # the variables are the function's results
scale_speed() {
    speed=$(python3 -c 'import json, statistics, sys
p = json.load(open(sys.argv[1]))["providers"]
p = p["providers"] if isinstance(p, dict) else p
print(statistics.median_low([x["speed"] for x in p if x.get("speed")]))' "$1")
    at_speed() {
        "$yafrid" simulate --trace "$1" --workunit 16 --scheduling queue --providers 1 \
            --speed "$2" --json | grep -o '"simulated_s":[0-9.e+-]*' | cut -d: -f2
    }
    one=$(at_speed "$1" "$speed")
    twice=$(at_speed "$1" "$(awk -v s="$speed" 'BEGIN {print 2 * s}')")
    scaled=$(awk -v s="$speed" -v a="$one" -v b="$twice" -v g="$2" \
        'BEGIN {printf "%.6g", s * 2 * (a - b) / g}')
}

# paper_trace TRACE: the trace of the paper-like example that the scaling benchmarks simulate:
# TRACE if given, else one measured now on a local grid (512x384, 16 spp, 4 light samples, depth
# 8, uniform 16-px tiles, one provider) and kept in $TMPDIR/yafrid-scaling-trace.json. Sets
# $yafrid, $scene, $settings, $work and $pids (grid_scratch) and $trace.
# shellcheck disable=SC2034  # the variables are the function's results
paper_trace() {
    yafrid=$PWD/build/yafrid
    scene=$PWD/build/examples/mirror-glass/mirror-glass.glb
    settings=(--width 512 --height 384 --spp 16 --light-samples 4 --max-depth 8)
    grid_scratch
    trace=$1
    if [ -z "$trace" ]; then
        trace=${TMPDIR:-/tmp}/yafrid-scaling-trace.json
        cp "$(grid_trace 1 --workunit 16)" "$trace"
        echo "measured trace kept in $trace (pass it as TRACE to run again without measuring)"
    fi
}
