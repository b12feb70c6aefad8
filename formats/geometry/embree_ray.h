#pragma once
// Private to the raycast library (not installed): one Embree ray, set up the same way for meshes and points.
#include <embree3/rtcore.h>

#include <Eigen/Core>
#include <limits>

namespace geoloc::internal {

// A ray from `origin` along the unit `direction` over (min_m, max_m) (max_m >= 3e38: unbounded), no hit yet.
inline RTCRayHit MakeRayHit(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double min_m, double max_m) {
  RTCRayHit rh;
  rh.ray.org_x = static_cast<float>(origin.x());
  rh.ray.org_y = static_cast<float>(origin.y());
  rh.ray.org_z = static_cast<float>(origin.z());
  rh.ray.dir_x = static_cast<float>(direction.x());
  rh.ray.dir_y = static_cast<float>(direction.y());
  rh.ray.dir_z = static_cast<float>(direction.z());
  rh.ray.tnear = static_cast<float>(min_m);
  rh.ray.tfar = max_m >= 3e38 ? std::numeric_limits<float>::infinity() : static_cast<float>(max_m);
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.flags = 0;
  rh.ray.time = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  return rh;
}

}  // namespace geoloc::internal
