#!/usr/bin/env bash
# Two yafrid servers on one PostgreSQL database and one data folder, with real provider processes
# on both: a project submitted to one is rendered by the providers of both (the second hears of
# it by LISTEN/NOTIFY while its providers wait in long polls), one server is killed -9 mid-run,
# and the other finishes the project: no unit is lost or rendered twice at once, and the image
# equals the direct render bit for bit. Starts its own PostgreSQL (Debian's binaries; skipped,
# saying so, where they are absent, except under CI). Usage: multi_server_test.sh YAFRID EXAMPLES
set -u
yafrid=$1
examples=$2
work=$(mktemp -d)
chmod 755 "$work"
pids=()
pg_bin=$(find /usr/lib/postgresql -maxdepth 2 -name bin -type d 2>/dev/null | sort | tail -1)
as_pg=()
[ "$(id -u)" -eq 0 ] && as_pg=(runuser -u postgres --)
cleanup() {
    for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null; done
    wait 2>/dev/null
    [ -n "$pg_bin" ] && [ -d "$work/pg" ] && "${as_pg[@]}" "$pg_bin/pg_ctl" -D "$work/pg" -m immediate stop > /dev/null 2>&1
    rm -rf "$work"
}
trap cleanup EXIT
passed=0
failed=0
check() {  # check NAME CONDITION-COMMAND...
    local name=$1
    shift
    if "$@"; then passed=$((passed + 1)); echo "PASS $name"; else failed=$((failed + 1)); echo "FAIL $name"; fi
}

if [ -z "$pg_bin" ] || [ ! -x "$pg_bin/initdb" ]; then
    if [ "${CI:-}" = true ]; then echo "FAIL PostgreSQL is needed under CI (no /usr/lib/postgresql/*/bin)"; exit 1; fi
    echo "SKIP no PostgreSQL (no /usr/lib/postgresql/*/bin/initdb)"
    exit 0
fi

# PostgreSQL of our own, on a Unix socket in the work folder only.
mkdir -p "$work/sock" "$work/pg"
chmod 700 "$work/pg"
[ "$(id -u)" -eq 0 ] && chown postgres "$work/sock" "$work/pg"
"${as_pg[@]}" "$pg_bin/initdb" -D "$work/pg" -U yafrid -A trust -E UTF8 --no-locale --no-sync > /dev/null || exit 1
"${as_pg[@]}" "$pg_bin/pg_ctl" -D "$work/pg" -l "$work/sock/pg.log" -w \
    -o "-c listen_addresses='' -k $work/sock -c fsync=off" start > /dev/null || exit 1
psql -q -h "$work/sock" -U yafrid -d postgres -c "CREATE DATABASE grid" || exit 1
db="postgresql:///grid?host=$work/sock&user=yafrid"
sql() { psql -qtA -h "$work/sock" -U yafrid -d grid -c "$1"; }

export YAFRID_TOKEN_FILE=$work/token
"$yafrid" admin create-user admin --role administrator --no-password --db "$db" > /dev/null || exit 1
"$yafrid" admin create-token admin --db "$db" -o "$YAFRID_TOKEN_FILE" > /dev/null || exit 1

start_server() {  # start_server NAME [FLAGS...] -> sets server_pid, url
    local name=$1
    shift
    : > "$work/server-$name.log"
    "$yafrid" server --listen 127.0.0.1:0 --data "$work/data" --db "$db" --lease-seconds 2 "$@" > "$work/server-$name.log" 2>&1 &
    server_pid=$!
    pids+=("$server_pid")
    for _ in $(seq 1 100); do
        url=$(grep -o 'http://127.0.0.1:[0-9]*' "$work/server-$name.log" | head -1)
        [ -n "$url" ] && return 0
        sleep 0.05
    done
    echo "server $name did not start:"; cat "$work/server-$name.log"; return 1
}
start_provider() {  # start_provider NAME URL
    "$yafrid" provider --server "$2" --name "$1" --threads 1 --cache "$work/cache-$1" > "$work/provider-$1.log" 2>&1 &
    pids+=("$!")
}

# Server B's providers wait in 30-second long polls: they can only start on A's project in time
# if B hears of it.
start_server a --poll-seconds 1 || exit 1
a_pid=$server_pid a_url=$url
start_server b --poll-seconds 30 || exit 1
b_pid=$server_pid b_url=$url
check both_servers_report_the_shared_database bash -c "curl -s $a_url/api/v1/health | grep -q '\"engine\":\"postgresql\"' && curl -s $b_url/api/v1/health | grep -q '\"engine\":\"postgresql\"'"
start_provider b1 "$b_url"
start_provider b2 "$b_url"
start_provider a1 "$a_url"
start_provider a2 "$a_url"
for _ in $(seq 1 100); do
    [ "$(sql "SELECT count(*) FROM providers")" = 4 ] && break
    sleep 0.1
done
sleep 1  # B's providers are in their long polls now

cornell=$examples/cornell-box/cornell-box.gltf
settings=(--width 160 --height 160 --spp 64 --max-depth 4 --workunit 16 --overlap 2)
id=$("$yafrid" submit "$cornell" --server "$a_url" "${settings[@]}") || exit 1

# B's providers take some of it; then B is killed -9 with its providers' leases in the air.
b_units() { sql "SELECT count(*) FROM unit_leases l JOIN providers p ON p.id = l.provider_id WHERE p.name LIKE 'b%'"; }
for _ in $(seq 1 100); do
    [ "$(b_units)" -ge 3 ] && break
    sleep 0.1
done
check the_second_servers_providers_render_a_project_made_on_the_first [ "$(b_units)" -ge 3 ]
kill -9 "$b_pid"
check the_project_was_not_done_when_the_server_died [ "$(sql "SELECT state FROM projects WHERE id = '$id'")" != "done" ]

done_state=""
for _ in $(seq 1 600); do
    done_state=$(sql "SELECT state FROM projects WHERE id = '$id'")
    [ "$done_state" = "done" ] && break
    sleep 0.1
done
check the_other_server_finishes_the_project [ "$done_state" = "done" ]
check no_unit_is_lost [ "$(sql "SELECT count(*) FROM work_units WHERE project_id = '$id' AND state <> 'done'")" = 0 ]
# Each unit has as many results as it asked for: one, or the validation copies of a new
# machine's first units (rendered by another provider, to compare). One more would be a unit
# rendered twice because two servers gave it to two providers.
check every_unit_has_the_results_it_asked_for [ "$(sql "SELECT count(*) FROM work_units u WHERE project_id = '$id' AND (SELECT count(*) FROM unit_results r WHERE r.unit_id = u.id) <> u.copies")" = 0 ]
"$yafrid" fetch "$id" --server "$a_url" -o "$work/grid.exr" > /dev/null
"$yafrid" render "$cornell" --direct --exr "$work/direct.exr" -q "${settings[@]}"
check the_image_equals_the_direct_render bash -c "'$yafrid' compare '$work/grid.exr' '$work/direct.exr' | grep -q identical"
check the_surviving_server_is_healthy bash -c "curl -s $a_url/api/v1/health | grep -q '\"status\":\"ok\"'"
kill -0 "$a_pid" 2> /dev/null
check the_surviving_server_is_still_running [ $? -eq 0 ]

echo "$passed passed, $failed failed"
if [ "$failed" -ne 0 ]; then
    for f in "$work"/server-*.log; do echo "== $f"; tail -20 "$f"; done
fi
[ "$failed" -eq 0 ]
