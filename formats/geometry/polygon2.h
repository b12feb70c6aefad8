#pragma once
// Small 2D polygon helpers shared by the scene generator, the map evaluation and the renderers.
#include <Eigen/Core>
#include <vector>

namespace geoloc {

// Even-odd rule; the ring is implicitly closed (last vertex connects to the first).
bool PointInPolygon(const std::vector<Eigen::Vector2d>& ring, const Eigen::Vector2d& p);

// Distance from p to the segment a-b.
double DistanceToSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b);

}  // namespace geoloc
