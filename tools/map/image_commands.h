#pragma once
// `geoloc-map add-images`: prior images of known pose, their SIFT keypoints given 3D points by ray casting into a
// laser point cloud (seed 001, sec. 2.1).
#include <CLI/CLI.hpp>
#include <map>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/map_package/map_package.h"

namespace geoloc::tools {

void AddImageCommands(CLI::App& app);

// Shared by add-images and build-sfm.
// The camera `camera_id` of a cameras.txt, or its only camera (InputError naming the file otherwise).
Camera SelectCamera(const std::map<int, Camera>& cameras, int camera_id, const std::string& camera_file);
// The names of `image_list` (one per line, '#' comments), or every image file of `images_dir`, sorted.
std::vector<std::string> ReadImageNames(const std::string& images_dir, const std::string& image_list);
// Builds the ground localizer's descriptor index over the keypoints with a 3D point and stores it in the map, so
// that opening the map reads the trees instead of building them (docs/formats/map-package.md).
void StoreDescriptorIndex(MapPackage* m, int num_trees);

}  // namespace geoloc::tools
