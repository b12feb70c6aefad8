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
}  // namespace
}  // namespace geoloc
