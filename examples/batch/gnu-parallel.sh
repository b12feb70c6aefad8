#!/usr/bin/env bash
# Localize an image archive on several hosts with GNU parallel: N deterministic shards (geoloc-localize batch
# --shard K/N), each host writing into the same shared results directory (one JSON per image, written
# atomically, so shards never collide). Rerun the same command to resume after an interruption.
# Usage: gnu-parallel.sh MAP.gpkg IMAGES_DIR CAMERAS.txt RESULTS_DIR [N_SHARDS] [SSHLOGIN]
#   SSHLOGIN: GNU parallel's --sshlogin list, e.g. "4/host1,4/host2" (hosts need geoloc and the shared paths);
#             empty = this machine only.
# Then: geoloc-localize export --results RESULTS_DIR --format GeoJSON --out poses.geojson
set -euo pipefail
map=$1; images=$2; camera=$3; results=$4; n=${5:-4}; hosts=${6:-}
command -v parallel >/dev/null || { echo "GNU parallel is not installed (apt-get install parallel)" >&2; exit 1; }
args=(--halt never --line-buffer)
[ -n "$hosts" ] && args+=(--sshlogin "$hosts")
seq 1 "$n" | parallel "${args[@]}" \
  geoloc-localize --log-level warning batch --map "$map" --images "$images" --camera "$camera" --out "$results" \
  --workers 1 --shard {}/"$n"
