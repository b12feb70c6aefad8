#include <gtest/gtest.h>

#include <random>

#include "formats/core/error.h"
#include "mapping/scan_mapping/scan_filter.h"
#include "mapping/scan_mapping/scan_mapper.h"
#include "mapping/scan_mapping/vertical.h"

namespace geoloc {
namespace {

constexpr double kDeg = M_PI / 180.0;

Eigen::Matrix3d Tilt(double deg) { return Eigen::AngleAxisd(deg * kDeg, Eigen::Vector3d(1, 2, 0).normalized()).toRotationMatrix(); }

TEST(VerticalTest, NormalsRecoverATenDegreeTiltToATenthOfADegree) {
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0, 1.0 * kDeg);
  std::uniform_real_distribution<double> u(0, 2 * M_PI);
  std::vector<Eigen::Vector3d> normals;
  const double wall_dirs[] = {0.3, 0.3 + M_PI / 2, 1.1};
  for (int i = 0; i < 3000; ++i) {
    const double a = wall_dirs[i % 3] + noise(rng);
    normals.emplace_back(std::cos(a), std::sin(a), noise(rng));  // facade normals
  }
  for (int i = 0; i < 6000; ++i) normals.emplace_back(noise(rng), noise(rng), 1.0);  // ground: twice as many
  const Eigen::Matrix3d tilt = Tilt(10);
  for (Eigen::Vector3d& n : normals) n = (tilt * n).normalized();
  const VerticalEstimate e = VerticalFromNormals(normals);
  ASSERT_TRUE(e.success) << e.reason;
  const double err = std::acos(std::min(1.0, e.up.dot(tilt * Eigen::Vector3d::UnitZ()))) / kDeg;
  EXPECT_LT(err, 0.1) << "degrees";
  EXPECT_NEAR(e.tilt_deg, 10.0, 0.1);
  EXPECT_LT((RotationToZUp(e.up) * e.up - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
}

TEST(VerticalTest, PcaOfAWideFlatSceneAndItsFailures) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> x(-100, 100), z(0, 10);
  std::vector<Eigen::Vector3d> pts;
  const Eigen::Matrix3d tilt = Tilt(10);
  for (int i = 0; i < 20000; ++i) pts.push_back(tilt * Eigen::Vector3d(x(rng), 0.7 * x(rng), z(rng)));
  const VerticalEstimate e = VerticalFromPca(pts);
  ASSERT_TRUE(e.success);
  EXPECT_LT(std::acos(std::min(1.0, e.up.dot(tilt * Eigen::Vector3d::UnitZ()))) / kDeg, 0.2);
  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 100; ++i) line.emplace_back(i, 2 * i, 3 * i);
  EXPECT_FALSE(VerticalFromPca(line).success);
  // One wall only: its normals cannot fix the vertical.
  EXPECT_FALSE(VerticalFromNormals(std::vector<Eigen::Vector3d>(100, Eigen::Vector3d::UnitX())).success);
  EXPECT_FALSE(VerticalFromNormals(std::vector<Eigen::Vector3d>(100, Eigen::Vector3d::UnitZ())).success);
}

// A 20 x 12 x 9 m box (walls only, as a ground scanner sees it) on ground, sampled every 8 cm with 1 cm noise,
// tilted by 5 deg.
PointCloud TiltedBox(const Eigen::Matrix3d& tilt) {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.01);
  PointCloud c;
  const Eigen::Vector2d corners[] = {{0, 0}, {20, 0}, {20, 12}, {0, 12}};
  for (int w = 0; w < 4; ++w) {
    const Eigen::Vector2d a = corners[w], b = corners[(w + 1) % 4];
    const double len = (b - a).norm();
    for (double s = 0; s <= len; s += 0.08) {
      for (double z = 0; z <= 9.0; z += 0.08) {
        const Eigen::Vector2d p = a + (b - a) * (s / len);
        c.xyz.push_back(tilt * Eigen::Vector3d(p.x() + noise(rng), p.y() + noise(rng), z));
      }
    }
  }
  for (double x = -15; x <= 35; x += 0.25) {
    for (double y = -15; y <= 27; y += 0.25) {
      if (x > -0.5 && x < 20.5 && y > -0.5 && y < 12.5) continue;
      c.xyz.push_back(tilt * Eigen::Vector3d(x, y, noise(rng)));
    }
  }
  return c;
}

TEST(ScanMapperTest, TiltedBoxGivesFourWallsOneLevelAndFourCorners) {
  const Eigen::Matrix3d tilt = Tilt(5);
  ScanMapperOptions o;
  o.voxel_m = 0.1;
  MapPackage m;
  const ScanMapperSummary s = BuildScanMap(TiltedBox(tilt), o, &m);
  EXPECT_NEAR(s.vertical_normals.tilt_deg, 5.0, 0.1);
  ASSERT_EQ(m.planes.size(), 4u) << s.BriefReport();
  // Back in the box frame: map = R scan, box = tilt^-1 scan.
  const Eigen::Matrix3d box_from_map = tilt.transpose() * s.map_from_scan_rotation.transpose();
  const Eigen::Vector2d expected_normals[] = {{0, 1}, {1, 0}};
  for (const VerticalPlane& p : m.planes) {
    const Eigen::Vector3d n = box_from_map * Eigen::Vector3d(p.normal.x(), p.normal.y(), 0);
    double best = 90;
    for (const Eigen::Vector2d& e : expected_normals) best = std::min(best, std::acos(std::min(1.0, std::abs(n.head<2>().dot(e)))) / kDeg);
    EXPECT_LT(best, 0.5) << "plane " << p.id;
    EXPECT_NEAR(p.z_max_m - p.z_min_m, 9.0, 0.3);
    EXPECT_LT(p.rms_m, 0.02);
    EXPECT_EQ(m.outlines[static_cast<size_t>(p.id)].plane_id, p.id);
    EXPECT_GE(m.outlines[static_cast<size_t>(p.id)].ring.size(), 4u);
  }
  // One roof height: one level at the walls' top (the vertical correction turns about the origin, a box corner,
  // so heights keep their origin up to the tilt's effect on the far corners: < 20 m * (1 - cos 5 deg) = 8 cm).
  ASSERT_EQ(m.levels.size(), 1u);
  EXPECT_NEAR(m.levels[0].z_m, 9.0, 0.15);
  // Four segments at that level, meeting in four corners.
  EXPECT_EQ(m.segments.size(), 4u);
  EXPECT_EQ(m.corners.size(), 4u);
  EXPECT_NO_THROW(m.Check("scan map"));
}

// The outer side of a wall is the one with ground in front of it: the box's four walls get their normals turned
// out of the box; a free-standing wall on the same ground, seen from both sides, keeps an arbitrary sign.
TEST(ScanMapperTest, WallsFacingTheGroundTheScannerSawAreOrientedOutward) {
  const Eigen::Matrix3d tilt = Tilt(5);
  PointCloud c = TiltedBox(tilt);
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0, 0.01);
  for (double y = -10; y <= 20; y += 0.08) {
    for (double z = 0; z <= 3.0; z += 0.08) c.xyz.push_back(tilt * Eigen::Vector3d(28 + noise(rng), y, z));  // both faces seen
  }
  ScanMapperOptions o;
  o.voxel_m = 0.1;
  MapPackage m;
  const ScanMapperSummary s = BuildScanMap(c, o, &m);
  ASSERT_EQ(m.planes.size(), 5u) << s.BriefReport();
  EXPECT_EQ(s.walls_outward, 4u);
  const Eigen::Matrix3d box_from_map = tilt.transpose() * s.map_from_scan_rotation.transpose();
  int free_standing = 0;
  for (const VerticalPlane& p : m.planes) {
    const Eigen::Vector3d mid = box_from_map * Eigen::Vector3d(0.5 * (p.a.x() + p.b.x()), 0.5 * (p.a.y() + p.b.y()), 0);
    const Eigen::Vector3d n = box_from_map * Eigen::Vector3d(p.normal.x(), p.normal.y(), 0);
    if (std::abs(mid.x() - 28) < 0.2) {
      ++free_standing;
      EXPECT_FALSE(p.outward) << "plane " << p.id;
      continue;
    }
    EXPECT_TRUE(p.outward) << "plane " << p.id;
    EXPECT_GT(n.head<2>().dot(mid.head<2>() - Eigen::Vector2d(10, 6)), 0) << "plane " << p.id << " normal " << n.transpose();
    EXPECT_NEAR(p.normal.dot(0.5 * (p.a + p.b)), p.offset_m, 1e-6) << "the offset follows the normal's sign";
  }
  EXPECT_EQ(free_standing, 1);
  // The segments stay on their walls whatever the sign.
  for (const LevelSegment& g : m.segments) {
    const VerticalPlane& p = m.planes[static_cast<size_t>(g.plane_id)];
    EXPECT_NEAR(p.normal.dot(g.a), p.offset_m, 1e-6);
    EXPECT_NEAR(p.normal.dot(g.b), p.offset_m, 1e-6);
  }
}

TEST(ScanMapperTest, BadScansAreClearErrors) {
  MapPackage m;
  ScanMapperOptions o;
  EXPECT_THROW(BuildScanMap(PointCloud(), o, &m), InputError);
  PointCloud line;
  for (int i = 0; i < 5000; ++i) line.xyz.emplace_back(0.01 * i, 0.02 * i, 0.0);
  EXPECT_THROW(BuildScanMap(line, o, &m), InputError);
  PointCloud ground;
  for (int i = 0; i < 200; ++i)
    for (int j = 0; j < 200; ++j) ground.xyz.emplace_back(0.1 * i, 0.1 * j, 0.0);
  try {
    BuildScanMap(ground, o, &m);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("vertical"), std::string::npos) << e.what();
  }
  PointCloud nan = ground;
  nan.xyz[7].x() = NAN;
  EXPECT_THROW(BuildScanMap(nan, o, &m), InputError);
  // A wrong axis order (y up): with the ground as the largest surface (as around a ground scanner) refused with a
  // message that says so; with walls outweighing the ground (a tall facade looks the same) mapped with a warning.
  PointCloud swapped = TiltedBox(Eigen::Matrix3d::Identity());
  for (Eigen::Vector3d& p : swapped.xyz) std::swap(p.y(), p.z());
  const ScanMapperSummary sideways = BuildScanMap(swapped, o, &m);
  ASSERT_FALSE(sideways.warnings.empty());
  EXPECT_NE(sideways.warnings.back().find("axis order"), std::string::npos) << sideways.warnings.back();
  PointCloud dense_ground = swapped;
  for (double x = -15; x <= 35; x += 0.1) {
    for (double y = -15; y <= 27; y += 0.1) dense_ground.xyz.emplace_back(x, 0.0, y);  // ground at scan "y" = 0
  }
  try {
    BuildScanMap(dense_ground, o, &m);
    FAIL() << "a y-up scan was mapped";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("axis order"), std::string::npos) << e.what();
  }
  PointCloud far = ground;
  far.xyz[0].x() = 593000;  // UTM coordinates not shifted
  EXPECT_THROW(BuildScanMap(far, o, &m), InputError);
}

TEST(ScanFilterTest, ClassIntensityAndRangeFiltersKeepTheAttributesAligned) {
  PointCloud c;
  for (int i = 0; i < 100; ++i) {
    c.xyz.emplace_back(i, 0, 0);  // i metres from a station at the origin
    c.classification.push_back(i % 2 ? 6 : 2);
    c.intensity.push_back(static_cast<std::uint16_t>(10 * i));
    c.user_data.push_back(static_cast<std::uint8_t>(i));
  }
  ScanFilterOptions o;
  o.classes = {6};
  o.min_intensity = 100;   // i >= 10
  o.max_range_m = 50.5;    // i <= 50
  PointCloud f = c;
  const ScanFilterSummary s = FilterScan("test", o, Eigen::Vector3d::Zero(), &f);
  EXPECT_EQ(s.removed_class, 50u);
  EXPECT_EQ(s.removed_intensity, 5u);  // odd i below 10
  EXPECT_EQ(s.kept, 20u);              // odd i in [11, 49]
  ASSERT_EQ(f.size(), 20u);
  ASSERT_EQ(f.user_data.size(), 20u);
  for (size_t k = 0; k < f.size(); ++k) {
    EXPECT_EQ(f.user_data[k], static_cast<std::uint8_t>(f.xyz[k].x()));
    EXPECT_EQ(f.classification[k], 6);
  }
  // A range limit needs the station; a class filter needs classes; bad limits are refused.
  PointCloud g = c;
  ScanFilterOptions r;
  r.max_range_m = 10;
  EXPECT_THROW(FilterScan("test", r, std::nullopt, &g), InputError);
  g.classification.clear();
  ScanFilterOptions k;
  k.classes = {6};
  EXPECT_THROW(FilterScan("test", k, std::nullopt, &g), InputError);
  ScanFilterOptions bad;
  bad.min_range_m = 5;
  bad.max_range_m = 2;
  EXPECT_THROW(bad.Check(), InputError);
}

}  // namespace
}  // namespace geoloc
