#pragma once
// Internal to localization/ (includes Ceres; not installed): the 6x6 covariance of [w, C] of a pose refinement whose
// parameter blocks are w (rotation perturbation in map axes, cam_from_map = R0 exp([w]x)) and C (camera centre),
// scaled by the residual variance sigma2. Shared by the ground and overhead localizers.
#include <Eigen/Core>
#include <ceres/ceres.h>

namespace geoloc::internal {

// False (and `covariance` untouched) when Ceres cannot compute it, e.g. a rank-deficient problem.
inline bool ComputePoseCovariance(ceres::Problem* problem, const double* w, const double* c, double sigma2,
                                  const ceres::Covariance::Options& options, Eigen::Matrix<double, 6, 6>* covariance) {
  ceres::Covariance cov(options);
  const std::vector<std::pair<const double*, const double*>> blocks = {{w, w}, {w, c}, {c, c}};
  if (!cov.Compute(blocks, problem)) return false;
  double ww[9], wc[9], cc[9];
  cov.GetCovarianceBlock(w, w, ww);
  cov.GetCovarianceBlock(w, c, wc);
  cov.GetCovarianceBlock(c, c, cc);
  covariance->setZero();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      (*covariance)(i, j) = ww[3 * i + j];
      (*covariance)(i, 3 + j) = wc[3 * i + j];
      (*covariance)(3 + j, i) = wc[3 * i + j];
      (*covariance)(3 + i, 3 + j) = cc[3 * i + j];
    }
  }
  *covariance *= sigma2;
  return true;
}

}  // namespace geoloc::internal
