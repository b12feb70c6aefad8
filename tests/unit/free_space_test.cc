// Scanner free space: what the stations saw empty, known answers on a wall with a hole-free and an unseen part.
#include "mapping/image_mapping/free_space.h"

#include <gtest/gtest.h>

#include "formats/core/error.h"

namespace geoloc {
namespace {

// A station at the origin scanning a wall x = 10 (y, z in [-5, 5]) at 0.2 deg steps.
void ScanWall(std::vector<Eigen::Vector3d>* points, std::vector<int>* ids) {
  for (double az = -25; az <= 25; az += 0.2)
    for (double el = -25; el <= 25; el += 0.2) {
      const double a = az * 3.14159265358979323846 / 180, e = el * 3.14159265358979323846 / 180;
      const Eigen::Vector3d d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
      points->push_back(d * (10.0 / d.x()));
      ids->push_back(7);
    }
}

TEST(ScannerFreeSpace, SpaceBetweenStationAndWallIsFreeAndBehindItIsNot) {
  std::vector<Eigen::Vector3d> p;
  std::vector<int> ids;
  ScanWall(&p, &ids);
  const ScannerFreeSpace fs({{7, Eigen::Vector3d::Zero()}}, p, ids);
  EXPECT_EQ(fs.points_used(), p.size());
  EXPECT_TRUE(fs.IsObservedFree({5, 0.5, 0.2}));
  EXPECT_TRUE(fs.IsObservedFree({9.5, -2, 1}));
  EXPECT_FALSE(fs.IsObservedFree({11, 0, 0}));   // behind the wall
  EXPECT_FALSE(fs.IsObservedFree({0, 0, 5}));    // above the elevation band the station scanned
  // Inside the band, a direction without return is a beam that went out of range: free up to the longest return.
  EXPECT_TRUE(fs.IsObservedFree({-5, 0, 0}));
  EXPECT_FALSE(fs.IsObservedFree({-50, 0, 0}));
  // A camera at (2, 0, 0) looking along +x meets the wall at depth 8: the space in front was seen empty.
  EXPECT_TRUE(fs.RayFreeUpTo({2, 0, 0}, {1, 0, 0}, 8.0));
  // Had the ray met something at depth 12 (behind the wall), the samples behind the wall were never seen empty.
  EXPECT_FALSE(fs.RayFreeUpTo({2, 0, 0}, {1, 0, 0}, 12.0));
}

TEST(ScannerFreeSpace, RefusesCloudsWithoutKnownStations) {
  std::vector<Eigen::Vector3d> p;
  std::vector<int> ids;
  ScanWall(&p, &ids);
  EXPECT_THROW(ScannerFreeSpace({{3, Eigen::Vector3d::Zero()}}, p, ids), InputError);
  EXPECT_THROW(ScannerFreeSpace({}, p, ids), InputError);
}

}  // namespace
}  // namespace geoloc
