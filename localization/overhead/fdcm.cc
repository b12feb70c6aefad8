#include "localization/overhead/fdcm.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "formats/core/error.h"

namespace geoloc {
namespace {
constexpr double kPi = 3.14159265358979323846;

int RoundToInt(double v) { return static_cast<int>(std::lround(v)); }
}  // namespace

double Segment2d::Angle() const {
  double angle = std::atan2(b.y() - a.y(), b.x() - a.x());
  if (angle < 0) angle += kPi;
  if (angle >= kPi) angle -= kPi;
  return angle;
}

void FdcmOptions::Check() const {
  if (num_orientations < 4 || num_orientations > 180) throw InputError("FDCM options", "num_orientations", std::to_string(num_orientations), "expected 4-180");
  if (!(truncation_px > 0)) throw InputError("FDCM options", "truncation_px", std::to_string(truncation_px), "expected > 0");
  if (!(orientation_cost_px >= 0)) throw InputError("FDCM options", "orientation_cost_px", std::to_string(orientation_cost_px), "expected >= 0");
  if (!(max_piece_px >= 4)) throw InputError("FDCM options", "max_piece_px", std::to_string(max_piece_px), "expected >= 4");
}

bool ClipSegment(double width, double height, Eigen::Vector2d* a, Eigen::Vector2d* b) {
  const double xmin = 0, ymin = 0, xmax = width - 1, ymax = height - 1;
  const Eigen::Vector2d d = *b - *a;
  double t0 = 0, t1 = 1;
  const double p[4] = {-d.x(), d.x(), -d.y(), d.y()};
  const double q[4] = {a->x() - xmin, xmax - a->x(), a->y() - ymin, ymax - a->y()};
  for (int i = 0; i < 4; ++i) {
    if (p[i] == 0) {
      if (q[i] < 0) return false;
      continue;
    }
    const double r = q[i] / p[i];
    if (p[i] < 0) {
      if (r > t1) return false;
      t0 = std::max(t0, r);
    } else {
      if (r < t0) return false;
      t1 = std::min(t1, r);
    }
  }
  const Eigen::Vector2d a0 = *a;
  *a = a0 + t0 * d;
  *b = a0 + t1 * d;
  return true;
}

DirectionalChamferMap::DirectionalChamferMap(const std::vector<Segment2d>& edges, int width, int height, const FdcmOptions& options)
    : width_(width), height_(height), options_(options) {
  options_.Check();
  if (width < 2 || height < 2) throw InputError("FDCM", "image size", std::to_string(width) + "x" + std::to_string(height), "expected at least 2x2 px");
  const int n = options_.num_orientations;
  directions_.resize(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double phi = i * kPi / n;  // channel centre: 0, 90 deg, ... exactly representable
    Direction& d = directions_[static_cast<size_t>(i)];
    d.x_major = std::abs(std::cos(phi)) >= std::abs(std::sin(phi));
    d.slope = d.x_major ? std::tan(phi) : std::cos(phi) / std::sin(phi);
    const int major = d.x_major ? width : height;
    d.offset.resize(static_cast<size_t>(major));
    for (int m = 0; m < major; ++m) d.offset[static_cast<size_t>(m)] = RoundToInt(m * d.slope);
  }
  // 1. Edges per channel, distance transform, truncation.
  const size_t plane = static_cast<size_t>(width) * static_cast<size_t>(height);
  integral_.assign(plane * static_cast<size_t>(n), static_cast<float>(options_.truncation_px));
  std::vector<std::vector<const Segment2d*>> by_channel(static_cast<size_t>(n));
  for (const Segment2d& e : edges) {
    if (!e.a.allFinite() || !e.b.allFinite() || e.Length() < 1e-9) continue;
    by_channel[static_cast<size_t>(Channel(e.Angle()))].push_back(&e);
  }
  cv::Mat mask(height, width, CV_8U), dist;
  for (int c = 0; c < n; ++c) {
    if (by_channel[static_cast<size_t>(c)].empty()) continue;
    mask.setTo(255);
    for (const Segment2d* e : by_channel[static_cast<size_t>(c)]) {
      cv::line(mask, cv::Point(RoundToInt(e->a.x()), RoundToInt(e->a.y())), cv::Point(RoundToInt(e->b.x()), RoundToInt(e->b.y())), 0, 1, cv::LINE_8);
    }
    cv::distanceTransform(mask, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
    float* out = integral_.data() + plane * static_cast<size_t>(c);
    const float trunc = static_cast<float>(options_.truncation_px);
    for (int y = 0; y < height; ++y) {
      const float* row = dist.ptr<float>(y);
      for (int x = 0; x < width; ++x) out[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)] = std::min(row[x], trunc);
    }
  }
  // 2. The 3D distance transform along the circular orientation axis (two sweeps each way cover the wrap), row by
  // row so that every channel's row is contiguous in memory.
  const float step = static_cast<float>(options_.orientation_cost_px * kPi / n);
  std::vector<float*> row(static_cast<size_t>(n));
  for (int y = 0; y < height; ++y) {
    for (int c = 0; c < n; ++c) row[static_cast<size_t>(c)] = integral_.data() + plane * static_cast<size_t>(c) + static_cast<size_t>(y) * static_cast<size_t>(width);
    for (int k = 1; k < 2 * n; ++k) {
      float* dst = row[static_cast<size_t>(k % n)];
      const float* src = row[static_cast<size_t>((k - 1) % n)];
      for (int x = 0; x < width; ++x) dst[x] = std::min(dst[x], src[x] + step);
    }
    for (int k = 2 * n - 2; k >= 0; --k) {
      float* dst = row[static_cast<size_t>(k % n)];
      const float* src = row[static_cast<size_t>((k + 1) % n)];
      for (int x = 0; x < width; ++x) dst[x] = std::min(dst[x], src[x] + step);
    }
  }
  // 3. Cumulative sums along each channel's digital lines, in place (a pixel's predecessor is done before it).
  for (int c = 0; c < n; ++c) {
    float* I = integral_.data() + plane * static_cast<size_t>(c);
    const Direction& d = directions_[static_cast<size_t>(c)];
    if (d.x_major) {
      for (int x = 1; x < width; ++x) {
        const int dy = d.offset[static_cast<size_t>(x)] - d.offset[static_cast<size_t>(x - 1)];
        for (int y = 0; y < height; ++y) {
          const int py = y - dy;
          if (py >= 0 && py < height) I[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)] += I[static_cast<size_t>(py) * static_cast<size_t>(width) + static_cast<size_t>(x - 1)];
        }
      }
    } else {
      for (int y = 1; y < height; ++y) {
        const int dx = d.offset[static_cast<size_t>(y)] - d.offset[static_cast<size_t>(y - 1)];
        float* out_row = I + static_cast<size_t>(y) * static_cast<size_t>(width);
        const float* prev = I + static_cast<size_t>(y - 1) * static_cast<size_t>(width);
        for (int x = 0; x < width; ++x) {
          const int px = x - dx;
          if (px >= 0 && px < width) out_row[x] += prev[px];
        }
      }
    }
  }
}

int DirectionalChamferMap::Channel(double angle_rad) const {
  double a = std::fmod(angle_rad, kPi);
  if (a < 0) a += kPi;
  const int n = options_.num_orientations;
  return static_cast<int>(std::lround(a / kPi * n)) % n;
}

bool DirectionalChamferMap::Predecessor(int x, int y, int channel, int* px, int* py) const {
  const Direction& d = directions_[static_cast<size_t>(channel)];
  if (d.x_major) {
    if (x == 0) return false;
    *px = x - 1;
    *py = y - (d.offset[static_cast<size_t>(x)] - d.offset[static_cast<size_t>(x - 1)]);
  } else {
    if (y == 0) return false;
    *py = y - 1;
    *px = x - (d.offset[static_cast<size_t>(y)] - d.offset[static_cast<size_t>(y - 1)]);
  }
  return *px >= 0 && *px < width_ && *py >= 0 && *py < height_;
}

float DirectionalChamferMap::Distance(int x, int y, int channel) const {
  int px = 0, py = 0;
  const float here = Integral(x, y, channel);
  return Predecessor(x, y, channel, &px, &py) ? here - Integral(px, py, channel) : here;
}

double DirectionalChamferMap::PieceSum(const Eigen::Vector2d& a, const Eigen::Vector2d& b, int channel, int* num_pixels) const {
  // The hot loop of the search: the points are clipped to the image (non-negative), so rounding is a cast.
  const Direction& d = directions_[static_cast<size_t>(channel)];
  const bool xm = d.x_major;
  const int major_size = xm ? width_ : height_, minor_size = xm ? height_ : width_;
  double am = xm ? a.x() : a.y(), bm = xm ? b.x() : b.y(), an = xm ? a.y() : a.x();
  if (am > bm) {
    std::swap(am, bm);
    an = xm ? b.y() : b.x();
  }
  const auto round_pos = [](double v) { return v <= 0 ? 0 : static_cast<int>(v + 0.5); };
  const int s = std::min(round_pos(am), major_size - 1);
  int e = std::min(round_pos(bm), major_size - 1);
  const int sn = std::min(round_pos(an), minor_size - 1);
  const int* off = d.offset.data();
  const int base = off[s] - sn;  // minor coordinate at major m: off[m] - base
  // The digital line drifts by at most a pixel from the clipped segment: pull the end back inside.
  while (e > s && static_cast<unsigned>(off[e] - base) >= static_cast<unsigned>(minor_size)) --e;
  const int en = off[e] - base;
  if (static_cast<unsigned>(en) >= static_cast<unsigned>(minor_size)) {
    *num_pixels = 0;
    return 0;
  }
  const float* plane = integral_.data() + static_cast<size_t>(channel) * static_cast<size_t>(width_) * static_cast<size_t>(height_);
  const auto at = [&](int m, int n) {
    return xm ? plane[static_cast<size_t>(n) * static_cast<size_t>(width_) + static_cast<size_t>(m)]
              : plane[static_cast<size_t>(m) * static_cast<size_t>(width_) + static_cast<size_t>(n)];
  };
  double sum = at(e, en);
  if (s > 0) {
    const int pn = sn - (off[s] - off[s - 1]);
    if (static_cast<unsigned>(pn) < static_cast<unsigned>(minor_size)) sum -= at(s - 1, pn);
  }
  *num_pixels = e - s + 1;
  return sum;
}

void DirectionalChamferMap::AddSegmentCost(const Eigen::Vector2d& a0, const Eigen::Vector2d& b0, int channel, ChamferCost* cost) const {
  Eigen::Vector2d a = a0, b = b0;
  if (!ClipSegment(width_, height_, &a, &b)) return;
  const double length = (b - a).norm();
  if (length < 0.5) return;
  const int pieces = std::max(1, static_cast<int>(std::ceil(length / options_.max_piece_px)));
  const Eigen::Vector2d step = (b - a) / pieces;
  const double piece_length = length / pieces;
  for (int k = 0; k < pieces; ++k) {
    int npix = 0;
    const double sum = PieceSum(a + k * step, a + (k + 1) * step, channel, &npix);
    if (npix <= 0) continue;
    cost->sum += sum / npix * piece_length;
    cost->length_px += piece_length;
  }
}

void DirectionalChamferMap::AppendPieces(const Eigen::Vector2d& a, const Eigen::Vector2d& b, int channel, std::vector<Piece>* pieces) const {
  const double length = (b - a).norm();
  if (!(length >= 0.5)) return;
  const int n = std::max(1, static_cast<int>(std::ceil(length / options_.max_piece_px)));
  const Eigen::Vector2d step = (b - a) / n;
  for (int k = 0; k < n; ++k) pieces->push_back({a + k * step, a + (k + 1) * step, length / n, channel});
}

void DirectionalChamferMap::AddPiecesCost(const Piece* pieces, size_t count, const Eigen::Vector2d& offset, ChamferCost* cost) const {
  const double xmax = width_ - 1, ymax = height_ - 1;
  for (size_t i = 0; i < count; ++i) {
    const Piece& p = pieces[i];
    Eigen::Vector2d a = p.a + offset, b = p.b + offset;
    double length = p.length;
    const bool inside = a.x() >= 0 && a.y() >= 0 && b.x() >= 0 && b.y() >= 0 && a.x() <= xmax && b.x() <= xmax && a.y() <= ymax && b.y() <= ymax;
    if (!inside) {
      if (!ClipSegment(width_, height_, &a, &b)) continue;
      length = (b - a).norm();
      if (length < 0.5) continue;
    }
    int npix = 0;
    const double sum = PieceSum(a, b, p.channel, &npix);
    if (npix <= 0) continue;
    cost->sum += sum / npix * length;
    cost->length_px += length;
  }
}

void DirectionalChamferMap::AddSegmentCostBruteForce(const Eigen::Vector2d& a0, const Eigen::Vector2d& b0, int channel, ChamferCost* cost) const {
  Eigen::Vector2d a = a0, b = b0;
  if (!ClipSegment(width_, height_, &a, &b)) return;
  const double length = (b - a).norm();
  if (length < 0.5) return;
  const int samples = static_cast<int>(std::ceil(length)) + 1;
  double sum = 0;
  for (int k = 0; k < samples; ++k) {
    const Eigen::Vector2d p = a + (b - a) * (static_cast<double>(k) / (samples - 1));
    sum += Distance(std::clamp(RoundToInt(p.x()), 0, width_ - 1), std::clamp(RoundToInt(p.y()), 0, height_ - 1), channel);
  }
  cost->sum += sum / samples * length;
  cost->length_px += length;
}

}  // namespace geoloc
