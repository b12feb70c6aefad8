# formats/: the bottom layer. Core types, geometry, cameras, geodesy and (later) every file format.
# Each sub-area is its own small library so that link lines show the dependency graph.
geoloc_add_library(NAME core
  SRCS core/error.cc core/log.cc core/progress.cc core/atomic_file.cc core/sha256.cc
  HDRS core/error.h core/log.h core/progress.h core/atomic_file.h core/sha256.h core/parallel.h
  PRIVATE_DEPS OpenSSL::Crypto)

geoloc_add_library(NAME text
  SRCS text/csv.cc
  HDRS text/csv.h
  PUBLIC_DEPS geoloc::core)

geoloc_add_library(NAME geometry
  SRCS geometry/rigid3.cc geometry/angles.cc geometry/polygon2.cc
  HDRS geometry/rigid3.h geometry/angles.h geometry/polygon2.h
  PUBLIC_DEPS geoloc::core Eigen3::Eigen)

geoloc_add_library(NAME camera
  SRCS camera/camera_models.cc camera/pose_files.cc camera/triangulation.cc
  HDRS camera/camera_models.h camera/pose_files.h camera/triangulation.h
  PUBLIC_DEPS geoloc::core geoloc::geometry Eigen3::Eigen)

# The only library that touches GeographicLib and PROJ (privately: neither appears in its headers).
geoloc_add_library(NAME geodesy
  SRCS geodesy/geodesy.cc geodesy/crs.cc geodesy/georeference.cc geodesy/similarity_fit.cc
  HDRS geodesy/geodesy.h geodesy/crs.h geodesy/georeference.h geodesy/similarity_fit.h
  PUBLIC_DEPS geoloc::core geoloc::geometry Eigen3::Eigen
  PRIVATE_DEPS PROJ::proj ${GeographicLib_LIBRARIES})
target_include_directories(geoloc_geodesy SYSTEM PRIVATE ${GeographicLib_INCLUDE_DIRS})

# Ray casting against triangle meshes and into point clouds (Embree, private).
geoloc_add_library(NAME raycast
  SRCS geometry/mesh_raycaster.cc geometry/point_raycaster.cc
  HDRS geometry/mesh_raycaster.h geometry/point_raycaster.h
  PUBLIC_DEPS geoloc::core Eigen3::Eigen
  PRIVATE_DEPS embree)

geoloc_add_library(NAME pointcloud
  SRCS pointcloud/las.cc pointcloud/ply.cc pointcloud/text_cloud.cc pointcloud/cloud_file.cc
  HDRS pointcloud/point_cloud.h pointcloud/las.h pointcloud/ply.h pointcloud/text_cloud.h pointcloud/cloud_file.h
  PUBLIC_DEPS geoloc::core Eigen3::Eigen)

# EXIF/XMP through Exiv2 (private).
geoloc_add_library(NAME image_meta
  SRCS image/exif.cc
  HDRS image/exif.h
  PUBLIC_DEPS geoloc::core
  PRIVATE_DEPS exiv2lib)

# Drone flight logs (AirData CSV, geoloc CSV): a photo's position, height and gimbal at its capture time.
geoloc_add_library(NAME flight_log
  SRCS flight_log/flight_log.cc
  HDRS flight_log/flight_log.h
  PUBLIC_DEPS geoloc::core geoloc::image_meta
  PRIVATE_DEPS geoloc::text geoloc::geometry)

# The map package: GeoPackage written through GDAL/OGR, read through SQLite.
geoloc_add_library(NAME map_package
  SRCS map_package/map_package.cc map_package/map_package_io.cc
  HDRS map_package/map_package.h map_package/map_package_io.h
  PUBLIC_DEPS geoloc::core geoloc::camera geoloc::geometry geoloc::geodesy
  PRIVATE_DEPS GDAL::GDAL SQLite::SQLite3 nlohmann_json::nlohmann_json)

# COLMAP sparse models (text and binary) and feature databases (SQLite, private): the SfM map path.
geoloc_add_library(NAME colmap
  SRCS colmap/colmap_model.cc colmap/colmap_database.cc
  HDRS colmap/colmap_model.h colmap/colmap_database.h
  PUBLIC_DEPS geoloc::core geoloc::camera geoloc::geometry Eigen3::Eigen
  PRIVATE_DEPS SQLite::SQLite3)

# Localization results: one SQLite file per batch run (docs/formats/results.md).
geoloc_add_library(NAME results
  SRCS results/results_store.cc
  HDRS results/results_store.h
  PUBLIC_DEPS geoloc::core
  PRIVATE_DEPS SQLite::SQLite3 nlohmann_json::nlohmann_json)

# SIFT features of prior and query images (OpenCV features2d, private).
geoloc_add_library(NAME features
  SRCS features/features.cc
  HDRS features/features.h
  PUBLIC_DEPS geoloc::core Eigen3::Eigen
  PRIVATE_DEPS opencv_features2d opencv_imgproc opencv_imgcodecs)
