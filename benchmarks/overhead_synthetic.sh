#!/usr/bin/env bash
# Overhead (drone) localization on synthetic scenes with exact ground truth (issue 8's targets), one table per run:
#   A. procedural campus, altitudes 30-150 m, tilt up to 5 deg, GPS sigma 3 m: with GPS, and without (whole map);
#      A1. the same photos with GPS sigma 5 m (fixes up to 10 m off and beyond; their errors are printed);
#      A3. the same photos without position tags, their priors from the drone's flight log (hovering, flying through,
#          whole-second capture times with and without the log's photo events);
#      A2. the same on two more campuses (seeds 21 and 31), not the scenes the defaults were first set on;
#   B. multi-level vs single-scale at 30-50 m over buildings of 15-25 m; B2. two more such scenes (seeds 22, 32);
#      B3. B's photos with GPS errors correlated in time, corrected by localized neighbours (and wrongly assumed so);
#      B4. B's scenes with the registration from localized neighbours (--register-from-neighbours);
#   C. surveys (a low one with GPS and without, the campus without) by shape matching alone and with the registration;
#      real buildings from CityJSON (Rotterdam LoD2), ground-scanned and flown over (seed 13; and seed 23);
#   D. speed: 4000 x 2250 photos, 3 levels, no GPS, a 200 x 200 m search window, one core;
#   E. FDCM vs brute-force chamfer matching on the same search (Google Benchmark kernel).
# The drone gimbals of every scene report their tilt (pitch, roll) with a 0.1 deg error per axis, as a real
# gimbal's attitude does (GIMBAL_TILT_SIGMA=0: exact, as before session 16; scenes are cached by name in WORK_DIR,
# so give another WORK_DIR for another value). The localizer's --tilt-sigma stays at its default, 0.2 deg. Every run
# states the altitude's accuracy as the scenes' XMP RelativeAltitude has it, 0.3 m (ALTITUDE_SIGMA; the localizer's
# default, for a drone whose barometer and take-off height nobody stated, is 1 m).
# Usage: [GIMBAL_TILT_SIGMA=0.1] [ALTITUDE_SIGMA=0.3] benchmarks/overhead_synthetic.sh BUILD_DIR [WORK_DIR]   (about 30 minutes on 2 cores)
set -euo pipefail
build=${1:-build}; work=${2:-$(mktemp -d)}
gimbal_tilt_sigma=${GIMBAL_TILT_SIGMA:-0.1}  # degrees
altitude_sigma=${ALTITUDE_SIGMA:-0.3}  # metres
tools="$build/tools"; data="$(cd "$(dirname "$0")/.." && pwd)/../shared/data"
mkdir -p "$work"
scene() {  # name, synth options...
  local name=$1; shift
  if [ ! -f "$work/$name.gpkg" ]; then
    "$tools/geoloc-synth" --log-level warning --out "$work/$name" --street-priors 0 --street-queries 0 --drone-gimbal-tilt-sigma "$gimbal_tilt_sigma" "$@" >/dev/null
    "$tools/geoloc-map" --log-level warning build --scans "$work/$name"/scans/*.las --out "$work/$name.gpkg" >/dev/null
    "$tools/geoloc-map" --log-level warning georef --map "$work/$name.gpkg" --gcp "$work/$name/control_points.csv" >/dev/null
    "$tools/geoloc-dataset" --log-level warning synthetic --scene "$work/$name" --out "$work/$name.in" >/dev/null
  fi
}
run() {  # scene, label, localize options...
  local name=$1 label=$2; shift 2
  rm -f "$work/$name.$label.sqlite" "$work/$name.$label.sqlite-wal" "$work/$name.$label.sqlite-shm"
  local t0=$(date +%s.%N)
  "$tools/geoloc-localize" --log-level error batch --mode overhead --map "$work/$name.gpkg" --camera "$work/$name.in/drone_cameras.txt" \
    --images "$work/$name/drone" --out "$work/$name.$label.sqlite" --workers 1 --altitude-sigma "$altitude_sigma" "$@" >/dev/null || true
  local t1=$(date +%s.%N)
  echo "### $name, $label ($(ls "$work/$name/drone" | wc -l) images, $(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}') s on one core)"
  "$tools/geoloc-localize" eval --results "$work/$name.$label.sqlite" --ground-truth "$work/$name.in/drone_poses.txt" --map "$work/$name.gpkg" | sed -n '/^localized/,$p'
  python3 - "$work/$name.$label.sqlite" <<'EOF'
import json, sqlite3, sys, statistics
rows = sqlite3.connect(sys.argv[1]).execute("SELECT json FROM geoloc_results").fetchall()
t = [json.loads(r[0])["seconds"].get("total", 0) for r in rows]
t = [x for x in t if x > 0]
if t: print("seconds per image: median %.2f, max %.2f" % (statistics.median(t), max(t)))
EOF
  echo
}
scene campus --seed 11 --buildings 10 --stations 40 --drone-images 40 --drone-tilt 5
run campus gps
run campus nogps --no-gps
run campus nogps-neighbours --no-gps --register-from-neighbours  # the refused photos registered from overlapping localized ones (candidates by retrieval)
scene campus_gps5 --seed 11 --buildings 10 --stations 40 --drone-images 40 --drone-tilt 5 --drone-gps-sigma 5
gps_errors() {  # scene: the horizontal errors of its photos' EXIF GPS fixes against their true positions
  python3 - "$work/$1/scene.json" <<'PY'
import json, math, sys
errors = []
for im in json.load(open(sys.argv[1]))["images"]:
    if im["kind"] != "drone": continue
    g, e = im["geodetic"], im["exif"]
    dn = math.radians(e["gps_lat_deg"] - g["lat_deg"]) * 6378137.0
    de = math.radians(e["gps_lon_deg"] - g["lon_deg"]) * 6378137.0 * math.cos(math.radians(g["lat_deg"]))
    errors.append(math.hypot(dn, de))
errors.sort()
print("GPS fix horizontal error m: median %.1f, max %.1f; %d of %d photos >= 10 m off" % (errors[len(errors) // 2], errors[-1], sum(x >= 10 for x in errors), len(errors)))
PY
}
gps_errors campus_gps5
run campus_gps5 gps
# A3. The photos of A without position tags (no EXIF GPS, XMP altitude or gimbal), their priors from the drone's
# flight log (AirData CSV, 10 Hz) at their EXIF capture times: hovering 2 s to shoot, and flying through at 8 m/s
# (the capture time's uncertainty, 10 ms steps and a 0.1 s clock sigma, widens the priors by speed x time).
log_run() {  # scene
  run "$1" log --flight-log "$work/$1/flight_log.csv" --photo-utc-offset 1 --flight-log-gps-sigma 3
}
scene campus_log --seed 11 --buildings 10 --stations 40 --drone-images 40 --drone-tilt 5 --drone-flight-log true --drone-position-tags false
log_run campus_log
scene campus_thru --seed 11 --buildings 10 --stations 40 --drone-images 40 --drone-tilt 5 --drone-flight-log true --drone-position-tags false --drone-hover 0
log_run campus_thru
# ... and with whole-second capture times (as DJI cameras write them), flying through: the DateTimeOriginal instant,
# then the log's photo event inside that second.
scene campus_1s --seed 11 --buildings 10 --stations 40 --drone-images 40 --drone-tilt 5 --drone-flight-log true --drone-position-tags false --drone-hover 0 \
  --drone-subsec-digits 0
log_run campus_1s
run campus_1s log-events --flight-log "$work/campus_1s/flight_log.csv" --photo-utc-offset 1 --flight-log-gps-sigma 3 --flight-log-photo-events
for seed in 21 31; do
  scene campus$seed --seed $seed --buildings 10 --stations 40 --drone-images 40 --drone-tilt 5
  run campus$seed gps
  run campus$seed nogps --no-gps
  run campus$seed nogps-neighbours --no-gps --register-from-neighbours
done
scene low --seed 12 --buildings 10 --stations 40 --levels 15,20,25 --drone-images 30 --drone-altitude 35,50 --drone-tilt 5
run low multi-level --strategy multi-level
run low single-scale --strategy single-scale
for seed in 22 32; do
  scene low$seed --seed $seed --buildings 10 --stations 40 --levels 15,20,25 --drone-images 30 --drone-altitude 35,50 --drone-tilt 5
  run low$seed multi-level --strategy multi-level
  run low$seed single-scale --strategy single-scale
done
# B3. The photos of B (seed 12) with GPS errors that are a slowly varying bias (first-order Gauss-Markov, 300 s
# correlation time): alone, then with --gps-correlation-time 300 (refused photos retried with the fix corrected by
# a localized neighbour's error); and the photos of B as they are (independent fixes) with that correction wrongly
# assumed (low_t: B's scene regenerated, the same photos and fixes, with capture times).
scene low_gm --seed 12 --buildings 10 --stations 40 --levels 15,20,25 --drone-images 30 --drone-altitude 35,50 --drone-tilt 5 --drone-gps-correlation-time 300
run low_gm multi-level --strategy multi-level
run low_gm corrected --strategy multi-level --gps-correlation-time 300
scene low_t --seed 12 --buildings 10 --stations 40 --levels 15,20,25 --drone-images 30 --drone-altitude 35,50 --drone-tilt 5
run low_t corrected-wrongly --strategy multi-level --gps-correlation-time 300
# B4. The low scenes of B with --register-from-neighbours: each photo the shape matcher refused is registered from
# the localized photos that overlap it (points triangulated from 2 or more of them, PnP, the sensor gates).
for s in low low22 low32; do
  run $s neighbours --strategy multi-level --register-from-neighbours
done
# C. Surveys (--drone-survey 0.7,0.6: parallel strips, 70 % forward and 60 % side overlap, one altitude): the low
# scene of B flown as a survey at 42.5 m (60 photos, with GPS and without), and the campus of A at 90 m without GPS
# (40 photos); each by shape matching alone and with --register-from-neighbours. Without GPS the registration's
# candidates come from retrieval (the localized photos sharing the most SIFT descriptors); on the low survey also
# from the capture times (--neighbour-candidates gps-time: the photos before and after, the pass before session 25).
scene low_sv --seed 12 --buildings 10 --stations 40 --levels 15,20,25 --drone-images 60 --drone-altitude 35,50 --drone-tilt 5 --drone-survey 0.7,0.6
run low_sv gps --strategy multi-level
run low_sv gps-neighbours --strategy multi-level --register-from-neighbours
run low_sv nogps --strategy multi-level --no-gps
run low_sv nogps-neighbours --strategy multi-level --no-gps --register-from-neighbours
run low_sv nogps-neighbours-time --strategy multi-level --no-gps --register-from-neighbours --neighbour-candidates gps-time
scene campus_sv --seed 11 --buildings 10 --stations 40 --drone-images 40 --drone-tilt 5 --drone-survey 0.7,0.6
run campus_sv nogps --no-gps
run campus_sv nogps-neighbours --no-gps --register-from-neighbours
if [ -f "$data/cityjson-lod2/tests/data/rotterdam/rotterdam_subset.json" ]; then
  scene rotterdam --seed 13 --cityjson "$data/cityjson-lod2/tests/data/rotterdam/rotterdam_subset.json" --stations 40 --drone-images 30 --drone-tilt 5
  run rotterdam gps
  run rotterdam gps-neighbours --register-from-neighbours
  scene rotterdam23 --seed 23 --cityjson "$data/cityjson-lod2/tests/data/rotterdam/rotterdam_subset.json" --stations 40 --drone-images 30 --drone-tilt 5
  run rotterdam23 gps
  run rotterdam23 gps-neighbours --register-from-neighbours
fi
scene speed --seed 14 --buildings 10 --stations 30 --levels 6,14,24 --drone-images 5 --drone-width 4000 --drone-height 2250 --drone-tilt 3
run speed nogps-200m --no-gps --search-radius 100
"$build/benchmarks/overhead_bench" --benchmark_filter='Search|Build' --benchmark_repetitions=5 --benchmark_report_aggregates_only=true 2>/dev/null | grep -E "optimum|_median"
