#!/usr/bin/env bash
# Real data: Strecha fountain-P11 through the SfM map path (issue 6 B). A map of 4 images with their ground-truth
# poses (geoloc SIFT -> COLMAP matching -> point_triangulator) must reproject its points into the GT cameras
# (median < 1 px) and localize the left-out image 0005 within 1 cm. The same workspace imported with
# --colmap-workspace (binary model, then text) gives the same map; a workspace COLMAP made with its own SIFT is
# imported with its L1-root descriptors converted and localizes 0005 too. Bad inputs get clear errors.
# Usage: strecha_sfm.sh BUILD_TOOLS_DIR SHARED_DATA_DIR
set -euo pipefail
tools=$1; data=$2
here=$(cd "$(dirname "$0")/../.." && pwd)
scene=$data/strecha/fountain-P11
[ -d "$scene" ] || { echo "missing test data in $scene"; exit 1; }
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
images=$scene/images
map() { "$tools/geoloc-map" --log-level warning "$@"; }
loc() { "$tools/geoloc-localize" --log-level warning "$@"; }
expect_error() {  # expect_error REGEX COMMAND...: exit 1 and the message matches
  local re=$1; shift
  if "$@" > "$dir/err.txt" 2>&1; then echo "expected a failure: $*"; exit 1; fi
  grep -Eq -- "$re" "$dir/err.txt" || { echo "error does not match /$re/:"; cat "$dir/err.txt"; exit 1; }
}
"$tools/geoloc-dataset" --log-level warning strecha --scene "$scene" --out "$dir/in" > /dev/null
printf '0003.jpg\n0004.jpg\n0006.jpg\n0007.jpg\n' > "$dir/map.txt"
common=(--images "$images" --poses "$dir/in/poses.txt" --camera "$dir/in/cameras.txt" --max-features 4000)
map build-sfm "${common[@]}" --image-list "$dir/map.txt" --out "$dir/map.gpkg" --workspace "$dir/ws" | tee "$dir/build.txt"
grep -q "^4 registered images" "$dir/build.txt"
if grep -q "NOT REGISTERED" "$dir/build.txt"; then echo "an image was not registered"; exit 1; fi
awk '/median reprojection/ { for (i = 1; i <= NF; ++i) if ($i == "reprojection") m = $(i + 1) + 0; if (!(m < 1.0)) { print "median reprojection " m " px"; exit 1 } }' "$dir/build.txt"
grep -q "with a 3D point" "$dir/build.txt"
[ -f "$dir/ws/logs/point_triangulator.log" ]
"$tools/geoloc-map" info "$dir/map.gpkg" > "$dir/info.txt"; grep -q "keypoints (sfm)" "$dir/info.txt"

loc image --map "$dir/map.gpkg" --camera "$dir/in/cameras.txt" --image "$images/0005.jpg" --out-dir "$dir/res"
"$tools/geoloc-localize" eval --results "$dir/res" --ground-truth "$dir/in/poses.txt" | tee "$dir/eval.txt"
grep -q "localized 1/1" "$dir/eval.txt"
# Strecha's own ground-truth files read directly give the same errors.
"$tools/geoloc-localize" eval --results "$dir/res" --ground-truth "$scene/gt_dense_cameras" > "$dir/eval_camera.txt"
[ "$(grep '^position error' "$dir/eval.txt")" = "$(grep '^position error' "$dir/eval_camera.txt")" ]
awk '/^position error m: median/ { if ($5 + 0 > 0.01) { print "position error " $5 " m"; exit 1 } }
     /^rotation error deg: median/ { if ($5 + 0 > 0.1) { print "rotation error " $5 " deg"; exit 1 } }' "$dir/eval.txt"

# As a batch (issue 9): a results file, evaluated; exported as a COLMAP model in the scene frame, while GIS exports
# say that no result has an Earth position (Strecha has no Earth reference).
echo "$images/0005.jpg" > "$dir/queries.txt"
loc batch --map "$dir/map.gpkg" --camera "$dir/in/cameras.txt" --images "$dir/queries.txt" --out "$dir/batch.sqlite" \
  --ground-truth "$dir/in/poses.txt" > "$dir/batch.txt"
grep -q "localized 1/1" "$dir/batch.txt"
"$tools/geoloc-localize" export --results "$dir/batch.sqlite" --format COLMAP --out "$dir/batch_colmap" > /dev/null
grep -q "0005.jpg$" "$dir/batch_colmap/images.txt"
"$tools/geoloc-localize" export --results "$dir/batch.sqlite" --format GeoJSON --out "$dir/batch.geojson" > "$dir/gj.txt" 2>&1
grep -q "no result has an Earth position" "$dir/gj.txt"

# Importing the same workspace: binary model (as point_triangulator wrote it) and its text conversion.
kp() { sed -n 's/.* keypoints, \([0-9]*\) with a 3D point.*/\1/p' "$1"; }
map build-sfm --colmap-workspace "$dir/ws" --colmap-model "$dir/ws/sparse/triangulated" --out "$dir/imported.gpkg" | tee "$dir/imp.txt"
[ "$(kp "$dir/imp.txt")" = "$(kp "$dir/build.txt")" ]
mkdir -p "$dir/txt"
QT_QPA_PLATFORM=offscreen colmap model_converter --input_path "$dir/ws/sparse/triangulated" --output_path "$dir/txt" --output_type TXT > /dev/null 2>&1
map build-sfm --colmap-workspace "$dir/ws" --colmap-model "$dir/txt" --out "$dir/imported_txt.gpkg" --walls | tee "$dir/imp_txt.txt"
[ "$(kp "$dir/imp_txt.txt")" = "$(kp "$dir/build.txt")" ]
# --walls: the fountain's courtyard wall is a vertical plane of the SfM points, flagged sfm.
"$tools/geoloc-map" info "$dir/imported_txt.gpkg" > "$dir/info_walls.txt"
grep -Eq "layers: [1-9][0-9]* vertical planes" "$dir/info_walls.txt"
"$tools/geoloc-map" export "$dir/imported_txt.gpkg" --layer vertical_planes --format CSV --out "$dir/planes.csv"
grep -q ",sfm" "$dir/planes.csv"

# COLMAP's own SIFT (L1-root descriptors), triangulated on the same GT poses; the map localizes 0005.
export QT_QPA_PLATFORM=offscreen
cw=$dir/colmap; mkdir -p "$cw/images" "$cw/gt" "$cw/sparse/0"
for n in $(cat "$dir/map.txt"); do ln -s "$images/$n" "$cw/images/$n"; done
cam=$(grep -v '^#' "$dir/in/cameras.txt" | head -1 | awk '{print $5","$6","$7","$8}')
colmap feature_extractor --database_path "$cw/database.db" --image_path "$cw/images" --ImageReader.camera_model PINHOLE \
  --ImageReader.single_camera 1 --ImageReader.camera_params "$cam" --SiftExtraction.use_gpu 0 --SiftExtraction.max_num_features 4000 > "$cw/log" 2>&1
colmap exhaustive_matcher --database_path "$cw/database.db" --SiftMatching.use_gpu 0 >> "$cw/log" 2>&1
python3 "$here/benchmarks/colmap_gt_model.py" "$cw/database.db" "$dir/in/poses.txt" "$dir/in/cameras.txt" "$cw/gt"
colmap point_triangulator --database_path "$cw/database.db" --image_path "$cw/images" --input_path "$cw/gt" --output_path "$cw/sparse/0" \
  --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0 >> "$cw/log" 2>&1
"$tools/geoloc-map" build-sfm --colmap-workspace "$cw" --out "$dir/colmap.gpkg" 2>&1 | tee "$dir/imp_colmap.txt"
grep -q "COLMAP's own SIFT, converted" "$dir/imp_colmap.txt"
loc image --map "$dir/colmap.gpkg" --camera "$dir/in/cameras.txt" --image "$images/0005.jpg" --out-dir "$dir/res_colmap"
"$tools/geoloc-localize" eval --results "$dir/res_colmap" --ground-truth "$dir/in/poses.txt" | tee "$dir/eval_colmap.txt"
grep -q "localized 1/1" "$dir/eval_colmap.txt"
awk '/^position error m: median/ { if ($5 + 0 > 0.02) { print "position error " $5 " m"; exit 1 } }' "$dir/eval_colmap.txt"

# Bad input.
expect_error "database.db.*missing" map build-sfm --colmap-workspace "$dir/in" --colmap-model "$dir/txt" --out "$dir/x.gpkg"
expect_error "version.*3\.8.*--colmap-version" map build-sfm "${common[@]}" --image-list "$dir/map.txt" --out "$dir/x.gpkg" --workspace "$dir/ws" --colmap-version 9.9
printf '0003.jpg\nnot-there.jpg\n' > "$dir/bad.txt"
expect_error "free SfM.*cannot be added to an existing map" map build-sfm --images "$images" --image-list "$dir/map.txt" --camera "$dir/in/cameras.txt" --map "$dir/map.gpkg" --out "$dir/x.gpkg"
expect_error "not-there.jpg" map build-sfm "${common[@]}" --image-list "$dir/bad.txt" --out "$dir/x.gpkg" --workspace "$dir/ws2"
cp "$dir/txt/images.txt" "$dir/images.bak"
sed -i '0,/^[0-9]/{s/^\([0-9]* [^ ]* [^ ]* [^ ]* [^ ]* [^ ]* [^ ]* [^ ]* [^ ]*\) \(.*\)$/\1 renamed.jpg/}' "$dir/txt/images.txt"
expect_error "renamed.jpg.*not in the database" map build-sfm --colmap-workspace "$dir/ws" --colmap-model "$dir/txt" --out "$dir/x.gpkg"
cp "$dir/images.bak" "$dir/txt/images.txt"
truncate -s -100 "$dir/ws/sparse/triangulated/points3D.bin"
expect_error "points3D.bin at byte" map build-sfm --colmap-workspace "$dir/ws" --colmap-model "$dir/ws/sparse/triangulated" --out "$dir/x.gpkg"
[ ! -e "$dir/x.gpkg" ]
echo "strecha_sfm: ok"
