#!/usr/bin/env bash
# README command 1: installs the dependencies, builds geoloc and runs the main job on the embedded example.
# What runs today (geoloc 0.1): the coordinate tools only. Map building and image localization are not
# implemented yet, and this script says so instead of pretending.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install-deps.sh
build=${GEOLOC_BUILD_DIR:-build}
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j"$(nproc)"
map="$build/tools/geoloc-map"
loc="$build/tools/geoloc-localize"
out=${GEOLOC_DEMO_OUT:-$build/demo}
mkdir -p "$out"

"$map" --version
"$loc" --version
echo
echo "== 1. Control points of the example campus (examples/campus-gcp.csv, WGS84) -> UTM and RD New"
"$map" crs convert --from WGS84 --to UTM --input examples/campus-gcp.csv --output "$out/campus-gcp-utm.csv"
"$map" crs convert --from WGS84 --to EPSG:28992 --input examples/campus-gcp.csv --output "$out/campus-gcp-rd.csv"
cat "$out/campus-gcp-utm.csv"
echo
echo "== 2. Earth pose of a nadir drone camera 80 m above the map origin of a UTM 31N map (yaw 30 deg)"
# cam_from_map of a nadir camera whose image top points 30 deg east of grid north, centre at (0, 0, 80) m.
"$loc" geopose --crs UTM:31N --crs-from-map 1,1,0,0,0,593139.4689,5763197.8189,0 \
  --cam-from-map 0,0.965925826289068,-0.258819045102521,0,0,0,80 | tee "$out/geopose.json"
echo
echo "Not implemented yet in this version: map building from scans or images (geoloc-map build, build-sfm),"
echo "the map package, and image localization (geoloc-localize image / batch). See docs/architecture.md."
echo "Outputs: $out"
