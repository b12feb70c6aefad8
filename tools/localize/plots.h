#pragma once
// Evaluation plots of geoloc-localize eval (Cairo): each figure is written as PNG and SVG, atomically.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace geoloc::tools {

struct ErrorSeries {
  std::string label;
  std::vector<double> values;  // one per localized image
  int total = 0;               // images evaluated (localized or not): the CDF's 100 %
};

// Cumulative distributions of position (m) and rotation (deg) errors on log axes, side by side, with the
// (0.25 m, 2 deg) / (0.5 m, 5 deg) / (5 m, 10 deg) thresholds marked. Writes `<stem>.png` and `<stem>.svg`.
void WriteErrorCdfPlot(const std::string& stem, const std::vector<ErrorSeries>& position_m, const std::vector<ErrorSeries>& rotation_deg);

struct PlanViewCamera {
  Eigen::Vector2d truth = Eigen::Vector2d::Zero();  // map xy, metres
  std::optional<Eigen::Vector2d> estimate;         // when localized
};

// Plan view (map xy, +y up, metres): the map's wall footprints and prior camera positions, true camera positions,
// estimates and the error vectors between them (magnified so that centimetre errors are visible). Writes
// `<stem>.png` and `<stem>.svg`.
void WritePlanViewPlot(const std::string& stem, const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>>& walls,
                       const std::vector<Eigen::Vector2d>& prior_cameras, const std::vector<PlanViewCamera>& cameras);

}  // namespace geoloc::tools
