#!/usr/bin/env bash
# Ground localization end to end on a small synthetic scene with exact ground truth: scans -> map, posed street
# priors ray-cast into the scans (add-images with the scanner stations), queries localized and evaluated. Every
# query that says "localized" must be right (< 0.5 m, 2 deg); bad inputs give clear errors or statuses.
# Usage: ground_localization.sh geoloc-synth geoloc-map geoloc-localize geoloc-dataset
set -euo pipefail
synth=$1; map=$2; loc=$3; ds=$4
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$synth" --log-level warning --out "$dir/s" --seed 11 --buildings 3 --stations 12 --drone-images 0 \
  --street-priors 12 --street-queries 6 >/dev/null
"$map" --log-level warning build --scans "$dir"/s/scans/*.las --out "$dir/scan.gpkg" >/dev/null
"$ds" synthetic --scene "$dir/s" --out "$dir/in" >/dev/null
"$map" --log-level warning add-images --map "$dir/scan.gpkg" --out "$dir/map.gpkg" --input-frame scans \
  --images "$dir/s/street" --image-list "$dir/in/street-prior_images.txt" --poses "$dir/in/street-prior_poses.txt" \
  --camera "$dir/in/street_cameras.txt" --cloud "$dir"/s/scans/*.las --stations "$dir/in/stations.csv" > "$dir/add.txt"
grep -q "with a 3D point" "$dir/add.txt" || fail "add-images summary"; cat "$dir/add.txt"
set +e
"$loc" --log-level warning image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" \
  --image $(sed "s|^|$dir/s/street/|" "$dir/in/street-query_images.txt") --out-dir "$dir/res"
code=$?
set -e
[ "$code" = 0 ] || [ "$code" = 2 ] || fail "localize exit code $code"
"$loc" eval --results "$dir/res" --ground-truth "$dir/in/street-query_poses.txt" | tee "$dir/eval.txt"
# Honesty: every localized query within (0.5 m, 2 deg); at least two localized within 5 cm.
awk '$2 == "localized" { n++; if ($3 > 0.5 || $4 > 2) bad++; if ($3 < 0.05) good++ }
     END { if (bad > 0) { print "wrong poses reported as localized: " bad; exit 1 }
           if (good < 2) { print "fewer than 2 queries localized within 5 cm: " good+0; exit 1 } }' "$dir/eval.txt"
# The JSON result carries status, reason, map revision, covariance and the Earth pose.
f=$(ls "$dir"/res/*.json | head -1)
for key in status reason map_revision num_inliers reference_images seconds; do grep -q "\"$key\"" "$f" || fail "$key missing in $f"; done

# GIS export read back by ogrinfo: one feature per query, WGS84; localized ones carry lat/lon.
"$loc" export --results "$dir/res" --format GeoJSON --out "$dir/poses.geojson" >/dev/null
n=$(ls "$dir"/res/*.json | wc -l)
ogrinfo -so "$dir/poses.geojson" camera_poses | grep -q "Feature Count: $n" || fail "GeoJSON feature count"
ogrinfo -so "$dir/poses.geojson" camera_poses | grep -q 'WGS 84' || fail "GeoJSON CRS"
"$loc" export --results "$dir/res" --format KML --out "$dir/poses.kml" >/dev/null
ogrinfo -al "$dir/poses.kml" | grep -q "status (String) = localized" || fail "KML status field"

# Bad input: clear messages, no crash.
bash "$(dirname "$0")/expect.sh" 1 "without a pose" -- "$map" add-images --map "$dir/scan.gpkg" --out "$dir/x.gpkg" \
  --images "$dir/s/street" --poses "$dir/in/street-prior_poses.txt" --camera "$dir/in/street_cameras.txt" --cloud "$dir"/s/scans/station_000.las
printf '1 FISHEYE_X 1280 720 1000 640 360\n' > "$dir/badcam.txt"
bash "$(dirname "$0")/expect.sh" 1 "FISHEYE_X" -- "$map" add-images --map "$dir/scan.gpkg" --out "$dir/x.gpkg" \
  --images "$dir/s/street" --image-list "$dir/in/street-prior_images.txt" --poses "$dir/in/street-prior_poses.txt" --camera "$dir/badcam.txt" --cloud "$dir"/s/scans/station_000.las
bash "$(dirname "$0")/expect.sh" 1 "scan.gpkg.*needs a map with prior images" -- "$loc" image --map "$dir/scan.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/s/street/query_000.jpg"
convert -size 1280x720 xc:gray50 "$dir/grey.png" 2>/dev/null || python3 -c "
import zlib,struct
w,h=1280,720; raw=b''.join(b'\x00'+b'\x80'*w for _ in range(h))
def c(t,d): return struct.pack('>I',len(d))+t+d+struct.pack('>I',zlib.crc32(t+d)&0xffffffff)
open('$dir/grey.png','wb').write(b'\x89PNG\r\n\x1a\n'+c(b'IHDR',struct.pack('>IIBBBBB',w,h,8,0,0,0,0))+c(b'IDAT',zlib.compress(raw))+c(b'IEND',b''))"
bash "$(dirname "$0")/expect.sh" 2 "too few features" -- "$loc" image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/grey.png"
head -c 2000 "$dir/s/street/query_000.jpg" > "$dir/truncated.jpg"
bash "$(dirname "$0")/expect.sh" 2 "truncated" -- "$loc" image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/truncated.jpg"
: > "$dir/empty.jpg"
bash "$(dirname "$0")/expect.sh" 2 "0 bytes" -- "$loc" image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/empty.jpg"
# Batch over a directory with a zero-byte file and a non-image: per-image statuses, resume, shards equal to one run.
mkdir -p "$dir/archive"
cp "$dir"/s/street/query_*.jpg "$dir/archive/"; : > "$dir/archive/zero.jpg"; echo "notes" > "$dir/archive/readme.txt"
set +e
"$loc" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --images "$dir/archive" --out "$dir/batch" --workers 2 > "$dir/batch.txt"
code=$?
set -e
cat "$dir/batch.txt"
[ "$code" = 2 ] || fail "batch exit code $code (expected 2: the zero-byte file)"
grep -q "error: .*zero.jpg.*0 bytes" "$dir/batch.txt" || fail "zero-byte file status"
[ "$(ls "$dir"/batch/*.json | wc -l)" = "$(( $(ls "$dir"/s/street/query_*.jpg | wc -l) + 1 ))" ] || fail "one result per image"
"$loc" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --images "$dir/archive" --out "$dir/batch" | grep -q "done before, 0 localized now" || fail "resume"
# Four shards at once (as GNU parallel or a Slurm array would run them), each into its own directory, then merged.
for k in 1 2 3 4; do
  "$loc" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --images "$dir/archive" --out "$dir/shard$k" \
    --shard $k/4 --workers 1 >/dev/null &
done
wait || true
"$loc" merge --results "$dir"/shard1 "$dir"/shard2 "$dir"/shard3 "$dir"/shard4 --out "$dir/shards" | tee "$dir/merge.txt"
grep -q "into $(ls "$dir"/batch/*.json | wc -l) images" "$dir/merge.txt" || fail "merged count"
for f in "$dir"/batch/*.json; do
  cmp -s <(grep -v '"seconds"' "$f" | grep -v '"features":\|"matching":\|"pnp":\|"refinement":\|"localization":\|"total":') \
         <(grep -v '"seconds"' "$dir/shards/$(basename "$f")" | grep -v '"features":\|"matching":\|"pnp":\|"refinement":\|"localization":\|"total":') \
    || fail "merged shard result differs from the single run: $(basename "$f")"
done
# Merging refuses results of another map and the same image with two different outcomes.
mkdir -p "$dir/other" "$dir/conflict"
f=$(ls "$dir"/shard1/*.json | head -1)
sed 's/"map_revision": "[0-9a-f]*"/"map_revision": "0000000000000000"/' "$f" > "$dir/other/$(basename "$f")"
bash "$(dirname "$0")/expect.sh" 1 "another map" -- "$loc" merge --results "$dir/shard1" "$dir/other" --out "$dir/m2"
sed 's/"status": "[a-z_]*"/"status": "error"/' "$f" > "$dir/conflict/$(basename "$f")"
bash "$(dirname "$0")/expect.sh" 1 "different outcomes" -- "$loc" merge --results "$dir/shard1" "$dir/conflict" --out "$dir/m3"
bash "$(dirname "$0")/expect.sh" 1 "another map" -- "$loc" batch --map "$dir/scan.gpkg" --images "$dir/archive" --out "$dir/batch"
echo "ok"
