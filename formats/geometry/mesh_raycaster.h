#pragma once
// Ray casting against a triangle mesh through Embree (BVH, single rays). Geometry is handed to Embree in float;
// every hit is then refined in double against the hit triangle's plane, so hit points are exact to ~1e-9 m in a
// local frame of a few km.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

namespace geoloc {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;        // metres
  std::vector<Eigen::Vector3i> triangles;       // vertex indices, counter-clockwise seen from the front
  bool Empty() const { return triangles.empty(); }
  // Unit normal of triangle i (front side: counter-clockwise vertices).
  Eigen::Vector3d Normal(size_t i) const;
};

struct RayHit {
  double distance_m = 0;       // along the unit direction
  Eigen::Vector3d point;       // origin + distance * direction, refined in double
  std::uint32_t triangle = 0;  // index into TriangleMesh::triangles
  Eigen::Vector3d normal;      // unit geometric normal of the triangle (front side, not flipped to the ray)
};

class MeshRaycaster {
 public:
  // Builds the BVH. Throws InputError for an empty mesh, out-of-range indices or non-finite vertices.
  explicit MeshRaycaster(TriangleMesh mesh);
  ~MeshRaycaster();
  MeshRaycaster(const MeshRaycaster&) = delete;
  MeshRaycaster& operator=(const MeshRaycaster&) = delete;

  // The first surface along the ray from `origin` in unit direction `direction`, within (min_m, max_m).
  // Thread-safe: may be called concurrently.
  std::optional<RayHit> Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                  double max_m = 1e9, double min_m = 1e-6) const;
  // True if any surface lies between origin and origin + max_m * direction (shadow rays).
  bool Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double max_m,
                double min_m = 1e-6) const;

  const TriangleMesh& mesh() const { return mesh_; }

 private:
  struct Impl;
  TriangleMesh mesh_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace geoloc
