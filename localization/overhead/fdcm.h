#pragma once
// Fast Directional Chamfer Matching (Liu, Tuzel, Veeraraghavan, Chellappa, CVPR 2010): the directional distance
// of a template of line segments to an image's oriented edges, with the cost of each segment in O(1).
//
// The image's edges (line segments, pixels) are rasterized into `num_orientations` channels over [0, pi). Per
// channel a Euclidean distance transform, truncated at `truncation_px`; then the 3D distance transform over
// (x, y, orientation): DT3(x, i) = min_j DT(x, j) + lambda * |phi_i - phi_j| (circular), computed by forward and
// backward passes along the orientation axis; then, per channel, cumulative sums of DT3 along the family of
// parallel digital lines of that channel's direction. A template segment is quantized to its channel and the sum
// of DT3 over its pixels is the difference of two cumulative sums. Long template segments are cut into pieces of
// at most `max_piece_px` so that the digital line of the channel (its centre direction, at most half a channel
// from the segment's) stays within ~1 px of the true segment.
#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <vector>

namespace geoloc {

struct Segment2d {
  Eigen::Vector2d a = Eigen::Vector2d::Zero(), b = Eigen::Vector2d::Zero();  // pixels
  double Length() const { return (b - a).norm(); }
  double Angle() const;  // direction in [0, pi), radians, image axes (x right, y down)
};

struct FdcmOptions {
  int num_orientations = 36;           // channels over [0, pi) (5 deg: a 30 px piece drifts <= 1.3 px)
  double truncation_px = 20;           // distances are truncated here (cost of a template pixel far from any edge)
  double orientation_cost_px = 12;     // lambda: cost per radian of orientation difference, px
  double max_piece_px = 30;            // template segments are cut into pieces of at most this length
  void Check() const;                  // throws InputError naming the bad field
};

// The cost of a template placed in the image: the mean directional distance (px) over the template length that
// falls inside the image, and that length.
struct ChamferCost {
  double sum = 0;        // sum over pieces of length x mean DT3, px^2
  double length_px = 0;  // template length inside the image
  double Mean(double truncation_px) const { return length_px > 0 ? sum / length_px : truncation_px; }
  // The mean with less than `min_length_px` of template in view padded with the truncation cost, so that a
  // placement seeing little of the template cannot score well by chance.
  double PaddedMean(double truncation_px, double min_length_px) const {
    return (sum + truncation_px * std::max(0.0, min_length_px - length_px)) / std::max(length_px, min_length_px);
  }
};

class DirectionalChamferMap {
 public:
  DirectionalChamferMap(const std::vector<Segment2d>& edges, int width, int height, const FdcmOptions& options);

  int width() const { return width_; }
  int height() const { return height_; }
  const FdcmOptions& options() const { return options_; }
  int Channel(double angle_rad) const;  // channel of a direction (any angle; taken modulo pi)

  // Adds the cost of segment a->b in `channel` (its quantized direction) to `cost`; O(1) per piece. The part of
  // the segment outside the image is clipped away.
  void AddSegmentCost(const Eigen::Vector2d& a, const Eigen::Vector2d& b, int channel, ChamferCost* cost) const;
  // A template segment cut into its pieces once, for searches that only translate it: AddPiecesCost then costs
  // two look-ups per piece (pieces that leave the image are clipped).
  struct Piece {
    Eigen::Vector2d a, b;
    double length = 0;
    int channel = 0;
  };
  void AppendPieces(const Eigen::Vector2d& a, const Eigen::Vector2d& b, int channel, std::vector<Piece>* pieces) const;
  void AddPiecesCost(const Piece* pieces, size_t count, const Eigen::Vector2d& offset, ChamferCost* cost) const;
  // The same cost by summing DT3 pixel by pixel along the segment (brute-force chamfer matching, for comparison).
  void AddSegmentCostBruteForce(const Eigen::Vector2d& a, const Eigen::Vector2d& b, int channel, ChamferCost* cost) const;
  // DT3 at a pixel (truncated directional distance, px).
  float Distance(int x, int y, int channel) const;
  size_t MemoryBytes() const { return integral_.size() * sizeof(float); }

 private:
  struct Direction {
    bool x_major = true;  // |cos| >= |sin|: the digital lines advance one column per step
    double slope = 0;     // dy/dx (x-major) or dx/dy (y-major)
    std::vector<int> offset;  // round(m * slope) for every major coordinate m: the digital line through the origin
  };
  float Integral(int x, int y, int channel) const {
    return integral_[(static_cast<size_t>(channel) * static_cast<size_t>(height_) + static_cast<size_t>(y)) * static_cast<size_t>(width_) + static_cast<size_t>(x)];
  }
  // The predecessor of (x, y) on the digital line of `channel` through it; false outside the image.
  bool Predecessor(int x, int y, int channel, int* px, int* py) const;
  // Sum of DT3 over the pixels of the digital line of `channel` from the pixel of `a` to the major-axis coordinate
  // of `b`, and the number of pixels.
  double PieceSum(const Eigen::Vector2d& a, const Eigen::Vector2d& b, int channel, int* num_pixels) const;

  int width_ = 0, height_ = 0;
  FdcmOptions options_;
  std::vector<Direction> directions_;
  std::vector<float> integral_;  // per channel, cumulative DT3 along its digital lines, row-major
};

// Clips segment a->b to the rectangle [0, width-1] x [0, height-1] (Liang-Barsky). False if nothing is left.
bool ClipSegment(double width, double height, Eigen::Vector2d* a, Eigen::Vector2d* b);

}  // namespace geoloc
