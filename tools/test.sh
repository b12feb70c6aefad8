#!/usr/bin/env bash
# README command 2: installs the dependencies, builds geoloc and runs the whole test suite (unit, cli,
# integration). Extra arguments go to ctest, e.g. `bash tools/test.sh -L unit`.
# Environment: GEOLOC_BUILD_DIR (default build), GEOLOC_SANITIZE (e.g. address,undefined).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install-deps.sh
build=${GEOLOC_BUILD_DIR:-build}
jobs=$(nproc)
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGEOLOC_WERROR=ON \
  -DGEOLOC_SANITIZE="${GEOLOC_SANITIZE:-}" >/dev/null
cmake --build "$build" -j"$jobs"
ctest --test-dir "$build" -j"$jobs" --output-on-failure "$@"
