#pragma once
// `geoloc-localize export`: localization results (JSON directory) to GIS formats through GDAL/OGR.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddExportCommand(CLI::App& app);

}  // namespace geoloc::tools
