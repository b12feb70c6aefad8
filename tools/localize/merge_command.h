#pragma once
// `geoloc-localize merge`: the result directories of several shards or machines into one.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddMergeCommand(CLI::App& app);

}  // namespace geoloc::tools
