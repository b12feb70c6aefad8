#pragma once
// Refinement of the registration between scanner stations that are already roughly aligned in one frame:
// Generalized ICP (Segal et al. 2009, PCL) of each station against the union of the ones before it, on
// voxel-downsampled copies; the corrections are applied in place and reported.
#include <string>
#include <vector>

#include "formats/geometry/rigid3.h"
#include "formats/pointcloud/point_cloud.h"

namespace geoloc {

struct StationAlignmentOptions {
  double voxel_m = 0.15;               // downsampling for the alignment only, metres
  double max_correspondence_m = 0.5;   // GICP correspondence distance: about the expected misalignment
  int max_iterations = 60;
  bool Check() const;                  // throws InputError naming the bad field
};

struct StationCorrection {
  size_t station = 0;                  // index of the station (the first one is the fixed reference)
  Rigid3d corrected_from_input;        // applied to every point of the station
  double translation_m = 0, rotation_deg = 0;
  double rms_before_m = 0, rms_after_m = 0;  // RMS distance to the reference of the matched points
  bool converged = false;
  std::string reason;
};

std::vector<StationCorrection> AlignStations(std::vector<PointCloud>* stations, const StationAlignmentOptions& options);

}  // namespace geoloc
