#pragma once
// What the laser scanners saw as empty. A laser return at range r from a station means the beam crossed free
// space up to r; one spherical range image per station (the largest range returned in each direction cell)
// keeps that knowledge. A camera ray that meets the cloud at depth d is only trusted when the space in front of
// the hit was seen empty by some scanner: otherwise the ray may have crossed a surface no scanner saw (a facade
// occluded from every station) and met the wall behind it, a real surface but the wrong one.
// A cell without return inside the station's scanned elevation band is a beam that went out of range (sky, open
// space): free up to the station's longest return.
#include <Eigen/Core>
#include <map>
#include <string>
#include <vector>

namespace geoloc {

struct ScannerStation {
  int id = 0;                          // matches the point_source_id of its points
  Eigen::Vector3d position;            // map frame, metres
};

// Reads a CSV with columns id,x,y,z (metres, in the frame of the clouds). Throws InputError naming file:line.
std::vector<ScannerStation> ReadStationsFile(const std::string& path);

struct FreeSpaceOptions {
  double cell_deg = 0.5;        // angular cell of the range images, degrees (coarser than the scan step)
  double margin_m = 0.3;        // the space within max(margin_m, margin_share * d) of the hit is not tested
  double margin_share = 0.03;
  int samples = 12;             // points tested along the ray in front of the hit
  double near_camera_m = 1.5;   // ... starting this far from the camera
  void Check() const;
};

class ScannerFreeSpace {
 public:
  // points[i] was measured by the station whose id is station_ids[i]. Points of unknown stations are ignored.
  ScannerFreeSpace(const std::vector<ScannerStation>& stations, const std::vector<Eigen::Vector3d>& points,
                   const std::vector<int>& station_ids, const FreeSpaceOptions& options = {});

  // True if some station's beam crossed `p` (a return beyond it in p's direction cell).
  bool IsObservedFree(const Eigen::Vector3d& p) const;
  // True if every sample in front of the hit at depth `depth_m` along the unit ray is observed free.
  bool RayFreeUpTo(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double depth_m) const;

  size_t num_stations() const { return stations_.size(); }
  size_t points_used() const { return points_used_; }

 private:
  struct RangeImage {
    Eigen::Vector3d position;
    std::vector<float> max_range;  // rows = elevation cells, cols = azimuth cells; 0 = no return
    int row_min = 0, row_max = -1; // elevation band the station scanned (rows with returns)
    float max_return = 0;          // longest return: the reach of a beam that returned nothing
  };
  FreeSpaceOptions options_;
  int cols_ = 0, rows_ = 0;
  std::vector<ScannerStation> stations_;
  std::vector<RangeImage> images_;
  size_t points_used_ = 0;
  size_t Cell(const Eigen::Vector3d& d) const;
};

}  // namespace geoloc
