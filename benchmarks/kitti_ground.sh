#!/usr/bin/env bash
# Ground-image localization on KITTI raw drive 0009 (camera 0), ours against COLMAP 3.8 in the same run, on the
# protocol of issue 7: map from the prior images with their ground-truth poses, queries localized against it.
#   geoloc: velodyne scans -> map (add-images, ray casting) -> geoloc-localize image (default and kim2015);
#           and the SfM map path: build-sfm (COLMAP sequential matching, point_triangulator on the GT poses);
#           and the fused map: the laser map's keypoints without a point filled from the SfM map (fill-points)
#   COLMAP: feature_extractor + exhaustive_matcher, point_triangulator on the GT poses, image_registrator
# Usage: benchmarks/kitti_ground.sh BUILD_DIR [every5|odd] [OUT_DIR]; prints tables (docs/benchmarks.md).
# GEOLOC_SKIP_COLMAP=1 skips the peer (it takes several minutes on 2 cores); GEOLOC_SKIP_SFM=1 skips our SfM map path.
set -euo pipefail
build=$(cd "${1:?usage: kitti_ground.sh BUILD_DIR [every5|odd] [OUT_DIR]}" && pwd)
split=${2:-every5}
out=${3:-/tmp/geoloc-kitti-$split}
here=$(cd "$(dirname "$0")/.." && pwd)
. "$here/benchmarks/lib/colmap_kitti.sh"
kitti=$here/../shared/data/kitti-raw-2011_09_26_drive_0009/2011_09_26
images=$kitti/2011_09_26_drive_0009_sync/image_00/data
[ -d "$images" ] || { echo "KITTI data not found at $kitti" >&2; exit 1; }
map="$build/tools/geoloc-map"; loc="$build/tools/geoloc-localize"; ds="$build/tools/geoloc-dataset"
rm -rf "$out"; mkdir -p "$out"
now() { date +%s.%N; }
secs() { echo "$2 - $1" | bc -l | xargs printf "%.2f"; }

"$ds" --log-level warning kitti --root "$kitti" --out "$out/in" --split "$split"
nq=$(grep -c . "$out/in/query_images.txt"); nm=$(grep -c . "$out/in/map_images.txt")
echo "== split $split: $nm map images, $nq queries"

t0=$(now)
"$map" --log-level warning add-images --map "$out/map.gpkg" --create --input-crs "$(cat "$out/in/crs.txt")" \
  --images "$images" --image-list "$out/in/map_images.txt" --poses "$out/in/poses.txt" --camera "$out/in/cameras.txt" \
  --cloud "$out/in/velodyne.las" --stations "$out/in/stations.csv" | head -1
t1=$(now)
echo "geoloc add-images: $(secs $t0 $t1) s for $nm images (SIFT + ray casting + checks, 2 threads)"
held_out=(--check-images "$images" --check-list "$out/in/query_images.txt" --check-poses "$out/in/poses.txt" --check-camera "$out/in/cameras.txt")
"$map" eval-keypoints --map "$out/map.gpkg" "${held_out[@]}" | tail -5

queries=$(sed "s|^|$images/|" "$out/in/query_images.txt")
# default (the query's SIFT from its native resolution, --first-octave 0), default-precise (the query doubled
# first, --first-octave -1, as the maps are built), and the seed's method.
for method in default default-precise kim2015; do
  t0=$(now)
  args="--method ${method%-precise}"; [ "$method" = default-precise ] && args="$args --first-octave -1"
  "$loc" --log-level warning image --map "$out/map.gpkg" --camera "$out/in/cameras.txt" $args \
    --image $queries --out-dir "$out/res-$method" > "$out/res-$method.log" || true
  t1=$(now)
  echo
  echo "== geoloc --method $method: $(secs $t0 $t1) s for $nq queries including map loading, one process, $(tail -1 "$out/res-$method.log")"
  python3 - "$out/res-$method" <<'PY'
import json, os, sys
d = sys.argv[1]; tot = {}
for f in sorted(os.listdir(d)):
    j = json.load(open(os.path.join(d, f)))
    for k, v in j.get("seconds", {}).items(): tot.setdefault(k, []).append(v)
print("mean seconds per query: " + ", ".join(f"{k} {sum(v)/len(v):.3f}" for k, v in sorted(tot.items())))
PY
  "$loc" eval --results "$out/res-$method" --ground-truth "$out/in/poses.txt" --map "$out/map.gpkg" | tail -6
done

# The speed target is for one core: the default method's median time per query (the end-to-end "total" of each
# result, map loading excluded) with one OpenCV thread on one core, both first octaves, twice each (this VM's speed
# drifts within minutes).
for rep in 1 2; do
  for oct in -1 0; do
    rm -rf "$out/onecore"
    OPENCV_FOR_THREADS_NUM=1 taskset -c 0 "$loc" --log-level error image --map "$out/map.gpkg" --camera "$out/in/cameras.txt" \
      --first-octave "$oct" --image $queries --out-dir "$out/onecore" > /dev/null 2>&1 || true
    python3 - "$out/onecore" "$oct" <<'PY'
import json, os, statistics, sys
d = sys.argv[1]
t = [json.load(open(os.path.join(d, f)))["seconds"] for f in sorted(os.listdir(d))]
print(f"one core, --first-octave {sys.argv[2]}: median per query total {statistics.median(x['total'] for x in t):.3f} s, "
      f"features {statistics.median(x['features'] for x in t):.3f} s, matching {statistics.median(x['matching'] for x in t):.3f} s ({len(t)} queries)")
PY
  done
done

# The default method against another map: LABEL MAP RESULTS_DIR.
localize_default() {
  local t0 t1
  t0=$(now)
  "$loc" --log-level warning image --map "$2" --camera "$out/in/cameras.txt" --image $queries --out-dir "$3" > "$3.log" || true
  t1=$(now)
  echo
  echo "== geoloc --method default, $1: $(secs $t0 $t1) s for $nq queries including map loading, one process"
  "$loc" eval --results "$3" --ground-truth "$out/in/poses.txt" --map "$2" | tail -6
}

# The second map path (issue 6 B): the same map frames through COLMAP (geoloc's SIFT, sequential matching,
# point_triangulator on the GT poses), no laser; the same queries against it.
if [ "${GEOLOC_SKIP_SFM:-0}" != 1 ]; then
  echo
  t0=$(now)
  "$map" --log-level warning build-sfm --images "$images" --image-list "$out/in/map_images.txt" --poses "$out/in/poses.txt" \
    --camera "$out/in/cameras.txt" --matcher sequential --out "$out/map_sfm.gpkg" --workspace "$out/sfm_ws" --input-crs "$(cat "$out/in/crs.txt")" | head -2
  t1=$(now)
  echo "geoloc build-sfm: $(secs $t0 $t1) s for $nm images (SIFT, COLMAP sequential matching + point_triangulator)"
  "$map" eval-keypoints --map "$out/map_sfm.gpkg" | tail -1
  localize_default "SfM map" "$out/map_sfm.gpkg" "$out/res-sfm"

  # The fused map: laser points, and the SfM points for the keypoints the laser rays could not give one.
  echo
  "$map" --log-level warning fill-points --map "$out/map.gpkg" --from "$out/map_sfm.gpkg" --out "$out/map_fused.gpkg" | head -1
  "$map" eval-keypoints --map "$out/map_fused.gpkg" "${held_out[@]}" > "$out/fused_eval.txt"
  tail -5 "$out/fused_eval.txt"
  echo "fused map, per image: $(grep -E '^[^ ]+\.png +[0-9.]+ %' "$out/fused_eval.txt" | head -n "$nm" | awk '{print $2}' | sort -n | sed -n '1p;$p' | tr '\n' ' ' | awk '{print $1 "-" $2 " % of the keypoints with a 3D point"}')"
  localize_default "fused map" "$out/map_fused.gpkg" "$out/res-fused"
fi

[ "${GEOLOC_SKIP_COLMAP:-0}" = 1 ] && exit 0
echo
echo "== COLMAP $(colmap -h 2>&1 | sed -n 1p | awk '{print $2}') (CPU), same images, map from the GT poses"
export QT_QPA_PLATFORM=offscreen
ws=$out/colmap; mkdir -p "$ws/images" "$ws/gt" "$ws/tri" "$ws/reg"
while read -r n; do ln -sf "$images/$n" "$ws/images/$n"; done < "$out/in/map_images.txt"
t0=$(now)
colmap_extract "$ws/db.db" "$ws/images" "$out/in/cameras.txt" "$ws/log.txt"
t1=$(now)
colmap exhaustive_matcher --database_path "$ws/db.db" --SiftMatching.use_gpu 0 >> "$ws/log.txt" 2>&1
t2=$(now)
# The map model: the GT poses of the map images, with the database's image ids.
python3 "$here/benchmarks/colmap_gt_model.py" "$ws/db.db" "$out/in/poses.txt" "$out/in/cameras.txt" "$ws/gt"
colmap point_triangulator --database_path "$ws/db.db" --image_path "$ws/images" --input_path "$ws/gt" --output_path "$ws/tri" >> "$ws/log.txt" 2>&1
t3=$(now)
echo "COLMAP map: feature_extractor $(secs $t0 $t1) s for $nm images, exhaustive_matcher $(secs $t1 $t2) s, point_triangulator $(secs $t2 $t3) s"
while read -r n; do ln -sf "$images/$n" "$ws/images/$n"; done < "$out/in/query_images.txt"
t0=$(now)
colmap_extract "$ws/db.db" "$ws/images" "$out/in/cameras.txt" "$ws/log.txt"
t1=$(now)
colmap exhaustive_matcher --database_path "$ws/db.db" --SiftMatching.use_gpu 0 >> "$ws/log.txt" 2>&1
t2=$(now)
colmap image_registrator --database_path "$ws/db.db" --input_path "$ws/tri" --output_path "$ws/reg" >> "$ws/log.txt" 2>&1
t3=$(now)
colmap model_converter --input_path "$ws/reg" --output_path "$ws/reg" --output_type TXT >> "$ws/log.txt" 2>&1
total=$(echo "$t3 - $t0" | bc -l)
echo "COLMAP queries: feature_extractor $(secs $t0 $t1) s, exhaustive_matcher (queries against the map) $(secs $t1 $t2) s, image_registrator $(secs $t2 $t3) s: $(echo "$total / $nq" | bc -l | xargs printf "%.2f") s per query"
"$loc" eval --results "$ws/reg" --ground-truth "$out/in/poses.txt" --only "$out/in/query_images.txt" | tail -6
