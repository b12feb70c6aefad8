#!/usr/bin/env bash
# Real data: KITTI raw drive 0009, camera 0. Map from the 40 prior frames (OXTS poses) ray-cast into the 26
# velodyne scans; the 11 queries (frames 0, 5, ..., 50) must all be localized, median error < 3 cm (0.8 cm measured).
# Usage: kitti_ground.sh BUILD_TOOLS_DIR SHARED_DATA_DIR
set -euo pipefail
tools=$1; data=$2
kitti=$data/kitti-raw-2011_09_26_drive_0009/2011_09_26
[ -d "$kitti" ] || { echo "missing test data in $kitti"; exit 1; }
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
images=$kitti/2011_09_26_drive_0009_sync/image_00/data
"$tools/geoloc-dataset" --log-level warning kitti --root "$kitti" --out "$dir/in" > "$dir/adapter.txt"
cat "$dir/adapter.txt"
# The heading offset fitted to the velodyne scans (-0.5 deg on this drive, docs/benchmarks.md) is a known answer
# once the data are changed: the same drive with every OXTS yaw turned by +1 deg must fit an offset 1 deg lower.
fit0=$(sed -n 's/^heading offset \([-0-9.]*\) deg.*/\1/p' "$dir/adapter.txt")
[ -n "$fit0" ] || { echo "FAIL: no heading offset in the adapter output"; exit 1; }
drive=$kitti/2011_09_26_drive_0009_sync; copy=$dir/turned/2011_09_26; mkdir -p "$copy/2011_09_26_drive_0009_sync/oxts/data"
for f in "$kitti"/calib_*.txt; do ln -s "$f" "$copy/"; done
for d in image_00 velodyne_points; do ln -s "$drive/$d" "$copy/2011_09_26_drive_0009_sync/$d"; done
ln -s "$drive/oxts/timestamps.txt" "$copy/2011_09_26_drive_0009_sync/oxts/timestamps.txt"
python3 - "$drive/oxts/data" "$copy/2011_09_26_drive_0009_sync/oxts/data" <<'PY'
import math, os, sys
for name in os.listdir(sys.argv[1]):
    v = open(os.path.join(sys.argv[1], name)).read().split()
    v[5] = repr(float(v[5]) + math.radians(1.0))
    open(os.path.join(sys.argv[2], name), "w").write(" ".join(v) + "\n")
PY
fit1=$("$tools/geoloc-dataset" --log-level warning kitti --root "$copy" --out "$dir/turned/out" | sed -n 's/^heading offset \([-0-9.]*\) deg.*/\1/p')
python3 -c "import sys; a, b = float('$fit0'), float('$fit1'); d = b - a + 1.0
print(f'heading offset {a:.2f} deg; with the yaw turned by +1 deg: {b:.2f} deg')
sys.exit(0 if abs(d) <= 0.05 else f'FAIL: the fit moved by {b - a:.2f} deg, expected -1.00')"
"$tools/geoloc-map" --log-level warning add-images --map "$dir/map.gpkg" --create --input-crs "$(cat "$dir/in/crs.txt")" \
  --images "$images" --image-list "$dir/in/map_images.txt" --poses "$dir/in/poses.txt" --camera "$dir/in/cameras.txt" \
  --cloud "$dir/in/velodyne.las" --stations "$dir/in/stations.csv"
# Issue 6 A: the map frames' points (ray-cast into the scans, or triangulated from the other map frames where the
# laser gives none) reproject into the next map frame and into the 11 held-out query frames through the
# ground-truth poses; every frame has >= 50 % of its keypoints with a point (benchmarks: 57.7 %, per frame 52.7-61.1 %,
# 93.2 % within 2 px, 91.4 % held out; the floors leave room for small changes, the benchmark reports the figures).
held_out=(--check-images "$images" --check-list "$dir/in/query_images.txt" --check-poses "$dir/in/poses.txt" --check-camera "$dir/in/cameras.txt")
check_keypoint_map() {  # MAP LABEL
  "$tools/geoloc-map" eval-keypoints --map "$1" "${held_out[@]}" > "$dir/$2.txt"
  tail -5 "$dir/$2.txt" >&2
  python3 - "$dir/$2.txt" "$2" <<'PY'
import re, sys
t = open(sys.argv[1]).read()
per_image = [float(v) for v in re.findall(r"^\S+\.png +([0-9.]+) %", t, re.M)][:40]
held = float(re.search(r"held out \(11 images.*?, ([0-9.]+) % reproject within", t).group(1))
share = float(re.search(r"total: .* ([0-9.]+) % with a 3D point", t).group(1))
within = float(re.search(r"total: .* ([0-9.]+) % reproject within", t).group(1))
print(f"{sys.argv[2]}: {share} % with a point, {min(per_image):.1f}-{max(per_image):.1f} % per frame, {within} % within 2 px, held out {held} %", file=sys.stderr)
if len(per_image) != 40 or min(per_image) < 50 or within < 92 or held < 90: sys.exit(f"FAIL: {sys.argv[2]} below the issue-6 targets")
print(share)
PY
}
share=$(check_keypoint_map "$dir/map.gpkg" laser | tail -1)
"$tools/geoloc-localize" --log-level warning image --map "$dir/map.gpkg" --camera "$dir/in/cameras.txt" \
  --image $(sed "s|^|$images/|" "$dir/in/query_images.txt") --out-dir "$dir/res"
"$tools/geoloc-localize" eval --results "$dir/res" --ground-truth "$dir/in/poses.txt" --map "$dir/map.gpkg" | tee "$dir/eval.txt"
grep -q "localized 11/11" "$dir/eval.txt"
awk '/^position error m: median/ { m = $5 + 0; if (m > 0.03) { print "median position error " m " m"; exit 1 } }' "$dir/eval.txt"
# The result is on Earth: latitude/longitude near Karlsruhe (the OXTS origin 49.0093 N, 8.4371 E).
grep -q '"lat_deg": 49.009' "$dir/res/0000000010.json"

# The same queries as a batch (one results file), exported to GeoJSON and KML: ogrinfo reads them in WGS 84, and
# each exported lat/lon/h agrees with the OXTS ground truth (camera centres of poses.txt converted to WGS84 by
# geoloc-map crs convert) to within that image's localization error.
sed "s|^|$images/|" "$dir/in/query_images.txt" > "$dir/queries.txt"
"$tools/geoloc-localize" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/cameras.txt" --images "$dir/queries.txt" \
  --out "$dir/batch.sqlite" --workers 2 | tail -3
"$tools/geoloc-localize" eval --results "$dir/batch.sqlite" --ground-truth "$dir/in/poses.txt" --map "$dir/map.gpkg" > "$dir/eval_batch.txt"
grep -q "localized 11/11" "$dir/eval_batch.txt"
"$tools/geoloc-localize" export --results "$dir/batch.sqlite" --format GeoJSON --out "$dir/kitti.geojson" >/dev/null
"$tools/geoloc-localize" export --results "$dir/batch.sqlite" --format KML --out "$dir/kitti.kml" >/dev/null
for f in kitti.geojson kitti.kml; do
  ogrinfo -so "$dir/$f" camera_poses > "$dir/info.txt"
  grep -q "Feature Count: 11" "$dir/info.txt" || { echo "FAIL: $f feature count"; exit 1; }
  grep -q "WGS 84" "$dir/info.txt" || { echo "FAIL: $f CRS"; exit 1; }
done
python3 - "$dir/in/poses.txt" "$dir/in/query_images.txt" > "$dir/gt_enu.csv" <<'PY'
import sys
queries = set(l.strip() for l in open(sys.argv[2]) if l.strip())
print("name,e,n,u")
for line in open(sys.argv[1]):
    f = line.split()
    if not f or f[0].startswith("#") or f[0] not in queries: continue
    w, x, y, z, tx, ty, tz = map(float, f[1:8])
    R = [[1-2*(y*y+z*z), 2*(x*y-w*z), 2*(x*z+w*y)], [2*(x*y+w*z), 1-2*(x*x+z*z), 2*(y*z-w*x)], [2*(x*z-w*y), 2*(y*z+w*x), 1-2*(x*x+y*y)]]
    c = [-(R[0][i]*tx + R[1][i]*ty + R[2][i]*tz) for i in range(3)]  # centre = -R^T t
    print(f"{f[0]},{c[0]:.4f},{c[1]:.4f},{c[2]:.4f}")
PY
"$tools/geoloc-map" crs convert --from "$(cat "$dir/in/crs.txt")" --to WGS84 --input "$dir/gt_enu.csv" --output "$dir/gt_wgs84.csv" >/dev/null
python3 - "$dir/gt_wgs84.csv" "$dir/kitti.geojson" "$dir/eval_batch.txt" <<'PY'
import csv, json, math, sys
gt = {r["name"].rsplit(".", 1)[0]: r for r in csv.DictReader(open(sys.argv[1]))}
err = {}
for line in open(sys.argv[3]):
    f = line.split()
    if len(f) >= 3 and f[1] == "localized": err[f[0]] = float(f[2])
worst = 0
for feat in json.load(open(sys.argv[2]))["features"]:
    p = feat["properties"]; name = p["image"].rsplit("/", 1)[-1].rsplit(".", 1)[0]
    lon, lat, h = feat["geometry"]["coordinates"]
    g = gt[name]; glat, glon = float(g["lat"]), float(g["lon"]); gh = float(g.get("h", g.get("height", 0)))
    d = math.sqrt(((lat - glat) * 111320) ** 2 + ((lon - glon) * 111320 * math.cos(math.radians(glat))) ** 2 + (h - gh) ** 2)
    if abs(d - err[name]) > 0.01: sys.exit(f"FAIL: {name}: exported position {d:.3f} m from the OXTS truth, localization error {err[name]:.3f} m")
    worst = max(worst, d)
print(f"exported lat/lon/h of 11 queries within {worst:.3f} m of the OXTS ground truth (= their localization errors)")
PY

# Issue 6: the fused map. The same map frames through COLMAP (geoloc's SIFT, point_triangulator on the same poses),
# then fill-points gives the map's keypoints still without a point COLMAP's (and drops points the two disagree on):
# more points, the same checks (benchmarks: 60.5 %, per frame 55.6-64.9 %, 94.2 %, held out 92.2 %).
QT_QPA_PLATFORM=offscreen "$tools/geoloc-map" --log-level warning build-sfm --images "$images" --image-list "$dir/in/map_images.txt" \
  --poses "$dir/in/poses.txt" --camera "$dir/in/cameras.txt" --matcher sequential --out "$dir/map_sfm.gpkg" \
  --workspace "$dir/sfm_ws" --input-crs "$(cat "$dir/in/crs.txt")" | head -2
"$tools/geoloc-map" --log-level warning fill-points --map "$dir/map.gpkg" --from "$dir/map_sfm.gpkg" --out "$dir/map_fused.gpkg" | tee "$dir/fill.txt"
grep -q "40 prior images in common" "$dir/fill.txt" || { echo "FAIL: fill-points summary"; exit 1; }
fused=$(check_keypoint_map "$dir/map_fused.gpkg" fused | tail -1)
python3 -c "import sys; sys.exit(0 if $fused > $share else 'FAIL: fill-points did not add points ($share -> $fused %)')"
