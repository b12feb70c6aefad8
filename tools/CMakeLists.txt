# tools/: thin executables over the libraries. Each links only the libraries its commands use.
# glog: Ceres logs through it; the tools keep its messages quiet unless --log-level debug.
find_package(glog REQUIRED CONFIG)
geoloc_add_library(NAME cli
  SRCS common/cli.cc
  HDRS common/cli.h
  PUBLIC_DEPS geoloc::core CLI11::CLI11
  PRIVATE_DEPS glog::glog)

# Atomic GIS exports through GDALVectorTranslate, shared by geoloc-map export and geoloc-localize export.
geoloc_add_library(NAME gdal_export
  SRCS common/gdal_export.cc
  HDRS common/gdal_export.h
  PUBLIC_DEPS geoloc::core GDAL::GDAL)

find_package(PkgConfig REQUIRED)
pkg_check_modules(Cairo REQUIRED IMPORTED_TARGET cairo>=1.16 cairo-svg cairo-png)
geoloc_add_executable(NAME geoloc-map
  SRCS map/main.cc map/crs_commands.cc map/package_commands.cc map/render_diff.cc map/scan_commands.cc map/image_commands.cc map/sfm_commands.cc map/provenance.cc
  DEPS PkgConfig::Cairo geoloc::scan_mapping geoloc::image_mapping geoloc::sfm_mapping geoloc::colmap geoloc::descriptor_index geoloc::pointcloud geoloc::cli geoloc::geodesy geoloc::text geoloc::map_package geoloc::image_meta geoloc::gdal_export GDAL::GDAL nlohmann_json::nlohmann_json
       opencv_features2d)

geoloc_add_executable(NAME geoloc-localize
  SRCS localize/main.cc localize/geopose_command.cc localize/image_command.cc localize/export_command.cc localize/align_command.cc localize/merge_command.cc localize/plots.cc
  DEPS geoloc::cli geoloc::geodesy geoloc::ground_localizer geoloc::overhead_localizer geoloc::flight_log geoloc::features geoloc::image_meta geoloc::map_package geoloc::results geoloc::gdal_export nlohmann_json::nlohmann_json GDAL::GDAL PkgConfig::Cairo
       opencv_calib3d opencv_features2d opencv_core)

# The synthetic scene generator: a library (used by the tests of mapping and localization) and its tool.
geoloc_add_library(NAME synth
  SRCS synth/scene.cc synth/campus.cc synth/cityjson.cc synth/scanner.cc synth/render.cc synth/generate.cc
  HDRS synth/rng.h synth/scene.h synth/campus.h synth/cityjson.h synth/scanner.h synth/render.h synth/generate.h
  PUBLIC_DEPS geoloc::raycast geoloc::camera geoloc::geometry geoloc::geodesy opencv_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS geoloc::pointcloud geoloc::image_meta geoloc::flight_log geoloc::text opencv_imgproc opencv_imgcodecs
               nlohmann_json::nlohmann_json)
geoloc_add_executable(NAME geoloc-synth
  SRCS synth/main.cc
  DEPS geoloc::cli geoloc::synth)

install(PROGRAMS install-deps.sh DESTINATION ${CMAKE_INSTALL_DATADIR}/geoloc)

geoloc_add_executable(NAME geoloc-dataset
  SRCS datasets/main.cc datasets/kitti.cc datasets/strecha.cc datasets/synthetic.cc
  DEPS geoloc::cli geoloc::camera geoloc::geodesy geoloc::pointcloud nlohmann_json::nlohmann_json)
