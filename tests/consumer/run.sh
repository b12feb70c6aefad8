#!/usr/bin/env bash
# run.sh BUILD_DIR PROJECT_DIR: install geoloc from BUILD_DIR into a temporary prefix, build PROJECT_DIR against
# it with find_package(geoloc), and run the result.
set -euo pipefail
build=$1; project=$2
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cmake --install "$build" --prefix "$tmp/prefix" >/dev/null
cmake -S "$project" -B "$tmp/build" -DCMAKE_PREFIX_PATH="$tmp/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$tmp/build" >/dev/null
"$tmp/build/consumer"
test -x "$tmp/prefix/bin/geoloc-map"
"$tmp/prefix/bin/geoloc-map" --version
