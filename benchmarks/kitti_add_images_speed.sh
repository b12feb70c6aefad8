#!/usr/bin/env bash
# Issue 6 speed target: add-images of 50 KITTI prior images (frames 0-49, camera 0) into the 26 velodyne scans,
# beside COLMAP's own feature_extractor on the same 50 images, in the same run. Wall-clock seconds.
# Usage: benchmarks/kitti_add_images_speed.sh BUILD_DIR [OUT_DIR]
set -euo pipefail
build=$(cd "${1:?usage: kitti_add_images_speed.sh BUILD_DIR [OUT_DIR]}" && pwd)
out=${2:-/tmp/geoloc-kitti-speed}
here=$(cd "$(dirname "$0")/.." && pwd)
. "$here/benchmarks/lib/colmap_kitti.sh"
kitti=$here/../shared/data/kitti-raw-2011_09_26_drive_0009/2011_09_26
images=$kitti/2011_09_26_drive_0009_sync/image_00/data
[ -d "$images" ] || { echo "KITTI data not found at $kitti" >&2; exit 1; }
map="$build/tools/geoloc-map"
rm -rf "$out"; mkdir -p "$out"
now() { date +%s.%N; }
secs() { echo "$2 - $1" | bc -l | xargs printf "%.1f"; }
"$build/tools/geoloc-dataset" --log-level warning kitti --root "$kitti" --out "$out/in" > /dev/null
for i in $(seq 0 49); do printf '%010d.png\n' "$i"; done > "$out/frames.txt"
run() {  # LABEL [add-images options]
  local label=$1 t0 t1; shift
  t0=$(now)
  "$map" --log-level warning add-images --map "$out/$label.gpkg" --create --input-crs "$(cat "$out/in/crs.txt")" --images "$images" \
    --image-list "$out/frames.txt" --poses "$out/in/poses.txt" --camera "$out/in/cameras.txt" --cloud "$out/in/velodyne.las" \
    --stations "$out/in/stations.csv" "$@" > "$out/$label.txt"
  t1=$(now)
  echo "geoloc add-images $label: $(secs "$t0" "$t1") s wall for 50 images; $(head -1 "$out/$label.txt" | grep -o '[0-9]* with a 3D point ([0-9.]* %)')"
}
run laser-only --no-triangulate
run default
mkdir -p "$out/colmap/images"
while read -r n; do ln -sf "$images/$n" "$out/colmap/images/$n"; done < "$out/frames.txt"
t0=$(now)
colmap_extract "$out/colmap/db.db" "$out/colmap/images" "$out/in/cameras.txt" "$out/colmap/log.txt"
t1=$(now)
echo "COLMAP feature_extractor: $(secs "$t0" "$t1") s wall for the same 50 images"
