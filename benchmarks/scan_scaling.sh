#!/usr/bin/env bash
# Scan mapping cost against the number of points (issue 4): the synthetic campus of seed 1 scanned from 2 or 8
# stations at 0.25 or 0.125 deg steps (about 0.7, 2.3 and 9.3 million points), each mapped from file to package
# with /usr/bin/time (wall time, peak memory), then evaluated. Usage: scan_scaling.sh BUILD_DIR WORK_DIR
# (scenes are generated once into WORK_DIR and reused).
set -euo pipefail
build=$1; work=$2
mkdir -p "$work"
gen() {  # name stations step
  [ -f "$work/$1/scene.json" ] || "$build/tools/geoloc-synth" --log-level warning --out "$work/$1" --seed 1 --threads 2 \
    --stations "$2" --scan-step "$3" --drone-images 0 --street-priors 0 --street-queries 0 >/dev/null
}
gen small 2 0.25
gen medium 8 0.25
gen large 8 0.125
echo "| scene | points | after 0.08 m voxels | mapper time | wall time, file to package | peak memory | walls recovered | IoU (true / in line of sight) |"
echo "|---|---|---|---|---|---|---|---|"
for s in small medium large; do
  log=$(/usr/bin/time -f "TIME %e %M" "$build/tools/geoloc-map" --log-level warning build --scans "$work/$s"/scans/*.las \
    --out "$work/$s.gpkg" "${@:3}" 2>&1)
  pts=$(grep -oE '^[0-9]+ points' <<<"$log" | grep -oE '[0-9]+')
  down=$(grep -oE '[0-9]+ after downsampling' <<<"$log" | grep -oE '[0-9]+')
  mapper=$(grep -oE 'time [0-9.]+ s' <<<"$log" | head -1)
  read -r wall mem < <(grep -oE 'TIME [0-9.]+ [0-9]+' <<<"$log" | cut -d' ' -f2-)
  ev=$("$build/tools/geoloc-map" eval-scan-map --map "$work/$s.gpkg" --scene "$work/$s")
  rec=$(grep 'walls with >= 200' <<<"$ev" | cut -d'|' -f3)
  iou=$(grep 'mean outline IoU (' <<<"$ev" | cut -d'|' -f3)
  iouv=$(grep 'line of sight' <<<"$ev" | cut -d'|' -f3)
  echo "| $s | $pts | $down | ${mapper#time } | $wall s | $((mem / 1024)) MB | $rec | $iou / $iouv |"
done
