#!/usr/bin/env bash
# Query time and memory of the ground localizer as the map grows: the same synthetic campus with P1 and P2 prior
# images (default 50 and 500), the same 20 queries, one core. Prints the per-query time of each stage and the peak
# memory of a batch run. Usage: benchmarks/ground_scaling.sh BUILD_DIR [P1] [P2] [OUT_DIR]
set -euo pipefail
build=$(cd "${1:?usage: ground_scaling.sh BUILD_DIR [P1] [P2] [OUT_DIR]}" && pwd)
p1=${2:-50}; p2=${3:-500}; out=${4:-/tmp/geoloc-scaling}
synth="$build/tools/geoloc-synth"; map="$build/tools/geoloc-map"; loc="$build/tools/geoloc-localize"; ds="$build/tools/geoloc-dataset"
mkdir -p "$out"
for p in "$p1" "$p2"; do
  s=$out/scene-$p
  if [ ! -f "$s/scene.json" ]; then
    "$synth" --log-level warning --out "$s" --seed 3 --stations 24 --drone-images 0 --street-priors "$p" --street-queries 20 >/dev/null
  fi
  "$map" --log-level warning build --scans "$s"/scans/*.las --out "$s/scan.gpkg" >/dev/null
  "$ds" synthetic --scene "$s" --out "$s/in" >/dev/null
  "$map" --log-level warning add-images --map "$s/scan.gpkg" --out "$s/map.gpkg" --input-frame scans --images "$s/street" \
    --image-list "$s/in/street-prior_images.txt" --poses "$s/in/street-prior_poses.txt" --camera "$s/in/street_cameras.txt" \
    --cloud "$s"/scans/*.las --stations "$s/in/stations.csv" | head -1
  rm -f "$s/res.sqlite"
  mkdir -p "$s/q"; while read -r n; do ln -sf "$s/street/$n" "$s/q/$n"; done < "$s/in/street-query_images.txt"
  /usr/bin/time -f "peak memory %M KB, %e s wall" env OPENCV_FOR_THREADS_NUM=1 taskset -c 0 \
    "$loc" --log-level warning batch --map "$s/map.gpkg" --images "$s/q" --camera "$s/in/street_cameras.txt" --out "$s/res.sqlite" --workers 1 | tail -4 || true
  python3 - "$s/res.sqlite" "$p" <<'PY'
import json, sqlite3, sys
tot = {}
for (text,) in sqlite3.connect(sys.argv[1]).execute("SELECT json FROM geoloc_results"):
    j = json.loads(text)
    for k, v in j.get("seconds", {}).items(): tot.setdefault(k, []).append(v)
print(f"{sys.argv[2]} priors, one core, mean s/query: " + ", ".join(f"{k} {sum(v)/len(v):.3f}" for k, v in sorted(tot.items())))
PY
  "$loc" eval --results "$s/res.sqlite" --ground-truth "$s/in/street-query_poses.txt" | tail -5
done
