#pragma once
#include <CLI/CLI.hpp>

namespace geoloc::tools {
// `geoloc-localize align-pair`: the overhead localizer's rotation and translation modules on two overlapping real
// nadir photos, checked against a SIFT homography and the gimbal yaw difference (docs/cli.md).
void AddAlignPairCommand(CLI::App& app);
}  // namespace geoloc::tools
