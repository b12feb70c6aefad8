# tools/: thin executables over the libraries. Each links only the libraries its commands use.
geoloc_add_library(NAME cli
  SRCS common/cli.cc
  HDRS common/cli.h
  PUBLIC_DEPS geoloc::core CLI11::CLI11)

geoloc_add_executable(NAME geoloc-map
  SRCS map/main.cc map/crs_commands.cc
  DEPS geoloc::cli geoloc::geodesy geoloc::text)

geoloc_add_executable(NAME geoloc-localize
  SRCS localize/main.cc localize/geopose_command.cc
  DEPS geoloc::cli geoloc::geodesy nlohmann_json::nlohmann_json)

install(PROGRAMS install-deps.sh DESTINATION ${CMAKE_INSTALL_DATADIR}/geoloc)
