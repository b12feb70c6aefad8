#include "formats/geodesy/similarity_fit.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <random>

#include "formats/core/error.h"

namespace geoloc {

bool SimilarityFitOptions::Check() const {
  if (!(inlier_threshold_m > 0)) throw InputError("similarity fit", "inlier_threshold_m", FormatValue(inlier_threshold_m), "expected > 0 metres");
  if (max_iterations < 1) throw InputError("similarity fit", "max_iterations", std::to_string(max_iterations), "expected >= 1");
  if (!(confidence > 0 && confidence < 1)) throw InputError("similarity fit", "confidence", FormatValue(confidence), "expected in (0, 1)");
  if (min_inliers < 3) throw InputError("similarity fit", "min_inliers", std::to_string(min_inliers), "expected >= 3");
  return true;
}

bool FitSimilarity(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                   const std::vector<double>& weights, bool estimate_scale, Sim3d* out) {
  const size_t n = src.size();
  if (n < 3 || dst.size() != n) return false;
  double wsum = 0;
  Eigen::Vector3d cs = Eigen::Vector3d::Zero(), cd = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    wsum += w;
    cs += w * src[i];
    cd += w * dst[i];
  }
  if (!(wsum > 0)) return false;
  cs /= wsum;
  cd /= wsum;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  double var_src = 0;
  for (size_t i = 0; i < n; ++i) {
    const double w = (weights.empty() ? 1.0 : weights[i]) / wsum;
    const Eigen::Vector3d a = src[i] - cs, b = dst[i] - cd;
    cov += w * b * a.transpose();
    var_src += w * a.squaredNorm();
  }
  if (!(var_src > 1e-18)) return false;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  if (sv[1] < 1e-10 * std::max(sv[0], 1e-300)) return false;  // collinear points: rotation about their line is free
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) d(2, 2) = -1;
  const Eigen::Matrix3d r = svd.matrixU() * d * svd.matrixV().transpose();
  const double s = estimate_scale ? (sv.asDiagonal() * d).trace() / var_src : 1.0;
  if (!(s > 0) || !std::isfinite(s)) return false;
  *out = Sim3d(s, Eigen::Quaterniond(r), cd - s * (r * cs));
  return true;
}

SimilarityFitResult FitSimilarityRansac(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                                        const std::vector<double>& weights, const SimilarityFitOptions& o) {
  o.Check();
  if (src.size() != dst.size()) throw InputError("similarity fit", "points", std::to_string(src.size()) + " vs " + std::to_string(dst.size()), "expected as many source as target points");
  if (!weights.empty() && weights.size() != src.size()) throw InputError("similarity fit", "weights", std::to_string(weights.size()), "expected one per point or none");
  for (size_t i = 0; i < src.size(); ++i) {
    if (!src[i].allFinite() || !dst[i].allFinite()) throw InputError("similarity fit", "point " + std::to_string(i), "non-finite", "expected finite coordinates");
    if (!weights.empty() && !(weights[i] > 0 && std::isfinite(weights[i]))) throw InputError("similarity fit", "weight " + std::to_string(i), FormatValue(weights[i]), "expected > 0");
  }
  SimilarityFitResult best;
  const size_t n = src.size();
  best.inliers.assign(n, false);
  best.residuals_m.assign(n, 0.0);
  if (n < static_cast<size_t>(o.min_inliers)) {
    best.reason = "only " + std::to_string(n) + " points; at least " + std::to_string(o.min_inliers) + " are needed";
    return best;
  }
  auto score = [&](const Sim3d& t, std::vector<bool>* inl, std::vector<double>* res) {
    int count = 0;
    for (size_t i = 0; i < n; ++i) {
      (*res)[i] = (dst[i] - t * src[i]).norm();
      (*inl)[i] = (*res)[i] <= o.inlier_threshold_m;
      count += (*inl)[i];
    }
    return count;
  };
  auto refit = [&](const std::vector<bool>& inl, Sim3d* t) {
    std::vector<Eigen::Vector3d> a, b;
    std::vector<double> w;
    for (size_t i = 0; i < n; ++i) {
      if (!inl[i]) continue;
      a.push_back(src[i]);
      b.push_back(dst[i]);
      if (!weights.empty()) w.push_back(weights[i]);
    }
    return FitSimilarity(a, b, w, o.estimate_scale, t);
  };
  std::mt19937_64 rng(o.seed);
  std::vector<bool> inl(n);
  std::vector<double> res(n);
  int best_count = 0;
  Sim3d best_t;
  int needed = o.max_iterations;
  int it = 0;
  for (; it < std::min(o.max_iterations, needed); ++it) {
    size_t idx[3];
    idx[0] = rng() % n;
    do idx[1] = rng() % n; while (idx[1] == idx[0]);
    do idx[2] = rng() % n; while (idx[2] == idx[0] || idx[2] == idx[1]);
    Sim3d t;
    if (!FitSimilarity({src[idx[0]], src[idx[1]], src[idx[2]]}, {dst[idx[0]], dst[idx[1]], dst[idx[2]]}, {}, o.estimate_scale, &t)) continue;
    int count = score(t, &inl, &res);
    if (count <= best_count) continue;
    // Local optimization: refit on the inliers until the consensus stops growing.
    for (int lo = 0; lo < 10; ++lo) {
      Sim3d t2;
      if (!refit(inl, &t2)) break;
      std::vector<bool> inl2(n);
      std::vector<double> res2(n);
      const int c2 = score(t2, &inl2, &res2);
      if (c2 < count) break;
      const bool grew = c2 > count;
      t = t2, inl = inl2, res = res2, count = c2;
      if (!grew) break;
    }
    best_count = count;
    best_t = t;
    const double ratio = static_cast<double>(count) / static_cast<double>(n);
    const double p_fail = 1.0 - ratio * ratio * ratio;
    needed = p_fail <= 1e-12 ? it + 1 : static_cast<int>(std::ceil(std::log(1 - o.confidence) / std::log(p_fail)));
  }
  best.iterations = it;
  if (best_count < o.min_inliers) {
    best.reason = best_count == 0 ? "no three non-collinear points agree within " + FormatValue(o.inlier_threshold_m) + " m"
                                  : "only " + std::to_string(best_count) + " points agree within " + FormatValue(o.inlier_threshold_m) + " m";
    return best;
  }
  // Final weighted least squares on the consensus set, then the residuals of every point.
  score(best_t, &best.inliers, &best.residuals_m);
  Sim3d final_t = best_t;
  if (refit(best.inliers, &final_t)) best_t = final_t;
  best.num_inliers = score(best_t, &best.inliers, &best.residuals_m);
  if (best.num_inliers < o.min_inliers) {
    best.reason = "the final fit keeps only " + std::to_string(best.num_inliers) + " inliers";
    return best;
  }
  double ss = 0;
  for (size_t i = 0; i < n; ++i) ss += best.inliers[i] ? best.residuals_m[i] * best.residuals_m[i] : 0.0;
  best.rms_m = std::sqrt(ss / best.num_inliers);
  best.target_from_source = best_t;
  best.success = true;
  best.reason = "ok";
  return best;
}

}  // namespace geoloc
