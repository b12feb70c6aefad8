#!/usr/bin/env bash
# Real data: the 29 Lund phone photos of ../shared/data/opensfm-berlin-lund (EXIF GPS, no poses, no calibration)
# through free SfM (issue 6 B): build-sfm without --poses and --camera (camera from EXIF, refined by COLMAP's
# mapper), then georeferenced from the photos' EXIF GPS (the free-SfM frame has no scale: the fit rescales it to
# metres). A photo of the map then localizes within phone-GPS distance of its own EXIF position; a photo COLMAP
# could not register is reported as not localized.
# Not a CTest test: COLMAP's mapper on these photos builds a model in some runs only (2 of 5 here; its
# multi-threaded matching is not deterministic), see docs/benchmarks.md. Exits 1 when it does not.
# Usage: benchmarks/lund_free_sfm.sh BUILD_TOOLS_DIR SHARED_DATA_DIR
set -euo pipefail
tools=$1; data=$2
images=$data/opensfm-berlin-lund/lund/images
[ -d "$images" ] || { echo "missing test data in $images"; exit 1; }
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
"$tools/geoloc-map" --log-level warning build-sfm --images "$images" --out "$dir/lund.gpkg" --workspace "$dir/ws" 2>&1 | tee "$dir/build.txt"
grep -q "intrinsics from EXIF" "$dir/build.txt"
n=$(sed -n 's/^\([0-9]*\) registered images.*/\1/p' "$dir/build.txt")
[ "$n" -ge 20 ] || { echo "only $n of 29 images registered"; exit 1; }
grep -q "COLMAP's arbitrary frame and scale" "$dir/build.txt"
"$tools/geoloc-map" georef --map "$dir/lund.gpkg" --gps-from-exif "$images" --out "$dir/lund_geo.gpkg" | tee "$dir/georef.txt"
grep -q "the map frame was scaled by" "$dir/georef.txt"
awk '/^fit:/ { if ($5 + 0 > 10) { print "GPS fit RMS " $5 " m"; exit 1 } }' "$dir/georef.txt"
# The reconstruction's refined camera (build-sfm writes it) for the queries; as query, the map photo whose EXIF GPS
# agrees best with the fit (phone fixes can be tens of metres off: the fit rejects those).
[ -f "$dir/ws/cameras.txt" ]
loc() { "$tools/geoloc-localize" --log-level error image --map "$dir/lund_geo.gpkg" --camera "$dir/ws/cameras.txt" "$@"; }
reg=$(awk '$2 == "residual" && $5 != "REJECTED" { if (best == "" || $3 + 0 < r) { best = $1; r = $3 + 0 } } END { print best }' "$dir/georef.txt")
[ -n "$reg" ]
loc --image "$images/$reg" --out-dir "$dir/res" | tee "$dir/loc.txt"
grep -q "1/1 localized" "$dir/loc.txt"
python3 - "$dir/res/${reg%.jpg}.json" "$images/$reg" <<'PY'
import json, math, subprocess, sys
j = json.load(open(sys.argv[1]))
lat, lon = j["geo"]["lat_deg"], j["geo"]["lon_deg"]
out = subprocess.run(["exiftool", "-n", "-s3", "-GPSLatitude", "-GPSLongitude", sys.argv[2]], capture_output=True, text=True).stdout.split()
glat, glon = float(out[0]), float(out[1])
d = math.hypot((lat - glat) * 111320, (lon - glon) * 111320 * math.cos(math.radians(glat)))
print(f"{sys.argv[2]}: localized {d:.1f} m from its EXIF GPS")
sys.exit(0 if d < 25 else 1)
PY
# An image COLMAP did not register (if any) gets no confident pose.
unreg=$(sed -n 's/.*NOT REGISTERED by COLMAP: [0-9]* images (\([^ ,)]*\).*/\1/p' "$dir/build.txt")
if [ -n "$unreg" ]; then
  loc --image "$images/$unreg" --out-dir "$dir/res2" > "$dir/loc2.txt" || true
  cat "$dir/loc2.txt"
  if grep -q "1/1 localized" "$dir/loc2.txt"; then  # localized after all (the map may see it): then near its GPS too
    python3 - "$dir/res2/${unreg%.jpg}.json" "$images/$unreg" <<'PY'
import json, math, subprocess, sys
j = json.load(open(sys.argv[1]))
out = subprocess.run(["exiftool", "-n", "-s3", "-GPSLatitude", "-GPSLongitude", sys.argv[2]], capture_output=True, text=True).stdout.split()
d = math.hypot((j["geo"]["lat_deg"] - float(out[0])) * 111320, (j["geo"]["lon_deg"] - float(out[1])) * 111320 * math.cos(math.radians(float(out[0]))))
print(f"{sys.argv[2]}: localized {d:.1f} m from its EXIF GPS")
sys.exit(0 if d < 50 else 1)
PY
  fi
fi
echo "lund_free_sfm: ok"
