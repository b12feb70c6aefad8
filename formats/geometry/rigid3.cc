#include "formats/geometry/rigid3.h"

#include <Eigen/SVD>
#include <cmath>

#include "formats/core/error.h"

namespace geoloc {

Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

Rigid3d::Rigid3d(const Eigen::Matrix3d& r, const Eigen::Vector3d& t)
    : rotation(Eigen::Quaterniond(NearestRotation(r)).normalized()), translation(t) {}

Eigen::Matrix<double, 3, 4> Rigid3d::ToMatrix() const {
  Eigen::Matrix<double, 3, 4> m;
  m.leftCols<3>() = rotation.toRotationMatrix();
  m.col(3) = translation;
  return m;
}

Rigid3d Rigid3d::FromMatrix(const Eigen::Matrix<double, 3, 4>& matrix) {
  return Rigid3d(Eigen::Matrix3d(matrix.leftCols<3>()), Eigen::Vector3d(matrix.col(3)));
}

Eigen::Matrix4d Rigid3d::ToHomogeneous() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topRows<3>() = ToMatrix();
  return m;
}

Rigid3d Rigid3d::Inverse() const {
  Rigid3d inv;
  inv.rotation = rotation.conjugate();
  inv.translation = -(inv.rotation * translation);
  return inv;
}

Rigid3d Rigid3d::operator*(const Rigid3d& other) const {
  Rigid3d out;
  out.rotation = (rotation * other.rotation).normalized();
  out.translation = rotation * other.translation + translation;
  return out;
}

Rigid3d InterpolateRigid3d(const Rigid3d& a, const Rigid3d& b, double t) {
  Rigid3d out;
  out.rotation = a.rotation.slerp(t, b.rotation).normalized();
  out.translation = (1.0 - t) * a.translation + t * b.translation;
  return out;
}

double RotationAngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  // atan2 form: accurate for small and near-pi angles, unlike acos of the trace.
  const Eigen::Quaterniond d = a.conjugate() * b;
  return 2.0 * std::atan2(d.vec().norm(), std::abs(d.w()));
}

Eigen::Matrix<double, 3, 4> Sim3d::ToMatrix() const {
  Eigen::Matrix<double, 3, 4> m;
  m.leftCols<3>() = scale * rotation.toRotationMatrix();
  m.col(3) = translation;
  return m;
}

Sim3d Sim3d::FromMatrix(const Eigen::Matrix<double, 3, 4>& matrix) {
  const Eigen::Matrix3d sr = matrix.leftCols<3>();
  const double det = sr.determinant();
  if (!(det > 0) || !std::isfinite(det)) {
    throw InputError("Sim3d matrix", "determinant", FormatValue(det),
                     "a similarity needs a positive determinant (no reflection, no zero scale)");
  }
  const double s = std::cbrt(det);
  const Eigen::Matrix3d r = sr / s;
  if ((r * r.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6) {
    throw InputError("Sim3d matrix", "rotation part", "non-orthogonal",
                     "the 3x3 part must be scale times a rotation");
  }
  return Sim3d(s, Eigen::Quaterniond(NearestRotation(r)), matrix.col(3));
}

Sim3d Sim3d::Inverse() const {
  Sim3d inv;
  inv.scale = 1.0 / scale;
  inv.rotation = rotation.conjugate();
  inv.translation = -(inv.scale * (inv.rotation * translation));
  return inv;
}

Sim3d Sim3d::operator*(const Sim3d& other) const {
  Sim3d out;
  out.scale = scale * other.scale;
  out.rotation = (rotation * other.rotation).normalized();
  out.translation = scale * (rotation * other.translation) + translation;
  return out;
}

Rigid3d Sim3d::TransformCamFromWorld(const Rigid3d& cam_from_a) const {
  // cam_from_b = cam_from_a * a_from_b, with the scale absorbed: centre_in_b = this * centre_in_a.
  Rigid3d out;
  out.rotation = (cam_from_a.rotation * rotation.conjugate()).normalized();
  const Eigen::Vector3d centre_in_b = (*this) * cam_from_a.InverseTranslation();
  out.translation = -(out.rotation * centre_in_b);
  return out;
}

Eigen::Vector4d QuaternionToWxyz(const Eigen::Quaterniond& q) { return {q.w(), q.x(), q.y(), q.z()}; }

Eigen::Quaterniond QuaternionFromWxyz(const Eigen::Vector4d& wxyz) {
  const double n = wxyz.norm();
  if (!(n > 1e-12) || !std::isfinite(n)) {
    throw InputError("quaternion", "qw qx qy qz", FormatValue(wxyz[0]) + " " + FormatValue(wxyz[1]) + " " +
                                                     FormatValue(wxyz[2]) + " " + FormatValue(wxyz[3]),
                     "a finite non-zero quaternion");
  }
  return Eigen::Quaterniond(wxyz[0] / n, wxyz[1] / n, wxyz[2] / n, wxyz[3] / n);
}

Eigen::Vector3d RotationVectorFromQuaternion(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();  // angle in [0, pi]
  const double sin_half = q.vec().norm();
  if (sin_half < 1e-12) return 2.0 * q.vec();  // first order
  const double angle = 2.0 * std::atan2(sin_half, q.w());
  return q.vec() * (angle / sin_half);
}

Eigen::Quaterniond QuaternionFromRotationVector(const Eigen::Vector3d& v) {
  const double angle = v.norm();
  if (angle < 1e-12) return Eigen::Quaterniond(1.0, 0.5 * v.x(), 0.5 * v.y(), 0.5 * v.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, v / angle));
}

}  // namespace geoloc
