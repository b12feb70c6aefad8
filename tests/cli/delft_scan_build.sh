#!/usr/bin/env bash
# Real airborne LiDAR (Delft AHN3 crop 2, 208,432 points, EPSG:28992) through `geoloc-map build`: a valid,
# georeferenced map in RD New, and the footprint evaluation against the official BGT footprints runs.
set -euo pipefail
map=$1; data=$2
[ -f "$data/derived/ahn3_cropped_2_uncompressed.las" ] || { echo "missing test data in $data"; exit 1; }
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
"$map" --log-level warning build --scans "$data/derived/ahn3_cropped_2_uncompressed.las" --scan-crs EPSG:28992 \
  --min-plane-points 25 --min-cluster-points 25 --voxel 0.2 --out "$dir/d.gpkg" > "$dir/out.txt"
grep -q "wrote" "$dir/out.txt" || { cat "$dir/out.txt"; exit 1; }
"$map" info "$dir/d.gpkg" | grep -q "CRS: EPSG:28992" || { echo "not in RD New"; exit 1; }
ogrinfo -so "$dir/d.gpkg" vertical_planes | grep -q 'ID\["EPSG",28992\]' || { echo "ogrinfo CRS"; exit 1; }
"$map" eval-footprints --map "$dir/d.gpkg" --footprints "$data/derived/bgt_pand_footprints_EPSG28992.geojson" | tee "$dir/eval.txt"
grep -q "160 footprints" "$dir/eval.txt"
# The walls' outer sides (format 1.2) on real data: those along a BGT footprint edge face out of the footprint
# (crop 2: 12 oriented, 7 along an edge, 0 facing in).
sides=$(grep "walls with their outer side known" "$dir/eval.txt") || { echo "no outer-side line"; exit 1; }
matched=$(sed -n 's/.*along a footprint edge: \([0-9]*\),.*/\1/p' <<<"$sides"); wrong=$(sed -n 's/.*(wrong): \([0-9]*\)$/\1/p' <<<"$sides")
[ "${matched:-0}" -ge 3 ] && [ "${wrong:-1}" = 0 ] || { echo "outer sides: $sides"; exit 1; }
