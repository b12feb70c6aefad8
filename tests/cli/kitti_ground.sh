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
