#!/usr/bin/env bash
# Overhead (drone) localization end to end on the embedded example scene: scans -> map (levels, wall-top segments,
# corners), georeferenced from the control points; the nadir drone photos (EXIF GPS, XMP altitude and gimbal)
# localized by shape matching and evaluated against the exact ground truth. Every image reported "localized" must be
# right (< 0.5 m, 2 deg); images against a map of another campus are never localized; bad inputs give clear statuses.
# Usage: overhead_localization.sh geoloc-synth geoloc-map geoloc-localize geoloc-dataset examples/make-example-scene.sh
set -euo pipefail
synth=$1; map=$2; loc=$3; ds=$4; make_scene=$5
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
expect() { bash "$(dirname "$0")/expect.sh" "$@"; }
bash "$make_scene" "$synth" "$dir/s" >/dev/null 2>&1
"$map" --log-level warning build --scans "$dir"/s/scans/*.las --out "$dir/map.gpkg" >/dev/null
"$map" --log-level warning georef --map "$dir/map.gpkg" --gcp "$dir/s/control_points.csv" >/dev/null
"$ds" --log-level warning synthetic --scene "$dir/s" --out "$dir/in" >/dev/null

check_eval() {  # results dir, minimum number within 0.15 m
  "$loc" eval --results "$1" --ground-truth "$dir/in/drone_poses.txt" --map "$dir/map.gpkg" | tee "$dir/eval.txt"
  awk -v need="$2" '$2 == "localized" { n++; if ($3 > 0.5 || $4 > 2) bad++; if ($3 < 0.15) good++ }
       END { if (bad > 0) { print "wrong poses reported as localized: " bad; exit 1 }
             if (good < need) { print "fewer than " need " images localized within 0.15 m: " good+0; exit 1 } }' "$dir/eval.txt"
}
set +e
"$loc" --log-level warning image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --image "$dir"/s/drone/*.jpg --out-dir "$dir/res"
code=$?
set -e
[ "$code" = 0 ] || [ "$code" = 2 ] || fail "localize exit code $code"
check_eval "$dir/res" 1
# The example's photos all look at mapped walls (the coverage line counts them by the true pose).
grep -Eq "over mapped walls .*: [0-3]/3 localized .*; 0 see no mapped wall" "$dir/eval.txt" || fail "coverage line of eval"
# ... and by the map corners each true view holds: the bins cover the 3 photos and add up to the localized count.
awk '/^localized [0-9]+\// { split($2, a, "/"); loc = a[1] + 0 }
     /by map corners in view at the true pose:/ { line = $0; sub(/.*pose:/, "", line); n = split(line, bins, ";")
       for (i = 1; i <= n; i++) { split(bins[i], kv, ": "); split(kv[2], lt, "/"); l += lt[1]; t += lt[2] + 0 } seen = 1 }
     END { if (!seen || t != 3 || l != loc) { print "corner bins: seen " seen+0 ", photos " t+0 ", localized " l+0 " of " loc+0; exit 1 } }' \
  "$dir/eval.txt" || fail "corners-in-view line of eval"
# Each photo's line ends with its own count, and the counts fall into the bins of the summary.
awk '/^drone_/ { if (match($0, /\[[0-9]+ map corners in view(, walls in one direction)?\]$/)) { c = substr($0, RSTART + 1) + 0; rows++
         b = c >= 4 ? ">= 4" : c >= 2 ? "2-3" : c ""; per[b]++ } }
     /by map corners in view at the true pose:/ { line = $0; sub(/.*pose: /, "", line); sub(/ localized$/, "", line); n = split(line, bins, "; ")
       for (i = 1; i <= n; i++) { split(bins[i], kv, ": "); split(kv[2], lt, "/"); want[kv[1]] = lt[2] + 0 } }
     END { if (rows != 3) { print "per-photo corner counts: " rows+0 " of 3 lines"; exit 1 }
           for (b in want) if (want[b] != per[b] + 0) { print "bin " b ": " per[b]+0 " lines, summary " want[b]; exit 1 } }' \
  "$dir/eval.txt" || fail "per-photo corners in view of eval"
# ... and by what the true view fixes (a corner or two wall directions; one direction only): the 3 photos again.
awk '/^localized [0-9]+\// { split($2, a, "/"); loc = a[1] + 0 }
     /by what the true view fixes:/ { if (match($0, /directions [0-9]+\/[0-9]+/)) { split(substr($0, RSTART + 11, RLENGTH - 11), x, "/"); l += x[1]; t += x[2] }
       if (match($0, /priors\) [0-9]+\/[0-9]+/)) { split(substr($0, RSTART + 8, RLENGTH - 8), y, "/"); l += y[1]; t += y[2] } seen = 1 }
     END { if (!seen || t != 3 || l != loc) { print "view line: seen " seen+0 ", photos " t+0 ", localized " l+0 " of " loc+0; exit 1 } }' \
  "$dir/eval.txt" || fail "what-the-view-fixes line of eval"
# ... and how honest the reported covariance was (error in units of the reported sigma), when a photo was localized.
if grep -Eq "^localized [1-9]" "$dir/eval.txt"; then
  grep -Eq "^position error / reported sigma \(worst axis\): median [0-9.]+, 90 % [0-9.]+; beyond 3 sigmas [0-9]+ of [1-9]" "$dir/eval.txt" ||
    fail "covariance line of eval"
fi
# Without a camera file the intrinsics come from the EXIF 35 mm equivalent focal length (26 mm: 1.1 % longer than
# the scene's camera, the millimetre's rounding), taken as known to 2 % and adjusted: every localized pose right
# (held exact, --focal-sigma 0, the heights were 0.4-1.5 m off at 8-12 reported sigmas).
"$loc" --log-level error image --mode overhead --map "$dir/map.gpkg" --image "$dir"/s/drone/*.jpg --out-dir "$dir/exif" >/dev/null 2>&1 || true
check_eval "$dir/exif" 1
fe=$(ls "$dir"/exif/*.json | head -1)
grep -q '"focal_sigma_rel": 0.02' "$fe" || fail "EXIF intrinsics: focal_sigma_rel 0.02 missing in $fe"
if grep -q '"status": "localized"' "$fe"; then
  grep -q '"focal_factor"' "$fe" && grep -q 'focal length estimated by the localizer' "$fe" || fail "EXIF intrinsics: the adjusted focal not reported in $fe"
fi
expect 1 "focal-sigma" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --image "$dir"/s/drone/drone_000.jpg --focal-sigma -0.1
f=$(ls "$dir"/res/*.json | head -1)
for key in status reason map_revision scores altitude_source chamfer_mean_px corner_inliers seconds; do grep -q "\"$key\"" "$f" || fail "$key missing in $f"; done
grep -q '"method": "overhead-multi-level"' "$f" || fail "method in $f"

# Without the GPS prior (the whole map is searched) and with the single-scale strategy: still never wrong.
"$loc" --log-level warning image --mode overhead --no-gps --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --image "$dir"/s/drone/*.jpg --out-dir "$dir/res_nogps" >/dev/null || true
check_eval "$dir/res_nogps" 0
"$loc" --log-level warning image --mode overhead --strategy single-scale --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --image "$dir"/s/drone/*.jpg --out-dir "$dir/res_single" >/dev/null || true
check_eval "$dir/res_single" 0
grep -q '"method": "overhead-single-scale"' "$dir"/res_single/*.json || fail "single-scale method"
# eval gives each refused pose's error and counts them (refused though right, or refused and wrong).
for r in res res_nogps res_single; do
  "$loc" eval --results "$dir/$r" --ground-truth "$dir/in/drone_poses.txt" --map "$dir/map.gpkg" > "$dir/eval_$r.txt"
  awk '/\(rejected pose [0-9.]+ m off\)/ { rows++ } /^  rejected poses: / { n = $3 + 0; seen = 1 }
       END { if (rows != n || (rows > 0) != (seen == 1)) { print "rejected rows " rows+0 ", summary " n+0; exit 1 } }' "$dir/eval_$r.txt" ||
    fail "rejected-pose lines of eval ($r)"
done

# Batch (two workers, resumable) and export for GIS.
"$loc" --log-level warning batch --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --images "$dir/s/drone" --out "$dir/batch.sqlite" --workers 2 >/dev/null || true
[ "$(sqlite3 "$dir/batch.sqlite" 'SELECT count(*) FROM geoloc_results')" = 3 ] || fail "batch results"
"$loc" --log-level warning batch --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --images "$dir/s/drone" --out "$dir/batch.sqlite" | grep -q "3 done before, 0 localized now" || fail "batch resume"
"$loc" export --results "$dir/batch.sqlite" --format GeoJSON --out "$dir/drone.geojson" >/dev/null
ogrinfo -so "$dir/drone.geojson" camera_poses | grep -q "Feature Count: 3" || fail "GeoJSON feature count"

# GPS errors as a slowly varying bias (--gps-correlation-time): a second pass retries refused photos with a fix
# corrected by a localized neighbour's error (the example's photos all localize: none to retry); ground mode refuses it.
"$loc" --log-level warning batch --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --images "$dir/s/drone" --out "$dir/batch_gm.sqlite" --gps-correlation-time 300 | grep -Eq "^GPS corrected by neighbours \(correlation time 300 s\): [0-9]+ refused photos retried" ||
  fail "batch --gps-correlation-time summary"
expect 1 "gps-correlation-time" -- "$loc" batch --map "$dir/map.gpkg" --images "$dir/s/drone" --out "$dir/batch_gm_ground.sqlite" --gps-correlation-time 300

# Registration from localized neighbours (--register-from-neighbours): 6 overlapping photos at 110-130 m; 4 localized
# by shape matching first, then all 6 with the chamfer gate closed (--max-chamfer 0.01: the 2 new ones refused, "no
# match"): the pass registers them from the 4 (method overhead-neighbours, every one right), and against the map of
# another campus (no photo localized) nothing is registered. Ground mode refuses the option.
"$synth" --log-level warning --out "$dir/nb" --seed 2026 --buildings 4 --stations 20 --drone-images 6 --drone-width 1600 \
  --drone-height 1200 --drone-altitude 110,130 --street-priors 0 --street-queries 0 >/dev/null
"$map" --log-level warning build --scans "$dir"/nb/scans/*.las --out "$dir/nb.gpkg" >/dev/null
"$ds" --log-level warning synthetic --scene "$dir/nb" --out "$dir/nb.in" >/dev/null
ls "$dir"/nb/drone/*.jpg > "$dir/nb_all.txt"; head -4 "$dir/nb_all.txt" > "$dir/nb_first.txt"
"$loc" --log-level error batch --mode overhead --map "$dir/nb.gpkg" --camera "$dir/nb.in/drone_cameras.txt" --images "$dir/nb_first.txt" \
  --out "$dir/nb.sqlite" --workers 2 | grep -q "4 localized now by 2 workers: 4 localized" || fail "neighbours: the first 4 photos"
"$loc" --log-level error batch --mode overhead --map "$dir/nb.gpkg" --camera "$dir/nb.in/drone_cameras.txt" --images "$dir/nb_all.txt" \
  --out "$dir/nb.sqlite" --workers 2 --max-chamfer 0.01 --register-from-neighbours > "$dir/nb.txt" 2>&1 || true
grep -q "2 localized now by 2 workers: 0 localized" "$dir/nb.txt" || fail "neighbours: the chamfer gate refuses the 2 new photos"
grep -q "^registration from neighbours: 2 tries, 2 photos localized" "$dir/nb.txt" || { cat "$dir/nb.txt"; fail "neighbours: 2 registered"; }
grep -Eq "^cross-check of few-corner poses with their neighbours: [0-9]+ checked, 0 replaced" "$dir/nb.txt" || { cat "$dir/nb.txt"; fail "neighbours: the cross-check"; }
[ "$(sqlite3 "$dir/nb.sqlite" "SELECT count(*) FROM geoloc_results WHERE json LIKE '%\"method\": \"overhead-neighbours\"%'")" = 2 ] || fail "neighbours: method"
"$loc" eval --results "$dir/nb.sqlite" --ground-truth "$dir/nb.in/drone_poses.txt" --map "$dir/nb.gpkg" > "$dir/nb_eval.txt"
awk '$2 == "localized" { n++; if ($3 > 0.5 || $4 > 2) bad++ } END { exit !(n == 6 && bad == 0) }' "$dir/nb_eval.txt" || { cat "$dir/nb_eval.txt"; fail "neighbours: 6 right poses"; }
# eval reports the covariance's honesty per method: the 2 registered poses apart from the 4 shape poses.
grep -Eq "^  overhead-neighbours: median [0-9.]+, 90 % [0-9.]+; beyond 3 sigmas [0-9]+ of 2$" "$dir/nb_eval.txt" &&
  grep -Eq "^  overhead-multi-level: median [0-9.]+, 90 % [0-9.]+; beyond 3 sigmas [0-9]+ of 4$" "$dir/nb_eval.txt" || { cat "$dir/nb_eval.txt"; fail "neighbours: eval by method"; }
expect 1 "register-from-neighbours" -- "$loc" batch --map "$dir/map.gpkg" --images "$dir/s/drone" --out "$dir/nb_ground.sqlite" --register-from-neighbours
# One localized photo only: its rays ended on the map's ground and roofs register the others (the default); with
# --neighbour-map-surfaces false (triangulated points only, 2 localized photos needed) nothing is tried.
head -1 "$dir/nb_all.txt" > "$dir/nb_one.txt"
"$loc" --log-level error batch --mode overhead --map "$dir/nb.gpkg" --camera "$dir/nb.in/drone_cameras.txt" --images "$dir/nb_one.txt" \
  --out "$dir/nb1.sqlite" --workers 2 | grep -q "1 localized now by 2 workers: 1 localized" || fail "neighbours: the first photo"
cp "$dir/nb1.sqlite" "$dir/nb1_off.sqlite"
"$loc" --log-level error batch --mode overhead --map "$dir/nb.gpkg" --camera "$dir/nb.in/drone_cameras.txt" --images "$dir/nb_all.txt" \
  --out "$dir/nb1_off.sqlite" --workers 2 --max-chamfer 0.01 --register-from-neighbours --neighbour-map-surfaces false > "$dir/nb1_off.txt" 2>&1 || true
grep -q "^registration from neighbours: 0 tries, 0 photos localized" "$dir/nb1_off.txt" || { cat "$dir/nb1_off.txt"; fail "neighbours: one photo, no surfaces"; }
"$loc" --log-level error batch --mode overhead --map "$dir/nb.gpkg" --camera "$dir/nb.in/drone_cameras.txt" --images "$dir/nb_all.txt" \
  --out "$dir/nb1.sqlite" --workers 2 --max-chamfer 0.01 --register-from-neighbours > "$dir/nb1.txt" 2>&1 || true
registered=$(sed -n 's/^registration from neighbours: [0-9]* tries, \([0-9]*\) photos localized.*/\1/p' "$dir/nb1.txt")
[ "${registered:-0}" -ge 3 ] || { cat "$dir/nb1.txt"; fail "neighbours: one photo and the map's surfaces registered ${registered:-0}"; }
"$loc" eval --results "$dir/nb1.sqlite" --ground-truth "$dir/nb.in/drone_poses.txt" --map "$dir/nb.gpkg" > "$dir/nb1_eval.txt"
awk '$2 == "localized" { n++; if ($3 > 0.5 || $4 > 2) bad++ } END { exit !(n >= 4 && bad == 0) }' "$dir/nb1_eval.txt" || { cat "$dir/nb1_eval.txt"; fail "neighbours: one photo, right poses"; }
# A survey strip (8 photos at 120 m, 80 % forward overlap), the first photo localized: the pass registers the others
# over two rounds, the second round's photos on the first round's, which rest on the first photo. Each registered
# pose keeps its error sources (pose.error_sources): a source naming another registered photo is that photo's own
# measurement (not its whole covariance: what it rests on is carried as the sources themselves), and the sources sum
# to the pose's covariance. The pass resumed round by round (--neighbour-rounds 1, run again) reads them back and
# gives the poses and sigmas of one run.
"$synth" --log-level warning --out "$dir/sv" --seed 2026 --buildings 4 --stations 20 --drone-images 8 --drone-width 1600 \
  --drone-height 1200 --drone-altitude 110,130 --drone-survey 0.8,0.6 --street-priors 0 --street-queries 0 >/dev/null
"$map" --log-level warning build --scans "$dir"/sv/scans/*.las --out "$dir/sv.gpkg" >/dev/null
"$ds" --log-level warning synthetic --scene "$dir/sv" --out "$dir/sv.in" >/dev/null
ls "$dir"/sv/drone/*.jpg > "$dir/sv_all.txt"; head -1 "$dir/sv_all.txt" > "$dir/sv_one.txt"
sv_batch() {  # results file, images list, options...
  local out=$1 list=$2; shift 2
  "$loc" --log-level warning batch --mode overhead --map "$dir/sv.gpkg" --camera "$dir/sv.in/drone_cameras.txt" --images "$list" --out "$out" --workers 2 "$@"
}
sv_batch "$dir/sv.sqlite" "$dir/sv_one.txt" 2>/dev/null | grep -q "1 localized now by 2 workers: 1 localized" || fail "survey: the first photo"
cp "$dir/sv.sqlite" "$dir/sv_step.sqlite"; cp "$dir/sv.sqlite" "$dir/sv_nogps.sqlite"
sv_batch "$dir/sv.sqlite" "$dir/sv_all.txt" --max-chamfer 0.01 --register-from-neighbours > "$dir/sv.txt" 2>&1 || true
grep -q "^registered from neighbours, round 2: [0-9]* refused photos tried, [1-9]" "$dir/sv.txt" || { cat "$dir/sv.txt"; fail "survey: no second round"; }
for step in 1 2 3 4; do
  sv_batch "$dir/sv_step.sqlite" "$dir/sv_all.txt" --max-chamfer 0.01 --register-from-neighbours --neighbour-rounds 1 > "$dir/sv_step.txt" 2>&1 || true
  ! grep -q "left out of the registration" "$dir/sv_step.txt" || { cat "$dir/sv_step.txt"; fail "survey: a registered result not read back"; }
  grep -q "^registration from neighbours: [0-9]* tries, 0 photos localized" "$dir/sv_step.txt" && break
done
python3 - "$dir/sv.sqlite" "$dir/sv_step.sqlite" <<'PY' || fail "survey: the error sources"
import json, os, sqlite3, sys
def load(path):
    return {os.path.basename(i): json.loads(j) for i, j in sqlite3.connect(path).execute("SELECT image, json FROM geoloc_results")}
one, step = load(sys.argv[1]), load(sys.argv[2])
assert sorted(one) == sorted(step) and len(one) == 8, (sorted(one), sorted(step))
registered = {n: r for n, r in one.items() if r.get("method") == "overhead-neighbours"}
assert len(registered) == 7 and any(r["registered_from"]["round"] == 2 for r in registered.values()), [(n, r["status"]) for n, r in one.items()]
def mul(a, b): return [[sum(a[i][k] * b[k][j] for k in range(6)) for j in range(6)] for i in range(6)]
def mat(v): return [v[6 * r:6 * r + 6] for r in range(6)]
def close(a, b, tol): return max(abs(x - y) for x, y in zip(a, b)) <= tol * max(1e-12, max(abs(y) for y in b))
for n, r in registered.items():
    src = {k["id"]: k for k in r["pose"]["error_sources"]}
    total = [0.0] * 36
    for k in src.values():
        s, c = mat(k["sensitivity"]), mat(k["covariance"])
        t = mul(mul(s, c), [list(x) for x in zip(*s)])
        total = [a + b for a, b in zip(total, sum(t, []))]
    assert close(total, r["pose"]["covariance_w_rad_centre_m"], 1e-6), n + ": the sources do not sum to the covariance"
    for q, k in src.items():
        if q == n or q not in registered: continue
        own = {x["id"]: x for x in registered[q]["pose"]["error_sources"]}
        assert close(k["covariance"], own[q]["covariance"], 1e-9), n + ": source " + q + " is not its own measurement"
        assert set(own) <= set(src), n + ": misses sources of " + q + ": " + str(set(own) - set(src))
    s1, s2 = r["pose"]["sigma_position_max_m"], step[n]["pose"]["sigma_position_max_m"]
    assert step[n]["status"] == "localized" and abs(s1 - s2) <= 1e-6 * s1, (n, s1, s2)
PY
# A result whose sources no longer sum to its covariance (an edited file) is left out, named, not used.
cp "$dir/sv.sqlite" "$dir/sv_bad.sqlite"
sqlite3 "$dir/sv_bad.sqlite" "UPDATE geoloc_results SET json = json_set(json, '\$.pose.error_sources[0].covariance[0]', 99.0) WHERE image LIKE '%drone_001.jpg'"
sv_batch "$dir/sv_bad.sqlite" "$dir/sv_all.txt" --register-from-neighbours > "$dir/sv_bad.txt" 2>&1 || true
grep -q "drone_001.jpg: left out of the registration from neighbours (.*pose.error_sources" "$dir/sv_bad.txt" || { cat "$dir/sv_bad.txt"; fail "survey: edited sources"; }
"$loc" eval --results "$dir/sv.sqlite" --ground-truth "$dir/sv.in/drone_poses.txt" --map "$dir/sv.gpkg" > "$dir/sv_eval.txt"
awk '$2 == "localized" { n++; if ($3 > 0.6 || $4 > 2) bad++ } END { exit !(n == 8 && bad == 0) }' "$dir/sv_eval.txt" || { cat "$dir/sv_eval.txt"; fail "survey: right poses"; }

# Without GPS fixes (--no-gps) the candidates come from retrieval (the localized photos sharing the most SIFT
# descriptors; no capture time needed): the same 7 registered, every one right.
sv_batch "$dir/sv_nogps.sqlite" "$dir/sv_all.txt" --no-gps --max-chamfer 0.01 --register-from-neighbours > "$dir/sv_nogps.txt" 2>&1 || true
grep -q "^registration from neighbours: [0-9]* tries, 7 photos localized" "$dir/sv_nogps.txt" || { cat "$dir/sv_nogps.txt"; fail "survey without GPS: 7 registered"; }
[ "$(sqlite3 "$dir/sv_nogps.sqlite" "SELECT count(*) FROM geoloc_results WHERE json_extract(json, '\$.registered_from.candidates_by') = 'retrieval'")" = 7 ] ||
  fail "survey without GPS: candidates by retrieval"
"$loc" eval --results "$dir/sv_nogps.sqlite" --ground-truth "$dir/sv.in/drone_poses.txt" --map "$dir/sv.gpkg" > "$dir/sv_nogps_eval.txt"
awk '$2 == "localized" { n++; if ($3 > 0.6 || $4 > 2) bad++ } END { exit !(n == 8 && bad == 0) }' "$dir/sv_nogps_eval.txt" || { cat "$dir/sv_nogps_eval.txt"; fail "survey without GPS: right poses"; }
expect 1 "neighbour-candidates" -- "$loc" batch --mode overhead --map "$dir/sv.gpkg" --images "$dir/sv_all.txt" --out "$dir/sv_x.sqlite" --register-from-neighbours --neighbour-candidates nearest

# Honest failure: the same photos against the map of another campus (same place on Earth) are never localized.
"$synth" --log-level warning --out "$dir/other" --seed 5 --buildings 4 --stations 10 --drone-images 0 --street-priors 0 --street-queries 0 >/dev/null
"$map" --log-level warning build --scans "$dir"/other/scans/*.las --out "$dir/other.gpkg" >/dev/null
"$map" --log-level warning georef --map "$dir/other.gpkg" --gcp "$dir/other/control_points.csv" >/dev/null
set +e
out=$("$loc" --log-level warning image --mode overhead --map "$dir/other.gpkg" --camera "$dir/in/drone_cameras.txt" --image "$dir"/s/drone/*.jpg 2>&1)
set -e
echo "$out" | grep -q "0/3 localized" || { echo "$out"; fail "images over another campus were localized"; }
"$loc" --log-level error batch --mode overhead --map "$dir/other.gpkg" --camera "$dir/nb.in/drone_cameras.txt" --images "$dir/nb_all.txt" \
  --out "$dir/nb_other.sqlite" --workers 2 --register-from-neighbours > "$dir/nb_other.txt" 2>&1 || true
grep -q "6 localized now by 2 workers: 0 localized" "$dir/nb_other.txt" && grep -q "^registration from neighbours: 0 tries, 0 photos localized" "$dir/nb_other.txt" ||
  { cat "$dir/nb_other.txt"; fail "neighbours: photos over another campus registered"; }

# Bad input: clear statuses, no crash.
img="$dir/s/drone/drone_000.jpg"
expect 2 "below the highest roof" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" --image "$img" --altitude 12
cp "$img" "$dir/oblique.jpg"
exiftool -q -overwrite_original -XMP-drone-dji:GimbalPitchDegree=-40 "$dir/oblique.jpg"
expect 2 "oblique photo" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" --image "$dir/oblique.jpg"
python3 "$(dirname "$0")/grey_png.py" 1600 1200 "$dir/fog.png"  # a uniform grey photo (fog)
expect 2 "no edges" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" --image "$dir/fog.png" --altitude 100
exiftool -q -all= -o "$dir/no_exif.jpg" "$img"
exiftool -q -s -s -s -GPSLatitude -RelativeAltitude "$dir/no_exif.jpg" | grep -q . && fail "exiftool left metadata in no_exif.jpg"
expect 2 "altitude.*give --altitude" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" --image "$dir/no_exif.jpg"

# A camera without a link to the flight controller: photos with a capture time and no position tags, and the
# drone's flight log (AirData CSV) beside them. The same photos (same seed) localize as well from the log.
"$synth" --log-level warning --out "$dir/flog" --seed 2026 --buildings 4 --stations 20 --drone-images 3 --drone-width 1600 \
  --drone-height 1200 --street-priors 0 --street-queries 0 --control-points 8 --drone-flight-log true --drone-position-tags false >/dev/null
cmp -s <(exiftool -q -s -s -s -GPSLatitude -RelativeAltitude "$dir/flog/drone/drone_000.jpg") /dev/null || fail "position tags in the flight-log photos"
expect 2 "altitude.*--flight-log" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" --image "$dir/flog/drone/drone_000.jpg"
expect 2 "OffsetTimeOriginal.*--photo-utc-offset" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --image "$dir/flog/drone/drone_000.jpg" --flight-log "$dir/flog/flight_log.csv"
expect 2 "outside the log" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --image "$dir/flog/drone/drone_000.jpg" --flight-log "$dir/flog/flight_log.csv" --photo-utc-offset 3
"$loc" --log-level warning image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" --image "$dir"/flog/drone/*.jpg \
  --flight-log "$dir/flog/flight_log.csv" --photo-utc-offset 1 --out-dir "$dir/res_log" >/dev/null || true
check_eval "$dir/res_log" "$(awk '$2 == "localized" && $3 < 0.15 { n++ } END { print n+0 }' "$dir/eval_res.txt")"
grep -q '"altitude_source": "flight log height above take-off' "$dir/res_log/drone_000.json" || fail "altitude source of a flight-log photo"
grep -q '"filled": \[' "$dir/res_log/drone_000.json" || fail "flight_log block of a flight-log photo"
# A photo with its own tags is not matched to the log (no capture-time offset needed): an archive may mix both.
expect 0 "drone_000.jpg  localized" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --image "$img" --flight-log "$dir/flog/flight_log.csv"
printf 'time_utc,lat_deg\n' > "$dir/bad_log.csv"
expect 1 "bad_log.csv.*lon_deg" -- "$loc" image --mode overhead --map "$dir/map.gpkg" --camera "$dir/in/drone_cameras.txt" \
  --image "$dir/flog/drone/drone_000.jpg" --flight-log "$dir/bad_log.csv" --photo-utc-offset 1
echo "overhead localization: ok"
