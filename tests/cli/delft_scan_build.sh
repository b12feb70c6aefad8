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
