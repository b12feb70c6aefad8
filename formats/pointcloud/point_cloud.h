#pragma once
// A point cloud in memory: double-precision coordinates (real scans carry UTM/RD coordinates that float32 cannot
// hold to the millimetre) and the per-point attributes geoloc uses. Attribute vectors are empty or one per point.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace geoloc {

struct PointCloud {
  std::vector<Eigen::Vector3d> xyz;            // metres (or the CRS's units)
  std::vector<std::uint16_t> intensity;
  std::vector<std::uint8_t> classification;    // ASPRS classes
  std::vector<std::uint16_t> point_source_id;  // e.g. the scanner station
  std::vector<std::uint8_t> user_data;
  std::vector<double> gps_time;

  size_t size() const { return xyz.size(); }
};

}  // namespace geoloc
