#!/usr/bin/env bash
# Strecha fountain-P11 and Herz-Jesus-P8, leave-one-out (issue 7's protocol; the SfM map path of issue 6 B): each
# image is localized against a map of the others, built by `geoloc-map build-sfm` (geoloc's SIFT, COLMAP's matching
# and point_triangulator on the ground-truth poses). COLMAP 3.8 runs beside us in the same run on the same protocol
# (its own SIFT, point_triangulator on the GT poses of the others, image_registrator for the left-out image).
# Usage: benchmarks/strecha_loo.sh BUILD_DIR [OUT_DIR] [SCENES...]; prints tables (docs/benchmarks.md).
# GEOLOC_SKIP_COLMAP=1 skips the peer; GEOLOC_METHODS="default kim2015" chooses our methods; GEOLOC_SFM_ARGS and
# GEOLOC_LOC_ARGS add options to build-sfm and to geoloc-localize image.
set -euo pipefail
build=$(cd "${1:?usage: strecha_loo.sh BUILD_DIR [OUT_DIR] [SCENES...]}" && pwd)
out=${2:-/tmp/geoloc-strecha}
shift $(( $# >= 2 ? 2 : 1 ))
scenes=${*:-fountain-P11 Herz-Jesus-P8}
methods=${GEOLOC_METHODS:-default kim2015}
read -r -a sfm_args <<< "${GEOLOC_SFM_ARGS:-}"
read -r -a loc_args <<< "${GEOLOC_LOC_ARGS:-}"
here=$(cd "$(dirname "$0")/.." && pwd)
data=$here/../shared/data/strecha
[ -d "$data" ] || { echo "Strecha data not found at $data" >&2; exit 1; }
map="$build/tools/geoloc-map"; loc="$build/tools/geoloc-localize"; ds="$build/tools/geoloc-dataset"
now() { date +%s.%N; }
secs() { echo "$2 - $1" | bc -l | xargs printf "%.2f"; }
export QT_QPA_PLATFORM=offscreen

for scene in $scenes; do
  o=$out/$scene; images=$data/$scene/images
  rm -rf "$o"; mkdir -p "$o"
  echo "==================== $scene"
  "$ds" --log-level warning strecha --scene "$data/$scene" --out "$o/in"
  n=$(grep -c . "$o/in/images.txt")
  # One workspace for the scene: geoloc's features and COLMAP's matches are made once; each fold triangulates the
  # other images only (the model's tracks never name the left-out image: the import checks it).
  t0=$(now)
  "$map" --log-level warning build-sfm --images "$images" --image-list "$o/in/images.txt" --poses "$o/in/poses.txt" \
    --camera "$o/in/cameras.txt" --out "$o/map-all.gpkg" --workspace "$o/ws" --index-trees 0 "${sfm_args[@]}" | head -2
  t1=$(now)
  echo "map of all $n images: $(secs $t0 $t1) s (features, COLMAP matching, triangulation)"
  echo "-- triangulated points in the ground-truth cameras (issue 6 B): eval-keypoints, matched keypoints of image pairs"
  "$map" eval-keypoints --map "$o/map-all.gpkg" --tolerance 1 | tail -1
  for method in $methods; do mkdir -p "$o/res-$method"; done
  tmap=0; tloc=0
  while read -r q; do
    grep -vx "$q" "$o/in/images.txt" > "$o/fold.txt"
    t0=$(now)
    "$map" --log-level warning build-sfm --images "$images" --image-list "$o/fold.txt" --poses "$o/in/poses.txt" \
      --camera "$o/in/cameras.txt" --out "$o/fold.gpkg" --workspace "$o/ws" "${sfm_args[@]}" > "$o/fold-$q.log"
    t1=$(now)
    tmap=$(echo "$tmap + $t1 - $t0" | bc -l)
    for method in $methods; do
      t0=$(now)
      "$loc" --log-level warning image --map "$o/fold.gpkg" --camera "$o/in/cameras.txt" --method "$method" \
        --image "$images/$q" --out-dir "$o/res-$method" "${loc_args[@]}" >> "$o/res-$method.log" || true
      t1=$(now)
      tloc=$(echo "$tloc + $t1 - $t0" | bc -l)
    done
    rm -f "$o/fold.gpkg"
  done < "$o/in/images.txt"
  echo "folds: map building $(echo "$tmap / $n" | bc -l | xargs printf "%.1f") s per fold (features cached), localization $(echo "$tloc / $n" | bc -l | xargs printf "%.1f") s per image for all methods"
  for method in $methods; do
    echo
    echo "== geoloc --method $method (map: build-sfm, the other $((n - 1)) images)"
    "$loc" eval --results "$o/res-$method" --ground-truth "$o/in/poses.txt" | tail -$((n + 7))
  done

  [ "${GEOLOC_SKIP_COLMAP:-0}" = 1 ] && continue
  echo
  echo "== COLMAP $(colmap -h 2>&1 | sed -n 1p | awk '{print $2}') (CPU, its own SIFT), same protocol"
  ws=$o/colmap; mkdir -p "$ws/reg-all"
  cam=$(grep -v '^#' "$o/in/cameras.txt" | head -1 | awk '{print $5","$6","$7","$8}')
  t0=$(now)
  colmap feature_extractor --database_path "$ws/db.db" --image_path "$images" --ImageReader.camera_model PINHOLE \
    --ImageReader.single_camera 1 --ImageReader.camera_params "$cam" --SiftExtraction.use_gpu 0 > "$ws/log.txt" 2>&1
  t1=$(now)
  colmap exhaustive_matcher --database_path "$ws/db.db" --SiftMatching.use_gpu 0 >> "$ws/log.txt" 2>&1
  t2=$(now)
  echo "COLMAP feature_extractor $(secs $t0 $t1) s, exhaustive_matcher $(secs $t1 $t2) s for $n images"
  treg=0
  while read -r q; do
    f=$ws/fold; rm -rf "$f"; mkdir -p "$f/gt" "$f/tri" "$f/reg"
    python3 "$here/benchmarks/colmap_gt_model.py" "$ws/db.db" "$o/in/poses.txt" "$o/in/cameras.txt" "$f/gt" "$q"
    t0=$(now)
    colmap point_triangulator --database_path "$ws/db.db" --image_path "$images" --input_path "$f/gt" --output_path "$f/tri" \
      --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0 >> "$ws/log.txt" 2>&1
    t1=$(now)
    colmap image_registrator --database_path "$ws/db.db" --input_path "$f/tri" --output_path "$f/reg" \
      --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0 >> "$ws/log.txt" 2>&1
    t2=$(now)
    treg=$(echo "$treg + $t2 - $t1" | bc -l)
    colmap model_converter --input_path "$f/reg" --output_path "$f/reg" --output_type TXT >> "$ws/log.txt" 2>&1
    # The left-out image's pose line (and its POINTS2D line) into one model of all registered queries.
    awk -v q="$q" '!/^#/ { if (keep) { print; keep = 0; next } if ($10 == q) { print; keep = 1 } }' "$f/reg/images.txt" >> "$ws/reg-all/images.txt"
  done < "$o/in/images.txt"
  cp "$o/in/cameras.txt" "$ws/reg-all/cameras.txt"
  echo "COLMAP image_registrator: $(echo "$treg / $n" | bc -l | xargs printf "%.2f") s per left-out image (after extraction and matching)"
  "$loc" eval --results "$ws/reg-all" --ground-truth "$o/in/poses.txt" --only "$o/in/images.txt" | tail -$((n + 7))
done
