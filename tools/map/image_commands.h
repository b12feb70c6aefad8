#pragma once
// `geoloc-map add-images`: prior images of known pose, their SIFT keypoints given 3D points by ray casting into a
// laser point cloud (seed 001, sec. 2.1).
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddImageCommands(CLI::App& app);

}  // namespace geoloc::tools
