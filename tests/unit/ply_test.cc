#include <gtest/gtest.h>

#include <sstream>

#include "formats/core/error.h"
#include "formats/pointcloud/ply.h"

namespace geoloc {
namespace {

TEST(PlyTest, BinaryRoundTrip) {
  PointCloud c;
  for (int i = 0; i < 100; ++i) {
    c.xyz.emplace_back(593139.123456789 + i, 5763197.0 - i, 0.001 * i);
    c.intensity.push_back(static_cast<std::uint16_t>(i * 600));
    c.classification.push_back(static_cast<std::uint8_t>(i % 7));
    c.user_data.push_back(static_cast<std::uint8_t>(i % 3));
  }
  std::stringstream ss;
  WritePly(ss, c, "test cloud");
  const PointCloud r = ReadPly(ss, "mem.ply");
  ASSERT_EQ(r.size(), 100u);
  for (size_t i = 0; i < 100; ++i) {
    EXPECT_EQ(r.xyz[i], c.xyz[i]);  // doubles are kept exactly
    EXPECT_EQ(r.intensity[i], c.intensity[i]);
    EXPECT_EQ(r.classification[i], c.classification[i]);
    EXPECT_EQ(r.user_data[i], c.user_data[i]);
  }
  EXPECT_TRUE(r.point_source_id.empty());
}

TEST(PlyTest, AsciiAndBigEndianAndOtherElements) {
  std::istringstream ascii(
      "ply\nformat ascii 1.0\ncomment from CloudCompare\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nproperty uchar red\nproperty float scalar_intensity\nelement face 0\n"
      "property list uchar int vertex_indices\nend_header\n1.5 2.5 3.5 255 100\n-1 -2 -3 0 7\n");
  const PointCloud a = ReadPly(ascii, "a.ply");
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a.xyz[1], Eigen::Vector3d(-1, -2, -3));
  EXPECT_EQ(a.intensity[0], 100);
  std::string be = "ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty int x\nproperty int y\nproperty int z\nend_header\n";
  for (int v : {1, 2, 3}) {
    const char b[4] = {0, 0, 0, static_cast<char>(v)};
    be.append(b, 4);
  }
  std::istringstream big(be);
  EXPECT_EQ(ReadPly(big, "b.ply").xyz[0], Eigen::Vector3d(1, 2, 3));
}

TEST(PlyTest, BadFilesNameTheProblem) {
  auto error_of = [](const std::string& text) {
    std::istringstream in(text);
    try {
      ReadPly(in, "bad.ply");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of("LASF").find("not a PLY file"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty double x\n").find("before end_header"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n").find("expected x, y and z"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nend_header\n" + std::string(30, '\0')).find("truncated"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 nan 3\n").find("non-finite"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 2.0\nend_header\n").find("format"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n").find("property type"), std::string::npos);
}

}  // namespace
}  // namespace geoloc
