#pragma once
// Rigid and similarity transforms with frame-named variables, after COLMAP's geometry/rigid3.h and sim3.h.
//
// A transform named `b_from_a` maps coordinates of a point in frame a to frame b: p_in_b = b_from_a * p_in_a.
// Composition reads right to left: c_from_a = c_from_b * b_from_a.
//
// Quaternion order: Eigen::Quaterniond stores (x, y, z, w) in memory but its constructor takes (w, x, y, z).
// Every file format of geoloc writes quaternions w first (qw qx qy qz), as COLMAP and Ceres do; the conversion
// lives in QuaternionToWxyz / QuaternionFromWxyz below and nowhere else.
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace geoloc {

struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // unit quaternion
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();          // metres, in the target frame

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& r, const Eigen::Vector3d& t) : rotation(r.normalized()), translation(t) {}
  Rigid3d(const Eigen::Matrix3d& r, const Eigen::Vector3d& t);

  // 3x4 matrix [R | t].
  Eigen::Matrix<double, 3, 4> ToMatrix() const;
  static Rigid3d FromMatrix(const Eigen::Matrix<double, 3, 4>& matrix);  // R is re-orthonormalized
  Eigen::Matrix4d ToHomogeneous() const;

  Rigid3d Inverse() const;
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return rotation * p + translation; }
  Rigid3d operator*(const Rigid3d& other) const;  // this * other: first other, then this

  // For a cam_from_world transform: the camera centre in world coordinates.
  Eigen::Vector3d InverseTranslation() const { return -(rotation.conjugate() * translation); }
};

// Interpolates between two transforms: slerp of the rotation, linear in translation. t in [0, 1].
Rigid3d InterpolateRigid3d(const Rigid3d& a, const Rigid3d& b, double t);

// Angle of the relative rotation between two rotations, radians in [0, pi].
double RotationAngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

// Similarity transform: p_in_b = scale * rotation * p_in_a + translation.
struct Sim3d {
  double scale = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Sim3d() = default;
  Sim3d(double s, const Eigen::Quaterniond& r, const Eigen::Vector3d& t)
      : scale(s), rotation(r.normalized()), translation(t) {}
  explicit Sim3d(const Rigid3d& rigid) : scale(1.0), rotation(rigid.rotation), translation(rigid.translation) {}

  Eigen::Matrix<double, 3, 4> ToMatrix() const;  // [s R | t]
  // From a 4x4 or 3x4 matrix [s R | t], e.g. the output of Eigen::umeyama. Throws InputError if not a similarity.
  static Sim3d FromMatrix(const Eigen::Matrix<double, 3, 4>& matrix);

  Sim3d Inverse() const;
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return scale * (rotation * p) + translation; }
  Sim3d operator*(const Sim3d& other) const;
  // Transforms a pose: given cam_from_a and this = b_from_a, returns cam_from_b (rigid; the scale goes into the
  // translation, as COLMAP's TransformCameraWorld does).
  Rigid3d TransformCamFromWorld(const Rigid3d& cam_from_a) const;
};

// (w, x, y, z) <-> Eigen. The only place that knows Eigen's storage order differs.
Eigen::Vector4d QuaternionToWxyz(const Eigen::Quaterniond& q);
Eigen::Quaterniond QuaternionFromWxyz(const Eigen::Vector4d& wxyz);  // normalizes; throws InputError on zero norm

// Angle-axis as a rotation vector (axis * angle, radians), as Ceres' AngleAxisToRotationMatrix takes it.
// Stable for angles near 0 and near pi.
Eigen::Vector3d RotationVectorFromQuaternion(const Eigen::Quaterniond& q);
Eigen::Quaterniond QuaternionFromRotationVector(const Eigen::Vector3d& rotation_vector);

// Projects a 3x3 matrix onto the nearest rotation (SVD), det = +1.
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m);

}  // namespace geoloc
