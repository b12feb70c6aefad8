#pragma once
// Point clouds in text and PCD files:
//  - XYZ / PTS / CSV / TXT: one point per line, numbers separated by spaces, tabs, commas or semicolons; a column
//    spec names what each column holds ("x,y,z,intensity", "x,y,z,-,-,-,classification", '-' skips a column;
//    default "x,y,z"). PTS files (Leica) start with a line holding the point count, which is checked. Lines starting
//    with '#' or '//' and a first line with no numbers (a header) are skipped.
//  - PCD (Point Cloud Library format, v0.7): DATA ascii and binary with fields x, y, z (float or double) and
//    optionally intensity; binary_compressed is refused with a clear error.
#include <istream>
#include <string>

#include "formats/pointcloud/point_cloud.h"

namespace geoloc {

struct TextCloudOptions {
  std::string columns = "x,y,z";  // what each column holds: x, y, z, intensity, classification, or - (ignored)
};

PointCloud ReadTextCloud(const std::string& path, const TextCloudOptions& options = TextCloudOptions());
PointCloud ReadTextCloud(std::istream& in, const std::string& source, bool pts_header, const TextCloudOptions& options);

PointCloud ReadPcd(const std::string& path);
PointCloud ReadPcd(std::istream& in, const std::string& source);

}  // namespace geoloc
