#pragma once
// `geoloc-localize image` (ground images against a map's prior images; JSON per image) and `geoloc-localize eval`
// (results against ground-truth poses: error tables).
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddImageCommand(CLI::App& app);
void AddBatchCommand(CLI::App& app);
void AddEvalCommand(CLI::App& app);

}  // namespace geoloc::tools
