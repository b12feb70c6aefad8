// COLMAP models (text and binary round trips, truncated and inconsistent files), the feature database reader, and
// the import of a reconstruction into a map package (mapping/sfm_mapping) on a synthetic scene with known answers.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include "formats/colmap/colmap_database.h"
#include "formats/colmap/colmap_model.h"
#include "formats/core/error.h"
#include "mapping/sfm_mapping/colmap_sfm.h"

namespace geoloc {
namespace {

namespace fs = std::filesystem;

std::string TempDir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("geoloc_colmap_" + std::to_string(::getpid()) + "_" + name);
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// A scene with known answers: 3 cameras looking at a wall of 40 points; every point seen by every image, its 2D
// points the exact projections.
colmap::Model SyntheticModel() {
  colmap::Model m;
  m.cameras[1] = Camera::Create(CameraModelId::kPinhole, 800, 640, 480);
  Camera radial = Camera::Create(CameraModelId::kSimpleRadial, 700, 640, 480);
  radial.params[3] = -0.05;
  m.cameras[2] = radial;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-3, 3);
  for (int i = 0; i < 40; ++i) {
    colmap::Point3D p;
    p.point3d_id = 100 + i;
    p.xyz = Eigen::Vector3d(u(rng), u(rng) * 0.6, 10 + 0.1 * u(rng));
    p.rgb[0] = static_cast<std::uint8_t>(i);
    p.error_px = 0.25;
    m.points3d[p.point3d_id] = p;
  }
  for (int k = 0; k < 3; ++k) {
    colmap::Image im;
    im.image_id = 5 + k;
    im.camera_id = k == 2 ? 2 : 1;
    im.name = "img" + std::to_string(k) + ".jpg";
    // Centres at x = -1, 0, 1, all looking along +z (cam_from_world = [I | -c]).
    im.cam_from_world = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.02 * k, Eigen::Vector3d::UnitY())), Eigen::Vector3d(1.0 - k, 0, 0));
    // One 2D point without a 3D point first, then the projections.
    im.points2d.emplace_back(10.5, 20.5);
    im.point3d_ids.push_back(-1);
    for (auto& [pid, p] : m.points3d) {
      const auto xy = m.cameras.at(im.camera_id).Project(im.cam_from_world * p.xyz);
      EXPECT_TRUE(xy.has_value());
      p.track.push_back({im.image_id, static_cast<int>(im.points2d.size())});
      im.points2d.push_back(*xy);
      im.point3d_ids.push_back(pid);
    }
    m.images[im.image_id] = im;
  }
  return m;
}

void ExpectSameModel(const colmap::Model& a, const colmap::Model& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (const auto& [id, c] : a.cameras) {
    EXPECT_EQ(b.cameras.at(id).model_id, c.model_id);
    EXPECT_EQ(b.cameras.at(id).width, c.width);
    EXPECT_EQ(b.cameras.at(id).params, c.params);
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const auto& [id, im] : a.images) {
    const colmap::Image& o = b.images.at(id);
    EXPECT_EQ(o.name, im.name);
    EXPECT_EQ(o.camera_id, im.camera_id);
    EXPECT_TRUE(o.cam_from_world.rotation.coeffs().isApprox(im.cam_from_world.rotation.coeffs(), 1e-15));
    EXPECT_TRUE(o.cam_from_world.translation.isApprox(im.cam_from_world.translation, 1e-15));
    ASSERT_EQ(o.points2d.size(), im.points2d.size());
    for (size_t k = 0; k < im.points2d.size(); ++k) {
      EXPECT_EQ(o.points2d[k], im.points2d[k]);
      EXPECT_EQ(o.point3d_ids[k], im.point3d_ids[k]);
    }
  }
  ASSERT_EQ(a.points3d.size(), b.points3d.size());
  for (const auto& [id, p] : a.points3d) {
    const colmap::Point3D& o = b.points3d.at(id);
    EXPECT_EQ(o.xyz, p.xyz);
    EXPECT_EQ(o.rgb[0], p.rgb[0]);
    EXPECT_EQ(o.error_px, p.error_px);
    ASSERT_EQ(o.track.size(), p.track.size());
    for (size_t k = 0; k < p.track.size(); ++k) {
      EXPECT_EQ(o.track[k].image_id, p.track[k].image_id);
      EXPECT_EQ(o.track[k].point2d_idx, p.track[k].point2d_idx);
    }
  }
}

TEST(ColmapModel, TextAndBinaryRoundTripsKeepEveryDigit) {
  const colmap::Model m = SyntheticModel();
  const std::string txt = TempDir("txt"), bin = TempDir("bin");
  colmap::WriteTextModel(txt, m);
  colmap::WriteBinaryModel(bin, m);
  const colmap::Model t = colmap::ReadModel(txt);
  const colmap::Model b = colmap::ReadModel(bin);
  EXPECT_EQ(t.format, "text");
  EXPECT_EQ(b.format, "binary");
  ExpectSameModel(m, t);
  ExpectSameModel(m, b);
  // A binary model of 3 cameras... sizes by the layout of colmap_model.h: 8 + per camera 24 + 8 * params.
  EXPECT_EQ(fs::file_size(fs::path(bin) / "cameras.bin"), 8u + (24 + 8 * 4) + (24 + 8 * 4));
}

TEST(ColmapModel, TruncatedBinaryNamesFileAndByte) {
  const std::string bin = TempDir("trunc");
  colmap::WriteBinaryModel(bin, SyntheticModel());
  const fs::path images = fs::path(bin) / "images.bin";
  fs::resize_file(images, fs::file_size(images) - 13);
  const std::string e = ErrorOf([&] { colmap::ReadModel(bin); });
  EXPECT_NE(e.find("images.bin at byte"), std::string::npos) << e;
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
}

TEST(ColmapModel, InconsistentModelsAreRefused) {
  {  // a track naming an image the model does not have
    colmap::Model m = SyntheticModel();
    m.points3d.begin()->second.track.push_back({99, 0});
    const std::string dir = TempDir("track");
    colmap::WriteTextModel(dir, m);
    const std::string e = ErrorOf([&] { colmap::ReadModel(dir); });
    EXPECT_NE(e.find("track IMAGE_ID"), std::string::npos) << e;
    EXPECT_NE(e.find("99"), std::string::npos) << e;
  }
  {  // an image whose camera is missing
    colmap::Model m = SyntheticModel();
    m.cameras.erase(2);
    const std::string dir = TempDir("camera");
    colmap::WriteBinaryModel(dir, m);
    EXPECT_NE(ErrorOf([&] { colmap::ReadModel(dir); }).find("no such camera"), std::string::npos);
  }
  {  // a missing file
    const std::string dir = TempDir("missing");
    colmap::WriteTextModel(dir, SyntheticModel());
    fs::remove(fs::path(dir) / "points3D.txt");
    EXPECT_NE(ErrorOf([&] { colmap::ReadModel(dir); }).find("points3D.txt"), std::string::npos);
  }
  {  // a bad quaternion in text
    const std::string dir = TempDir("quat");
    colmap::WriteTextModel(dir, SyntheticModel());
    std::ofstream(fs::path(dir) / "images.txt") << "5 2 0 0 0 0 0 0 1 img0.jpg\n\n";
    EXPECT_NE(ErrorOf([&] { colmap::ReadTextModel(dir); }).find("quaternion norm"), std::string::npos);
  }
}

// A COLMAP 3.8 database with the schema of its src/base/database.cc (the columns geoloc reads).
void Exec(sqlite3* db, const std::string& sql) {
  char* err = nullptr;
  ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "");
}

void InsertBlob(sqlite3* db, const std::string& sql, int id, long long rows, long long cols, const void* data, int bytes) {
  sqlite3_stmt* s = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr), SQLITE_OK);
  sqlite3_bind_int(s, 1, id);
  sqlite3_bind_int64(s, 2, rows);
  sqlite3_bind_int64(s, 3, cols);
  sqlite3_bind_blob(s, 4, data, bytes, SQLITE_TRANSIENT);
  ASSERT_EQ(sqlite3_step(s), SQLITE_DONE);
  sqlite3_finalize(s);
}

// The database of SyntheticModel: keypoints = the model's 2D points (4 columns, or 6 for image 7), descriptors
// from `descriptor(image, k)`.
std::string WriteDatabase(const colmap::Model& m, const std::string& name, const std::function<std::vector<std::uint8_t>(int, size_t)>& descriptor) {
  const std::string path = (fs::path(TempDir(name)) / "database.db").string();
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  Exec(db, "CREATE TABLE cameras (camera_id INTEGER PRIMARY KEY, model INTEGER, width INTEGER, height INTEGER, params BLOB, prior_focal_length INTEGER);"
           "CREATE TABLE images (image_id INTEGER PRIMARY KEY, name TEXT UNIQUE, camera_id INTEGER);"
           "CREATE TABLE keypoints (image_id INTEGER PRIMARY KEY, rows INTEGER, cols INTEGER, data BLOB);"
           "CREATE TABLE descriptors (image_id INTEGER PRIMARY KEY, rows INTEGER, cols INTEGER, data BLOB);"
           "CREATE TABLE two_view_geometries (pair_id INTEGER PRIMARY KEY, rows INTEGER, cols INTEGER, data BLOB);"
           "INSERT INTO two_view_geometries VALUES (1, 30, 2, NULL), (2, 0, 2, NULL);");
  for (const auto& [id, c] : m.cameras) {
    sqlite3_stmt* s = nullptr;
    sqlite3_prepare_v2(db, "INSERT INTO cameras VALUES (?, ?, ?, ?, ?, 1)", -1, &s, nullptr);
    sqlite3_bind_int(s, 1, id);
    sqlite3_bind_int(s, 2, static_cast<int>(c.model_id));
    sqlite3_bind_int(s, 3, c.width);
    sqlite3_bind_int(s, 4, c.height);
    sqlite3_bind_blob(s, 5, c.params.data(), static_cast<int>(c.params.size() * 8), SQLITE_TRANSIENT);
    EXPECT_EQ(sqlite3_step(s), SQLITE_DONE);
    sqlite3_finalize(s);
  }
  for (const auto& [id, im] : m.images) {
    Exec(db, "INSERT INTO images VALUES (" + std::to_string(id) + ", '" + im.name + "', " + std::to_string(im.camera_id) + ")");
    const int cols = id == 7 ? 6 : 4;
    std::vector<float> kp;
    std::vector<std::uint8_t> desc;
    for (size_t k = 0; k < im.points2d.size(); ++k) {
      kp.push_back(static_cast<float>(im.points2d[k].x()));
      kp.push_back(static_cast<float>(im.points2d[k].y()));
      if (cols == 4) {
        kp.insert(kp.end(), {2.0f, 0.5f});
      } else {  // affine: scale 2, orientation 0.5 rad
        kp.insert(kp.end(), {2 * std::cos(0.5f), -2 * std::sin(0.5f), 2 * std::sin(0.5f), 2 * std::cos(0.5f)});
      }
      const auto d = descriptor(id, k);
      desc.insert(desc.end(), d.begin(), d.end());
    }
    InsertBlob(db, "INSERT INTO keypoints VALUES (?, ?, ?, ?)", id, static_cast<long long>(im.points2d.size()), cols, kp.data(), static_cast<int>(kp.size() * 4));
    InsertBlob(db, "INSERT INTO descriptors VALUES (?, ?, ?, ?)", id, static_cast<long long>(im.points2d.size()), 128, desc.data(), static_cast<int>(desc.size()));
  }
  sqlite3_close(db);
  return path;
}

std::vector<std::uint8_t> PlainDescriptor(int image, size_t k) {
  std::vector<std::uint8_t> d(128, 0);
  d[(k + static_cast<size_t>(image)) % 128] = 200;
  d[(k * 7) % 128] = 60;
  return d;
}

TEST(ColmapDatabase, ReadsCamerasImagesKeypointsDescriptors) {
  const colmap::Model m = SyntheticModel();
  const colmap::Database db(WriteDatabase(m, "db", PlainDescriptor));
  const auto cams = db.ReadCameras();
  ASSERT_EQ(cams.size(), 2u);
  EXPECT_EQ(cams.at(2).model_id, CameraModelId::kSimpleRadial);
  EXPECT_EQ(cams.at(2).params, m.cameras.at(2).params);
  const auto images = db.ReadImages();
  ASSERT_EQ(images.size(), 3u);
  EXPECT_EQ(images[1].name, "img1.jpg");
  EXPECT_EQ(db.NumVerifiedPairs(), 1u);
  const auto k5 = db.ReadKeypoints(5), k7 = db.ReadKeypoints(7);
  ASSERT_EQ(k5.size(), 41u);
  EXPECT_FLOAT_EQ(k5[0][0], 10.5f);
  EXPECT_FLOAT_EQ(k5[3][2], 2.0f);
  ASSERT_EQ(k7.size(), 41u);  // affine keypoints: scale and orientation recovered
  EXPECT_NEAR(k7[3][2], 2.0f, 1e-5);
  EXPECT_NEAR(k7[3][3], 0.5f, 1e-5);
  EXPECT_EQ(db.ReadDescriptors(6), [&] {
    std::vector<std::uint8_t> all;
    for (size_t k = 0; k < 41; ++k) {
      const auto d = PlainDescriptor(6, k);
      all.insert(all.end(), d.begin(), d.end());
    }
    return all;
  }());
  EXPECT_TRUE(db.ReadKeypoints(42).empty());
}

TEST(ColmapDatabase, BadDatabasesAreRefused) {
  const std::string dir = TempDir("baddb");
  const std::string other = (fs::path(dir) / "other.db").string();
  sqlite3* db = nullptr;
  sqlite3_open(other.c_str(), &db);
  Exec(db, "CREATE TABLE cameras (camera_id INTEGER PRIMARY KEY)");
  sqlite3_close(db);
  EXPECT_NE(ErrorOf([&] { colmap::Database d(other); }).find("images"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { colmap::Database d((fs::path(dir) / "none.db").string()); }).find("missing"), std::string::npos);
  // A keypoints blob shorter than rows x cols.
  const std::string path = WriteDatabase(SyntheticModel(), "short", PlainDescriptor);
  sqlite3_open(path.c_str(), &db);
  Exec(db, "UPDATE keypoints SET rows = 50 WHERE image_id = 6");
  sqlite3_close(db);
  const colmap::Database d(path);
  const std::string e = ErrorOf([&] { d.ReadKeypoints(6); });
  EXPECT_NE(e.find("keypoints of image 6"), std::string::npos) << e;
}

TEST(SfmImport, KnownSceneGivesEveryTrackedKeypointItsPoint) {
  colmap::Model m = SyntheticModel();
  // Point 100 is off by 5 px in image 6's observation: dropped there (reprojection), kept in the others.
  const int bad_idx = m.points3d.at(100).track[1].point2d_idx;
  m.images.at(6).points2d[static_cast<size_t>(bad_idx)] += Eigen::Vector2d(5, 0);
  const colmap::Database db(WriteDatabase(m, "import", PlainDescriptor));
  MapPackage map;
  map.images.push_back(PriorImage{});
  map.images[0].id = 3;  // new images get ids after the largest
  SfmImportOptions o;
  const Sim3d map_from_model(2.0, Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())), Eigen::Vector3d(10, 20, 30));
  const SfmImportSummary s = ImportColmapReconstruction(m, db, o, map_from_model, &map);
  EXPECT_EQ(s.images, 3u);
  EXPECT_EQ(s.keypoints, 3u * 41);
  EXPECT_EQ(s.with_point, 3u * 40 - 1);
  EXPECT_EQ(s.dropped_reprojection, 1u);
  EXPECT_EQ(s.points3d_used, 40u);
  EXPECT_TRUE(s.not_registered.empty());
  EXPECT_LT(s.median_reprojection_px, 1e-3);
  ASSERT_EQ(map.images.size(), 4u);
  EXPECT_EQ(map.images[1].id, 4);
  EXPECT_EQ(map.images[1].name, "img0.jpg");
  // Points in the map frame project where the keypoints are, through the transformed poses.
  for (size_t i = 0; i < 3; ++i) {
    const PriorImage& p = map.images[i + 1];
    const ImageKeypoints& k = map.keypoints[i];
    EXPECT_EQ(k.image_id, p.id);
    EXPECT_TRUE(std::isnan(k.points[0].x()));
    for (size_t j = 1; j < k.points.size(); ++j) {
      if (std::isnan(k.points[j].x())) continue;
      const auto xy = p.camera.Project(p.cam_from_map * k.points[j]);
      ASSERT_TRUE(xy.has_value());
      EXPECT_LT((*xy - k.keypoints[j].head<2>().cast<double>()).norm(), 1e-3);
    }
  }
  EXPECT_EQ(map.keypoints[1].descriptors[128 * 2 + (2 + 6) % 128], 200);
  // Expected images the model lacks are reported.
  o.expected_images = {"img0.jpg", "img9.jpg"};
  MapPackage map2;
  EXPECT_EQ(ImportColmapReconstruction(m, db, o, Sim3d(), &map2).not_registered, std::vector<std::string>{"img9.jpg"});
  // A stricter track length drops every point (all tracks have 3 views).
  o.min_track_length = 4;
  MapPackage map3;
  EXPECT_EQ(ImportColmapReconstruction(m, db, o, Sim3d(), &map3).with_point, 0u);
}

TEST(SfmImport, DatabaseThatDisagreesWithTheModelIsRefusedAndNothingAppended) {
  colmap::Model m = SyntheticModel();
  const colmap::Database db(WriteDatabase(m, "disagree", PlainDescriptor));
  m.images.at(7).points2d.emplace_back(1, 1);
  m.images.at(7).point3d_ids.push_back(-1);
  MapPackage map;
  const std::string e = ErrorOf([&] { ImportColmapReconstruction(m, db, SfmImportOptions(), Sim3d(), &map); });
  EXPECT_NE(e.find("img2.jpg"), std::string::npos) << e;
  EXPECT_NE(e.find("disagree"), std::string::npos) << e;
  EXPECT_TRUE(map.images.empty());
  EXPECT_TRUE(map.keypoints.empty());
}

TEST(SfmImport, ColmapL1RootDescriptorsBecomeL2Sift) {
  // An L2 SIFT descriptor as OpenCV makes it (unit norm, clipped at 0.2, renormalized, x 512) and its L1-root
  // form as COLMAP stores it: min(255, round(512 sqrt(d / |d|_1))).
  std::mt19937 rng(3);
  std::gamma_distribution<double> g(0.6, 1.0);
  std::vector<std::vector<std::uint8_t>> l2, l1root;
  for (int i = 0; i < 123; ++i) {
    std::vector<double> v(128);
    double n = 0;
    for (double& x : v) {
      x = g(rng);
      n += x * x;
    }
    double m2 = 0;
    for (double& x : v) {
      x = std::min(x / std::sqrt(n), 0.2);
      m2 += x * x;
    }
    std::vector<std::uint8_t> a(128), r(128);
    double l1 = 0;
    for (double x : v) l1 += x;
    for (size_t k = 0; k < 128; ++k) {
      a[k] = static_cast<std::uint8_t>(std::min(255.0, std::round(v[k] / std::sqrt(m2) * 512)));
      r[k] = static_cast<std::uint8_t>(std::min(255.0, std::round(512 * std::sqrt(v[k] / l1))));
    }
    l2.push_back(a);
    l1root.push_back(r);
  }
  const colmap::Model m = SyntheticModel();
  const colmap::Database db(WriteDatabase(m, "l1root", [&](int image, size_t k) { return l1root[(static_cast<size_t>(image) * 41 + k) % l1root.size()]; }));
  SfmImportOptions o;
  o.descriptors = "colmap-l1root";
  MapPackage map;
  ImportColmapReconstruction(m, db, o, Sim3d(), &map);
  double worst = 0;
  for (size_t i = 0; i < 3; ++i) {
    const int image = 5 + static_cast<int>(i);
    for (size_t k = 0; k < 41; ++k) {
      const auto& want = l2[(static_cast<size_t>(image) * 41 + k) % l2.size()];
      double d2 = 0;
      for (size_t j = 0; j < 128; ++j) d2 += std::pow(double(map.keypoints[i].descriptors[k * 128 + j]) - want[j], 2);
      worst = std::max(worst, std::sqrt(d2));
    }
  }
  // Matching distances between true SIFT matches are ~100-250 (of 512): the round trip costs far less.
  EXPECT_LT(worst, 20) << worst;
}

}  // namespace
}  // namespace geoloc
