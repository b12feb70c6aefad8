#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "formats/core/error.h"
#include "formats/geometry/rigid3.h"

namespace geoloc {
namespace {

Eigen::Quaterniond RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
}

Rigid3d RandomRigid(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-100, 100);
  return Rigid3d(RandomRotation(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)));
}

TEST(Rigid3dTest, InverseAndCompositionOnPoints) {
  std::mt19937 rng(42);
  for (int i = 0; i < 100; ++i) {
    const Rigid3d b_from_a = RandomRigid(rng), c_from_b = RandomRigid(rng);
    const Eigen::Vector3d p_in_a(1.5, -2.0, 3.25);
    EXPECT_LT((b_from_a.Inverse() * (b_from_a * p_in_a) - p_in_a).norm(), 1e-10);
    const Rigid3d c_from_a = c_from_b * b_from_a;
    EXPECT_LT((c_from_a * p_in_a - c_from_b * (b_from_a * p_in_a)).norm(), 1e-10);
    EXPECT_LT((b_from_a * b_from_a.Inverse()).translation.norm(), 1e-10);
  }
}

TEST(Rigid3dTest, CameraCentreIsInverseTranslation) {
  const Eigen::Vector3d centre_in_world(10, 20, 30);
  const Eigen::Quaterniond r(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  const Rigid3d cam_from_world(r, -(r * centre_in_world));
  EXPECT_LT((cam_from_world.InverseTranslation() - centre_in_world).norm(), 1e-12);
  EXPECT_LT((cam_from_world * centre_in_world).norm(), 1e-12);
}

TEST(Rigid3dTest, MatrixRoundTripAndReorthonormalization) {
  std::mt19937 rng(7);
  const Rigid3d t = RandomRigid(rng);
  const Rigid3d back = Rigid3d::FromMatrix(t.ToMatrix());
  EXPECT_LT(RotationAngleBetween(t.rotation, back.rotation), 1e-12);
  EXPECT_LT((t.translation - back.translation).norm(), 1e-12);
  Eigen::Matrix<double, 3, 4> noisy = t.ToMatrix();
  noisy(0, 1) += 1e-4;
  const Rigid3d fixed = Rigid3d::FromMatrix(noisy);
  const Eigen::Matrix3d r = fixed.rotation.toRotationMatrix();
  EXPECT_LT((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
}

TEST(Rigid3dTest, QuaternionOrderIsWFirstInFiles) {
  // 90 deg about z: w = cos 45, z = sin 45.
  const Eigen::Quaterniond q(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  const Eigen::Vector4d wxyz = QuaternionToWxyz(q);
  EXPECT_NEAR(wxyz[0], std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(wxyz[3], std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(wxyz[1], 0, 1e-15);
  EXPECT_LT(RotationAngleBetween(QuaternionFromWxyz(wxyz), q), 1e-15);
  EXPECT_THROW(QuaternionFromWxyz(Eigen::Vector4d::Zero()), InputError);
  EXPECT_THROW(QuaternionFromWxyz(Eigen::Vector4d(NAN, 0, 0, 1)), InputError);
}

TEST(Rigid3dTest, NearPiRotationVectorRoundTrip) {
  // Ceres rotation_test.cc NearPiAngleAxisRoundTrip: angles within 1e-9 of pi about random axes.
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 1);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
    const double angle = M_PI - 1e-9 * (i % 3);
    const Eigen::Vector3d v = axis * angle;
    const Eigen::Quaterniond q = QuaternionFromRotationVector(v);
    const Eigen::Vector3d back = RotationVectorFromQuaternion(q);
    // At exactly pi, v and -v are the same rotation.
    EXPECT_LT(std::min((back - v).norm(), (back + v).norm()), 1e-8) << "i=" << i;
    EXPECT_NEAR(back.norm(), angle, 1e-9);
  }
  const Eigen::Vector3d tiny(1e-14, -2e-14, 3e-14);
  EXPECT_LT((RotationVectorFromQuaternion(QuaternionFromRotationVector(tiny)) - tiny).norm(), 1e-20);
}

TEST(Rigid3dTest, RotationAngleIsAccurateForSmallAndNearPiAngles) {
  const Eigen::Quaterniond a = Eigen::Quaterniond::Identity();
  for (double angle : {1e-10, 1e-6, 0.5, M_PI - 1e-7, M_PI}) {
    const Eigen::Quaterniond b(Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()));
    EXPECT_NEAR(RotationAngleBetween(a, b), angle, 1e-12 + 1e-9 * angle) << angle;
  }
}

TEST(Rigid3dTest, InterpolationEndpointsAndMidpoint) {
  const Rigid3d a(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 0));
  const Rigid3d b(Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitY())), Eigen::Vector3d(2, 4, 6));
  EXPECT_LT(RotationAngleBetween(InterpolateRigid3d(a, b, 0).rotation, a.rotation), 1e-12);
  EXPECT_LT(RotationAngleBetween(InterpolateRigid3d(a, b, 1).rotation, b.rotation), 1e-12);
  const Rigid3d m = InterpolateRigid3d(a, b, 0.5);
  EXPECT_NEAR(RotationAngleBetween(a.rotation, m.rotation), 0.5, 1e-12);
  EXPECT_LT((m.translation - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
}

TEST(Sim3dTest, InverseCompositionAndUmeyamaMatrix) {
  std::mt19937 rng(11);
  const Sim3d b_from_a(2.5, RandomRotation(rng), Eigen::Vector3d(100, -50, 7));
  const Sim3d c_from_b(0.1, RandomRotation(rng), Eigen::Vector3d(1, 2, 3));
  const Eigen::Vector3d p(3, 4, 5);
  EXPECT_LT((b_from_a.Inverse() * (b_from_a * p) - p).norm(), 1e-10);
  EXPECT_LT(((c_from_b * b_from_a) * p - c_from_b * (b_from_a * p)).norm(), 1e-10);

  // A known similarity recovered by Eigen::umeyama from exact correspondences.
  Eigen::Matrix<double, 3, Eigen::Dynamic> src(3, 10), dst(3, 10);
  std::uniform_real_distribution<double> u(-10, 10);
  for (int i = 0; i < 10; ++i) {
    src.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng));
    dst.col(i) = b_from_a * Eigen::Vector3d(src.col(i));
  }
  const Eigen::Matrix4d m = Eigen::umeyama(src, dst, true);
  const Sim3d fit = Sim3d::FromMatrix(m.topRows<3>());
  EXPECT_NEAR(fit.scale, 2.5, 1e-10);
  EXPECT_LT(RotationAngleBetween(fit.rotation, b_from_a.rotation), 1e-10);
  EXPECT_LT((fit.translation - b_from_a.translation).norm(), 1e-8);
}

TEST(Sim3dTest, FromMatrixRejectsReflectionsAndShear) {
  Eigen::Matrix<double, 3, 4> m = Eigen::Matrix<double, 3, 4>::Zero();
  m.leftCols<3>() = Eigen::Vector3d(1, 1, -1).asDiagonal();
  EXPECT_THROW(Sim3d::FromMatrix(m), InputError);
  m.leftCols<3>() = Eigen::Vector3d(1, 2, 1).asDiagonal();
  EXPECT_THROW(Sim3d::FromMatrix(m), InputError);
}

TEST(Sim3dTest, TransformCamFromWorldKeepsProjections) {
  std::mt19937 rng(5);
  const Rigid3d cam_from_a = RandomRigid(rng);
  const Sim3d b_from_a(3.0, RandomRotation(rng), Eigen::Vector3d(10, 20, 30));
  const Rigid3d cam_from_b = b_from_a.TransformCamFromWorld(cam_from_a);
  const Eigen::Vector3d p_in_a(1, 2, 50);
  const Eigen::Vector3d in_cam_a = cam_from_a * p_in_a;
  const Eigen::Vector3d in_cam_b = cam_from_b * (b_from_a * p_in_a);
  // Same viewing ray, distances scaled by the similarity's scale.
  EXPECT_LT((in_cam_b - 3.0 * in_cam_a).norm(), 1e-8);
}

}  // namespace
}  // namespace geoloc
