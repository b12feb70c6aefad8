#pragma once
// `geoloc-localize geopose`: turns a cam_from_map pose and a map georeference into where the camera stands on
// Earth (lat/lon/h, E/N/h) and how it is turned (heading/pitch/roll, omega/phi/kappa). The last step of every
// localizer, available on its own for checking poses from other tools.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddGeoposeCommand(CLI::App& app);

}  // namespace geoloc::tools
