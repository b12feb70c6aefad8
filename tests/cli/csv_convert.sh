#!/usr/bin/env bash
# CSV conversion through the real executable: columns found by name, other columns kept, output written
# atomically; a file with a bad row fails with exit 1, names the line, and leaves the previous output intact.
set -euo pipefail
map=$1
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
cat >"$dir/gcp.csv" <<'CSV'
# surveyed control points, WGS84
name,latitude,longitude,height
"tower, east",52.0116,4.3571,45.3
bridge,52.0120,4.3590,2.1
CSV
"$map" --log-level error crs convert --from WGS84 --to EPSG:28992 --input "$dir/gcp.csv" --output "$dir/out.csv"
head -1 "$dir/out.csv" | grep -qx 'name,latitude,longitude,height,E,N,h' || { echo "bad header"; cat "$dir/out.csv"; exit 1; }
grep -q '^"tower, east",52.0116,4.3571,45.3,84280.71' "$dir/out.csv" || { echo "bad row"; cat "$dir/out.csv"; exit 1; }
[ "$(wc -l <"$dir/out.csv")" -eq 3 ] || { echo "wrong row count"; exit 1; }
cp "$dir/out.csv" "$dir/out.before"
cat >"$dir/bad.csv" <<'CSV'
name,lat,lon
a,52.0116,4.3571
b,4.3571,52.0116
c,nan,4.3
CSV
set +e
msg=$("$map" crs convert --from WGS84 --to EPSG:28992 --input "$dir/bad.csv" --output "$dir/out.csv" 2>&1); code=$?
set -e
[ "$code" -eq 1 ] || { echo "expected exit 1, got $code: $msg"; exit 1; }
grep -q 'line 3' <<<"$msg" && grep -q 'swapped' <<<"$msg" && grep -q 'line 4' <<<"$msg" || { echo "message: $msg"; exit 1; }
cmp -s "$dir/out.csv" "$dir/out.before" || { echo "previous output was modified"; exit 1; }
ls "$dir" | grep -q 'tmp-' && { echo "temporary file left behind"; exit 1; }
# UTM with automatic zones.
"$map" --log-level error crs convert --from WGS84 --to UTM --input "$dir/gcp.csv" | grep -q '^bridge,.*,31N,'
echo "ok"
