#include <gtest/gtest.h>

#include <random>

#include "formats/geometry/angles.h"

namespace geoloc {
namespace {

const Eigen::Vector3d kForwardInCam(0, 0, 1);
const Eigen::Vector3d kDownInCam(0, 1, 0);   // image y
const Eigen::Vector3d kRightInCam(1, 0, 0);  // image x

double AngleDiff(double a, double b) { return std::abs(WrapDeg180(a - b)); }

TEST(HeadingPitchRollTest, LevelCameraLooksAlongHeading) {
  const Eigen::Matrix3d north = EnuFromCamRotation({0, 0, 0});
  EXPECT_LT((north * kForwardInCam - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);
  EXPECT_LT((north * kDownInCam - Eigen::Vector3d(0, 0, -1)).norm(), 1e-15);
  const Eigen::Matrix3d east = EnuFromCamRotation({90, 0, 0});
  EXPECT_LT((east * kForwardInCam - Eigen::Vector3d(1, 0, 0)).norm(), 1e-15);
  EXPECT_LT((east * kRightInCam - Eigen::Vector3d(0, -1, 0)).norm(), 1e-15);  // right of east is south
}

TEST(HeadingPitchRollTest, PitchUpAndRollRight) {
  const Eigen::Matrix3d up = EnuFromCamRotation({0, 30, 0});
  EXPECT_NEAR((up * kForwardInCam).z(), std::sin(DegToRad(30)), 1e-15);
  // Positive roll: the image's right side goes down.
  const Eigen::Matrix3d roll = EnuFromCamRotation({0, 0, 20});
  EXPECT_LT((roll * kRightInCam).z(), 0);
}

TEST(HeadingPitchRollTest, NadirCameraWithHeadingZeroHasImageTopNorth) {
  const Eigen::Matrix3d nadir = EnuFromCamRotation({0, -90, 0});
  EXPECT_LT((nadir * kForwardInCam - Eigen::Vector3d(0, 0, -1)).norm(), 1e-15);
  EXPECT_LT((nadir * (-kDownInCam) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);  // image top = north
  const Eigen::Matrix3d nadir_east = EnuFromCamRotation({90, -90, 0});
  EXPECT_LT((nadir_east * (-kDownInCam) - Eigen::Vector3d(1, 0, 0)).norm(), 1e-15);
}

TEST(HeadingPitchRollTest, RoundTripIncludingSingularNadir) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> h(0, 360), p(-89.9, 89.9), r(-179.9, 179.9);
  for (int i = 0; i < 1000; ++i) {
    const HeadingPitchRoll in{h(rng), p(rng), r(rng)};
    const HeadingPitchRoll out = HeadingPitchRollFromRotation(EnuFromCamRotation(in));
    EXPECT_LT(AngleDiff(in.heading_deg, out.heading_deg), 1e-8) << i;
    EXPECT_NEAR(in.pitch_deg, out.pitch_deg, 1e-8) << i;
    EXPECT_LT(AngleDiff(in.roll_deg, out.roll_deg), 1e-8) << i;
  }
  for (double heading : {0.0, 37.0, 181.0, 359.0}) {
    const HeadingPitchRoll out = HeadingPitchRollFromRotation(EnuFromCamRotation({heading, -90, 0}));
    EXPECT_NEAR(out.pitch_deg, -90, 1e-6);
    EXPECT_LT(AngleDiff(out.heading_deg, heading), 1e-6) << heading;
    EXPECT_EQ(out.roll_deg, 0.0);
  }
}

TEST(OmegaPhiKappaTest, NadirNorthUpIsZero) {
  // A nadir camera with image top to grid north, in the CRS (E, N, up).
  const Eigen::Matrix3d crs_from_cam = EnuFromCamRotation({0, -90, 0});
  const OmegaPhiKappa opk = OmegaPhiKappaFromRotation(crs_from_cam);
  EXPECT_NEAR(opk.omega_deg, 0, 1e-12);
  EXPECT_NEAR(opk.phi_deg, 0, 1e-12);
  EXPECT_NEAR(opk.kappa_deg, 0, 1e-12);
  // Kappa is the counter-clockwise rotation about up: image top pointing west = kappa +90.
  const OmegaPhiKappa west = OmegaPhiKappaFromRotation(EnuFromCamRotation({270, -90, 0}));
  EXPECT_NEAR(west.kappa_deg, 90, 1e-9);
}

TEST(OmegaPhiKappaTest, RoundTripAndSingularity) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> w(-179.9, 179.9), p(-89.9, 89.9), k(-179.9, 179.9);
  for (int i = 0; i < 1000; ++i) {
    const OmegaPhiKappa in{w(rng), p(rng), k(rng)};
    const OmegaPhiKappa out = OmegaPhiKappaFromRotation(CrsFromCamRotation(in));
    EXPECT_LT(AngleDiff(in.omega_deg, out.omega_deg), 1e-8);
    EXPECT_NEAR(in.phi_deg, out.phi_deg, 1e-8);
    EXPECT_LT(AngleDiff(in.kappa_deg, out.kappa_deg), 1e-8);
  }
  const Eigen::Matrix3d singular = CrsFromCamRotation({25, 90, 0});
  const OmegaPhiKappa out = OmegaPhiKappaFromRotation(singular);
  EXPECT_LT((CrsFromCamRotation(out) - singular).norm(), 1e-6);
}

TEST(AnglesTest, Wrapping) {
  EXPECT_DOUBLE_EQ(WrapDeg180(190), -170);
  EXPECT_DOUBLE_EQ(WrapDeg180(-180), 180);
  EXPECT_DOUBLE_EQ(WrapDeg360(-10), 350);
  EXPECT_DOUBLE_EQ(WrapDeg360(720), 0);
}

}  // namespace
}  // namespace geoloc
