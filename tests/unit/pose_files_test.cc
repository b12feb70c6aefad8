// Poses files and COLMAP cameras.txt: round trips and the errors of docs/formats/poses.md.
#include "formats/camera/pose_files.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "formats/core/error.h"

namespace geoloc {
namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("geoloc_pose_files_" + std::to_string(::getpid()) + "_" + name)).string();
}

void WriteText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(PoseFiles, RoundTripKeepsEveryDigit) {
  const std::string path = TempPath("round.txt");
  std::vector<NamedPose> in = {
      {"a.png", Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())), {1.25, -2.5, 1e-9}), 0},
      {"dir/b.jpg", Rigid3d(Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5), {593139.4689, 5763197.8189, 12.0}), 0}};
  WritePosesFile(path, in);
  const std::vector<NamedPose> out = ReadPosesFile(path);
  ASSERT_EQ(out.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(out[i].name, in[i].name);
    EXPECT_TRUE(out[i].cam_from_world.rotation.coeffs().isApprox(in[i].cam_from_world.rotation.coeffs(), 1e-15));
    EXPECT_EQ(out[i].cam_from_world.translation, in[i].cam_from_world.translation);
  }
  std::remove(path.c_str());
}

TEST(PoseFiles, WorldFromCamIsInverted) {
  const std::string path = TempPath("wfc.txt");
  WriteText(path, "# geoloc-poses 1.0\n# convention: world_from_cam\nx.png 1 0 0 0 10 20 30\n");
  const NamedPose p = ReadPosesFile(path).at(0);
  EXPECT_TRUE(p.cam_from_world.InverseTranslation().isApprox(Eigen::Vector3d(10, 20, 30)));
  std::remove(path.c_str());
}

TEST(PoseFiles, BadFilesNameLineAndField) {
  const std::string path = TempPath("bad.txt");
  WriteText(path, "# geoloc-poses 2.0\n# convention: cam_from_world\n");
  EXPECT_NE(ErrorOf([&] { ReadPosesFile(path); }).find("geoloc-poses 1.x"), std::string::npos);
  WriteText(path, "# geoloc-poses 1.0\nx.png 1 0 0 0 0 0 0\n");
  EXPECT_NE(ErrorOf([&] { ReadPosesFile(path); }).find("convention"), std::string::npos);
  WriteText(path, "# geoloc-poses 1.0\n# convention: cam_from_world\nx.png 0 0 0 3 0 0 0\n");
  EXPECT_NE(ErrorOf([&] { ReadPosesFile(path); }).find(":3: field 'quaternion norm'"), std::string::npos);
  WriteText(path, "# geoloc-poses 1.0\n# convention: cam_from_world\nx.png 1 0 0 0 0 nan 0\n");
  EXPECT_NE(ErrorOf([&] { ReadPosesFile(path); }).find("field 'ty'"), std::string::npos);
  WriteText(path, "# geoloc-poses 1.0\n# convention: cam_from_world\nx.png 1 0 0 0 0 0 0\nx.png 1 0 0 0 0 0 0\n");
  EXPECT_NE(ErrorOf([&] { ReadPosesFile(path); }).find("duplicate"), std::string::npos);
  std::remove(path.c_str());
}

TEST(CamerasFile, RoundTripAndErrors) {
  const std::string path = TempPath("cams.txt");
  Camera c = Camera::Create(CameraModelId::kOpenCV, 721.5377, 1242, 375);
  c.params[4] = -0.1;
  WriteCamerasFile(path, {{3, c}});
  const auto cams = ReadCamerasFile(path);
  ASSERT_EQ(cams.count(3), 1u);
  EXPECT_EQ(cams.at(3).params, c.params);
  EXPECT_EQ(cams.at(3).width, 1242);
  WriteText(path, "1 FISHEYE_X 100 100 50 50 50\n");
  EXPECT_NE(ErrorOf([&] { ReadCamerasFile(path); }).find("FISHEYE_X"), std::string::npos);
  WriteText(path, "1 PINHOLE 100 100 50 50 50\n");
  EXPECT_NE(ErrorOf([&] { ReadCamerasFile(path); }).find("expected 4 for PINHOLE"), std::string::npos);
  WriteText(path, "# nothing\n");
  EXPECT_NE(ErrorOf([&] { ReadCamerasFile(path); }).find("at least one camera"), std::string::npos);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace geoloc

namespace geoloc {
namespace {
// COLMAP's images.txt: comments, a pose line then a POINTS2D line, which is empty for an image without points.
TEST(PoseFiles, ColmapImagesFileWithEmptyPoints2dLines) {
  const std::string path = TempPath("images.txt");
  std::ofstream(path) << "# Image list with two lines of data per image:\n"
                      << "1 1 0 0 0 1 2 3 1 a.jpg\n\n"
                      << "2 0.7071067811865476 0.7071067811865476 0 0 -1 0 0 1 b.jpg\n"
                      << "10.5 20.5 -1 30 40 7\n"
                      << "3 1 0 0 0 0 0 5 2 sub/c.png\n\n";
  const std::vector<NamedPose> p = ReadColmapImagesFile(path);
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[0].name, "a.jpg");
  EXPECT_EQ(p[0].cam_from_world.translation, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(p[1].name, "b.jpg");
  EXPECT_NEAR(p[1].cam_from_world.rotation.x(), 0.7071067811865476, 1e-15);
  EXPECT_EQ(p[2].name, "sub/c.png");
  EXPECT_EQ(p[2].line, 6);
  std::ofstream(path) << "1 1 0 0 0 1 2\n";
  EXPECT_THROW(ReadColmapImagesFile(path), InputError);
  std::ofstream(path) << "1 2 0 0 0 1 2 3 1 a.jpg\n\n";
  EXPECT_THROW(ReadColmapImagesFile(path), InputError);  // not a unit quaternion
}

// A Strecha .camera file of a known camera: R (camera -> world) a rotation about z, centre c; the pose read must
// project a world point where K R^T (X - c) does.
TEST(PoseFiles, StrechaCameraFilesGiveTheirPoses) {
  namespace fs = std::filesystem;
  const fs::path dir = TempPath("strecha");
  fs::create_directories(dir);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.2, 0.1, 1).normalized()).toRotationMatrix();
  const Eigen::Vector3d c(-7.25, 3.5, 1.25);
  std::ofstream f(dir / "0001.jpg.camera");
  f.precision(17);
  f << "2759.48 0 1520.69\n0 2764.16 1006.81\n0 0 1\n0 0 0\n";
  for (int r = 0; r < 3; ++r) f << R(r, 0) << " " << R(r, 1) << " " << R(r, 2) << "\n";
  f << c.x() << " " << c.y() << " " << c.z() << "\n3072 2048\n";
  f.close();
  const std::vector<StrechaCamera> cams = ReadStrechaCameras(dir.string());
  ASSERT_EQ(cams.size(), 1u);
  EXPECT_EQ(cams[0].name, "0001.jpg");
  EXPECT_EQ(cams[0].camera.width, 3072);
  EXPECT_EQ(cams[0].camera.params, (std::vector<double>{2759.48, 2764.16, 1520.69, 1006.81}));
  const Eigen::Vector3d X(1, 2, 30);
  Eigen::Matrix3d K;
  K << 2759.48, 0, 1520.69, 0, 2764.16, 1006.81, 0, 0, 1;
  const Eigen::Vector3d x = K * R.transpose() * (X - c);
  const auto xy = cams[0].camera.Project(cams[0].cam_from_world * X);
  ASSERT_TRUE(xy.has_value());
  EXPECT_NEAR(xy->x(), x.x() / x.z(), 1e-6);
  EXPECT_NEAR(xy->y(), x.y() / x.z(), 1e-6);
  // A wrong number count and a non-rotation are refused, naming the file.
  std::ofstream(dir / "0002.jpg.camera") << "1 2 3\n";
  EXPECT_NE(ErrorOf([&] { ReadStrechaCameras(dir.string()); }).find("0002.jpg.camera"), std::string::npos);
  fs::remove(dir / "0002.jpg.camera");
  std::ofstream(dir / "0003.jpg.camera") << "1 0 1\n0 1 1\n0 0 1\n0 0 0\n2 0 0\n0 1 0\n0 0 1\n0 0 0\n10 10\n";
  EXPECT_NE(ErrorOf([&] { ReadStrechaCameras(dir.string()); }).find("rotation"), std::string::npos);
  fs::remove_all(dir);
}
}  // namespace
}  // namespace geoloc
