#pragma once
// The geometry of a synthetic scene and its exact ground truth: a triangle mesh labelled per triangle, the true
// wall rectangles, roofs, height levels and corners. Map frame: metres, z up (docs/frames.md).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "formats/geometry/mesh_raycaster.h"

namespace geoloc::synth {

enum class SurfaceKind : std::uint8_t { kGround = 0, kWall = 1, kRoof = 2 };
const char* SurfaceKindName(SurfaceKind kind);

// A true vertical wall: the rectangle (or, on sloped ground, trapezoid) over the footprint segment a -> b.
struct WallTruth {
  int id = 0;
  int building = 0;
  int part = 0;
  Eigen::Vector2d a, b;       // footprint endpoints, map xy metres; the outside is on the right of a -> b
  double z_bottom_a = 0;      // lowest visible z at a (ground or the roof of a lower part), metres
  double z_bottom_b = 0;      // the same at b
  double z_top = 0;           // top edge, metres
  Eigen::Vector2d normal;     // outward unit normal (horizontal)
  double offset = 0;          // normal . p for every point p of the wall plane
  double Length() const { return (b - a).norm(); }
  double Area() const { return Length() * (z_top - 0.5 * (z_bottom_a + z_bottom_b)); }
};

struct RoofTruth {
  int id = 0;
  int building = 0;
  int part = 0;
  std::vector<Eigen::Vector2d> outline;  // counter-clockwise, map xy
  double z_eave = 0;   // height of the roof edge, metres (= the walls' top)
  double z_ridge = 0;  // = z_eave for flat roofs
  bool pitched = false;
};

// A corner where adjacent walls meet at their top: (x, y, h_l) for the overhead localizer's corner matching.
struct CornerTruth {
  Eigen::Vector3d point;
  int building = 0;
};

// A height level: a distinct roof-edge height and the walls that reach it.
struct HeightLevel {
  double z = 0;          // metres
  int num_walls = 0;     // walls whose top is at this level
  double wall_area = 0;  // square metres
};

struct SceneGeometry {
  std::string source;  // "procedural campus (seed 7)", "cityjson: <file>"
  TriangleMesh mesh;
  std::vector<SurfaceKind> triangle_kind;  // per triangle
  std::vector<int> triangle_surface;       // per triangle: wall id, roof id, or -1 (ground)
  std::vector<WallTruth> walls;
  std::vector<RoofTruth> roofs;
  std::vector<CornerTruth> corners;
  std::vector<HeightLevel> levels;  // ascending z
  Eigen::Vector3d ground_plane = Eigen::Vector3d::Zero();  // z = g[0] x + g[1] y + g[2]
  Eigen::AlignedBox2d building_extent;                     // xy bounds of all buildings
  int num_buildings = 0;

  double GroundZ(double x, double y) const { return ground_plane[0] * x + ground_plane[1] * y + ground_plane[2]; }
  // True if (x, y) lies inside a building's footprint grown by `margin_m`.
  bool InsideBuilding(const Eigen::Vector2d& xy, double margin_m) const;
};

// Adds a ground plane covering the building extent plus `margin_m`, fills `levels` and `corners` from the walls,
// and checks the mesh labels. Used by every scene source after it has added walls and roofs.
void FinishScene(double margin_m, SceneGeometry* scene);

}  // namespace geoloc::synth
