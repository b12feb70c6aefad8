#pragma once
// Procedural campus: buildings made of axis-aligned blocks (rectangles, L and U shapes, courtyards, stepped
// towers) with 1-4 roof levels, flat or low-pitched (hip) roofs, on a slightly sloped ground plane.
#include <cstdint>
#include <string>
#include <vector>

#include "tools/synth/scene.h"

namespace geoloc::synth {

struct CampusOptions {
  int num_buildings = 10;                                       // 1..200
  double cell_size_m = 70;                                      // buildings are placed one per grid cell
  std::vector<double> level_heights_m = {6, 10, 14, 18, 24};    // roof heights above the campus base, metres
  int max_levels_per_building = 4;                              // 1..4 distinct roof heights per building
  double ground_slope = 0.005;                                  // rise per metre of the ground plane
  double pitched_roof_fraction = 0.25;                          // share of single-block buildings with hip roofs
  double max_roof_pitch = 0.15;                                 // rise / run of hip roofs
  double max_yaw_jitter_deg = 20;                               // buildings turn by up to this from the grid
  bool Check() const;  // throws InputError naming the bad field
};

SceneGeometry GenerateCampus(const CampusOptions& options, std::uint64_t seed);

}  // namespace geoloc::synth
