#!/usr/bin/env bash
# Localize an image archive on several hosts with GNU parallel: N deterministic shards (geoloc-localize batch
# --shard K/N), each writing its own results file RESULTS_DIR/shard_K.sqlite (on a shared directory; one SQLite
# writer per file), then merged into RESULTS_DIR/results.sqlite. Rerun the same command to resume after an
# interruption: each shard skips the images already in its file.
# Usage: gnu-parallel.sh MAP.gpkg IMAGES_DIR CAMERAS.txt RESULTS_DIR [N_SHARDS] [SSHLOGIN]
#   SSHLOGIN: GNU parallel's --sshlogin list, e.g. "4/host1,4/host2" (hosts need geoloc and the shared paths);
#             empty = this machine only.
# Then: geoloc-localize export --results RESULTS_DIR/results.sqlite --format GeoJSON --out poses.geojson
set -euo pipefail
map=$1; images=$2; camera=$3; results=$4; n=${5:-4}; hosts=${6:-}
command -v parallel >/dev/null || { echo "GNU parallel is not installed (apt-get install parallel)" >&2; exit 1; }
mkdir -p "$results"
args=(--will-cite --halt never --line-buffer)
[ -n "$hosts" ] && args+=(--sshlogin "$hosts")
# Exit code 2 of a shard means "some images not localized": a normal outcome, not a failure.
seq 1 "$n" | parallel "${args[@]}" \
  'geoloc-localize --log-level warning batch --map '"$map"' --images '"$images"' --camera '"$camera"' --out '"$results"'/shard_{}.sqlite --workers 1 --shard {}/'"$n"'; c=$?; [ $c = 0 ] || [ $c = 2 ]'
geoloc-localize merge --results "$results"/shard_*.sqlite --out "$results/results.sqlite"
