#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz/, into build-fuzz/ with clang, AddressSanitizer and
# UndefinedBehaviorSanitizer) and fuzzes each: first every file in tests/fuzz/regressions/TARGET
# (inputs that once crashed, run once each), then SECONDS of fuzzing (default 10) from
# tests/fuzz/seeds/TARGET and what earlier runs found (build-fuzz/corpus/TARGET). A crash, leak,
# timeout (10 s an input) or an input that needs over 2 GiB fails the run; the input is left in
# build-fuzz/crashes/. FUZZ_RUNS=N fuzzes N inputs per target instead of SECONDS (long runs).
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-10}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(fuzz_gltf fuzz_obj fuzz_ply fuzz_texture fuzz_http fuzz_requests fuzz_results)
fi
./scripts/install-deps.sh
dir=build-fuzz
if [ ! -f "$dir/build.ninja" ]; then
    CXX=clang++ cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Release \
        "-DCMAKE_CXX_FLAGS_RELEASE=-O1 -DNDEBUG" -DYAFRID_SANITIZE=fuzzer \
        -DYAFRID_BUILD_TESTS=OFF -DYAFRID_BUILD_BENCH=OFF
fi
cmake --build "$dir" --target fuzz_targets --parallel "$(nproc)"
mkdir -p "$dir/crashes"
export ASAN_OPTIONS="detect_leaks=1:allocator_may_return_null=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
limits=(-rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 -print_final_stats=1)
for t in "${targets[@]}"; do
    corpus=$dir/corpus/$t
    mkdir -p "$corpus"
    regressions=tests/fuzz/regressions/$t
    if compgen -G "$regressions/*" > /dev/null; then
        echo "== $t: regression inputs"
        "$dir/$t" "${limits[@]}" "$regressions"/*
    fi
    echo "== $t: fuzzing"
    if [ -n "${FUZZ_RUNS:-}" ]; then
        run=(-runs="$FUZZ_RUNS")
    else
        run=(-max_total_time="$seconds")
    fi
    status=0
    "$dir/$t" "${limits[@]}" "${run[@]}" -artifact_prefix="$dir/crashes/$t-" \
        "$corpus" "tests/fuzz/seeds/$t" > "$dir/$t.log" 2>&1 || status=$?
    tail -n 12 "$dir/$t.log"
    if [ "$status" -ne 0 ]; then
        # The sanitizer's report (the tail above is only its end).
        grep -E -A 24 '^==[0-9]+==ERROR|runtime error|^==[0-9]+== ERROR' "$dir/$t.log" | head -n 60 || true
        echo "fuzz: $t failed (input in $dir/crashes/)"
        exit 1
    fi
done
echo "fuzz: ${targets[*]}: no crashes"
