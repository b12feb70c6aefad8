// The 2D polygon helpers against hand-checked answers.
#include <gtest/gtest.h>

#include <cmath>

#include "formats/geometry/polygon2.h"

namespace geoloc {
namespace {

TEST(Polygon2, PointInPolygonAndDistanceToSegment) {
  const std::vector<Eigen::Vector2d> square = {{0, 0}, {4, 0}, {4, 4}, {0, 4}};
  EXPECT_TRUE(PointInPolygon(square, {1, 1}));
  EXPECT_FALSE(PointInPolygon(square, {5, 1}));
  EXPECT_FALSE(PointInPolygon({{0, 0}, {1, 1}}, {0.5, 0.5}));  // not a polygon
  EXPECT_DOUBLE_EQ(DistanceToSegment({2, 3}, {0, 0}, {4, 0}), 3.0);
  EXPECT_DOUBLE_EQ(DistanceToSegment({7, 4}, {0, 0}, {4, 0}), 5.0);  // beyond the end: to the end point
}

TEST(Polygon2, RayCrossingsCountTheSegmentsAhead) {
  // A closed square as unordered segments, and one lone wall beside it.
  const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> segs = {
      {{0, 0}, {4, 0}}, {{4, 0}, {4, 4}}, {{4, 4}, {0, 4}}, {{0, 4}, {0, 0}}, {{6, -1}, {6, 5}}};
  EXPECT_EQ(RayCrossings({2, 1}, {1, 0}, segs), 2);   // out of the square, then the lone wall
  EXPECT_EQ(RayCrossings({2, 1}, {-1, 0}, segs), 1);  // inside: odd
  EXPECT_EQ(RayCrossings({5, 1}, {1, 0}, segs), 1);   // between the square and the wall
  EXPECT_EQ(RayCrossings({5, 1}, {-1, 0}, segs), 2);  // through the square: even, outside it
  EXPECT_EQ(RayCrossings({2, 1}, {1, 0}, segs, 4), 1);  // the lone wall skipped
  EXPECT_EQ(RayCrossings({2, 1}, {0, 0}, segs), 0);   // no direction, no crossing
  // A ray through a shared vertex counts it once (segments are half-open at b).
  EXPECT_EQ(RayCrossings({2, 2}, Eigen::Vector2d(1, 1).normalized(), segs), 1);
}

}  // namespace
}  // namespace geoloc
