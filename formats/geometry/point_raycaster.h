#pragma once
// Ray casting into a point cloud (laser scans), for giving image keypoints a 3D position (seed 001, sec. 2.1).
// Every point becomes a ray-facing disc in an Embree BVH (RTC_GEOMETRY_TYPE_DISC_POINT) whose radius follows the
// local point spacing, so that the discs of a surface overlap and hide what lies behind it. A disc hit is only
// where the ray meets the surface to about one radius; the hit is then refined in double precision against the
// plane fitted (PCA) to the cloud points around it, which also gives the surface normal (for grazing-angle tests)
// and the plane's RMS (for flatness tests).
#include <Eigen/Core>
#include <memory>
#include <optional>
#include <vector>

namespace geoloc {

struct PointRaycasterOptions {
  double spacing_cell_m = 0.5;     // cell of the density grid that estimates the local point spacing, metres
  double radius_scale = 1.0;       // disc radius = radius_scale * local spacing
  double min_radius_m = 0.005;     // clamp of the disc radius, metres
  double max_radius_m = 0.25;
  double support_radius_scale = 3.0;  // neighbours within support_radius_scale * disc radius fit the local plane
  double max_planarity_ratio = 0.3;  // smallest / middle eigenvalue of the support's covariance, at most
  int min_support_points = 5;      // fewer neighbours: the hit is reported without refinement (refined = false)
  void Check() const;              // throws InputError naming the bad field
};

struct PointRayHit {
  double distance_m = 0;           // along the unit direction, to the refined point when refined
  Eigen::Vector3d point;           // metres
  Eigen::Vector3d normal;          // unit normal of the local plane, oriented towards the ray origin
  double plane_rms_m = 0;          // RMS distance of the support points to the local plane
  int support_points = 0;
  double lateral_m = 0;            // distance from the ray to the hit disc's centre (a real cloud point), metres
  // The support points within 1.5 disc radii of the ray: their median depth along it and its spread (median
  // absolute deviation), for surfaces that are not planes (vegetation, rubble). depth_support = 0: none.
  int depth_support = 0;
  double depth_median_m = 0, depth_mad_m = 0;
  bool refined = false;            // false: `point` is the disc hit, `normal` the negated ray direction
  std::uint32_t point_index = 0;   // the cloud point whose disc was hit
};

class PointRaycaster {
 public:
  // Builds the density grid and the BVH. Throws InputError for an empty cloud or non-finite coordinates.
  explicit PointRaycaster(std::vector<Eigen::Vector3d> points, const PointRaycasterOptions& options = {});
  ~PointRaycaster();
  PointRaycaster(const PointRaycaster&) = delete;
  PointRaycaster& operator=(const PointRaycaster&) = delete;

  // The first surface along the ray (unit direction) within (min_m, max_m). Thread-safe.
  std::optional<PointRayHit> Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                       double max_m = 1e9, double min_m = 1e-3) const;
  // The same in two steps: the first disc along the ray (point, distance, lateral offset; refined = false), then
  // the local-plane refinement that Intersect applies to it. Thread-safe.
  std::optional<PointRayHit> IntersectDisc(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                           double max_m = 1e9, double min_m = 1e-3) const;
  void Refine(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double max_m, double min_m, PointRayHit* hit) const;

  size_t size() const { return points_.size(); }
  double radius(size_t i) const { return radii_[i]; }
  const std::vector<Eigen::Vector3d>& points() const { return points_; }

 private:
  struct Impl;
  PointRaycasterOptions options_;
  std::vector<Eigen::Vector3d> points_;
  std::vector<float> radii_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace geoloc
