#include "mapping/scan_mapping/scan_filter.h"

#include <algorithm>
#include <sstream>

#include "formats/core/error.h"

namespace geoloc {

bool ScanFilterOptions::Check() const {
  for (int c : classes) {
    if (c < 0 || c > 255) throw InputError("scan filter options", "classes", std::to_string(c), "expected ASPRS classes 0-255");
  }
  if (min_intensity > 65535 || max_intensity > 65535) throw InputError("scan filter options", "intensity", std::to_string(std::max(min_intensity, max_intensity)), "expected 0-65535");
  if (min_intensity >= 0 && max_intensity >= 0 && min_intensity > max_intensity) {
    throw InputError("scan filter options", "min_intensity", std::to_string(min_intensity), "expected <= max_intensity " + std::to_string(max_intensity));
  }
  if (!(min_range_m >= 0) || !(max_range_m >= 0)) throw InputError("scan filter options", "range", FormatValue(std::min(min_range_m, max_range_m)), "expected >= 0 m");
  if (max_range_m > 0 && min_range_m >= max_range_m) throw InputError("scan filter options", "min_range_m", FormatValue(min_range_m), "expected below max_range_m " + FormatValue(max_range_m));
  return true;
}

std::string ScanFilterSummary::BriefReport() const {
  std::ostringstream out;
  out << kept << " of " << input << " points kept (removed: " << removed_class << " by class, " << removed_intensity << " by intensity, " << removed_range << " by range)";
  return out.str();
}

ScanFilterSummary FilterScan(const std::string& source, const ScanFilterOptions& o, const std::optional<Eigen::Vector3d>& station, PointCloud* c) {
  o.Check();
  ScanFilterSummary sum;
  sum.input = sum.kept = c->size();
  if (!o.Active() || c->size() == 0) return sum;
  if (!o.classes.empty() && c->classification.size() != c->size()) {
    throw InputError(source, "classification", "absent", "--classes needs a scan with an ASPRS classification per point (LAS, or a text column)");
  }
  if ((o.min_intensity >= 0 || o.max_intensity >= 0) && c->intensity.size() != c->size()) {
    throw InputError(source, "intensity", "absent", "intensity limits need a scan with an intensity per point");
  }
  if ((o.min_range_m > 0 || o.max_range_m > 0) && !station) {
    throw InputError(source, "station position", "unknown", "range limits need the scanner position of this file (--station-positions)");
  }
  std::vector<bool> keep_class(256, o.classes.empty());
  for (int k : o.classes) keep_class[static_cast<size_t>(k)] = true;
  std::vector<size_t> kept;
  kept.reserve(c->size());
  for (size_t i = 0; i < c->size(); ++i) {
    if (!o.classes.empty() && !keep_class[c->classification[i]]) {
      ++sum.removed_class;
      continue;
    }
    if ((o.min_intensity >= 0 && c->intensity[i] < o.min_intensity) || (o.max_intensity >= 0 && c->intensity[i] > o.max_intensity)) {
      ++sum.removed_intensity;
      continue;
    }
    if (station) {
      const double r = (c->xyz[i] - *station).norm();
      if ((o.min_range_m > 0 && r < o.min_range_m) || (o.max_range_m > 0 && r > o.max_range_m)) {
        ++sum.removed_range;
        continue;
      }
    }
    kept.push_back(i);
  }
  auto compact = [&](auto& v) {
    if (v.size() != c->xyz.size()) return;
    for (size_t j = 0; j < kept.size(); ++j) v[j] = v[kept[j]];
    v.resize(kept.size());
  };
  compact(c->intensity);
  compact(c->classification);
  compact(c->point_source_id);
  compact(c->user_data);
  compact(c->gps_time);
  compact(c->xyz);  // last: the others compare their size with it
  sum.kept = c->size();
  return sum;
}

}  // namespace geoloc
