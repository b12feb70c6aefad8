# Tests: GoogleTest unit tests (label `unit`), CLI tests of the real executables (label `cli`), and integration
# tests (label `integration`). Run one group with `ctest -L unit`.
find_package(GTest REQUIRED)
include(GoogleTest)

# geoloc_add_test(NAME <name> SRCS ... DEPS ... [LABELS ...]): one gtest executable, registered test by test.
function(geoloc_add_test)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS;LABELS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  geoloc_set_warnings(${ARG_NAME})
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  gtest_discover_tests(${ARG_NAME} PROPERTIES LABELS "${ARG_LABELS}" DISCOVERY_TIMEOUT 60)
endfunction()

geoloc_add_test(NAME core_test SRCS unit/core_test.cc DEPS geoloc::core geoloc::text)
geoloc_add_test(NAME rigid3_test SRCS unit/rigid3_test.cc DEPS geoloc::geometry)
geoloc_add_test(NAME angles_test SRCS unit/angles_test.cc DEPS geoloc::geometry)
geoloc_add_test(NAME camera_models_test SRCS unit/camera_models_test.cc DEPS geoloc::camera)
geoloc_add_test(NAME geodesy_test SRCS unit/geodesy_test.cc DEPS geoloc::geodesy PROJ::proj)
geoloc_add_test(NAME crs_test SRCS unit/crs_test.cc DEPS geoloc::geodesy)
geoloc_add_test(NAME georeference_test SRCS unit/georeference_test.cc DEPS geoloc::geodesy)
geoloc_add_test(NAME similarity_fit_test SRCS unit/similarity_fit_test.cc DEPS geoloc::geodesy)
geoloc_add_test(NAME map_package_test SRCS unit/map_package_test.cc DEPS geoloc::map_package SQLite::SQLite3)
target_compile_definitions(map_package_test PRIVATE GEOLOC_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
geoloc_add_test(NAME las_test SRCS unit/las_test.cc DEPS geoloc::pointcloud)
geoloc_add_test(NAME scan_mapping_test SRCS unit/scan_mapping_test.cc DEPS geoloc::scan_mapping)
geoloc_add_test(NAME station_alignment_test SRCS unit/station_alignment_test.cc DEPS geoloc::scan_mapping geoloc::synth)
geoloc_add_test(NAME point_raycaster_test SRCS unit/point_raycaster_test.cc DEPS geoloc::raycast)
geoloc_add_test(NAME free_space_test SRCS unit/free_space_test.cc DEPS geoloc::image_mapping)
geoloc_add_test(NAME descriptor_index_test SRCS unit/descriptor_index_test.cc DEPS geoloc::descriptor_index)
geoloc_add_test(NAME ply_test SRCS unit/ply_test.cc DEPS geoloc::pointcloud)
geoloc_add_test(NAME text_cloud_test SRCS unit/text_cloud_test.cc DEPS geoloc::pointcloud)
geoloc_add_test(NAME exif_test SRCS unit/exif_test.cc DEPS geoloc::image_meta opencv_imgcodecs)
geoloc_add_test(NAME raycast_test SRCS unit/raycast_test.cc DEPS geoloc::raycast)
geoloc_add_test(NAME synth_test SRCS unit/synth_test.cc
  DEPS geoloc::synth geoloc::pointcloud geoloc::image_meta opencv_imgproc opencv_features2d nlohmann_json::nlohmann_json)

# Real-data integration tests read ../shared/data beside the repository (never copied into it).
get_filename_component(GEOLOC_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
geoloc_add_test(NAME cityjson_test SRCS integration/cityjson_test.cc DEPS geoloc::synth LABELS integration)
target_compile_definitions(cityjson_test PRIVATE GEOLOC_SHARED_DATA_DIR="${GEOLOC_SHARED_DATA_DIR}")
geoloc_add_test(NAME delft_georef_test SRCS integration/delft_georef_test.cc DEPS geoloc::geodesy nlohmann_json::nlohmann_json LABELS integration)
target_compile_definitions(delft_georef_test PRIVATE GEOLOC_SHARED_DATA_DIR="${GEOLOC_SHARED_DATA_DIR}")

add_subdirectory(cli)
add_subdirectory(consumer)
