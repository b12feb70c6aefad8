#include "tools/synth/scene.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "formats/core/error.h"
#include "formats/geometry/polygon2.h"

namespace geoloc::synth {

const char* SurfaceKindName(SurfaceKind kind) {
  switch (kind) {
    case SurfaceKind::kGround: return "ground";
    case SurfaceKind::kWall: return "wall";
    case SurfaceKind::kRoof: return "roof";
  }
  return "?";
}


bool SceneGeometry::InsideBuilding(const Eigen::Vector2d& xy, double margin_m) const {
  for (const RoofTruth& r : roofs) {
    if (PointInPolygon(r.outline, xy)) return true;
    for (size_t i = 0; i < r.outline.size(); ++i) {
      if (DistanceToSegment(xy, r.outline[i], r.outline[(i + 1) % r.outline.size()]) < margin_m) return true;
    }
  }
  return false;
}

void FinishScene(double margin_m, SceneGeometry* s) {
  GEOLOC_CHECK(s->triangle_kind.size() == s->mesh.triangles.size(), "one kind per triangle");
  GEOLOC_CHECK(s->triangle_surface.size() == s->mesh.triangles.size(), "one surface per triangle");
  if (s->walls.empty()) throw InputError(s->source, "walls", "0", "a scene needs at least one wall");

  // Ground: one plane, two triangles over the extent grown by the margin.
  const Eigen::Vector2d lo = s->building_extent.min() - Eigen::Vector2d::Constant(margin_m);
  const Eigen::Vector2d hi = s->building_extent.max() + Eigen::Vector2d::Constant(margin_m);
  const int base = static_cast<int>(s->mesh.vertices.size());
  for (const Eigen::Vector2d& c : {lo, Eigen::Vector2d(hi.x(), lo.y()), hi, Eigen::Vector2d(lo.x(), hi.y())}) {
    s->mesh.vertices.emplace_back(c.x(), c.y(), s->GroundZ(c.x(), c.y()));
  }
  s->mesh.triangles.emplace_back(base, base + 1, base + 2);
  s->mesh.triangles.emplace_back(base, base + 2, base + 3);
  for (int i = 0; i < 2; ++i) {
    s->triangle_kind.push_back(SurfaceKind::kGround);
    s->triangle_surface.push_back(-1);
  }

  // Height levels: distinct wall-top heights (to 1 mm).
  std::map<long long, HeightLevel> levels;
  for (const WallTruth& w : s->walls) {
    const long long key = std::llround(w.z_top * 1000.0);
    HeightLevel& l = levels[key];
    l.z = static_cast<double>(key) / 1000.0;
    l.num_walls++;
    l.wall_area += w.Area();
  }
  s->levels.clear();
  for (const auto& [key, level] : levels) s->levels.push_back(level);

  // Corners: top endpoints shared by two non-parallel walls of the same building.
  struct End {
    Eigen::Vector3d p;
    Eigen::Vector2d normal;
    int building;
  };
  std::map<std::tuple<long long, long long, long long>, std::vector<End>> ends;
  for (const WallTruth& w : s->walls) {
    for (const Eigen::Vector2d& e : {w.a, w.b}) {
      const auto key = std::make_tuple(std::llround(e.x() * 1000), std::llround(e.y() * 1000), std::llround(w.z_top * 1000));
      ends[key].push_back(End{Eigen::Vector3d(e.x(), e.y(), w.z_top), w.normal, w.building});
    }
  }
  s->corners.clear();
  for (const auto& [key, list] : ends) {
    bool corner = false;
    for (size_t i = 0; i < list.size() && !corner; ++i)
      for (size_t j = i + 1; j < list.size() && !corner; ++j)
        corner = std::abs(list[i].normal.dot(list[j].normal)) < 0.99;
    if (corner) s->corners.push_back(CornerTruth{list[0].p, list[0].building});
  }
}

}  // namespace geoloc::synth
