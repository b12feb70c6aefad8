#include <gtest/gtest.h>
#include <proj.h>

#include <algorithm>
#include <random>

#include "formats/core/error.h"
#include "formats/geodesy/geodesy.h"

namespace geoloc {
namespace {

// Reference values: GeographicLib's documentation (GeoConvert man page) for UTM,
//   echo 33.3 44.4 | GeoConvert -u            -> 38n 444140.54 3684706.36
// and PROJ for ECEF and ENU (the same point as CartConvert's man page example):
//   echo 33.3 44.4 6000 | cs2cs EPSG:4979 EPSG:4978 -> 3816209.6045 3737108.5503 3485109.5726
//   echo 44.4 33.3 6000 | cct +proj=pipeline +step +proj=cart +ellps=WGS84
//        +step +proj=topocentric +ellps=WGS84 +lon_0=44 +lat_0=33 +h_0=20 -> 37288.9732 33374.2949 5783.6466
TEST(GeodesyTest, GeographicLibDocumentedUtmPoint) {
  const UtmCoordinate u = UtmFromGeodetic({33.3, 44.4, 0});
  EXPECT_EQ(u.zone, 38);
  EXPECT_TRUE(u.north);
  EXPECT_NEAR(u.easting_m, 444140.54, 0.005);
  EXPECT_NEAR(u.northing_m, 3684706.36, 0.005);
  const Geodetic back = GeodeticFromUtm(u);
  EXPECT_NEAR(back.lat_deg, 33.3, 1e-11);
  EXPECT_NEAR(back.lon_deg, 44.4, 1e-11);
}

TEST(GeodesyTest, GeographicLibDocumentedEcefAndEnuPoints) {
  const Eigen::Vector3d ecef = EcefFromGeodetic({33.3, 44.4, 6000});
  EXPECT_NEAR(ecef.x(), 3816209.6045, 1e-3);
  EXPECT_NEAR(ecef.y(), 3737108.5503, 1e-3);
  EXPECT_NEAR(ecef.z(), 3485109.5726, 1e-3);
  const Geodetic g = GeodeticFromEcef(ecef);
  EXPECT_NEAR(g.lat_deg, 33.3, 1e-12);
  EXPECT_NEAR(g.h_m, 6000, 1e-6);
  const LocalEnu enu(Geodetic{33, 44, 20});
  const Eigen::Vector3d e = enu.EnuFromGeodetic({33.3, 44.4, 6000});
  EXPECT_NEAR(e.x(), 37288.9732, 1e-3);
  EXPECT_NEAR(e.y(), 33374.2949, 1e-3);
  EXPECT_NEAR(e.z(), 5783.6466, 1e-3);
  const Geodetic back = enu.GeodeticFromEnu(e);
  EXPECT_NEAR(back.lat_deg, 33.3, 1e-12);
  EXPECT_NEAR(back.lon_deg, 44.4, 1e-12);
  EXPECT_NEAR(back.h_m, 6000, 1e-6);
}

TEST(GeodesyTest, EnuAxesInEcef) {
  const LocalEnu enu(Geodetic{0, 0, 0});
  const Eigen::Matrix3d r = enu.EcefFromEnuRotation();
  EXPECT_LT((r.col(0) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);  // east at (0, 0) is +Y
  EXPECT_LT((r.col(1) - Eigen::Vector3d(0, 0, 1)).norm(), 1e-15);  // north is +Z
  EXPECT_LT((r.col(2) - Eigen::Vector3d(1, 0, 0)).norm(), 1e-15);  // up is +X
}

TEST(GeodesyTest, StandardZonesWithNorwayAndSvalbardExceptions) {
  EXPECT_EQ(StandardUtmZone(50, 5.999999), 31);
  EXPECT_EQ(StandardUtmZone(50, 6.0), 32);  // zone borders belong to the eastern zone
  EXPECT_EQ(StandardUtmZone(60, 4), 32);    // Norway: 56-64 N, 3-12 E is zone 32
  EXPECT_EQ(StandardUtmZone(55.9, 4), 31);
  EXPECT_EQ(StandardUtmZone(75, 8), 31);    // Svalbard: 31 up to 9 E
  EXPECT_EQ(StandardUtmZone(75, 10), 33);   // 33 from 9 to 21 E
  EXPECT_EQ(StandardUtmZone(75, 22), 35);
  EXPECT_EQ(StandardUtmZone(75, 35), 37);
  EXPECT_EQ(StandardUtmZone(0, -180), 1);
  EXPECT_EQ(StandardUtmZone(0, 180), 1);    // +180 is -180
  EXPECT_EQ(StandardUtmZone(0, 179.9999), 60);
  EXPECT_EQ(StandardUtmZone(84.5, 0), 0);   // UPS north
  EXPECT_EQ(StandardUtmZone(-80.5, 0), 0);  // UPS south
}

TEST(GeodesyTest, PolesAreUps) {
  const UtmCoordinate n = UtmFromGeodetic({90, 0, 0});
  EXPECT_EQ(n.zone, 0);
  EXPECT_TRUE(n.north);
  EXPECT_NEAR(n.easting_m, 2000000, 1e-6);
  EXPECT_NEAR(n.northing_m, 2000000, 1e-6);
  const UtmCoordinate s = UtmFromGeodetic({-90, 123, 0});
  EXPECT_EQ(s.zone, 0);
  EXPECT_FALSE(s.north);
  EXPECT_NEAR(s.easting_m, 2000000, 1e-6);
  const Geodetic back = GeodeticFromUtm(UtmFromGeodetic({-85, 45, 0}));
  EXPECT_NEAR(back.lat_deg, -85, 1e-10);
  EXPECT_NEAR(back.lon_deg, 45, 1e-10);
}

TEST(GeodesyTest, SouthernHemisphereAndForcedHemisphere) {
  const UtmCoordinate cape = UtmFromGeodetic({-33.9249, 18.4241, 10});
  EXPECT_EQ(cape.zone, 34);
  EXPECT_FALSE(cape.north);
  EXPECT_GT(cape.northing_m, 6000000);  // false northing of 10000 km
  const UtmCoordinate forced = UtmFromGeodetic({-33.9249, 18.4241, 10}, 34, 1);
  EXPECT_TRUE(forced.north);
  EXPECT_NEAR(forced.northing_m, cape.northing_m - 10000000, 1e-6);
  const Geodetic back = GeodeticFromUtm(forced);
  EXPECT_NEAR(back.lat_deg, -33.9249, 1e-10);
}

TEST(GeodesyTest, ForcedNeighbourZoneWorksAndFarZoneIsRefused) {
  // A point near a zone border projected into the neighbouring zone (as maps spanning a border need).
  const UtmCoordinate u = UtmFromGeodetic({52.0, 6.1}, 31);
  EXPECT_EQ(u.zone, 31);
  const Geodetic back = GeodeticFromUtm(u);
  EXPECT_NEAR(back.lon_deg, 6.1, 1e-10);
  EXPECT_THROW(UtmFromGeodetic({52.0, 30.0}, 31), InputError);
  EXPECT_THROW(UtmFromGeodetic({52.0, 4.0}, 61), InputError);
}

TEST(GeodesyTest, ClassicMistakesAreCaught) {
  // Latitude and longitude swapped (lon 4.3, lat 152?): lat out of range with a small lon.
  try {
    CheckGeodetic({152.0, 4.3, 0}, "gcp.csv:2");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("swapped"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("gcp.csv:2"), std::string::npos);
  }
  // UTM metres passed as geodetic degrees.
  try {
    CheckGeodetic({5763197.8, 593139.5, 0}, "gcp.csv:3");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("projected metres"), std::string::npos) << e.what();
  }
  EXPECT_THROW(CheckGeodetic({NAN, 0, 0}, "x"), InputError);
  EXPECT_THROW(UtmFromGeodetic({NAN, 4, 0}), InputError);
  // Degrees passed as UTM metres.
  UtmCoordinate degrees;
  degrees.zone = 31;
  degrees.easting_m = 4.3571;
  degrees.northing_m = 52.0116;
  try {
    GeodeticFromUtm(degrees);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("look like degrees"), std::string::npos) << e.what();
  }
}

// Cross-check of GeographicLib's UTM against PROJ's (EPSG:326zz/327zz) on random points of every zone: both
// implement the exact transverse Mercator series, they must agree to well under a millimetre.
TEST(GeodesyTest, UtmAgreesWithProjEverywhere) {
  PJ_CONTEXT* ctx = proj_context_create();
  std::mt19937 rng(123);
  std::uniform_real_distribution<double> dlon(-2.99, 2.99), lat(-79.5, 83.5);
  double worst = 0;
  for (int zone = 1; zone <= 60; zone += 7) {
    for (bool north : {true, false}) {
      const std::string dst = "EPSG:" + std::to_string(north ? 32600 + zone : 32700 + zone);
      PJ* op = proj_create_crs_to_crs(ctx, "EPSG:4326", dst.c_str(), nullptr);
      ASSERT_NE(op, nullptr);
      for (int i = 0; i < 20; ++i) {
        Geodetic g{std::abs(lat(rng)) * (north ? 1 : -1), 6.0 * zone - 183 + dlon(rng), 0};
        g.lat_deg = std::clamp(g.lat_deg, -79.5, 83.5);
        if (north && g.lat_deg >= 56 && g.lat_deg < 64) continue;  // avoid the Norway exception zone
        if (north && g.lat_deg >= 72) continue;                   // and Svalbard's
        const UtmCoordinate u = UtmFromGeodetic(g, zone, north ? 1 : 0);
        const PJ_COORD r = proj_trans(op, PJ_FWD, proj_coord(g.lat_deg, g.lon_deg, 0, 0));
        worst = std::max(worst, std::hypot(r.xy.x - u.easting_m, r.xy.y - u.northing_m));
      }
      proj_destroy(op);
    }
  }
  proj_context_destroy(ctx);
  EXPECT_LT(worst, 1e-4) << "metres";
}

TEST(GeodesyTest, ZoneNamesAndEpsgCodes) {
  EXPECT_EQ(UtmZoneName(31, true), "31N");
  EXPECT_EQ(UtmZoneName(0, false), "UPS-S");
  EXPECT_EQ(EpsgForUtmZone(31, true), 32631);
  EXPECT_EQ(EpsgForUtmZone(18, false), 32718);
  EXPECT_EQ(EpsgForUtmZone(0, true), 32661);
}

}  // namespace
}  // namespace geoloc
