#!/usr/bin/env bash
# Runs every test: builds (installing what is needed), then CTest, the format and shellcheck
# checks; then the unit and end-to-end tests again in an AddressSanitizer + UndefinedBehavior-
# Sanitizer build (build-asan/) and a ThreadSanitizer build (build-tsan/), and a short libFuzzer
# run of the importers, decoders and request parsing (scripts/fuzz.sh, build-fuzz/).
# YAFRID_SANITIZERS=0 skips the sanitizer builds (a quick local run).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh
# The browser tests' driver, playwright-core, at the version package-lock.json pins.
npm ci --prefix tests/web --no-audit --no-fund --loglevel=error
ctest --test-dir build --output-on-failure --parallel "$(nproc)" --timeout 600
./scripts/check-format.sh
./scripts/check-shell.sh
[ "${YAFRID_SANITIZERS:-1}" = 0 ] && exit 0
sanitizers=$PWD/tests/sanitizers
# Reports go to files as well, so that one from a process a test started (a provider, a server)
# fails the run even when the test itself did not notice.
reports=$(mktemp -d)
trap 'rm -rf "$reports"' EXIT
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1:log_path=$reports/asan"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:log_path=$reports/ubsan"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$sanitizers/tsan.supp:log_path=$reports/tsan"
no_reports() {
    if compgen -G "$reports/*" > /dev/null; then
        echo "sanitizer reports:" >&2
        cat "$reports"/* >&2
        exit 1
    fi
    echo "$1: no sanitizer reports"
}
# A failed test under a sanitizer shows the reports too (a server the sanitizer stopped is a
# failed test whose cause is only in them).
sanitized_ctest() {
    ctest "$@" || { no_reports "after the failed tests"; exit 1; }
}
BUILD_DIR=build-asan YAFRID_SANITIZE=address ./scripts/build.sh
# The browser tests' driver, playwright-core, at the version package-lock.json pins.
npm ci --prefix tests/web --no-audit --no-fund --loglevel=error
# The pages in Firefox add nothing the sanitizers look at (Chromium's run drives the same C++).
sanitized_ctest --test-dir build-asan --output-on-failure --parallel "$(nproc)" --timeout 900 -E web_ui_firefox_test
no_reports "AddressSanitizer + UndefinedBehaviorSanitizer"
BUILD_DIR=build-tsan YAFRID_SANITIZE=thread ./scripts/build.sh
# Not here: the pages in a browser and the CLI's script. They reach the server's threads through
# the routes and live-update streams that the server suites test under TSan (WebTest,
# GridServerTest, the multi-server and fault scripts), and the ASan phase runs them; they took a
# third of this phase's test time (web_ui 153 s, cli 61 s).
sanitized_ctest --test-dir build-tsan --output-on-failure --parallel "$(nproc)" --timeout 900 \
    -E 'web_ui_test|web_ui_firefox_test|cli_test'
no_reports ThreadSanitizer
# libFuzzer: the inputs that once crashed, then 10 s of fuzzing of each importer and decoder.
unset ASAN_OPTIONS UBSAN_OPTIONS
./scripts/fuzz.sh 10
