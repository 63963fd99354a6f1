#!/usr/bin/env bash
# End-to-end tests of the grid with real processes on loopback: a server, providers, the CLI;
# kill -9 a provider mid-tile and the server mid-project; the composed image must equal the
# direct render bit for bit. Usage: grid_faults_test.sh YAFRID EXAMPLES_DIR
set -u
yafrid=$1
examples=$2
work=$(mktemp -d)
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null; done
    wait 2>/dev/null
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

cornell=$examples/cornell-box/cornell-box.gltf
settings=(--width 96 --height 96 --spp 24 --max-depth 4 --workunit 24 --overlap 4)
client_tls=()  # --ca-file for an HTTPS server (section 8)

# Every command below calls as the data folder's administrator, whose token file
# $YAFRID_TOKEN_FILE names (the providers register their machines with it too).
export YAFRID_TOKEN_FILE=$work/token
api() {  # api PATH: GET as the administrator
    curl -s -H "Authorization: Bearer $(cat "$YAFRID_TOKEN_FILE")" "$url$1"
}

# A free port: bind 0 through the server itself and read what it says.
start_server() {  # start_server DATA PORT [SERVER FLAGS...] -> sets server_pid, url
    local data=$1 port=$2
    shift 2
    if [ ! -f "$data/store.db" ]; then
        mkdir -p "$data"
        "$yafrid" admin create-user admin --role administrator --no-password --data "$data" > /dev/null || return 1
    fi
    "$yafrid" admin create-token admin --data "$data" -o "$YAFRID_TOKEN_FILE" > /dev/null || return 1
    # Emptied here, not only by the background job's redirection: that happens when the job's
    # shell gets to it, and under load the loop below could read the last server's address.
    : > "$work/server.log"
    "$yafrid" server --listen "127.0.0.1:$port" --data "$data" --lease-seconds 2 --poll-seconds 1 "$@" > "$work/server.log" 2>&1 &
    server_pid=$!
    pids+=("$server_pid")
    for _ in $(seq 1 100); do
        url=$(grep -o 'https\?://127.0.0.1:[0-9]*' "$work/server.log" | head -1)
        [ -n "$url" ] && return 0
        sleep 0.05
    done
    echo "server did not start:"; cat "$work/server.log"; return 1
}
start_provider() {  # start_provider NAME [PROVIDER FLAGS...] -> sets provider_pid
    local name=$1
    shift
    : > "$work/provider-$name.log"  # (see start_server)
    "$yafrid" provider --server "$url" --name "$name" --threads 1 --cache "$work/cache-$name" "$@" > "$work/provider-$name.log" 2>&1 &
    provider_pid=$!
    pids+=("$provider_pid")
}
wait_state() {  # wait_state ID WORD SECONDS
    for _ in $(seq 1 $(($3 * 10))); do
        "$yafrid" status "$1" --server "$url" "${client_tls[@]}" 2>/dev/null | grep -q "^$2 " && return 0
        sleep 0.1
    done
    "$yafrid" status "$1" --server "$url" "${client_tls[@]}"
    return 1
}
busy_provider_pid() {  # prints the pid of a provider that holds a lease, if any
    local name
    name=$(api /api/v1/providers 2>/dev/null | python3 -c '
import json, sys
busy = [p["name"] for p in json.load(sys.stdin)["providers"] if p["state"] == "busy"]
print(busy[0] if busy else "")' 2>/dev/null)
    [ -n "$name" ] || return 1
    [ "$name" = A ] && echo "$pa" && return 0
    [ "$name" = B ] && echo "$pb" && return 0
    return 1
}

# kill_busy_provider: freezes both providers (SIGSTOP) so that none can finish its unit while we
# look, kills -9 one that holds a lease, lets the other go on, and prints the killed pid. Without
# the freeze a fast machine finishes a small project between two looks. (The freezes lengthen
# the survivor's units in wall time, not in CPU time, which is what the simulator's replay in
# section 4 learns their costs from.)
kill_busy_provider() {
    local v
    kill -STOP "$pa" "$pb" 2>/dev/null
    if v=$(busy_provider_pid); then
        kill -9 "$v"
        kill -CONT "$pa" "$pb" 2>/dev/null
        echo "$v"
        return 0
    fi
    kill -CONT "$pa" "$pb" 2>/dev/null
    return 1
}

# The reference: the engine alone.
"$yafrid" render "$cornell" --direct --exr "$work/direct.exr" -q "${settings[@]}" --threads 1 || exit 1

# 1. A grid render equals the direct render bit for bit.
start_server "$work/data1" 0 || exit 1
start_provider A; pa=$provider_pid
start_provider B; pb=$provider_pid
id=$("$yafrid" submit "$cornell" --server "$url" "${settings[@]}")
check submit_prints_a_project_id test -n "$id"
check project_completes wait_state "$id" "done" 120
"$yafrid" fetch "$id" -o "$work/grid.exr" --server "$url" > /dev/null
check grid_image_equals_direct_render "$yafrid" compare "$work/grid.exr" "$work/direct.exr"
check status_prints_state_word_and_progress bash -c "'$yafrid' status '$id' --server '$url' | grep -Eq '^done \[#+\] 16/16 work units'"
check providers_lists_both bash -c "'$yafrid' providers --server '$url' | grep -c idle | grep -q 2"
check system_counts_providers_and_projects bash -c "'$yafrid' system --server '$url' | grep -q '2 online (0 busy, 2 idle)' && '$yafrid' system --server '$url' | grep -q '1 done'"
check status_units_lists_each_tile bash -c "'$yafrid' status '$id' --units --server '$url' | grep -c ' done ' | grep -q 16"

# 2. kill -9 a provider in the middle of a tile: the project still completes, same image.
id=$("$yafrid" submit "$cornell" --server "$url" "${settings[@]}")
victim=""
end=$((SECONDS + 60))  # by the clock, not a count of looks: a loaded machine looks slowly
while [ $SECONDS -lt $end ]; do victim=$(kill_busy_provider) && break; sleep 0.02; done
[ -n "$victim" ] && echo "killed provider pid $victim mid-tile"
check a_provider_was_killed_mid_tile test -n "$victim"
check project_completes_after_provider_kill wait_state "$id" "done" 180
"$yafrid" fetch "$id" -o "$work/grid2.exr" --server "$url" > /dev/null
check image_after_provider_kill_equals_direct "$yafrid" compare "$work/grid2.exr" "$work/direct.exr"
kill -9 "$pa" "$pb" "$server_pid" 2>/dev/null
wait 2>/dev/null

# 3. kill -9 the server mid-project and start it again on the same data folder and port.
start_server "$work/data3" 0 --validate-first 0 || exit 1  # counts every extra render
port=${url##*:}
start_provider A; pa=$provider_pid
start_provider B; pb=$provider_pid
id=$("$yafrid" submit "$cornell" --server "$url" "${settings[@]}")
for _ in $(seq 1 300); do
    done_units=$(api "/api/v1/projects/$id" | sed -n 's/.*"units_done":\([0-9]*\).*/\1/p')
    [ "${done_units:-0}" -ge 4 ] && break
    sleep 0.05
done
# The units done at this moment, with their attempts: none of them may be rendered again.
done_before=$(api "/api/v1/projects/$id/units" | python3 -c '
import json, sys
print(json.dumps({str(u["id"]): u["attempts"] for u in json.load(sys.stdin)["units"] if u["state"] == "done"}))')
kill -9 "$server_pid"
wait "$server_pid" 2>/dev/null
echo "killed the server with $done_units units done"
sleep 1
start_server "$work/data3" "$port" --validate-first 0 || exit 1
after=$(api "/api/v1/projects/$id" | sed -n 's/.*"units_done":\([0-9]*\).*/\1/p')
check finished_tiles_survive_the_server_kill test "${after:-0}" -ge "${done_units:-1}"
check project_completes_after_server_restart wait_state "$id" "done" 180
"$yafrid" fetch "$id" -o "$work/grid3.exr" --server "$url" > /dev/null
check image_after_server_restart_equals_direct "$yafrid" compare "$work/grid3.exr" "$work/direct.exr"
# No tile finished before the kill was rendered again (a slow machine may lose and re-lease
# others: those are not what this checks).
again=$(api "/api/v1/projects/$id/units" | python3 -c '
import json, sys
before = json.loads(sys.argv[1])
now = {str(u["id"]): u["attempts"] for u in json.load(sys.stdin)["units"]}
print(sum(1 for k, a in before.items() if now.get(k) != a), "of", len(before))' "$done_before")
echo "finished before the kill and rendered again: $again"
check no_finished_tile_rendered_again grep -Eq '^0 of [1-9]' <<<"$again"

kill -9 "$pa" "$pb" "$server_pid" 2>/dev/null
wait 2>/dev/null

# 4. MAgArRO: a provider runs the analysis unit, agents win the tasks in auctions; kill -9 an
# agent while it renders: its lease expires, it leaves the blackboard, its awards are auctioned
# again, and the project completes. Level none keeps the image bit-identical to the direct render.
start_server "$work/data4" 0 --validate-first 0 || exit 1  # every task by auction
start_provider A; pa=$provider_pid
start_provider B; pb=$provider_pid
id=$("$yafrid" submit "$cornell" --server "$url" "${settings[@]}" --partition magarro --optimization none)
victim=""
end=$((SECONDS + 60))
while [ $SECONDS -lt $end ]; do
    if api "/api/v1/projects/$id/units" | grep -q '"kind":"render"'; then
        victim=$(kill_busy_provider) && break
    fi
    sleep 0.02
done
[ -n "$victim" ] && echo "killed agent pid $victim while it rendered an auctioned task"
check an_agent_was_killed_mid_task test -n "$victim"
check magarro_project_completes_after_agent_kill wait_state "$id" "done" 180
units_json=$(api "/api/v1/projects/$id/units")
check magarro_ran_an_analysis_unit grep -q '"kind":"analysis"' <<<"$units_json"
check magarro_tasks_were_auctioned grep -q '"scheduling":"auction"' <<<"$units_json"
"$yafrid" fetch "$id" -o "$work/grid4.exr" --server "$url" > /dev/null
check magarro_image_after_agent_kill_equals_direct "$yafrid" compare "$work/grid4.exr" "$work/direct.exr"
# The simulator replays this project (the killed agent's lost task included) on 1 and 2 providers.
# The second simulated provider pays the scene setup measured in this run, which on a loaded
# machine can be seconds, as long as half the render (CI once measured 4.5 s on one provider and
# 5.4 s on two): that is the simulator modelling this run's machine, not the schedule this
# checks, so the setup is left out here.
sim=$("$yafrid" simulate --server "$url" --project "$id" --providers 1,2 --setup-ms 0 --json)
sim1=$(grep -o '"simulated_s":[0-9.e+-]*' <<<"$sim" | sed -n 1p | cut -d: -f2)
sim2=$(grep -o '"simulated_s":[0-9.e+-]*' <<<"$sim" | sed -n 2p | cut -d: -f2)
echo "simulated: 1 provider ${sim1:-?} s, 2 providers ${sim2:-?} s (measured: $("$yafrid" simulate --server "$url" --project "$id" --providers 1 | grep -o 'per-unit overhead.*'))"
check simulate_replays_the_project_faster_on_two_providers awk -v a="${sim1:-0}" -v b="${sim2:-0}" 'BEGIN {exit !(b > 0 && a > 1.5 * b)}'
"$yafrid" fetch "$id" --analysis -o "$work/analysis.png" --server "$url" > /dev/null
check magarro_analysis_picture_is_a_png bash -c "head -c 4 '$work/analysis.png' | grep -q PNG"
# A quote: the surviving agent runs the analysis unit, every level is predicted, nothing rendered.
quote=$(timeout 120 "$yafrid" submit "$cornell" --server "$url" "${settings[@]}" --light-samples 4 --quote 2>/dev/null)
echo "$quote"
check submit_quote_predicts_every_level bash -c "grep -Eq '^none +[0-9.]+ +[0-9.]+ +[0-9]+$' <<<'$quote' && grep -Eq '^very-big +[0-9.]+ +[0-9.]+ +[0-9]+$' <<<'$quote'"
qid=$(sed -n 1p <<<"$quote")
check quoted_project_renders_nothing bash -c "'$yafrid' status '$qid' --server '$url' | grep -q '^quoted .* 1/1 work units'"

kill -9 "$pa" "$pb" "$server_pid" 2>/dev/null
wait 2>/dev/null

# 5. An agent with its own rule base tunes the tasks it renders that have a blend band: these
# rules always choose the fewest light samples (VS: one of the user's 4), where the shipped ones
# keep more for some tasks. The server's Analyst gets its own rule base too, one that keeps all
# light samples in the simplest task and VS in the most complex, so that the plan always has tasks
# whose parameters differ from a neighbour's (with the shipped rules a frame whose costliest zone
# is also its smallest gets one parameter set everywhere, and no bands, in about 1 run in 100).
rules=$(dirname "$0")/../../rules/pathtracing.fll
sed 's/LightSamples is [A-Z]*/LightSamples is VS/g' "$rules" > "$work/frugal.fll"
sed '/^  rule:/d' "$rules" > "$work/analyst.fll"
cat >> "$work/analyst.fll" <<'FLL'
  rule: if Complexity is VS or Complexity is S or Complexity is N then LightSamples is VB and RecursionLevel is VB
  rule: if Complexity is B or Complexity is VB then LightSamples is VS and RecursionLevel is VB
FLL
start_server "$work/data5" 0 --rules "$work/analyst.fll" || exit 1
start_provider F --rules "$work/frugal.fll"; pa=$provider_pid
id=$("$yafrid" submit "$cornell" --server "$url" "${settings[@]}" --light-samples 4 --partition magarro --optimization very-big)
check magarro_project_with_own_rules_completes wait_state "$id" "done" 120
units_json=$(api "/api/v1/projects/$id/units")
# Tasks with a blend band, and of them those the agent rendered with 1 light sample.
read -r banded halved < <(python3 -c '
import json, sys
units = [u for u in json.load(sys.stdin)["units"]
         if ((u["params"].get("tuning") or {}).get("band") or 0) > 0]
print(len(units), sum(1 for u in units if (u["used"] or {}).get("light_samples") == 1))
' <<<"$units_json")
echo "$halved of $banded tasks with a blend band rendered with 1 light sample"
check agent_tuned_every_banded_task_with_its_own_rules test "$banded" -gt 0 -a "$halved" -eq "$banded"
printf 'Engine: broken\nInputVariable: Complexity\n  range: 0 1\nRuleBlock:\n  rule: if Complexity is Nope then LightSamples is X\n' > "$work/bad.fll"
"$yafrid" provider --server "$url" --rules "$work/bad.fll" > "$work/bad-rules.log" 2>&1
check bad_rule_file_is_refused_with_fuzzylites_message bash -c "test $? -eq 2 && grep -q 'bad.fll.*Nope' '$work/bad-rules.log'"
"$yafrid" server --listen 127.0.0.1:0 --data "$work/data6" --rules "$work/bad.fll" > "$work/bad-server-rules.log" 2>&1
check server_refuses_a_bad_analyst_rule_base bash -c "test $? -eq 2 && grep -q 'rules.*bad.fll.*Nope' '$work/bad-server-rules.log'"

kill -9 "$pa" "$server_pid" 2>/dev/null
wait "$pa" "$server_pid" 2>/dev/null

# 6. Exact validation: two honest providers and a liar
# (black tiles, one value one ulp off, or another unit's tile). The first 8 units of a new
# provider are each checked against another provider's copy, so a provider that lies within its
# first 8 units is caught on the first unit it lies on (the swap liar is honest on its first tile
# of each size, three here): it is blocklisted, what it rendered alone is rendered again, and the
# image is still the direct render, bit for bit.
for mode in black ulp swap; do
    start_server "$work/data-lie-$mode" 0 --validate-first 8 || exit 1
    start_provider A; la=$provider_pid
    start_provider B; lb=$provider_pid
    start_provider "L$mode" --lie "$mode"; ll=$provider_pid
    id=$("$yafrid" submit "$cornell" --server "$url" "${settings[@]}")
    check "validation_${mode}_liar_project_completes" wait_state "$id" "done" 120
    "$yafrid" fetch "$id" -o "$work/lie-$mode.exr" --server "$url" > /dev/null
    check "validation_${mode}_liar_image_equals_direct" "$yafrid" compare "$work/lie-$mode.exr" "$work/direct.exr"
    check "validation_${mode}_liar_is_blocklisted" bash -c "'$yafrid' providers --server '$url' | grep -Eq '^prov-[0-9a-f]+ +blocked .* L$mode\$'"
    check "validation_${mode}_disagreement_is_counted" bash -c "'$yafrid' system --server '$url' | grep -Eq 'validation: [0-9]+ work units checked, [1-9][0-9]* disagreements'"
    if [ "$mode" = black ]; then
        # An administrator clears the block (on the data folder, while the server runs).
        # (The liar registered a new machine after each block: the first is unblocked.)
        liar=$("$yafrid" providers --server "$url" | awk -v name="L$mode" '$NF == name {print $1; exit}')
        check admin_unblocks_the_liar bash -c "'$yafrid' admin unblock-provider '$liar' --data '$work/data-lie-$mode' | grep -q 'unblocked'"
        check the_unblocked_liar_is_listed_again bash -c "! '$yafrid' providers --server '$url' | grep -Eq '^$liar +blocked'"
        check unblocking_twice_is_refused bash -c "! '$yafrid' admin unblock-provider '$liar' --data '$work/data-lie-$mode' 2>&1 | grep -q unblocked"
    fi
    kill -9 "$la" "$lb" "$ll" "$server_pid" 2>/dev/null
    wait "$la" "$lb" "$ll" "$server_pid" 2>/dev/null
done

# 6b. A liar on photon maps (well formed, twice the flux). A frame's map is always checked
# against another provider's copy, since every tile of the frame is made with it. The three
# providers wait for work before the project of three frames comes, so each takes one of its
# three photon units (the tiles wait for their maps): the liar makes one map, is caught on it,
# and every frame is the direct render, bit for bit.
mg=$examples/mirror-glass/mirror-glass.glb
mg_settings=(--width 64 --height 48 --spp 4 --max-depth 4 --workunit 16 --photons 20000)
for f in 0 2; do
    "$yafrid" render "$mg" --direct --exr "$work/mg-direct-$f.exr" -q "${mg_settings[@]}" --frame "$f" --threads 1 || exit 1
done
start_server "$work/data-lie-photons" 0 --validate-first 8 || exit 1
start_provider A; la=$provider_pid
start_provider B; lb=$provider_pid
start_provider Lphotons --lie photons; ll=$provider_pid
for _ in $(seq 1 100); do
    [ "$("$yafrid" providers --server "$url" 2>/dev/null | grep -c idle)" -eq 3 ] && break
    sleep 0.1
done
sleep 0.5  # their long polls are parked
id=$("$yafrid" submit "$mg" --server "$url" "${mg_settings[@]}" --frames 0-2)
check validation_photon_liar_project_completes wait_state "$id" "done" 120
for f in 0 2; do
    "$yafrid" fetch "$id" -o "$work/lie-photons-$f.exr" --frame "$f" --server "$url" > /dev/null
    check "validation_photon_liar_frame_${f}_equals_direct" "$yafrid" compare "$work/lie-photons-$f.exr" "$work/mg-direct-$f.exr"
done
check validation_photon_liar_is_blocklisted bash -c "'$yafrid' providers --server '$url' | grep -Eq '^prov-[0-9a-f]+ +blocked .* Lphotons\$'"
units_json=$(api "/api/v1/projects/$id/units")
photon_units=$(python3 -c '
import json, sys
print(sum(1 for u in json.load(sys.stdin)["units"] if u["kind"] == "photons" and u["state"] == "done"))
' <<<"$units_json")
check one_photon_unit_per_frame test "$photon_units" -eq 3
kill -9 "$la" "$lb" "$ll" "$server_pid" 2>/dev/null
wait "$la" "$lb" "$ll" "$server_pid" 2>/dev/null

# 7. Accounts through the CLI: an administrator makes a client on the data folder; the client signs
# in (its token kept 0600), sees only its own projects, may not list provider machines, and
# signs out; nobody without a token gets in.
start_server "$work/data5" 0 || exit 1
data=$work/data5
printf 'correct horse\n' | "$yafrid" admin create-user ana --role client --data "$data" > /dev/null
check admin_lists_the_new_client bash -c "'$yafrid' admin users --data '$data' | grep -Eq 'client +active +ana'"
as_ana() { env -u YAFRID_TOKEN_FILE XDG_CONFIG_HOME="$work/config" "$@"; }
printf 'wrong horse\n' | as_ana "$yafrid" login --server "$url" --user ana > "$work/login.log" 2>&1
check a_wrong_password_is_refused bash -c "test $? -ne 0 && grep -q 'wrong user name or password' '$work/login.log'"
# (CI once saw this sign-in and all after it fail: what the command said instead.)
grep -q 'wrong user name or password' "$work/login.log" || sed 's/^/    login: /' "$work/login.log"
printf 'correct horse\n' | as_ana "$yafrid" login --server "$url" --user ana > "$work/login.log" 2>&1
check login_keeps_the_token_for_its_owner_only bash -c "grep -q 'signed in to .* as ana (client)' '$work/login.log' && test \"\$(stat -c %a '$work/config/yafrid/credentials.json')\" = 600"
n_before=$(as_ana "$yafrid" projects --server "$url" | wc -l)
check a_client_sees_none_of_the_others_projects test "$n_before" -eq 1
as_ana "$yafrid" submit "$cornell" --server "$url" --width 8 --height 8 --spp 1 > /dev/null
check a_client_sees_its_own_project test "$(as_ana "$yafrid" projects --server "$url" | wc -l)" -eq 2
as_ana "$yafrid" providers --server "$url" > "$work/providers.log" 2>&1
check a_client_may_not_list_provider_machines bash -c "test $? -ne 0 && grep -q \"not for the role 'client'\" '$work/providers.log'"
group=$(as_ana "$yafrid" group create studio --server "$url")
as_ana "$yafrid" group list --server "$url" > "$work/groups.log"
check a_client_creates_a_render_group grep -q "^$group  studio" "$work/groups.log"
as_ana "$yafrid" submit "$cornell" --server "$url" --width 8 --height 8 --spp 1 --group "$group" > /dev/null
check a_client_submits_to_its_group test "$(as_ana "$yafrid" projects --server "$url" | wc -l)" -eq 3
as_ana "$yafrid" submit "$cornell" --server "$url" --width 8 --height 8 --spp 1 --group grp-none > "$work/nogroup.log" 2>&1
check an_unknown_group_is_refused bash -c "test $? -ne 0 && grep -q \"group: no group 'grp-none'\" '$work/nogroup.log'"
as_ana "$yafrid" logout --server "$url" > /dev/null
as_ana "$yafrid" projects --server "$url" > "$work/after-logout.log" 2>&1
check after_logout_no_token_is_left bash -c "test $? -ne 0 && grep -q 'no API token for' '$work/after-logout.log'"
as_ana "$yafrid" provider --server "$url" > "$work/anonymous-provider.log" 2>&1
check a_provider_without_a_token_is_refused bash -c "test $? -ne 0 && grep -q 'provider account' '$work/anonymous-provider.log'"

kill -9 "$server_pid" 2>/dev/null
wait "$server_pid" 2>/dev/null

# 8. HTTPS: the server has a certificate of its own certificate authority; providers and the CLI
# trust it through --ca-file, and the image is still the direct render's. Without the file they
# refuse the server; plain HTTP on an address other than loopback is refused at both ends.
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 -subj /CN=localhost \
    -addext subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout "$work/key.pem" -out "$work/cert.pem" 2> /dev/null
start_server "$work/data8" 0 --tls-cert "$work/cert.pem" --tls-key "$work/key.pem" || exit 1
check server_announces_https bash -c "test '${url%%:*}' = https"
client_tls=(--ca-file "$work/cert.pem")
start_provider A "${client_tls[@]}"; pa=$provider_pid
id=$("$yafrid" submit "$cornell" --server "$url" "${client_tls[@]}" "${settings[@]}")
check https_project_completes wait_state "$id" "done" 120
"$yafrid" fetch "$id" -o "$work/tls.exr" --server "$url" "${client_tls[@]}" > /dev/null
check https_image_equals_direct "$yafrid" compare "$work/tls.exr" "$work/direct.exr"
"$yafrid" projects --server "$url" > "$work/untrusted.log" 2>&1
check a_client_refuses_an_untrusted_certificate bash -c "test $? -ne 0 && grep -q 'not trusted.*--ca-file' '$work/untrusted.log'"
"$yafrid" projects --server "http://192.0.2.1:8080" > "$work/plain.log" 2>&1
check a_client_refuses_plain_http_to_another_machine bash -c "test $? -ne 0 && grep -q 'in the clear' '$work/plain.log'"
"$yafrid" server --listen 0.0.0.0:0 --data "$work/data8b" > "$work/plain-server.log" 2>&1
check a_server_refuses_plain_http_on_a_public_address bash -c "test $? -ne 0 && grep -q 'in the clear' '$work/plain-server.log'"
kill -9 "$pa" "$server_pid" 2>/dev/null
wait "$pa" "$server_pid" 2>/dev/null
client_tls=()

# 9. Group isolation: a client's group has one provider account as a member. Its machine IN
# renders the group's project alone (the image is the direct render's); OUT, a machine of a provider
# account outside the group, gets none of its units and may download none of its files. The project
# is partitioned by MAgArRO, so its tasks are auctioned: both machines are agents, only IN may bid.
# (No validation copies: with one member there is no second machine to make them, and a unit
# waiting for its copy goes back to the queue.)
start_server "$work/data9" 0 --validate-first 0 --validate-fraction 0 || exit 1
data=$work/data9
for u in ana:client pia:provider pat:provider; do
    "$yafrid" admin create-user "${u%%:*}" --role "${u##*:}" --no-password --data "$data" > /dev/null
    "$yafrid" admin create-token "${u%%:*}" --data "$data" -o "$work/${u%%:*}.token" > /dev/null
done
as() { local who=$1; shift; "$@" --server "$url" --token-file "$work/$who.token"; }
group=$(as ana "$yafrid" group create studio)
as ana "$yafrid" group invite "$group" pia > /dev/null
as pia "$yafrid" group join "$group" > /dev/null
start_provider IN --token-file "$work/pia.token"; pin=$provider_pid
start_provider OUT --token-file "$work/pat.token"; pout=$provider_pid
id=$(as ana "$yafrid" submit "$cornell" "${settings[@]}" --group "$group" --partition magarro --optimization none)
check group_project_completes bash -c "for _ in \$(seq 1 1200); do '$yafrid' status '$id' --server '$url' | grep -q '^done ' && exit 0; sleep 0.1; done; exit 1"
"$yafrid" fetch "$id" -o "$work/group.exr" --server "$url" > /dev/null
check group_image_equals_direct "$yafrid" compare "$work/group.exr" "$work/direct.exr"
in_id=$(api /api/v1/providers | python3 -c '
import json, sys
print("".join(p["id"] for p in json.load(sys.stdin)["providers"] if p["name"] == "IN"))')
units_json=$(api "/api/v1/projects/$id/units")
check group_tasks_were_auctioned grep -q '"scheduling":"auction"' <<<"$units_json"
units=$(grep -o '"provider_id":"[^"]*"' <<<"$units_json" | sort | uniq -c)
echo "group units by provider: $units"
check only_the_group_member_rendered bash -c "test -n '$in_id' && test \"\$(echo '$units' | grep -c .)\" -eq 1 && echo '$units' | grep -q '$in_id'"
# OUT's owner registers another machine and asks for the scene's file by its hash.
machine=$(curl -s -X POST -H "Authorization: Bearer $(cat "$work/pat.token")" -d '{"name":"probe"}' "$url/api/v1/providers")
probe_id=$(sed -n 's/.*"id":"\([^"]*\)".*/\1/p' <<<"$machine")
probe_token=$(sed -n 's/.*"token":"\([^"]*\)".*/\1/p' <<<"$machine")
scene_hash=$(sha256sum "$cornell" | cut -d' ' -f1)
status=$(curl -s -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $probe_token" -H "X-Provider-Id: $probe_id" "$url/api/v1/blobs/$scene_hash")
check an_outsider_downloads_none_of_the_groups_files test "$status" = 404
kill -9 "$pin" "$pout" "$server_pid" 2>/dev/null
wait "$pin" "$pout" "$server_pid" 2>/dev/null

# 10. Working hours: a provider whose hours are not now (a one-hour window two hours ahead of
# this machine's local time) takes no work; one without hours then renders the project.
start_server "$work/data10" 0 || exit 1
hour=$((10#$(date +%H)))
start_provider NIGHT --hours "$(((hour + 2) % 24))-$(((hour + 3) % 24))"; pnight=$provider_pid
id=$("$yafrid" submit "$cornell" --server "$url" --width 32 --height 32 --spp 2 --workunit 16)
for _ in $(seq 1 50); do grep -q "outside the working hours" "$work/provider-NIGHT.log" && break; sleep 0.1; done
sleep 2  # several of its gate checks (one a second): none may lease
leased=$(api "/api/v1/projects/$id/units" | grep -c '"attempts":[1-9]')
check outside_its_hours_a_provider_takes_no_work test "$leased" -eq 0
start_provider DAY; pday=$provider_pid
check the_project_completes_by_a_provider_in_its_hours wait_state "$id" "done" 60
kill -9 "$pnight" "$pday" "$server_pid" 2>/dev/null
wait "$pnight" "$pday" "$server_pid" 2>/dev/null

# 11. Open descriptors: under a hard limit of 300 the server takes 300 - 256 (its reserve for the
# database, the pool and logs) = 44 connections, says so at start, serves 44 connections held open
# at once and answers each one more with 503 instead of running out of descriptors.
: > "$work/server.log"
(ulimit -n 300 && exec "$yafrid" server --listen 127.0.0.1:0 --data "$work/data11" --max-connections 1000) > "$work/server.log" 2>&1 &
server_pid=$!
pids+=("$server_pid")
port=
for _ in $(seq 1 100); do
    port=$(grep -o 'http://127.0.0.1:[0-9]*' "$work/server.log" | head -1 | sed 's/.*://')
    [ -n "$port" ] && break
    sleep 0.05
done
check a_low_descriptor_limit_lowers_the_connection_cap grep -q 'at most 44 connections are taken instead of 1000' "$work/server.log"
# ask_on_a_new_connection: opens a connection (kept open, in fds, until the end of the section:
# so not in a subshell), asks for /health on it and sets $answer to the status line.
fds=()
ask_on_a_new_connection() {
    local fd
    answer=
    exec {fd}<>"/dev/tcp/127.0.0.1/$port" || return 1
    fds+=("$fd")
    printf 'GET /api/v1/health HTTP/1.1\r\nHost: x\r\n\r\n' >&"$fd"
    read -r -t 10 answer <&"$fd"
}
served=0
for _ in $(seq 1 44); do
    ask_on_a_new_connection && [[ $answer == "HTTP/1.1 200"* ]] && served=$((served + 1))
done
check the_capped_server_serves_44_connections_at_once test "$served" -eq 44
# 256 more, past the process's own limit: every one is told 503 (none waits on a failed accept).
refused=0
for _ in $(seq 1 256); do
    ask_on_a_new_connection && [[ $answer == "HTTP/1.1 503"* ]] && refused=$((refused + 1))
done
check connections_over_the_cap_are_answered_503 test "$refused" -eq 256
for fd in "${fds[@]}"; do exec {fd}>&-; done
# The closed connections free their places (the server sees them close a moment later).
check the_capped_server_serves_again bash -c "for _ in \$(seq 1 50); do curl -sf 'http://127.0.0.1:$port/api/v1/health' -o /dev/null && exit 0; sleep 0.1; done; exit 1"
kill -9 "$server_pid" 2>/dev/null
wait "$server_pid" 2>/dev/null

echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
