#include "formats/geometry/angles.h"

#include <cmath>

namespace geoloc {
namespace {
// Columns: the camera axes (x right, y down, z forward) in the FRD body frame.
const Eigen::Matrix3d& BodyFromCam() {
  static const Eigen::Matrix3d m = (Eigen::Matrix3d() << 0, 0, 1, 1, 0, 0, 0, 1, 0).finished();
  return m;
}
// ENU <-> NED swaps x/y and negates z; the matrix is its own inverse.
const Eigen::Matrix3d& EnuFromNed() {
  static const Eigen::Matrix3d m = (Eigen::Matrix3d() << 0, 1, 0, 1, 0, 0, 0, 0, -1).finished();
  return m;
}
const Eigen::Matrix3d& CamBFromCam() {
  static const Eigen::Matrix3d m = Eigen::Vector3d(1, -1, -1).asDiagonal();
  return m;
}
constexpr double kSingular = 1e-9;
}  // namespace

Eigen::Matrix3d RotationX(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return (Eigen::Matrix3d() << 1, 0, 0, 0, c, -s, 0, s, c).finished();
}
Eigen::Matrix3d RotationY(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return (Eigen::Matrix3d() << c, 0, s, 0, 1, 0, -s, 0, c).finished();
}
Eigen::Matrix3d RotationZ(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return (Eigen::Matrix3d() << c, -s, 0, s, c, 0, 0, 0, 1).finished();
}

double WrapDeg180(double deg) {
  double w = std::fmod(deg, 360.0);
  if (w <= -180.0) w += 360.0;
  if (w > 180.0) w -= 360.0;
  return w;
}

double WrapDeg360(double deg) {
  double w = std::fmod(deg, 360.0);
  if (w < 0) w += 360.0;
  if (w >= 360.0) w -= 360.0;
  return w;
}

Eigen::Matrix3d EnuFromCamRotation(const HeadingPitchRoll& hpr) {
  const Eigen::Matrix3d ned_from_body = RotationZ(DegToRad(hpr.heading_deg)) * RotationY(DegToRad(hpr.pitch_deg)) *
                                        RotationX(DegToRad(hpr.roll_deg));
  return EnuFromNed() * ned_from_body * BodyFromCam();
}

HeadingPitchRoll HeadingPitchRollFromRotation(const Eigen::Matrix3d& enu_from_cam) {
  const Eigen::Matrix3d m = EnuFromNed() * enu_from_cam * BodyFromCam().transpose();  // ned_from_body
  HeadingPitchRoll out;
  const double cos_pitch = std::hypot(m(0, 0), m(1, 0));
  out.pitch_deg = RadToDeg(std::atan2(-m(2, 0), cos_pitch));
  if (cos_pitch > kSingular) {
    out.heading_deg = RadToDeg(std::atan2(m(1, 0), m(0, 0)));
    out.roll_deg = RadToDeg(std::atan2(m(2, 1), m(2, 2)));
  } else {  // pitch = +-90: column 1 of Rz(h) Ry(p) is (-sin h, cos h, 0) when roll = 0.
    out.heading_deg = RadToDeg(std::atan2(-m(0, 1), m(1, 1)));
    out.roll_deg = 0.0;
  }
  out.heading_deg = WrapDeg360(out.heading_deg);
  out.roll_deg = WrapDeg180(out.roll_deg);
  return out;
}

Eigen::Matrix3d CrsFromCamRotation(const OmegaPhiKappa& opk) {
  const Eigen::Matrix3d crs_from_camb = RotationX(DegToRad(opk.omega_deg)) * RotationY(DegToRad(opk.phi_deg)) *
                                        RotationZ(DegToRad(opk.kappa_deg));
  return crs_from_camb * CamBFromCam();
}

OmegaPhiKappa OmegaPhiKappaFromRotation(const Eigen::Matrix3d& crs_from_cam) {
  const Eigen::Matrix3d m = crs_from_cam * CamBFromCam().transpose();  // crs_from_camB
  OmegaPhiKappa out;
  const double cos_phi = std::hypot(m(1, 2), m(2, 2));
  out.phi_deg = RadToDeg(std::atan2(m(0, 2), cos_phi));
  if (cos_phi > kSingular) {
    out.omega_deg = RadToDeg(std::atan2(-m(1, 2), m(2, 2)));
    out.kappa_deg = RadToDeg(std::atan2(-m(0, 1), m(0, 0)));
  } else {  // phi = +-90: with kappa = 0, column 1 of Rx(w) Ry(p) is (0, cos w, sin w).
    out.omega_deg = RadToDeg(std::atan2(m(2, 1), m(1, 1)));
    out.kappa_deg = 0.0;
  }
  out.omega_deg = WrapDeg180(out.omega_deg);
  out.kappa_deg = WrapDeg180(out.kappa_deg);
  return out;
}

}  // namespace geoloc
