#pragma once
// `geoloc-map build-sfm`: keypoint maps from COLMAP reconstructions (mapping/sfm_mapping/colmap_sfm.h): runs the
// colmap CLI on geoloc's SIFT features (point_triangulator with known poses, mapper without), or imports an
// existing COLMAP workspace.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddSfmCommands(CLI::App& app);

}  // namespace geoloc::tools
