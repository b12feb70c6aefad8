#include "formats/geometry/polygon2.h"

#include <algorithm>
#include <cmath>

namespace geoloc {

bool PointInPolygon(const std::vector<Eigen::Vector2d>& poly, const Eigen::Vector2d& p) {
  bool inside = false;
  if (poly.size() < 3) return false;
  for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    if ((poly[i].y() > p.y()) != (poly[j].y() > p.y()) &&
        p.x() < (poly[j].x() - poly[i].x()) * (p.y() - poly[i].y()) / (poly[j].y() - poly[i].y()) + poly[i].x()) {
      inside = !inside;
    }
  }
  return inside;
}

int RayCrossings(const Eigen::Vector2d& origin, const Eigen::Vector2d& dir, const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>>& segments,
                 int skip) {
  const auto cross = [](const Eigen::Vector2d& p, const Eigen::Vector2d& q) { return p.x() * q.y() - p.y() * q.x(); };
  int crossings = 0;
  for (size_t i = 0; i < segments.size(); ++i) {
    if (static_cast<int>(i) == skip) continue;
    const Eigen::Vector2d e = segments[i].second - segments[i].first;
    const double den = cross(dir, e);
    if (std::abs(den) < 1e-12) continue;
    const Eigen::Vector2d w = segments[i].first - origin;
    const double t = cross(w, e) / den, u = cross(w, dir) / den;  // origin + t dir = a + u (b - a)
    if (t > 0 && u >= 0 && u < 1) ++crossings;
  }
  return crossings;
}

double DistanceToSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / std::max(ab.squaredNorm(), 1e-300), 0.0, 1.0);
  return (a + t * ab - p).norm();
}

}  // namespace geoloc
