#!/usr/bin/env bash
# Configures and builds Yafrid (Release) into build/, installing Debian packages first if needed.
# BUILD_DIR picks another folder; YAFRID_SANITIZE=address|thread makes a sanitizer build there;
# under CI=true warnings are errors.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
BUILD_DIR=${BUILD_DIR:-build}
args=(-DCMAKE_BUILD_TYPE=Release "-DYAFRID_SANITIZE=${YAFRID_SANITIZE:-}")
if [ "${CI:-}" = true ]; then args+=(-DYAFRID_WERROR=ON); fi
# Sanitizer builds: -O1 (quicker to compile than -O3, tests still quick), no benches.
if [ -n "${YAFRID_SANITIZE:-}" ]; then
    args+=(-DYAFRID_BUILD_BENCH=OFF "-DCMAKE_CXX_FLAGS_RELEASE=-O1 -DNDEBUG")
fi
# The test folders, always passed (the cache keeps an old list otherwise). ThreadSanitizer cannot
# see into oneTBB and Embree, the renderer's threads: their tests stay out.
if [ "${YAFRID_SANITIZE:-}" = thread ]; then
    args+=("-DYAFRID_TEST_FOLDERS=util;core;optimize;grid;net;server;provider;sim")
else
    args+=("-DYAFRID_TEST_FOLDERS=util;core;scene;render;optimize;grid;net;server;provider;sim")
fi
if [ ! -f "$BUILD_DIR/build.ninja" ]; then
    cmake -S . -B "$BUILD_DIR" -G Ninja "${args[@]}"
else
    cmake "$BUILD_DIR" "${args[@]}" > /dev/null
fi
cmake --build "$BUILD_DIR" --parallel "$(nproc)"
