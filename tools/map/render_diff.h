#pragma once
// `geoloc-map render` (a plan view of a map, PNG or SVG, drawn with Cairo) and `geoloc-map diff`.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddRenderDiffCommands(CLI::App& app);

}  // namespace geoloc::tools
