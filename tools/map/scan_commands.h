#pragma once
// `geoloc-map build --scans ...` (map layers from laser scans) and `geoloc-map eval-scan-map` (against a synthetic
// scene's ground truth).
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddScanCommands(CLI::App& app);

}  // namespace geoloc::tools
