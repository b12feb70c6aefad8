#!/usr/bin/env bash
# README command 1: installs the dependencies, builds geoloc and runs the main job on the embedded example.
# What runs today (geoloc 0.1): the synthetic example scene, map building from its laser scans (first version),
# georeferencing, prior street images ray-cast into the scans, localization of the street query images against
# that map as a batch (one resumable results file), localization of the nadir drone photos by shape matching (first
# version), evaluation against the exact ground truth with plots, and geo-tagged output for GIS (GeoJSON, KML),
# photogrammetry (OPK, COLMAP) and the images themselves (EXIF/XMP). What is not implemented yet is said at the end, not pretended.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install-deps.sh
build=${GEOLOC_BUILD_DIR:-build}
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j"$(nproc)"
map="$build/tools/geoloc-map"
loc="$build/tools/geoloc-localize"
out=${GEOLOC_DEMO_OUT:-$build/demo}
mkdir -p "$out"
"$map" --version

echo
echo "== 1. The example scene: a synthetic campus with laser scans, drone and street photos, exact ground truth"
bash examples/make-example-scene.sh "$build/tools/geoloc-synth" "$out/scene"
ls -R "$out/scene" | head -30

echo
echo "== 2. Check the surveyed control points: their WGS84 lat/lon converted to UTM must give their E/N"
"$map" crs convert --from WGS84 --to UTM:31N --columns lat,lon,h_ellipsoidal \
  --input "$out/scene/control_points.csv" --output "$out/control_points_check.csv"
awk -F, 'NR>1 { dE=$5-$12; dN=$6-$13; d=sqrt(dE*dE+dN*dN); if (d>m) m=d; n++ }
         END { printf "%d control points, largest E/N difference %.4f m\n", n, m }' "$out/control_points_check.csv"
echo "and in RD New (EPSG:28992) for a Dutch GIS:"
"$map" crs convert --from WGS84 --to EPSG:28992 --columns lat,lon,h_ellipsoidal \
  --input "$out/scene/control_points.csv" | cut -d, -f1,12-13 | head -5

echo
echo "== 3. A map package built from the scene's laser scans, checked against the ground truth,"
echo "      georeferenced from the surveyed control points, drawn and exported for GIS"
"$map" build --scans "$out"/scene/scans/*.las --out "$out/scene.gpkg"
"$map" eval-scan-map --map "$out/scene.gpkg" --scene "$out/scene"
"$map" georef --map "$out/scene.gpkg" --gcp "$out/scene/control_points.csv"
"$map" info "$out/scene.gpkg"
"$map" render "$out/scene.gpkg" --out "$out/plan.png"
"$map" export "$out/scene.gpkg" --layer segments --format GeoJSON --out "$out/segments.geojson"
"$map" export "$out/scene.gpkg" --layer corners --format KML --out "$out/corners.kml"

echo
echo "== 4. Street photos of known pose added to the map: SIFT keypoints, each ray-cast into the laser scans"
ds="$build/tools/geoloc-dataset"
"$ds" synthetic --scene "$out/scene" --out "$out/inputs"
"$map" add-images --map "$out/scene.gpkg" --out "$out/scene_images.gpkg" --input-frame scans \
  --images "$out/scene/street" --image-list "$out/inputs/street-prior_images.txt" \
  --poses "$out/inputs/street-prior_poses.txt" --camera "$out/inputs/street_cameras.txt" \
  --cloud "$out"/scene/scans/*.las --stations "$out/inputs/stations.csv"

echo
echo "== 5. The street query photos localized against the map as a batch (6-DoF pose, position on Earth, one"
echo "      SQLite results file, resumable), checked against the ground truth with plots, and written for GIS"
echo "      (GeoJSON, KML with camera views), photogrammetry (COLMAP, OPK) and back into the images (EXIF/XMP)"
rm -rf "$out/street.sqlite" "$out/plots"
sed "s|^|$out/scene/street/|" "$out/inputs/street-query_images.txt" > "$out/street_queries.txt"
"$loc" batch --map "$out/scene_images.gpkg" --camera "$out/inputs/street_cameras.txt" \
  --images "$out/street_queries.txt" --out "$out/street.sqlite" || true
"$loc" eval --results "$out/street.sqlite" --ground-truth "$out/inputs/street-query_poses.txt" --map "$out/scene_images.gpkg" \
  --plots "$out/plots"
"$loc" export --results "$out/street.sqlite" --format GeoJSON --out "$out/street_poses.geojson"
"$loc" export --results "$out/street.sqlite" --format KML --out "$out/street_poses.kml"
"$loc" export --results "$out/street.sqlite" --format OPK --out "$out/street_poses.opk"
"$loc" export --results "$out/street.sqlite" --format COLMAP --out "$out/street_colmap"
"$loc" export --results "$out/street.sqlite" --format EXIF --out "$out/street_tagged"
ogrinfo -so "$out/street_poses.geojson" camera_poses | grep -E "Feature Count|Extent" || true

echo
echo "== 6. The nadir drone photos localized by shape matching against the scan map (seed 000): wall tops per"
echo "      height level vs the photo's line segments (Hough rotation, directional chamfer matching), then corners"
echo "      and lines in a bundle adjustment; checked against the ground truth and written as KML"
rm -rf "$out/drone_results"
"$loc" image --mode overhead --map "$out/scene.gpkg" --camera "$out/inputs/drone_cameras.txt" \
  --image "$out"/scene/drone/*.jpg --out-dir "$out/drone_results" || true
"$loc" eval --results "$out/drone_results" --ground-truth "$out/inputs/drone_poses.txt" --map "$out/scene.gpkg"
"$loc" export --results "$out/drone_results" --format KML --out "$out/drone_poses.kml"

echo
echo "== 7. Earth pose of a nadir camera 80 m above the map origin (the last step of every localizer)"
"$loc" geopose --crs UTM:31N --crs-from-map 1,1,0,0,0,593139.4689,5763197.8189,0 \
  --cam-from-map 0,0.965925826289068,-0.258819045102521,0,0,0,80 | tee "$out/geopose.json"

echo
echo "Not run here: SfM maps (geoloc-map build-sfm) need photos that overlap, which the example's few street"
echo "priors do not; benchmarks/strecha_loo.sh runs them on real data. Not reliable yet: free SfM without poses"
echo "(COLMAP's mapper builds the Lund photos' model in some runs only). See docs/benchmarks.md."
echo "Outputs: $out"
