#!/usr/bin/env bash
# Batch throughput and memory: N distinct synthetic street queries, each linked under 10 names (the work per image
# is the same as for distinct images: nothing is cached between images), localized by `batch` with 1 and 2
# workers; peak memory for 100 and 1000 images. Prints one table row per run.
# Usage: benchmarks/batch_throughput.sh BUILD_DIR WORK_DIR
set -euo pipefail
build=$1; work=$2
tools=$build/tools; loc=$tools/geoloc-localize
mkdir -p "$work"; s=$work/scene
if [ ! -f "$s/map.gpkg" ]; then
  "$tools/geoloc-synth" --log-level warning --out "$s" --seed 31 --buildings 4 --stations 16 --drone-images 0 \
    --street-priors 20 --street-queries 100 >/dev/null
  "$tools/geoloc-map" --log-level warning build --scans "$s"/scans/*.las --out "$s/scan.gpkg" >/dev/null
  "$tools/geoloc-dataset" synthetic --scene "$s" --out "$s/in" >/dev/null
  "$tools/geoloc-map" --log-level warning add-images --map "$s/scan.gpkg" --out "$s/map.gpkg" --input-frame scans \
    --images "$s/street" --image-list "$s/in/street-prior_images.txt" --poses "$s/in/street-prior_poses.txt" \
    --camera "$s/in/street_cameras.txt" --cloud "$s"/scans/*.las --stations "$s/in/stations.csv" >/dev/null
fi
for n in 100 1000; do
  a=$work/archive$n; rm -rf "$a"; mkdir -p "$a"
  for k in $(seq 0 $((n / 100 - 1))); do
    while read -r q; do ln "$s/street/$q" "$a/${q%.jpg}_$k.jpg"; done < "$s/in/street-query_images.txt"
  done
done
echo "| images | workers | wall s | images/s | localized | peak memory MB |"
echo "|---|---|---|---|---|---|"
run() {  # images workers
  local n=$1 w=$2 out=$work/r$1_$2.sqlite
  rm -f "$out"*
  /usr/bin/time -f "%e %M" -o "$work/time.txt" env OPENCV_FOR_THREADS_NUM=1 "$loc" --log-level warning batch --map "$s/map.gpkg" \
    --camera "$s/in/street_cameras.txt" --images "$work/archive$n" --out "$out" --workers "$w" > "$work/out.txt" || true
  read -r wall kb < <(tail -1 "$work/time.txt")
  local loc_n; loc_n=$(sqlite3 "$out" "SELECT count(*) FROM geoloc_results WHERE status = 'localized'")
  awk -v n="$n" -v w="$w" -v t="$wall" -v kb="$kb" -v l="$loc_n" 'BEGIN { printf "| %d | %d | %.1f | %.2f | %d/%d | %.0f |\n", n, w, t, n / t, l, n, kb / 1024 }'
}
run 100 2
run 1000 1
run 1000 2
