#pragma once
// Small 2D polygon helpers shared by the scene generator, the map evaluation and the renderers.
#include <Eigen/Core>
#include <utility>
#include <vector>

namespace geoloc {

// Even-odd rule; the ring is implicitly closed (last vertex connects to the first).
bool PointInPolygon(const std::vector<Eigen::Vector2d>& ring, const Eigen::Vector2d& p);

// How many of `segments` (each a -> b, half-open at b) the ray origin + t dir, t > 0, crosses; `skip`: an index
// left out (-1: none). Odd: the origin is inside a closed ring of them (the even-odd rule for unordered segments).
int RayCrossings(const Eigen::Vector2d& origin, const Eigen::Vector2d& dir, const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>>& segments,
                 int skip = -1);

// Distance from p to the segment a-b.
double DistanceToSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b);

}  // namespace geoloc
