#pragma once
// Multi-view triangulation of one scene point from posed, calibrated views: the prior images of a keypoint map
// (mapping/image_mapping) and the localized photos a refused drone photo is registered from
// (localization/overhead/neighbour_registration).
#include <Eigen/Core>
#include <optional>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/geometry/rigid3.h"

namespace geoloc {

// One observation of a point for TriangulateViews: a camera, its pose, the keypoint position (px).
struct TriangulationView {
  const Camera* camera;
  const Rigid3d* cam_from_map;
  Eigen::Vector2d xy;
};

// The point seen in views[0] (the keypoint's own image) and the others: midpoint of the rays, then Gauss-Newton on
// the reprojection errors; while a view's error exceeds max_px the worst of the others is dropped. Nothing (nullopt)
// when fewer than min_views remain, no other ray is min_angle_rad away from views[0]'s, views[0] itself does not fit,
// or a view sees the point behind it.
std::optional<Eigen::Vector3d> TriangulateViews(std::vector<TriangulationView> views, int min_views, double min_angle_rad, double max_px);

}  // namespace geoloc
