#pragma once
// `geoloc-dataset strecha`: converts a Strecha multi-view scene (fountain-P11, Herz-Jesus-P8: images/*.jpg and
// gt_dense_cameras/<image>.camera) into geoloc inputs: cameras.txt (PINHOLE from K; the images are undistorted)
// and the ground-truth poses (poses.txt, cam_from_world). The .camera convention (../shared/data/strecha/SOURCE.md):
// three lines K, one line distortion, three lines R (camera -> world), one line t (the camera centre, metres),
// one line "width height"; x ~ K R^T (X - t). The world frame is the scene's laser-scan frame (no CRS).
#include <CLI/CLI.hpp>

namespace geoloc::tools {

void AddStrechaCommand(CLI::App& app);

}  // namespace geoloc::tools
