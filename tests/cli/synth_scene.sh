#!/usr/bin/env bash
# A small scene through the real geoloc-synth: every file is there, the LAS signature is right (no LAS tool is
# packaged; the LAS reader has its own tests), the JPEGs carry the DJI XMP tags (exiftool).
set -euo pipefail
synth=$1
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
"$synth" --log-level warning --out "$dir/s" --seed 4 --buildings 2 --stations 2 --scan-step 0.6 --drone-images 1 \
  --drone-width 320 --drone-height 240 --street-priors 1 --street-queries 1 > "$dir/out.txt"
grep -q "2 buildings" "$dir/out.txt"
for f in scene.json control_points.csv scans/station_000.las scans/station_001.las drone/drone_000.jpg \
         street/prior_000.jpg street/query_000.jpg; do
  [ -s "$dir/s/$f" ] || { echo "missing $f"; exit 1; }
done
[ "$(head -c 4 "$dir/s/scans/station_000.las")" = LASF ] || { echo "bad LAS signature"; exit 1; }
grep -q '"format": "geoloc-synthetic-scene"' "$dir/s/scene.json"
if command -v exiftool >/dev/null; then
  exiftool -s3 -n -RelativeAltitude "$dir/s/drone/drone_000.jpg" | grep -Eq '^\+?[0-9]+\.[0-9]+$' || { echo "no RelativeAltitude"; exit 1; }
  exiftool -s3 -n -GimbalPitchDegree "$dir/s/drone/drone_000.jpg" | grep -Eq '^-8[0-9]|^-90' || { echo "bad gimbal pitch"; exit 1; }
fi
# A gimbal with a tilt error (--drone-gimbal-tilt-sigma): the same photo (the error has a generator of its own), its
# XMP pitch off the exact one (5 deg sigma, seed 4; near nadir roll and yaw trade off, pitch does not).
if command -v exiftool >/dev/null; then
  "$synth" --log-level warning --out "$dir/g" --seed 4 --buildings 2 --stations 2 --scan-step 0.6 --drone-images 1 \
    --drone-width 320 --drone-height 240 --street-priors 0 --street-queries 0 --drone-gimbal-tilt-sigma 5 > /dev/null
  exact=$(exiftool -s3 -n -GimbalPitchDegree "$dir/s/drone/drone_000.jpg")
  noisy=$(exiftool -s3 -n -GimbalPitchDegree "$dir/g/drone/drone_000.jpg")
  cmp -s "$dir/s/drone/drone_000.jpg" "$dir/g/drone/drone_000.jpg" && { echo "the XMP did not change"; exit 1; }
  awk -v a="$exact" -v b="$noisy" 'BEGIN { d = a - b; if (d < 0) d = -d
    if (d < 0.5 || d > 30) { print "gimbal pitch error " d " deg (exact " a ", with the error " b ")"; exit 1 } }' || exit 1
fi
[ -z "$(ls "$dir/s" "$dir/s/scans" "$dir/s/drone" "$dir/s/street" | grep tmp-)" ] || { echo "temporary files left"; exit 1; }
echo ok
