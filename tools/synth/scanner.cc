#include "tools/synth/scanner.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "formats/core/error.h"
#include "formats/geometry/polygon2.h"
#include "tools/synth/rng.h"

namespace geoloc::synth {

bool ScannerOptions::Check() const {
  auto bad = [](const char* field, double v, const char* expected) {
    throw InputError("scanner options", field, FormatValue(v), expected);
  };
  if (num_stations < 0 || num_stations > 1000) bad("num_stations", num_stations, "expected 0-1000");
  if (!(height_m > 0 && height_m < 10)) bad("height_m", height_m, "expected 0-10 m");
  if (!(horizontal_step_deg >= 0.01 && horizontal_step_deg <= 10)) bad("horizontal_step_deg", horizontal_step_deg, "expected 0.01-10 deg");
  if (!(vertical_step_deg >= 0.01 && vertical_step_deg <= 10)) bad("vertical_step_deg", vertical_step_deg, "expected 0.01-10 deg");
  if (!(min_elevation_deg >= -90 && min_elevation_deg < max_elevation_deg && max_elevation_deg <= 90)) bad("min/max_elevation_deg", min_elevation_deg, "expected -90 <= min < max <= 90");
  if (!(min_range_m >= 0 && min_range_m < max_range_m)) bad("min_range_m", min_range_m, "expected 0 <= min_range < max_range");
  if (!(range_noise_m >= 0 && range_noise_m < 1)) bad("range_noise_m", range_noise_m, "expected 0-1 m");
  if (!(dropout >= 0 && dropout < 1)) bad("dropout", dropout, "expected 0 <= dropout < 1");
  return true;
}

std::vector<Eigen::Vector3d> ChooseStations(const SceneGeometry& scene, const ScannerOptions& o, std::uint64_t seed) {
  o.Check();
  Rng rng(seed, "scanner-stations");
  std::vector<Eigen::Vector3d> stations;
  const Eigen::Vector2d lo = scene.building_extent.min() - Eigen::Vector2d::Constant(10);
  const Eigen::Vector2d hi = scene.building_extent.max() + Eigen::Vector2d::Constant(10);
  const double min_separation = 8.0;
  for (int tries = 0; static_cast<int>(stations.size()) < o.num_stations && tries < 100000; ++tries) {
    const Eigen::Vector2d xy(rng.Uniform(lo.x(), hi.x()), rng.Uniform(lo.y(), hi.y()));
    if (scene.InsideBuilding(xy, o.min_building_distance_m)) continue;
    // Close enough to a wall to see it well.
    double nearest = 1e9;
    for (const WallTruth& w : scene.walls) {
      nearest = std::min(nearest, DistanceToSegment(xy, w.a, w.b));
    }
    if (nearest > 0.4 * o.max_range_m) continue;
    bool far = true;
    for (const Eigen::Vector3d& s : stations) far = far && (s.head<2>() - xy).norm() >= min_separation;
    if (!far) continue;
    stations.emplace_back(xy.x(), xy.y(), scene.GroundZ(xy.x(), xy.y()) + o.height_m);
  }
  if (static_cast<int>(stations.size()) < o.num_stations) {
    throw InputError("scanner", "num_stations", std::to_string(o.num_stations),
                     "only " + std::to_string(stations.size()) + " free station positions found around the buildings");
  }
  return stations;
}

ScanStation SimulateScan(const MeshRaycaster& raycaster, const SceneGeometry& scene, int id,
                         const Eigen::Vector3d& position, const ScannerOptions& o, std::uint64_t seed) {
  o.Check();
  Rng rng(seed, "scanner-" + std::to_string(id));
  ScanStation st;
  st.id = id;
  st.position = position;
  const double deg = 3.14159265358979323846 / 180.0;
  const int nh = static_cast<int>(std::lround(360.0 / o.horizontal_step_deg));
  const int nv = static_cast<int>(std::floor((o.max_elevation_deg - o.min_elevation_deg) / o.vertical_step_deg)) + 1;
  st.points.reserve(static_cast<size_t>(nh) * static_cast<size_t>(nv) / 3);
  for (int ih = 0; ih < nh; ++ih) {
    const double az = ih * o.horizontal_step_deg * deg;
    for (int iv = 0; iv < nv; ++iv) {
      const double el_deg = o.min_elevation_deg + iv * o.vertical_step_deg;
      const double el = el_deg * deg;
      const Eigen::Vector3d dir(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      ++st.rays;
      const std::optional<RayHit> hit = raycaster.Intersect(position, dir, o.max_range_m, o.min_range_m);
      if (!hit) {
        ++st.misses;
        continue;
      }
      if (rng.Bernoulli(o.dropout)) {
        ++st.dropouts;
        continue;
      }
      ScanPoint p;
      p.true_range_m = hit->distance_m;
      const double range = hit->distance_m + rng.Normal(0.0, o.range_noise_m);
      p.position = position + range * dir;
      p.kind = scene.triangle_kind[hit->triangle];
      p.surface = scene.triangle_surface[hit->triangle];
      p.scan_angle_deg = el_deg;
      // Intensity: material reflectance times the cosine of incidence, falling with range.
      const double reflectance = p.kind == SurfaceKind::kWall ? 0.7 : p.kind == SurfaceKind::kRoof ? 0.5 : 0.35;
      const double cos_inc = std::abs(hit->normal.dot(dir));
      const double value = reflectance * (0.3 + 0.7 * cos_inc) / (1.0 + 0.01 * hit->distance_m);
      p.intensity = static_cast<std::uint16_t>(std::clamp(value * 65535.0 * (1.0 + rng.Normal(0, 0.03)), 0.0, 65535.0));
      st.points.push_back(p);
    }
  }
  return st;
}

}  // namespace geoloc::synth
