#include "localization/overhead/overhead_localizer.h"
#include "localization/ground/pose_covariance.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <stdexcept>
#include <utility>
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc/fast_line_detector.hpp>
#include <cstdio>
#include <cstdlib>
#include <sstream>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/features/features.h"
#include "formats/geometry/angles.h"
#include "formats/geometry/polygon2.h"

namespace geoloc {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kTwoPi = 2 * kPi;

constexpr double kMinWallTopM = 0.5;  // shorter pieces of wall top (what the levels above leave) are dropped, metres
constexpr double kOwnTopM = 0.15;  // a wall top whose outline is farther than this from its level keeps its own height, metres
constexpr double kMaxTopRiseM = 1.0;  // a wall whose outline rises more than this above a level has no top there, metres
constexpr double kTopSampleM = 0.25;  // spacing of the outline-top test along a wall, metres
constexpr double kFacadeShiftMinPx = 400.0;  // facade_shift_retry: facades in view (detail px) ...
constexpr double kFacadeShiftMaxM = 3.0;     // ... and the largest move it tries, metres
constexpr double kCornerThroughM = 2.0;  // a map corner farther than this from both ends of one of its walls is a T-junction, metres
constexpr double kFaceMarginM = 0.5;  // a facade is seen when the camera is this far out of its plane on its outer side, metres
constexpr double kFacadeMinPx = 25.0;  // ... and its top and bottom project this far apart (detail px): no sliver seen edge-on

double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

double WrapTwoPi(double a) {
  a = std::fmod(a, kTwoPi);
  return a < 0 ? a + kTwoPi : a;
}
double AngleDiff(double a, double b) {  // |a - b| on the circle, radians
  const double d = WrapTwoPi(a - b);
  return std::min(d, kTwoPi - d);
}

// Map x, y -> nadir camera x, y (before division by depth): the top-left 2x2 of NadirMapFromCam(yaw)^T.
Eigen::Matrix2d NadirA(double yaw) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  Eigen::Matrix2d a;
  a << c, s, s, -c;
  return a;
}

std::string Fmt(double v, int decimals = 2) { return FormatFixed(v, decimals); }

LocalizationResult& Fail(LocalizationResult& r, const std::string& reason) {
  r.localized = false;
  r.status = "not_localized";
  r.reason = reason;
  return r;
}

// Which side of a level segment the building is on. A ground scanner sees a wall from outside, but a fitted plane
// has no orientation: rays from just off the segment's middle cross the level's other segments an odd number of
// times from inside a closed footprint (even-odd rule). A gap in the scanned outline lets some rays out, a
// neighbouring building adds two crossings: seven rays per side vote. Returns the outward unit normal, or zero
// when the vote is unclear.
Eigen::Vector2d OutwardNormal(const LevelSegment& s, const std::vector<const LevelSegment*>& level) {
  const Eigen::Vector2d e = s.b - s.a;
  if (e.norm() <= 0) return Eigen::Vector2d::Zero();
  const Eigen::Vector2d n = Eigen::Vector2d(-e.y(), e.x()).normalized();
  const Eigen::Vector2d mid = 0.5 * (s.a + s.b);
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> others;
  for (const LevelSegment* o : level) {
    if (o != &s) others.emplace_back(o->a, o->b);
  }
  int odd[2] = {0, 0};
  for (int side = 0; side < 2; ++side) {
    const Eigen::Vector2d ns = side == 0 ? n : Eigen::Vector2d(-n);
    const Eigen::Vector2d origin = mid + 0.3 * ns;
    for (int k = -3; k <= 3; ++k) odd[side] += RayCrossings(origin, Eigen::Rotation2Dd(k * 20.0 * kPi / 180) * ns, others) % 2;
  }
  if (odd[0] >= 5 && odd[1] <= 2) return -n;  // the inside is on the +n side
  if (odd[1] >= 5 && odd[0] <= 2) return n;
  return Eigen::Vector2d::Zero();
}

// The camera (centre xy) sees the outer face of a wall through `on_wall` with outward normal `outward` (zero:
// unknown, never seen).
bool FaceSeen(const Eigen::Vector2d& outward, const Eigen::Vector2d& on_wall, const Eigen::Vector2d& camera_xy) {
  return outward.squaredNorm() > 0.5 && outward.dot(camera_xy - on_wall) > kFaceMarginM;
}

}  // namespace

double ChiSquareQuantile(int dof, double p) {
  if (dof < 1 || dof > 3 || !(p > 0 && p < 1)) throw InputError("ChiSquareQuantile", "dof, p", std::to_string(dof) + ", " + Fmt(p, 4), "expected dof 1-3, p in (0, 1)");
  const auto cdf = [dof](double x) {
    if (dof == 1) return std::erf(std::sqrt(x / 2));
    if (dof == 2) return 1 - std::exp(-x / 2);
    return std::erf(std::sqrt(x / 2)) - std::sqrt(2 * x / kPi) * std::exp(-x / 2);
  };
  double lo = 0, hi = 200;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    (cdf(mid) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

namespace {

// A known pose to compare with in the --debug-dir output (diagnosis of synthetic scenes):
// GEOLOC_DEBUG_POSE="qw,qx,qy,qz,tx,ty,tz" (cam_from_map).
std::optional<Rigid3d> DebugTruthPose() {
  const char* text = std::getenv("GEOLOC_DEBUG_POSE");
  double v[7];
  if (!text || std::sscanf(text, "%lf,%lf,%lf,%lf,%lf,%lf,%lf", v, v + 1, v + 2, v + 3, v + 4, v + 5, v + 6) != 7) return std::nullopt;
  return Rigid3d(Eigen::Quaterniond(v[0], v[1], v[2], v[3]), Eigen::Vector3d(v[4], v[5], v[6]));
}

// A camera pose hypothesis of the chamfer search.
struct Hypothesis {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
  double yaw = 0, z = 0, cost = 0;
};

// ---- 6-DoF bundle adjustment of one overhead image ----
// Parameters as in the ground localizer's RefinePose: cam_from_map rotation R0 exp([w]x), camera centre C
// (metres, map frame), and a focal-length factor (held constant unless asked). Residuals, px: corner
// reprojection; distance of image segment points to the projected line of their map wall top; and the gimbal
// attitude prior (tilt and yaw of the camera axes, scaled by their sigmas so that 1 unit = 1 sigma).
constexpr size_t kMaxParams = 12;

// Models with separate fx, fy (both scale with the focal factor); the others have one f.
bool HasTwoFocals(CameraModelId id) { return id == CameraModelId::kPinhole || id == CameraModelId::kOpenCV || id == CameraModelId::kFullOpenCV; }

Camera WithFocalFactor(const Camera& camera, double factor) { return camera.WithFocalScaled(factor); }

template <typename T>
void ProjectWithFocal(const Camera& camera, const Eigen::Matrix3d& r0, const T* w, const T* c, const T* focal, const Eigen::Vector3d& x,
                      T* px, T* py, bool* in_front) {
  const T d[3] = {T(x.x()) - c[0], T(x.y()) - c[1], T(x.z()) - c[2]};
  T rd[3];
  ceres::AngleAxisRotatePoint(w, d, rd);
  T p[3];
  for (int i = 0; i < 3; ++i) p[i] = T(r0(i, 0)) * rd[0] + T(r0(i, 1)) * rd[1] + T(r0(i, 2)) * rd[2];
  *in_front = p[2] > T(1e-9);
  if (!*in_front) return;
  T params[kMaxParams];
  for (size_t i = 0; i < camera.params.size(); ++i) params[i] = T(camera.params[i]);
  params[0] *= focal[0];
  if (HasTwoFocals(camera.model_id)) params[1] *= focal[0];
  ImgFromCam(camera.model_id, params, p[0] / p[2], p[1] / p[2], px, py);
}

struct CornerCost {
  CornerCost(const Camera& cam, const Eigen::Matrix3d& r0, const Eigen::Vector2d& xy, const Eigen::Vector3d& x) : cam_(cam), r0_(r0), xy_(xy), x_(x) {}
  template <typename T>
  bool operator()(const T* w, const T* c, const T* f, T* residual) const {
    T x, y;
    bool ok = false;
    ProjectWithFocal(cam_, r0_, w, c, f, x_, &x, &y, &ok);
    if (!ok) {
      residual[0] = residual[1] = T(1e3);
      return true;
    }
    residual[0] = x - T(xy_.x());
    residual[1] = y - T(xy_.y());
    return true;
  }
  const Camera& cam_;
  Eigen::Matrix3d r0_;
  Eigen::Vector2d xy_;
  Eigen::Vector3d x_;
};

struct LineCost {
  LineCost(const Camera& cam, const Eigen::Matrix3d& r0, const Eigen::Vector2d& e, const Eigen::Vector3d& a, const Eigen::Vector3d& b)
      : cam_(cam), r0_(r0), e_(e), a_(a), b_(b) {}
  template <typename T>
  bool operator()(const T* w, const T* c, const T* f, T* residual) const {
    T ax, ay, bx, by;
    bool oka = false, okb = false;
    ProjectWithFocal(cam_, r0_, w, c, f, a_, &ax, &ay, &oka);
    ProjectWithFocal(cam_, r0_, w, c, f, b_, &bx, &by, &okb);
    if (!oka || !okb) {
      residual[0] = T(1e3);
      return true;
    }
    const T dx = bx - ax, dy = by - ay;
    const T len = ceres::sqrt(dx * dx + dy * dy) + T(1e-12);
    residual[0] = ((T(e_.x()) - ax) * dy - (T(e_.y()) - ay) * dx) / len;
    return true;
  }
  const Camera& cam_;
  Eigen::Matrix3d r0_;
  Eigen::Vector2d e_;
  Eigen::Vector3d a_, b_;
};

// The gimbal prior. The tilt is that of gravity in the camera frame (what the gimbal's accelerometers measure: a
// yaw error of its compass turns the camera about the vertical and leaves it unchanged); the yaw that of the
// camera's x axis in the map frame.
struct AttitudePriorCost {
  AttitudePriorCost(const Eigen::Matrix3d& r0, const Eigen::Matrix3d& map_from_cam_prior, double tilt_sigma_rad, double yaw_sigma_rad, bool with_yaw)
      : r0_(r0), r0t_(r0.transpose()), prior_(map_from_cam_prior), tilt_sigma_(tilt_sigma_rad), yaw_sigma_(yaw_sigma_rad), with_yaw_(with_yaw) {}
  template <typename T>
  bool operator()(const T* w, T* residual) const {
    // cam_from_map = R0 exp([w]x): gravity (map -z) in the camera frame.
    const T down[3] = {T(0), T(0), T(-1)};
    T v[3];
    ceres::AngleAxisRotatePoint(w, down, v);
    const Eigen::Vector3d g_prior = prior_.transpose() * Eigen::Vector3d(0, 0, -1);
    for (int i = 0; i < 2; ++i) {
      const T g = T(r0_(i, 0)) * v[0] + T(r0_(i, 1)) * v[1] + T(r0_(i, 2)) * v[2];
      residual[i] = (g - T(g_prior(i))) / T(tilt_sigma_);
    }
    if (with_yaw_) {
      // map_from_cam = exp(-[w]x) R0^T: the camera's x axis in the map frame.
      const T mw[3] = {-w[0], -w[1], -w[2]};
      const Eigen::Vector3d x0 = r0t_.col(0);
      const T xc[3] = {T(x0.x()), T(x0.y()), T(x0.z())};
      T x[3];
      ceres::AngleAxisRotatePoint(mw, xc, x);
      const Eigen::Vector3d xp = prior_.col(0);
      const T cross = x[0] * T(xp.y()) - x[1] * T(xp.x()), dot = x[0] * T(xp.x()) + x[1] * T(xp.y());
      residual[2] = ceres::atan2(cross, dot) / T(yaw_sigma_);
    } else {
      residual[2] = T(0);
    }
    return true;
  }
  Eigen::Matrix3d r0_, r0t_, prior_;
  double tilt_sigma_, yaw_sigma_;
  bool with_yaw_;
};

// The altitude prior: (camera z - prior z) / sigma.
struct HeightPriorCost {
  HeightPriorCost(double z, double sigma) : z_(z), sigma_(sigma) {}
  template <typename T>
  bool operator()(const T* c, T* residual) const {
    residual[0] = (c[2] - T(z_)) / T(sigma_);
    return true;
  }
  double z_, sigma_;
};

struct HeightPrior {
  double z_m = 0, sigma_m = 1;
};

// The camera's focal length as known beforehand: the factor on it is 1 with this relative 1-sigma.
struct FocalPriorCost {
  explicit FocalPriorCost(double sigma) : sigma_(sigma) {}
  template <typename T>
  bool operator()(const T* f, T* residual) const {
    residual[0] = (f[0] - T(1.0)) / T(sigma_);
    return true;
  }
  double sigma_;
};

struct BaObservations {
  std::vector<Eigen::Vector2d> corner_xy;
  std::vector<Eigen::Vector3d> corner_x;
  std::vector<Eigen::Vector2d> line_e;
  std::vector<Eigen::Vector3d> line_a, line_b;
};

// Returns false if the solver fails. `covariance` (null: not computed): of [w, C] as in LocalizationResult, scaled by the residual
// variance of the image observations; with `jackknife_centre_cov`, the centre's delete-one-correspondence jackknife
// covariance, and the reported centre covariance widened to cover it.
bool AdjustOverheadPose(const Camera& camera, const BaObservations& obs, const std::optional<Eigen::Matrix3d>& attitude_prior,
                        bool prior_has_yaw, double tilt_sigma_rad, double yaw_sigma_rad, const HeightPrior& height_prior, double loss_px,
                        bool refine_focal, Rigid3d* cam_from_map, double* focal_factor, Eigen::Matrix<double, 6, 6>* covariance,
                        bool* has_covariance, double map_sigma_m = 0, Eigen::Matrix3d* jackknife_centre_cov = nullptr,
                        double focal_prior_sigma = 0, double* focal_sigma = nullptr) {
  if (has_covariance) *has_covariance = false;
  const Eigen::Matrix3d r0 = cam_from_map->rotation.toRotationMatrix();
  double w[3] = {0, 0, 0};
  const Eigen::Vector3d c0 = cam_from_map->InverseTranslation();
  double c[3] = {c0.x(), c0.y(), c0.z()};
  double f[1] = {*focal_factor};
  // The residuals: corners, line points (each weighted by line_weight(i), 1 = as a point), the gimbal attitude and
  // the altitude (XMP, GPS or --altitude) with its sigma: it holds the height where the image alone cannot (a single
  // corner and the two walls through it fix the directions, not the scale).
  const auto add_residuals_to = [&](ceres::Problem* p, const std::function<double(size_t)>& corner_weight, const std::function<double(size_t)>& line_weight,
                                    double* pw, double* pc, double* pf) {
    for (size_t i = 0; i < obs.corner_xy.size(); ++i) {
      const double weight = corner_weight(i);
      if (weight == 0) continue;
      ceres::LossFunction* loss = new ceres::CauchyLoss(loss_px);
      if (weight != 1.0) loss = new ceres::ScaledLoss(loss, weight, ceres::TAKE_OWNERSHIP);
      p->AddResidualBlock(new ceres::AutoDiffCostFunction<CornerCost, 2, 3, 3, 1>(new CornerCost(camera, r0, obs.corner_xy[i], obs.corner_x[i])),
                          loss, pw, pc, pf);
    }
    for (size_t i = 0; i < obs.line_e.size(); ++i) {
      const double weight = line_weight(i);
      if (weight == 0) continue;
      ceres::LossFunction* loss = new ceres::CauchyLoss(loss_px);
      if (weight != 1.0) loss = new ceres::ScaledLoss(loss, weight, ceres::TAKE_OWNERSHIP);
      p->AddResidualBlock(new ceres::AutoDiffCostFunction<LineCost, 1, 3, 3, 1>(new LineCost(camera, r0, obs.line_e[i], obs.line_a[i], obs.line_b[i])), loss,
                          pw, pc, pf);
    }
    if (attitude_prior) {
      p->AddResidualBlock(new ceres::AutoDiffCostFunction<AttitudePriorCost, 3, 3>(
                              new AttitudePriorCost(r0, *attitude_prior, tilt_sigma_rad, yaw_sigma_rad, prior_has_yaw)),
                          nullptr, pw);
    }
    p->AddResidualBlock(new ceres::AutoDiffCostFunction<HeightPriorCost, 1, 3>(new HeightPriorCost(height_prior.z_m, height_prior.sigma_m)), nullptr, pc);
    if (!refine_focal) {
      p->SetParameterBlockConstant(pf);
    } else if (focal_prior_sigma > 0) {
      p->AddResidualBlock(new ceres::AutoDiffCostFunction<FocalPriorCost, 1, 1>(new FocalPriorCost(focal_prior_sigma)), nullptr, pf);
    }
  };
  const auto add_residuals = [&](ceres::Problem* p, const std::function<double(size_t)>& corner_weight, const std::function<double(size_t)>& line_weight) {
    add_residuals_to(p, corner_weight, line_weight, w, c, f);
  };
  ceres::Problem problem;
  add_residuals(&problem, [](size_t) { return 1.0; }, [](size_t) { return 1.0; });
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 50;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  if (!summary.IsSolutionUsable()) return false;
  const Eigen::Vector3d wv(w[0], w[1], w[2]);
  const Eigen::Quaterniond dq = wv.norm() > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(wv.norm(), wv.normalized())) : Eigen::Quaterniond::Identity();
  const Eigen::Quaterniond r = (cam_from_map->rotation * dq).normalized();
  const Eigen::Vector3d centre(c[0], c[1], c[2]);
  *cam_from_map = Rigid3d(r, -(r * centre));
  *focal_factor = f[0];
  if (covariance == nullptr || has_covariance == nullptr) return true;  // an intermediate round: no covariance wanted
  // Covariance at the solution: the variance of the image residuals (inliers of the loss).
  double sq = 0;
  int n = 0;
  {
    std::vector<double> residuals;
    ceres::Problem::EvaluateOptions eo;
    eo.apply_loss_function = false;
    problem.Evaluate(eo, nullptr, &residuals, nullptr, nullptr);
    const size_t image_residuals = 2 * obs.corner_xy.size() + obs.line_e.size();
    for (size_t i = 0; i < std::min(image_residuals, residuals.size()); ++i) {
      if (std::abs(residuals[i]) < 3 * loss_px) {
        sq += residuals[i] * residuals[i];
        ++n;
      }
    }
  }
  if (n <= 6) return true;
  const double sigma2 = std::max(1e-4, sq / std::max(1, n - 6 - (refine_focal ? 1 : 0)));  // px^2 (at least 0.01 px)
  // The points sampled along one map line share its errors (the map's wall position and height, the edge the line
  // detector found): they are not independent observations. In the covariance each map line weighs as two points
  // (its ends) at most; the estimate above weighs every point alike. (Without it the reported sigmas were 3x too
  // small in the median on the benchmark scenes, error / largest sigma.)
  std::map<std::array<double, 6>, int> points_per_line;
  const auto line_key = [&](size_t i) {
    return std::array<double, 6>{obs.line_a[i].x(), obs.line_a[i].y(), obs.line_a[i].z(), obs.line_b[i].x(), obs.line_b[i].y(), obs.line_b[i].z()};
  };
  for (size_t i = 0; i < obs.line_e.size(); ++i) ++points_per_line[line_key(i)];
  // Each image residual has the variance of the image residuals (sigma2, px^2) plus the map's own: map_sigma_m at
  // the observation's depth. The priors keep their own sigmas: scaling the whole covariance by sigma2 (as before)
  // scaled them too, and an altitude stated at 0.3 m held the height to 0.3 m x the residual RMS in px (0.1 m at
  // 0.3 px RMS: the low views' heights were reported 3-10x too precise).
  const double focal_px = camera.MeanFocalLength() * f[0];
  const auto variance_at = [&](const Eigen::Vector3d& x_map) {
    const double depth = (*cam_from_map * x_map).z();
    const double map_px = depth > 0 ? map_sigma_m * focal_px / depth : 0.0;
    return sigma2 + map_px * map_px;
  };
  ceres::Problem cov_problem;
  add_residuals(&cov_problem, [&](size_t i) { return 1.0 / variance_at(obs.corner_x[i]); },
                [&](size_t i) { return std::min(1.0, 2.0 / points_per_line[line_key(i)]) / variance_at(0.5 * (obs.line_a[i] + obs.line_b[i])); });
  ceres::Covariance::Options copt;
  copt.algorithm_type = ceres::DENSE_SVD;
  if (!internal::ComputePoseCovariance(&cov_problem, w, c, 1.0, copt, covariance)) return true;
  *has_covariance = true;
  // (With the focal free the pose's covariance above is its marginal over the focal: Ceres inverts the whole
  // information matrix.) The focal factor's own sigma:
  if (focal_sigma != nullptr && refine_focal) {
    ceres::Covariance focal_cov(copt);
    const std::vector<std::pair<const double*, const double*>> block = {{f, f}};
    double variance = std::numeric_limits<double>::quiet_NaN();
    if (focal_cov.Compute(block, &cov_problem)) focal_cov.GetCovarianceBlock(f, f, &variance);
    *focal_sigma = std::sqrt(variance);
  }
  if (jackknife_centre_cov != nullptr) {
    // The delete-one-group jackknife of the centre (Efron & Tibshirani 1993, ch. 11): the pose re-solved without
    // each corner and without each map line (all its points: they share its errors), from the solution. Where one
    // correspondence is wrong (a corner at the image border, a wall top matched to a parallel edge) and the rest
    // fit it, the model covariance above cannot see it; the spread of the re-solved centres does:
    // (n - 1) / n sum (c_i - mean)(c_i - mean)^T.
    std::vector<int> line_unit(obs.line_e.size());
    std::map<std::array<double, 6>, int> unit_of_line;
    for (size_t i = 0; i < obs.line_e.size(); ++i) {
      line_unit[i] = unit_of_line.try_emplace(line_key(i), static_cast<int>(obs.corner_xy.size() + unit_of_line.size())).first->second;
    }
    const int units = static_cast<int>(obs.corner_xy.size() + unit_of_line.size());
    std::vector<Eigen::Vector3d> centres;
    for (int u = 0; u < units; ++u) {
      double wu[3] = {w[0], w[1], w[2]}, cu[3] = {c[0], c[1], c[2]}, fu[1] = {f[0]};
      ceres::Problem pu;
      add_residuals_to(&pu, [&](size_t i) { return static_cast<int>(i) == u ? 0.0 : 1.0; }, [&](size_t i) { return line_unit[i] == u ? 0.0 : 1.0; }, wu, cu, fu);
      ceres::Solver::Summary su;
      ceres::Solve(options, &pu, &su);
      if (su.IsSolutionUsable()) centres.emplace_back(cu[0], cu[1], cu[2]);
    }
    jackknife_centre_cov->setZero();
    if (centres.size() >= 2) {
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (const Eigen::Vector3d& x : centres) mean += x;
      mean /= static_cast<double>(centres.size());
      for (const Eigen::Vector3d& x : centres) *jackknife_centre_cov += (x - mean) * (x - mean).transpose();
      *jackknife_centre_cov *= static_cast<double>(centres.size() - 1) / static_cast<double>(centres.size());
    }
    // The reported centre covariance covers both: the model's plus what the jackknife finds beyond it (the positive
    // part of their difference; a PSD term on the centre block keeps the whole 6x6 PSD).
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> beyond(*jackknife_centre_cov - covariance->block<3, 3>(3, 3));
    const Eigen::Vector3d excess = beyond.eigenvalues().cwiseMax(0.0);
    covariance->block<3, 3>(3, 3) += beyond.eigenvectors() * excess.asDiagonal() * beyond.eigenvectors().transpose();
  }
  return true;
}

}  // namespace

Eigen::Matrix3d NadirMapFromCam(double yaw_rad) {
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  Eigen::Matrix3d r;
  r << c, s, 0, s, -c, 0, 0, 0, -1;
  return r;
}

void OverheadLocalizerOptions::Check() const {
  const auto bad = [](const std::string& f, double v, const std::string& e) { throw InputError("overhead options", f, Fmt(v, 4), e); };
  if (strategy != "multi-level" && strategy != "single-scale") throw InputError("overhead options", "strategy", strategy, "expected multi-level or single-scale");
  if (detail_size_px < 200 || detail_size_px > 20000) bad("detail_size_px", detail_size_px, "expected 200-20000");
  if (working_size_px < 100 || working_size_px > detail_size_px) bad("working_size_px", working_size_px, "expected 100 to detail_size_px");
  if (!(min_segment_px >= 2)) bad("min_segment_px", min_segment_px, "expected >= 2");
  if (min_image_segments < 1) bad("min_image_segments", min_image_segments, "expected >= 1");
  if (verify_hypotheses < 1) bad("verify_hypotheses", verify_hypotheses, "expected >= 1");
  if (verify_hypotheses_no_gps < 1) bad("verify_hypotheses_no_gps", verify_hypotheses_no_gps, "expected >= 1");
  if (!(verify_cost_margin >= 0)) bad("verify_cost_margin", verify_cost_margin, "expected >= 0");
  if (!(verify_cost_margin_px >= 0)) bad("verify_cost_margin_px", verify_cost_margin_px, "expected >= 0");
  if (!(min_facade_share >= 0 && min_facade_share <= 1)) bad("min_facade_share", min_facade_share, "expected [0, 1]");
  if (!(min_facade_view_px >= 0)) bad("min_facade_view_px", min_facade_view_px, "expected >= 0");
  if (!(single_corner_facade_share >= 0 && single_corner_facade_share <= 1)) bad("single_corner_facade_share", single_corner_facade_share, "expected [0, 1]");
  if (!(gps_decides_max_sigmas >= 0 && gps_decides_max_sigmas <= 5)) bad("gps_decides_max_sigmas", gps_decides_max_sigmas, "expected [0, 5]");
  if (!(gps_decides_max_tilt_sigmas >= 0)) bad("gps_decides_max_tilt_sigmas", gps_decides_max_tilt_sigmas, "expected >= 0");
  if (!(few_corners_max_tilt_sigmas >= 0)) bad("few_corners_max_tilt_sigmas", few_corners_max_tilt_sigmas, "expected >= 0");
  if (!(max_rms_facades_confirm_px > 0)) bad("max_rms_facades_confirm_px", max_rms_facades_confirm_px, "expected > 0 px");
  if (!(max_rms_few_corners_m >= 0 && max_rms_few_corners_m <= 1)) bad("max_rms_few_corners_m", max_rms_few_corners_m, "expected [0, 1] m");
  if (!(min_edge_length >= 0)) bad("min_edge_length", min_edge_length, "expected >= 0");
  fdcm.Check();
  hough.Check();
  if (max_rotation_peaks < 1) bad("max_rotation_peaks", max_rotation_peaks, "expected >= 1");
  if (!(search_sigmas > 0)) bad("search_sigmas", search_sigmas, "expected > 0");
  if (!(search_radius_m >= 0)) bad("search_radius_m", search_radius_m, "expected >= 0");
  if (!(coarse_step_px > 0 && coarse_step_px <= 20)) bad("coarse_step_px", coarse_step_px, "expected (0, 20]");
  if (refine_candidates < 1) bad("refine_candidates", refine_candidates, "expected >= 1");
  if (!(min_template_px >= 0 && min_template_px <= 4)) bad("min_template_px", min_template_px, "expected [0, 4]");
  if (!(min_template_alt_px >= 0 && min_template_alt_px <= 4)) bad("min_template_alt_px", min_template_alt_px, "expected [0, 4]");
  if (!(max_chamfer_px > 0)) bad("max_chamfer_px", max_chamfer_px, "expected > 0");
  if (!(corner_radius_px > 0) || !(corner_inlier_px > 0) || !(corner_end_px > 0)) bad("corner_radius_px", corner_radius_px, "corner radii must be > 0");
  if (!(corner_inlier_m >= 0 && corner_inlier_m <= 1)) bad("corner_inlier_m", corner_inlier_m, "expected [0, 1] m");
  if (min_corners < 4) bad("min_corners", min_corners, "expected >= 4 (a pose has 6 degrees of freedom)");
  if (spread_points_per_wall < 0) bad("spread_points_per_wall", spread_points_per_wall, "expected >= 0 (0: every point)");
  if (!(max_tilt_deg > 0 && max_tilt_deg < 80)) bad("max_tilt_deg", max_tilt_deg, "expected (0, 80)");
  if (!(tilt_sigma_deg > 0 && tilt_sigma_deg <= 10)) bad("tilt_sigma_deg", tilt_sigma_deg, "expected (0, 10] deg");
  if (!(chroma_gain >= 1 && chroma_gain <= 8)) bad("chroma_gain", chroma_gain, "expected [1, 8]");
  if (!(ambiguity_distance_m > 0)) bad("ambiguity_distance_m", ambiguity_distance_m, "expected > 0 m");
  if (!(outrank_corner_ratio == 0 || outrank_corner_ratio >= 1)) bad("outrank_corner_ratio", outrank_corner_ratio, "expected 0 (off) or >= 1");
  if (!(outrank_prior_chi2 >= 0)) bad("outrank_prior_chi2", outrank_prior_chi2, "expected >= 0 (0: off)");
  if (!(map_sigma_m >= 0 && map_sigma_m <= 10)) bad("map_sigma_m", map_sigma_m, "expected [0, 10] m");
  if (!(max_position_sigma_m >= 0)) bad("max_position_sigma_m", max_position_sigma_m, "expected >= 0 m (0: no limit)");
  if (!(extend_segments_px >= 0 && extend_segments_px <= 1000)) bad("extend_segments_px", extend_segments_px, "expected [0, 1000]");
  if (!(prior_gate_probability >= 0 && prior_gate_probability < 1)) bad("prior_gate_probability", prior_gate_probability, "expected [0, 1)");
  if (!(few_corner_prior_gate_probability >= 0 && few_corner_prior_gate_probability < 1)) {
    bad("few_corner_prior_gate_probability", few_corner_prior_gate_probability, "expected [0, 1)");
  }
}

double EstimateGroundZ(const MapPackage& map) {
  std::vector<std::pair<double, double>> z;
  double total = 0;
  for (const VerticalPlane& p : map.planes) {
    if (!std::isfinite(p.z_min_m) || p.num_points <= 0) continue;
    z.emplace_back(p.z_min_m, p.num_points);
    total += p.num_points;
  }
  if (z.empty()) return std::nan("");
  std::sort(z.begin(), z.end());
  double acc = 0;
  for (const auto& [v, w] : z) {
    acc += w;
    if (acc >= 0.5 * total) return v;
  }
  return z.back().first;
}

OverheadPrior MakeOverheadPrior(const ImageGeoTags& tags, const MapPackage& map, const OverheadPriorOptions& o, const FlightLogMatch* flight_log) {
  OverheadPrior p;
  const auto from_log = [flight_log](const char* field) {
    return flight_log && std::find(flight_log->filled.begin(), flight_log->filled.end(), field) != flight_log->filled.end();
  };
  const std::string log_at = flight_log ? " at " + FormatUtcTime(flight_log->capture.time_utc_s) + " (" + (flight_log->from_photo_event ? "the log's photo event, " : "") +
                                               "time sigma " + Fmt(flight_log->time_sigma_s) + " s)"
                                         : std::string();
  p.camera_z_sigma_m = o.altitude_sigma_m;
  p.yaw_sigma_deg = o.yaw_sigma_deg;
  if (flight_log) p.warnings.insert(p.warnings.end(), flight_log->warnings.begin(), flight_log->warnings.end());
  const bool geo = map.georeference.IsGeoreferenced();
  std::optional<Eigen::Vector3d> gps_in_map;
  if (geo && tags.gps_lat_deg && tags.gps_lon_deg) {
    gps_in_map = map.georeference.MapFromGeodetic({*tags.gps_lat_deg, *tags.gps_lon_deg, tags.gps_altitude_m.value_or(0.0)});
  }
  if (o.camera_z_m) {
    p.camera_z_m = *o.camera_z_m;
    p.altitude_source = "--altitude";
  } else if (tags.relative_altitude_m) {
    double takeoff = 0;
    if (o.takeoff_z_m) {
      takeoff = *o.takeoff_z_m;
    } else {
      takeoff = EstimateGroundZ(map);
      if (std::isfinite(takeoff)) {
        p.warnings.push_back("take-off height assumed at the map's ground, z = " + Fmt(takeoff) +
                             " m (the point-weighted median of the wall bottoms); give --takeoff-z if the drone started elsewhere");
      } else {
        takeoff = 0;
        p.warnings.push_back("take-off height assumed at map z = 0 (the map has no walls to find its ground); give --takeoff-z");
      }
    }
    p.camera_z_m = takeoff + *tags.relative_altitude_m;
    if (from_log("RelativeAltitude")) {
      p.camera_z_sigma_m = std::hypot(p.camera_z_sigma_m, flight_log->height_sigma_m);
      p.altitude_source = "flight log height above take-off " + Fmt(*tags.relative_altitude_m) + " m" + log_at + " + take-off z " + Fmt(takeoff) + " m";
    } else {
      p.altitude_source = "XMP RelativeAltitude " + Fmt(*tags.relative_altitude_m) + " m + take-off z " + Fmt(takeoff) + " m";
    }
  } else if (gps_in_map && tags.gps_altitude_m) {
    p.camera_z_m = gps_in_map->z();
    p.camera_z_sigma_m = std::max(o.altitude_sigma_m, 10.0);
    p.altitude_source = "EXIF GPSAltitude through the georeference";
    p.warnings.push_back("altitude from the EXIF GPS height (often metres off); give --altitude or use XMP RelativeAltitude");
  }
  if (o.use_gps && gps_in_map) {
    p.position_xy = gps_in_map->head<2>();
    p.position_sigma_m = std::max(o.min_gps_sigma_m, tags.gps_horizontal_error_m.value_or(5.0));
    if (from_log("GPS position")) {
      p.position_sigma_m = std::hypot(p.position_sigma_m, flight_log->position_sigma_m);
      p.warnings.push_back("GPS position from the flight log" + log_at + ", sigma " + Fmt(p.position_sigma_m, 1) + " m (the aircraft flew at " +
                           Fmt(flight_log->state.horizontal_speed_mps, 1) + " m/s)");
    }
  }
  if (o.use_attitude && tags.gimbal_pitch_deg) {
    const bool yaw = geo && tags.gimbal_yaw_deg.has_value();
    const Eigen::Matrix3d enu_from_cam = EnuFromCamRotation({yaw ? *tags.gimbal_yaw_deg : 0.0, *tags.gimbal_pitch_deg, tags.gimbal_roll_deg.value_or(0.0)});
    Eigen::Matrix3d map_from_enu = Eigen::Matrix3d::Identity();
    if (yaw) {
      const Eigen::Vector3d at = gps_in_map.value_or(Eigen::Vector3d::Zero());
      const Eigen::Matrix3d enu_from_map = map.georeference.EnuFromCrsRotationAt(at) * map.georeference.crs_from_map().rotation.toRotationMatrix();
      map_from_enu = enu_from_map.transpose();
    }
    p.map_from_cam_attitude = map_from_enu * enu_from_cam;
    p.has_yaw = yaw;
    if (from_log("gimbal attitude")) p.yaw_sigma_deg = std::hypot(p.yaw_sigma_deg, flight_log->heading_sigma_deg);
  }
  return p;
}

namespace {
// Grows line segments of `image` along their lines while the image gradient keeps their edge. The line detector
// breaks an edge where its chain of edge pixels does: roofs' edges on textured ground ended 50 px short of a
// clean corner (low scene seed 22), and the corner needs both walls' segments to end there. A step of the extension
// is supported where the gradient across the line (at the line or 1 px beside it) has the segment's polarity, is
// within 22.5 deg of the line's normal and reaches 30 % of the segment's own mean gradient across it (that corner's
// edge kept 30-95 of the segment's 102) and 1.5 times the image's median gradient (textured ground: 8 % of its
// pixels pass then); the growth stops after 3 unsupported steps in a row (at a corner the other wall's gradient
// runs along the line).
// Returns the grown copies of the segments that grew by 1 px or more.
std::vector<cv::Vec4f> GrowSegments(const cv::Mat& image, double max_px, const std::vector<cv::Vec4f>& segments) {
  std::vector<cv::Vec4f> grown;
  if (max_px <= 0 || segments.empty()) return grown;
  CV_Assert(image.type() == CV_8U);
  const int w = image.cols, h = image.rows;
  // The 3x3 Sobel gradient at (x, y), 1 <= x < w - 1, 1 <= y < h - 1, computed where asked (the segments' ends and
  // a sparse grid: a full-image gradient of the three channels cost 140 ms per photo).
  const auto gradient = [&](int x, int y) {
    const std::uint8_t* r0 = image.ptr<std::uint8_t>(y - 1);
    const std::uint8_t* r1 = image.ptr<std::uint8_t>(y);
    const std::uint8_t* r2 = image.ptr<std::uint8_t>(y + 1);
    const int gx = (r0[x + 1] + 2 * r1[x + 1] + r2[x + 1]) - (r0[x - 1] + 2 * r1[x - 1] + r2[x - 1]);
    const int gy = (r2[x - 1] + 2 * r2[x] + r2[x + 1]) - (r0[x - 1] + 2 * r0[x] + r0[x + 1]);
    return Eigen::Vector2d(gx, gy);
  };
  // The image's median gradient magnitude (every 4th pixel of every 4th row).
  std::vector<float> magnitudes;
  for (int y = 1; y < h - 1; y += 4) {
    for (int x = 1; x < w - 1; x += 4) magnitudes.push_back(static_cast<float>(gradient(x, y).norm()));
  }
  if (magnitudes.empty()) return grown;
  std::nth_element(magnitudes.begin(), magnitudes.begin() + static_cast<std::ptrdiff_t>(magnitudes.size() / 2), magnitudes.end());
  const double noise_floor = 1.5 * magnitudes[magnitudes.size() / 2];
  // The gradient across unit normal n at (x, y), nearest pixel; NaN outside; 0 where its direction is off the normal.
  const double cos_max = std::cos(22.5 * kPi / 180);
  const auto across = [&](const Eigen::Vector2d& p, const Eigen::Vector2d& n) {
    const int x = static_cast<int>(std::lround(p.x())), y = static_cast<int>(std::lround(p.y()));
    if (x < 1 || y < 1 || x >= w - 1 || y >= h - 1) return std::nan("");
    const Eigen::Vector2d g = gradient(x, y);
    const double v = g.dot(n), mag = g.norm();
    return mag > 0 && std::abs(v) >= cos_max * mag ? v : 0.0;
  };
  for (const cv::Vec4f& l : segments) {
    const Eigen::Vector2d a(l[0], l[1]), b(l[2], l[3]);
    const double len = (b - a).norm();
    if (len < 2) continue;
    const Eigen::Vector2d d = (b - a) / len, n(-d.y(), d.x());
    // The segment's polarity and strength: the mean signed gradient across it.
    double sum = 0;
    int count = 0;
    const int samples = std::min(64, static_cast<int>(len));
    for (int i = 0; i < samples; ++i) {
      const double v = across(a + (b - a) * ((i + 0.5) / samples), n);
      if (std::isfinite(v)) sum += v, ++count;
    }
    if (count == 0) continue;
    const double mean = sum / count, sign = mean >= 0 ? 1.0 : -1.0, threshold = std::max(0.3 * std::abs(mean), noise_floor);
    if (threshold <= 0) continue;
    const auto grow = [&](const Eigen::Vector2d& from, const Eigen::Vector2d& dir) {
      double last = 0;
      int misses = 0;
      for (int t = 1; t <= static_cast<int>(max_px) && misses < 3; ++t) {
        const Eigen::Vector2d p = from + t * dir;
        double best = -1;
        bool inside = false;
        for (int o = -1; o <= 1; ++o) {
          const double v = across(p + o * n, n);
          if (std::isfinite(v)) inside = true, best = std::max(best, sign * v);
        }
        if (!inside) break;
        if (best >= threshold) {
          last = t;
          misses = 0;
        } else {
          ++misses;
        }
      }
      return from + last * dir;
    };
    const Eigen::Vector2d nb = grow(b, d), na = grow(a, -d);
    if ((nb - b).norm() + (na - a).norm() < 1) continue;
    grown.emplace_back(static_cast<float>(na.x()), static_cast<float>(na.y()), static_cast<float>(nb.x()), static_cast<float>(nb.y()));
  }
  return grown;
}
}  // namespace

ImageLines DetectImageLines(const std::string& path, const OverheadLocalizerOptions& options) {
  options.Check();
  // Decode at (about) the detail size directly when the file is large: a JPEG scales by DCT while decoding.
  GreyImage probe = ReadGreyImage(path, 200'000'000.0, 8);
  const int full_long = std::max(probe.full_width, probe.full_height);
  int reduction = 1;
  while (reduction < 8 && full_long / (reduction * 2) >= options.detail_size_px) reduction *= 2;
  const GreyImage g = reduction == 8 ? probe : ReadGreyImage(path, 200'000'000.0, reduction);
  cv::Mat grey(g.height, g.width, CV_8U, const_cast<std::uint8_t*>(g.pixels.data()));
  ImageLines lines;
  lines.width = g.full_width;
  lines.height = g.full_height;
  const double to_detail = std::min(1.0, static_cast<double>(options.detail_size_px) / std::max(g.width, g.height));
  cv::Mat detail;
  if (to_detail < 1) cv::resize(grey, detail, cv::Size(), to_detail, to_detail, cv::INTER_AREA); else detail = grey;
  lines.detail_scale = to_detail / g.reduction;  // detail px per original px
  const auto fld = cv::ximgproc::createFastLineDetector(static_cast<int>(options.min_segment_px), 1.41421356f, 50, 50, 3, true);
  std::vector<cv::Vec4f> found;
  fld->detect(detail, found);
  std::vector<cv::Vec4f> grown = GrowSegments(detail, options.extend_segments_px, found);
  const size_t from_luminance = found.size();
  if (options.colour_edges) {
    // A red roof on green grass can have the luminance of its surroundings: the chroma channels (CIE Lab a, b)
    // carry that edge. Their segments join the luminance ones unless one of those already covers them.
    const int flag = g.reduction == 1 ? cv::IMREAD_COLOR : g.reduction == 2 ? cv::IMREAD_REDUCED_COLOR_2
                                                       : g.reduction == 4 ? cv::IMREAD_REDUCED_COLOR_4 : cv::IMREAD_REDUCED_COLOR_8;
    cv::Mat colour = cv::imread(path, flag);
    if (!colour.empty() && colour.channels() == 3) {
      if (colour.cols != detail.cols || colour.rows != detail.rows) cv::resize(colour, colour, detail.size(), 0, 0, cv::INTER_AREA);
      cv::Mat lab;
      cv::cvtColor(colour, lab, cv::COLOR_BGR2Lab);
      std::vector<cv::Mat> channels;
      cv::split(lab, channels);
      const auto covered = [&](const cv::Vec4f& l) {  // both ends within 2 px of a parallel luminance segment
        const Eigen::Vector2d a(l[0], l[1]), b(l[2], l[3]);
        const Eigen::Vector2d d = (b - a).normalized();
        for (size_t i = 0; i < from_luminance; ++i) {
          const Eigen::Vector2d p(found[i][0], found[i][1]), q(found[i][2], found[i][3]);
          const double len = (q - p).norm();
          if (len <= 0) continue;
          const Eigen::Vector2d e = (q - p) / len;
          if (std::abs(e.dot(d)) < std::cos(5 * kPi / 180)) continue;
          const Eigen::Vector2d n(-e.y(), e.x());
          const auto near = [&](const Eigen::Vector2d& x) {
            const double t = e.dot(x - p);
            return std::abs(n.dot(x - p)) <= 2 && t >= -2 && t <= len + 2;
          };
          if (near(a) && near(b)) return true;
        }
        return false;
      };
      for (int c = 1; c <= 2; ++c) {
        // The chroma channels span a fraction of the 8 bits (a green roof on grey ground: a differs by 10-20): their
        // contrast is stretched about the neutral 128 before the detector's fixed gradient thresholds.
        cv::Mat stretched;
        channels[static_cast<size_t>(c)].convertTo(stretched, CV_8U, options.chroma_gain, 128.0 * (1.0 - options.chroma_gain));
        std::vector<cv::Vec4f> chroma;
        fld->detect(stretched, chroma);
        std::vector<cv::Vec4f> kept;
        for (const cv::Vec4f& l : chroma) {
          if (!covered(l)) kept.push_back(l);
        }
        for (const cv::Vec4f& l : GrowSegments(stretched, options.extend_segments_px, kept)) grown.push_back(l);
        found.insert(found.end(), kept.begin(), kept.end());
      }
    }
  }
  // FLD gives pixel-centre coordinates of the detail image; back to original pixels (COLMAP convention: pixel
  // centres at +0.5).
  const auto to_original = [&](const cv::Vec4f& l) {
    return Segment2d{(Eigen::Vector2d(l[0], l[1]) + Eigen::Vector2d::Constant(0.5)) / lines.detail_scale,
                     (Eigen::Vector2d(l[2], l[3]) + Eigen::Vector2d::Constant(0.5)) / lines.detail_scale};
  };
  lines.segments.reserve(found.size());
  for (const cv::Vec4f& l : found) lines.segments.push_back(to_original(l));
  for (const cv::Vec4f& l : grown) lines.grown_segments.push_back(to_original(l));
  return lines;
}

OverheadLocalizer::OverheadLocalizer(const MapPackage& map, const OverheadLocalizerOptions& options) : map_(map), options_(options) {
  options_.Check();
  if (map.levels.empty()) throw InputError("map", "height_levels", "0", "the overhead localizer needs height levels (geoloc-map build)");
  if (map.segments.empty()) throw InputError("map", "level_segments", "0", "the overhead localizer needs line segments per level (geoloc-map build)");
  std::map<int, double> level_z;
  double weight = 0, weighted_z = 0;
  max_level_z_ = -1e300;
  for (const HeightLevel& l : map.levels) {
    level_z[l.id] = l.z_m;
    weight += l.weight;
    weighted_z += l.weight * l.z_m;
    max_level_z_ = std::max(max_level_z_, l.z_m);
  }
  single_scale_z_ = weight > 0 ? weighted_z / weight : max_level_z_;
  // A wall is seen from above at its top. One plane can have parts of several heights (a facade with a tall and a
  // low part) and several parts at one level (coplanar facades of two buildings): the map gives, per level, the
  // plane's footprint where it reaches that level. A piece of footprint is a wall top at the highest level that
  // reaches it: going down the levels, each level's segments minus what the levels above already cover.
  std::map<int, std::vector<const LevelSegment*>> by_plane, by_level;
  for (const LevelSegment& s : map.segments) {
    if (!level_z.count(s.level_id)) throw InputError("map", "level_segments.level_id", std::to_string(s.level_id), "no such height level");
    if (!(s.a.allFinite() && s.b.allFinite())) throw InputError("map", "level_segments", std::to_string(s.id), "non-finite end point");
    by_level[s.level_id].push_back(&s);
  }
  // Facades: the outer side of every level segment (the map's, where the mapper saw it: VerticalPlane::outward;
  // else from the level's closed footprints), and the foot of every wall: its plane's lowest scanned point. (The
  // outline's lower edge under each end was tried: alpha shapes round the corners, and the campus scene's median
  // error grew from 4 to 6 cm.)
  std::map<int, std::vector<const PlaneOutline*>> outlines_of;
  std::map<int, const VerticalPlane*> plane_of;
  for (const VerticalPlane& p : map.planes) plane_of[p.id] = &p;
  int outward_from_map = 0, outward_from_footprints = 0, outward_disagreements = 0;
  for (const LevelSegment& s : map.segments) {
    const Eigen::Vector2d closed = OutwardNormal(s, by_level[s.level_id]);
    const auto it = plane_of.find(s.plane_id);
    if (it != plane_of.end() && it->second->outward) {
      outward_of_segment_[s.id] = it->second->normal.normalized();
      ++outward_from_map;
      if (closed.squaredNorm() > 0 && closed.dot(it->second->normal) < 0) ++outward_disagreements;
    } else {
      outward_of_segment_[s.id] = closed;
      if (closed.squaredNorm() > 0) ++outward_from_footprints;
    }
  }
  GEOLOC_LOG(kDebug) << "overhead: outer sides of " << map.segments.size() << " segments: " << outward_from_map << " from the map, "
                     << outward_from_footprints << " from closed footprints, the rest unknown; " << outward_disagreements
                     << " of the map's disagree with their closed footprint";
  for (const PlaneOutline& o : map.outlines) outlines_of[o.plane_id].push_back(&o);
  for (const VerticalPlane& p : map.planes) {
    if (std::isfinite(p.z_min_m)) foot_of_plane_[p.id] = p.z_min_m;
  }
  for (const LevelSegment& s : map.segments) {
    if (s.plane_id < 0) {
      template_.push_back({s.a, s.b, level_z[s.level_id], s.level_id, level_z[s.level_id], outward_of_segment_.at(s.id)});
      continue;
    }
    by_plane[s.plane_id].push_back(&s);
  }
  // The plane outlines say where a wall's top is not at a level: a gable's top rises from the eaves to the ridge,
  // so the eaves level's footprint of a gable wall is no wall top except at its ends. Per plane, the outline's top
  // height along the wall, from every ring: top(t) = the highest crossing of the vertical line at t.
  std::vector<double> level_heights;
  for (const auto& [id, z] : level_z) level_heights.push_back(z);
  std::sort(level_heights.begin(), level_heights.end());
  for (auto& [plane, segs] : by_plane) {
    std::stable_sort(segs.begin(), segs.end(), [&](const LevelSegment* x, const LevelSegment* y) { return level_z[x->level_id] > level_z[y->level_id]; });
    // Positions along the plane: t = d . x, d the direction of its longest segment.
    const LevelSegment* longest = *std::max_element(segs.begin(), segs.end(), [](const LevelSegment* x, const LevelSegment* y) {
      return (x->b - x->a).squaredNorm() < (y->b - y->a).squaredNorm();
    });
    if ((longest->b - longest->a).norm() <= 0) continue;
    const Eigen::Vector2d d = (longest->b - longest->a).normalized();
    std::vector<std::pair<double, double>> covered, covered_next;  // spans of the levels above; of this level
    for (size_t i = 0; i < segs.size(); ++i) {
      const LevelSegment& s = *segs[i];
      const double ta = d.dot(s.a), tb = d.dot(s.b);
      const double lo = std::min(ta, tb), hi = std::max(ta, tb);
      const Eigen::Vector2d base = s.a - ta * d;  // the point of the segment's line at t = 0
      // [lo, hi] minus the covered spans (sorted, disjoint).
      double start = lo;
      const double z = level_z[s.level_id];
      const auto next = std::upper_bound(level_heights.begin(), level_heights.end(), z + 1e-9);
      const double rise_m = next == level_heights.end() ? kMaxTopRiseM : std::min(kMaxTopRiseM, 0.5 * (*next - z));
      const auto top_at = [&](double t) {  // highest outline crossing at t; -inf without outlines there
        double top = -std::numeric_limits<double>::infinity();
        for (const PlaneOutline* o : outlines_of[plane]) {
          for (size_t k = 0; k < o->ring.size(); ++k) {
            const Eigen::Vector3d& p0 = o->ring[k];
            const Eigen::Vector3d& p1 = o->ring[(k + 1) % o->ring.size()];
            const double t0 = d.dot(p0.head<2>()), t1 = d.dot(p1.head<2>());
            if ((t0 - t) * (t1 - t) > 0 || t0 == t1) continue;
            top = std::max(top, p0.z() + (t - t0) / (t1 - t0) * (p1.z() - p0.z()));
          }
        }
        return top;
      };
      // Emits [u0, u1] where the outline's top stays within rise_m of the level (a wall top at this level).
      const auto emit = [&](double u0, double u1) {
        if (u1 - u0 < kMinWallTopM) return;
        const int n = std::max(2, static_cast<int>(std::ceil((u1 - u0) / kTopSampleM)) + 1);
        double run_start = std::numeric_limits<double>::quiet_NaN();
        for (int k = 0; k <= n; ++k) {
          const double t = u0 + (u1 - u0) * std::min(k, n - 1) / (n - 1);
          const bool flat = k < n && !(top_at(t) > z + rise_m);
          if (flat && std::isnan(run_start)) run_start = t;
          if ((!flat || k == n) && !std::isnan(run_start)) {
            const double run_end = flat ? t : u0 + (u1 - u0) * (k - 1) / (n - 1);
            if (run_end - run_start >= kMinWallTopM) {
              std::vector<double> tops;
              for (double u = run_start; u <= run_end + 1e-9; u += kTopSampleM) {
                const double h = top_at(u);
                if (std::isfinite(h)) tops.push_back(h);
              }
              // The level's height (an average over many walls) unless this wall's own top is clearly elsewhere.
              double top = z;
              if (!tops.empty()) {
                std::nth_element(tops.begin(), tops.begin() + static_cast<std::ptrdiff_t>(tops.size() / 2), tops.end());
                if (std::abs(tops[tops.size() / 2] - z) > kOwnTopM) top = tops[tops.size() / 2];
              }
              const Eigen::Vector2d pa = base + run_start * d, pb = base + run_end * d;
              template_.push_back({pa, pb, z, s.level_id, top, outward_of_segment_.at(s.id), FootOf(plane)});
            }
            run_start = std::numeric_limits<double>::quiet_NaN();
          }
        }
      };
      for (const auto& [c0, c1] : covered) {
        if (c1 <= start) continue;
        if (c0 >= hi) break;
        if (c0 > start) emit(start, c0);
        start = std::max(start, c1);
        if (start >= hi) break;
      }
      if (start < hi) emit(start, hi);
      covered_next.emplace_back(lo, hi);
      const bool level_ends = i + 1 == segs.size() || segs[i + 1]->level_id != s.level_id;
      if (level_ends) {  // merge this level's spans into the covered ones
        covered.insert(covered.end(), covered_next.begin(), covered_next.end());
        covered_next.clear();
        std::sort(covered.begin(), covered.end());
        std::vector<std::pair<double, double>> merged;
        for (const auto& c : covered) {
          if (!merged.empty() && c.first <= merged.back().second) merged.back().second = std::max(merged.back().second, c.second);
          else merged.push_back(c);
        }
        covered.swap(merged);
      }
    }
  }
  map_min_ = Eigen::Vector2d::Constant(1e300);
  map_max_ = Eigen::Vector2d::Constant(-1e300);
  for (const TemplateSegment& t : template_) {
    map_min_ = map_min_.cwiseMin(t.a).cwiseMin(t.b);
    map_max_ = map_max_.cwiseMax(t.a).cwiseMax(t.b);
  }
}

double OverheadLocalizer::SearchZ(const TemplateSegment& t) const {
  if (options_.strategy == "single-scale") return single_scale_z_;
  return options_.search_wall_top_heights ? t.top_z_m : t.z_m;
}

double OverheadLocalizer::ChamferCostAt(const DirectionalChamferMap& dcm, const Camera& camera, double scale,
                                        const Eigen::Vector3d& centre, double yaw_rad, bool brute_force, double min_template) const {
  const double f = camera.MeanFocalLength() * scale;
  const Eigen::Vector2d c = camera.PrincipalPoint() * scale;
  const Eigen::Matrix2d a = NadirA(yaw_rad);
  ChamferCost cost;
  for (const TemplateSegment& t : template_) {
    const double z = SearchZ(t);
    const double s = f / (centre.z() - z);
    const Eigen::Vector2d pa = c + s * (a * (t.a - centre.head<2>())), pb = c + s * (a * (t.b - centre.head<2>()));
    const int ch = dcm.Channel(std::atan2(pb.y() - pa.y(), pb.x() - pa.x()));
    if (brute_force) dcm.AddSegmentCostBruteForce(pa, pb, ch, &cost); else dcm.AddSegmentCost(pa, pb, ch, &cost);
  }
  const double tau = options_.fdcm.truncation_px;
  const double l_min = (min_template < 0 ? options_.min_template_px : min_template) * std::max(dcm.width(), dcm.height());
  return cost.PaddedMean(tau, l_min);
}

OverheadPrior PriorCorrectedByNeighbour(const OverheadPrior& prior, double time_s, const LocalizedNeighbour& n, double tau_s) {
  if (!(tau_s > 0) || !std::isfinite(tau_s)) throw InputError("GPS correction", "correlation_time_s", Fmt(tau_s), "must be > 0 seconds");
  if (!prior.position_xy) return prior;
  OverheadPrior p = prior;
  const double dt = std::abs(time_s - n.time_s);
  const double rho = std::exp(-dt / tau_s);
  const Eigen::Vector2d error = n.fix_xy - n.centre_xy;
  p.position_xy = *prior.position_xy - rho * error;
  p.position_sigma_m = std::sqrt(prior.position_sigma_m * prior.position_sigma_m * (1 - rho * rho) + rho * rho * n.centre_sigma_m * n.centre_sigma_m);
  p.warnings.push_back("GPS fix corrected by the error of " + n.name + "'s fix (" + Fmt(error.norm()) + " m), taken " + Fmt(dt, 1) +
                       " s apart: rho " + Fmt(rho, 3) + ", sigma " + Fmt(prior.position_sigma_m, 1) + " -> " + Fmt(p.position_sigma_m) + " m");
  return p;
}

namespace {

std::string TooFewCornersProblem(int corner_inliers, double spread, size_t line_points, const OverheadLocalizerOptions& o) {
  // A single corner and the lines of its two walls were tried (benchmarks: 2 of 70 such photos localized 12-13 m
  // off, one roof corner matched to another): 2 corners at least.
  if (corner_inliers < o.min_corners && !(corner_inliers >= 2 && spread >= o.min_line_spread)) {
    return "too few corner correspondences: " + std::to_string(corner_inliers) + " corners agree (at least " + std::to_string(o.min_corners) +
           ", or 2 with wall tops in two directions), with " + std::to_string(line_points) + " line points";
  }
  return "";
}

}  // namespace

OverheadPoseDecision DecideOverheadPose(const OverheadPoseEvidence& e, const OverheadLocalizerOptions& o) {
  OverheadPoseDecision d;
  const auto refuse = [&d](const std::string& reason) {
    d.reason = reason;
    return d;
  };
  const double spread = e.line_direction_spread, share = e.explained_wall_share;
  const double facade_px = e.facade_px_in_view, facade_share = e.explained_facade_share;
  const double facade_explained_px = facade_share * facade_px;  // detail px
  std::string corner_problem = TooFewCornersProblem(e.corner_inliers, spread, e.line_points, o);
  const bool facades_in_view = o.facades && facade_px >= o.min_facade_view_px;
  const bool facades_confirm = facades_in_view && o.single_corner_facade_share > 0 && facade_share >= o.single_corner_facade_share;
  d.facades_confirm = facades_confirm;
  // One corner and wall tops in two directions fix the pose where a wrong match would show: the facades in view
  // confirm it (a corner matched to another roof's corner of the same orientation stays refused without them).
  // Only inside a GPS window: over a whole campus look-alikes abound (without GPS, 20 minima per yaw verified
  // two single-corner poses of one campus photo 142 m apart).
  // The explained facade length must itself reach min_facade_view_px: at 123 m (campus seed 21) 60 % of 625 px
  // explained confirmed a pose 3.6 m off on one corner. The gimbal must agree, as for the GPS-decided poses below
  // (a low pose 0.68 m off on one corner and 67 % of its facades was 1.03 deg from the gimbal's gravity).
  constexpr double kRoofLookAlikeM = 8.0;
  const double gps_sigmas = e.gps_offset_m ? *e.gps_offset_m / e.gps_sigma_m : 1e9;
  const double max_tilt_from_gimbal_deg = o.gps_decides_max_tilt_sigmas * o.tilt_sigma_deg;
  const bool tilt_agrees = o.gps_decides_max_tilt_sigmas <= 0 || !e.tilt_from_gimbal_deg || *e.tilt_from_gimbal_deg <= max_tilt_from_gimbal_deg;
  if (!corner_problem.empty() && e.corner_inliers == 1 && e.gps_offset_m && spread >= o.min_line_spread && o.single_corner_facade_share > 0 &&
      facades_in_view && facade_share >= o.single_corner_facade_share && facade_explained_px >= o.min_facade_view_px && tilt_agrees) {
    corner_problem.clear();
    d.single_corner_with_facades = true;
  }
  // No corner or one, and wall tops in two directions: the lines fix the pose locally (a corner just outside the
  // frame, two buildings' walls), but nothing in them separates it from a clean corner inside a roof (a
  // courtyard's inner ring, a step), and such look-alikes lie 8-17 m off (low scenes, 35-50 m over 15-25 m roofs;
  // 3 m GPS sigma: the wrong poses 2.4-4.4 sigmas from the fix, the right ones 0.2-2.5): the GPS fix decides,
  // within this many sigmas. A fix too coarse to tell such look-alikes apart (its admitted radius beyond the
  // nearest of them, 8 m) never decides. Facades in view must confirm the pose as for one corner above (explained
  // at least single_corner_facade_share, over min_facade_view_px): with 25 % of 3050 px explained a single-scale
  // pose on no corner was 1.1 m off.
  // The gimbal must agree too: a look-alike within the fix's reach fits its lines by tilting the camera (campus
  // seeds 21 and 31: poses 3.6 and 0.8 m off at 1.8 and 0.8 deg from the gimbal's gravity; a low scene's 0.6 m off
  // at 0.9 deg), the right ones of the benchmarks stayed within 0.41 deg (the synthetic gimbal is exact: a real
  // one adds its own error, which tilt_sigma_deg states). Without a gimbal attitude there is no gravity to check.
  if (!corner_problem.empty() && e.corner_inliers <= 1 && e.gps_offset_m && spread >= o.min_line_spread && o.facades &&
      (!facades_in_view || (facades_confirm && facade_explained_px >= o.min_facade_view_px)) && o.gps_decides_max_sigmas > 0 && gps_sigmas <= o.gps_decides_max_sigmas &&
      o.gps_decides_max_sigmas * e.gps_sigma_m <= kRoofLookAlikeM) {
    if (tilt_agrees) {
      corner_problem.clear();
      d.decided_by_gps = true;
    } else {
      corner_problem += "; within " + Fmt(gps_sigmas, 1) + " GPS sigmas, but " + Fmt(*e.tilt_from_gimbal_deg) + " deg from the gimbal's gravity (at most " +
                        Fmt(max_tilt_from_gimbal_deg) + ")";
    }
  }
  if (!corner_problem.empty()) return refuse(corner_problem);
  // On 2-3 corners too the gimbal must agree: a stabilized gimbal knows gravity to a few tenths of a degree, and a
  // pose the lines tilt further is fitting them by the tilt (low seed 22 photo 16: 2 corners, 1.05 deg from the
  // gimbal, localized 0.69 m off with a 6 cm sigma). The unseen low scene (seed 42) loses 3 poses to it, 0.14-0.25 m
  // off but 0.5-1.0 deg off in attitude against a reported 0.13-0.14 deg: the same overconfidence. (The
  // tilt prior is in the adjustment, so its residual's sigma is sqrt(prior^2 - posterior^2), below tilt_sigma_deg:
  // 3 x tilt_sigma_deg is the looser side of Baarda's test.)
  if (e.corner_inliers < o.min_corners && o.few_corners_max_tilt_sigmas > 0 && e.tilt_from_gimbal_deg &&
      *e.tilt_from_gimbal_deg > o.few_corners_max_tilt_sigmas * o.tilt_sigma_deg) {
    return refuse("inconsistent with the gimbal: the pose on " + std::to_string(e.corner_inliers) + " corners has gravity " + Fmt(*e.tilt_from_gimbal_deg) +
                  " deg from the gimbal's (at most " + Fmt(o.few_corners_max_tilt_sigmas * o.tilt_sigma_deg) + ")");
  }
  if (share < o.min_explained_share) {
    return refuse("unverified: image edges explain " + Fmt(100 * share, 0) + " % of the wall tops in view at the refined pose (at least " +
                  Fmt(100 * o.min_explained_share, 0) + " %)");
  }
  // (Only for poses on fewer than min_corners corners: with more, the corners decide, and the facades of real
  // buildings are often poorly seen: Rotterdam photos with 11-15 corners explain 11-33 % of theirs.)
  if (e.corner_inliers < o.min_corners && facades_in_view && facade_share < o.min_facade_share) {
    return refuse("unverified: image edges explain " + Fmt(100 * facade_share, 0) + " % of the " + Fmt(facade_px, 0) +
                  " px of facade lines in view at the refined pose (at least " + Fmt(100 * o.min_facade_share, 0) + " %)");
  }
  // Without a GPS fix the search spans the whole map, and 2-3 corners of one roof with nothing else in view fit
  // any roof of that height and shape at that orientation: facades in view, explained by the photo's edges over
  // min_facade_view_px themselves, are the evidence a look-alike lacks. Photos of one low scene against another
  // scene's map: a pose on 2 corners, every wall top in view explained, 0.07 px RMS, 75 px of facade in view,
  // localized on a map that does not hold its building; campus photo 27 (altitude sigma 1 m): a roof 170 m off on
  // 2 corners with 18 % of its 950 px of facades explained (the right no-GPS poses on 2-3 corners: 400-2825 px).
  if (o.no_gps_few_corners_need_facades && !e.gps_offset_m && e.corner_inliers < o.min_corners && o.facades &&
      (!facades_in_view || facade_explained_px < o.min_facade_view_px)) {
    return refuse("unconfirmed without GPS: " + std::to_string(e.corner_inliers) + " corners and " + Fmt(facade_px, 0) + " px of facades in view, " +
                  Fmt(facade_explained_px, 0) + " px of them explained (at least " + Fmt(o.min_facade_view_px, 0) +
                  "): a look-alike roof elsewhere in the map cannot be ruled out");
  }
  const double shift = e.refinement_shift_m;
  if (shift > o.max_refine_shift_m) return refuse("refinement diverged: the camera moved " + Fmt(shift) + " m from the chamfer pose");
  // The sensors gate the pose: a corner of another building that fits the image lands the camera metres off the GPS
  // fix and the altitude (the Mahalanobis distance of the refined centre to the priors, chi-square). A pose refused
  // by this gate alone (every image rule below passed too) is marked so: it still rivals the photo's other poses
  // (ChooseVerifiedPose), since a GPS fix can be off by 3 sigmas where the image is not.
  std::string prior_problem;
  if (o.prior_gate_probability > 0) {
    // A pose on no corner or one (decided by its facades or by the GPS fix) rests on the priors more than any
    // other: it must lie inside their few_corner_prior_gate_probability quantile (a single-scale pose on one corner
    // and its facades, 3.4 m off, 3.1 m of it height, had chi-square 11.5 of 3 dof: inside 0.999, outside 0.95).
    const double gate_probability = e.corner_inliers < 2 && o.few_corner_prior_gate_probability > 0
                                        ? std::min(o.prior_gate_probability, o.few_corner_prior_gate_probability)
                                        : o.prior_gate_probability;
    const double gate = ChiSquareQuantile(e.prior_dof, gate_probability);
    if (e.prior_chi2 > gate) {
      prior_problem = "inconsistent with the sensor priors: the refined camera is " + (e.gps_offset_m ? Fmt(*e.gps_offset_m, 1) + " m from the GPS fix and " : std::string()) +
                      Fmt(e.altitude_offset_m) + " m from the altitude (chi-square " + Fmt(e.prior_chi2, 1) + " > " + Fmt(gate, 1) + ", " + std::to_string(e.prior_dof) +
                      " degrees of freedom)";
    }
  }
  // From here the first failing rule's reason is the prior gate's when that failed.
  const auto refuse_after_priors = [&](const std::string& reason) { return refuse(prior_problem.empty() ? reason : prior_problem); };
  if (e.reprojection_rms_px > o.max_rms_px * e.detail_px) return refuse_after_priors("reprojection RMS " + Fmt(e.reprojection_rms_px) + " px is too high");
  // Accepted on 1-3 corners and lines: the weaker the geometry, the better the fit must be, unless the facades in
  // view confirm the pose (LoD2 wall tops are their outline's median top: right Rotterdam poses on one corner
  // with 43-79 % of their facades explained ended at 1.2-1.8 px).
  // The gate is never tighter than the map's wall tops allow at the corners' depth (max_rms_few_corners_m): at
  // 24 m depth 1 px is 1.7 cm, and LoD2 wall tops, their outline's median top, fit a right Rotterdam pose on
  // 2 corners at 1.24 px (1.56 px at the true pose).
  const double corner_depth = e.corner_depth_m;
  const double few_corners_rms = std::max(facades_confirm ? o.max_rms_facades_confirm_px * e.detail_px : o.max_rms_few_corners_px * e.detail_px,
                                          corner_depth > 0 ? o.max_rms_few_corners_m * e.focal_px / corner_depth : 0.0);
  if (e.corner_inliers < o.min_corners && e.reprojection_rms_px > few_corners_rms) {
    return refuse_after_priors("reprojection RMS " + Fmt(e.reprojection_rms_px) + " px is too high for a pose on " + std::to_string(e.corner_inliers) + " corners");
  }
  if (!e.has_covariance) return refuse_after_priors("degenerate: the pose covariance is rank-deficient");
  if (o.max_position_sigma_m > 0 && e.position_sigma_m > o.max_position_sigma_m) {
    return refuse_after_priors("poorly constrained: position sigma " + Fmt(e.position_sigma_m) + " m (at most " + Fmt(o.max_position_sigma_m) + ")");
  }
  if (!prior_problem.empty()) {
    d.refused_by_priors_only = true;
    return refuse(prior_problem);
  }
  d.accepted = true;
  return d;
}

LocalizationResult OverheadLocalizer::Localize(const ImageLines& lines, const Camera& camera, const OverheadPrior& prior) const {
  const auto t0 = Clock::now();
  LocalizationResult r;
  r.method = "overhead-" + options_.strategy;
  r.warnings = prior.warnings;
  const double k = 1.0 / lines.detail_scale;  // original px per detail px
  // 0. The prior.
  std::vector<Segment2d> image_segments;
  for (const Segment2d& s : lines.segments) {
    if (s.a.allFinite() && s.b.allFinite() && s.Length() * lines.detail_scale >= options_.min_segment_px) image_segments.push_back(s);
  }
  r.num_features = static_cast<int>(image_segments.size());
  double edge_length = 0;  // original px
  for (const Segment2d& s : image_segments) edge_length += s.Length();
  const double long_side = std::max(lines.width, lines.height);
  r.scores["edge_length_per_side"] = long_side > 0 ? edge_length / long_side : 0;
  if (r.num_features < options_.min_image_segments || edge_length < options_.min_edge_length * long_side) {
    return Fail(r, "no edges: " + std::to_string(r.num_features) + " line segments of " + Fmt(edge_length / std::max(1.0, long_side), 2) +
                       " x the long image side in all (fog, water, blur or an empty field?)");
  }
  if (!(prior.focal_sigma_rel >= 0 && prior.focal_sigma_rel < 0.5)) {
    throw InputError("overhead prior", "focal_sigma_rel", Fmt(prior.focal_sigma_rel, 4), "a relative sigma in [0, 0.5) (0: the camera's focal is exact)");
  }
  if (!prior.camera_z_m || !std::isfinite(*prior.camera_z_m)) return Fail(r, "no altitude: no --altitude, XMP RelativeAltitude or GPS height");
  const double z0 = *prior.camera_z_m;
  if (z0 - max_level_z_ < options_.min_clearance_m) {
    return Fail(r, "altitude below the highest roof: camera z " + Fmt(z0) + " m, highest map level " + Fmt(max_level_z_) + " m");
  }
  Eigen::Matrix3d r_prior = NadirMapFromCam(0);
  double yaw0 = 0;
  const bool has_attitude = prior.map_from_cam_attitude.has_value();
  const bool yaw_known = has_attitude && prior.has_yaw;
  if (has_attitude) {
    r_prior = *prior.map_from_cam_attitude;
    const double tilt = std::acos(std::clamp(-r_prior(2, 2), -1.0, 1.0)) * 180 / kPi;
    r.scores["prior_tilt_deg"] = tilt;
    if (tilt > options_.max_tilt_deg) {
      return Fail(r, "oblique photo: the camera looks " + Fmt(tilt, 1) + " deg away from nadir (at most " + Fmt(options_.max_tilt_deg, 1) + " deg)");
    }
    yaw0 = std::atan2(r_prior(1, 0), r_prior(0, 0));
    r.scores["prior_yaw_deg"] = WrapTwoPi(yaw0) * 180 / kPi;
  }
  // 1. Target: segments undistorted and rectified to a nadir camera of yaw yaw0, at the working size.
  auto t = Clock::now();
  const double scale = static_cast<double>(options_.working_size_px) / std::max(lines.width, lines.height);
  const int ww = std::max(2, static_cast<int>(std::lround(lines.width * scale))), wh = std::max(2, static_cast<int>(std::lround(lines.height * scale)));
  const double fv = camera.MeanFocalLength() * scale;
  const Eigen::Vector2d cv = camera.PrincipalPoint() * scale;
  const Eigen::Matrix3d virtual_from_real = NadirMapFromCam(yaw0).transpose() * r_prior;
  std::vector<Segment2d> target;
  target.reserve(image_segments.size());
  for (const Segment2d& s : image_segments) {
    const auto ra = camera.RayFromImg(s.a), rb = camera.RayFromImg(s.b);
    if (!ra || !rb) continue;
    const Eigen::Vector3d va = virtual_from_real * *ra, vb = virtual_from_real * *rb;
    if (va.z() <= 1e-6 || vb.z() <= 1e-6) continue;
    target.push_back({cv + fv * va.head<2>() / va.z(), cv + fv * vb.head<2>() / vb.z()});
  }
  const DirectionalChamferMap dcm(target, ww, wh, options_.fdcm);
  r.seconds["target"] = Since(t);
  // 2. Search window.
  Eigen::Vector2d centre = 0.5 * (map_min_ + map_max_);
  double half = 0;
  const double ground_z = std::min(0.0, max_level_z_);
  const double footprint_half = 0.5 * std::max(lines.width, lines.height) / camera.MeanFocalLength() * (z0 - ground_z);
  if (prior.position_xy) {
    centre = *prior.position_xy;
    half = options_.search_sigmas * prior.position_sigma_m + 5.0;
  } else if (options_.search_radius_m > 0) {
    half = options_.search_radius_m;
  } else {
    half = 0.5 * (map_max_ - map_min_).maxCoeff() + 0.5 * footprint_half;
  }
  r.scores["search_half_size_m"] = half;
  // 3. Rotation hypotheses from the Hough spectra.
  t = Clock::now();
  std::vector<Segment2d> template_px;
  {
    const Eigen::Matrix2d a = NadirA(yaw0);
    const double reach = half + 1.5 * footprint_half;
    for (const TemplateSegment& s : template_) {
      const Eigen::Vector2d mid = 0.5 * (s.a + s.b);
      if ((mid - centre).cwiseAbs().maxCoeff() > reach) continue;
      const double z = SearchZ(s);
      const double sc = fv / (z0 - z);
      template_px.push_back({sc * (a * (s.a - centre)), sc * (a * (s.b - centre))});
    }
  }
  if (template_px.empty()) return Fail(r, "no map segment within the search window (is the image over the map?)");
  const double yaw_window = std::max(3 * prior.yaw_sigma_deg, 5.0) * kPi / 180;
  // With the gimbal yaw known, the peaks inside its window (the best of them, and those within half of it), not the
  // spectrum's best peaks overall: over a whole campus the template's many orientations correlate best at another
  // building's, and the true rotation, 4 deg off the gimbal, ranked below the first four (campus photo 0, no GPS).
  std::vector<RotationPeak> peaks;
  {
    const std::vector<double> target_spectrum = HoughSpectrum(target, options_.hough);
    const auto inside = [&](const RotationPeak& p) {
      return AngleDiff(WrapTwoPi(yaw0 + p.angle_rad), WrapTwoPi(yaw0)) <= yaw_window || AngleDiff(WrapTwoPi(yaw0 + p.angle_rad + kPi), WrapTwoPi(yaw0)) <= yaw_window;
    };
    const auto spectrum_peaks = SpectrumRotationPeaks(HoughSpectrum(template_px, options_.hough), target_spectrum,
                                                      yaw_known ? 1000 : options_.max_rotation_peaks, yaw_known ? 0.0 : 0.5);
    for (const RotationPeak& p : spectrum_peaks) {
      if (yaw_known && (!inside(p) || (!peaks.empty() && p.score < 0.5 * peaks.front().score))) continue;
      peaks.push_back(p);
      if (static_cast<int>(peaks.size()) >= options_.max_rotation_peaks) break;
    }
    // A window many footprints wide (no GPS): the spectrum of all its walls mixes every building's orientation, and
    // the one in view can be absorbed by a larger building's a few degrees off (campus photo 13 at 38 m: 78.6 deg
    // over the whole map, 83.1 over the walls near the truth, truth 83.2; the descent reaches 3 deg). So the window
    // is also cut into tiles of one footprint, each with its own spectrum: each tile's best peak inside the gimbal's
    // window is a hypothesis too, the best-correlated first (the spectra are normalized: scores compare).
    const double tile = 2 * footprint_half;
    if (yaw_known && half > 2 * tile) {
      const int nt = std::min(12, static_cast<int>(std::ceil(2 * half / tile)));
      const double side = 2 * half / nt;
      const Eigen::Matrix2d a = NadirA(yaw0);
      const double fz = fv / (z0 - ground_z);
      std::vector<RotationPeak> tile_peaks;
      for (int ty = 0; ty < nt; ++ty) {
        for (int tx = 0; tx < nt; ++tx) {
          const Eigen::Vector2d lo = centre + Eigen::Vector2d(-half + tx * side, -half + ty * side) - Eigen::Vector2d::Constant(0.25 * side);
          const Eigen::Vector2d hi = lo + Eigen::Vector2d::Constant(1.5 * side);
          std::vector<Segment2d> in_tile;
          for (const TemplateSegment& ts : template_) {
            const Eigen::Vector2d mid = 0.5 * (ts.a + ts.b);
            if ((mid.array() < lo.array()).any() || (mid.array() > hi.array()).any()) continue;
            in_tile.push_back({fz * (a * (ts.a - centre)), fz * (a * (ts.b - centre))});
          }
          if (in_tile.empty()) continue;
          for (const RotationPeak& p : SpectrumRotationPeaks(HoughSpectrum(in_tile, options_.hough), target_spectrum, 1000, 0.0)) {
            if (!inside(p)) continue;
            tile_peaks.push_back(p);
            break;
          }
        }
      }
      std::sort(tile_peaks.begin(), tile_peaks.end(), [](const RotationPeak& x, const RotationPeak& y) { return x.score > y.score; });
      const int cap = options_.max_rotation_peaks + static_cast<int>(peaks.size());
      for (const RotationPeak& p : tile_peaks) {
        if (static_cast<int>(peaks.size()) >= cap) break;
        bool near = false;
        for (const RotationPeak& q : peaks) {  // peak angles are modulo pi
          const double d = AngleDiff(WrapTwoPi(p.angle_rad), WrapTwoPi(q.angle_rad));
          near = near || std::min(d, kPi - d) < 3 * kPi / 180;
        }
        if (!near) peaks.push_back(p);
      }
      r.scores["rotation_tiles"] = static_cast<double>(nt * nt);
    }
  }
  std::vector<double> yaws;
  for (const RotationPeak& p : peaks) {
    for (double twin : {0.0, kPi}) {
      const double y = WrapTwoPi(yaw0 + p.angle_rad + twin);
      if (yaw_known && AngleDiff(y, WrapTwoPi(yaw0)) > yaw_window) continue;
      // Peaks closer than the descent's reach (3 deg) are one hypothesis: the better one (peaks come best first).
      bool near = false;
      for (double other : yaws) near = near || AngleDiff(y, other) < 3 * kPi / 180;
      if (!near) yaws.push_back(y);
    }
  }
  if (yaw_known) {
    // The gimbal yaw itself is a hypothesis too (refined by the descent; said in the scores): the spectra correlate
    // the whole window's walls, and a wrong peak (another building's orientation) can come first.
    bool near = false;
    for (double other : yaws) near = near || AngleDiff(WrapTwoPi(yaw0), other) < 3 * kPi / 180;
    if (!near) {
      yaws.push_back(WrapTwoPi(yaw0));
      r.scores["rotation_from_gimbal_prior"] = 1;
    }
  }
  r.scores["rotation_hypotheses"] = static_cast<double>(yaws.size());
  r.seconds["rotation"] = Since(t);
  // 4. Translation: FDCM on a coarse grid per yaw hypothesis, then local descent of the best minima.
  t = Clock::now();
  double max_template_z = -1e300;
  for (const TemplateSegment& s : template_) max_template_z = std::max(max_template_z, SearchZ(s));
  const double s_max = fv / (z0 - max_template_z);
  const double fine_step = options_.coarse_step_px / s_max;  // m: coarse_step_px at the highest level's scale
  double step = fine_step;
  const double max_cells = 300000;
  if (std::pow(2 * half / step + 1, 2) > max_cells) step = 2 * half / (std::sqrt(max_cells) - 1);
  const int n = static_cast<int>(std::ceil(2 * half / step)) + 1;
  r.scores["coarse_step_m"] = step;
  // A large window at a low altitude caps the grid at a step beyond the chamfer's basin (campus, no GPS, 35 m: 0.52 m
  // = 24 working px against a 20 px truncation; the true minimum, 0.54 px, fell between the cells). The grid then
  // runs on a pyramid level of the target, reduced so that the step is coarse_step_px again there (its basins are as
  // many times wider); its minima descend there first, then on the full-size map (below).
  const double pyramid = std::max(1.0, step / fine_step);
  std::optional<DirectionalChamferMap> coarse_dcm;
  if (pyramid > 1.25) {
    std::vector<Segment2d> reduced;
    reduced.reserve(target.size());
    for (const Segment2d& s : target) reduced.push_back({s.a / pyramid, s.b / pyramid});
    coarse_dcm.emplace(reduced, std::max(2, static_cast<int>(std::ceil(ww / pyramid))), std::max(2, static_cast<int>(std::ceil(wh / pyramid))), options_.fdcm);
    r.scores["coarse_pyramid_factor"] = pyramid;
  }
  const DirectionalChamferMap& grid_dcm = coarse_dcm ? *coarse_dcm : dcm;
  const double grid_scale = coarse_dcm ? 1 / pyramid : 1.0;  // grid px per working px
  const auto cost_at = [&](const Hypothesis& h) { return ChamferCostAt(dcm, camera, scale, Eigen::Vector3d(h.xy.x(), h.xy.y(), h.z), h.yaw); };
  std::vector<Hypothesis> minima, minima_alt;  // by the padding of min_template_px; of min_template_alt_px
  const bool alt_padding = options_.min_template_alt_px > 0 && options_.min_template_alt_px != options_.min_template_px;
  long evaluations = 0;
  const double tau = options_.fdcm.truncation_px, l_min = options_.min_template_px * std::max(grid_dcm.width(), grid_dcm.height());
  const double l_min_alt = options_.min_template_alt_px * std::max(grid_dcm.width(), grid_dcm.height());
  const int gw = grid_dcm.width(), gh = grid_dcm.height();
  for (double yaw : yaws) {
    // At a fixed yaw and height the template moves rigidly per level: its image positions are c + s_l A (p - C),
    // so everything but the offset s_l A C is computed once (the same cost as ChamferCostAt, without its per-call
    // trigonometry).
    struct Placed {
      size_t first, count;  // its pieces
      double s;
      Eigen::Vector2d lo, hi;  // bounding box of the segment before the offset
    };
    std::vector<Placed> placed;
    std::vector<DirectionalChamferMap::Piece> pieces;
    const Eigen::Matrix2d a_yaw = NadirA(yaw);
    for (const TemplateSegment& ts : template_) {
      const double sl = grid_scale * fv / (z0 - SearchZ(ts));
      const Eigen::Vector2d pa = grid_scale * cv + sl * (a_yaw * ts.a), pb = grid_scale * cv + sl * (a_yaw * ts.b);
      const size_t first = pieces.size();
      grid_dcm.AppendPieces(pa, pb, grid_dcm.Channel(std::atan2(pb.y() - pa.y(), pb.x() - pa.x())), &pieces);
      placed.push_back({first, pieces.size() - first, sl, pa.cwiseMin(pb), pa.cwiseMax(pb)});
    }
    std::vector<double> grid(static_cast<size_t>(n) * static_cast<size_t>(n)), grid_alt(alt_padding ? grid.size() : 0);
    // Cells in blocks of 16 x 16: a segment outside the image at every cell of a block (its offset moves by at most
    // s times the block's half diagonal) is culled once per block. A whole-map search at a low altitude sees a few
    // of the map's segments at each cell: the per-cell loop then runs over those only. The costs are unchanged.
    constexpr int kBlock = 16;
    std::vector<const Placed*> in_block;
    in_block.reserve(placed.size());
    const double block_radius = std::sqrt(2.0) * 0.5 * (kBlock - 1) * step;
    for (int by = 0; by < n; by += kBlock) {
      for (int bx = 0; bx < n; bx += kBlock) {
        const int ex = std::min(n, bx + kBlock), ey = std::min(n, by + kBlock);
        const Eigen::Vector2d wc = a_yaw * (centre + Eigen::Vector2d(-half + 0.5 * (bx + ex - 1) * step, -half + 0.5 * (by + ey - 1) * step));
        in_block.clear();
        for (const Placed& p : placed) {
          const Eigen::Vector2d o = -p.s * wc;
          const double m = p.s * block_radius + 1;
          if (p.hi.x() + o.x() < -m || p.hi.y() + o.y() < -m || p.lo.x() + o.x() > gw - 1 + m || p.lo.y() + o.y() > gh - 1 + m) continue;
          in_block.push_back(&p);
        }
        for (int iy = by; iy < ey; ++iy) {
          for (int ix = bx; ix < ex; ++ix) {
            const Eigen::Vector2d w = a_yaw * (centre + Eigen::Vector2d(-half + ix * step, -half + iy * step));
            ChamferCost c;
            for (const Placed* p : in_block) {
              const Eigen::Vector2d o = -p->s * w;
              // Segments entirely outside the image cost nothing: skip them before looking at their pieces.
              if (p->hi.x() + o.x() < 0 || p->hi.y() + o.y() < 0 || p->lo.x() + o.x() > gw - 1 || p->lo.y() + o.y() > gh - 1) continue;
              grid_dcm.AddPiecesCost(pieces.data() + p->first, p->count, o, &c);
            }
            grid[static_cast<size_t>(iy) * static_cast<size_t>(n) + static_cast<size_t>(ix)] = c.PaddedMean(tau, l_min);
            if (alt_padding) grid_alt[static_cast<size_t>(iy) * static_cast<size_t>(n) + static_cast<size_t>(ix)] = c.PaddedMean(tau, l_min_alt);
          }
        }
      }
    }
    evaluations += static_cast<long>(n) * n;
    const auto grid_minima = [&](const std::vector<double>& costs) {
      std::vector<Hypothesis> local;
      for (int iy = 0; iy < n; ++iy) {
        for (int ix = 0; ix < n; ++ix) {
          const double v = costs[static_cast<size_t>(iy) * static_cast<size_t>(n) + static_cast<size_t>(ix)];
          bool is_min = true;
          for (int dy = -1; dy <= 1 && is_min; ++dy) {
            for (int dx = -1; dx <= 1; ++dx) {
              const int jx = ix + dx, jy = iy + dy;
              if ((dx == 0 && dy == 0) || jx < 0 || jy < 0 || jx >= n || jy >= n) continue;
              const double u = costs[static_cast<size_t>(jy) * static_cast<size_t>(n) + static_cast<size_t>(jx)];
              if (u < v || (u == v && (dy < 0 || (dy == 0 && dx < 0)))) {
                is_min = false;
                break;
              }
            }
          }
          if (is_min) local.push_back({centre + Eigen::Vector2d(-half + ix * step, -half + iy * step), yaw, z0, v});
        }
      }
      std::sort(local.begin(), local.end(), [](const Hypothesis& a, const Hypothesis& b) { return a.cost < b.cost; });
      if (static_cast<int>(local.size()) > options_.refine_candidates) local.resize(static_cast<size_t>(options_.refine_candidates));
      return local;
    };
    const std::vector<Hypothesis> local = grid_minima(grid);
    minima.insert(minima.end(), local.begin(), local.end());
    if (alt_padding) {
      const std::vector<Hypothesis> local_alt = grid_minima(grid_alt);
      minima_alt.insert(minima_alt.end(), local_alt.begin(), local_alt.end());
    }
  }
  r.seconds["chamfer_coarse"] = Since(t);
  t = Clock::now();
  if (minima.empty()) return Fail(r, "no chamfer minimum in the search window");
  const double z_lo = z0 - 3 * prior.camera_z_sigma_m, z_hi = z0 + 3 * prior.camera_z_sigma_m;
  // Local descent over x, y, yaw (within 3 deg of its hypothesis) and camera z (within 3 sigma of the prior), the
  // steps halved when no move improves, down to 0.2 working px at the highest level.
  const auto descend = [&](Hypothesis& h, const std::function<double(const Hypothesis&)>& cost, double dxy) {
    const double yaw_centre = h.yaw;
    double dyaw = 0.5 * kPi / 180, dz = std::min(1.0, std::max(0.05, prior.camera_z_sigma_m));
    const double min_dxy = 0.2 / s_max;
    for (int iter = 0; iter < 200 && dxy >= min_dxy; ++iter) {
      bool improved = false;
      for (int dim = 0; dim < 4; ++dim) {
        for (int sign : {-1, 1}) {
          Hypothesis c = h;
          if (dim == 0) c.xy.x() += sign * dxy;
          if (dim == 1) c.xy.y() += sign * dxy;
          if (dim == 2) c.yaw = WrapTwoPi(c.yaw + sign * dyaw);
          if (dim == 3) c.z += sign * dz;
          if (c.z < z_lo || c.z > z_hi || AngleDiff(c.yaw, yaw_centre) > 3 * kPi / 180) continue;
          c.cost = cost(c);
          ++evaluations;
          if (c.cost < h.cost) {
            h = c;
            improved = true;
          }
        }
      }
      if (!improved) {
        dxy *= 0.5;
        dyaw *= 0.5;
        dz *= 0.5;
      }
    }
  };
  const auto descend_minima = [&](std::vector<Hypothesis>& hs, double min_template) {
    const auto padded_cost_at = [&](const Hypothesis& h) { return ChamferCostAt(dcm, camera, scale, Eigen::Vector3d(h.xy.x(), h.xy.y(), h.z), h.yaw, false, min_template); };
    for (Hypothesis& h : hs) {
      if (coarse_dcm) {
        // A pyramid minimum descends on the pyramid level first (its wide basins take the camera height and yaw from
        // the prior's to near the truth: campus photo 13, 0.75 m of height error, stayed at 0.75 px 0.35 m off when
        // it descended on the full-size map at once), then on the full-size map from the fine step.
        descend(h, [&](const Hypothesis& c) { return ChamferCostAt(*coarse_dcm, camera, scale / pyramid, Eigen::Vector3d(c.xy.x(), c.xy.y(), c.z), c.yaw, false, min_template); }, step);
        // Its position is known to a pyramid cell or so: the best fine cell around it, then the descent.
        const int m = static_cast<int>(std::ceil(pyramid));
        Hypothesis centre_cell = h;
        h.cost = std::numeric_limits<double>::infinity();
        for (int iy = -m; iy <= m; ++iy) {
          for (int ix = -m; ix <= m; ++ix) {
            Hypothesis c = centre_cell;
            c.xy += fine_step * Eigen::Vector2d(ix, iy);
            c.cost = padded_cost_at(c);
            if (c.cost < h.cost) h = c;
          }
        }
        evaluations += static_cast<long>(2 * m + 1) * (2 * m + 1);
        descend(h, padded_cost_at, fine_step);
      } else {
        descend(h, padded_cost_at, step);
      }
    }
    std::sort(hs.begin(), hs.end(), [](const Hypothesis& a, const Hypothesis& b) { return a.cost < b.cost; });
  };
  descend_minima(minima, options_.min_template_px);
  if (alt_padding) descend_minima(minima_alt, options_.min_template_alt_px);
  const Hypothesis best = minima.front();
  // With --debug-dir and GEOLOC_DEBUG_POSE: the known pose as a nadir hypothesis (centre, yaw of its camera x axis).
  std::optional<Hypothesis> known;
  if (const auto truth = options_.debug_dir.empty() ? std::nullopt : DebugTruthPose()) {
    const Eigen::Matrix3d map_from_cam = truth->rotation.conjugate().toRotationMatrix();
    known = Hypothesis{truth->InverseTranslation().head<2>(), WrapTwoPi(std::atan2(map_from_cam(1, 0), map_from_cam(0, 0))), truth->InverseTranslation().z(), 0};
  }
  if (known) {  // the chamfer cost at the known pose, on stderr
    const Hypothesis& at = *known;
    size_t nearest = 0;
    for (size_t i = 0; i < minima.size(); ++i) nearest = (minima[i].xy - at.xy).norm() < (minima[nearest].xy - at.xy).norm() ? i : nearest;
    std::fprintf(stderr, "chamfer at the known pose %.2f %.2f %.2f: %.3f px (best %.3f; %zu minima, window +-%.1f m; nearest minimum rank %zu, %.2f m off, %.3f px)\n", at.xy.x(),
                 at.xy.y(), at.z, cost_at(at), best.cost, minima.size(), half, nearest, (minima[nearest].xy - at.xy).norm(), minima[nearest].cost);
  }
  r.scores["chamfer_evaluations"] = static_cast<double>(evaluations);
  r.scores["chamfer_mean_px"] = best.cost;
  r.scores["chamfer_yaw_deg"] = best.yaw * 180 / kPi;
  r.scores["chamfer_camera_z_m"] = best.z;
  for (const Hypothesis& o : minima) {  // how distinct the best is: the next minimum farther than ambiguity_distance_m
    if ((o.xy - best.xy).norm() <= options_.ambiguity_distance_m) continue;
    r.scores["chamfer_next_minimum_ratio"] = o.cost / std::max(1e-9, best.cost);
    r.scores["chamfer_next_minimum_distance_m"] = (o.xy - best.xy).norm();
    break;
  }
  r.seconds["chamfer_refine"] = Since(t);
  // The pose of the chamfer search: the rectification's tilt, turned by the yaw found.
  const Eigen::Matrix3d chamfer_map_from_cam = Eigen::AngleAxisd(best.yaw - yaw0, Eigen::Vector3d::UnitZ()).toRotationMatrix() * r_prior;
  const Eigen::Vector3d chamfer_centre(best.xy.x(), best.xy.y(), best.z);
  r.cam_from_map = Rigid3d(chamfer_map_from_cam.transpose(), -(chamfer_map_from_cam.transpose() * chamfer_centre));
  r.has_pose = true;
  if (!options_.debug_dir.empty()) {
    // The rectified target (grey) and the template at the chamfer pose (red: highest level, blue: lower).
    cv::Mat img(wh, ww, CV_8UC3, cv::Scalar(255, 255, 255));
    for (const Segment2d& s : target) cv::line(img, cv::Point2d(s.a.x(), s.a.y()), cv::Point2d(s.b.x(), s.b.y()), cv::Scalar(150, 150, 150), 1, cv::LINE_AA);
    // The template placed with hypothesis `h`; `colour(z)` by the segment's height.
    const auto draw_template = [&](const Hypothesis& h, const auto& colour, int thickness) {
      const Eigen::Matrix2d a = NadirA(h.yaw);
      for (const TemplateSegment& ts : template_) {
        const double z = SearchZ(ts);
        const double sc = fv / (h.z - z);
        const Eigen::Vector2d pa = cv + sc * (a * (ts.a - h.xy)), pb = cv + sc * (a * (ts.b - h.xy));
        cv::line(img, cv::Point2d(pa.x(), pa.y()), cv::Point2d(pb.x(), pb.y()), colour(z), thickness, cv::LINE_AA);
      }
    };
    draw_template(best, [&](double z) {
      const double w = (z - ground_z) / std::max(1e-6, max_level_z_ - ground_z);
      return cv::Scalar(255 * (1 - w), 0, 255 * w);
    }, 2);
    if (known) draw_template(*known, [](double) { return cv::Scalar(0, 200, 0); }, 1);  // green: at the known pose
    cv::imwrite(options_.debug_dir + "/chamfer.png", img);
  }
  if (best.cost > options_.max_chamfer_px) {
    return Fail(r, "no match between the map and the image's edges: best mean chamfer distance " + Fmt(best.cost) + " px (at most " +
                       Fmt(options_.max_chamfer_px) + "); is the image over the mapped area?");
  }
  if (!options_.refine_6dof) {
    for (size_t i = 1; i < minima.size(); ++i) {
      const Hypothesis& o = minima[i];
      if ((o.xy - best.xy).norm() > options_.ambiguity_distance_m && o.cost <= best.cost * (1 + options_.ambiguity_margin)) {
        r.scores["second_minimum_cost_px"] = o.cost;
        r.scores["second_minimum_distance_m"] = (o.xy - best.xy).norm();
        r.num_inliers = 0;
        return Fail(r, "ambiguous: two chamfer minima " + Fmt((o.xy - best.xy).norm(), 1) + " m apart with costs " + Fmt(best.cost) + " and " + Fmt(o.cost) + " px");
      }
    }
    return Fail(r, "6-DoF refinement disabled: nadir pose from the chamfer search only");
  }
  // 5-6. Each distinct chamfer minimum close to the best (a wall matched to a parallel edge one roof further, a
  // rectangle's 180 deg twin) goes through the corner association, the bundle adjustment and the verification;
  // the verified one is kept. Two distinct verified poses: ambiguous.
  // Without a GPS fix more of them: on a second campus (seed 21) a photo's best minimum, 83 m off, verified on 2
  // corners, and the truth, on 3, was the 4th distinct minimum: verified too, the photo is "ambiguous", not wrong;
  // on the first (seed 11) a photo's truth was the 10th, behind one-corner look-alikes. (20 coarse minima per yaw
  // instead of 6 found two more truths on seed 21 and lost one on each of the others, at more time: not taken.)
  const int max_candidates = prior.position_xy ? options_.verify_hypotheses : options_.verify_hypotheses_no_gps;
  std::vector<const Hypothesis*> candidates;
  // The distinct minima of `hs` (sorted) within the verify margin of its best, up to max_candidates more.
  const auto add_candidates = [&](const std::vector<Hypothesis>& hs) {
    if (hs.empty()) return;
    const Hypothesis& first = hs.front();
    int added = 0;
    for (const Hypothesis& h : hs) {
      if (h.cost > options_.max_chamfer_px || h.cost > std::max(first.cost * (1 + options_.verify_cost_margin), first.cost + options_.verify_cost_margin_px)) break;
      bool distinct = true;
      for (const Hypothesis* c : candidates) distinct = distinct && (c->xy - h.xy).norm() > options_.ambiguity_distance_m;
      if (distinct) {
        candidates.push_back(&h);
        ++added;
      }
      if (added >= max_candidates) break;
    }
  };
  add_candidates(minima);
  // A placement that sees one wall top can outscore the roof by its mean; with the longer padding the roof can come
  // first (its minima verified too; those within ambiguity_distance_m of one verified already are that one).
  const size_t primary_candidates = candidates.size();
  add_candidates(minima_alt);
  r.scores["padded_template_hypotheses"] = static_cast<double>(candidates.size() - primary_candidates);
  // What the hypotheses share: the map corners seen from above and the wall tops (map frame), the image segments.
  std::map<int, const LevelSegment*> segment_by_id;
  for (const LevelSegment& s : map_.segments) segment_by_id[s.id] = &s;
  struct MapCorner {
    Eigen::Vector3d p;
    Eigen::Vector3d dir_a, dir_b;  // along its two walls, away from the corner, map frame
    bool through_a = false, through_b = false;  // the wall runs on past the corner (a T-junction): either direction
    // A foot corner (where the vertical building edge meets the ground) is seen where a facade beside it is: by
    // the lines of the seen walls' feet and of the vertical edge. A top corner (foot = false) is always seen.
    bool foot = false;
    Eigen::Vector2d out_a = Eigen::Vector2d::Zero(), out_b = Eigen::Vector2d::Zero();
    double top_z = 0;  // the top of the vertical edge above a foot corner
  };
  // A corner is seen from above at its highest level.
  const std::vector<const LevelCorner*> tops = CornersSeenFromAbove(map_);
  std::vector<MapCorner> corners;
  // Vertical building edges above the foot corners (map lines of kind kVerticalEdge), collected with the corners.
  struct VerticalEdge {
    Eigen::Vector3d foot, top;
    Eigen::Vector2d out_a, out_b;
  };
  std::vector<VerticalEdge> vertical_edges;
  for (const LevelCorner* cp : tops) {
    const LevelCorner& c = *cp;
    const auto away = [&](const LevelSegment& s) {
      const Eigen::Vector2d xy = c.point.head<2>();
      const Eigen::Vector2d far = (s.a - xy).norm() > (s.b - xy).norm() ? s.a : s.b;
      const Eigen::Vector2d d = (far - xy).normalized();
      return Eigen::Vector3d(d.x(), d.y(), 0);
    };
    const auto through = [&](const LevelSegment& s) {
      const Eigen::Vector2d xy = c.point.head<2>();
      return std::min((s.a - xy).norm(), (s.b - xy).norm()) > kCornerThroughM;
    };
    const LevelSegment& sa = *segment_by_id.at(c.segment_a);
    const LevelSegment& sb = *segment_by_id.at(c.segment_b);
    // Its height: the mean top of the wall tops that end at it (their outlines), else its level's.
    Eigen::Vector3d point = c.point;
    if (options_.wall_top_heights) {
      double sum = 0;
      int count = 0;
      for (const TemplateSegment& ts : template_) {
        if (ts.level_id != c.level_id) continue;
        if (std::min((ts.a - point.head<2>()).norm(), (ts.b - point.head<2>()).norm()) > kCornerThroughM) continue;
        sum += ts.top_z_m;
        ++count;
      }
      if (count > 0) point.z() = sum / count;
    }
    corners.push_back({point, away(sa), away(sb), through(sa), through(sb)});
    if (options_.facades) {
      // The foot under the corner: the lower of its two walls' feet (their planes' lowest scanned points).
      double foot_z = std::numeric_limits<double>::infinity();
      for (const LevelSegment* w : {&sa, &sb}) {
        const double z = FootOf(w->plane_id);
        if (std::isfinite(z)) foot_z = std::min(foot_z, z);
      }
      if (!std::isfinite(foot_z) || foot_z > point.z() - 2.0) continue;
      MapCorner f = corners.back();
      f.p.z() = foot_z;
      f.foot = true;
      f.out_a = outward_of_segment_.at(sa.id);
      f.out_b = outward_of_segment_.at(sb.id);
      f.top_z = point.z();
      if (f.out_a.squaredNorm() == 0 && f.out_b.squaredNorm() == 0) continue;
      corners.push_back(f);
      vertical_edges.push_back({f.p, point, f.out_a, f.out_b});
    }
  }
  struct ImageSeg {
    Eigen::Vector2d a, b, dir;
    double length;
  };
  std::vector<ImageSeg> segs;
  for (const Segment2d& s : image_segments) segs.push_back({s.a, s.b, (s.b - s.a).normalized(), s.Length()});
  // Image corners are sought on the detected segments and on their grown copies (a copy can run on past a corner
  // where the edge does, a shadow's or a collinear wall's: the detected one may end at the corner).
  std::vector<ImageSeg> corner_segs = segs;
  for (const Segment2d& s : lines.grown_segments) {
    if (s.a.allFinite() && s.b.allFinite() && s.Length() * lines.detail_scale >= options_.min_segment_px) corner_segs.push_back({s.a, s.b, (s.b - s.a).normalized(), s.Length()});
  }
  const double cos_tol = std::cos(options_.corner_angle_deg * kPi / 180);
  const double end_px = options_.corner_end_px * k;
  // Map lines for the line residuals, 3D end points: the wall tops (at their level or own top), and with
  // `facades` the feet of the walls and the vertical building edges, seen only where their facade faces the camera.
  enum class LineKind { kWallTop, kWallFoot, kVerticalEdge };
  struct MapLine {
    Eigen::Vector3d a, b;
    LineKind kind = LineKind::kWallTop;
    Eigen::Vector2d out_a = Eigen::Vector2d::Zero(), out_b = Eigen::Vector2d::Zero();  // outward normals of the facades that show it
    double top_z = 0;  // a wall foot: the height of its top (the sliver test)
  };
  std::vector<MapLine> map_lines;
  const auto top_z = [&](const TemplateSegment& ts) { return options_.wall_top_heights ? ts.top_z_m : ts.z_m; };
  for (const TemplateSegment& ts : template_) {
    map_lines.push_back({Eigen::Vector3d(ts.a.x(), ts.a.y(), top_z(ts)), Eigen::Vector3d(ts.b.x(), ts.b.y(), top_z(ts))});
  }
  if (options_.facades) {
    for (const TemplateSegment& ts : template_) {
      if (ts.outward.squaredNorm() == 0 || !(ts.foot_z_m < top_z(ts) - 2.0)) continue;
      map_lines.push_back({Eigen::Vector3d(ts.a.x(), ts.a.y(), ts.foot_z_m), Eigen::Vector3d(ts.b.x(), ts.b.y(), ts.foot_z_m), LineKind::kWallFoot,
                           ts.outward, Eigen::Vector2d::Zero(), top_z(ts)});
    }
    for (const VerticalEdge& v : vertical_edges) map_lines.push_back({v.foot, v.top, LineKind::kVerticalEdge, v.out_a, v.out_b, v.top.z()});
  }
  // Is a facade line seen from camera centre `c` (map frame) with `cam_from_map`? Wall tops always are.
  const auto facade_seen = [&](const MapLine& m, const Eigen::Vector3d& c, const Rigid3d& cam_from_map, const Camera& cam) {
    if (m.kind == LineKind::kWallTop) return true;
    const Eigen::Vector2d xy = c.head<2>();
    if (!FaceSeen(m.out_a, m.a.head<2>(), xy) && !(m.kind == LineKind::kVerticalEdge && FaceSeen(m.out_b, m.a.head<2>(), xy))) return false;
    // Not a sliver: the foot and the top above it project apart.
    const Eigen::Vector3d foot = m.kind == LineKind::kVerticalEdge ? m.a : Eigen::Vector3d(0.5 * (m.a + m.b));
    const auto p0 = cam.Project(cam_from_map * foot), p1 = cam.Project(cam_from_map * Eigen::Vector3d(foot.x(), foot.y(), m.top_z));
    return p0 && p1 && (*p1 - *p0).norm() >= kFacadeMinPx * k;
  };
  const auto verify = [&](const Hypothesis& h, LocalizationResult res, int index) -> LocalizationResult {
    const Eigen::Matrix3d map_from_cam0 = Eigen::AngleAxisd(h.yaw - yaw0, Eigen::Vector3d::UnitZ()).toRotationMatrix() * r_prior;
    const Eigen::Vector3d centre0(h.xy.x(), h.xy.y(), h.z);
    res.cam_from_map = Rigid3d(map_from_cam0.transpose(), -(map_from_cam0.transpose() * centre0));
    res.has_pose = true;
    res.scores["chamfer_mean_px"] = h.cost;
    res.scores["chamfer_yaw_deg"] = h.yaw * 180 / kPi;
    res.scores["chamfer_camera_z_m"] = h.z;
    res.scores["chamfer_rank"] = index;
    // 5. Corners: map corners projected with the current pose, matched to intersections of image segments.
    Rigid3d pose = res.cam_from_map;
    double focal_factor = 1.0;
    const bool refine_focal = options_.refine_focal || prior.focal_sigma_rel > 0;  // the focal adjusted (with a prior: focal_sigma_rel)
    BaObservations obs;
    bool has_cov = false;
    const double radii[] = {options_.corner_radius_px * k, 0.5 * options_.corner_radius_px * k, 3 * options_.corner_inlier_px * k,
                            2 * options_.corner_inlier_px * k};
    const double line_cos = std::cos(options_.line_angle_deg * kPi / 180);
    const double sample_px = options_.line_sample_px * k;
    const double inlier_px_detail = options_.corner_inlier_px * k;  // an image segment on a fitted wall line: its end at the corner and its middle within twice this of it
    std::vector<bool> line_is_facade;  // parallel to obs.line_e
    std::vector<int> line_map_index;   // parallel to obs.line_e: the map line (-1: a foot junction)
    // Foot corners: the ground's height at a wall's foot is known to a few decimetres only (terrain, the lowest
    // scanned point), and a shadow's edge can stand in for the foot line: in the adjustment a foot corner is a point
    // of its vertical edge (no height); the ones on that edge within 1 m of the foot are reported (foot_corner_inliers).
    struct FootJunction {
      Eigen::Vector2d xy;
      Eigen::Vector3d foot, top;
    };
    std::vector<FootJunction> foot_junctions;
    // Top corners no pair of image segments meets at, with their projections (for the fitted-line search).
    struct UnmatchedCorner {
      const MapCorner* corner;
      Eigen::Vector2d q;
    };
    std::vector<UnmatchedCorner> unmatched;
    std::vector<std::vector<int>> taken_segs;  // per map line: the image segments its line residuals came from
    const auto associate = [&](double radius) {
      const Camera cam_now = WithFocalFactor(camera, focal_factor);  // with refine_focal, the focal of the last round
      obs = BaObservations();
      unmatched.clear();
      line_is_facade.clear();
      line_map_index.clear();
      foot_junctions.clear();
      const Eigen::Vector3d camera_centre = pose.InverseTranslation();
      for (const MapCorner& c : corners) {
        const auto q = cam_now.Project(pose * c.p);
        if (!q || q->x() < -radius || q->y() < -radius || q->x() > lines.width + radius || q->y() > lines.height + radius) continue;
        // The pairs of directions whose image segments meet at it: a top corner's two walls; at a foot corner the
        // feet of the seen walls and the vertical edge (up).
        struct Junction {
          Eigen::Vector3d dir_a, dir_b;
          bool through_a, through_b;
        };
        std::vector<Junction> junctions;
        if (!c.foot) {
          junctions.push_back({c.dir_a, c.dir_b, c.through_a, c.through_b});
        } else {
          const auto top = cam_now.Project(pose * Eigen::Vector3d(c.p.x(), c.p.y(), c.top_z));
          if (!top || (*top - *q).norm() < kFacadeMinPx * k) continue;
          const bool seen_a = FaceSeen(c.out_a, c.p.head<2>(), camera_centre.head<2>()), seen_b = FaceSeen(c.out_b, c.p.head<2>(), camera_centre.head<2>());
          const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
          if (seen_a && seen_b) junctions.push_back({c.dir_a, c.dir_b, c.through_a, c.through_b});
          if (seen_a) junctions.push_back({c.dir_a, up, c.through_a, false});
          if (seen_b) junctions.push_back({c.dir_b, up, c.through_b, false});
          if (junctions.empty()) continue;
        }
        double best_d = radius;
        std::optional<Eigen::Vector2d> best_x;
        for (const Junction& jn : junctions) {
          const auto qa = cam_now.Project(pose * (c.p + 2.0 * jn.dir_a)), qb = cam_now.Project(pose * (c.p + 2.0 * jn.dir_b));
          if (!qa || !qb) continue;
          const Eigen::Vector2d da = (*qa - *q).normalized(), db = (*qb - *q).normalized();
          std::vector<int> along_a, along_b;
          for (int i = 0; i < static_cast<int>(corner_segs.size()); ++i) {
            const ImageSeg& g = corner_segs[static_cast<size_t>(i)];
            const double near = std::min((g.a - *q).norm(), (g.b - *q).norm());
            if (near > radius + end_px) continue;
            if (std::abs(g.dir.dot(da)) >= cos_tol) along_a.push_back(i);
            if (std::abs(g.dir.dot(db)) >= cos_tol) along_b.push_back(i);
          }
          for (int i : along_a) {
            for (int j : along_b) {
              if (i == j) continue;
              const ImageSeg& g = corner_segs[static_cast<size_t>(i)];
              const ImageSeg& u = corner_segs[static_cast<size_t>(j)];
              const double den = g.dir.x() * u.dir.y() - g.dir.y() * u.dir.x();
              if (std::abs(den) < 0.2) continue;  // near-parallel
              const Eigen::Vector2d wv = u.a - g.a;
              const double tg = (wv.x() * u.dir.y() - wv.y() * u.dir.x()) / den;
              const Eigen::Vector2d x = g.a + tg * g.dir;
              const double d = (x - *q).norm();
              if (d >= best_d) continue;
              // The corner is at an end of both segments, and both run away from it along their walls.
              const auto ends_at = [&](const ImageSeg& e, const Eigen::Vector2d& dir, bool either_way) {
                const bool a_near = (e.a - x).norm() <= (e.b - x).norm();
                const Eigen::Vector2d nearest = a_near ? e.a : e.b, far = a_near ? e.b : e.a;
                return (nearest - x).norm() <= end_px && (either_way || (far - x).dot(dir) > 0);
              };
              // At a T-junction the through wall's segment may stop at the junction on either side; the other
              // wall's must still end there, so the point stays pinned along both walls.
              if (!ends_at(g, da, jn.through_a) || !ends_at(u, db, jn.through_b)) continue;
              best_d = d;
              best_x = x;
            }
          }
        }
        if (best_x && c.foot) {
          const Eigen::Vector3d top(c.p.x(), c.p.y(), c.top_z);
          foot_junctions.push_back({*best_x, c.p, top});
          obs.line_e.push_back(*best_x);
          obs.line_a.push_back(c.p);
          obs.line_b.push_back(top);
          line_is_facade.push_back(true);
          line_map_index.push_back(-1);
        } else if (best_x) {
          obs.corner_xy.push_back(*best_x);
          obs.corner_x.push_back(c.p);
        } else if (!c.foot) {
          unmatched.push_back({&c, *q});
        }
      }
      // Lines: every image segment near and parallel to a projected wall top gives points every sample_px.
      std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> projected(map_lines.size());
      std::vector<bool> visible(map_lines.size(), false);
      for (size_t m = 0; m < map_lines.size(); ++m) {
        const auto pa = cam_now.Project(pose * map_lines[m].a), pb = cam_now.Project(pose * map_lines[m].b);
        if (!pa || !pb || (*pb - *pa).norm() < 4) continue;
        if (!facade_seen(map_lines[m], camera_centre, pose, cam_now)) continue;
        projected[m] = {*pa, *pb};
        visible[m] = true;
      }
      // Each image segment goes to its nearest parallel wall top; then, per wall top, along each stretch of it only
      // the nearest of the parallel image segments counts (window rows and the wall's foot run parallel to the
      // wall top on a facade seen obliquely: they must not pull the line).
      struct LineCandidate {
        int seg;
        double offset, t0, t1;  // |distance| to the projected line (px); extent along it (fraction of its length)
      };
      std::vector<std::vector<LineCandidate>> per_line(map_lines.size());
      taken_segs.assign(map_lines.size(), {});
      for (int gi = 0; gi < static_cast<int>(segs.size()); ++gi) {
        const ImageSeg& g = segs[static_cast<size_t>(gi)];
        int best_m = -1;
        double best_e = radius;
        LineCandidate best_candidate{};
        for (size_t m = 0; m < map_lines.size(); ++m) {
          if (!visible[m]) continue;
          const Eigen::Vector2d pa = projected[m].first, pb = projected[m].second;
          const Eigen::Vector2d dir = (pb - pa).normalized();
          if (std::abs(dir.dot(g.dir)) < line_cos) continue;
          const Eigen::Vector2d nrm(-dir.y(), dir.x());
          const double e = std::max(std::abs(nrm.dot(g.a - pa)), std::abs(nrm.dot(g.b - pa)));
          if (e >= best_e) continue;
          const double len = (pb - pa).norm();
          double lo = dir.dot(g.a - pa) / len, hi = dir.dot(g.b - pa) / len;
          if (lo > hi) std::swap(lo, hi);
          const double t_mid = 0.5 * (lo + hi);
          if (t_mid < -0.1 || t_mid > 1.1) continue;  // the middle must lie on the wall top (10 % slack)
          best_e = e;
          best_m = static_cast<int>(m);
          best_candidate = {gi, e, lo, hi};
        }
        if (best_m >= 0) per_line[static_cast<size_t>(best_m)].push_back(best_candidate);
      }
      for (size_t m = 0; m < map_lines.size(); ++m) {
        std::vector<LineCandidate>& c = per_line[m];
        std::sort(c.begin(), c.end(), [](const LineCandidate& x, const LineCandidate& y) { return x.offset < y.offset; });
        std::vector<std::pair<double, double>> taken;
        for (const LineCandidate& lc : c) {
          const double len = lc.t1 - lc.t0;
          double overlap = 0;
          for (const auto& [u0, u1] : taken) overlap += std::max(0.0, std::min(u1, lc.t1) - std::max(u0, lc.t0));
          if (len > 0 && overlap > 0.2 * len) continue;
          taken.emplace_back(lc.t0, lc.t1);
          const ImageSeg& g = segs[static_cast<size_t>(lc.seg)];
          const int samples = std::max(2, static_cast<int>(std::ceil(g.length / sample_px)) + 1);
          for (int i = 0; i < samples; ++i) {
            obs.line_e.push_back(g.a + (g.b - g.a) * (static_cast<double>(i) / (samples - 1)));
            obs.line_a.push_back(map_lines[m].a);
            obs.line_b.push_back(map_lines[m].b);
            line_is_facade.push_back(map_lines[m].kind != LineKind::kWallTop);
            line_map_index.push_back(static_cast<int>(m));
          }
          taken_segs[m].push_back(lc.seg);
        }
      }
      // A corner where the lines fitted to its two walls' image segments meet: the one segment that ends at a corner
      // can be a few degrees off its wall (a short piece at a contrast change), and its pair's intersection then
      // misses the corner by more than the radius, while the wall's other segments fix the line.
      const auto corner_of_fitted_lines = [&](const MapCorner& c, const Eigen::Vector2d& q, double search_px) -> std::optional<Eigen::Vector2d> {
        struct Fit {
          Eigen::Vector2d point, dir;
        };
        const auto fit = [&](const Eigen::Vector3d& wall_dir) -> std::optional<Fit> {
          double w_sum = 0;
          Eigen::Vector2d m1 = Eigen::Vector2d::Zero();
          Eigen::Matrix2d m2 = Eigen::Matrix2d::Zero();
          for (size_t m = 0; m < map_lines.size(); ++m) {
            const MapLine& ml = map_lines[m];
            if (ml.kind != LineKind::kWallTop || !visible[m] || taken_segs[m].empty()) continue;
            if (std::abs(ml.a.z() - c.p.z()) > 0.5) continue;
            const Eigen::Vector2d a = ml.a.head<2>(), b = ml.b.head<2>(), xy = c.p.head<2>();
            const Eigen::Vector2d d = (b - a).normalized();
            if (std::abs(d.dot(wall_dir.head<2>())) < std::cos(2.0 * kPi / 180)) continue;
            if (std::abs(Eigen::Vector2d(-d.y(), d.x()).dot(xy - a)) > 0.5) continue;  // not on the wall's line (a collinear wall top at its height is)
            for (int gi : taken_segs[m]) {
              const ImageSeg& g = segs[static_cast<size_t>(gi)];
              constexpr int kSamples = 8;
              for (int i = 0; i < kSamples; ++i) {
                const Eigen::Vector2d p = g.a + (g.b - g.a) * ((i + 0.5) / kSamples);
                const double w = g.length / kSamples;
                w_sum += w;
                m1 += w * p;
                m2 += w * p * p.transpose();
              }
            }
          }
          if (w_sum < 2 * end_px) return std::nullopt;  // too little of the wall seen to fit its line
          const Eigen::Vector2d mean = m1 / w_sum;
          const Eigen::Matrix2d cov = m2 / w_sum - mean * mean.transpose();
          const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
          return Fit{mean, es.eigenvectors().col(1)};
        };
        const auto fa = fit(c.dir_a), fb = fit(c.dir_b);
        if (!fa || !fb) return std::nullopt;
        const double den = fa->dir.x() * fb->dir.y() - fa->dir.y() * fb->dir.x();
        if (std::abs(den) < 0.2) return std::nullopt;  // near-parallel
        const Eigen::Vector2d wv = fb->point - fa->point;
        const Eigen::Vector2d x = fa->point + ((wv.x() * fb->dir.y() - wv.y() * fb->dir.x()) / den) * fa->dir;
        if ((x - q).norm() >= search_px) return std::nullopt;
        // Both walls' edges end at it: a segment on each fitted line with an end near it, running away along its wall.
        const auto ends_at = [&](const Fit& f, const Eigen::Vector3d& wall_dir, bool through) {
          const auto qw = cam_now.Project(pose * (c.p + 2.0 * wall_dir));
          if (!qw) return false;
          const Eigen::Vector2d away = (*qw - q).normalized();
          const Eigen::Vector2d nrm(-f.dir.y(), f.dir.x());
          for (const ImageSeg& e : corner_segs) {
            if (std::abs(e.dir.dot(f.dir)) < cos_tol) continue;
            const bool a_near = (e.a - x).norm() <= (e.b - x).norm();
            const Eigen::Vector2d nearest = a_near ? e.a : e.b, far = a_near ? e.b : e.a;
            // On the fitted line: its end at the corner, and its middle (a short piece may lie a few degrees off).
            if (std::abs(nrm.dot(nearest - f.point)) > 2 * inlier_px_detail || std::abs(nrm.dot(0.5 * (e.a + e.b) - f.point)) > 2 * inlier_px_detail) continue;
            if ((nearest - x).norm() <= end_px && (through || (far - x).dot(away) > 0)) return true;
          }
          return false;
        };
        if (!ends_at(*fa, c.dir_a, c.through_a) || !ends_at(*fb, c.dir_b, c.through_b)) return std::nullopt;
        return x;
      };
      if (options_.fitted_line_corners) {
        for (const UnmatchedCorner& u : unmatched) {
          if (const auto x = corner_of_fitted_lines(*u.corner, u.q, radius)) {
            obs.corner_xy.push_back(*x);
            obs.corner_x.push_back(u.corner->p);
          }
        }
      }
    };
    const double tilt_sigma = options_.tilt_sigma_deg * kPi / 180, yaw_sigma = prior.yaw_sigma_deg * kPi / 180;
    const std::optional<Eigen::Matrix3d> attitude = has_attitude ? prior.map_from_cam_attitude : std::nullopt;
    const HeightPrior height_prior{z0, std::max(0.01, prior.camera_z_sigma_m)};
    for (int round = 0; round < 4; ++round) {
      associate(radii[round]);
      if (obs.corner_xy.size() + obs.line_e.size() / 4 < 4) break;
      Rigid3d refined = pose;
      double f = focal_factor;
      // While the association radius is wide, wrong matches could trade tilt for translation: the first rounds
      // hold the tilt at the gimbal's (0.05 deg), the later ones give it its own sigma.
      const double round_tilt_sigma = round < 2 ? std::min(tilt_sigma, 0.05 * kPi / 180) : tilt_sigma;
      if (!AdjustOverheadPose(camera, obs, attitude, yaw_known, round_tilt_sigma, yaw_sigma, height_prior, options_.corner_inlier_px * k, refine_focal && round >= 2,
                              &refined, &f, nullptr, nullptr, 0, nullptr, prior.focal_sigma_rel)) {
        break;
      }
      pose = refined;
      focal_factor = f;
    }
    // The inliers of the last association, and a last adjustment on them alone.
    const Camera adjusted = WithFocalFactor(camera, focal_factor);
    const double inlier_px = options_.corner_inlier_px * k;
    BaObservations in;
    const auto line_error = [&](const Camera& cam, const Rigid3d& p, size_t i) {
      const auto pa = cam.Project(p * obs.line_a[i]), pb = cam.Project(p * obs.line_b[i]);
      if (!pa || !pb) return 1e9;
      const Eigen::Vector2d dir = (*pb - *pa).normalized();
      return std::abs(Eigen::Vector2d(-dir.y(), dir.x()).dot(obs.line_e[i] - *pa));
    };
    int foot_corners = 0, facade_points = 0;
    std::vector<bool> in_is_facade;  // parallel to in.line_e
    // A corner agrees within corner_inlier_px, or within corner_inlier_m of the map at its depth when that is more:
    // the map's corners are known to a few centimetres, which at a low altitude is more than 3 px (campus seed 31
    // photo 23 at 46 m, 28 m above the roof: a right pose whose one corner was 3.5 px off, 6 cm).
    for (size_t i = 0; i < obs.corner_xy.size(); ++i) {
      const Eigen::Vector3d x_cam = pose * obs.corner_x[i];
      const auto q = adjusted.Project(x_cam);
      const double radius = x_cam.z() > 0 ? std::max(inlier_px, options_.corner_inlier_m * adjusted.MeanFocalLength() / x_cam.z()) : inlier_px;
      if (q && (*q - obs.corner_xy[i]).norm() <= radius) {
        in.corner_xy.push_back(obs.corner_xy[i]);
        in.corner_x.push_back(obs.corner_x[i]);
      }
    }
    for (const FootJunction& fj : foot_junctions) {
      const auto qf = adjusted.Project(pose * fj.foot), qt = adjusted.Project(pose * fj.top);
      if (!qf || !qt) continue;
      const Eigen::Vector2d edge = *qt - *qf;
      const double px_per_m = edge.norm() / std::max(1e-6, fj.top.z() - fj.foot.z());
      const Eigen::Vector2d dir = edge.normalized(), off = fj.xy - *qf;
      if (std::abs(Eigen::Vector2d(-dir.y(), dir.x()).dot(off)) <= inlier_px && std::abs(dir.dot(off)) <= std::max(inlier_px, 1.0 * px_per_m)) ++foot_corners;
    }
    // The spread of the wall-top directions: each wall top counts at most spread_points_per_wall of its points, so
    // that a short wall counts as a direction beside long ones (Rotterdam photo 3: two corners at the ends of a
    // 2.2 m notch between three long parallel walls, spread 0.04 by points, right at 12 cm).
    Eigen::Matrix2d direction_tensor = Eigen::Matrix2d::Zero();
    std::map<int, int> top_points_of_line;  // wall-top inlier points per map line
    for (size_t i = 0; i < obs.line_e.size(); ++i) {
      if (line_error(adjusted, pose, i) > inlier_px) continue;
      in.line_e.push_back(obs.line_e[i]);
      in.line_a.push_back(obs.line_a[i]);
      in.line_b.push_back(obs.line_b[i]);
      facade_points += line_is_facade[i];
      in_is_facade.push_back(line_is_facade[i]);
      if (line_is_facade[i]) continue;  // the spread is that of the wall tops (as the acceptance rule was set on them)
      ++top_points_of_line[line_map_index[i]];
    }
    for (const auto& [m, points] : top_points_of_line) {
      const Eigen::Vector2d d = (map_lines[static_cast<size_t>(m)].b - map_lines[static_cast<size_t>(m)].a).head<2>().normalized();
      const int weight = options_.spread_points_per_wall > 0 ? std::min(points, options_.spread_points_per_wall) : points;
      direction_tensor += weight * d * d.transpose();
    }
    res.num_matches = static_cast<int>(obs.corner_xy.size() + obs.line_e.size());
    res.num_inliers = static_cast<int>(in.corner_xy.size() + in.line_e.size());
    res.scores["corner_inliers"] = static_cast<double>(in.corner_xy.size());
    res.scores["corner_candidates"] = static_cast<double>(obs.corner_xy.size());
    res.scores["line_point_inliers"] = static_cast<double>(in.line_e.size());
    res.scores["line_point_candidates"] = static_cast<double>(obs.line_e.size());
    if (options_.facades) {
      res.scores["foot_corner_inliers"] = foot_corners;
      res.scores["facade_line_point_inliers"] = facade_points;
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(direction_tensor);
    const double spread = eig.eigenvalues()(1) > 0 ? eig.eigenvalues()(0) / eig.eigenvalues()(1) : 0.0;
    res.scores["line_direction_spread"] = spread;
    if (!options_.debug_dir.empty()) {
      const double ds = std::min(1.0, 1600.0 / std::max(lines.width, lines.height));
      cv::Mat img(static_cast<int>(lines.height * ds), static_cast<int>(lines.width * ds), CV_8UC3, cv::Scalar(255, 255, 255));
      const auto P = [&](const Eigen::Vector2d& v) { return cv::Point2d(v.x() * ds, v.y() * ds); };
      for (const ImageSeg& g : segs) cv::line(img, P(g.a), P(g.b), cv::Scalar(160, 160, 160), 1, cv::LINE_AA);
      for (const MapLine& m : map_lines) {
        if (!facade_seen(m, pose.InverseTranslation(), pose, adjusted)) continue;
        const auto pa = adjusted.Project(pose * m.a), pb = adjusted.Project(pose * m.b);
        if (pa && pb) cv::line(img, P(*pa), P(*pb), m.kind == LineKind::kWallTop ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 140, 255), 1, cv::LINE_AA);
      }
      for (const Eigen::Vector2d& e : in.line_e) cv::circle(img, P(e), 2, cv::Scalar(255, 120, 0), -1, cv::LINE_AA);
      if (const auto truth = DebugTruthPose()) {
        for (const MapLine& m : map_lines) {
          if (!facade_seen(m, truth->InverseTranslation(), *truth, camera)) continue;
          const auto pa = camera.Project(*truth * m.a), pb = camera.Project(*truth * m.b);
          if (pa && pb) cv::line(img, P(*pa), P(*pb), cv::Scalar(0, 200, 0), 1, cv::LINE_AA);
        }
      }
      for (const MapCorner& c : corners) {
        const auto q = adjusted.Project(pose * c.p);
        if (q) cv::circle(img, P(*q), 6, cv::Scalar(0, 0, 255), 1, cv::LINE_AA);
      }
      for (const Eigen::Vector2d& x : in.corner_xy) cv::circle(img, P(x), 3, cv::Scalar(0, 160, 0), -1, cv::LINE_AA);
      cv::imwrite(options_.debug_dir + (index == 0 ? std::string("/refined.png") : "/refined-" + std::to_string(index) + ".png"), img);
    }
    // Lines alone can be matched to a parallel edge one step off (a facade's window rows, a lower roof next to the
    // wall top) and still fit well: a localized pose needs corners, which lines cannot fake.
    // Foot corners do not count: on a map of another campus two foot corners and a few lines fitted a photo (the
    // height of a foot is not known well enough to pin the point along its edge, so they are weaker than top corners).
    const int corner_inliers = static_cast<int>(in.corner_xy.size());
    const std::string corner_problem = TooFewCornersProblem(corner_inliers, spread, in.line_e.size(), options_);
    // (The pose is still adjusted and verified when the corners are too few, so that the rejected pose and its scores
    // say how far it got.)
    if (in.corner_xy.size() * 2 + in.line_e.size() < 8) return Fail(res, corner_problem.empty() ? "too few correspondences" : corner_problem);
    Eigen::Matrix3d jackknife = Eigen::Matrix3d::Zero();
    double focal_sigma = std::numeric_limits<double>::quiet_NaN();
    if (!AdjustOverheadPose(camera, in, attitude, yaw_known, tilt_sigma, yaw_sigma, height_prior, inlier_px, refine_focal, &pose, &focal_factor,
                            &res.covariance, &has_cov, options_.map_sigma_m, options_.jackknife_covariance ? &jackknife : nullptr, prior.focal_sigma_rel,
                            &focal_sigma)) {
      return Fail(res, "refinement diverged (Ceres)");
    }
    res.has_covariance = has_cov;
    if (has_cov && options_.jackknife_covariance) res.scores["jackknife_position_sigma_m"] = std::sqrt(std::max(0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(jackknife).eigenvalues().maxCoeff()));
    res.cam_from_map = pose;
    {
      const Camera fin = WithFocalFactor(camera, focal_factor);
      // The RMS that gates the pose is that of the corners and wall tops: the facade lines (feet at the plane's lowest
      // point, shadows beside them) are noisier and reported apart (facade_rms_px).
      double sq = 0, sq_corner = 0, sq_facade = 0;
      size_t n_top_lines = 0;
      for (size_t i = 0; i < in.corner_xy.size(); ++i) {
        const auto q = fin.Project(pose * in.corner_x[i]);
        const double e2 = q ? (*q - in.corner_xy[i]).squaredNorm() : 1e6;
        sq += e2;
        sq_corner += e2;
      }
      for (size_t i = 0; i < in.line_e.size(); ++i) {
        const double e2 = std::pow(line_error(fin, pose, i), 2);
        if (in_is_facade[i]) {
          sq_facade += e2;
        } else {
          sq += e2;
          ++n_top_lines;
        }
      }
      res.reprojection_rms_px = std::sqrt(sq / static_cast<double>(std::max<size_t>(1, in.corner_xy.size() + n_top_lines)));
      if (facade_points > 0) res.scores["facade_rms_px"] = std::sqrt(sq_facade / facade_points);
      if (!in.corner_xy.empty()) res.scores["corner_rms_px"] = std::sqrt(sq_corner / static_cast<double>(in.corner_xy.size()));
      if (refine_focal) {
        res.scores["focal_factor"] = focal_factor;
        if (std::isfinite(focal_sigma)) res.scores["focal_sigma_rel"] = focal_sigma;
        res.estimated_camera = fin;
      }
    }
    res.scores["refinement_shift_m"] = (pose.InverseTranslation() - centre0).norm();
    // With --debug-dir and a known pose (as for the drawings): the corners and line residuals at both, on stderr.
    if (const auto truth = options_.debug_dir.empty() ? std::nullopt : DebugTruthPose()) {
      const Camera fin = WithFocalFactor(camera, focal_factor);
      for (size_t i = 0; i < in.corner_xy.size(); ++i) {
        const auto q = fin.Project(pose * in.corner_x[i]), qt = camera.Project(*truth * in.corner_x[i]);
        std::fprintf(stderr, "corner %zu X %.2f %.2f %.2f obs %.1f %.1f ours %.1f %.1f truth %.1f %.1f\n", i, in.corner_x[i].x(), in.corner_x[i].y(), in.corner_x[i].z(),
                     in.corner_xy[i].x(), in.corner_xy[i].y(), q ? q->x() : -1, q ? q->y() : -1, qt ? qt->x() : -1, qt ? qt->y() : -1);
      }
      double sq = 0, sqt = 0, sq_f = 0, sqt_f = 0;
      size_t n_f = 0;
      const bool debug_lines = std::getenv("GEOLOC_DEBUG_LINES") != nullptr;  // every line observation, its map line and its residuals at both poses
      for (size_t i = 0; i < in.line_e.size(); ++i) {
        const double e = line_error(fin, pose, i), et = line_error(camera, *truth, i);
        sq += e * e;
        sqt += et * et;
        if (in_is_facade[i]) sq_f += e * e, sqt_f += et * et, ++n_f;
        if (debug_lines) std::fprintf(stderr, "line %zu %s a %.2f %.2f %.2f b %.2f %.2f %.2f obs %.1f %.1f res ours %.2f truth %.2f\n", i, in_is_facade[i] ? "facade" : "top",
                     in.line_a[i].x(), in.line_a[i].y(), in.line_a[i].z(), in.line_b[i].x(), in.line_b[i].y(), in.line_b[i].z(), in.line_e[i].x(), in.line_e[i].y(), e, et);
      }
      const size_t n_lines = std::max<size_t>(1, in.line_e.size());
      const Eigen::Vector3d c = pose.InverseTranslation(), ct = truth->InverseTranslation();
      std::fprintf(stderr, "of them %zu facade lines: rms ours %.2f truth %.2f; wall tops: rms ours %.2f truth %.2f\n", n_f, std::sqrt(sq_f / std::max<size_t>(1, n_f)),
                   std::sqrt(sqt_f / std::max<size_t>(1, n_f)), std::sqrt((sq - sq_f) / std::max<size_t>(1, in.line_e.size() - n_f)),
                   std::sqrt((sqt - sqt_f) / std::max<size_t>(1, in.line_e.size() - n_f)));
      std::fprintf(stderr, "lines %zu rms ours %.2f truth %.2f; centre ours %.2f %.2f %.2f truth %.2f %.2f %.2f\n", in.line_e.size(), std::sqrt(sq / n_lines), std::sqrt(sqt / n_lines),
                   c.x(), c.y(), c.z(), ct.x(), ct.y(), ct.z());
    }
    std::optional<double> gps_offset_m;  // the refined camera's horizontal distance to the GPS fix
    if (prior.position_xy) {
      gps_offset_m = (pose.InverseTranslation().head<2>() - *prior.position_xy).norm();
      res.scores["gps_offset_m"] = *gps_offset_m;
      res.scores["gps_offset_sigmas"] = *gps_offset_m / prior.position_sigma_m;
    }
    // The Mahalanobis distance of the refined centre to the GPS fix and the altitude (the prior gate below).
    int prior_dof = 1;
    double prior_chi2 = std::pow((pose.InverseTranslation().z() - height_prior.z_m) / height_prior.sigma_m, 2);
    if (prior.position_xy) {
      prior_chi2 += (pose.InverseTranslation().head<2>() - *prior.position_xy).squaredNorm() / std::pow(prior.position_sigma_m, 2);
      prior_dof += 2;
    }
    res.scores["prior_chi2"] = prior_chi2;
    // How far gravity in the refined camera frame is from the gimbal's (the tilt prior's residual, degrees).
    std::optional<double> tilt_from_gimbal_deg;
    if (attitude) {
      const Eigen::Vector3d down(0, 0, -1);
      const Eigen::Vector3d g = pose.rotation.toRotationMatrix() * down, g_gimbal = attitude->transpose() * down;
      tilt_from_gimbal_deg = std::acos(std::clamp(g.dot(g_gimbal), -1.0, 1.0)) * 180 / kPi;
      res.scores["tilt_from_gimbal_deg"] = *tilt_from_gimbal_deg;
    }
    // The evidence the acceptance rules weigh (DecideOverheadPose).
    OverheadPoseEvidence ev;
    ev.corner_inliers = corner_inliers;
    ev.line_points = in.line_e.size();
    ev.line_direction_spread = spread;
    // Verification: the share of the wall tops in view (by length) that image edges explain at the final pose. A
    // match to the wrong building can fit its corners and lines and still leave the other walls in view unexplained.
    {
      const Camera fin = WithFocalFactor(camera, focal_factor);
      const Eigen::Vector3d final_centre = pose.InverseTranslation();
      int total = 0, explained = 0, facade_total = 0, facade_explained = 0;
      for (const MapLine& m : map_lines) {
        const bool facade = m.kind != LineKind::kWallTop;
        if (facade && !facade_seen(m, final_centre, pose, fin)) continue;
        int& n_total = facade ? facade_total : total;
        int& n_explained = facade ? facade_explained : explained;
        const auto pa = fin.Project(pose * m.a), pb = fin.Project(pose * m.b);
        if (!pa || !pb) continue;
        const Eigen::Vector2d d = *pb - *pa;
        const double len = d.norm();
        if (len < sample_px) continue;
        const Eigen::Vector2d dir = d / len;
        const int pieces = static_cast<int>(len / sample_px);
        // Only the samples inside the photo count: those between the ends of the line clipped to it (to a box 1 px
        // wider each side, and one sample of margin). A line passing near the camera projects millions of px long:
        // sampling all of it took 3 s for one hypothesis of a low photo.
        Eigen::Vector2d ca = *pa + Eigen::Vector2d::Ones(), cb = *pb + Eigen::Vector2d::Ones();
        if (!ClipSegment(lines.width + 2.0, lines.height + 2.0, &ca, &cb)) continue;
        const double t_in = dir.dot(ca - Eigen::Vector2d::Ones() - *pa) / len, t_out = dir.dot(cb - Eigen::Vector2d::Ones() - *pa) / len;
        const int i_first = std::max(0, static_cast<int>(std::floor(std::min(t_in, t_out) * pieces)) - 1);
        const int i_last = std::min(pieces, static_cast<int>(std::ceil(std::max(t_in, t_out) * pieces)) + 1);
        for (int i = i_first; i <= i_last; ++i) {
          const Eigen::Vector2d q = *pa + d * (static_cast<double>(i) / pieces);
          if (q.x() < 0 || q.y() < 0 || q.x() >= lines.width || q.y() >= lines.height) continue;
          ++n_total;
          for (const ImageSeg& g : segs) {
            if (std::abs(g.dir.dot(dir)) < line_cos) continue;
            const double along = g.dir.dot(q - g.a);
            if (along < -inlier_px || along > g.length + inlier_px) continue;
            if (std::abs(Eigen::Vector2d(-g.dir.y(), g.dir.x()).dot(q - g.a)) > 2 * inlier_px) continue;
            ++n_explained;
            break;
          }
        }
      }
      const double share = total > 0 ? static_cast<double>(explained) / total : 0.0;
      res.scores["explained_wall_share"] = share;
      // The facades in view (their feet and vertical edges, where the map says the camera sees their outer side) are
      // evidence the wall tops lack: a roof corner matched to a clean step inside another roof predicts a facade
      // beside it where the photo shows flat roof.
      const double facade_px = facade_total * sample_px / k;  // detail px
      const double facade_share = facade_total > 0 ? static_cast<double>(facade_explained) / facade_total : 0.0;
      ev.explained_wall_share = share;
      ev.facade_px_in_view = facade_px;
      ev.explained_facade_share = facade_share;
      if (options_.facades) {
        res.scores["facade_px_in_view"] = facade_px;
        if (facade_total > 0) res.scores["explained_facade_share"] = facade_share;
      }
    }
    ev.gps_offset_m = gps_offset_m;
    ev.gps_sigma_m = prior.position_sigma_m;
    ev.tilt_from_gimbal_deg = tilt_from_gimbal_deg;
    ev.prior_chi2 = prior_chi2;
    ev.prior_dof = prior_dof;
    ev.altitude_offset_m = pose.InverseTranslation().z() - height_prior.z_m;
    ev.refinement_shift_m = res.scores.at("refinement_shift_m");
    ev.reprojection_rms_px = res.reprojection_rms_px;
    ev.detail_px = k;
    ev.focal_px = WithFocalFactor(camera, focal_factor).MeanFocalLength();
    for (const Eigen::Vector3d& x : in.corner_x) ev.corner_depth_m += (pose * x).z() / static_cast<double>(in.corner_x.size());
    ev.has_covariance = has_cov;
    ev.position_sigma_m = res.PositionSigmaM();
    const OverheadPoseDecision decision = DecideOverheadPose(ev, options_);
    if (decision.single_corner_with_facades) res.scores["single_corner_with_facades"] = 1;
    if (decision.decided_by_gps) res.scores["decided_by_gps"] = 1;
    if (decision.refused_by_priors_only) res.scores["refused_by_priors_only"] = 1;
    if (!decision.accepted) return Fail(res, decision.reason);
    res.localized = true;
    res.status = "localized";
    res.reason = "ok";
    return res;
  };
  // A low view of a facade seen obliquely shows two parallel edges a few px apart, the wall's top and its foot: a
  // refinement that put the top on the foot's edge leaves the facade unexplained (its foot predicted on the ground
  // beyond). From there, the pose that puts each seen foot where its top is now: the camera moved out along each
  // seen facade's outward normal n by (top - foot) / (camera z - top) x its distance to the wall, over all seen facades
  // by least squares (weights: their lengths in the photo; along a wall no move).
  const auto facade_shifted = [&](const Hypothesis& h, const LocalizationResult& v) -> std::optional<Hypothesis> {
    if (!options_.facade_shift_retry || !v.has_pose || v.localized) return std::nullopt;
    const auto in_view = v.scores.find("facade_px_in_view"), share = v.scores.find("explained_facade_share");
    if (in_view == v.scores.end() || in_view->second < kFacadeShiftMinPx) return std::nullopt;
    if (share != v.scores.end() && share->second >= options_.min_facade_share) return std::nullopt;
    const Rigid3d& pose = v.cam_from_map;
    const Eigen::Vector3d c = pose.InverseTranslation();
    Eigen::Matrix2d normal = Eigen::Matrix2d::Zero();
    Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
    for (const MapLine& m : map_lines) {
      if (m.kind != LineKind::kWallFoot || !facade_seen(m, c, pose, camera)) continue;
      const auto pa = camera.Project(pose * m.a), pb = camera.Project(pose * m.b);
      if (!pa || !pb) continue;
      Eigen::Vector2d ca = *pa, cb = *pb;
      if (!ClipSegment(lines.width, lines.height, &ca, &cb)) continue;
      const double w = (cb - ca).norm();
      const double ratio = (m.top_z - m.a.z()) / (c.z() - m.top_z);
      if (w < options_.line_sample_px * k || !(ratio > 0)) continue;
      const Eigen::Vector2d& out = m.out_a;
      const double move = -ratio * out.dot(m.a.head<2>() - c.head<2>());
      normal += w * out * out.transpose();
      rhs += w * move * out;
    }
    if (normal.trace() <= 0) return std::nullopt;
    const Eigen::Vector2d d = (normal + 1e-6 * normal.trace() * Eigen::Matrix2d::Identity()).ldlt().solve(rhs);
    if (!d.allFinite() || d.norm() < 0.05 || d.norm() > kFacadeShiftMaxM) return std::nullopt;
    Hypothesis shifted = h;
    shifted.xy = c.head<2>() + d;
    shifted.z = c.z();
    return shifted;
  };
  std::vector<LocalizationResult> verified;
  t = Clock::now();
  for (size_t i = 0; i < candidates.size(); ++i) {
    const auto t_hypothesis = Clock::now();
    verified.push_back(verify(*candidates[i], r, static_cast<int>(i)));
    if (const auto shifted = facade_shifted(*candidates[i], verified.back())) {
      const double shift_m = (shifted->xy - verified.back().CameraCentre().head<2>()).norm();
      LocalizationResult again = verify(*shifted, r, static_cast<int>(i));
      if (!options_.debug_dir.empty()) std::fprintf(stderr, "hypothesis %zu shifted %.2f m to its facades' feet: %s\n", i, shift_m, again.reason.c_str());
      if (again.localized) {
        again.scores["facade_shift_m"] = shift_m;
        verified.back() = std::move(again);
      }
    }
    // A pose on few corners can settle in the basin of a wrong association of its lines: seed 42 photo 34, started
    // 7.5 cm below the altitude (the chamfer search's height), refined 0.36 m too low on one corner at an RMS of 0.23
    // px; started at the altitude, on two corners at 0.08 px, 4 cm off. The minimum is refined again from the
    // altitude's height; both go to ChooseVerifiedPose (within 4 sigmas one pose: the one on more corners stands).
    if (options_.altitude_restart && std::abs(candidates[i]->z - z0) > 1e-3 && verified.back().has_pose &&
        verified.back().scores.count("corner_inliers") && verified.back().scores.at("corner_inliers") < options_.min_corners) {
      Hypothesis at_altitude = *candidates[i];
      at_altitude.z = z0;
      verified.push_back(verify(at_altitude, r, static_cast<int>(i)));
      verified.back().scores["altitude_restart"] = 1;
    }
    verified.back().seconds["refinement"] = Since(t_hypothesis);  // this hypothesis: corners, lines, adjustment, verification
    if (!options_.debug_dir.empty()) {  // each hypothesis on stderr, for diagnosis (the distance to a known pose with GEOLOC_DEBUG_POSE)
      const LocalizationResult& v = verified.back();
      const auto score = [&](const char* key) { const auto it = v.scores.find(key); return it == v.scores.end() ? std::nan("") : it->second; };
      const auto truth = DebugTruthPose();
      const Eigen::Vector3d c = v.cam_from_map.InverseTranslation();
      std::fprintf(stderr, "hypothesis %zu: chamfer %.3f at %.2f %.2f; refined %.2f %.2f %.2f%s; corners %.0f lines %.0f facade %.0f spread %.2f share %.2f facade share %.2f of %.0f px chi2 %.1f gps %.2f sigmas tilt %.2f deg rms %.2f; %s\n", i,
                   candidates[i]->cost, candidates[i]->xy.x(), candidates[i]->xy.y(), c.x(), c.y(), c.z(),
                   truth ? (" (" + Fmt((c - truth->InverseTranslation()).norm()) + " m from the known pose)").c_str() : "", score("corner_inliers"),
                   score("line_point_inliers"), score("facade_line_point_inliers"), score("line_direction_spread"), score("explained_wall_share"), score("explained_facade_share"), score("facade_px_in_view"), score("prior_chi2"), score("gps_offset_sigmas"), score("tilt_from_gimbal_deg"),
                   v.reprojection_rms_px, v.reason.c_str());
    }
  }
  r.scores["verified_hypotheses"] = static_cast<double>(verified.size());
  const double seconds_hypotheses = Since(t);
  LocalizationResult out = ChooseVerifiedPose(std::move(verified), options_);
  out.seconds["hypotheses"] = seconds_hypotheses;  // all of them
  out.seconds["total_localizer"] = Since(t0);
  return out;
}

LocalizationResult ChooseVerifiedPose(std::vector<LocalizationResult> verified, const OverheadLocalizerOptions& o) {
  if (verified.empty()) throw std::invalid_argument("ChooseVerifiedPose: no hypothesis");
  int chosen = -1, same_poses = 0, outranked = 0, outranked_by_priors = 0;
  // Two minima (more than ambiguity_distance_m apart) can refine to one pose: within 4 sigmas of their position
  // covariances (chi-square 3 dof, 0.999) and 1 deg, they are that pose, not an ambiguity (a campus photo without
  // GPS: two minima refined 0.1 m apart on the same 5 corners were "ambiguous").
  const auto same_pose = [](const LocalizationResult& a, const LocalizationResult& b) {
    const double d3 = (a.cam_from_map.InverseTranslation() - b.cam_from_map.InverseTranslation()).norm();
    const double sigma = std::hypot(a.MaxPositionSigmaM(), b.MaxPositionSigmaM());
    const double angle_deg = a.cam_from_map.rotation.angularDistance(b.cam_from_map.rotation) * 180 / kPi;
    return std::isfinite(sigma) && d3 <= 4 * sigma && angle_deg <= 1.0;
  };
  for (int i = 0; i < static_cast<int>(verified.size()); ++i) {
    if (!verified[static_cast<size_t>(i)].localized) continue;
    if (chosen >= 0) {
      const LocalizationResult& a = verified[static_cast<size_t>(chosen)];
      const LocalizationResult& b = verified[static_cast<size_t>(i)];
      const double d = (a.cam_from_map.InverseTranslation() - b.cam_from_map.InverseTranslation()).head<2>().norm();
      // One pose: the one on more corners stands, else the better chamfer minimum.
      if (same_pose(a, b)) {
        ++same_poses;
        if (b.scores.at("corner_inliers") > a.scores.at("corner_inliers")) chosen = i;
        continue;
      }
      // A pose on min_corners corners or more stands on its own; one on fewer was admitted by the weaker rules (wall
      // tops in two directions, the facades in view, the GPS fix). Against one on at least outrank_corner_ratio
      // times its corners it is the look-alike: campus seed 21 photo 13 without GPS, the truth on 4 corners and a
      // roof 83 m off on 2 (42 % of its facades explained). Equal evidence (repetitive buildings) stays ambiguous.
      const double ca = a.scores.at("corner_inliers"), cb = b.scores.at("corner_inliers");
      const auto outranks = [&](double strong, double weak) {
        return o.outrank_corner_ratio > 0 && strong >= o.min_corners && weak < o.min_corners && strong >= o.outrank_corner_ratio * weak;
      };
      if (outranks(ca, cb) || outranks(cb, ca)) {
        ++outranked;
        if (outranks(cb, ca)) chosen = i;
        continue;
      }
      // Two poses the photo cannot tell apart, which the sensors can: the chi-square of the GPS fix, the altitude
      // and the gimbal's gravity (tilt_sigma_deg), lower by outrank_prior_chi2 for one of them (odds of 100 to 1 at
      // 9.21). Campus photo 25 with a 5 m GPS sigma: the truth on 2 corners at chi-square 0.6 + 1.0 (tilt), a look-alike
      // 12.6 m off on 1 corner and its facades at 6.0 + 7.6. Without GPS two roofs far apart at one height differ
      // little: they stay ambiguous.
      const auto sensor_chi2 = [&](const LocalizationResult& x) {
        const auto chi2 = x.scores.find("prior_chi2"), tilt = x.scores.find("tilt_from_gimbal_deg");
        if (chi2 == x.scores.end()) return std::numeric_limits<double>::quiet_NaN();
        return chi2->second + (tilt == x.scores.end() || !(o.tilt_sigma_deg > 0) ? 0.0 : std::pow(tilt->second / o.tilt_sigma_deg, 2));
      };
      const double sa = sensor_chi2(a), sb = sensor_chi2(b);
      if (o.outrank_prior_chi2 > 0 && std::isfinite(sa) && std::isfinite(sb) && std::abs(sa - sb) >= o.outrank_prior_chi2) {
        ++outranked_by_priors;
        if (sb < sa) chosen = i;
        continue;
      }
      LocalizationResult out = a;
      out.scores["second_minimum_cost_px"] = b.scores.at("chamfer_mean_px");
      out.scores["second_minimum_distance_m"] = d;
      out.scores["verified_hypotheses"] = static_cast<double>(verified.size());
      out.localized = false;
      out.num_inliers = 0;
      return Fail(out, "ambiguous: two chamfer minima " + Fmt(d, 1) + " m apart both verify (" + Fmt(a.scores.at("corner_inliers"), 0) + " and " +
                           Fmt(b.scores.at("corner_inliers"), 0) + " corners; repetitive buildings?)");
    }
    chosen = i;
  }
  // A pose on fewer than min_corners corners that the sensors admitted (GPS window, facades) against a pose
  // elsewhere that fits the photo better (as many corners or more, at a lower chamfer cost) and that the sensor-prior
  // gate alone refused: the photo and the sensors disagree, and a GPS fix can be 3 sigmas off where a corner is not
  // (low survey photo 59: the truth on 1 corner, 96 % of its facades explained, refused 2.9 GPS sigmas from its
  // fix; a pose 4.3 m off on no corner, 1.45 sigmas from it, reported with a 0.1 m sigma). Neither is reported.
  if (chosen >= 0 && o.rivals_refused_by_priors && verified[static_cast<size_t>(chosen)].scores.at("corner_inliers") < o.min_corners) {
    const LocalizationResult& a = verified[static_cast<size_t>(chosen)];
    const double ca = a.scores.at("corner_inliers");
    for (const LocalizationResult& b : verified) {
      if (b.localized || !b.has_pose || !b.scores.count("refused_by_priors_only") || same_pose(a, b)) continue;
      const double cb = b.scores.at("corner_inliers");
      const double cost_a = a.scores.at("chamfer_mean_px"), cost_b = b.scores.at("chamfer_mean_px");
      // Better on both counts: a rival on more corners at a higher chamfer cost (low seed 12 photo 20 with a GPS
      // bias: the truth on 1 corner at 2.85 px, a pose 13.6 m off on 2 at 3.94 px and 4.6 GPS sigmas) is no rival.
      if (!(cb >= ca && cost_b < cost_a)) continue;
      const double d = (a.cam_from_map.InverseTranslation() - b.cam_from_map.InverseTranslation()).head<2>().norm();
      LocalizationResult out = a;
      out.scores["rival_distance_m"] = d;
      out.scores["rival_corner_inliers"] = cb;
      out.scores["rival_chamfer_mean_px"] = cost_b;
      out.scores["verified_hypotheses"] = static_cast<double>(verified.size());
      out.localized = false;
      out.num_inliers = 0;
      return Fail(out, "ambiguous: the pose on " + Fmt(ca, 0) + " corners (chamfer " + Fmt(cost_a) + " px) lies " + Fmt(d, 1) + " m from one on " + Fmt(cb, 0) +
                           " corners that fits the photo better (chamfer " + Fmt(cost_b) + " px) but is " + b.reason);
    }
  }
  LocalizationResult& out = verified[static_cast<size_t>(chosen >= 0 ? chosen : 0)];
  out.scores["verified_hypotheses"] = static_cast<double>(verified.size());
  if (same_poses > 0) out.scores["same_pose_hypotheses"] = same_poses;
  if (outranked > 0) out.scores["outranked_hypotheses"] = outranked;
  if (outranked_by_priors > 0) out.scores["outranked_by_priors_hypotheses"] = outranked_by_priors;
  return out;
}

PairAlignment AlignOverlappingNadirImages(const ImageLines& a, const ImageLines& b, double scale, const OverheadLocalizerOptions& o,
                                          double max_shift, const PairPriors& priors) {
  o.Check();
  const double w = static_cast<double>(o.working_size_px) / std::max(a.width, a.height);
  const int ww = std::max(2, static_cast<int>(std::lround(a.width * w))), wh = std::max(2, static_cast<int>(std::lround(a.height * w)));
  std::vector<Segment2d> target, tmpl;
  for (const Segment2d& s : a.segments) {
    if (s.Length() * a.detail_scale >= o.min_segment_px) target.push_back({s.a * w, s.b * w});
  }
  const Eigen::Vector2d ca(0.5 * a.width, 0.5 * a.height), cb(0.5 * b.width, 0.5 * b.height);
  for (const Segment2d& s : b.segments) {
    if (s.Length() * b.detail_scale >= 2 * o.min_segment_px) tmpl.push_back({(s.a - cb) * w * scale, (s.b - cb) * w * scale});
  }
  // The longest 300 segments of B are the template (the cost of a placement grows with the template's size).
  std::sort(tmpl.begin(), tmpl.end(), [](const Segment2d& x, const Segment2d& y) { return x.Length() > y.Length(); });
  if (tmpl.size() > 300) tmpl.resize(300);
  PairAlignment out;
  out.scale = scale;
  if (target.size() < 10 || tmpl.size() < 10) {
    out.chamfer_px = o.fdcm.truncation_px;
    return out;
  }
  const DirectionalChamferMap dcm(target, ww, wh, o.fdcm);
  const auto peaks = SpectrumRotationPeaks(HoughSpectrum(tmpl, o.hough), HoughSpectrum(target, o.hough), o.max_rotation_peaks, 0.5);
  const Eigen::Vector2d cw = ca * w;
  const double l_min = o.min_template_px * std::max(ww, wh);
  const auto cost = [&](double theta, const Eigen::Vector2d& t) {
    const Eigen::Matrix2d r = Eigen::Rotation2Dd(theta).toRotationMatrix();
    ChamferCost c;
    for (const Segment2d& s : tmpl) {
      const Eigen::Vector2d pa = r * s.a + cw + t, pb = r * s.b + cw + t;
      dcm.AddSegmentCost(pa, pb, dcm.Channel(std::atan2(pb.y() - pa.y(), pb.x() - pa.x())), &c);
    }
    return c.PaddedMean(o.fdcm.truncation_px, l_min);
  };
  double best = 1e300, best_theta = 0;
  Eigen::Vector2d best_t = Eigen::Vector2d::Zero();
  const double rx = max_shift * ww, ry = max_shift * wh, step = 5;
  const Eigen::Vector2d t0 = priors.shift_prior_px ? Eigen::Vector2d(*priors.shift_prior_px * w) : Eigen::Vector2d::Zero();
  std::vector<double> thetas;
  for (const RotationPeak& p : peaks) {
    for (double twin : {0.0, kPi}) {
      const double theta = p.angle_rad + twin;
      if (priors.rotation_prior_rad && AngleDiff(WrapTwoPi(theta), WrapTwoPi(*priors.rotation_prior_rad)) > priors.rotation_window_rad) continue;
      thetas.push_back(theta);
    }
  }
  if (thetas.empty() && priors.rotation_prior_rad) {  // no Hough peak near the prior: the prior itself, said in the result
    thetas.push_back(*priors.rotation_prior_rad);
    out.rotation_from_prior = true;
  }
  for (const double theta : thetas) {
    {
      ++out.rotation_hypotheses;
      for (double ty = t0.y() - ry; ty <= t0.y() + ry; ty += step) {
        for (double tx = t0.x() - rx; tx <= t0.x() + rx; tx += step) {
          const double v = cost(theta, Eigen::Vector2d(tx, ty));
          if (v < best) best = v, best_theta = theta, best_t = Eigen::Vector2d(tx, ty);
        }
      }
    }
  }
  // Local descent in translation and rotation.
  double dt = step, dth = 0.5 * kPi / 180;
  for (int iter = 0; iter < 200 && dt > 0.1; ++iter) {
    bool improved = false;
    for (int dim = 0; dim < 3; ++dim) {
      for (int sign : {-1, 1}) {
        Eigen::Vector2d t = best_t;
        double th = best_theta;
        if (dim == 0) t.x() += sign * dt;
        if (dim == 1) t.y() += sign * dt;
        if (dim == 2) th += sign * dth;
        const double v = cost(th, t);
        if (v < best) best = v, best_t = t, best_theta = th, improved = true;
      }
    }
    if (!improved) dt *= 0.5, dth *= 0.5;
  }
  out.rotation_rad = WrapTwoPi(best_theta);
  out.translation_px = best_t / w;
  out.chamfer_px = best;
  return out;
}

}  // namespace geoloc
