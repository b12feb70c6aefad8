#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "formats/core/error.h"
#include "formats/map_package/map_package_io.h"

namespace geoloc {
namespace {

namespace fs = std::filesystem;

std::string Temp(const std::string& name) { return (fs::path(::testing::TempDir()) / name).string(); }

MapPackage MakeMap(bool georeferenced = true) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-50, 50);
  MapPackage m;
  m.title = "test map";
  m.parent_revision = "abc";
  if (georeferenced) {
    m.georeference = Georeference(Crs::Utm(31, true), Sim3d(1.0001, Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())),
                                                            Eigen::Vector3d(593139.4689, 5763197.8189, 12.5)));
    m.georeference_quality = {"gcp", 8, 7, 0.012, "[{\"name\":\"a\"}]"};
  }
  for (int i = 0; i < 5; ++i) {
    VerticalPlane p;
    p.id = 10 + i;
    const double a = 0.7 * i;
    p.normal = {std::cos(a), std::sin(a)};
    p.offset_m = 123.456789 + i;
    p.a = {u(rng), u(rng)};
    p.b = {u(rng), u(rng)};
    p.z_min_m = -0.25;
    p.z_max_m = 18.0 + i;
    p.num_points = 1000 * i;
    p.rms_m = 0.004;
    p.outward = i % 2 == 0;
    m.planes.push_back(p);
    m.outlines.push_back(PlaneOutline{p.id, 0.3, {{1, 2, 3}, {4, 5, 6}, {7, 8, 9.5}}});
  }
  m.levels = {{0, 6.0, 0.4}, {1, 18.25, 0.6}};
  m.segments = {{0, 0, 10, {1, 2}, {3, 4}}, {1, 1, 11, {5, 6}, {7, 8}}, {2, 1, -1, {9, 1}, {2, 3}}};
  m.corners = {{0, 1, {3, 4, 18.25}, 1, 2}};
  for (int i = 0; i < 3; ++i) {
    PriorImage im;
    im.id = i;
    im.name = "street/prior_00" + std::to_string(i) + ".jpg";
    im.camera = Camera::Create(CameraModelId::kOpenCV, 1000.5, 1280, 720);
    im.camera.params[4] = -0.123456789012345;
    im.cam_from_map = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(i + 0.1, Eigen::Vector3d(1, 2, 3).normalized())), Eigen::Vector3d(u(rng), u(rng), 1.6));
    im.image_sha256 = "deadbeef";
    m.images.push_back(im);
    ImageKeypoints k;
    k.image_id = i;
    for (int j = 0; j < 50; ++j) {
      k.keypoints.emplace_back(static_cast<float>(u(rng)), static_cast<float>(u(rng)), 2.5f, 0.1f * static_cast<float>(j));
      for (int d = 0; d < 128; ++d) k.descriptors.push_back(static_cast<std::uint8_t>((j * 7 + d) % 256));
      k.points.push_back(j % 3 ? Eigen::Vector3d(u(rng), u(rng), u(rng)) : Eigen::Vector3d::Constant(NAN));
    }
    m.keypoints.push_back(k);
  }
  m.provenance.push_back({"planes", "geoloc-map test", "geoloc-map build --scans a.las", "{\"rho\":0.1}", "[]", "2026-12-13T00:00:00Z"});
  return m;
}

void Exec(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "");
  sqlite3_close(db);
}

std::string ErrorOf(const std::string& path) {
  try {
    ReadMapPackage(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(MapPackageTest, EveryTableRoundTripsExactly) {
  const std::string path = Temp("roundtrip.gpkg");
  MapPackage m = MakeMap();
  WriteMapPackage(path, &m);
  ASSERT_EQ(m.revision.size(), 64u);
  const MapPackage r = ReadMapPackage(path);
  EXPECT_EQ(r.revision, m.revision);
  EXPECT_EQ(r.parent_revision, "abc");
  EXPECT_EQ(r.title, "test map");
  EXPECT_EQ(r.georeference.crs().ToString(), "UTM:31N");
  EXPECT_EQ(r.georeference.crs_from_map().scale, 1.0001);
  EXPECT_EQ(r.georeference.crs_from_map().translation, m.georeference.crs_from_map().translation);
  EXPECT_EQ(r.georeference_quality.num_inliers, 7);
  ASSERT_EQ(r.planes.size(), 5u);
  for (size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(r.planes[i].id, m.planes[i].id);
    EXPECT_EQ(r.planes[i].normal, m.planes[i].normal);
    EXPECT_EQ(r.planes[i].offset_m, m.planes[i].offset_m);
    EXPECT_EQ(r.planes[i].a, m.planes[i].a);
    EXPECT_EQ(r.planes[i].z_max_m, m.planes[i].z_max_m);
    EXPECT_EQ(r.planes[i].num_points, m.planes[i].num_points);
    EXPECT_EQ(r.planes[i].outward, m.planes[i].outward);
    EXPECT_EQ(r.outlines[i].ring, m.outlines[i].ring);
  }
  EXPECT_EQ(r.levels.size(), 2u);
  EXPECT_EQ(r.levels[1].z_m, 18.25);
  EXPECT_EQ(r.segments.size(), 3u);
  EXPECT_EQ(r.segments[2].plane_id, -1);
  EXPECT_EQ(r.corners[0].point, Eigen::Vector3d(3, 4, 18.25));
  ASSERT_EQ(r.images.size(), 3u);
  EXPECT_EQ(r.images[1].camera.params, m.images[1].camera.params);  // doubles survive OGR's real lists
  EXPECT_EQ(r.images[1].cam_from_map.translation, m.images[1].cam_from_map.translation);
  EXPECT_LT(RotationAngleBetween(r.images[1].cam_from_map.rotation, m.images[1].cam_from_map.rotation), 1e-15);
  ASSERT_EQ(r.keypoints.size(), 3u);
  EXPECT_EQ(r.keypoints[2].keypoints, m.keypoints[2].keypoints);
  EXPECT_EQ(r.keypoints[2].descriptors, m.keypoints[2].descriptors);
  EXPECT_EQ(r.keypoints[2].NumWithPoint(), m.keypoints[2].NumWithPoint());
  EXPECT_EQ(r.provenance[0].parameters_json, "{\"rho\":0.1}");
  // The revision is a content hash: the same content written again has the same revision.
  const std::string again = Temp("roundtrip2.gpkg");
  MapPackage m2 = MakeMap();
  WriteMapPackage(again, &m2);
  EXPECT_EQ(m2.revision, m.revision);
  m2.planes[0].offset_m += 0.001;
  WriteMapPackage(again, &m2);
  EXPECT_NE(m2.revision, m.revision);
  // Format 1.2: a wall's known outer side is content.
  MapPackage m3 = MakeMap();
  m3.planes[1].outward = !m3.planes[1].outward;
  WriteMapPackage(again, &m3);
  EXPECT_NE(m3.revision, m.revision);
  for (int k = 1; k <= 4; ++k) Exec(again, "DROP TRIGGER rtree_vertical_planes_geom_update" + std::to_string(k));  // they call GDAL's SQL functions
  Exec(again, "UPDATE vertical_planes SET outward = 7 WHERE plane_id = 11");
  const std::string msg = ErrorOf(again);
  EXPECT_NE(msg.find("vertical_planes.outward (plane 11)"), std::string::npos) << msg;
  EXPECT_NE(msg.find("expected 0 or 1"), std::string::npos) << msg;
}

// Format 1.1: the stored descriptor index is opaque derived data: it round-trips byte for byte, stays out of the
// revision, is ignored when built from other keypoints and refused when its bytes do not match their checksum.
TEST(MapPackageTest, StoredDescriptorIndexRoundTripsOutsideTheRevision) {
  const std::string plain = Temp("noindex.gpkg"), path = Temp("index.gpkg");
  MapPackage m0 = MakeMap();
  WriteMapPackage(plain, &m0);
  MapPackage m = MakeMap();
  StoredDescriptorIndex di;
  di.kind = "test-kind";
  di.params = "{\"num_trees\": 2}";
  di.keypoints_sha256 = KeypointsLayerChecksum(m);
  for (int i = 0; i < 100000; ++i) di.data.push_back(static_cast<std::uint8_t>(i * 7));
  m.descriptor_index = di;
  WriteMapPackage(path, &m);
  EXPECT_EQ(m.revision, m0.revision);
  const MapPackage r = ReadMapPackage(path);
  ASSERT_TRUE(r.descriptor_index.has_value());
  EXPECT_EQ(r.descriptor_index->kind, "test-kind");
  EXPECT_EQ(r.descriptor_index->params, di.params);
  EXPECT_EQ(r.descriptor_index->data, di.data);
  EXPECT_FALSE(ReadMapPackage(path, MapReadOptions{true, true, false}).descriptor_index.has_value());
  EXPECT_FALSE(ReadMapPackage(plain).descriptor_index.has_value());
  // Built from other keypoints: dropped on write, ignored on read.
  MapPackage stale = MakeMap();
  stale.descriptor_index = di;
  stale.descriptor_index->keypoints_sha256 = std::string(64, '0');
  WriteMapPackage(Temp("stale.gpkg"), &stale);
  EXPECT_FALSE(stale.descriptor_index.has_value());
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE geoloc_descriptor_index SET keypoints_sha256 = 'feed'", nullptr, nullptr, nullptr), SQLITE_OK);
  EXPECT_FALSE(ReadMapPackage(path).descriptor_index.has_value());
  ASSERT_EQ(sqlite3_exec(db, ("UPDATE geoloc_descriptor_index SET keypoints_sha256 = '" + di.keypoints_sha256 + "', sha256 = 'beef'").c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  try {
    ReadMapPackage(path);
    FAIL() << "a corrupt stored index was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("geoloc_descriptor_index.sha256"), std::string::npos) << e.what();
  }
}

TEST(MapPackageTest, UnreferencedMapsAndSkippedKeypoints) {
  const std::string path = Temp("local.gpkg");
  MapPackage m = MakeMap(false);
  WriteMapPackage(path, &m);
  MapReadOptions o;
  o.load_keypoints = false;
  const MapPackage r = ReadMapPackage(path, o);
  EXPECT_FALSE(r.georeference.IsGeoreferenced());
  EXPECT_TRUE(r.keypoints.empty());
  EXPECT_EQ(r.planes.size(), 5u);
}

TEST(MapPackageTest, InvalidMapsAreRefusedBeforeWriting) {
  const std::string path = Temp("invalid.gpkg");
  MapPackage good = MakeMap();
  WriteMapPackage(path, &good);
  MapPackage bad = MakeMap();
  bad.segments.push_back({9, 42, -1, {0, 0}, {1, 1}});  // unknown level
  bad.keypoints[0].descriptors.pop_back();
  try {
    WriteMapPackage(path, &bad);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("level_id"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("descriptors"), std::string::npos) << e.what();
  }
  // The previous package is intact and no temporary file is left.
  EXPECT_EQ(ReadMapPackage(path).revision, good.revision);
  for (const auto& e : fs::directory_iterator(::testing::TempDir())) {
    EXPECT_EQ(e.path().filename().string().find("invalid.gpkg.tmp"), std::string::npos) << e.path();
  }
  MapPackage nowhere = MakeMap();
  EXPECT_THROW(WriteMapPackage("/nonexistent-dir-geoloc/m.gpkg", &nowhere), InputError);
}

TEST(MapPackageTest, TruncatedFlippedAndForeignFilesGetPreciseErrors) {
  const std::string path = Temp("damaged.gpkg");
  MapPackage m = MakeMap();
  WriteMapPackage(path, &m);
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    bytes = ss.str();
  }
  const std::string truncated = Temp("truncated.gpkg");
  std::ofstream(truncated, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  EXPECT_NE(ErrorOf(truncated).find("truncated"), std::string::npos) << ErrorOf(truncated);
  // Flip one byte inside a stored value: the plane offset 123.456789.
  const double needle = 123.456789;
  char pattern[8];
  std::memcpy(pattern, &needle, 8);
  std::reverse(pattern, pattern + 8);  // SQLite stores REALs big-endian
  const size_t at = bytes.find(std::string(pattern, 8));
  ASSERT_NE(at, std::string::npos);
  std::string flipped = bytes;
  flipped[at + 7] = static_cast<char>(flipped[at + 7] ^ 0x01);
  const std::string flipped_path = Temp("flipped.gpkg");
  std::ofstream(flipped_path, std::ios::binary) << flipped;
  const std::string msg = ErrorOf(flipped_path);
  EXPECT_NE(msg.find("vertical_planes"), std::string::npos) << msg;
  EXPECT_NE(msg.find("does not match"), std::string::npos) << msg;
  const std::string text = Temp("notes.gpkg");
  std::ofstream(text) << "these are not the droids you are looking for, nor a GeoPackage; padding padding padding padding";
  EXPECT_NE(ErrorOf(text).find("not a GeoPackage"), std::string::npos);
  EXPECT_NE(ErrorOf(Temp("missing.gpkg")).find("cannot open"), std::string::npos);
}

TEST(MapPackageTest, NewerMajorVersionsAndMissingTablesAreNamed) {
  const std::string path = Temp("future.gpkg");
  MapPackage m = MakeMap();
  WriteMapPackage(path, &m);
  Exec(path, "UPDATE geoloc_metadata SET value = '2.3' WHERE key = 'format_version'");
  const std::string msg = ErrorOf(path);
  EXPECT_NE(msg.find("2.3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1.x"), std::string::npos) << msg;
  EXPECT_NE(msg.find("newer geoloc"), std::string::npos) << msg;
  EXPECT_EQ(ReadMapFormatVersion(path), "2.3");
  // A newer minor version of our major is read (with a warning).
  Exec(path, "UPDATE geoloc_metadata SET value = '1.7' WHERE key = 'format_version'");
  MapReadOptions no_checks;
  no_checks.verify_checksums = false;  // the version takes part in the revision
  EXPECT_NO_THROW(ReadMapPackage(path, no_checks));
  const std::string missing = Temp("missing_table.gpkg");
  MapPackage m2 = MakeMap();
  WriteMapPackage(missing, &m2);
  Exec(missing, "DROP TABLE corners");
  EXPECT_NE(ErrorOf(missing).find("table corners"), std::string::npos) << ErrorOf(missing);
  const std::string foreign = Temp("foreign.gpkg");
  MapPackage m3 = MakeMap();
  WriteMapPackage(foreign, &m3);
  Exec(foreign, "DROP TABLE geoloc_metadata");
  EXPECT_NE(ErrorOf(foreign).find("not a geoloc map package"), std::string::npos);
}

}  // namespace
}  // namespace geoloc

namespace geoloc {
namespace {

TEST(MapPackageTest, Format10FixtureStillOpens) {
  const MapPackage m = ReadMapPackage(std::string(GEOLOC_TEST_DATA_DIR) + "/map-format-1.0.gpkg");
  EXPECT_EQ(m.format_major, 1);
  EXPECT_EQ(m.format_minor, 0);
  EXPECT_EQ(m.revision, "4cae0269289e837f03da09f852a69a5787941910cb3e3d22ee3c6778d5f37e15");
  EXPECT_EQ(m.planes.size(), 18u);
  EXPECT_EQ(m.levels.size(), 3u);
  EXPECT_EQ(m.segments.size(), 39u);
  EXPECT_EQ(m.corners.size(), 14u);
  EXPECT_EQ(m.images.size(), 2u);
  EXPECT_EQ(m.georeference.crs().ToString(), "UTM:31N");
  for (const VerticalPlane& p : m.planes) EXPECT_FALSE(p.outward) << "format 1.0 knows no outer sides";
}

TEST(MapPackageTest, NegativeZerosAndAwkwardDoublesKeepTheChecksum) {
  // SQLite stores REAL -0.0 as 0; doubles needing 17 digits must survive too.
  const std::string path = (std::filesystem::path(::testing::TempDir()) / "zeros.gpkg").string();
  MapPackage m = MakeMap();
  Sim3d s = m.georeference.crs_from_map();
  s.rotation = Eigen::Quaterniond(0.46448456891092516, -0.0, -0.0, -0.8855812132400009);
  m.georeference = Georeference(Crs::Utm(31, true), s);
  m.images[0].camera.params[0] = 0.1 + 0.2;  // 0.30000000000000004
  m.planes[0].offset_m = -0.0;
  WriteMapPackage(path, &m);
  EXPECT_EQ(ReadMapPackage(path).revision, m.revision);
}


// A free-SfM map is unscaled until a georeference scaled it; scaling multiplies every coordinate and keeps every
// projection (a keypoint's 3D point lands on the same pixel).
TEST(MapPackageTest, ScaleMapFrameKeepsProjectionsAndTheUnscaledFlagFollowsProvenance) {
  MapPackage m = MakeMap(false);
  EXPECT_FALSE(MapFrameIsUnscaled(m));
  m.provenance.push_back({"prior_images, keypoints (sfm)", "t", "c", "{\"frame\":\"colmap-arbitrary\"}", "[]", "t"});
  EXPECT_TRUE(MapFrameIsUnscaled(m));
  const MapPackage before = m;
  ScaleMapFrame(11.25, &m);
  m.provenance.push_back({"georeference", "t", "c", "{\"map_scaled_by\":11.25}", "[]", "t"});
  EXPECT_FALSE(MapFrameIsUnscaled(m));
  EXPECT_DOUBLE_EQ(m.planes[1].offset_m, 11.25 * before.planes[1].offset_m);
  EXPECT_DOUBLE_EQ(m.planes[1].z_max_m, 11.25 * before.planes[1].z_max_m);
  EXPECT_TRUE(m.planes[1].normal.isApprox(before.planes[1].normal));
  EXPECT_DOUBLE_EQ(m.levels[1].z_m, 11.25 * before.levels[1].z_m);
  EXPECT_TRUE(m.corners[0].point.isApprox(11.25 * before.corners[0].point));
  EXPECT_TRUE(m.outlines[0].ring[2].isApprox(11.25 * before.outlines[0].ring[2]));
  for (size_t i = 0; i < m.images.size(); ++i) {
    EXPECT_TRUE(m.images[i].cam_from_map.InverseTranslation().isApprox(11.25 * before.images[i].cam_from_map.InverseTranslation(), 1e-12));
    for (size_t j = 0; j < m.keypoints[i].points.size(); ++j) {
      const Eigen::Vector3d& p0 = before.keypoints[i].points[j];
      const Eigen::Vector3d& p1 = m.keypoints[i].points[j];
      if (std::isnan(p0.x())) {
        EXPECT_TRUE(std::isnan(p1.x()));
        continue;
      }
      const Eigen::Vector3d c0 = before.images[i].cam_from_map * p0, c1 = m.images[i].cam_from_map * p1;
      EXPECT_TRUE((c0 / c0.z()).isApprox(c1 / c1.z(), 1e-12));
    }
  }
  EXPECT_EQ(m.keypoints[0].descriptors, before.keypoints[0].descriptors);
}

// A corner at two levels is seen from above at the higher one (within 0.3 m in x, y); a corner whose segments the
// map lacks is not seen; the others keep their order.
TEST(MapPackageTest, CornersSeenFromAboveKeepTheHighestOfEachPlace) {
  MapPackage m;
  m.segments = {LevelSegment{0, 0, 0, {0, 0}, {10, 0}}, LevelSegment{1, 0, 1, {0, 0}, {0, 10}}};
  m.corners = {LevelCorner{0, 0, Eigen::Vector3d(0, 0, 12), 0, 1}, LevelCorner{1, 1, Eigen::Vector3d(0.2, 0.1, 24), 0, 1},
               LevelCorner{2, 0, Eigen::Vector3d(0.1, 0, 6), 0, 1}, LevelCorner{3, 0, Eigen::Vector3d(10, 0, 12), 0, 7},
               LevelCorner{4, 0, Eigen::Vector3d(0, 10, 12), 1, 0}};
  const std::vector<const LevelCorner*> tops = CornersSeenFromAbove(m);
  ASSERT_EQ(tops.size(), 2u);
  EXPECT_EQ(tops[0]->id, 1);
  EXPECT_EQ(tops[1]->id, 4);
}
}  // namespace
}  // namespace geoloc
