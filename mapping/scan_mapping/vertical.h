#pragma once
// The vertical direction of a scan (seed 000, section 4.1), two ways:
//  - PCA: the eigenvector of the smallest eigenvalue of the point covariance (a campus is wider than it is tall);
//  - normals: the axis most orthogonal to the facade normals: the smallest eigenvector of sum n n^T over the normals
//    nearly perpendicular to the current estimate, iterated with a shrinking tolerance (ground normals, parallel to
//    the vertical, drop out of the sum).
#include <Eigen/Core>
#include <string>
#include <vector>

namespace geoloc {

struct VerticalEstimate {
  bool success = false;
  std::string reason;
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  // unit, z component >= 0
  int num_used = 0;                                 // points or normals that decided it
  double tilt_deg = 0;                              // angle between `up` and the input z axis
};

VerticalEstimate VerticalFromPca(const std::vector<Eigen::Vector3d>& points);

// `initial` is the first guess (the input z axis: scans are roughly upright, tilted by up to ~20 deg).
VerticalEstimate VerticalFromNormals(const std::vector<Eigen::Vector3d>& normals,
                                     const Eigen::Vector3d& initial = Eigen::Vector3d::UnitZ());

// The rotation that maps `up` onto +z with the least turn (map_from_scan).
Eigen::Matrix3d RotationToZUp(const Eigen::Vector3d& up);

}  // namespace geoloc
