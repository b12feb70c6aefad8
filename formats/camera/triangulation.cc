#include "formats/camera/triangulation.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace geoloc {

namespace {

double ReprojectionError(const TriangulationView& v, const Eigen::Vector3d& x) {
  const Eigen::Vector3d c = *v.cam_from_map * x;
  if (c.z() <= 1e-6) return 1e9;
  const auto q = v.camera->Project(c);
  return q ? (*q - v.xy).norm() : 1e9;
}

}  // namespace

std::optional<Eigen::Vector3d> TriangulateViews(std::vector<TriangulationView> views, int min_views, double min_angle_rad, double max_px) {
  std::vector<Eigen::Vector3d> centre, dir;
  const auto rays = [&]() -> bool {
    centre.clear();
    dir.clear();
    for (const TriangulationView& v : views) {
      const auto r = v.camera->RayFromImg(v.xy);
      if (!r) return false;
      const Rigid3d map_from_cam = v.cam_from_map->Inverse();
      centre.push_back(map_from_cam.translation);
      dir.push_back((map_from_cam.rotation * *r).normalized());
    }
    return true;
  };
  while (static_cast<int>(views.size()) >= std::max(2, min_views)) {
    if (!rays()) return std::nullopt;
    double max_angle = 0;
    for (size_t v = 1; v < views.size(); ++v) max_angle = std::max(max_angle, std::acos(std::clamp(dir[0].dot(dir[v]), -1.0, 1.0)));
    if (max_angle < min_angle_rad) return std::nullopt;
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (size_t v = 0; v < views.size(); ++v) {
      const Eigen::Matrix3d p = Eigen::Matrix3d::Identity() - dir[v] * dir[v].transpose();
      a += p;
      b += p * centre[v];
    }
    Eigen::Vector3d x = a.ldlt().solve(b);
    if (!x.allFinite()) return std::nullopt;
    // Gauss-Newton on the reprojection errors (numeric Jacobian, steps of 0.1 mm per metre of depth).
    for (int it = 0; it < 5; ++it) {
      Eigen::Matrix3d jtj = Eigen::Matrix3d::Zero();
      Eigen::Vector3d jtr = Eigen::Vector3d::Zero();
      bool ok = true;
      for (const TriangulationView& v : views) {
        const Eigen::Vector3d c = *v.cam_from_map * x;
        const auto q = c.z() > 1e-6 ? v.camera->Project(c) : std::nullopt;
        if (!q) {
          ok = false;
          break;
        }
        const double h = 1e-4 * std::max(1.0, c.z());
        Eigen::Matrix<double, 2, 3> j;
        for (int d = 0; d < 3; ++d) {
          Eigen::Vector3d xd = x;
          xd[d] += h;
          const auto qd = v.camera->Project(*v.cam_from_map * xd);
          if (!qd) {
            ok = false;
            break;
          }
          j.col(d) = (*qd - *q) / h;
        }
        if (!ok) break;
        const Eigen::Vector2d r = *q - v.xy;
        jtj += j.transpose() * j;
        jtr += j.transpose() * r;
      }
      if (!ok) return std::nullopt;
      const Eigen::Vector3d step = jtj.ldlt().solve(-jtr);
      if (!step.allFinite()) return std::nullopt;
      x += step;
      if (step.norm() < 1e-6) break;
    }
    // Every view within max_px: done. Else drop the worst of the other views, unless the own view is the worst.
    std::vector<double> errors;
    for (const TriangulationView& v : views) errors.push_back(ReprojectionError(v, x));
    if (*std::max_element(errors.begin(), errors.end()) <= max_px) return x;
    const size_t worst = static_cast<size_t>(std::max_element(errors.begin() + 1, errors.end()) - errors.begin());
    if (errors[0] > max_px && errors[0] >= errors[worst]) return std::nullopt;
    views.erase(views.begin() + static_cast<std::ptrdiff_t>(worst));
  }
  return std::nullopt;
}

}  // namespace geoloc
