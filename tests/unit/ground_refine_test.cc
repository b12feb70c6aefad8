// RefinePose (the ground localizer's final Ceres refinement) on synthetic 2D-3D matches with known answers: the
// pose from a perturbed start, and with the focal length a parameter too, the focal from a 10 % wrong start, with a
// covariance that carries the focal-depth ambiguity.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "localization/ground/ground_localizer.h"

namespace geoloc {
namespace {

struct Scene {
  Camera camera;
  Rigid3d cam_from_map;
  std::vector<Eigen::Vector2d> p2;
  std::vector<Eigen::Vector3d> p3;
};

// Points in a box 8-20 m in front of the camera (a street: depth varies), pixel noise sigma `noise_px`.
Scene MakeScene(CameraModelId model, double noise_px, unsigned seed) {
  Scene s;
  s.camera = Camera::Create(model, 720.0, 1242, 375);
  s.cam_from_map = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, 0.1).normalized())),
                           Eigen::Vector3d(1.5, -0.4, 3.0));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> n(0, noise_px);
  while (s.p2.size() < 300) {
    const Eigen::Vector3d in_cam(6 * u(rng), 1.5 * u(rng), 14 + 6 * u(rng));
    const auto xy = s.camera.Project(in_cam);
    if (!xy || xy->x() < 0 || xy->y() < 0 || xy->x() > s.camera.width || xy->y() > s.camera.height) continue;
    s.p3.push_back(s.cam_from_map.Inverse() * in_cam);
    s.p2.push_back(*xy + Eigen::Vector2d(n(rng), n(rng)));
  }
  return s;
}

Rigid3d Perturbed(const Rigid3d& pose) {
  const Eigen::Quaterniond dq(Eigen::AngleAxisd(0.02, Eigen::Vector3d(1, -1, 0.5).normalized()));
  return Rigid3d(dq * pose.rotation, pose.translation + Eigen::Vector3d(0.3, -0.2, 0.5));
}

double CentreError(const Rigid3d& a, const Rigid3d& b) { return (a.InverseTranslation() - b.InverseTranslation()).norm(); }

TEST(RefinePose, RecoversThePoseFromAPerturbedStart) {
  const Scene s = MakeScene(CameraModelId::kSimplePinhole, 0.5, 1);
  Rigid3d pose = Perturbed(s.cam_from_map);
  Eigen::Matrix<double, 6, 6> cov;
  bool has_cov = false;
  ASSERT_TRUE(RefinePose(s.camera, s.p2, s.p3, 2.0, &pose, &cov, &has_cov));
  EXPECT_LT(CentreError(pose, s.cam_from_map), 0.05);
  ASSERT_TRUE(has_cov);
  // The covariance is scaled by the residual variance: its position sigma is of the size of the actual error.
  EXPECT_GT(std::sqrt(cov.block<3, 3>(3, 3).trace()), 0.002);
  EXPECT_LT(std::sqrt(cov.block<3, 3>(3, 3).trace()), 0.2);
}

TEST(RefinePose, RefinesTheFocalLengthWhenAsked) {
  for (const CameraModelId model : {CameraModelId::kSimplePinhole, CameraModelId::kPinhole}) {
    const Scene s = MakeScene(model, 0.5, 2);
    const Camera wrong = s.camera.WithFocalScaled(1.1);  // the given camera: 10 % long
    Eigen::Matrix<double, 6, 6> cov_fixed, cov_free;
    bool has_fixed = false, has_free = false;
    // With the wrong focal held fixed, the best pose is off.
    Rigid3d fixed_pose = Perturbed(s.cam_from_map);
    ASSERT_TRUE(RefinePose(wrong, s.p2, s.p3, 2.0, &fixed_pose, &cov_fixed, &has_fixed));
    EXPECT_GT(CentreError(fixed_pose, s.cam_from_map), 0.5);
    // Free, from the wrong focal: the true one (factor 1 / 1.1 of the given camera's) and the true pose.
    double factor = 1.0;
    Rigid3d pose = Perturbed(s.cam_from_map);
    ASSERT_TRUE(RefinePose(wrong, s.p2, s.p3, 2.0, &pose, &cov_free, &has_free, &factor));
    EXPECT_NEAR(factor * 1.1, 1.0, 0.01) << static_cast<int>(model);
    EXPECT_LT(CentreError(pose, s.cam_from_map), 0.1) << static_cast<int>(model);
    // The pose's marginal covariance over the unknown focal is wider than with the focal known.
    Rigid3d known = Perturbed(s.cam_from_map);
    ASSERT_TRUE(RefinePose(s.camera, s.p2, s.p3, 2.0, &known, &cov_fixed, &has_fixed));
    ASSERT_TRUE(has_free && has_fixed);
    const double var_free = cov_free.block<3, 3>(3, 3).trace(), var_fixed = cov_fixed.block<3, 3>(3, 3).trace();
    EXPECT_GT(var_free, 1.5 * var_fixed);
  }
}

TEST(RefinePose, RefusesANonPositiveFocalStart) {
  const Scene s = MakeScene(CameraModelId::kSimplePinhole, 0.5, 3);
  Rigid3d pose = s.cam_from_map;
  Eigen::Matrix<double, 6, 6> cov;
  bool has_cov = false;
  double factor = 0;
  EXPECT_FALSE(RefinePose(s.camera, s.p2, s.p3, 2.0, &pose, &cov, &has_cov, &factor));
}

}  // namespace
}  // namespace geoloc
