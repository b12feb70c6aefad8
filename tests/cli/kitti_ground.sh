#!/usr/bin/env bash
# Real data: KITTI raw drive 0009, camera 0. Map from the 40 prior frames (OXTS poses) ray-cast into the 26
# velodyne scans; the 11 queries (frames 0, 5, ..., 50) must all be localized, median error < 10 cm.
# Usage: kitti_ground.sh BUILD_TOOLS_DIR SHARED_DATA_DIR
set -euo pipefail
tools=$1; data=$2
kitti=$data/kitti-raw-2011_09_26_drive_0009/2011_09_26
[ -d "$kitti" ] || { echo "missing test data in $kitti"; exit 1; }
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
images=$kitti/2011_09_26_drive_0009_sync/image_00/data
"$tools/geoloc-dataset" --log-level warning kitti --root "$kitti" --out "$dir/in" >/dev/null
"$tools/geoloc-map" --log-level warning add-images --map "$dir/map.gpkg" --create --input-crs "$(cat "$dir/in/crs.txt")" \
  --images "$images" --image-list "$dir/in/map_images.txt" --poses "$dir/in/poses.txt" --camera "$dir/in/cameras.txt" \
  --cloud "$dir/in/velodyne.las" --stations "$dir/in/stations.csv"
"$tools/geoloc-localize" --log-level warning image --map "$dir/map.gpkg" --camera "$dir/in/cameras.txt" \
  --image $(sed "s|^|$images/|" "$dir/in/query_images.txt") --out-dir "$dir/res"
"$tools/geoloc-localize" eval --results "$dir/res" --ground-truth "$dir/in/poses.txt" --map "$dir/map.gpkg" | tee "$dir/eval.txt"
grep -q "localized 11/11" "$dir/eval.txt"
awk '/^position error m: median/ { m = $5 + 0; if (m > 0.10) { print "median position error " m " m"; exit 1 } }' "$dir/eval.txt"
# The result is on Earth: latitude/longitude near Karlsruhe (the OXTS origin 49.0093 N, 8.4371 E).
grep -q '"lat_deg": 49.009' "$dir/res/0000000010.json"
