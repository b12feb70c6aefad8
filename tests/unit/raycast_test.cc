#include <gtest/gtest.h>

#include "formats/core/error.h"
#include "formats/geometry/mesh_raycaster.h"

namespace geoloc {
namespace {

// A floor at z = 0 and a wall x = 5 facing +x, far from the origin to exercise the double refinement.
TriangleMesh Scene(const Eigen::Vector3d& shift) {
  TriangleMesh m;
  m.vertices = {{-10, -10, 0}, {10, -10, 0}, {10, 10, 0}, {-10, 10, 0}, {5, -10, 0}, {5, 10, 0}, {5, 10, 10}, {5, -10, 10}};
  for (Eigen::Vector3d& v : m.vertices) v += shift;
  m.triangles = {{0, 1, 2}, {0, 2, 3}, {4, 5, 6}, {4, 6, 7}};
  return m;
}

TEST(RaycastTest, HitsAreExactAndNormalsFaceTheFront) {
  const Eigen::Vector3d shift(300, -200, 50);
  const MeshRaycaster rc(Scene(shift));
  const Eigen::Vector3d origin = shift + Eigen::Vector3d(0.1, 0.2, 3.0);
  const auto down = rc.Intersect(origin, Eigen::Vector3d(0, 0, -1));
  ASSERT_TRUE(down.has_value());
  EXPECT_NEAR(down->distance_m, 3.0, 1e-12);
  EXPECT_LT((down->point - (shift + Eigen::Vector3d(0.1, 0.2, 0))).norm(), 1e-12);
  EXPECT_NEAR(down->normal.z(), 1.0, 1e-15);
  EXPECT_LT(down->triangle, 2u);
  const Eigen::Vector3d dir = Eigen::Vector3d(1, 0.3, 0.1).normalized();
  const auto wall = rc.Intersect(origin, dir);
  ASSERT_TRUE(wall.has_value());
  EXPECT_GE(wall->triangle, 2u);
  EXPECT_NEAR(wall->point.x(), shift.x() + 5.0, 1e-10);
  EXPECT_NEAR(wall->normal.x(), 1.0, 1e-15);  // wound to face +x: hit from behind, the normal is not flipped
  EXPECT_FALSE(rc.Intersect(origin, Eigen::Vector3d(0, 0, 1)).has_value());
  EXPECT_FALSE(rc.Intersect(origin, dir, 2.0).has_value());  // beyond max range
}

TEST(RaycastTest, Occlusion) {
  const MeshRaycaster rc(Scene(Eigen::Vector3d::Zero()));
  EXPECT_TRUE(rc.Occluded(Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 0, 0), 100));
  EXPECT_FALSE(rc.Occluded(Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 0, 0), 4.9));
  EXPECT_FALSE(rc.Occluded(Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(-1, 0, 0), 100));
}

TEST(RaycastTest, BadMeshesAreInputErrors) {
  EXPECT_THROW({ const MeshRaycaster rc{TriangleMesh()}; }, InputError);
  TriangleMesh bad_index = Scene(Eigen::Vector3d::Zero());
  bad_index.triangles.push_back({0, 1, 99});
  EXPECT_THROW({ const MeshRaycaster rc{bad_index}; }, InputError);
  TriangleMesh nan_vertex = Scene(Eigen::Vector3d::Zero());
  nan_vertex.vertices[0].x() = NAN;
  EXPECT_THROW({ const MeshRaycaster rc{nan_vertex}; }, InputError);
}

}  // namespace
}  // namespace geoloc
