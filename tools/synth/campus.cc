#include "tools/synth/campus.h"

#include <algorithm>
#include <cmath>

#include "formats/core/error.h"
#include "tools/synth/rng.h"

namespace geoloc::synth {
namespace {

struct Block {
  double x0, y0, x1, y1;  // building-local, axis-aligned, metres
  int level;              // index into CampusOptions::level_heights_m
};

struct Plan {
  std::string shape;
  std::vector<Block> blocks;
  bool pitched = false;
  double pitch = 0;
};

// One edge of a block: on the line {axis coordinate = line}, spanning [lo, hi] along the other axis, with the
// outward normal along +axis (sign +1) or -axis.
struct Edge {
  int axis;  // 0: the line is x = const (normal along x); 1: y = const (normal along y)
  double line, lo, hi;
  int sign;
};

std::vector<Edge> EdgesOf(const Block& b) {
  return {{1, b.y0, b.x0, b.x1, -1}, {0, b.x1, b.y0, b.y1, +1}, {1, b.y1, b.x0, b.x1, +1}, {0, b.x0, b.y0, b.y1, -1}};
}

// A wall piece in building-local coordinates before transformation and merging.
struct LocalWall {
  Eigen::Vector2d a, b;
  bool exterior;       // bottom on the ground
  double z_bottom;     // when !exterior: the roof of the lower neighbour
  double z_top;
  int part;
};

Plan PlanBuilding(Rng& rng, const CampusOptions& o, double s_max) {
  static const char* kShapes[] = {"rectangle", "stepped", "L", "U", "courtyard"};
  Plan p;
  p.shape = kShapes[rng.UniformInt(0, 4)];
  const double s = s_max;
  if (p.shape == "rectangle") {
    const double w = rng.Uniform(15, s), d = rng.Uniform(12, s);
    p.blocks.push_back({0, 0, w, d, 0});
  } else if (p.shape == "stepped") {
    const double w = rng.Uniform(24, s), d = rng.Uniform(12, 0.7 * s);
    const int n = rng.UniformInt(2, 3);
    std::vector<double> xs = {0};
    for (int i = 1; i < n; ++i) xs.push_back(w * (static_cast<double>(i) + rng.Uniform(-0.2, 0.2)) / n);
    xs.push_back(w);
    for (int i = 0; i < n; ++i) p.blocks.push_back({xs[static_cast<size_t>(i)], 0, xs[static_cast<size_t>(i) + 1], d, 0});
  } else if (p.shape == "L") {
    const double w = rng.Uniform(24, s), d1 = rng.Uniform(10, 0.5 * s);
    const double w2 = rng.Uniform(10, 0.5 * w), d2 = rng.Uniform(10, 0.5 * s);
    p.blocks.push_back({0, 0, w, d1, 0});
    p.blocks.push_back({0, d1, w2, d1 + d2, 0});
  } else if (p.shape == "U") {
    const double w = rng.Uniform(30, s), d = rng.Uniform(10, 0.4 * s);
    const double a = rng.Uniform(8, 0.3 * w), l = rng.Uniform(10, 0.5 * s);
    p.blocks.push_back({0, 0, w, d, 0});
    p.blocks.push_back({0, d, a, d + l, 0});
    p.blocks.push_back({w - a, d, w, d + l, 0});
  } else {  // courtyard
    const double w = rng.Uniform(30, s), h = rng.Uniform(30, s);
    const double t = rng.Uniform(8, 0.3 * std::min(w, h));
    p.blocks.push_back({0, 0, w, t, 0});
    p.blocks.push_back({0, h - t, w, h, 0});
    p.blocks.push_back({0, t, t, h - t, 0});
    p.blocks.push_back({w - t, t, w, h - t, 0});
  }
  // Levels: k distinct heights among the campus levels, every one used by at least one block.
  const int num_levels = static_cast<int>(o.level_heights_m.size());
  const int k = std::min({rng.UniformInt(1, o.max_levels_per_building), static_cast<int>(p.blocks.size()), num_levels});
  std::vector<int> idx(static_cast<size_t>(num_levels));
  for (int i = 0; i < num_levels; ++i) idx[static_cast<size_t>(i)] = i;
  for (int i = num_levels - 1; i > 0; --i) std::swap(idx[static_cast<size_t>(i)], idx[static_cast<size_t>(rng.UniformInt(0, i))]);
  for (size_t i = 0; i < p.blocks.size(); ++i) {
    p.blocks[i].level = i < static_cast<size_t>(k) ? idx[i] : idx[static_cast<size_t>(rng.UniformInt(0, k - 1))];
  }
  if (p.blocks.size() == 1 && rng.Bernoulli(o.pitched_roof_fraction)) {
    p.pitched = true;
    p.pitch = rng.Uniform(0.05, o.max_roof_pitch);
  }
  // Centre on the bounding box.
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (const Block& b : p.blocks) {
    x0 = std::min(x0, b.x0);
    y0 = std::min(y0, b.y0);
    x1 = std::max(x1, b.x1);
    y1 = std::max(y1, b.y1);
  }
  for (Block& b : p.blocks) {
    b.x0 -= 0.5 * (x0 + x1);
    b.x1 -= 0.5 * (x0 + x1);
    b.y0 -= 0.5 * (y0 + y1);
    b.y1 -= 0.5 * (y0 + y1);
  }
  return p;
}

// The visible wall pieces of the blocks of one building (local frame).
std::vector<LocalWall> BuildingWalls(const Plan& plan, const std::vector<double>& block_top) {
  std::vector<LocalWall> walls;
  for (size_t pi = 0; pi < plan.blocks.size(); ++pi) {
    for (const Edge& e : EdgesOf(plan.blocks[pi])) {
      // Split [lo, hi] by the opposite-facing collinear edges of the other blocks.
      std::vector<double> cuts = {e.lo, e.hi};
      struct Cover { double lo, hi, top; };
      std::vector<Cover> covers;
      for (size_t qi = 0; qi < plan.blocks.size(); ++qi) {
        if (qi == pi) continue;
        for (const Edge& f : EdgesOf(plan.blocks[qi])) {
          if (f.axis != e.axis || f.sign != -e.sign || std::abs(f.line - e.line) > 1e-9) continue;
          const double lo = std::max(e.lo, f.lo), hi = std::min(e.hi, f.hi);
          if (hi - lo <= 1e-9) continue;
          covers.push_back({lo, hi, block_top[qi]});
          cuts.push_back(lo);
          cuts.push_back(hi);
        }
      }
      std::sort(cuts.begin(), cuts.end());
      cuts.erase(std::unique(cuts.begin(), cuts.end(), [](double a, double b) { return std::abs(a - b) < 1e-9; }),
                 cuts.end());
      for (size_t c = 0; c + 1 < cuts.size(); ++c) {
        const double lo = cuts[c], hi = cuts[c + 1], mid = 0.5 * (lo + hi);
        bool exterior = true;
        double bottom = 0;
        for (const Cover& cv : covers) {
          if (mid > cv.lo && mid < cv.hi) {
            exterior = false;
            bottom = cv.top;
          }
        }
        if (!exterior && bottom >= block_top[pi] - 1e-9) continue;  // hidden: the neighbour is as tall or taller
        // Direction of travel keeps the outside on the right: for normal +y travel -x, etc.
        Eigen::Vector2d a, b;
        if (e.axis == 1) {
          a = Eigen::Vector2d(e.sign < 0 ? lo : hi, e.line);
          b = Eigen::Vector2d(e.sign < 0 ? hi : lo, e.line);
        } else {
          a = Eigen::Vector2d(e.line, e.sign > 0 ? lo : hi);
          b = Eigen::Vector2d(e.line, e.sign > 0 ? hi : lo);
        }
        walls.push_back({a, b, exterior, bottom, block_top[pi], static_cast<int>(pi)});
      }
    }
  }
  // Merge collinear walls that continue each other with the same bottom and top (one physical facade).
  bool merged = true;
  while (merged) {
    merged = false;
    for (size_t i = 0; i < walls.size() && !merged; ++i) {
      for (size_t j = 0; j < walls.size() && !merged; ++j) {
        if (i == j) continue;
        LocalWall& u = walls[i];
        const LocalWall& v = walls[j];
        if ((u.b - v.a).norm() > 1e-9 || u.exterior != v.exterior || std::abs(u.z_top - v.z_top) > 1e-9 ||
            (!u.exterior && std::abs(u.z_bottom - v.z_bottom) > 1e-9)) {
          continue;
        }
        const Eigen::Vector2d du = (u.b - u.a).normalized(), dv = (v.b - v.a).normalized();
        if (du.dot(dv) < 1 - 1e-12) continue;
        u.b = v.b;
        walls.erase(walls.begin() + static_cast<long>(j));
        merged = true;
      }
    }
  }
  return walls;
}

void AddQuad(SceneGeometry* s, const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& p2,
             const Eigen::Vector3d& p3, SurfaceKind kind, int surface) {
  const int base = static_cast<int>(s->mesh.vertices.size());
  for (const Eigen::Vector3d& p : {p0, p1, p2, p3}) s->mesh.vertices.push_back(p);
  s->mesh.triangles.emplace_back(base, base + 1, base + 2);
  s->mesh.triangles.emplace_back(base, base + 2, base + 3);
  for (int i = 0; i < 2; ++i) {
    s->triangle_kind.push_back(kind);
    s->triangle_surface.push_back(surface);
  }
}

void AddTriangle(SceneGeometry* s, const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& p2,
                 SurfaceKind kind, int surface) {
  const int base = static_cast<int>(s->mesh.vertices.size());
  for (const Eigen::Vector3d& p : {p0, p1, p2}) s->mesh.vertices.push_back(p);
  s->mesh.triangles.emplace_back(base, base + 1, base + 2);
  s->triangle_kind.push_back(kind);
  s->triangle_surface.push_back(surface);
}

}  // namespace

bool CampusOptions::Check() const {
  if (num_buildings < 1 || num_buildings > 200) throw InputError("campus options", "num_buildings", std::to_string(num_buildings), "expected 1-200");
  if (!(cell_size_m >= 40)) throw InputError("campus options", "cell_size_m", FormatValue(cell_size_m), "expected >= 40 m");
  if (level_heights_m.empty()) throw InputError("campus options", "level_heights_m", "empty", "expected at least one height");
  for (double h : level_heights_m) {
    if (!(h >= 2.5 && h <= 300)) throw InputError("campus options", "level_heights_m", FormatValue(h), "expected 2.5-300 m");
  }
  if (max_levels_per_building < 1 || max_levels_per_building > 4) throw InputError("campus options", "max_levels_per_building", std::to_string(max_levels_per_building), "expected 1-4");
  if (!(std::abs(ground_slope) <= 0.1)) throw InputError("campus options", "ground_slope", FormatValue(ground_slope), "expected |slope| <= 0.1");
  if (!(pitched_roof_fraction >= 0 && pitched_roof_fraction <= 1)) throw InputError("campus options", "pitched_roof_fraction", FormatValue(pitched_roof_fraction), "expected 0-1");
  if (!(max_roof_pitch >= 0.05 && max_roof_pitch <= 0.5)) throw InputError("campus options", "max_roof_pitch", FormatValue(max_roof_pitch), "expected 0.05-0.5");
  return true;
}

SceneGeometry GenerateCampus(const CampusOptions& o, std::uint64_t seed) {
  o.Check();
  Rng rng(seed, "campus");
  SceneGeometry s;
  s.source = "procedural campus (seed " + std::to_string(seed) + ")";
  const double slope_dir = rng.Uniform(0, 2 * 3.14159265358979323846);
  s.ground_plane = Eigen::Vector3d(o.ground_slope * std::cos(slope_dir), o.ground_slope * std::sin(slope_dir), 0.0);

  const int cols = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(o.num_buildings))));
  const int rows = (o.num_buildings + cols - 1) / cols;
  const double gap = 6.0;  // minimum half-gap between neighbouring buildings, metres
  const double s_max = (o.cell_size_m - 2 * gap) / std::sqrt(2.0);
  int wall_id = 0, roof_id = 0;
  for (int bi = 0; bi < o.num_buildings; ++bi) {
    const Plan plan = PlanBuilding(rng, o, s_max);
    const double yaw = rng.Uniform(-o.max_yaw_jitter_deg, o.max_yaw_jitter_deg) * 3.14159265358979323846 / 180.0;
    double radius = 0;
    for (const Block& b : plan.blocks) {
      for (const Eigen::Vector2d& c : {Eigen::Vector2d(b.x0, b.y0), Eigen::Vector2d(b.x1, b.y1),
                                       Eigen::Vector2d(b.x0, b.y1), Eigen::Vector2d(b.x1, b.y0)}) {
        radius = std::max(radius, c.norm());
      }
    }
    const double slack = std::max(0.0, 0.5 * o.cell_size_m - gap - radius);
    const Eigen::Vector2d cell_centre((bi % cols - 0.5 * (cols - 1)) * o.cell_size_m,
                                      (bi / cols - 0.5 * (rows - 1)) * o.cell_size_m);
    const Eigen::Vector2d centre = cell_centre + Eigen::Vector2d(rng.Uniform(-slack, slack), rng.Uniform(-slack, slack)) * 0.7;
    const Eigen::Rotation2Dd rot(yaw);
    auto to_world = [&](const Eigen::Vector2d& p) -> Eigen::Vector2d { return rot * p + centre; };

    std::vector<double> block_top;
    for (const Block& b : plan.blocks) block_top.push_back(s.ground_plane[2] + o.level_heights_m[static_cast<size_t>(b.level)]);

    for (const LocalWall& lw : BuildingWalls(plan, block_top)) {
      WallTruth w;
      w.id = wall_id++;
      w.building = bi;
      w.part = lw.part;
      w.a = to_world(lw.a);
      w.b = to_world(lw.b);
      const Eigen::Vector2d d = (w.b - w.a).normalized();
      w.normal = Eigen::Vector2d(d.y(), -d.x());
      w.offset = w.normal.dot(w.a);
      w.z_top = lw.z_top;
      w.z_bottom_a = lw.exterior ? s.GroundZ(w.a.x(), w.a.y()) : lw.z_bottom;
      w.z_bottom_b = lw.exterior ? s.GroundZ(w.b.x(), w.b.y()) : lw.z_bottom;
      // The mesh continues 1 m below the ground so that no gap shows on sloped ground.
      const double sink = lw.exterior ? 1.0 : 0.0;
      AddQuad(&s, Eigen::Vector3d(w.a.x(), w.a.y(), w.z_bottom_a - sink), Eigen::Vector3d(w.b.x(), w.b.y(), w.z_bottom_b - sink),
              Eigen::Vector3d(w.b.x(), w.b.y(), w.z_top), Eigen::Vector3d(w.a.x(), w.a.y(), w.z_top), SurfaceKind::kWall, w.id);
      s.walls.push_back(w);
    }
    for (size_t pi = 0; pi < plan.blocks.size(); ++pi) {
      const Block& b = plan.blocks[pi];
      RoofTruth r;
      r.id = roof_id++;
      r.building = bi;
      r.part = static_cast<int>(pi);
      r.z_eave = r.z_ridge = block_top[pi];
      r.outline = {to_world({b.x0, b.y0}), to_world({b.x1, b.y0}), to_world({b.x1, b.y1}), to_world({b.x0, b.y1})};
      for (const Eigen::Vector2d& c : r.outline) s.building_extent.extend(c);
      auto P = [&](double x, double y, double z) {
        const Eigen::Vector2d w = to_world({x, y});
        return Eigen::Vector3d(w.x(), w.y(), z);
      };
      const double z = r.z_eave;
      if (!plan.pitched) {
        AddQuad(&s, P(b.x0, b.y0, z), P(b.x1, b.y0, z), P(b.x1, b.y1, z), P(b.x0, b.y1, z), SurfaceKind::kRoof, r.id);
      } else {
        r.pitched = true;
        const double w = b.x1 - b.x0, d = b.y1 - b.y0;
        if (w >= d) {  // ridge along x
          const double h = 0.5 * d, yc = 0.5 * (b.y0 + b.y1);
          r.z_ridge = z + plan.pitch * h;
          AddQuad(&s, P(b.x0, b.y0, z), P(b.x1, b.y0, z), P(b.x1 - h, yc, r.z_ridge), P(b.x0 + h, yc, r.z_ridge), SurfaceKind::kRoof, r.id);
          AddQuad(&s, P(b.x1, b.y1, z), P(b.x0, b.y1, z), P(b.x0 + h, yc, r.z_ridge), P(b.x1 - h, yc, r.z_ridge), SurfaceKind::kRoof, r.id);
          AddTriangle(&s, P(b.x0, b.y1, z), P(b.x0, b.y0, z), P(b.x0 + h, yc, r.z_ridge), SurfaceKind::kRoof, r.id);
          AddTriangle(&s, P(b.x1, b.y0, z), P(b.x1, b.y1, z), P(b.x1 - h, yc, r.z_ridge), SurfaceKind::kRoof, r.id);
        } else {  // ridge along y
          const double h = 0.5 * w, xc = 0.5 * (b.x0 + b.x1);
          r.z_ridge = z + plan.pitch * h;
          AddQuad(&s, P(b.x1, b.y0, z), P(b.x1, b.y1, z), P(xc, b.y1 - h, r.z_ridge), P(xc, b.y0 + h, r.z_ridge), SurfaceKind::kRoof, r.id);
          AddQuad(&s, P(b.x0, b.y1, z), P(b.x0, b.y0, z), P(xc, b.y0 + h, r.z_ridge), P(xc, b.y1 - h, r.z_ridge), SurfaceKind::kRoof, r.id);
          AddTriangle(&s, P(b.x0, b.y0, z), P(b.x1, b.y0, z), P(xc, b.y0 + h, r.z_ridge), SurfaceKind::kRoof, r.id);
          AddTriangle(&s, P(b.x1, b.y1, z), P(b.x0, b.y1, z), P(xc, b.y1 - h, r.z_ridge), SurfaceKind::kRoof, r.id);
        }
      }
      s.roofs.push_back(r);
    }
  }
  s.num_buildings = o.num_buildings;
  FinishScene(40.0, &s);
  return s;
}

}  // namespace geoloc::synth
