# CLI tests of the real executables (label `cli`).
set(EXPECT ${CMAKE_CURRENT_SOURCE_DIR}/expect.sh)
set(MAP $<TARGET_FILE:geoloc-map>)
set(LOC $<TARGET_FILE:geoloc-localize>)

function(geoloc_cli_test name code regex)
  add_test(NAME cli.${name} COMMAND bash ${EXPECT} ${code} ${regex} -- ${ARGN})
  set_tests_properties(cli.${name} PROPERTIES LABELS "cli")
endfunction()

geoloc_cli_test(map_help 0 "Exit codes: 0 ok, 1 bad input" ${MAP} --help)
geoloc_cli_test(map_version 0 "geoloc-map \\(geoloc\\) [0-9]+\\.[0-9]+\\.[0-9]+" ${MAP} --version)
geoloc_cli_test(map_no_subcommand 1 "subcommand" ${MAP})
geoloc_cli_test(map_unknown_option 1 "not expected: --bogus" ${MAP} crs info WGS84 --bogus)
geoloc_cli_test(map_bad_log_level 1 "log-level" ${MAP} --log-level loud crs info WGS84)
geoloc_cli_test(crs_convert_help 0 "--from.*Source CRS" ${MAP} crs convert --help)
geoloc_cli_test(crs_convert_utm 0 "^38N 444140\\.5449 3684706\\.3555 0\\.0000"
  ${MAP} crs convert --from WGS84 --to UTM --point 33.3,44.4)
geoloc_cli_test(crs_convert_rd 0 "84280\\.716[0-9] 447527\\.665[0-9]"
  ${MAP} crs convert --from EPSG:4326 --to EPSG:28992 --point 52.0116,4.3571,0)
geoloc_cli_test(crs_convert_swapped 1 "swapped"
  ${MAP} crs convert --from EPSG:4326 --to EPSG:28992 --point 4.3571,52.0116)
geoloc_cli_test(crs_convert_degrees_as_metres 1 "look like degrees"
  ${MAP} crs convert --from UTM:31N --to WGS84 --point 4.3571,52.0116)
geoloc_cli_test(crs_convert_utm_as_degrees 1 "projected metres"
  ${MAP} crs convert --from WGS84 --to UTM:31N --point 5763197.8,593139.5)
geoloc_cli_test(crs_convert_wrong_zone 1 "wrong UTM zone"
  ${MAP} crs convert --from WGS84 --to UTM:35N --point 52.0116,4.3571)
geoloc_cli_test(crs_convert_unknown_epsg 1 "PROJ does not know EPSG:999999"
  ${MAP} crs convert --from EPSG:999999 --to WGS84 --point 1,2)
geoloc_cli_test(crs_convert_no_input 1 "either one or more --point"
  ${MAP} crs convert --from WGS84 --to ECEF)
geoloc_cli_test(crs_info_rd 0 "Amersfoort / RD New" ${MAP} crs info EPSG:28992)

geoloc_cli_test(localize_help 0 "geopose" ${LOC} --help)
geoloc_cli_test(localize_version 0 "geoloc-localize \\(geoloc\\)" ${LOC} --version)
# A nadir camera 100 m above the map origin of a UTM 31N map, image top to grid north: omega=phi=kappa=0.
geoloc_cli_test(localize_geopose 0 "\"pitch\": -(89\\.99999|90\\.0)"
  ${LOC} geopose --crs UTM:31N --crs-from-map 1,1,0,0,0,593139.4689,5763197.8189,0
  --cam-from-map 0,1,0,0,0,0,100)
geoloc_cli_test(localize_geopose_geographic_crs 1 "must be Cartesian"
  ${LOC} geopose --crs WGS84 --crs-from-map 1,1,0,0,0,0,0,0 --cam-from-map 1,0,0,0,0,0,0)

add_test(NAME cli.crs_vs_cs2cs COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/crs_vs_cs2cs.sh ${MAP})
add_test(NAME cli.csv_convert COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/csv_convert.sh ${MAP})
set_tests_properties(cli.crs_vs_cs2cs cli.csv_convert PROPERTIES LABELS "cli")

set(SYNTH $<TARGET_FILE:geoloc-synth>)
geoloc_cli_test(synth_help 0 "--stations.*Laser scanner stations" ${SYNTH} --help)
geoloc_cli_test(synth_bad_buildings 1 "num_buildings.*expected 1-200" ${SYNTH} --out ${CMAKE_CURRENT_BINARY_DIR}/synth_bad --buildings 0)
geoloc_cli_test(synth_drone_below_roofs 1 "fly at least 10 m above" ${SYNTH} --out ${CMAKE_CURRENT_BINARY_DIR}/synth_low
  --buildings 2 --stations 1 --drone-altitude 10,20 --street-priors 0 --street-queries 0)
add_test(NAME cli.synth_small_scene COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/synth_scene.sh ${SYNTH})
set_tests_properties(cli.synth_small_scene PROPERTIES LABELS "cli")

add_test(NAME cli.map_package COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/map_package.sh ${SYNTH} ${MAP})
set_tests_properties(cli.map_package PROPERTIES LABELS "cli")
geoloc_cli_test(map_validate_not_a_package 1 "not a GeoPackage" ${MAP} validate ${CMAKE_CURRENT_SOURCE_DIR}/expect.sh)
add_test(NAME cli.scan_build COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scan_build.sh ${SYNTH} ${MAP})
set_tests_properties(cli.scan_build PROPERTIES LABELS "cli")
# Real data: airborne LiDAR of Delft (AHN3, RD New) through the scan mapper, and the footprint evaluation.
add_test(NAME integration.delft_scan_build COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/delft_scan_build.sh ${MAP}
  ${PROJECT_SOURCE_DIR}/../shared/data/delft-ahn3-bgt)
set_tests_properties(integration.delft_scan_build PROPERTIES LABELS "integration")

set(DATASET $<TARGET_FILE:geoloc-dataset>)
add_test(NAME cli.ground_localization COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/ground_localization.sh ${SYNTH} ${MAP} ${LOC} ${DATASET})
set_tests_properties(cli.ground_localization PROPERTIES LABELS "cli")
add_test(NAME cli.batch_kill_resume COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/batch_kill_resume.sh ${SYNTH} ${MAP} ${LOC} ${DATASET})
set_tests_properties(cli.batch_kill_resume PROPERTIES LABELS "cli")
geoloc_cli_test(localize_image_help 0 "--method.*kim2015" ${LOC} image --help)
geoloc_cli_test(dataset_kitti_missing 1 "Directory does not exist" ${DATASET} kitti --root /nonexistent --out ${CMAKE_CURRENT_BINARY_DIR}/k)
# Real data: Strecha fountain-P11 through the SfM map path (build-sfm, COLMAP), localization of a left-out image.
add_test(NAME integration.strecha_sfm COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/strecha_sfm.sh $<TARGET_FILE_DIR:geoloc-map>
  ${PROJECT_SOURCE_DIR}/../shared/data)
set_tests_properties(integration.strecha_sfm PROPERTIES LABELS "integration" TIMEOUT 900)
# Real data: KITTI drive 0009, laser ray casting map and ground localization of the every-5th-frame queries.
add_test(NAME integration.kitti_ground COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/kitti_ground.sh $<TARGET_FILE_DIR:geoloc-map>
  ${PROJECT_SOURCE_DIR}/../shared/data)
set_tests_properties(integration.kitti_ground PROPERTIES LABELS "integration")
geoloc_cli_test(localize_export_bad_format 1 "expected GeoJSON, KML, GPKG, CSV, Shapefile, COLMAP, kapture, OPK or EXIF" ${LOC} export --results ${CMAKE_CURRENT_SOURCE_DIR} --format DXF --out ${CMAKE_CURRENT_BINARY_DIR}/x.dxf)
add_test(NAME cli.overhead_localization COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/overhead_localization.sh ${SYNTH} ${MAP} ${LOC} ${DATASET}
  ${PROJECT_SOURCE_DIR}/examples/make-example-scene.sh)
set_tests_properties(cli.overhead_localization PROPERTIES LABELS "cli")
geoloc_cli_test(localize_overhead_help 0 "--mode.*overhead" ${LOC} image --help)
# Real data: two overlapping DJI nadir photos, rotation and translation by the Hough + FDCM modules.
add_test(NAME integration.drone_pair_alignment COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/drone_pair_alignment.sh ${LOC}
  ${PROJECT_SOURCE_DIR}/../shared/data)
set_tests_properties(integration.drone_pair_alignment PROPERTIES LABELS "integration")
