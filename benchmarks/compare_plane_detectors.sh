#!/usr/bin/env bash
# Compares geoloc's plane detection (region growing + vertical RANSAC, seed 000) with CGAL's Efficient RANSAC
# (planes only, the peer) on the same synthetic scene in the same run: wall time, peak memory and the
# ground-truth evaluation of each map. Usage: compare_plane_detectors.sh BUILD_DIR SCENE_DIR
set -euo pipefail
build=$1; scene=$2
out=$(mktemp -d); trap 'rm -rf "$out"' EXIT
for det in region-growing cgal-efficient-ransac; do
  echo "== $det"
  /usr/bin/time -f "wall %e s, peak %M KB" "$build/tools/geoloc-map" --log-level warning build --scans "$scene"/scans/*.las \
    --out "$out/$det.gpkg" --plane-detector "$det" 2>&1 | grep -oE "plane detection [0-9.]+|[0-9]+ planes, [0-9]+ after merging|wall .*KB"
  "$build/tools/geoloc-map" eval-scan-map --map "$out/$det.gpkg" --scene "$scene" | grep -E "recovered|normal error|offset|IoU|spurious|found"
done
