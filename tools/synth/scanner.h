#pragma once
// A simulated terrestrial laser scanner: 360 deg sweeps from stations on the ground, real occlusion by ray casting
// against the scene mesh, range noise and dropouts. A ground scanner never sees flat roofs: the geometry decides.
#include <cstdint>
#include <vector>

#include "formats/geometry/mesh_raycaster.h"
#include "tools/synth/scene.h"

namespace geoloc::synth {

struct ScannerOptions {
  int num_stations = 8;                  // stations placed between the buildings
  double height_m = 1.5;                 // scanner centre above the ground
  double horizontal_step_deg = 0.25;     // angular step of the sweep
  double vertical_step_deg = 0.25;
  double min_elevation_deg = -40;        // lowest beam above the horizon
  double max_elevation_deg = 75;
  double min_range_m = 1.0;
  double max_range_m = 80;               // returns beyond are lost
  double range_noise_m = 0.01;           // 1-sigma noise along the beam
  double dropout = 0.02;                 // probability that a return is lost
  double min_building_distance_m = 4;    // stations keep this distance from every footprint
  bool Check() const;                    // throws InputError naming the bad field
};

struct ScanPoint {
  Eigen::Vector3d position;  // map frame, metres (with noise)
  double true_range_m = 0;   // noise-free range
  std::uint16_t intensity = 0;
  SurfaceKind kind = SurfaceKind::kGround;
  int surface = -1;          // wall or roof id, -1 for ground
  double scan_angle_deg = 0; // elevation of the beam
};

struct ScanStation {
  int id = 0;
  Eigen::Vector3d position;  // scanner centre, map frame
  std::vector<ScanPoint> points;
  std::uint64_t rays = 0, misses = 0, dropouts = 0;
};

// Chooses station positions on the ground away from the buildings (deterministic for a seed). Throws InputError
// if no free position can be found.
std::vector<Eigen::Vector3d> ChooseStations(const SceneGeometry& scene, const ScannerOptions& options,
                                            std::uint64_t seed);

ScanStation SimulateScan(const MeshRaycaster& raycaster, const SceneGeometry& scene, int id,
                         const Eigen::Vector3d& position, const ScannerOptions& options, std::uint64_t seed);

}  // namespace geoloc::synth
