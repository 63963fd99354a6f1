#!/usr/bin/env bash
# End-to-end tests of the `yafrid` command line: real processes, real files.
# Usage: cli_test.sh YAFRID_BINARY EXAMPLES_DIR
set -u
yafrid=$1
examples=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
passed=0
failed=0

# expect NAME STATUS REGEX -- COMMAND...: runs COMMAND, checks exit status (0 or "nonzero") and
# that its combined output matches REGEX.
expect() {
    local name=$1 status=$2 regex=$3
    shift 4
    local out rc
    out=$("$@" 2>&1)
    rc=$?
    local ok=1
    if [ "$status" = 0 ] && [ $rc -ne 0 ]; then ok=0; fi
    if [ "$status" = nonzero ] && [ $rc -eq 0 ]; then ok=0; fi
    if ! grep -Eq -- "$regex" <<<"$out"; then ok=0; fi
    if [ $ok = 1 ]; then
        passed=$((passed + 1))
        echo "PASS $name"
    else
        failed=$((failed + 1))
        echo "FAIL $name (exit $rc), output:"
        while IFS= read -r l; do echo "    $l"; done <<<"$out"
    fi
}

cornell=$examples/cornell-box/cornell-box.gltf

expect renders_cornell_box_to_png_and_exr 0 'rendered 32x24 .* spp .*Mrays/s.* -> .*out.png, .*out.exr' -- \
    "$yafrid" render "$cornell" --direct -o "$work/out.png" --exr "$work/out.exr" --width 32 --height 24 --spp 2
if [ -s "$work/out.png" ] && [ -s "$work/out.exr" ] && [ "$(head -c 4 "$work/out.png" | tail -c 3)" = PNG ]; then
    passed=$((passed + 1)); echo "PASS output_files_exist"
else
    failed=$((failed + 1)); echo "FAIL output_files_exist"
fi

expect region_renders_only_the_region 0 'rendered 8x4 ' -- \
    "$yafrid" render "$cornell" --direct -o "$work/r.png" --width 32 --height 32 --spp 1 --region 4,4,12,8

expect missing_scene_is_an_error nonzero 'error: .*nope.gltf: no such scene file' -- \
    "$yafrid" render "$work/nope.gltf" --direct -o "$work/x.png"

printf '{"asset": {"version": "2.0"}, "meshes": [' > "$work/broken.gltf"
expect malformed_gltf_names_the_file nonzero 'error: .*broken.gltf' -- \
    "$yafrid" render "$work/broken.gltf" --direct -o "$work/x.png"

printf 'v 0 0 0\nv 1 0 0\nf 1 2 3\n' > "$work/bad.obj"
expect bad_obj_names_file_and_line nonzero 'bad.obj:3: ' -- \
    "$yafrid" render "$work/bad.obj" --direct -o "$work/x.png"

# An OBJ whose material library did not come with it renders with the default material and says
# so; --strict refuses it, on the grid before anything is uploaded.
printf 'mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n' > "$work/nomtl.obj"
expect missing_mtllib_is_a_warning 0 "warning: .*nomtl.obj:1: mtllib 'gone.mtl' not found" -- \
    "$yafrid" render "$work/nomtl.obj" --direct -o "$work/nomtl.png" --width 8 --height 8 --spp 1
expect missing_mtllib_under_strict_is_an_error nonzero "nomtl.obj:1: mtllib 'gone.mtl'.*not found" -- \
    "$yafrid" render "$work/nomtl.obj" --direct -o "$work/nomtl.png" --strict
expect strict_refuses_before_the_grid_starts nonzero "nomtl.obj:1: mtllib 'gone.mtl'.*not found" -- \
    "$yafrid" render "$work/nomtl.obj" -o "$work/nomtl.png" --strict --providers 1

# What a file holds that is not rendered is said (a warning naming it); the rest renders.
python3 - "$work/lines.gltf" <<'PY'
import base64, json, struct, sys
pos = struct.pack("<9f", -1, -1, 0, 1, -1, 0, 0, 1, 0)
doc = {"asset": {"version": "2.0"},
       "buffers": [{"byteLength": len(pos),
                    "uri": "data:application/octet-stream;base64," + base64.b64encode(pos).decode()}],
       "bufferViews": [{"buffer": 0, "byteLength": len(pos)}],
       "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                      "min": [-1, -1, 0], "max": [1, 1, 0]}],
       "meshes": [{"name": "wire", "primitives": [{"attributes": {"POSITION": 0}},
                                                  {"attributes": {"POSITION": 0}, "mode": 1}]}],
       "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0}
open(sys.argv[1], "w").write(json.dumps(doc))
PY
expect skipped_lines_are_a_warning 0 "warning: .*lines.gltf: meshes\[0\]\.primitives\[1\] \(mesh 'wire.primitives\[1\]'\): LINES skipped" -- \
    "$yafrid" render "$work/lines.gltf" --direct -o "$work/lines.png" --width 8 --height 8 --spp 1
# glTF 1.0 is refused saying so.
printf '{"asset": {"version": "1.0"}, "meshes": {}}' > "$work/old.gltf"
expect gltf_one_is_refused nonzero "old.gltf: asset.version: glTF 1.0 is not supported" -- \
    "$yafrid" render "$work/old.gltf" --direct -o "$work/x.png"

printf 'solid nothing\n' > "$work/scene.stl"
expect unsupported_format_is_named nonzero "unsupported scene format '.stl'" -- \
    "$yafrid" render "$work/scene.stl" --direct -o "$work/x.png"

expect region_outside_the_frame_is_refused nonzero 'region 0,0,40,8 lies outside the 32x32 frame' -- \
    "$yafrid" render "$cornell" --direct -o "$work/x.png" --width 32 --height 32 --region 0,0,40,8

expect malformed_region_is_refused nonzero 'region .*four integers' -- \
    "$yafrid" render "$cornell" --direct -o "$work/x.png" --region 1,2,3

expect unknown_camera_is_refused_listing_the_cameras nonzero "no camera 'side' \\(cameras: #0 " -- \
    "$yafrid" render "$cornell" --direct -o "$work/x.png" --camera side
expect camera_by_index_renders 0 'rendered 8x8 ' -- \
    "$yafrid" render "$cornell" --direct -o "$work/cam0.exr" --camera '#0' --width 8 --height 8 --spp 1
expect a_view_renders_a_scene_from_anywhere 0 'rendered 8x8 ' -- \
    "$yafrid" render "$cornell" --direct -o "$work/view.exr" --width 8 --height 8 --spp 1 \
    --look-from 0.278,0.5,-1.2 --look-at 0.278,0.273,0.28 --fov 50
expect a_view_needs_both_points nonzero '\-\-look-from and \-\-look-at go together' -- \
    "$yafrid" render "$cornell" --direct -o "$work/x.png" --look-from 0,0,1
expect a_malformed_point_is_named nonzero "\-\-look-at '1,2': expected X,Y,Z" -- \
    "$yafrid" render "$cornell" --direct -o "$work/x.png" --look-from 0,0,1 --look-at 1,2

expect no_output_is_refused nonzero 'give an output' -- "$yafrid" render "$cornell" --direct

expect missing_output_folders_are_created 0 'rendered 8x8 .* -> .*no/such/dir/x.png' -- \
    "$yafrid" render "$cornell" --direct -o "$work/no/such/dir/x.png" --width 8 --height 8 --spp 1

expect local_grid_renders_with_providers 0 'rendered 32x24 at 2 spp on 2 provider\(s\) .* 4 work units' -- \
    "$yafrid" render "$cornell" -o "$work/grid.png" --exr "$work/grid.exr" --width 32 --height 24 --spp 2 \
    --providers 2 --workunit 16 --overlap 2
expect local_grid_equals_direct_render 0 'identical' -- "$yafrid" compare "$work/grid.exr" "$work/out.exr"
# Tiles without a band hand in edge sums (tracing only their own pixels), off the renderer's
# 16-pixel grid too; or trace the ring around them: the direct render's pixels either way.
expect local_grid_with_edge_sums_renders 0 'rendered 32x24 at 2 spp on 2 provider\(s\) .* 12 work units' -- \
    "$yafrid" render "$cornell" -o "$work/sums.png" --exr "$work/sums.exr" --width 32 --height 24 \
    --spp 2 --providers 2 --workunit 9
expect local_grid_with_edge_sums_equals_direct_render 0 'identical' -- \
    "$yafrid" compare "$work/sums.exr" "$work/out.exr"
expect local_grid_tracing_the_ring_renders 0 'rendered 32x24' -- \
    "$yafrid" render "$cornell" -o "$work/ring.png" --exr "$work/ring.exr" --width 32 --height 24 \
    --spp 2 --providers 2 --workunit 9 --tile-edges ring
expect local_grid_tracing_the_ring_equals_direct_render 0 'identical' -- \
    "$yafrid" compare "$work/ring.exr" "$work/out.exr"
expect tile_edges_that_are_not_a_way_are_refused nonzero 'tile-edges: both not in' -- \
    "$yafrid" render "$cornell" -o "$work/x.png" --tile-edges both
expect the_server_refuses_a_database_it_does_not_speak nonzero "the scheme 'mysql' is not one" -- \
    "$yafrid" server --listen 127.0.0.1:0 --data "$work/mysql-data" --db mysql://root@localhost/x
# The importance-sampled pixel filter: other pixels than the splatted ones, the same on the grid.
"$yafrid" render "$cornell" --direct --exr "$work/fis.exr" --width 32 --height 24 --spp 2 -q \
    --pixel-filter importance
expect the_pixel_filters_differ nonzero 'differ' -- "$yafrid" compare "$work/fis.exr" "$work/out.exr"
expect local_grid_with_the_importance_filter_renders 0 'rendered 32x24' -- \
    "$yafrid" render "$cornell" -o "$work/fis-grid.png" --exr "$work/fis-grid.exr" --width 32 \
    --height 24 --spp 2 --providers 2 --workunit 16 --overlap 2 --pixel-filter importance
expect local_grid_with_the_importance_filter_equals_direct_render 0 'identical' -- \
    "$yafrid" compare "$work/fis-grid.exr" "$work/fis.exr"
expect a_pixel_filter_that_is_not_one_is_refused nonzero 'pixel-filter' -- \
    "$yafrid" render "$cornell" --direct -o "$work/x.png" --pixel-filter gaussian
expect a_pixel_filters_number_is_refused nonzero 'pixel-filter: 1 not in' -- \
    "$yafrid" render "$cornell" --direct -o "$work/x.png" --pixel-filter 1
expect simulate_refuses_a_pixel_filter_that_is_not_one nonzero 'pixel-filter: box not in' -- \
    "$yafrid" simulate --trace "$work/none.json" --pixel-filter box
expect a_view_renders_on_the_grid 0 'rendered 8x8 at 1 spp on 1 provider' -- \
    "$yafrid" render "$cornell" -o "$work/view-grid.exr" --width 8 --height 8 --spp 1 --providers 1 \
    --workunit 8 --look-from 0.278,0.5,-1.2 --look-at 0.278,0.273,0.28 --fov 50
expect a_view_on_the_grid_equals_the_direct_render 0 'identical' -- \
    "$yafrid" compare "$work/view-grid.exr" "$work/view.exr"

# Outputs are checked before anything is rendered: missing folders are made, an unwritable place
# is refused at once (no provider is started: the error comes before the progress bar).
expect grid_animation_creates_missing_output_folders 0 'rendered 16x12 .* -> .*new/sub/f-0000.png, .*new/sub/f-0001.png' -- \
    "$yafrid" render "$cornell" -o "$work/new/sub/f.png" --frames 0-1 --width 16 --height 12 --spp 1 --providers 1
touch "$work/a-file"
expect grid_refuses_an_unwritable_output_before_rendering nonzero 'a-file/f-0000.png: cannot create the folder' -- \
    "$yafrid" render "$cornell" -o "$work/a-file/f.png" --frames 0-3 --width 16 --height 12 --spp 1 --providers 1
expect direct_refuses_an_unwritable_output_before_rendering nonzero 'a-file/x.exr: cannot create the folder' -- \
    "$yafrid" render "$cornell" --direct -o "$work/ok.png" --exr "$work/a-file/x.exr" --width 16 --height 12 --spp 1
if [ ! -e "$work/ok.png" ]; then
    passed=$((passed + 1)); echo "PASS direct_wrote_nothing_when_one_output_is_unwritable"
else
    failed=$((failed + 1)); echo "FAIL direct_wrote_nothing_when_one_output_is_unwritable"
fi
expect grid_refuses_a_bad_scene_with_its_message nonzero 'bad.obj:3: ' -- \
    "$yafrid" render "$work/bad.obj" -o "$work/x.png" --providers 1

expect bad_frames_flag_is_named nonzero "\-\-frames 'x-y'" -- \
    "$yafrid" render "$cornell" -o "$work/x.png" --frames x-y

mg=$examples/mirror-glass/mirror-glass.glb
small=(--width 64 --height 48 --spp 4 --max-depth 4 --light-samples 2)
"$yafrid" render "$mg" --direct --exr "$work/mg-direct.exr" -q "${small[@]}"
expect magarro_predicts_cost_and_reports_its_error 0 'predicted [0-9.]+ CPU s, measured [0-9.]+ CPU s \(error [-+][0-9.]+ %\).*; analysis [0-9.]+ CPU s \([0-9.]+ % of the render\)' -- \
    "$yafrid" render "$mg" -o "$work/mg-p.png" --partition magarro "${small[@]}"
expect magarro_renders_on_the_grid 0 'rendered 64x48 .* work units' -- \
    "$yafrid" render "$mg" --exr "$work/mg-none.exr" --partition magarro --optimization none "${small[@]}"
expect magarro_level_none_equals_direct_render 0 'identical' -- \
    "$yafrid" compare "$work/mg-none.exr" "$work/mg-direct.exr"
expect magarro_very_big_renders 0 'rendered 64x48' -- \
    "$yafrid" render "$mg" --exr "$work/mg-vb.exr" --workunit auto --optimization very-big "${small[@]}"
# The deadline mode: the Analyst chooses a level and the samples for the time given (whether the
# run meets it depends on the machine's load: bench/deadline_bench.sh measures that).
expect magarro_deadline_plans_a_level_and_samples 0 'deadline 4\.0 s after submission: level [a-z-]+ at [0-9]+ spp \(asked: none, 4 spp\); predicted finish [0-9.]+ s' -- \
    "$yafrid" render "$mg" -o "$work/mg-deadline.png" --deadline 4s "${small[@]}"
expect deadline_is_a_duration nonzero "\-\-deadline: expected seconds or a duration such as 90s, 5m or 1h30m, got '5 minutes'" -- \
    "$yafrid" render "$mg" -o "$work/x.png" --deadline '5 minutes'
expect compare_prints_the_relative_error nonzero 'PSNR [0-9.]+ dB; relMSE [0-9.e+-]+' -- \
    "$yafrid" compare "$work/mg-vb.exr" "$work/mg-direct.exr"
expect compare_refuses_a_negative_worst_count nonzero '\-\-worst: Value -1 not in range 0 to 1000' -- \
    "$yafrid" compare "$work/mg-vb.exr" "$work/mg-direct.exr" --worst -1
# The pixels that make most of the error, largest first (they add up to at most 100 %).
worst=$("$yafrid" compare "$work/mg-vb.exr" "$work/mg-direct.exr" --worst 3 2>&1 || true)
if [ "$(grep -cE '^  pixel [0-9]+,[0-9]+: [0-9.]+ % of the relMSE; A \(' <<<"$worst")" = 3 ] &&
    grep -E '^  pixel' <<<"$worst" | sed 's/.*: \([0-9.]*\) %.*/\1/' |
    awk 'NR > 1 && $1 > last {bad = 1} {last = $1; sum += $1} END {exit bad || sum > 100.05}'; then
    passed=$((passed + 1)); echo "PASS compare_lists_the_worst_pixels"
else
    failed=$((failed + 1)); echo "FAIL compare_lists_the_worst_pixels, output:"; echo "$worst"
fi
# Caustics from a photon map: every provider builds the same map, so the grid's tiles are the
# direct render's pixels.
expect photons_render_directly 0 'caustic photons kept of 20000 shot' -- \
    "$yafrid" render "$mg" --direct --exr "$work/mg-photons-direct.exr" --photons 20000 "${small[@]}"
expect photons_on_the_grid 0 'rendered 64x48' -- \
    "$yafrid" render "$mg" --exr "$work/mg-photons.exr" --photons 20000 --workunit 16 "${small[@]}"
expect photons_on_the_grid_equal_the_direct_render 0 'identical' -- \
    "$yafrid" compare "$work/mg-photons.exr" "$work/mg-photons-direct.exr"
expect photons_with_magarro_level_none 0 'rendered 64x48' -- \
    "$yafrid" render "$mg" --exr "$work/mg-photons-magarro.exr" --photons 20000 --partition magarro --optimization none "${small[@]}"
expect photons_with_magarro_level_none_equal_the_direct_render 0 'identical' -- \
    "$yafrid" compare "$work/mg-photons-magarro.exr" "$work/mg-photons-direct.exr"
expect photons_out_of_range_are_refused nonzero 'photons' -- \
    "$yafrid" render "$mg" -o "$work/x.png" --photons -5
expect optimization_needs_magarro nonzero 'needs --partition magarro' -- \
    "$yafrid" render "$mg" -o "$work/x.png" --optimization big
expect unknown_partition_is_refused nonzero "partition 'quad': uniform or magarro" -- \
    "$yafrid" render "$mg" -o "$work/x.png" --partition quad
expect unknown_optimization_level_is_refused nonzero '\-\-optimization' -- \
    "$yafrid" render "$mg" -o "$work/x.png" --partition magarro --optimization huge

echo '{"project": {"settings": {}}, "units": {"units": []}, "providers": {"providers": []}}' > "$work/empty-trace.json"
expect simulate_refuses_a_trace_without_finished_units nonzero 'no finished render unit' -- \
    "$yafrid" simulate --trace "$work/empty-trace.json"
echo '{"project": ' > "$work/broken-trace.json"
expect simulate_names_the_malformed_trace_file nonzero 'broken-trace.json: malformed JSON' -- \
    "$yafrid" simulate --trace "$work/broken-trace.json"
expect simulate_needs_a_trace_or_a_project nonzero 'give --trace FILE' -- "$yafrid" simulate
# A trace of one finished unit: deadline fractions that are not positive finite numbers are
# refused, naming the flag, and an endless one names the time.
cat > "$work/one-unit-trace.json" <<'JSON'
{"project": {"settings": {"width": 16, "height": 16, "workunit": 16, "spp": 4}},
 "units": {"units": [{"id": 1, "kind": "render", "state": "done", "frame": 0,
   "core": [0, 0, 16, 16], "region": [0, 0, 16, 16], "render_seconds": 1.0,
   "provider_id": "p", "leased_ms": 1000, "finished_ms": 2100}]},
 "providers": {"providers": [{"id": "p", "speed": 1.0}]}}
JSON
expect simulate_plays_a_deadline 0 'simulated / deadline' -- \
    "$yafrid" simulate --trace "$work/one-unit-trace.json" --deadline-fractions 0.5,2
for bad in 0,1 -1 nan abc; do
    expect "simulate_refuses_deadline_fractions_$bad" nonzero "deadline-fractions" -- \
        "$yafrid" simulate --trace "$work/one-unit-trace.json" --deadline-fractions "$bad"
done
expect simulate_refuses_an_endless_deadline nonzero 'inf s is not a positive time' -- \
    "$yafrid" simulate --trace "$work/one-unit-trace.json" --deadline-fractions inf

# An installed binary finds its rule base under PREFIX/share/yafrid, not in the source tree.
build=$(dirname "$yafrid")
if cmake --install "$build" --prefix "$work/prefix" > "$work/install.log" 2>&1; then
    expect installed_binary_plans_with_its_shipped_rules 0 'rendered 32x24 .* work units' -- \
        "$work/prefix/bin/yafrid" render "$cornell" -o "$work/installed.png" --width 32 --height 24 \
        --spp 1 --providers 1 --partition magarro --optimization normal
    rm -r "$work/prefix/share/yafrid"
    expect installed_binary_without_rules_says_where_it_looked nonzero 'prefix/share/yafrid/rules/pathtracing.fll.*YAFRID_RULES' -- \
        "$work/prefix/bin/yafrid" render "$cornell" -o "$work/installed.png" --width 32 --height 24 \
        --spp 1 --providers 1 --partition magarro --optimization normal
else
    failed=$((failed + 1)); echo "FAIL cmake_install"; sed 's/^/    /' "$work/install.log"
fi

# Working hours that are not a window are refused before anything connects (exit 2).
expect provider_refuses_bad_working_hours nonzero "--hours '25-7'.*22-7" -- \
    "$yafrid" provider --server http://127.0.0.1:9 --hours 25-7
expect provider_refuses_an_empty_window nonzero "--hours '7-7'.*empty" -- \
    "$yafrid" provider --server http://127.0.0.1:9 --hours 7-7
# The provider's page (--ui) listens on loopback only.
expect provider_page_is_loopback_only nonzero "--ui '0.0.0.0:8090'.*loopback only" -- \
    "$yafrid" provider --server http://127.0.0.1:9 --ui 0.0.0.0:8090
expect provider_page_needs_a_port nonzero "--ui '127.0.0.1:http'.*port" -- \
    "$yafrid" provider --server http://127.0.0.1:9 --ui 127.0.0.1:http

# A token file named without a folder lands in the current folder.
mkdir -p "$work/admin-data" "$work/here"
"$yafrid" admin create-user ann --role administrator --no-password --data "$work/admin-data" > /dev/null
# shellcheck disable=SC2016 # the inner shell expands its own arguments
expect token_file_in_the_current_folder 0 '' -- \
    bash -c 'cd "$1" && "$2" admin create-token ann --data "$3" -o token && test -s token' _ \
    "$work/here" "$(realpath "$yafrid")" "$work/admin-data"

echo "$passed passed, $failed failed"
[ $failed -eq 0 ]
