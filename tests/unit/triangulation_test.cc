// Multi-view triangulation of add-images (keypoints the laser gives no point): known points seen by known cameras.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "formats/geometry/angles.h"
#include "formats/camera/triangulation.h"

namespace geoloc {
namespace {

// Cameras along x (a car driving), looking along +y of the map (camera z = map y, camera x = map x, camera y = -map z).
Rigid3d CamFromMap(double x) {
  Eigen::Matrix3d r;
  r << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  const Eigen::Quaterniond q(r);
  return Rigid3d(q, -(q * Eigen::Vector3d(x, 0, 1.5)));
}

TEST(Triangulation, RecoversAKnownPointAndDropsAWrongView) {
  const Camera cam = Camera::Create(CameraModelId::kPinhole, 720, 1242, 375);
  const Eigen::Vector3d truth(2.0, 25.0, 3.0);
  std::vector<Rigid3d> poses;
  for (int i = 0; i < 5; ++i) poses.push_back(CamFromMap(0.8 * i));
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.3);  // px
  std::vector<TriangulationView> views;
  for (const Rigid3d& p : poses) {
    const auto xy = cam.Project(p * truth);
    ASSERT_TRUE(xy.has_value());
    views.push_back({&cam, &p, *xy + Eigen::Vector2d(noise(rng), noise(rng))});
  }
  const auto x = TriangulateViews(views, 2, 1.0 * kPi / 180, 1.5);
  ASSERT_TRUE(x.has_value());
  // 0.3 px noise at 25 m over a 3.2 m baseline: a few centimetres at most.
  EXPECT_LT((*x - truth).norm(), 0.1);
  // One view matched to another point 30 px away: dropped, the same answer from the others.
  views[3].xy += Eigen::Vector2d(30, 0);
  const auto y = TriangulateViews(views, 2, 1.0 * kPi / 180, 1.5);
  ASSERT_TRUE(y.has_value());
  EXPECT_LT((*y - truth).norm(), 0.1);
  // With every view required, the wrong one makes it fail rather than give a wrong point.
  EXPECT_FALSE(TriangulateViews(views, 5, 1.0 * kPi / 180, 1.5).has_value());
}

TEST(Triangulation, RefusesRaysTooCloseInAngle) {
  const Camera cam = Camera::Create(CameraModelId::kPinhole, 720, 1242, 375);
  const Eigen::Vector3d far_point(1.0, 200.0, 2.0);
  const Rigid3d a = CamFromMap(0.0), b = CamFromMap(1.0);  // 1 m baseline at 200 m: 0.29 deg
  std::vector<TriangulationView> views = {{&cam, &a, *cam.Project(a * far_point)}, {&cam, &b, *cam.Project(b * far_point)}};
  EXPECT_FALSE(TriangulateViews(views, 2, 1.0 * kPi / 180, 1.5).has_value());
  EXPECT_TRUE(TriangulateViews(views, 2, 0.2 * kPi / 180, 1.5).has_value());
}

}  // namespace
}  // namespace geoloc
