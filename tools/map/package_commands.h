#pragma once
// `geoloc-map info | validate | export | upgrade | georef | import-synthetic`: the map-package commands.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddPackageCommands(CLI::App& app);

}  // namespace geoloc::tools
