# mapping/: turns raw scans and SfM reconstructions into map layers (planes, outlines, levels, segments,
# keypoints). Builds on formats/; may use PCL and CGAL, inside .cc files only (they compile slowly).
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search features segmentation registration)
find_package(CGAL 5.5 REQUIRED)

geoloc_add_library(NAME scan_mapping
  SRCS scan_mapping/vertical.cc scan_mapping/scan_mapper.cc scan_mapping/station_alignment.cc scan_mapping/normals.cc scan_mapping/scan_filter.cc
  HDRS scan_mapping/vertical.h scan_mapping/scan_mapper.h scan_mapping/station_alignment.h scan_mapping/normals.h scan_mapping/scan_filter.h
  PUBLIC_DEPS geoloc::map_package geoloc::pointcloud geoloc::geometry Eigen3::Eigen
  PRIVATE_DEPS ${PCL_LIBRARIES} CGAL::CGAL)
target_include_directories(geoloc_scan_mapping SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(geoloc_scan_mapping PRIVATE ${PCL_DEFINITIONS})
# GCC 12 reports -Warray-bounds inside Eigen's SSE loads instantiated by PCL's registration templates (a known
# false positive of Eigen 3.4 with GCC 12), not in our code.
set_source_files_properties(scan_mapping/station_alignment.cc PROPERTIES COMPILE_OPTIONS -Wno-array-bounds)

# Keypoint maps from posed prior images ray-cast into a laser cloud (no PCL/CGAL needed).
geoloc_add_library(NAME image_mapping
  SRCS image_mapping/posed_images.cc image_mapping/free_space.cc
  HDRS image_mapping/posed_images.h image_mapping/free_space.h
  PUBLIC_DEPS geoloc::map_package geoloc::features geoloc::raycast geoloc::camera geoloc::geometry
  PRIVATE_DEPS geoloc::core geoloc::text opencv_flann opencv_core)

# Keypoint maps from COLMAP reconstructions: runs the colmap CLI on geoloc's features and imports the model.
geoloc_add_library(NAME sfm_mapping
  SRCS sfm_mapping/colmap_sfm.cc
  HDRS sfm_mapping/colmap_sfm.h
  PUBLIC_DEPS geoloc::map_package geoloc::features geoloc::camera geoloc::geometry
  PRIVATE_DEPS geoloc::colmap geoloc::core)
