#pragma once
// `geoloc-dataset kitti`: converts a KITTI raw drive (synced) into geoloc inputs: camera 0's cameras.txt, the
// ground-truth poses of every frame (OXTS through GeographicLib in a local ENU frame at frame 0, then the
// IMU -> velodyne -> camera 0 -> rectified chain), the velodyne scans registered in that frame (one LAS), and the
// map/query image lists of a split. Layout and conventions: ../shared/data/kitti-raw-*/SOURCE.md.
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddKittiCommand(CLI::App& app);

}  // namespace geoloc::tools
