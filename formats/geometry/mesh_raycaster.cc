#include "formats/geometry/mesh_raycaster.h"

#include <embree3/rtcore.h>

#include "formats/geometry/embree_ray.h"

#include <cmath>
#include <limits>
#include <string>

#include "formats/core/error.h"

namespace geoloc {

Eigen::Vector3d TriangleMesh::Normal(size_t i) const {
  const Eigen::Vector3i& t = triangles[i];
  const Eigen::Vector3d& a = vertices[static_cast<size_t>(t[0])];
  return (vertices[static_cast<size_t>(t[1])] - a).cross(vertices[static_cast<size_t>(t[2])] - a).normalized();
}

struct MeshRaycaster::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

MeshRaycaster::MeshRaycaster(TriangleMesh mesh) : mesh_(std::move(mesh)), impl_(new Impl) {
  if (mesh_.Empty()) throw InputError("mesh", "triangles", "0", "cannot ray cast against an empty mesh");
  for (size_t i = 0; i < mesh_.vertices.size(); ++i) {
    if (!mesh_.vertices[i].allFinite()) {
      throw InputError("mesh", "vertex " + std::to_string(i), "non-finite", "expected finite coordinates");
    }
  }
  const int n = static_cast<int>(mesh_.vertices.size());
  for (size_t i = 0; i < mesh_.triangles.size(); ++i) {
    const Eigen::Vector3i& t = mesh_.triangles[i];
    if (t.minCoeff() < 0 || t.maxCoeff() >= n) {
      throw InputError("mesh", "triangle " + std::to_string(i), "index out of range",
                       "expected vertex indices in [0, " + std::to_string(n) + ")");
    }
  }
  impl_->device = rtcNewDevice("threads=1");
  if (!impl_->device) throw InternalError("Embree: rtcNewDevice failed");
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                         3 * sizeof(float), mesh_.vertices.size()));
  for (size_t i = 0; i < mesh_.vertices.size(); ++i) {
    for (int k = 0; k < 3; ++k) vb[3 * i + static_cast<size_t>(k)] = static_cast<float>(mesh_.vertices[i][k]);
  }
  auto* ib = static_cast<unsigned*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                            3 * sizeof(unsigned), mesh_.triangles.size()));
  for (size_t i = 0; i < mesh_.triangles.size(); ++i) {
    for (int k = 0; k < 3; ++k) ib[3 * i + static_cast<size_t>(k)] = static_cast<unsigned>(mesh_.triangles[i][k]);
  }
  rtcCommitGeometry(geom);
  rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(impl_->scene);
}

MeshRaycaster::~MeshRaycaster() = default;

std::optional<RayHit> MeshRaycaster::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                               double max_m, double min_m) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh = internal::MakeRayHit(origin, direction, min_m, max_m);
  rtcIntersect1(impl_->scene, &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return std::nullopt;
  RayHit hit;
  hit.triangle = rh.hit.primID;
  hit.normal = mesh_.Normal(hit.triangle);
  // Refine the distance in double against the triangle's plane.
  const Eigen::Vector3d& a = mesh_.vertices[static_cast<size_t>(mesh_.triangles[hit.triangle][0])];
  const double denom = hit.normal.dot(direction);
  hit.distance_m = std::abs(denom) > 1e-12 ? hit.normal.dot(a - origin) / denom : static_cast<double>(rh.ray.tfar);
  if (!(hit.distance_m > 0)) hit.distance_m = static_cast<double>(rh.ray.tfar);
  hit.point = origin + hit.distance_m * direction;
  return hit;
}

bool MeshRaycaster::Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double max_m,
                             double min_m) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray;
  ray.org_x = static_cast<float>(origin.x());
  ray.org_y = static_cast<float>(origin.y());
  ray.org_z = static_cast<float>(origin.z());
  ray.dir_x = static_cast<float>(direction.x());
  ray.dir_y = static_cast<float>(direction.y());
  ray.dir_z = static_cast<float>(direction.z());
  ray.tnear = static_cast<float>(min_m);
  ray.tfar = static_cast<float>(max_m);
  ray.mask = 0xFFFFFFFFu;
  ray.flags = 0;
  ray.time = 0;
  rtcOccluded1(impl_->scene, &context, &ray);
  return ray.tfar < 0;  // Embree sets tfar = -inf on a hit
}

}  // namespace geoloc
