# localization/: computes image poses against a frozen map package. Builds on formats/ only and must never link
# PCL or CGAL (checked at configure time by geoloc_check_layering in the top-level CMakeLists.txt).
geoloc_add_library(NAME descriptor_index
  SRCS retrieval/descriptor_index.cc
  HDRS retrieval/descriptor_index.h
  PUBLIC_DEPS geoloc::map_package
  PRIVATE_DEPS opencv_flann opencv_core)

find_package(Ceres 2.1 REQUIRED)
geoloc_add_library(NAME ground_localizer
  SRCS ground/ground_localizer.cc
  HDRS ground/ground_localizer.h
  PUBLIC_DEPS geoloc::descriptor_index geoloc::features geoloc::map_package geoloc::camera
  PRIVATE_DEPS Ceres::ceres opencv_calib3d opencv_features2d opencv_flann opencv_core)

geoloc_add_library(NAME overhead_localizer
  SRCS overhead/fdcm.cc overhead/hough_rotation.cc overhead/overhead_localizer.cc overhead/neighbour_registration.cc overhead/photo_retrieval.cc
  HDRS overhead/fdcm.h overhead/hough_rotation.h overhead/overhead_localizer.h overhead/neighbour_registration.h overhead/photo_retrieval.h
  PUBLIC_DEPS geoloc::ground_localizer geoloc::map_package geoloc::camera geoloc::image_meta geoloc::flight_log
  PRIVATE_DEPS geoloc::features Ceres::ceres opencv_ximgproc opencv_calib3d opencv_features2d opencv_imgcodecs opencv_imgproc opencv_core)
