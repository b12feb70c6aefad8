#include "mapping/scan_mapping/vertical.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cmath>

namespace geoloc {
namespace {
constexpr double kDeg = 3.14159265358979323846 / 180.0;

VerticalEstimate Finish(Eigen::Vector3d up, int used) {
  VerticalEstimate e;
  if (up.z() < 0) up = -up;
  e.up = up.normalized();
  e.success = true;
  e.reason = "ok";
  e.num_used = used;
  e.tilt_deg = std::acos(std::clamp(e.up.z(), -1.0, 1.0)) / kDeg;
  return e;
}
}  // namespace

VerticalEstimate VerticalFromPca(const std::vector<Eigen::Vector3d>& points) {
  VerticalEstimate e;
  if (points.size() < 3) {
    e.reason = "fewer than 3 points";
    return e;
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : points) cov += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  const Eigen::Vector3d ev = es.eigenvalues();
  if (!(ev[2] > 0) || ev[1] < 1e-6 * ev[2]) {
    e.reason = "the points lie on a line: no plane, no vertical";
    return e;
  }
  if (ev[1] - ev[0] < 0.05 * ev[1]) {
    e.reason = "the two smallest spreads are equal: the scan's shape does not single out a vertical";
    return e;
  }
  return Finish(es.eigenvectors().col(0), static_cast<int>(points.size()));
}

VerticalEstimate VerticalFromNormals(const std::vector<Eigen::Vector3d>& normals, const Eigen::Vector3d& initial) {
  VerticalEstimate e;
  Eigen::Vector3d up = initial.normalized();
  int used = 0;
  for (double tol_deg : {25.0, 10.0, 5.0, 3.0}) {
    Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
    used = 0;
    const double max_dot = std::sin(tol_deg * kDeg);
    for (const Eigen::Vector3d& n : normals) {
      if (std::abs(n.dot(up)) < max_dot) {
        m += n * n.transpose();
        ++used;
      }
    }
    if (used < 10) {
      e.reason = "only " + std::to_string(used) + " normals are nearly horizontal: the scan has no vertical structure";
      return e;
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(m);
    if (es.eigenvalues()[1] < 1e-3 * es.eigenvalues()[2]) {
      e.reason = "all facade normals point the same way: one wall cannot fix the vertical";
      return e;
    }
    Eigen::Vector3d next = es.eigenvectors().col(0);
    if (next.dot(up) < 0) next = -next;
    up = next;
  }
  return Finish(up, used);
}

Eigen::Matrix3d RotationToZUp(const Eigen::Vector3d& up) {
  return Eigen::Quaterniond::FromTwoVectors(up.normalized(), Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

}  // namespace geoloc
