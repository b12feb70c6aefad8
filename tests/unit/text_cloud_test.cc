#include <gtest/gtest.h>

#include <sstream>

#include "formats/core/error.h"
#include "formats/pointcloud/text_cloud.h"

namespace geoloc {
namespace {

TEST(TextCloudTest, XyzWithHeaderColumnSpecAndPtsCount) {
  std::istringstream xyz("X Y Z R G B Intensity\n593139.1234 5763197.5678 12.25 10 20 30 700\n1,2,3,4,5,6,7\n");
  TextCloudOptions o;
  o.columns = "x,y,z,-,-,-,intensity";
  const PointCloud c = ReadTextCloud(xyz, "a.xyz", false, o);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.xyz[0], Eigen::Vector3d(593139.1234, 5763197.5678, 12.25));  // double precision kept
  EXPECT_EQ(c.intensity[1], 7);
  std::istringstream pts("3\n0 0 0\n1 1 1\n");
  EXPECT_THROW(ReadTextCloud(pts, "b.pts", true, TextCloudOptions()), InputError);  // 3 declared, 2 present
  std::istringstream bad("0 0 0\n1 x 1\n");
  try {
    ReadTextCloud(bad, "c.xyz", false, TextCloudOptions());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("c.xyz:2"), std::string::npos) << e.what();
  }
  o.columns = "x,y";
  std::istringstream any("1 2 3\n");
  EXPECT_THROW(ReadTextCloud(any, "d.xyz", false, o), InputError);
}

TEST(TextCloudTest, PcdAsciiBinaryAndCompressed) {
  std::istringstream ascii(
      "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\n"
      "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 40\nnan nan nan 0\n");
  const PointCloud a = ReadPcd(ascii, "a.pcd");
  ASSERT_EQ(a.size(), 1u);  // the NaN point of an organized cloud is dropped
  EXPECT_EQ(a.xyz[0], Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(a.intensity[0], 40);
  std::string bin = "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n";
  const double xyz[3] = {593139.1234, 5763197.5678, 1.5};
  bin.append(reinterpret_cast<const char*>(xyz), 24);
  std::istringstream b(bin);
  EXPECT_EQ(ReadPcd(b, "b.pcd").xyz[0], Eigen::Vector3d(593139.1234, 5763197.5678, 1.5));
  std::istringstream truncated(bin.substr(0, bin.size() - 5));
  EXPECT_THROW(ReadPcd(truncated, "t.pcd"), InputError);
  std::istringstream compressed("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary_compressed\n");
  try {
    ReadPcd(compressed, "c.pcd");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("compressed PCD is not supported"), std::string::npos);
  }
  std::istringstream junk("hello world\n");
  EXPECT_THROW(ReadPcd(junk, "j.pcd"), InputError);
}

}  // namespace
}  // namespace geoloc
