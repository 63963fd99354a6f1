#!/usr/bin/env bash
# Runs every test: builds (installing what is needed), then CTest, the format and shellcheck
# checks; then the unit and end-to-end tests again in an AddressSanitizer + UndefinedBehavior-
# Sanitizer build (build-asan/) and a ThreadSanitizer build (build-tsan/).
# YAFRID_SANITIZERS=0 skips the sanitizer builds (a quick local run).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh
ctest --test-dir build --output-on-failure --parallel "$(nproc)" --timeout 600
./scripts/check-format.sh
./scripts/check-shell.sh
[ "${YAFRID_SANITIZERS:-1}" = 0 ] && exit 0
sanitizers=$PWD/tests/sanitizers
# Leaks are errors too; the symbolizer names the lines of a report.
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$sanitizers/tsan.supp"
BUILD_DIR=build-asan YAFRID_SANITIZE=address ./scripts/build.sh
ctest --test-dir build-asan --output-on-failure --parallel "$(nproc)" --timeout 900
BUILD_DIR=build-tsan YAFRID_SANITIZE=thread ./scripts/build.sh
ctest --test-dir build-tsan --output-on-failure --parallel "$(nproc)" --timeout 900
