#!/usr/bin/env bash
# `geoloc-map build --scans` on a small synthetic scene, its evaluation table against the ground truth, the map it
# writes (valid, with provenance), and the clear refusals: LAZ, an empty scan, a scan without walls.
set -euo pipefail
synth=$1; map=$2
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$synth" --log-level warning --out "$dir/s" --seed 8 --buildings 2 --stations 3 --scan-step 0.5 --pitched-roofs 0 \
  --drone-images 0 --street-priors 0 --street-queries 0 >/dev/null
"$map" --log-level warning build --scans "$dir"/s/scans/*.las --out "$dir/m.gpkg" --voxel 0.08 > "$dir/build.txt"
grep -q "wrote $dir/m.gpkg" "$dir/build.txt" || fail "build: $(cat "$dir/build.txt")"
"$map" validate "$dir/m.gpkg" >/dev/null || fail validate
"$map" info "$dir/m.gpkg" | grep -q "build --scans" || fail "no provenance"
"$map" eval-scan-map --map "$dir/m.gpkg" --scene "$dir/s" > "$dir/eval.txt"
grep -q "walls with >= 200 points recovered" "$dir/eval.txt" || fail "eval: $(cat "$dir/eval.txt")"
# Most walls found, with exact normals.
awk -F'|' '/walls with >= 200/ { split($3, a, "/"); if (a[1] + 0 < 0.6 * a[2]) exit 1 }' "$dir/eval.txt" || fail "recall: $(cat "$dir/eval.txt")"
awk -F'|' '/mean normal error/ { if ($3 + 0 > 0.5) exit 1 }' "$dir/eval.txt" || fail "normals: $(cat "$dir/eval.txt")"
# Outer sides: some walls have open ground the scanner saw in front of them (3 sparse stations: 2 of 7; the
# benchmark campuses 80-85 %), and none is turned inward.
awk -F'|' '/outer side known/ { split($3, a, "/"); if (a[1] + 0 < 1) exit 1 }' "$dir/eval.txt" || fail "outer sides known: $(cat "$dir/eval.txt")"
awk -F'|' '/outer sides wrong/ { if ($3 + 0 != 0) exit 1 }' "$dir/eval.txt" || fail "outer sides wrong: $(cat "$dir/eval.txt")"
grep -q "outer sides wrong" "$dir/eval.txt" || fail "no outer-side rows: $(cat "$dir/eval.txt")"
# The peer detector runs through the same pipeline.
"$map" --log-level warning build --scans "$dir"/s/scans/*.las --out "$dir/cgal.gpkg" --voxel 0.08 --plane-detector cgal-efficient-ransac >/dev/null
"$map" validate "$dir/cgal.gpkg" >/dev/null || fail "cgal map"
# Filters: class 6 (building) only; a range limit with the stations' positions (from the scene's ground truth).
"$map" --log-level warning build --scans "$dir"/s/scans/*.las --out "$dir/f.gpkg" --classes 6 > "$dir/f.txt"
grep -q "filters: .* by class" "$dir/f.txt" || fail "class filter: $(cat "$dir/f.txt")"
removed=$(sed -n 's/.*(removed: \([0-9]*\) by class.*/\1/p' "$dir/f.txt")
[ "${removed:-0}" -gt 1000 ] || fail "class filter removed ${removed:-0} ground points: $(cat "$dir/f.txt")"
python3 - "$dir/s/scene.json" "$dir/stations.csv" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
with open(sys.argv[2], "w") as f:
    f.write("file,x,y,z\n")
    for s in d["scanner"]["stations"]:
        f.write("%s,%.6f,%.6f,%.6f\n" % (s["file"].split("/")[-1], *s["position"]))
PY
"$map" --log-level warning build --scans "$dir"/s/scans/*.las --out "$dir/r.gpkg" --max-range 15 --station-positions "$dir/stations.csv" > "$dir/r.txt"
grep -q "by range" "$dir/r.txt" || fail "range filter: $(cat "$dir/r.txt")"
python3 - "$dir/s/scene.json" "$dir/r.txt" <<'PY'
import re, sys
t = open(sys.argv[2]).read()
m = re.search(r"(\d+) of (\d+) points kept .* (\d+) by range", t)
assert m and 0 < int(m.group(3)) < int(m.group(2)), t
PY
set +e
msg=$("$map" build --scans "$dir"/s/scans/*.las --out "$dir/x.gpkg" --max-range 15 2>&1); code=$?
set -e
[ "$code" -eq 1 ] && grep -q "station position" <<<"$msg" || fail "range without positions ($code): $msg"
set +e
msg=$("$map" build --scans "$dir"/s/scans/*.las --out "$dir/x.gpkg" --classes 17 2>&1); code=$?
set -e
[ "$code" -eq 1 ] && grep -q "removed every point" <<<"$msg" || fail "filters removing all ($code): $msg"
[ ! -e "$dir/x.gpkg" ] || fail "a failed build wrote a map"
cp "$dir/s/scans/station_000.las" "$dir/scan.laz"
set +e
msg=$("$map" build --scans "$dir/scan.laz" --out "$dir/x.gpkg" 2>&1); code=$?
set -e
[ "$code" -eq 1 ] && grep -q "decompress it first" <<<"$msg" || fail "LAZ ($code): $msg"
printf 'ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n' > "$dir/empty.ply"
set +e
msg=$("$map" build --scans "$dir/empty.ply" --out "$dir/x.gpkg" 2>&1); code=$?
set -e
[ "$code" -eq 1 ] && grep -q "empty" <<<"$msg" || fail "empty scan ($code): $msg"
[ ! -e "$dir/x.gpkg" ] || fail "a failed build wrote a map"
echo ok
