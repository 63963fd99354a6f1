#!/usr/bin/env bash
# Installs every Debian 12 package Yafrid needs to build, run and test. Idempotent.
set -euo pipefail

PACKAGES=(
    build-essential cmake ninja-build pkg-config git clang-format curl python3 shellcheck
    clang libclang-rt-14-dev
    libembree-dev libtbb-dev
    libtinygltf-dev nlohmann-json3-dev libstb-dev libdraco-dev libmeshoptimizer-dev
    libopenexr-dev libpng-dev
    libfmt-dev libspdlog-dev libcli11-dev
    libgtest-dev libgmock-dev
    libboost-dev libssl-dev openssl libcurl4-openssl-dev libsqlite3-dev libsodium-dev libfuzzylite-dev
    libpq-dev postgresql prometheus-cpp-dev
    chromium firefox-esr
)

missing=()
for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

# Node.js and npm run the browser tests (tests/web); a machine that has them from elsewhere (a
# newer Node.js from its vendor) keeps its own.
if ! command -v node > /dev/null || ! command -v npm > /dev/null; then
    missing+=(nodejs npm)
fi

if [ ${#missing[@]} -eq 0 ]; then
    exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "Installing Debian packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
