#pragma once
// `geoloc-map crs convert` and `geoloc-map crs info`: coordinate conversion between any CRSs geoloc knows, from
// the command line or a CSV file, so that surveyors can check their control points.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddCrsCommands(CLI::App& app);

}  // namespace geoloc::tools
