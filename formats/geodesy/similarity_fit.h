#pragma once
// Robust 7-DoF similarity fit between corresponding 3D points (control points, GPS positions): RANSAC over minimal
// 3-point samples with Umeyama's closed form (Umeyama 1991), local optimization by weighted refits on the inliers
// (LO-RANSAC, Chum et al. 2003), and a final weighted least-squares refit. An expected failure (too few points,
// degenerate geometry, no consensus) is a status in the result, not an exception.
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "formats/geometry/rigid3.h"

namespace geoloc {

struct SimilarityFitOptions {
  double inlier_threshold_m = 0.5;  // residual (target units, metres) below which a point is an inlier
  int max_iterations = 1000;        // RANSAC samples at most
  double confidence = 0.9999;       // stop when an all-inlier sample has been drawn with this probability
  int min_inliers = 3;              // fewer inliers is a failure
  bool estimate_scale = true;       // false: a rigid fit (scale 1)
  std::uint64_t seed = 0;           // RANSAC sampling seed (results are deterministic for a seed)
  bool Check() const;               // throws InputError naming the bad field
};

struct SimilarityFitResult {
  bool success = false;
  std::string reason;              // why it failed, or "ok"
  Sim3d target_from_source;        // p_target = s R p_source + t
  std::vector<bool> inliers;       // per point
  std::vector<double> residuals_m; // per point, |target - fit(source)|
  int num_inliers = 0;
  double rms_m = 0;                // RMS residual of the inliers
  int iterations = 0;
};

// Weighted closed-form similarity (or rigid) transform minimizing sum w_i |t_i - (s R s_i + t)|^2. Returns false
// for fewer than 3 points or collinear points.
bool FitSimilarity(const std::vector<Eigen::Vector3d>& source, const std::vector<Eigen::Vector3d>& target,
                   const std::vector<double>& weights, bool estimate_scale, Sim3d* target_from_source);

// `weights` may be empty (all 1) or one per point (e.g. 1 / sigma^2 of a GPS position).
SimilarityFitResult FitSimilarityRansac(const std::vector<Eigen::Vector3d>& source,
                                        const std::vector<Eigen::Vector3d>& target, const std::vector<double>& weights,
                                        const SimilarityFitOptions& options);

}  // namespace geoloc
