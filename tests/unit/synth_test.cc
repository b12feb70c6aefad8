#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "formats/core/error.h"
#include "formats/geometry/angles.h"
#include "formats/image/exif.h"
#include "formats/pointcloud/las.h"
#include "tools/synth/campus.h"
#include "tools/synth/generate.h"
#include "tools/synth/render.h"
#include "tools/synth/scanner.h"

namespace geoloc::synth {
namespace {

namespace fs = std::filesystem;

SceneGeometry Campus(std::uint64_t seed, double pitched = 0.25) {
  CampusOptions o;
  o.pitched_roof_fraction = pitched;
  return GenerateCampus(o, seed);
}

TEST(CampusTest, WallsFaceOutwardAndTheMeshHasThem) {
  for (std::uint64_t seed : {1, 2, 3}) {
    const SceneGeometry s = Campus(seed);
    const MeshRaycaster rc(s.mesh);
    EXPECT_EQ(s.num_buildings, 10);
    int exterior = 0;
    for (const WallTruth& w : s.walls) {
      EXPECT_NEAR(w.normal.norm(), 1.0, 1e-12);
      EXPECT_NEAR(w.normal.dot(w.b - w.a), 0.0, 1e-9);
      EXPECT_GT(w.z_top, std::max(w.z_bottom_a, w.z_bottom_b));
      const Eigen::Vector2d mid = 0.5 * (w.a + w.b);
      const bool on_ground = std::abs(w.z_bottom_a - s.GroundZ(w.a.x(), w.a.y())) < 1e-9;
      if (on_ground) {
        ++exterior;
        EXPECT_FALSE(s.InsideBuilding(mid + 0.05 * w.normal, 0.0)) << "wall " << w.id << " seed " << seed;
        EXPECT_TRUE(s.InsideBuilding(mid - 0.05 * w.normal, 0.0)) << "wall " << w.id << " seed " << seed;
      }
      // A horizontal ray from 0.5 m in front of the wall's centre hits this very wall.
      const double z = 0.5 * (0.5 * (w.z_bottom_a + w.z_bottom_b) + w.z_top);
      const Eigen::Vector3d from(mid.x() + 0.5 * w.normal.x(), mid.y() + 0.5 * w.normal.y(), z);
      const auto hit = rc.Intersect(from, Eigen::Vector3d(-w.normal.x(), -w.normal.y(), 0));
      ASSERT_TRUE(hit.has_value());
      EXPECT_EQ(s.triangle_kind[hit->triangle], SurfaceKind::kWall);
      EXPECT_EQ(s.triangle_surface[hit->triangle], w.id);
      EXPECT_NEAR(hit->distance_m, 0.5, 1e-9);
    }
    EXPECT_GT(exterior, 30);
  }
}

TEST(CampusTest, LevelsAndCornersComeFromTheCampusHeights) {
  const SceneGeometry s = Campus(5);
  const std::set<double> allowed = {6, 10, 14, 18, 24};
  ASSERT_FALSE(s.levels.empty());
  for (const HeightLevel& l : s.levels) EXPECT_TRUE(allowed.count(l.z)) << l.z;
  std::map<int, std::set<double>> per_building;
  for (const WallTruth& w : s.walls) per_building[w.building].insert(w.z_top);
  for (const auto& [b, levels] : per_building) {
    EXPECT_GE(levels.size(), 1u);
    EXPECT_LE(levels.size(), 4u);
  }
  ASSERT_FALSE(s.corners.empty());
  for (const CornerTruth& c : s.corners) EXPECT_TRUE(allowed.count(c.point.z()));
  // Every building's footprint has at least 4 corners.
  std::map<int, int> corners_per_building;
  for (const CornerTruth& c : s.corners) corners_per_building[c.building]++;
  for (const auto& [b, n] : corners_per_building) EXPECT_GE(n, 4) << "building " << b;
}

TEST(CampusTest, BadOptionsAreInputErrors) {
  CampusOptions o;
  o.num_buildings = 0;
  EXPECT_THROW(GenerateCampus(o, 1), InputError);
  o = CampusOptions();
  o.level_heights_m = {1.0};
  EXPECT_THROW(GenerateCampus(o, 1), InputError);
}

TEST(ScannerTest, NoPointOnAFlatRoofAndWallPointsOnTheirPlanes) {
  const SceneGeometry s = Campus(11, /*pitched=*/0.0);
  const MeshRaycaster rc(s.mesh);
  ScannerOptions o;
  o.num_stations = 3;
  o.range_noise_m = 0.0;
  o.dropout = 0.0;
  o.horizontal_step_deg = o.vertical_step_deg = 0.5;
  const std::vector<Eigen::Vector3d> stations = ChooseStations(s, o, 11);
  ASSERT_EQ(stations.size(), 3u);
  size_t walls = 0;
  for (size_t i = 0; i < stations.size(); ++i) {
    EXPECT_FALSE(s.InsideBuilding(stations[i].head<2>(), o.min_building_distance_m - 1e-9));
    const ScanStation st = SimulateScan(rc, s, static_cast<int>(i), stations[i], o, 11);
    EXPECT_GT(st.points.size(), 10000u);
    for (const ScanPoint& p : st.points) {
      EXPECT_NE(p.kind, SurfaceKind::kRoof);
      if (p.kind == SurfaceKind::kWall) {
        ++walls;
        const WallTruth& w = s.walls[static_cast<size_t>(p.surface)];
        ASSERT_NEAR(w.normal.dot(p.position.head<2>()), w.offset, 1e-6);
        ASSERT_LE(p.position.z(), w.z_top + 1e-6);
      }
      ASSERT_LE((p.position - stations[i]).norm(), o.max_range_m + 1e-9);
    }
  }
  EXPECT_GT(walls, 5000u);
}

TEST(RenderTest, GroundTruthCornersLieOnImageEdges) {
  const SceneGeometry s = Campus(21, 0.0);
  const MeshRaycaster rc(s.mesh);
  const Camera cam = Camera::Create(CameraModelId::kSimplePinhole, 1400, 1600, 1200);
  RenderOptions ro;
  ro.noise_sigma = 0;
  ro.shadows = false;
  int checked = 0;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d centre(-30.0 + 30 * k, 20.0 - 15 * k, 90.0 + 20 * k);
    const Eigen::Matrix3d world_from_cam = EnuFromCamRotation({37.0 + 100 * k, -88.0, 1.0});
    const Eigen::Matrix3d r = world_from_cam.transpose();
    const Rigid3d cam_from_world(r, -(r * centre));
    const cv::Mat img = RenderImage(rc, s, cam, cam_from_world, ro, 1);
    const cv::Mat labels = RenderLabels(rc, s, cam, cam_from_world);
    cv::Mat gray, gx, gy;
    cv::cvtColor(img, gray, cv::COLOR_BGR2GRAY);
    cv::Sobel(gray, gx, CV_16S, 1, 0);
    cv::Sobel(gray, gy, CV_16S, 0, 1);
    for (const CornerTruth& c : s.corners) {
      const auto px = cam.Project(cam_from_world * c.point);
      if (!px || px->x() < 3 || px->y() < 3 || px->x() > cam.width - 3 || px->y() > cam.height - 3) continue;
      // Visible: nothing between the camera and the corner (a roof corner is seen from above).
      const Eigen::Vector3d to = c.point - centre;
      const auto hit = rc.Intersect(centre, to.normalized());
      if (!hit || hit->distance_m < to.norm() - 0.05) continue;
      const int u = static_cast<int>(std::floor(px->x())), v = static_cast<int>(std::floor(px->y()));
      // Exact geometry: the pixel centres around the projected corner see at least two surfaces, one of them a
      // roof of the corner's building.
      std::set<int> seen;
      bool own_roof = false;
      std::ostringstream around;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int l = labels.at<int>(v + dy, u + dx);
          seen.insert(l);
          around << l << " ";
          if (l >= kRoofLabelBase && s.roofs[static_cast<size_t>(l - kRoofLabelBase)].building == c.building) own_roof = true;
        }
      }
      EXPECT_TRUE(own_roof && seen.size() >= 2) << "corner " << c.point.transpose() << " at " << px->transpose() << " labels " << around.str();
      // The rendered image shows it: a strong intensity edge (Sobel |gx| + |gy| of the noise-free image) at a pixel
      // centre within 1 px of the projected corner.
      double strongest = 0;
      for (int dy = -2; dy <= 2; ++dy) {
        for (int dx = -2; dx <= 2; ++dx) {
          if (std::hypot(u + dx + 0.5 - px->x(), v + dy + 0.5 - px->y()) > 1.0) continue;
          strongest = std::max(strongest, static_cast<double>(std::abs(gx.at<short>(v + dy, u + dx)) + std::abs(gy.at<short>(v + dy, u + dx))));
        }
      }
      EXPECT_GT(strongest, 60) << "no image edge within 1 px of corner " << c.point.transpose() << " at " << px->transpose();
      ++checked;
    }
  }
  EXPECT_GT(checked, 15);
}

TEST(RenderTest, StreetImagesGiveSiftRealFeatures) {
  // The facades are textured so that SIFT finds features, as the ground localizer needs.
  const SceneGeometry s = Campus(31, 0.0);
  const MeshRaycaster rc(s.mesh);
  const WallTruth* wall = nullptr;
  for (const WallTruth& w : s.walls) {
    if (w.Length() > 15 && std::abs(w.z_bottom_a - s.GroundZ(w.a.x(), w.a.y())) < 1e-6) {
      wall = &w;
      break;
    }
  }
  ASSERT_NE(wall, nullptr);
  const Eigen::Vector2d mid = 0.5 * (wall->a + wall->b);
  const Eigen::Vector2d at = mid + 12.0 * wall->normal;
  const Eigen::Vector3d centre(at.x(), at.y(), s.GroundZ(at.x(), at.y()) + 1.6);
  const double heading = RadToDeg(std::atan2(-wall->normal.x(), -wall->normal.y()));
  const Eigen::Matrix3d r = EnuFromCamRotation({heading, 5, 0}).transpose();
  const Rigid3d cam_from_world(r, -(r * centre));
  const Camera cam = Camera::Create(CameraModelId::kPinhole, 1000, 1280, 720);
  const cv::Mat img = RenderImage(rc, s, cam, cam_from_world, RenderOptions(), 5);
  cv::Mat gray;
  cv::cvtColor(img, gray, cv::COLOR_BGR2GRAY);
  std::vector<cv::KeyPoint> kps;
  cv::SIFT::create()->detect(gray, kps);
  EXPECT_GT(kps.size(), 250u);  // 352 at this pose on 2026-12-13
}

std::string ReadAll(const fs::path& p);

TEST(GenerateTest, GivenStationsAreUsedAndStationsInsideBuildingsRefused) {
  const fs::path dir = fs::path(::testing::TempDir()) / "geoloc_synth_stations";
  fs::remove_all(dir);
  SceneOptions o;
  o.seed = 12;
  o.campus.num_buildings = 1;
  o.scanner.horizontal_step_deg = o.scanner.vertical_step_deg = 1.0;
  o.drone.num_images = 0;
  o.street.num_priors = o.street.num_queries = 0;
  o.stations = {{45, 0}, {-45, 0}};
  GenerateScene(o, dir.string());
  const nlohmann::json gt = nlohmann::json::parse(ReadAll(dir / "scene.json"));
  ASSERT_EQ(gt["scanner"]["stations"].size(), 2u);
  EXPECT_NEAR(gt["scanner"]["stations"][1]["position"][0].get<double>(), -45.0, 1e-12);
  // A station inside the building's footprint.
  const SceneGeometry geometry = GenerateCampus(o.campus, o.seed);
  Eigen::Vector2d inside = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& c : geometry.roofs[0].outline) inside += c / static_cast<double>(geometry.roofs[0].outline.size());
  ASSERT_TRUE(geometry.InsideBuilding(inside, 0.0));
  o.stations = {inside};
  EXPECT_THROW(GenerateScene(o, dir.string()), InputError);
  fs::remove_all(dir);
}

SceneOptions SmallScene() {
  SceneOptions o;
  o.seed = 9;
  o.campus.num_buildings = 3;
  o.scanner.num_stations = 2;
  o.scanner.horizontal_step_deg = o.scanner.vertical_step_deg = 0.5;
  o.drone.num_images = 2;
  o.drone.width_px = 400;
  o.drone.height_px = 300;
  o.street.num_priors = 2;
  o.street.num_queries = 1;
  o.street.width_px = 320;
  o.street.height_px = 240;
  o.street.focal_px = 250;
  return o;
}

std::string ReadAll(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(GenerateTest, SameSeedGivesByteIdenticalFilesForAnyThreadCount) {
  const fs::path a = fs::path(::testing::TempDir()) / "geoloc_synth_a", b = fs::path(::testing::TempDir()) / "geoloc_synth_b";
  fs::remove_all(a);
  fs::remove_all(b);
  SceneOptions o = SmallScene();
  o.render.threads = 1;
  GenerateScene(o, a.string());
  o.render.threads = 2;
  GenerateScene(o, b.string());
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(a)) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), a);
    ASSERT_TRUE(fs::exists(b / rel)) << rel;
    EXPECT_EQ(ReadAll(e.path()), ReadAll(b / rel)) << rel << " differs";
    ++files;
  }
  EXPECT_EQ(files, 2 + 2 + 3 + 2);  // scene.json, control_points.csv, 2 scans, 3 street, 2 drone
  // A different seed gives a different scene.
  o.seed = 10;
  const fs::path c = fs::path(::testing::TempDir()) / "geoloc_synth_c";
  fs::remove_all(c);
  GenerateScene(o, c.string());
  EXPECT_NE(ReadAll(a / "scene.json"), ReadAll(c / "scene.json"));
  fs::remove_all(a);
  fs::remove_all(b);
  fs::remove_all(c);
}

TEST(GenerateTest, FilesAgreeWithTheGroundTruth) {
  const fs::path dir = fs::path(::testing::TempDir()) / "geoloc_synth_gt";
  fs::remove_all(dir);
  const SceneSummary sum = GenerateScene(SmallScene(), dir.string());
  const nlohmann::json gt = nlohmann::json::parse(ReadAll(dir / "scene.json"));
  EXPECT_EQ(gt["format"], "geoloc-synthetic-scene");
  EXPECT_EQ(gt["version"], "1.1");
  EXPECT_EQ(gt["walls"].size(), static_cast<size_t>(sum.num_walls));
  EXPECT_EQ(gt["georeference"]["crs"], "UTM:31N");
  std::uint64_t points = 0;
  for (const auto& st : gt["scanner"]["stations"]) {
    const LasPoints las = ReadLas((dir / st["file"].get<std::string>()).string());
    EXPECT_EQ(las.xyz.size(), st["points"].get<size_t>());
    points += las.xyz.size();
    for (std::uint8_t kind : las.user_data) EXPECT_NE(kind, 2) << "a roof point in " << st["file"];
  }
  EXPECT_EQ(points, sum.num_scan_points);
  for (const auto& im : gt["images"]) {
    const ImageGeoTags t = ReadImageGeoTags((dir / im["file"].get<std::string>()).string());
    ASSERT_TRUE(t.gps_lat_deg.has_value());
    EXPECT_NEAR(*t.gps_lat_deg, im["exif"]["gps_lat_deg"].get<double>(), 1e-9);
    // The GPS error is a few metres, not more (1e-4 deg of latitude is 11 m).
    EXPECT_NEAR(*t.gps_lat_deg, im["geodetic"]["lat_deg"].get<double>(), 3e-4);
    if (im["kind"] == "drone") {
      ASSERT_TRUE(t.relative_altitude_m && t.gimbal_pitch_deg && t.gimbal_yaw_deg);
      EXPECT_NEAR(*t.relative_altitude_m, im["altitude_above_takeoff_m"].get<double>(), 2.0);
      EXPECT_LT(*t.gimbal_pitch_deg, -85.0);
    }
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace geoloc::synth
