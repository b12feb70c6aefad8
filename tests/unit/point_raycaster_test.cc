// Ray casting into point clouds: known planes and boxes, occlusion, refinement to the true surface.
#include "formats/geometry/point_raycaster.h"

#include <gtest/gtest.h>

#include <random>

#include "formats/core/error.h"

namespace geoloc {
namespace {

// A wall x = x0 sampled on a jittered grid of `spacing` metres over y, z in [-h, h].
std::vector<Eigen::Vector3d> Wall(double x0, double h, double spacing, double noise, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0, noise);
  std::uniform_real_distribution<double> j(-0.3 * spacing, 0.3 * spacing);
  std::vector<Eigen::Vector3d> p;
  for (double y = -h; y <= h; y += spacing)
    for (double z = -h; z <= h; z += spacing) p.emplace_back(x0 + n(rng), y + j(rng), z + j(rng));
  return p;
}

TEST(PointRaycaster, HitsAPlaneAtItsTrueDepthAtAnyIncidence) {
  PointRaycaster rc(Wall(10.0, 20.0, 0.1, 0.0, 1));
  for (double angle_deg : {0.0, 20.0, 45.0, 60.0}) {
    const double a = angle_deg * 3.14159265358979323846 / 180.0;
    const Eigen::Vector3d dir(std::cos(a), std::sin(a) * 0.6, std::sin(a) * 0.8);
    const auto hit = rc.Intersect(Eigen::Vector3d::Zero(), dir.normalized());
    ASSERT_TRUE(hit) << angle_deg;
    EXPECT_TRUE(hit->refined);
    // The surface is exactly x = 10: the refined hit must be on it, whatever the incidence.
    EXPECT_NEAR(hit->point.x(), 10.0, 1e-6) << angle_deg;
    EXPECT_NEAR(hit->normal.x(), -1.0, 1e-6);
    EXPECT_LT(hit->plane_rms_m, 1e-6);
  }
}

TEST(PointRaycaster, NoisyPlaneIsRefinedToWithinTheNoise) {
  PointRaycaster rc(Wall(7.0, 4.0, 0.03, 0.005, 2));
  double worst = 0;
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d dir = Eigen::Vector3d(1, 0.02 * (i - 25), 0.015 * (i % 7 - 3)).normalized();
    const auto hit = rc.Intersect(Eigen::Vector3d::Zero(), dir);
    ASSERT_TRUE(hit);
    worst = std::max(worst, std::abs(hit->point.x() - 7.0));
  }
  EXPECT_LT(worst, 0.006);  // the disc hit alone is off by up to a disc radius at oblique rays
}

TEST(PointRaycaster, TheNearSurfaceHidesTheFarOne) {
  std::vector<Eigen::Vector3d> p = Wall(20.0, 5.0, 0.05, 0.0, 3);
  const std::vector<Eigen::Vector3d> front = Wall(8.0, 1.0, 0.05, 0.0, 4);
  p.insert(p.end(), front.begin(), front.end());
  PointRaycaster rc(p);
  const auto hit = rc.Intersect(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0.01, 0).normalized());
  ASSERT_TRUE(hit);
  EXPECT_NEAR(hit->point.x(), 8.0, 1e-6);
  const auto miss_front = rc.Intersect(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0.2, 0).normalized());
  ASSERT_TRUE(miss_front);
  EXPECT_NEAR(miss_front->point.x(), 20.0, 1e-6);
  EXPECT_FALSE(rc.Intersect(Eigen::Vector3d::Zero(), Eigen::Vector3d(-1, 0, 0)));
}

// The two-step form (the ray casting of add-images passes discs it only grazes without refining them): the disc
// hit is unrefined and off the true surface by up to a disc radius; refining it gives exactly Intersect's hit.
TEST(PointRaycaster, DiscHitThenRefineIsIntersect) {
  PointRaycaster rc(Wall(12.0, 6.0, 0.08, 0.003, 5));
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d dir = Eigen::Vector3d(1, 0.03 * (i - 10), 0.02 * (i % 5 - 2)).normalized();
    const auto disc = rc.IntersectDisc(Eigen::Vector3d::Zero(), dir, 100, 1e-3);
    const auto full = rc.Intersect(Eigen::Vector3d::Zero(), dir, 100, 1e-3);
    ASSERT_TRUE(disc && full);
    EXPECT_FALSE(disc->refined);
    EXPECT_EQ(disc->point_index, full->point_index);
    EXPECT_NEAR(disc->point.x(), 12.0, 0.2);
    PointRayHit refined = *disc;
    rc.Refine(Eigen::Vector3d::Zero(), dir, 100, 1e-3, &refined);
    EXPECT_TRUE(refined.refined);
    EXPECT_DOUBLE_EQ(refined.distance_m, full->distance_m);
    EXPECT_NEAR((refined.point - full->point).norm(), 0.0, 1e-12);
    EXPECT_NEAR(refined.point.x(), 12.0, 0.01);
  }
}

TEST(PointRaycaster, RefusesEmptyAndNonFiniteClouds) {
  EXPECT_THROW(PointRaycaster({}), InputError);
  EXPECT_THROW(PointRaycaster({Eigen::Vector3d(0, 0, std::nan(""))}), InputError);
  PointRaycasterOptions bad;
  bad.radius_scale = 0;
  EXPECT_THROW(PointRaycaster({Eigen::Vector3d::Zero()}, bad), InputError);
}

}  // namespace
}  // namespace geoloc
