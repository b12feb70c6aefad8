#pragma once
// `geoloc-dataset synthetic`: the street and drone images of a geoloc-synth scene as geoloc inputs: cameras.txt,
// poses files (prior poses for map building, query poses as ground truth) and image lists.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddSyntheticCommand(CLI::App& app);

}  // namespace geoloc::tools
