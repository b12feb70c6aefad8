#pragma once
// Camera orientation angles. Every convention is drawn and explained in docs/frames.md.
//
// Camera frame (COLMAP / OpenCV): x right, y down, z forward along the optical axis.
//
// Heading/pitch/roll (DJI gimbal and aerospace Tait-Bryan z-y'-x'' convention), relative to a local
// east-north-up (ENU) frame at the camera, i.e. true north:
//   body frame FRD: x forward = optical axis, y right = image x, z down = image y;
//   ned_from_body = Rz(heading) * Ry(pitch) * Rx(roll);
//   heading: degrees clockwise from north of the optical axis; pitch: degrees above the horizon (-90 = nadir);
//   roll: degrees about the optical axis, positive when the image's right side goes down.
//   A nadir camera with heading 0 has the top of its image pointing north.
//
// Omega/phi/kappa (photogrammetric PATB convention, as Pix4D, Metashape and Bingo use it), relative to the axes of
// a projected CRS (x = easting, y = northing, z = up), i.e. grid north:
//   crs_from_camB = Rx(omega) * Ry(phi) * Rz(kappa), where camB = (x right, y up, z backwards) = diag(1,-1,-1) * cam.
//   A nadir camera whose image top points to grid north has omega = phi = kappa = 0.
//
// At the singular attitudes (pitch = +-90 deg, phi = +-90 deg) the decomposition puts the whole rotation about the
// vertical axis into heading (roll = 0) and into omega (kappa = 0) respectively.
#include <Eigen/Core>

namespace geoloc {

struct HeadingPitchRoll {
  double heading_deg = 0;  // [0, 360) clockwise from north
  double pitch_deg = 0;    // [-90, 90], -90 = looking straight down
  double roll_deg = 0;     // (-180, 180]
};

struct OmegaPhiKappa {
  double omega_deg = 0;  // (-180, 180]
  double phi_deg = 0;    // [-90, 90]
  double kappa_deg = 0;  // (-180, 180]
};

// enu_from_cam rotation from heading/pitch/roll, and back.
Eigen::Matrix3d EnuFromCamRotation(const HeadingPitchRoll& hpr);
HeadingPitchRoll HeadingPitchRollFromRotation(const Eigen::Matrix3d& enu_from_cam);

// crs_from_cam rotation (CRS axes easting, northing, up) from omega/phi/kappa, and back.
Eigen::Matrix3d CrsFromCamRotation(const OmegaPhiKappa& opk);
OmegaPhiKappa OmegaPhiKappaFromRotation(const Eigen::Matrix3d& crs_from_cam);

// Elementary right-handed rotations about x, y, z (angle in radians).
Eigen::Matrix3d RotationX(double angle_rad);
Eigen::Matrix3d RotationY(double angle_rad);
Eigen::Matrix3d RotationZ(double angle_rad);

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double DegToRad(double deg) { return deg * (kPi / 180.0); }
inline constexpr double RadToDeg(double rad) { return rad * (180.0 / kPi); }
// Wraps an angle to (-180, 180] degrees.
double WrapDeg180(double deg);
// Wraps an angle to [0, 360) degrees.
double WrapDeg360(double deg);

}  // namespace geoloc
