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
"$map" --log-level warning georef --map "$dir/scan.gpkg" --gcp "$dir/s/control_points.csv" >/dev/null
"$ds" synthetic --scene "$dir/s" --out "$dir/in" >/dev/null
"$map" --log-level warning add-images --map "$dir/scan.gpkg" --out "$dir/map.gpkg" --input-frame scans \
  --images "$dir/s/street" --image-list "$dir/in/street-prior_images.txt" --poses "$dir/in/street-prior_poses.txt" \
  --camera "$dir/in/street_cameras.txt" --cloud "$dir"/s/scans/*.las --stations "$dir/in/stations.csv" > "$dir/add.txt"
grep -q "with a 3D point" "$dir/add.txt" || fail "add-images summary"; cat "$dir/add.txt"
# The same map from one thread: every table but the provenance (command line, time) is identical (the randomized
# kd-trees of the multi-view check are seeded per image, not drawn from whichever thread built them).
"$map" --log-level warning add-images --map "$dir/scan.gpkg" --out "$dir/map_t1.gpkg" --input-frame scans --threads 1 \
  --images "$dir/s/street" --image-list "$dir/in/street-prior_images.txt" --poses "$dir/in/street-prior_poses.txt" \
  --camera "$dir/in/street_cameras.txt" --cloud "$dir"/s/scans/*.las --stations "$dir/in/stations.csv" > /dev/null
sums() { sqlite3 "$1" "SELECT layer, sha256 FROM geoloc_checksums WHERE layer != 'provenance' ORDER BY layer"; }
[ "$(sums "$dir/map.gpkg")" = "$(sums "$dir/map_t1.gpkg")" ] || fail "add-images differs with --threads 1: $(diff <(sums "$dir/map.gpkg") <(sums "$dir/map_t1.gpkg") | tr '\n' ' ')"
[ "$(sums "$dir/map.gpkg" | grep -c keypoints)" = 1 ] || fail "no keypoints checksum in $(sums "$dir/map.gpkg")"
# The descriptor index is stored in the map (format 1.1) and read, not built, by the localizer.
grep -q "with the descriptor index" "$dir/add.txt" || fail "add-images stores the descriptor index"
# The cloud projected with the poses bounds what ray casting can give: at least the share that got a point.
"$map" eval-keypoints --map "$dir/map.gpkg" --cloud "$dir"/s/scans/*.las --cloud-frame scans > "$dir/evk.txt"
# (The laser's points only: add-images also triangulates keypoints from the other priors, which the cloud bounds not.)
python3 - "$dir/evk.txt" "$dir/add.txt" <<'PY' || fail "eval-keypoints --cloud: $(cat "$dir/evk.txt")"
import re, sys
t = open(sys.argv[1]).read(); a = open(sys.argv[2]).read()
cov = float(re.search(r"cloud coverage: .*\(([0-9.]+) %\) have one within", t).group(1))
m = re.search(r"(\d+) keypoints, (\d+) with a 3D point", a)
keypoints, with_point = int(m.group(1)), int(m.group(2))
triangulated = int(re.search(r"(\d+) triangulated from other prior images", a).group(1))
laser = 100.0 * (with_point - triangulated) / keypoints
assert with_point > triangulated > 0 and cov >= laser, (cov, laser, triangulated)
PY
# Held-out images (the queries: not in the map, their exact poses in the scans' frame): the matches that lie on
# their epipolar line reproject within 2 px (98.4 % measured; the synthetic facades' repeated windows make the
# off-epipolar mismatches, counted apart).
"$map" eval-keypoints --map "$dir/map.gpkg" --check-images "$dir/s/street" --check-list "$dir/in/street-query_images.txt" \
  --check-poses "$dir/in/street-query_poses.txt" --check-camera "$dir/in/street_cameras.txt" --check-frame scans > "$dir/held.txt"
python3 - "$dir/held.txt" <<'PY' || fail "eval-keypoints --check-images: $(tail -4 "$dir/held.txt")"
import re, sys
t = open(sys.argv[1]).read()
m = re.search(r"held out \(6 images.*\n  of those, \d+ lie .* of the other (\d+), ([0-9.]+) % reproject within", t)
assert m and int(m.group(1)) > 1000 and float(m.group(2)) >= 95, m and m.groups()
PY
# A map against itself: every depth ratio is 1.
"$map" eval-keypoints --map "$dir/map.gpkg" --compare-map "$dir/map.gpkg" > "$dir/cmp.txt"
grep -q "12 common images" "$dir/cmp.txt" || fail "compare-map: $(head -3 "$dir/cmp.txt")"
[ "$(grep -cE '^  [0-9]+.* m: ' "$dir/cmp.txt")" -ge 1 ] || fail "compare-map printed no depth bin"
! grep -E "^  [0-9]+.* m: " "$dir/cmp.txt" | grep -vq "10 % 1, median 1, 90 % 1" || fail "compare-map ratios: $(grep -E '^  ' "$dir/cmp.txt")"
[ "$(sqlite3 "$dir/map.gpkg" 'SELECT num_bytes > 0 FROM geoloc_descriptor_index')" = 1 ] || fail "stored index"
# fill-points needs a keypoint map to take points from: the scan map has none (a clear error, nothing written).
if "$map" fill-points --map "$dir/map.gpkg" --from "$dir/scan.gpkg" --out "$dir/filled.gpkg" > "$dir/fill.txt" 2>&1; then fail "fill-points from a map without keypoints"; fi
grep -q "scan.gpkg.*keypoints.*no keypoints to take points from" "$dir/fill.txt" || fail "fill-points error: $(cat "$dir/fill.txt")"
[ ! -e "$dir/filled.gpkg" ] || fail "fill-points wrote a package after an error"
"$loc" --log-level debug image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/s/street/query_000.jpg" > "$dir/idx.txt" 2>&1 || true
grep -q "descriptor index read from the map" "$dir/idx.txt" || fail "the localizer did not read the stored index"
"$map" --log-level warning index --map "$dir/map.gpkg" --trees 2 --out "$dir/map2.gpkg" | grep -q "unchanged" || fail "index keeps the revision"
"$loc" --log-level info image --map "$dir/map2.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/s/street/query_000.jpg" > "$dir/idx2.txt" 2>&1 || true
grep -q "descriptor index built.*other build options" "$dir/idx2.txt" || fail "an index of other options must be rebuilt"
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
# Unknown focal length: a camera file 25 % off, --estimate-focal recovers it (within 5 %) and every localized pose
# stays within 0.5 m.
awk '/^#/ { print; next } { $5 *= 1.25; $6 *= 1.25; print }' "$dir/in/street_cameras.txt" > "$dir/badfocal.txt"
"$loc" --log-level warning image --map "$dir/map.gpkg" --camera "$dir/badfocal.txt" --estimate-focal \
  --image $(sed "s|^|$dir/s/street/|" "$dir/in/street-query_images.txt") --out-dir "$dir/res_focal" >/dev/null || true
"$loc" eval --results "$dir/res_focal" --ground-truth "$dir/in/street-query_poses.txt" > "$dir/eval_focal.txt"
awk '$2 == "localized" { n++; if ($3 > 0.5) bad++ } END { if (n < 2 || bad > 0) { print "estimate-focal: " n+0 " localized, " bad+0 " off"; exit 1 } }' "$dir/eval_focal.txt"
python3 - "$dir/res_focal" "$(awk '!/^#/ { print $5; exit }' "$dir/in/street_cameras.txt")" <<'PY'
import glob, json, sys
f_true = float(sys.argv[2])
for path in glob.glob(sys.argv[1] + "/*.json"):
    j = json.load(open(path))
    if j["status"] != "localized": continue
    f = j["scores"]["focal_px"]
    assert abs(f / f_true - 1) < 0.05, f"{path}: focal {f:.1f} px, true {f_true}"
    assert abs(j["camera"]["params"][0] - f) < 1e-6 and "estimated" in j["camera_source"], path
PY

# The JSON result carries status, reason, map revision, covariance and the Earth pose.
f=$(ls "$dir"/res/*.json | head -1)
for key in status reason map_revision num_inliers reference_images seconds; do grep -q "\"$key\"" "$f" || fail "$key missing in $f"; done

# GIS export read back by ogrinfo: one feature per query, WGS84; localized ones carry lat/lon.
"$loc" export --results "$dir/res" --format GeoJSON --out "$dir/poses.geojson" >/dev/null
n=$(ls "$dir"/res/*.json | wc -l)
ogrinfo -so "$dir/poses.geojson" camera_poses | grep -q "Feature Count: $n" || fail "GeoJSON feature count"
ogrinfo -so "$dir/poses.geojson" camera_poses | grep -q 'WGS 84' || fail "GeoJSON CRS"
"$loc" export --results "$dir/res" --format KML --out "$dir/poses.kml" >/dev/null
ogrinfo -al "$dir/poses.kml" > "$dir/kml.txt"; grep -q "status (String) = localized" "$dir/kml.txt" || fail "KML status field"

# Bad input: clear messages, no crash.
bash "$(dirname "$0")/expect.sh" 1 "without a pose" -- "$map" add-images --map "$dir/scan.gpkg" --out "$dir/x.gpkg" \
  --images "$dir/s/street" --poses "$dir/in/street-prior_poses.txt" --camera "$dir/in/street_cameras.txt" --cloud "$dir"/s/scans/station_000.las
printf '1 FISHEYE_X 1280 720 1000 640 360\n' > "$dir/badcam.txt"
bash "$(dirname "$0")/expect.sh" 1 "FISHEYE_X" -- "$map" add-images --map "$dir/scan.gpkg" --out "$dir/x.gpkg" \
  --images "$dir/s/street" --image-list "$dir/in/street-prior_images.txt" --poses "$dir/in/street-prior_poses.txt" --camera "$dir/badcam.txt" --cloud "$dir"/s/scans/station_000.las
bash "$(dirname "$0")/expect.sh" 1 "scan.gpkg.*needs a map with prior images" -- "$loc" image --map "$dir/scan.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/s/street/query_000.jpg"
python3 "$(dirname "$0")/grey_png.py" 1280 720 "$dir/grey.png"
bash "$(dirname "$0")/expect.sh" 2 "too few features" -- "$loc" image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/grey.png"
mkdir -p "$dir/same_name"; cp "$dir/s/street/query_000.jpg" "$dir/same_name/query_000.jpg"
bash "$(dirname "$0")/expect.sh" 1 "file names.*both would write query_000.json" -- "$loc" image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" \
  --image "$dir/s/street/query_000.jpg" "$dir/same_name/query_000.jpg" --out-dir "$dir/same_name_res"
head -c 2000 "$dir/s/street/query_000.jpg" > "$dir/truncated.jpg"
bash "$(dirname "$0")/expect.sh" 2 "truncated" -- "$loc" image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/truncated.jpg"
: > "$dir/empty.jpg"
bash "$(dirname "$0")/expect.sh" 2 "0 bytes" -- "$loc" image --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --image "$dir/empty.jpg"
# Batch over a directory with a zero-byte file and a non-image: per-image statuses, resume, shards equal to one run.
mkdir -p "$dir/archive"
cp "$dir"/s/street/query_*.jpg "$dir/archive/"; : > "$dir/archive/zero.jpg"; echo "notes" > "$dir/archive/readme.txt"
set +e
"$loc" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --images "$dir/archive" --out "$dir/batch.sqlite" --workers 2 > "$dir/batch.txt"
code=$?
set -e
cat "$dir/batch.txt"
[ "$code" = 2 ] || fail "batch exit code $code (expected 2: the zero-byte file)"
grep -q "error: .*zero.jpg.*0 bytes" "$dir/batch.txt" || fail "zero-byte file status"
nimg=$(( $(ls "$dir"/s/street/query_*.jpg | wc -l) + 1 ))
[ "$(sqlite3 "$dir/batch.sqlite" 'SELECT count(DISTINCT key) FROM geoloc_results')" = "$nimg" ] || fail "one result per image"
[ "$(sqlite3 "$dir/batch.sqlite" "SELECT value FROM geoloc_results_meta WHERE key = 'format_version'")" = "1.0" ] || fail "format version"
"$loc" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --images "$dir/archive" --out "$dir/batch.sqlite" | grep -q "done before, 0 localized now" || fail "resume"
# Four shards through GNU parallel (as on several hosts with --sshlogin), each into its own file, then merged:
# the merged results equal the single run's, timings aside.
command -v parallel >/dev/null || fail "GNU parallel is not installed (tools/install-deps.sh installs it)"
parallel --will-cite -j 4 "$loc" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" \
  --images "$dir/archive" --out "$dir/shard{}.sqlite" --shard {}/4 --workers 1 ">/dev/null" ::: 1 2 3 4 || true
"$loc" merge --results "$dir"/shard1.sqlite "$dir"/shard2.sqlite "$dir"/shard3.sqlite "$dir"/shard4.sqlite --out "$dir/shards.sqlite" | tee "$dir/merge.txt"
grep -q "into $nimg images" "$dir/merge.txt" || fail "merged count"
strip() { sqlite3 "$1" "SELECT key, status, json FROM geoloc_results ORDER BY key" | grep -v '"seconds"\|"features":\|"matching[a-z_]*":\|"pnp":\|"refinement":\|"localization":\|"total":\|"lines":'; }
cmp -s <(strip "$dir/batch.sqlite") <(strip "$dir/shards.sqlite") || { diff <(strip "$dir/batch.sqlite") <(strip "$dir/shards.sqlite") | head; fail "merged shards differ from the single run"; }
# Merging refuses results of another map and the same image with two different outcomes.
cp "$dir/shard1.sqlite" "$dir/other.sqlite"
sqlite3 "$dir/other.sqlite" "UPDATE geoloc_results SET json = replace(json, (SELECT value FROM geoloc_results_meta WHERE key='map_revision'), '0000000000000000'); UPDATE geoloc_results_meta SET value = '0000000000000000' WHERE key = 'map_revision'"
bash "$(dirname "$0")/expect.sh" 1 "another map" -- "$loc" merge --results "$dir/shard1.sqlite" "$dir/other.sqlite" --out "$dir/m2.sqlite"
cp "$dir/shard1.sqlite" "$dir/conflict.sqlite"
sqlite3 "$dir/conflict.sqlite" "UPDATE geoloc_results SET status = 'error', json = replace(json, '\"status\": \"localized\"', '\"status\": \"error\"') WHERE status = 'localized'"
bash "$(dirname "$0")/expect.sh" 1 "different outcomes" -- "$loc" merge --results "$dir/shard1.sqlite" "$dir/conflict.sqlite" --out "$dir/m3.sqlite"
bash "$(dirname "$0")/expect.sh" 1 "another map" -- "$loc" batch --map "$dir/scan.gpkg" --images "$dir/archive" --out "$dir/batch.sqlite"
sqlite3 "$dir/newer.sqlite" "PRAGMA application_id = 1196184147; CREATE TABLE geoloc_results_meta (key TEXT PRIMARY KEY, value TEXT); CREATE TABLE geoloc_results (key TEXT PRIMARY KEY, image TEXT, status TEXT, json TEXT, written_utc TEXT); INSERT INTO geoloc_results_meta VALUES ('format', 'geoloc-results'), ('format_version', '2.0'), ('map_revision', 'abc');"
bash "$(dirname "$0")/expect.sh" 1 "newer.sqlite.*format_version.*2.0.*newer geoloc" -- "$loc" export --results "$dir/newer.sqlite" --format CSV --out "$dir/x.csv"
echo "not sqlite" > "$dir/notes.sqlite"
bash "$(dirname "$0")/expect.sh" 1 "notes.sqlite.*not a geoloc results file" -- "$loc" batch --map "$dir/map.gpkg" --images "$dir/archive" --out "$dir/notes.sqlite"

# Exports of the batch for GIS and photogrammetry tools, each read back by the tool that imports it.
"$loc" export --results "$dir/batch.sqlite" --format Shapefile --out "$dir/shp" >/dev/null
ogrinfo -so "$dir/shp" camera_poses | grep -q "Feature Count: $nimg" || fail "Shapefile feature count"
ogrinfo -so "$dir/shp" camera_poses | grep -q "sigma_pos: Real" || fail "Shapefile sigma field"
"$loc" export --results "$dir/batch.sqlite" --format GPKG --crs UTM:31N --out "$dir/poses.gpkg" >/dev/null
ogrinfo -so "$dir/poses.gpkg" camera_poses | grep -q "UTM zone 31N" || fail "GPKG CRS"
bash "$(dirname "$0")/expect.sh" 1 "cannot hold camera" -- "$loc" export --results "$dir/batch.sqlite" --format GPKG --crs UTM:35N --out "$dir/far.gpkg"
"$loc" export --results "$dir/batch.sqlite" --format KML --out "$dir/batch.kml" >/dev/null
grep -q "<Camera>" "$dir/batch.kml" && grep -q "<tilt>" "$dir/batch.kml" || fail "KML camera views"
ogrinfo -so "$dir/batch.kml" camera_poses | grep -q "Feature Count: $nimg" || fail "KML feature count"
nloc=$(sqlite3 "$dir/batch.sqlite" "SELECT count(*) FROM geoloc_results WHERE status = 'localized'")
"$loc" export --results "$dir/batch.sqlite" --format COLMAP --out "$dir/colmap" >/dev/null
mkdir -p "$dir/colmap_bin"
QT_QPA_PLATFORM=offscreen colmap model_converter --input_path "$dir/colmap" --output_path "$dir/colmap_bin" --output_type BIN >/dev/null 2>&1 \
  || fail "colmap model_converter cannot read the COLMAP export"
[ -s "$dir/colmap_bin/images.bin" ] || fail "COLMAP binary images"
"$loc" eval --results "$dir/colmap" --ground-truth "$dir/in/street-query_poses.txt" | grep -q "localized $nloc/" || fail "COLMAP export re-read by eval"
# A COLMAP model as ground truth: the export evaluated against itself has zero errors.
"$loc" eval --results "$dir/batch.sqlite" --ground-truth "$dir/colmap" > "$dir/selfeval.txt"
grep -q "position error m: median 0\.0000, mean 0\.0000" "$dir/selfeval.txt" || { cat "$dir/selfeval.txt"; fail "COLMAP model as ground truth"; }
"$loc" export --results "$dir/batch.sqlite" --format kapture --out "$dir/kapture" >/dev/null
head -1 "$dir/kapture/sensors/trajectories.txt" | grep -q "# kapture format: 1.1" || fail "kapture header"
[ "$(grep -vc '^#' "$dir/kapture/sensors/trajectories.txt")" = "$nloc" ] || fail "kapture trajectories"
"$loc" export --results "$dir/batch.sqlite" --format OPK --out "$dir/poses.opk" >/dev/null
head -1 "$dir/poses.opk" | grep -q "^imageName X Y Z Omega Phi Kappa$" || fail "OPK header"
[ "$(( $(wc -l < "$dir/poses.opk") - 1 ))" = "$nloc" ] || fail "OPK rows"
# EXIF write-back into copies: originals untouched, the copies carry GPS and yaw/pitch/roll (read by exiftool).
before=$(sha256sum "$dir"/archive/query_*.jpg)
"$loc" export --results "$dir/batch.sqlite" --format EXIF --out "$dir/tagged" >/dev/null
[ "$before" = "$(sha256sum "$dir"/archive/query_*.jpg)" ] || fail "originals changed by the EXIF export"
img=$(sqlite3 "$dir/batch.sqlite" "SELECT key FROM geoloc_results WHERE status = 'localized' ORDER BY key LIMIT 1")
lat=$(sqlite3 "$dir/batch.sqlite" "SELECT json_extract(json, '$.geo.lat_deg') FROM geoloc_results WHERE key = '$img'")
exiftool -n -s3 -GPSLatitude "$dir/tagged/$img" | awk -v l="$lat" '{ d = $1 - l; if (d < 0) d = -d; exit !(d < 1e-7) }' || fail "EXIF GPSLatitude"
exiftool -s3 -GPSImgDirectionRef -XMP-geoloc:Yaw -XMP-geoloc:Pitch "$dir/tagged/$img" | head -1 | grep -q "True North" || fail "EXIF GPSImgDirectionRef"
[ "$(exiftool -s3 -XMP-geoloc:Pitch "$dir/tagged/$img")" != "" ] || fail "XMP pitch"
# --in-place: the archive's own files get the tags (each replaced atomically).
"$loc" export --results "$dir/batch.sqlite" --format EXIF --in-place >/dev/null
[ "$before" != "$(sha256sum "$dir"/archive/query_*.jpg)" ] || fail "--in-place wrote nothing"
exiftool -n -s3 -GPSLatitude "$dir/archive/$img" | awk -v l="$lat" '{ d = $1 - l; if (d < 0) d = -d; exit !(d < 1e-7) }' || fail "in-place GPSLatitude"
bash "$(dirname "$0")/expect.sh" 1 "would overwrite the originals" -- "$loc" export --results "$dir/batch.sqlite" --format EXIF --out "$dir/archive"
# Evaluation plots: an error CDF and a plan view (PNG and SVG).
"$loc" eval --results "$dir/batch.sqlite" --ground-truth "$dir/in/street-query_poses.txt" --map "$dir/map.gpkg" --plots "$dir/plots" > "$dir/eval2.txt"
for f in error_cdf.png error_cdf.svg plan_view.png plan_view.svg; do [ -s "$dir/plots/$f" ] || fail "plot $f"; done
grep -q "<svg" "$dir/plots/plan_view.svg" || fail "SVG plan view"
echo "ok"
