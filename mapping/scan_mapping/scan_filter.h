#pragma once
// Clean-up of raw scans before mapping (seed 000 section 4.1, step 1): ASPRS class, intensity and range filters.
// Statistical outlier removal runs inside BuildScanMap on the downsampled points (it shares their neighbours).
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "formats/pointcloud/point_cloud.h"

namespace geoloc {

struct ScanFilterOptions {
  std::vector<int> classes;      // keep only these ASPRS classes (empty: all); needs a classification attribute
  int min_intensity = -1;        // keep intensity >= this (-1: no limit); needs an intensity attribute
  int max_intensity = -1;        // keep intensity <= this (-1: no limit)
  double min_range_m = 0;        // keep points at least this far from the station (0: no limit) ...
  double max_range_m = 0;        // ... and at most this far (0: no limit); both need the station position
  bool Active() const { return !classes.empty() || min_intensity >= 0 || max_intensity >= 0 || min_range_m > 0 || max_range_m > 0; }
  bool Check() const;            // throws InputError naming the bad field
};

struct ScanFilterSummary {
  size_t input = 0, kept = 0, removed_class = 0, removed_intensity = 0, removed_range = 0;
  std::string BriefReport() const;
};

// Filters `cloud` in place (every attribute vector with it). `station` is the scanner position in the cloud's
// frame, required by the range limits. Throws InputError naming `source` when a filter needs an attribute or a
// station position the scan does not have.
ScanFilterSummary FilterScan(const std::string& source, const ScanFilterOptions& options,
                             const std::optional<Eigen::Vector3d>& station, PointCloud* cloud);

}  // namespace geoloc
