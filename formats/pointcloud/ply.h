#pragma once
// PLY point clouds (Turk 1994; ascii, binary_little_endian and binary_big_endian 1.0): the `vertex` element with
// x, y, z (any numeric type) and, when present, intensity (or scalar_intensity), classification (or label),
// point_source_id and user_data. Other elements and properties are skipped.
#include <istream>
#include <ostream>
#include <string>

#include "formats/pointcloud/point_cloud.h"

namespace geoloc {

// Throws InputError naming the file, the header line or the byte offset: not a PLY file, an unknown format or
// type, no x/y/z, list properties before the vertices, a truncated body, non-finite coordinates.
PointCloud ReadPly(const std::string& path);
PointCloud ReadPly(std::istream& in, const std::string& source);

// Writes binary_little_endian PLY with double x, y, z and the attributes the cloud has, atomically.
void WritePly(const std::string& path, const PointCloud& cloud, const std::string& comment = "");
void WritePly(std::ostream& out, const PointCloud& cloud, const std::string& comment);

}  // namespace geoloc
