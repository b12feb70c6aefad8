#include "localization/overhead/hough_rotation.h"

#include <algorithm>
#include <cmath>

#include "formats/core/error.h"

namespace geoloc {
namespace {
constexpr double kPi = 3.14159265358979323846;
}

void HoughSpectrumOptions::Check() const {
  if (num_angles < 8 || num_angles > 7200) throw InputError("Hough options", "num_angles", std::to_string(num_angles), "expected 8-7200");
  if (!(rho_step_px > 0)) throw InputError("Hough options", "rho_step_px", std::to_string(rho_step_px), "expected > 0");
}

std::vector<double> HoughSpectrum(const std::vector<Segment2d>& segments, const HoughSpectrumOptions& options) {
  options.Check();
  const int n = options.num_angles;
  std::vector<double> hs(static_cast<size_t>(n), 0.0);
  if (segments.empty()) return hs;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double radius = 0;
  for (const Segment2d& s : segments) centre += 0.5 * (s.a + s.b);
  centre /= static_cast<double>(segments.size());
  for (const Segment2d& s : segments) radius = std::max({radius, (s.a - centre).norm(), (s.b - centre).norm()});
  const double step = options.rho_step_px;
  const int num_rho = static_cast<int>(std::ceil(2 * radius / step)) + 2;
  std::vector<double> ht(static_cast<size_t>(num_rho));
  for (int i = 0; i < n; ++i) {
    const double theta = (i + 0.5) * kPi / n;
    const Eigen::Vector2d normal(std::cos(theta), std::sin(theta));
    std::fill(ht.begin(), ht.end(), 0.0);
    for (const Segment2d& s : segments) {
      const double length = s.Length();
      if (!(length > 0)) continue;
      double r0 = (s.a - centre).dot(normal) + radius, r1 = (s.b - centre).dot(normal) + radius;
      if (r0 > r1) std::swap(r0, r1);
      r0 /= step;
      r1 /= step;
      const int b0 = std::clamp(static_cast<int>(r0), 0, num_rho - 1), b1 = std::clamp(static_cast<int>(r1), 0, num_rho - 1);
      if (b0 == b1) {
        ht[static_cast<size_t>(b0)] += length;
        continue;
      }
      const double density = length / (r1 - r0);  // per bin
      ht[static_cast<size_t>(b0)] += density * (b0 + 1 - r0);
      for (int b = b0 + 1; b < b1; ++b) ht[static_cast<size_t>(b)] += density;
      ht[static_cast<size_t>(b1)] += density * (r1 - b1);
    }
    double sum = 0;
    for (double v : ht) sum += v * v;
    hs[static_cast<size_t>(i)] = sum;
  }
  double mean = 0;
  for (double v : hs) mean += v;
  mean /= n;
  double norm = 0;
  for (double& v : hs) {
    v -= mean;
    norm += v * v;
  }
  norm = std::sqrt(norm);
  for (double& v : hs) v = norm > 0 ? v / norm : 0.0;
  return hs;
}

std::vector<RotationPeak> SpectrumRotationPeaks(const std::vector<double>& t, const std::vector<double>& s, int max_peaks,
                                                double min_relative) {
  GEOLOC_CHECK(t.size() == s.size() && !t.empty(), "Hough spectra of different sizes");
  const int n = static_cast<int>(t.size());
  std::vector<double> c(static_cast<size_t>(n), 0.0);
  for (int k = 0; k < n; ++k) {
    double sum = 0;
    for (int i = 0; i < n; ++i) sum += t[static_cast<size_t>(i)] * s[static_cast<size_t>((i + k) % n)];
    c[static_cast<size_t>(k)] = sum;
  }
  std::vector<RotationPeak> peaks;
  for (int k = 0; k < n; ++k) {
    const double l = c[static_cast<size_t>((k + n - 1) % n)], m = c[static_cast<size_t>(k)], r = c[static_cast<size_t>((k + 1) % n)];
    if (!(m > l && m >= r)) continue;
    const double den = l - 2 * m + r;
    const double offset = den < 0 ? std::clamp(0.5 * (l - r) / den, -0.5, 0.5) : 0.0;
    double angle = (k + offset) * kPi / n;
    if (angle < 0) angle += kPi;
    if (angle >= kPi) angle -= kPi;
    peaks.push_back({angle, m});
  }
  std::sort(peaks.begin(), peaks.end(), [](const RotationPeak& a, const RotationPeak& b) { return a.score > b.score; });
  if (peaks.empty()) return peaks;
  const double best = peaks.front().score;
  std::vector<RotationPeak> kept;
  for (const RotationPeak& p : peaks) {
    if (static_cast<int>(kept.size()) >= max_peaks) break;
    if (p.score < min_relative * best) break;
    kept.push_back(p);
  }
  return kept;
}

}  // namespace geoloc
