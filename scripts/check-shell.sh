#!/usr/bin/env bash
# Fails if shellcheck finds anything in the project's shell scripts.
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(git ls-files '*.sh' 2>/dev/null || find . -name '*.sh' -not -path './build*')
shellcheck .ci/run "${files[@]}"
echo "shellcheck: ok"
