#include <gtest/gtest.h>

#include "formats/core/error.h"
#include "formats/geodesy/georeference.h"

namespace geoloc {
namespace {

// A map in a local frame placed in UTM 31N near Delft, rotated by 30 deg about up and scaled by 1.0002.
Georeference DelftMap() {
  const Sim3d crs_from_map(1.0002, Eigen::Quaterniond(Eigen::AngleAxisd(DegToRad(30), Eigen::Vector3d::UnitZ())),
                           Eigen::Vector3d(593139.4689, 5763197.8189, 45.0));
  return Georeference(Crs::Utm(31, true), crs_from_map);
}

TEST(GeoreferenceTest, MapOriginIsWhereTheSimilarityPutsIt) {
  const Georeference g = DelftMap();
  const Geodetic origin = g.GeodeticFromMap(Eigen::Vector3d::Zero());
  EXPECT_NEAR(origin.lat_deg, 52.0116, 1e-8);
  EXPECT_NEAR(origin.lon_deg, 4.3571, 1e-8);
  EXPECT_NEAR(origin.h_m, 45.0, 1e-6);
  EXPECT_NEAR(g.enu_origin().lat_deg, 52.0116, 1e-8);
  const Eigen::Vector3d p(120.5, -40.25, 12.0);
  EXPECT_LT((g.MapFromGeodetic(g.GeodeticFromMap(p)) - p).norm(), 1e-6);
}

TEST(GeoreferenceTest, ConvergenceMatchesGeographicLibAtTheZoneEdge) {
  // Near the western edge of zone 31 the meridian convergence is large; the numeric rotation must match
  // GeographicLib's analytic gamma.
  const UtmCoordinate u = UtmFromGeodetic({52.0, 0.3, 0}, 31);
  const Georeference g(Crs::Utm(31, true), Sim3d(1.0, Eigen::Quaterniond::Identity(),
                                                  Eigen::Vector3d(u.easting_m, u.northing_m, 0)));
  // A nadir camera at the map origin with its image top along grid north.
  const Eigen::Matrix3d map_from_cam = CrsFromCamRotation({0, 0, 0});
  const Rigid3d cam_from_map(Eigen::Matrix3d(map_from_cam.transpose()), Eigen::Vector3d(0, 0, 100));
  const CameraGeoPose pose = g.GeoPoseFromCamFromMap(cam_from_map);
  EXPECT_NEAR(pose.meridian_convergence_deg, u.convergence_deg, 1e-6);
  ASSERT_TRUE(pose.opk.has_value());
  EXPECT_NEAR(pose.opk->kappa_deg, 0, 1e-9);
  // Grid north is `gamma` clockwise from true north, so the image top's heading is gamma.
  EXPECT_NEAR(pose.hpr.heading_deg, WrapDeg360(u.convergence_deg), 1e-6);
  EXPECT_NEAR(pose.hpr.pitch_deg, -90, 1e-6);
}

TEST(GeoreferenceTest, StreetCameraHeadingPitchRollRoundTrip) {
  const Georeference g = DelftMap();
  const Eigen::Vector3d centre_in_map(10, 20, 1.6);
  const HeadingPitchRoll hpr{123.4, 5.5, -2.0};
  // Build cam_from_map from an ENU attitude at the camera: map_from_cam = map_from_crs * crs_from_enu * enu_from_cam.
  const Eigen::Matrix3d enu_from_crs = g.EnuFromCrsRotationAt(centre_in_map);
  const Eigen::Matrix3d map_from_cam = g.crs_from_map().rotation.conjugate().toRotationMatrix() *
                                       enu_from_crs.transpose() * EnuFromCamRotation(hpr);
  const Eigen::Matrix3d cam_from_map_r = map_from_cam.transpose();
  const Rigid3d cam_from_map(cam_from_map_r, -(cam_from_map_r * centre_in_map));
  const CameraGeoPose pose = g.GeoPoseFromCamFromMap(cam_from_map);
  EXPECT_NEAR(pose.hpr.heading_deg, 123.4, 1e-7);
  EXPECT_NEAR(pose.hpr.pitch_deg, 5.5, 1e-7);
  EXPECT_NEAR(pose.hpr.roll_deg, -2.0, 1e-7);
  EXPECT_LT((pose.position_in_crs - g.CrsFromMap(centre_in_map)).norm(), 1e-9);
}

TEST(GeoreferenceTest, RefusesGeographicCrsAndBadSimilarity) {
  EXPECT_THROW(Georeference(Crs::Geodetic(), Sim3d()), InputError);
  EXPECT_THROW(Georeference(Crs(), Sim3d()), InputError);
  EXPECT_THROW(Georeference(Crs::Utm(31, true), Sim3d(-1.0, Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero())),
               InputError);
  const Georeference none;
  EXPECT_FALSE(none.IsGeoreferenced());
  EXPECT_THROW(none.GeodeticFromMap(Eigen::Vector3d::Zero()), InputError);
}

TEST(GeoreferenceTest, EpsgProjectedMap) {
  // A map in RD New: the Delft block.
  const Georeference g(Crs::Epsg(28992), Sim3d(1.0, Eigen::Quaterniond::Identity(), Eigen::Vector3d(84808, 447413, 0)));
  const Geodetic p = g.GeodeticFromMap(Eigen::Vector3d::Zero());
  EXPECT_NEAR(p.lat_deg, 52.0106364670, 1e-8);
  EXPECT_NEAR(p.lon_deg, 4.3648027957, 1e-8);
}

}  // namespace
}  // namespace geoloc
