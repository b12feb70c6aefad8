cmake_minimum_required(VERSION 3.25)
# C is enabled because PCL's CMake config pulls in VTK, whose MPI target needs the C language.
project(geoloc VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(GEOLOC_BUILD_TESTS "Build the unit, CLI and integration tests" ON)
option(GEOLOC_BUILD_BENCHMARKS "Build the Google Benchmark kernels in benchmarks/" ON)
option(GEOLOC_WERROR "Treat warnings in geoloc's own code as errors" OFF)
set(GEOLOC_SANITIZE "" CACHE STRING "Comma-separated sanitizers for the whole build, e.g. address,undefined")

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

if(GEOLOC_SANITIZE)
  add_compile_options(-fsanitize=${GEOLOC_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${GEOLOC_SANITIZE})
endif()

list(APPEND CMAKE_MODULE_PATH "${PROJECT_SOURCE_DIR}/cmake" "/usr/share/cmake/geographiclib")
include(GNUInstallDirs)
include(GeolocHelpers)

# ---- dependencies used by formats/ (the bottom layer) ----
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(GeographicLib 2.1 REQUIRED)
find_package(PROJ 9 CONFIG REQUIRED)
find_package(CLI11 2.1 REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(embree 3 REQUIRED)
find_package(exiv2 REQUIRED CONFIG)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d flann ximgproc)
find_package(GDAL 3.6 REQUIRED CONFIG)
find_package(SQLite3 REQUIRED)
find_package(OpenSSL 3 REQUIRED COMPONENTS Crypto)

set(GEOLOC_VERSION_STRING "${PROJECT_VERSION}")
configure_file(formats/core/version.h.in "${PROJECT_BINARY_DIR}/generated/formats/core/version.h" @ONLY)

add_subdirectory(formats)
add_subdirectory(mapping)
add_subdirectory(localization)
add_subdirectory(tools)
geoloc_check_layering()

if(GEOLOC_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

if(GEOLOC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# ---- install and exported CMake package: find_package(geoloc) ----
include(CMakePackageConfigHelpers)
install(EXPORT geolocTargets NAMESPACE geoloc:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/geoloc)
configure_package_config_file(cmake/geolocConfig.cmake.in "${PROJECT_BINARY_DIR}/geolocConfig.cmake"
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/geoloc)
write_basic_package_version_file("${PROJECT_BINARY_DIR}/geolocConfigVersion.cmake" COMPATIBILITY SameMinorVersion)
install(FILES "${PROJECT_BINARY_DIR}/geolocConfig.cmake" "${PROJECT_BINARY_DIR}/geolocConfigVersion.cmake"
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/geoloc)
install(FILES "${PROJECT_BINARY_DIR}/generated/formats/core/version.h"
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/geoloc/formats/core)
