#!/usr/bin/env bash
# The map package through the real executables: import a synthetic scene's ground truth, check it with ogrinfo
# (GDAL's own reader: layers, CRS, feature counts), validate, export to GeoJSON/KML and read those back with
# ogrinfo, georeference from the scene's control points, and refuse the classic mistakes and damaged files.
# Usage: map_package.sh geoloc-synth geoloc-map
set -euo pipefail
synth=$1; map=$2
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$synth" --log-level warning --out "$dir/s" --seed 5 --buildings 3 --stations 1 --scan-step 1 --drone-images 0 \
  --street-priors 3 --street-views-per-spot 1 --street-queries 0 >/dev/null
"$map" import-synthetic --scene "$dir/s" --out "$dir/m.gpkg" >/dev/null
walls=$(grep -c '"z_bottom_a"' "$dir/s/scene.json")
info=$(ogrinfo -so "$dir/m.gpkg" vertical_planes)
grep -q "Feature Count: $walls" <<<"$info" || fail "ogrinfo counts: $info"
grep -q 'ID\["EPSG",32631\]' <<<"$info" || fail "ogrinfo CRS: $info"
ogrinfo -so "$dir/m.gpkg" prior_images | grep -q "Feature Count: 3" || fail "prior_images count"
for layer in outlines segments corners keypoint_points height_levels keypoints provenance georeference; do
  ogrinfo -so "$dir/m.gpkg" "$layer" >/dev/null || fail "ogrinfo cannot read $layer"
done
"$map" validate "$dir/m.gpkg" | grep -q "valid geoloc map package 1.2" || fail validate
"$map" info "$dir/m.gpkg" | grep -q "$walls vertical planes ($walls with their outer side known)" || fail "info (a ground-truth map knows every outer side)"
"$map" upgrade "$dir/m.gpkg" | grep -q "already at format 1.2" || fail upgrade
"$map" --log-level warning export "$dir/m.gpkg" --layer segments --format GeoJSON --out "$dir/seg.geojson"
ogrinfo -so "$dir/seg.geojson" segments | grep -q 'ID\["EPSG",32631\]' || fail "GeoJSON CRS"
"$map" --log-level warning export "$dir/m.gpkg" --layer corners --format KML --out "$dir/c.kml"
ogrinfo -so "$dir/c.kml" corners | grep -q 'ID\["EPSG",4326\]' || fail "KML CRS"
"$map" --log-level warning export "$dir/m.gpkg" --layer vertical_planes --format GeoJSON --crs EPSG:28992 --out "$dir/rd.geojson"
ogrinfo -so "$dir/rd.geojson" vertical_planes | grep -q "Feature Count: $walls" || fail "RD export count"
# Georeference from the control points (WGS84 lat/lon/h); the fit must be centimetre-good.
out=$("$map" georef --map "$dir/m.gpkg" --gcp "$dir/s/control_points.csv" --out "$dir/g.gpkg")
grep -Eq "fit: 8/8 inliers, RMS 0\.0[0-4]" <<<"$out" || fail "georef: $out"
"$map" info "$dir/g.gpkg" | grep -q "parent revision" || fail "no parent revision"
# Latitude and longitude swapped in the control points.
awk -F, 'BEGIN{OFS=","} /^#/ || /^name,/ {print; next} {t=$8; $8=$9; $9=t; print}' "$dir/s/control_points.csv" > "$dir/swapped.csv"
set +e
msg=$("$map" georef --map "$dir/m.gpkg" --gcp "$dir/swapped.csv" --out "$dir/x.gpkg" 2>&1); code=$?
set -e
[ "$code" -eq 1 ] && grep -q "swapped" <<<"$msg" || fail "swapped lat/lon not caught ($code): $msg"
# UTM metres read as degrees.
set +e
msg=$("$map" georef --map "$dir/m.gpkg" --gcp "$dir/s/control_points.csv" --columns E,N,h --out "$dir/x.gpkg" 2>&1); code=$?
set -e
[ "$code" -eq 1 ] && grep -q "projected metres" <<<"$msg" || fail "UTM-as-degrees not caught ($code): $msg"
[ ! -e "$dir/x.gpkg" ] || fail "a failed georef wrote output"
# GPS positions of the prior images, from their EXIF (metre-grade: a loose fit, weighted by GPSHPositioningError).
"$map" georef --map "$dir/m.gpkg" --gps-from-exif "$dir/s" --out "$dir/gps.gpkg" | grep -q "fit: " || fail "GPS georef"
"$map" info "$dir/gps.gpkg" | grep -q "georeference: gps, " || fail "GPS georef not recorded"
# Plan view and diff.
"$map" render "$dir/m.gpkg" --out "$dir/plan.png" --width 800 | grep -q "800 x" || fail render
[ "$(head -c 8 "$dir/plan.png" | od -An -c | tr -d ' ')" = '211PNG\r\n032\n' ] || fail "not a PNG"
"$map" render "$dir/m.gpkg" --out "$dir/plan.svg" --no-cameras >/dev/null && grep -q "<svg" "$dir/plan.svg" || fail "svg"
"$map" diff "$dir/m.gpkg" "$dir/g.gpkg" | grep -q "b was derived from a" || fail diff
"$map" diff "$dir/m.gpkg" "$dir/m.gpkg" | grep -q "identical content" || fail "diff identical"
# A package of a future major version.
cp "$dir/m.gpkg" "$dir/future.gpkg"
sqlite3 "$dir/future.gpkg" "UPDATE geoloc_metadata SET value='2.0' WHERE key='format_version'"
set +e
msg=$("$map" validate "$dir/future.gpkg" 2>&1); code=$?
set -e
[ "$code" -eq 1 ] && grep -q "newer geoloc" <<<"$msg" || fail "future version ($code): $msg"
echo ok
