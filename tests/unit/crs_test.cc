#include <gtest/gtest.h>

#include "formats/core/error.h"
#include "formats/geodesy/crs.h"

namespace geoloc {
namespace {

Eigen::Vector3d Convert(const std::string& from, const std::string& to, const Eigen::Vector3d& p) {
  return CrsTransformer(Crs::Parse(from), Crs::Parse(to)).Transform(p);
}

std::string ErrorOf(const std::string& from, const std::string& to, const Eigen::Vector3d& p) {
  try {
    Convert(from, to, p);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(CrsTest, ParseAndToStringRoundTrip) {
  for (const std::string s : {"EPSG:28992", "EPSG:2180", "EPSG:2056", "UTM:31N", "UTM:18S", "UPS:N", "ECEF",
                              "WGS84", "EPSG:4326", "LOCAL", "ENU:52.1,4.3,12.5"}) {
    EXPECT_EQ(Crs::Parse(s).ToString(), s);
  }
  EXPECT_EQ(Crs::Parse("epsg:32631").ToString(), "UTM:31N");  // WGS84 UTM codes map onto the UTM kind
  EXPECT_EQ(Crs::Parse("EPSG:32761").ToString(), "UPS:S");
  EXPECT_EQ(Crs::Parse("EPSG:4978").kind(), Crs::Kind::kEcef);
  EXPECT_EQ(Crs::Parse("EPSG:28992").Name(), "Amersfoort / RD New");
  EXPECT_TRUE(Crs::Parse("EPSG:28992").IsProjected());
  EXPECT_TRUE(Crs::Parse("EPSG:4258").IsGeographic());
  EXPECT_FALSE(Crs::Parse("LOCAL").IsGeoreferenced());
}

TEST(CrsTest, BadCrsTextsAreInputErrors) {
  for (const std::string s : {"EPSG:", "EPSG:99999999", "UTM:61N", "UTM:31X", "ENU:1,2", "ENU:a,b,c", "WGS85",
                              "EPSG:6326" /* a datum, not a CRS */}) {
    EXPECT_THROW(Crs::Parse(s), InputError) << s;
  }
}

TEST(CrsTest, AreaOfUse) {
  const auto rd = Crs::Parse("EPSG:28992").Area();
  ASSERT_TRUE(rd.has_value());
  EXPECT_NEAR(rd->west_deg, 3.2, 0.2);
  EXPECT_NEAR(rd->north_deg, 53.7, 0.2);
  const auto utm = Crs::Utm(31, true).Area();
  ASSERT_TRUE(utm.has_value());
  EXPECT_EQ(utm->west_deg, 0);
  EXPECT_EQ(utm->east_deg, 6);
}

// Reference values computed with PROJ's cs2cs (PROJ 9.1, no grids): e.g.
//   echo 52.0116 4.3571 0 | cs2cs EPSG:4326 EPSG:28992 -f %.4f -> 84280.7161 447527.6652
TEST(CrsTest, ProjectedCrssOfTheRealDataAgreeWithCs2cs) {
  struct Case {
    std::string from, to;
    Eigen::Vector3d in, expected;
    double tol;
  };
  const std::vector<Case> cases = {
      {"EPSG:4326", "EPSG:28992", {52.0116, 4.3571, 0}, {84280.7161, 447527.6652, 0}, 1e-3},
      {"EPSG:28992", "EPSG:4326", {84808, 447413, 0}, {52.0106364670, 4.3648027957, 0}, 1e-9},
      {"EPSG:28992", "UTM:31N", {84808, 447413, 0}, {593670.1095, 5763100.5573, 0}, 1e-3},
      // EPSG:2180's authority axis order is northing, easting; geoloc always gives easting, northing.
      {"EPSG:28992", "EPSG:2180", {84808, 447413, 0}, {-501384.7481, 562370.0504, 0}, 1e-3},
      {"WGS84", "EPSG:2056", {47.3769, 8.5417, 408}, {2683303.8884, 1247925.6181, 408}, 1e-3},
      {"EPSG:2056", "EPSG:4326", {2600000, 1200000, 0}, {46.9510827719, 7.4386324209, 0}, 1e-9},
      {"EPSG:4326", "EPSG:2180", {52.2297, 21.0122, 0}, {637382.2044, 486757.2095, 0}, 1e-3},
  };
  for (const Case& c : cases) {
    CrsTransformOptions o;
    o.check_area_of_use = c.to != "EPSG:2180" || c.from != "EPSG:28992";  // Delft is outside Poland's area
    const Eigen::Vector3d out = CrsTransformer(Crs::Parse(c.from), Crs::Parse(c.to), o).Transform(c.in);
    EXPECT_NEAR(out.x(), c.expected.x(), c.tol) << c.from << " -> " << c.to;
    EXPECT_NEAR(out.y(), c.expected.y(), c.tol) << c.from << " -> " << c.to;
  }
}

TEST(CrsTest, RoundTripsThroughEveryKind) {
  const Eigen::Vector3d delft(52.0116, 4.3571, 45.3);
  for (const std::string via : {"ECEF", "UTM:31N", "UTM:32N", "ENU:52,4.3,0", "EPSG:28992", "EPSG:3857"}) {
    const Eigen::Vector3d there = Convert("WGS84", via, delft);
    const Eigen::Vector3d back = Convert(via, "WGS84", there);
    // 2D CRSs with a datum shift (RD New) drop the height on the way, which moves the Helmert result by < 1 mm.
    const double tol_deg = via == "EPSG:28992" ? 1e-8 : 1e-9;
    EXPECT_NEAR(back.x(), delft.x(), tol_deg) << via;
    EXPECT_NEAR(back.y(), delft.y(), tol_deg) << via;
    if (via != "EPSG:28992" && via != "EPSG:3857") {
      EXPECT_NEAR(back.z(), delft.z(), 1e-6) << via;
    }
  }
  // ENU <-> EPSG goes through PROJ for the EPSG side.
  const Eigen::Vector3d enu = Convert("EPSG:28992", "ENU:52.0116,4.3571,0", Eigen::Vector3d(84280.7161, 447527.6652, 0));
  EXPECT_LT(enu.head<2>().norm(), 1e-3);
}

TEST(CrsTest, GeographicEpsgCrsUsesLatLonOrder) {
  // ETRS89 and WGS84 agree to about a metre: the same lat/lon order must come out.
  const Eigen::Vector3d out = Convert("WGS84", "EPSG:4258", Eigen::Vector3d(52.0, 4.3, 0));
  EXPECT_NEAR(out.x(), 52.0, 1e-4);
  EXPECT_NEAR(out.y(), 4.3, 1e-4);
}

TEST(CrsTest, ClassicMistakesGetClearErrors) {
  // Latitude and longitude swapped, detected by the target's area of use.
  EXPECT_NE(ErrorOf("WGS84", "EPSG:28992", {4.3571, 52.0116, 0}).find("swapped"), std::string::npos);
  // Degrees given where metres are expected.
  EXPECT_NE(ErrorOf("UTM:31N", "WGS84", {4.3571, 52.0116, 0}).find("look like degrees"), std::string::npos);
  EXPECT_NE(ErrorOf("EPSG:28992", "WGS84", {4.3571, 52.0116, 0}).find("degrees where metres"), std::string::npos);
  // A UTM coordinate passed as geodetic.
  EXPECT_NE(ErrorOf("WGS84", "EPSG:28992", {5763197.8, 593139.5, 0}).find("projected metres"), std::string::npos);
  // Wrong UTM zone: Delft is in 31N, not 35N.
  EXPECT_NE(ErrorOf("WGS84", "UTM:35N", {52.0116, 4.3571, 0}).find("far outside"), std::string::npos);
  // Far outside the area of use: Delft in Swiss coordinates.
  const std::string far = ErrorOf("WGS84", "EPSG:2056", {52.0116, 4.3571, 0});
  EXPECT_NE(far.find("far outside the area of use of EPSG:2056"), std::string::npos) << far;
  // NaN and a local frame.
  EXPECT_NE(ErrorOf("WGS84", "ECEF", {NAN, 4.0, 0}).find("finite"), std::string::npos);
  EXPECT_THROW(CrsTransformer(Crs(), Crs::Geodetic()), InputError);
}

TEST(CrsTest, AreaCheckCanBeDisabled) {
  CrsTransformOptions o;
  o.check_area_of_use = false;
  const Eigen::Vector3d out =
      CrsTransformer(Crs::Parse("WGS84"), Crs::Parse("EPSG:2056"), o).Transform({52.0116, 4.3571, 0});
  EXPECT_NEAR(out.x(), 2387652.2476, 1e-3);  // cs2cs EPSG:4326 EPSG:2056 gives the same
}

TEST(CrsTest, AntimeridianAndPoles) {
  // Fiji straddles 180 deg: zone 60 and zone 1 both project it.
  const Eigen::Vector3d a = Convert("WGS84", "UTM:60S", {-17.0, 179.9, 0});
  const Eigen::Vector3d b = Convert("WGS84", "UTM:1S", {-17.0, -179.9, 0});
  EXPECT_GT(a.x(), 800000);
  EXPECT_LT(b.x(), 200000);
  const Eigen::Vector3d back = Convert("UTM:60S", "WGS84", a);
  EXPECT_NEAR(back.y(), 179.9, 1e-9);
  const Eigen::Vector3d pole = Convert("WGS84", "UPS:N", {89.9, 45, 0});
  EXPECT_NEAR(Convert("UPS:N", "WGS84", pole).x(), 89.9, 1e-9);
}

}  // namespace
}  // namespace geoloc

namespace geoloc {
namespace {
TEST(CrsTest, CompoundCrsTransformsItsHorizontalPartAndKeepsHeights) {
  const Crs rd_nap = Crs::Parse("EPSG:7415");
  EXPECT_EQ(rd_nap.ToString(), "EPSG:7415");
  EXPECT_EQ(rd_nap.horizontal_epsg(), 28992);
  EXPECT_TRUE(rd_nap.IsProjected());
  // Same horizontal result as RD New (cs2cs EPSG:28992 EPSG:4326), not PROJ's ballpark for the compound CRS.
  const Eigen::Vector3d out = CrsTransformer(rd_nap, Crs::Geodetic()).Transform({84808, 447413, 2.5});
  EXPECT_NEAR(out.x(), 52.0106364670, 1e-8);
  EXPECT_NEAR(out.y(), 4.3648027957, 1e-8);
  EXPECT_NEAR(out.z(), 2.5, 1e-9);
}
}  // namespace
}  // namespace geoloc

namespace geoloc {
namespace {
// EGM96 heights through PROJ and proj-data's grid: cs2cs EPSG:4979 EPSG:4326+5773 gives 6.52 m for 50 m
// ellipsoidal at (52.0 N, 4.35 E): the geoid is about 43.5 m above the ellipsoid in the Netherlands.
TEST(CrsTest, Egm96HeightFromEllipsoidal) {
  EXPECT_NEAR(Egm96HeightFromEllipsoidal({52.0, 4.35, 50.0}), 6.52, 0.05);
  EXPECT_THROW(Egm96HeightFromEllipsoidal({std::nan(""), 4.35, 50.0}), InputError);
}
}  // namespace
}  // namespace geoloc
