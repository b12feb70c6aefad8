#pragma once
// Reads a point cloud file of any format geoloc knows, chosen by its extension.
#include <string>

#include "formats/pointcloud/point_cloud.h"

namespace geoloc {

// .las (1.0-1.4), .ply, .pcd, .xyz/.pts/.txt/.csv (with `text_columns`, see TextCloudOptions::columns; empty =
// the default). .laz gets "compressed LAS is not supported; decompress it first". Throws InputError.
PointCloud ReadPointCloudFile(const std::string& path, const std::string& text_columns = "");

}  // namespace geoloc
