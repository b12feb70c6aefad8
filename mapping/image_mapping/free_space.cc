#include "mapping/image_mapping/free_space.h"

#include <algorithm>
#include <cmath>

#include "formats/core/error.h"
#include "formats/text/csv.h"

namespace geoloc {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

std::vector<ScannerStation> ReadStationsFile(const std::string& path) {
  const CsvTable t = ReadCsvFile(path);
  const int id = t.RequireColumn({"id", "station"}), x = t.RequireColumn({"x"}), y = t.RequireColumn({"y"}),
            z = t.RequireColumn({"z"});
  std::vector<ScannerStation> out;
  for (size_t r = 0; r < t.rows.size(); ++r) {
    ScannerStation s;
    s.id = static_cast<int>(t.GetDouble(r, id));
    s.position = Eigen::Vector3d(t.GetDouble(r, x), t.GetDouble(r, y), t.GetDouble(r, z));
    for (const ScannerStation& o : out) {
      if (o.id == s.id) throw InputError(path + ":" + std::to_string(t.line_numbers[r]), "id", std::to_string(s.id), "duplicate station id");
    }
    out.push_back(s);
  }
  if (out.empty()) throw InputError(path, "stations", "0", "expected at least one station");
  return out;
}

void FreeSpaceOptions::Check() const {
  ErrorCollector e("free-space options");
  if (!(cell_deg > 0.01 && cell_deg <= 5)) e.Add("cell_deg", FormatValue(cell_deg), "expected in (0.01, 5] degrees");
  if (!(margin_m >= 0)) e.Add("margin_m", FormatValue(margin_m), "expected >= 0 m");
  if (!(margin_share >= 0 && margin_share < 0.5)) e.Add("margin_share", FormatValue(margin_share), "expected in [0, 0.5)");
  if (samples < 1) e.Add("samples", std::to_string(samples), "expected >= 1");
  if (!(near_camera_m >= 0)) e.Add("near_camera_m", FormatValue(near_camera_m), "expected >= 0 m");
  e.ThrowIfAny();
}

size_t ScannerFreeSpace::Cell(const Eigen::Vector3d& d) const {
  const double az = std::atan2(d.y(), d.x()) + kPi;                       // [0, 2 pi]
  const double el = std::atan2(d.z(), d.head<2>().norm()) + kPi / 2;     // [0, pi]
  const int c = std::min(cols_ - 1, static_cast<int>(az / (2 * kPi) * cols_));
  const int r = std::min(rows_ - 1, static_cast<int>(el / kPi * rows_));
  return static_cast<size_t>(r) * static_cast<size_t>(cols_) + static_cast<size_t>(c);
}

ScannerFreeSpace::ScannerFreeSpace(const std::vector<ScannerStation>& stations, const std::vector<Eigen::Vector3d>& points,
                                   const std::vector<int>& station_ids, const FreeSpaceOptions& options)
    : options_(options), stations_(stations) {
  options_.Check();
  GEOLOC_CHECK(points.size() == station_ids.size(), "one station id per point");
  if (stations_.empty()) throw InputError("free space", "stations", "0", "expected at least one scanner station");
  cols_ = static_cast<int>(std::ceil(360.0 / options_.cell_deg));
  rows_ = static_cast<int>(std::ceil(180.0 / options_.cell_deg));
  std::map<int, size_t> index;
  for (const ScannerStation& s : stations_) {
    if (!s.position.allFinite()) throw InputError("free space", "station " + std::to_string(s.id), "non-finite", "expected a finite position");
    index[s.id] = images_.size();
    images_.push_back({s.position, std::vector<float>(static_cast<size_t>(cols_) * static_cast<size_t>(rows_), 0.f)});
  }
  for (size_t i = 0; i < points.size(); ++i) {
    const auto it = index.find(station_ids[i]);
    if (it == index.end()) continue;
    RangeImage& im = images_[it->second];
    const Eigen::Vector3d d = points[i] - im.position;
    const size_t c = Cell(d);
    float& cell = im.max_range[c];
    cell = std::max(cell, static_cast<float>(d.norm()));
    im.max_return = std::max(im.max_return, cell);
    const int row = static_cast<int>(c / static_cast<size_t>(cols_));
    if (im.row_max < im.row_min) {
      im.row_min = im.row_max = row;
    } else {
      im.row_min = std::min(im.row_min, row);
      im.row_max = std::max(im.row_max, row);
    }
    ++points_used_;
  }
  if (points_used_ == 0) {
    throw InputError("free space", "point_source_id", "no point of a known station",
                     "the clouds' point source ids must be the ids of the stations file");
  }
}

bool ScannerFreeSpace::IsObservedFree(const Eigen::Vector3d& p) const {
  for (const RangeImage& im : images_) {
    const Eigen::Vector3d d = p - im.position;
    const double r = d.norm();
    if (r < 1e-6) return true;
    const size_t c = Cell(d);
    const float m = im.max_range[c];
    if (m > r) return true;
    const int row = static_cast<int>(c / static_cast<size_t>(cols_));
    if (m == 0 && row >= im.row_min && row <= im.row_max && r < im.max_return) return true;
  }
  return false;
}

bool ScannerFreeSpace::RayFreeUpTo(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double depth_m) const {
  const double end = depth_m - std::max(options_.margin_m, options_.margin_share * depth_m);
  const double start = std::min(options_.near_camera_m, 0.5 * end);
  if (end <= start) return true;
  for (int k = 0; k < options_.samples; ++k) {
    const double t = start + (end - start) * (options_.samples == 1 ? 1.0 : static_cast<double>(k) / (options_.samples - 1));
    if (!IsObservedFree(origin + t * direction)) return false;
  }
  return true;
}

}  // namespace geoloc
