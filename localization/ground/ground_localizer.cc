#include "localization/ground/ground_localizer.h"
#include "localization/ground/pose_covariance.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/features2d.hpp>
#include <set>

#include "formats/core/error.h"
#include "formats/core/log.h"

namespace geoloc {

namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

struct Match2d3d {
  int query = -1;        // query keypoint
  int image_id = -1;     // prior image of the map point
  int keypoint = -1;     // keypoint of that prior image
  Eigen::Vector3d point; // map frame
};

LocalizationResult Fail(LocalizationResult r, const std::string& reason) {
  r.localized = false;
  r.status = "not_localized";
  r.reason = reason;
  return r;
}

// Undistorted pixel coordinates of the query keypoints (the PnP solvers work on a pinhole camera).
bool Undistorted(const Camera& camera, const Eigen::Vector4f& kp, cv::Point2d* out) {
  const auto u = camera.UndistortPixel(kp.head<2>().cast<double>());
  if (!u) return false;
  *out = cv::Point2d(u->x(), u->y());
  return true;
}

cv::Matx33d PinholeMatrix(const Camera& camera) {
  const Camera p = camera.UndistortedPinhole();
  return cv::Matx33d(p.params[0], 0, p.params[2], 0, p.params[1], p.params[3], 0, 0, 1);
}

Rigid3d FromRvecTvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat r;
  cv::Rodrigues(rvec, r);
  Eigen::Matrix3d re;
  cv::cv2eigen(r, re);
  // OpenCV's pixel centres are at integers, ours at +0.5: the caller passes +0.5 coordinates with cx + 0.5 in K
  // consistently, so no shift is needed here.
  return Rigid3d(re, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
}

constexpr size_t kMaxCameraParams = 12;  // FULL_OPENCV, the largest model

struct ReprojectionCost {
  ReprojectionCost(const Camera& camera, const Eigen::Quaterniond& r0, const Eigen::Vector2d& xy, const Eigen::Vector3d& x)
      : camera_(camera), r0_(r0.toRotationMatrix()), xy_(xy), x_(x) {
    GEOLOC_CHECK(camera.params.size() <= kMaxCameraParams, "camera with more parameters than any model");
  }
  template <typename T>
  bool operator()(const T* w, const T* c, T* residual) const {
    const T zero(0);
    return (*this)(w, c, &zero, residual);
  }
  // With the focal length a parameter too: `log_focal` scales the camera's focal(s) by exp(log_focal).
  template <typename T>
  bool operator()(const T* w, const T* c, const T* log_focal, T* residual) const {
    const T d[3] = {T(x_.x()) - c[0], T(x_.y()) - c[1], T(x_.z()) - c[2]};
    T rd[3];
    ceres::AngleAxisRotatePoint(w, d, rd);
    T p[3];
    for (int i = 0; i < 3; ++i) p[i] = T(r0_(i, 0)) * rd[0] + T(r0_(i, 1)) * rd[1] + T(r0_(i, 2)) * rd[2];
    if (p[2] <= T(1e-9)) {
      residual[0] = residual[1] = T(1e3);
      return true;
    }
    // A fixed array, not a vector: this runs for every residual of every solver iteration.
    T params[kMaxCameraParams];
    for (size_t i = 0; i < camera_.params.size(); ++i) params[i] = T(camera_.params[i]);
    const T focal_scale = ceres::exp(log_focal[0]);
    params[0] *= focal_scale;
    if (camera_.model_id == CameraModelId::kPinhole || camera_.model_id == CameraModelId::kOpenCV || camera_.model_id == CameraModelId::kFullOpenCV) {
      params[1] *= focal_scale;  // the models with fx, fy (as Camera::WithFocalScaled)
    }
    T x, y;
    ImgFromCam(camera_.model_id, params, p[0] / p[2], p[1] / p[2], &x, &y);
    residual[0] = x - T(xy_.x());
    residual[1] = y - T(xy_.y());
    return true;
  }
  const Camera& camera_;
  Eigen::Matrix3d r0_;
  Eigen::Vector2d xy_;
  Eigen::Vector3d x_;
};

double ReprojectionError(const Camera& camera, const Rigid3d& cam_from_map, const Eigen::Vector2d& xy,
                         const Eigen::Vector3d& x) {
  const auto p = camera.Project(cam_from_map * x);
  return p ? (*p - xy).norm() : std::numeric_limits<double>::infinity();
}

// Quaternion average (Markley et al. 2007): the principal eigenvector of sum q q^T.
Eigen::Quaterniond AverageQuaternions(const std::vector<Eigen::Quaterniond>& qs) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  for (const Eigen::Quaterniond& q : qs) {
    const Eigen::Vector4d v(q.w(), q.x(), q.y(), q.z());
    m += v * v.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(m);
  const Eigen::Vector4d v = eig.eigenvectors().col(3);
  return Eigen::Quaterniond(v[0], v[1], v[2], v[3]).normalized();
}

}  // namespace

namespace {

// USAC PnP on undistorted points; false when it finds no pose or OpenCV throws (the caller says what that means).
bool TryPnP(const std::vector<cv::Point3d>& obj, const std::vector<cv::Point2d>& img, const Camera& camera, const cv::UsacParams& usac,
            Rigid3d* pose, std::vector<int>* inliers) {
  cv::Mat rvec, tvec;
  try {
    if (!cv::solvePnPRansac(obj, img, PinholeMatrix(camera), cv::noArray(), rvec, tvec, *inliers, usac)) return false;
  } catch (const cv::Exception&) {
    return false;
  }
  *pose = FromRvecTvec(rvec, tvec);
  return true;
}

// The pose refined from `pose` with `camera`, and its final robust (Cauchy) cost over the matches; +inf when the
// refinement fails. Compares focal lengths on the same matches (the focal search and the intrinsics check).
double RefinedRobustCost(const Camera& camera, const std::vector<Eigen::Vector2d>& p2, const std::vector<Eigen::Vector3d>& p3,
                         double loss_px, Rigid3d pose) {
  Eigen::Matrix<double, 6, 6> cov;
  bool has_cov = false;
  if (!RefinePose(camera, p2, p3, loss_px, &pose, &cov, &has_cov)) return std::numeric_limits<double>::infinity();
  const double b2 = loss_px * loss_px;
  double sum = 0;
  for (size_t i = 0; i < p2.size(); ++i) {
    const double e = ReprojectionError(camera, pose, p2[i], p3[i]);
    sum += b2 * std::log1p(e * e / b2);
  }
  return sum;
}

}  // namespace

void GroundLocalizerOptions::Check() const {
  features.Check();
  index.Check();
  ErrorCollector e("ground localizer options");
  if (method != "default" && method != "kim2015") e.Add("method", method, "expected default or kim2015");
  if (estimate_focal && method != "default") e.Add("estimate_focal", "true", "only the default method estimates the focal length");
  if (!(focal_check_ratio >= 0 && focal_check_ratio < 1)) e.Add("focal_check_ratio", FormatValue(focal_check_ratio), "expected in [0, 1)");
  if (mutual_trees < 1) e.Add("mutual_trees", std::to_string(mutual_trees), "expected >= 1");
  if (mutual_checks < 0) e.Add("mutual_checks", std::to_string(mutual_checks), "expected >= 0 (0: exact search)");
  if (knn < 2) e.Add("knn", std::to_string(knn), "expected >= 2");
  if (!(ratio > 0 && ratio <= 1)) e.Add("ratio", FormatValue(ratio), "expected in (0, 1]");
  if (!(same_point_m >= 0)) e.Add("same_point_m", FormatValue(same_point_m), "expected >= 0 m");
  if (num_references < 1) e.Add("num_references", std::to_string(num_references), "expected >= 1");
  if (!(ransac_threshold_px > 0)) e.Add("ransac_threshold_px", FormatValue(ransac_threshold_px), "expected > 0 px");
  if (ransac_iterations < 1) e.Add("ransac_iterations", std::to_string(ransac_iterations), "expected >= 1");
  if (!(ransac_confidence > 0 && ransac_confidence < 1)) e.Add("ransac_confidence", FormatValue(ransac_confidence), "expected in (0, 1)");
  if (min_inliers < 6) e.Add("min_inliers", std::to_string(min_inliers), "expected >= 6");
  if (!(min_inlier_ratio >= 0 && min_inlier_ratio <= 1)) e.Add("min_inlier_ratio", FormatValue(min_inlier_ratio), "expected in [0, 1]");
  if (!(refine_loss_px > 0)) e.Add("refine_loss_px", FormatValue(refine_loss_px), "expected > 0 px");
  if (!(max_refined_rms_px > 0)) e.Add("max_refined_rms_px", FormatValue(max_refined_rms_px), "expected > 0 px");
  if (!(max_position_sigma_m >= 0)) e.Add("max_position_sigma_m", FormatValue(max_position_sigma_m), "expected >= 0 m (0: no limit)");
  if (!(kim_ratio > 0 && kim_ratio <= 1)) e.Add("kim_ratio", FormatValue(kim_ratio), "expected in (0, 1]");
  if (!(kim_homography_px > 0)) e.Add("kim_homography_px", FormatValue(kim_homography_px), "expected > 0 px");
  if (kim_min_matches < 6) e.Add("kim_min_matches", std::to_string(kim_min_matches), "expected >= 6");
  if (!(kim_candidate_factor >= 1)) e.Add("kim_candidate_factor", FormatValue(kim_candidate_factor), "expected >= 1");
  if (kim_min_candidates < 1) e.Add("kim_min_candidates", std::to_string(kim_min_candidates), "expected >= 1");
  if (!(ambiguity_ratio > 0 && ambiguity_ratio <= 1)) e.Add("ambiguity_ratio", FormatValue(ambiguity_ratio), "expected in (0, 1]");
  if (!(ambiguity_distance_m > 0)) e.Add("ambiguity_distance_m", FormatValue(ambiguity_distance_m), "expected > 0 m");
  if (!(ambiguity_angle_deg > 0)) e.Add("ambiguity_angle_deg", FormatValue(ambiguity_angle_deg), "expected > 0 deg");
  if (!(gps_radius_m >= 0)) e.Add("gps_radius_m", FormatValue(gps_radius_m), "expected >= 0 m");
  e.ThrowIfAny();
}

double LocalizationResult::PositionSigmaM() const {
  return has_covariance ? std::sqrt(std::max(0.0, covariance.block<3, 3>(3, 3).trace() / 3)) : 0.0;
}
double LocalizationResult::MaxPositionSigmaM() const {
  if (!has_covariance) return 0.0;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(covariance.block<3, 3>(3, 3));
  return std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff()));
}
double LocalizationResult::RotationSigmaDeg() const {
  return has_covariance ? std::sqrt(std::max(0.0, covariance.block<3, 3>(0, 0).trace() / 3)) * 180 / 3.14159265358979323846 : 0.0;
}

bool RefinePose(const Camera& camera, const std::vector<Eigen::Vector2d>& points2d,
                const std::vector<Eigen::Vector3d>& points3d, double loss_scale_px, Rigid3d* cam_from_map,
                Eigen::Matrix<double, 6, 6>* covariance, bool* has_covariance, double* focal_factor, double* focal_sigma_rel) {
  GEOLOC_CHECK(points2d.size() == points3d.size(), "2D and 3D point counts differ");
  *has_covariance = false;
  if (points2d.size() < 4) return false;
  const Eigen::Quaterniond r0 = cam_from_map->rotation;
  double w[3] = {0, 0, 0};
  const Eigen::Vector3d c0 = cam_from_map->InverseTranslation();
  double c[3] = {c0.x(), c0.y(), c0.z()};
  if (focal_factor != nullptr && !(*focal_factor > 0)) return false;
  double log_f[1] = {focal_factor != nullptr ? std::log(*focal_factor) : 0.0};
  // Match i's residual in `p`: over (w, c), and the log focal `lf` when the focal is refined. (The cost keeps a
  // reference to `cam`: it must outlive the problem.)
  const auto add_residual = [&](ceres::Problem* p, const Camera& cam, const Eigen::Quaterniond& rot, double* wp, double* lf, size_t i) {
    if (focal_factor != nullptr) {
      p->AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 3, 3, 1>(new ReprojectionCost(cam, rot, points2d[i], points3d[i])),
                          new ceres::CauchyLoss(loss_scale_px), wp, c, lf);
    } else {
      p->AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 3, 3>(new ReprojectionCost(cam, rot, points2d[i], points3d[i])),
                          new ceres::CauchyLoss(loss_scale_px), wp, c);
    }
  };
  ceres::Problem problem;
  for (size_t i = 0; i < points2d.size(); ++i) add_residual(&problem, camera, r0, w, log_f, i);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 50;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  if (!summary.IsSolutionUsable()) return false;
  const Eigen::Vector3d wv(w[0], w[1], w[2]);
  const Eigen::Quaterniond dq = wv.norm() > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(wv.norm(), wv.normalized()))
                                              : Eigen::Quaterniond::Identity();
  const Eigen::Quaterniond r = (r0 * dq).normalized();
  const Eigen::Vector3d centre(c[0], c[1], c[2]);
  *cam_from_map = Rigid3d(r, -(r * centre));
  if (focal_factor != nullptr) {
    if (!std::isfinite(log_f[0])) return false;
    *focal_factor = std::exp(log_f[0]);
  }
  const Camera solved = focal_factor != nullptr ? camera.WithFocalScaled(*focal_factor) : camera;

  // Covariance at the solution, re-linearized around it (w = 0), scaled by the residual variance. With the focal
  // a parameter, the pose block is its marginal: it carries the focal-depth ambiguity.
  double w2[3] = {0, 0, 0};
  double log_f2[1] = {0.0};
  ceres::Problem at_solution;
  double sq = 0;
  int n = 0;
  for (size_t i = 0; i < points2d.size(); ++i) {
    const double e = ReprojectionError(solved, *cam_from_map, points2d[i], points3d[i]);
    if (e < 3 * loss_scale_px) {
      sq += e * e;
      ++n;
    }
    add_residual(&at_solution, solved, r, w2, log_f2, i);
  }
  const int num_params = focal_factor != nullptr ? 7 : 6;
  if (n <= num_params / 2) return true;
  const double sigma2 = sq / std::max(1, 2 * n - num_params);
  if (!internal::ComputePoseCovariance(&at_solution, w2, c, sigma2, ceres::Covariance::Options(), covariance)) return true;
  // w2 rotates map-frame vectors before R (cam_from_map = R exp([w2]x)): it is a perturbation in map axes.
  *has_covariance = true;
  if (focal_factor != nullptr && focal_sigma_rel != nullptr) {
    ceres::Covariance cov_f{ceres::Covariance::Options()};
    const std::vector<std::pair<const double*, const double*>> block = {{log_f2, log_f2}};
    double var = 0;
    if (cov_f.Compute(block, &at_solution) && cov_f.GetCovarianceBlock(log_f2, log_f2, &var)) {
      *focal_sigma_rel = std::sqrt(std::max(0.0, var * sigma2));  // sigma of log(focal): relative
    }
  }
  return true;
}

GroundLocalizer::GroundLocalizer(const MapPackage& map, const GroundLocalizerOptions& options)
    : map_(map), options_(options) {
  options_.Check();
  if (map_.images.empty()) throw InputError("map", "prior_images", "0", "the ground localizer needs a map with prior images (geoloc-map add-images)");
  for (size_t i = 0; i < map_.images.size(); ++i) image_index_[map_.images[i].id] = i;
  for (size_t i = 0; i < map_.keypoints.size(); ++i) keypoint_index_[map_.keypoints[i].image_id] = i;
  size_t with_point = 0;
  for (const ImageKeypoints& k : map_.keypoints) with_point += k.NumWithPoint();
  if (with_point == 0) throw InputError("map", "keypoints", "no 3D point", "the map's keypoints have no 3D points to localize against");
  if (options_.method == "default") {
    DescriptorIndexOptions io = options_.index;
    io.only_with_points = true;
    const StoredDescriptorIndex* stored = map_.descriptor_index ? &*map_.descriptor_index : nullptr;
    index_ = std::make_unique<DescriptorIndex>(map_.keypoints, io, stored);
    if (index_->loaded_from_storage()) {
      GEOLOC_LOG(kDebug) << "descriptor index read from the map (" << index_->size() << " descriptors)";
    } else {
      GEOLOC_LOG(kInfo) << "descriptor index built (" << index_->size() << " descriptors, " << io.num_trees << " trees)"
                        << (stored ? ": the map's stored index has other build options" : ": the map stores none (geoloc-map index)");
    }
  }
}

GroundLocalizer::~GroundLocalizer() = default;

LocalizationResult GroundLocalizer::Localize(const ImageFeatures& query, const Camera& camera,
                                             const std::optional<Eigen::Vector3d>& gps_prior) const {
  camera.Check("query camera");
  if (query.width != camera.width || query.height != camera.height) {
    throw InputError("query camera", "size", std::to_string(camera.width) + "x" + std::to_string(camera.height),
                     "the image is " + std::to_string(query.width) + "x" + std::to_string(query.height));
  }
  const auto t0 = Clock::now();
  LocalizationResult r = options_.method == "kim2015" ? LocalizeKim2015(query, camera, gps_prior)
                                                      : LocalizeDefault(query, camera, gps_prior);
  r.method = options_.method;
  r.num_features = static_cast<int>(query.size());
  r.seconds["localization"] = Since(t0);
  if (r.localized) {
    r.status = "localized";
    r.reason = "ok";
  }
  return r;
}

LocalizationResult GroundLocalizer::LocalizeDefault(const ImageFeatures& query, Camera camera,
                                                    const std::optional<Eigen::Vector3d>& gps_prior) const {
  LocalizationResult r;
  if (query.size() < static_cast<size_t>(options_.min_inliers)) return Fail(r, "too few features");
  auto t = Clock::now();
  const auto neighbours = index_->Search(query.descriptors.data(), query.size(), options_.knn);
  r.seconds["matching_index"] = Since(t);
  std::set<int> allowed;  // prior images near the GPS prior
  if (gps_prior && options_.gps_radius_m > 0) {
    for (const PriorImage& p : map_.images) {
      if ((p.cam_from_map.InverseTranslation() - *gps_prior).norm() <= options_.gps_radius_m) allowed.insert(p.id);
    }
    if (allowed.empty()) return Fail(r, "no prior image within gps_radius_m of the GPS position");
  }
  const auto point_of = [&](const DescriptorMatch& m) -> const Eigen::Vector3d& {
    return map_.keypoints[keypoint_index_.at(m.image_id)].points[static_cast<size_t>(m.keypoint)];
  };
  std::vector<Match2d3d> matches;
  std::map<int, int> votes;
  const float ratio2 = static_cast<float>(options_.ratio * options_.ratio);
  for (size_t q = 0; q < neighbours.size(); ++q) {
    std::vector<DescriptorMatch> nn;
    for (const DescriptorMatch& m : neighbours[q]) {
      if (allowed.empty() || allowed.count(m.image_id)) nn.push_back(m);
    }
    if (nn.empty()) continue;
    const Eigen::Vector3d& x1 = point_of(nn[0]);
    bool distinct = true;
    for (size_t j = 1; j < nn.size(); ++j) {
      if ((point_of(nn[j]) - x1).norm() > options_.same_point_m) {
        distinct = nn[0].distance_sq < ratio2 * nn[j].distance_sq;
        break;
      }
    }
    if (!distinct) continue;
    matches.push_back({static_cast<int>(q), nn[0].image_id, nn[0].keypoint, x1});
    ++votes[nn[0].image_id];
  }
  // Query-side check: the map descriptor must find its query keypoint again as its distinctive nearest neighbour
  // among the query's descriptors. Repetitive facades (identical windows) otherwise yield matches to the wrong
  // repetition that agree with each other, and a confidently wrong pose.
  if (options_.mutual_check && !matches.empty()) {
    const auto t_mutual = Clock::now();
    // For each matched map descriptor: its 3 nearest query descriptors (index, squared distance), -1 when fewer.
    std::vector<std::uint8_t> md(128 * matches.size());
    for (size_t i = 0; i < matches.size(); ++i) {
      const std::uint8_t* d = &map_.keypoints[keypoint_index_.at(matches[i].image_id)].descriptors[128 * static_cast<size_t>(matches[i].keypoint)];
      std::copy(d, d + 128, md.begin() + static_cast<std::ptrdiff_t>(128 * i));
    }
    cv::Mat idx(static_cast<int>(matches.size()), 3, CV_32S, cv::Scalar(-1)), dist(static_cast<int>(matches.size()), 3, CV_32F, cv::Scalar(0));
    if (options_.mutual_checks > 0) {
      // Randomized kd-trees over the query's descriptors (seeded: deterministic), searched approximately: about
      // 30x fewer distance evaluations than brute force for a query of 4000 keypoints and 1000 matches (KITTI,
      // docs/benchmarks.md: 18 ms against 51 ms on one core, 1-2 % fewer PnP inliers, poses within 1 mm).
      ImageKeypoints qk;  // every keypoint indexed (only_with_points off): no points needed
      qk.keypoints = query.keypoints;
      qk.descriptors = query.descriptors;
      DescriptorIndexOptions qo;
      qo.only_with_points = false;
      qo.checks = options_.mutual_checks;
      qo.num_trees = options_.mutual_trees;
      const DescriptorIndex query_index({qk}, qo);
      const auto back = query_index.Search(md.data(), matches.size(), 3);
      for (size_t i = 0; i < back.size(); ++i) {
        for (size_t k = 0; k < back[i].size() && k < 3; ++k) {
          idx.at<int>(static_cast<int>(i), static_cast<int>(k)) = back[i][k].keypoint;
          dist.at<float>(static_cast<int>(i), static_cast<int>(k)) = back[i][k].distance_sq;
        }
      }
    } else {
      // Exact (brute force) search.
      cv::Mat qd, mdf;
      cv::Mat(static_cast<int>(query.size()), 128, CV_8U, const_cast<std::uint8_t*>(query.descriptors.data())).convertTo(qd, CV_32F);
      cv::Mat(static_cast<int>(matches.size()), 128, CV_8U, md.data()).convertTo(mdf, CV_32F);
      std::vector<std::vector<cv::DMatch>> back;
      cv::BFMatcher(cv::NORM_L2SQR).knnMatch(mdf, qd, back, 3);
      for (size_t i = 0; i < back.size(); ++i) {
        for (size_t k = 0; k < back[i].size() && k < 3; ++k) {
          idx.at<int>(static_cast<int>(i), static_cast<int>(k)) = back[i][k].trainIdx;
          dist.at<float>(static_cast<int>(i), static_cast<int>(k)) = back[i][k].distance;
        }
      }
    }
    std::vector<Match2d3d> kept;
    for (size_t i = 0; i < matches.size(); ++i) {
      const int* ni = idx.ptr<int>(static_cast<int>(i));
      const float* nd = dist.ptr<float>(static_cast<int>(i));
      if (ni[0] != matches[i].query) continue;
      // The second neighbour at the same image position (a keypoint with two orientations) does not count.
      const Eigen::Vector2f x0 = query.keypoints[static_cast<size_t>(ni[0])].head<2>();
      int second = -1;
      for (int k = 1; k < 3; ++k) {
        if (ni[k] >= 0 && (query.keypoints[static_cast<size_t>(ni[k])].head<2>() - x0).norm() > 2.0f) {
          second = k;
          break;
        }
      }
      if (second > 0 && !(nd[0] < ratio2 * nd[second])) continue;
      kept.push_back(matches[i]);
    }
    matches.swap(kept);
    votes.clear();
    for (const Match2d3d& m : matches) ++votes[m.image_id];
    r.seconds["matching_mutual"] = Since(t_mutual);
  }
  r.seconds["matching"] = Since(t);
  r.num_matches = static_cast<int>(matches.size());
  std::vector<std::pair<int, int>> ranked;  // (votes, image id)
  for (const auto& [id, v] : votes) ranked.emplace_back(v, id);
  std::sort(ranked.begin(), ranked.end(), [](const auto& a, const auto& b) { return a.first != b.first ? a.first > b.first : a.second < b.second; });
  if (ranked.empty() || ranked[0].first < 4) return Fail(r, "no reference image (no prior image shares enough distinctive matches)");
  std::set<int> refs;
  for (size_t i = 0; i < ranked.size() && static_cast<int>(i) < options_.num_references; ++i) {
    if (ranked[i].first >= 4) refs.insert(ranked[i].second);
  }
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  std::vector<size_t> used;
  // The PnP input: 2D-3D matches of the reference images, keypoints undistorted with `cam`.
  const auto collect = [&](const Camera& cam) {
    obj.clear();
    img.clear();
    used.clear();
    for (size_t i = 0; i < matches.size(); ++i) {
      if (!refs.count(matches[i].image_id)) continue;
      cv::Point2d u;
      if (!Undistorted(cam, query.keypoints[static_cast<size_t>(matches[i].query)], &u)) continue;
      const Eigen::Vector3d& x = matches[i].point;
      obj.emplace_back(x.x(), x.y(), x.z());
      img.push_back(u);
      used.push_back(i);
    }
  };
  collect(camera);
  for (int id : refs) r.reference_images.push_back(map_.images[image_index_.at(id)].name);
  if (obj.size() < static_cast<size_t>(options_.min_inliers)) return Fail(r, "too few 2D-3D matches");

  t = Clock::now();
  cv::Mat rvec, tvec;
  std::vector<int> inliers;
  cv::UsacParams usac;
  usac.confidence = options_.ransac_confidence;
  usac.maxIterations = options_.ransac_iterations;
  usac.threshold = options_.ransac_threshold_px;
  usac.loMethod = cv::LOCAL_OPTIM_INNER_LO;
  usac.score = cv::SCORE_METHOD_MSAC;
  usac.sampler = cv::SAMPLING_UNIFORM;
  usac.randomGeneratorState = 1234567u;  // reproducible
  usac.isParallel = false;
  if (options_.estimate_focal) {
    // MSAC cost (sum of min(e^2, t^2) over every match) of the PnP pose found with the focal scaled by `factor`.
    const double t2 = options_.ransac_threshold_px * options_.ransac_threshold_px;
    const auto cost = [&](double factor) {
      const Camera c = camera.WithFocalScaled(factor);
      collect(c);
      Rigid3d pose_k;
      std::vector<int> inl;
      if (obj.size() < 6 || !TryPnP(obj, img, c, usac, &pose_k, &inl)) return t2 * static_cast<double>(matches.size());
      double sum = 0;
      for (size_t i : used) {
        const Match2d3d& m = matches[i];
        const double e = ReprojectionError(c, pose_k, query.keypoints[static_cast<size_t>(m.query)].head<2>().cast<double>(), m.point);
        sum += std::min(e * e, t2);
      }
      return sum + t2 * static_cast<double>(matches.size() - used.size());  // matches lost to undistortion count as outliers
    };
    const auto search = [&](double centre, double step, int half) {  // log-grid around `centre`: (best factor, costs)
      std::vector<double> costs;
      int best = 0;
      for (int k = -half; k <= half; ++k) {
        costs.push_back(cost(centre * std::pow(step, k)));
        if (costs.back() < costs[static_cast<size_t>(best)]) best = static_cast<int>(costs.size()) - 1;
      }
      return std::make_pair(best - half, costs);
    };
    const auto [coarse, coarse_costs] = search(1.0, std::pow(2.0, 0.25), 8);
    const double centre = std::pow(2.0, coarse / 4.0);
    const double fine_step = std::pow(2.0, 1.0 / 32.0);
    const auto [fine, c] = search(centre, fine_step, 8);
    double k = fine;
    const size_t j = static_cast<size_t>(fine + 8);
    if (j > 0 && j + 1 < c.size()) {  // the parabola through the best step and its neighbours
      const double denom = c[j - 1] - 2 * c[j] + c[j + 1];
      if (denom > 0) k += std::clamp(0.5 * (c[j - 1] - c[j + 1]) / denom, -0.5, 0.5);
    }
    double factor = centre * std::pow(fine_step, k);
    // Last, the focal that minimizes the robust cost of the refined pose on a fixed set of matches (the PnP inliers
    // at the grid's best focal): golden-section search over log(focal) within one fine step either side.
    {
      const Camera c0 = camera.WithFocalScaled(factor);
      collect(c0);
      Rigid3d pose0;
      std::vector<int> inl;
      if (TryPnP(obj, img, c0, usac, &pose0, &inl) && static_cast<int>(inl.size()) >= options_.min_inliers) {
        std::vector<Eigen::Vector2d> q2;
        std::vector<Eigen::Vector3d> q3;
        for (int i : inl) {
          const Match2d3d& m = matches[used[static_cast<size_t>(i)]];
          q2.push_back(query.keypoints[static_cast<size_t>(m.query)].head<2>().cast<double>());
          q3.push_back(m.point);
        }
        const auto refined_cost = [&](double log_f) {
          return RefinedRobustCost(camera.WithFocalScaled(std::exp(log_f)), q2, q3, options_.refine_loss_px, pose0);
        };
        double a = std::log(factor) - std::log(fine_step), bb = std::log(factor) + std::log(fine_step);
        const double g = (std::sqrt(5.0) - 1) / 2;
        double x1 = bb - g * (bb - a), x2 = a + g * (bb - a), f1 = refined_cost(x1), f2 = refined_cost(x2);
        for (int it = 0; it < 20; ++it) {
          if (f1 < f2) {
            bb = x2, x2 = x1, f2 = f1, x1 = bb - g * (bb - a), f1 = refined_cost(x1);
          } else {
            a = x1, x1 = x2, f1 = f2, x2 = a + g * (bb - a), f2 = refined_cost(x2);
          }
        }
        if (std::isfinite(std::min(f1, f2))) factor = std::exp(0.5 * (a + bb));
      }
    }
    r.scores["focal_factor"] = factor;
    r.scores["focal_px"] = camera.params[0] * factor;
    if (std::abs(coarse) == 8) {
      r.warnings.push_back("focal length at the edge of the search (" + std::to_string(factor) + " x the given one): the intrinsics are far off");
    }
    camera = camera.WithFocalScaled(factor);
    r.estimated_camera = camera;
    collect(camera);
    if (obj.size() < static_cast<size_t>(options_.min_inliers)) return Fail(r, "too few 2D-3D matches");
  }
  bool ok = false;
  try {
    ok = cv::solvePnPRansac(obj, img, PinholeMatrix(camera), cv::noArray(), rvec, tvec, inliers, usac);
  } catch (const cv::Exception& e) {
    return Fail(r, std::string("PnP failed: ") + e.what());
  }
  r.seconds["pnp"] = Since(t);
  if (!ok || static_cast<int>(inliers.size()) < options_.min_inliers) {
    r.num_inliers = static_cast<int>(inliers.size());
    return Fail(r, "too few PnP inliers");
  }
  Rigid3d pose = FromRvecTvec(rvec, tvec);
  // Repetitive facades (rows of identical windows) let a wrong pose, shifted by one repetition, collect a
  // consensus of its own. Look for a second hypothesis among the matches the first does not explain: if one with
  // comparable support and a different pose exists, the image is ambiguous, not localized.
  {
    std::vector<char> is_inlier(obj.size(), 0);
    for (int i : inliers) is_inlier[static_cast<size_t>(i)] = 1;
    std::vector<cv::Point3d> obj2;
    std::vector<cv::Point2d> img2;
    for (size_t i = 0; i < obj.size(); ++i) {
      if (!is_inlier[i]) {
        obj2.push_back(obj[i]);
        img2.push_back(img[i]);
      }
    }
    const int needed = std::max(options_.min_inliers, static_cast<int>(options_.ambiguity_ratio * static_cast<double>(inliers.size())));
    if (static_cast<int>(obj2.size()) >= needed) {
      Rigid3d second;
      std::vector<int> inliers2;
      if (TryPnP(obj2, img2, camera, usac, &second, &inliers2) && static_cast<int>(inliers2.size()) >= needed) {
        const double dc = (second.InverseTranslation() - pose.InverseTranslation()).norm();
        const double da = RotationAngleBetween(second.rotation, pose.rotation) * 180 / 3.14159265358979323846;
        if (dc > options_.ambiguity_distance_m || da > options_.ambiguity_angle_deg) {
          r.num_inliers = static_cast<int>(inliers.size());
          r.cam_from_map = pose;
          return Fail(r, "ambiguous: a second pose " + std::to_string(dc).substr(0, 5) + " m away has " +
                             std::to_string(inliers2.size()) + " inliers against " + std::to_string(inliers.size()) +
                             " (repetitive structure?)");
        }
      }
    }
  }

  // Refinement on the original (distorted) keypoints, inliers re-selected once at the refined pose.
  t = Clock::now();
  std::vector<Eigen::Vector2d> p2;
  std::vector<Eigen::Vector3d> p3;
  for (int i : inliers) {
    const Match2d3d& m = matches[used[static_cast<size_t>(i)]];
    p2.push_back(query.keypoints[static_cast<size_t>(m.query)].head<2>().cast<double>());
    p3.push_back(m.point);
  }
  bool has_cov = false;
  // With the focal estimated, the refinement refines it too (from the search's value): the search's grid and its
  // golden section compare focal lengths by costs that are flat along the focal-depth valley, the joint
  // least-squares solution is not, and its covariance carries what remains of that ambiguity.
  double focal_step = 1.0;  // the refined focal over `camera`'s
  double* const refine_focal = options_.estimate_focal ? &focal_step : nullptr;
  double focal_sigma = std::numeric_limits<double>::quiet_NaN();  // relative
  const auto take_focal = [&]() {
    if (refine_focal == nullptr) return;
    camera = camera.WithFocalScaled(focal_step);
    r.estimated_camera = camera;
    r.scores["focal_factor"] *= focal_step;
    r.scores["focal_px"] = camera.params[0];
    focal_step = 1.0;
  };
  if (!RefinePose(camera, p2, p3, options_.refine_loss_px, &pose, &r.covariance, &has_cov, refine_focal)) {
    return Fail(r, "refinement diverged");
  }
  take_focal();
  p2.clear();
  p3.clear();
  std::set<int> inlier_refs;
  for (size_t i : used) {
    const Match2d3d& m = matches[i];
    const Eigen::Vector2d xy = query.keypoints[static_cast<size_t>(m.query)].head<2>().cast<double>();
    if (ReprojectionError(camera, pose, xy, m.point) <= options_.ransac_threshold_px) {
      p2.push_back(xy);
      p3.push_back(m.point);
      inlier_refs.insert(m.image_id);
    }
  }
  if (static_cast<int>(p2.size()) < options_.min_inliers) {
    r.num_inliers = static_cast<int>(p2.size());
    return Fail(r, "too few inliers after refinement");
  }
  if (!RefinePose(camera, p2, p3, options_.refine_loss_px, &pose, &r.covariance, &has_cov, refine_focal, &focal_sigma)) {
    return Fail(r, "refinement diverged");
  }
  take_focal();
  if (refine_focal != nullptr && has_cov && std::isfinite(focal_sigma)) r.scores["focal_sigma_rel"] = focal_sigma;
  r.seconds["refinement"] = Since(t);
  r.has_covariance = has_cov;
  r.cam_from_map = pose;
  r.num_inliers = static_cast<int>(p2.size());
  double sq = 0;
  for (size_t i = 0; i < p2.size(); ++i) sq += std::pow(ReprojectionError(camera, pose, p2[i], p3[i]), 2);
  r.reprojection_rms_px = std::sqrt(sq / static_cast<double>(p2.size()));
  r.reference_images.clear();
  for (int id : inlier_refs) r.reference_images.push_back(map_.images[image_index_.at(id)].name);
  r.num_candidates = static_cast<int>(refs.size());
  if (static_cast<double>(r.num_inliers) < options_.min_inlier_ratio * static_cast<double>(obj.size())) {
    return Fail(r, "inlier ratio below min_inlier_ratio");
  }
  if (r.reprojection_rms_px > options_.max_refined_rms_px) return Fail(r, "refined reprojection RMS above max_refined_rms_px");
  if (options_.max_position_sigma_m > 0 && r.has_covariance && r.MaxPositionSigmaM() > options_.max_position_sigma_m) {
    return Fail(r, "poorly constrained: position sigma " + std::to_string(r.MaxPositionSigmaM()).substr(0, 5) + " m along its worst axis (at most " +
                       std::to_string(options_.max_position_sigma_m).substr(0, 4) + " m)");
  }
  if (!options_.estimate_focal && options_.focal_check_ratio > 0) {
    const auto refined_cost = [&](const Camera& cf) { return RefinedRobustCost(cf, p2, p3, options_.refine_loss_px, pose); };
    const double c0 = refined_cost(camera);
    const double step = std::pow(2.0, 1.0 / 8.0);
    const double c_long = refined_cost(camera.WithFocalScaled(step)), c_short = refined_cost(camera.WithFocalScaled(1 / step));
    const double ratio = c0 > 0 ? std::min(c_long, c_short) / c0 : 1.0;
    r.scores["focal_check_cost_ratio"] = ratio;
    if (ratio < options_.focal_check_ratio) {
      return Fail(r, std::string("intrinsics inconsistent with the map: a focal length 9 % ") + (c_long < c_short ? "longer" : "shorter") +
                         " fits the matches much better (robust cost x" + std::to_string(ratio).substr(0, 4) +
                         "); check the camera or use --estimate-focal");
    }
  }
  if (gps_prior && options_.gps_radius_m > 0 && (pose.InverseTranslation() - *gps_prior).norm() > options_.gps_radius_m) {
    return Fail(r, "pose farther than gps_radius_m from the GPS position");
  }
  r.localized = true;
  return r;
}

LocalizationResult GroundLocalizer::LocalizeKim2015(const ImageFeatures& query, const Camera& camera,
                                                    const std::optional<Eigen::Vector3d>& gps_prior) const {
  LocalizationResult r;
  if (query.size() < static_cast<size_t>(options_.kim_min_matches)) return Fail(r, "too few features");
  auto t = Clock::now();
  cv::Mat qd;
  cv::Mat(static_cast<int>(query.size()), 128, CV_8U, const_cast<std::uint8_t*>(query.descriptors.data())).convertTo(qd, CV_32F);
  cv::BFMatcher matcher(cv::NORM_L2);
  struct Candidate {
    int image_id;
    Rigid3d pose;
    std::vector<std::pair<Eigen::Vector2d, Eigen::Vector3d>> inliers;
  };
  std::vector<Candidate> candidates;
  int references = 0;
  const cv::Matx33d k = PinholeMatrix(camera);
  for (const PriorImage& prior : map_.images) {
    if (gps_prior && options_.gps_radius_m > 0 &&
        (prior.cam_from_map.InverseTranslation() - *gps_prior).norm() > options_.gps_radius_m) {
      continue;
    }
    const ImageKeypoints& kp = map_.keypoints[keypoint_index_.at(prior.id)];
    if (kp.NumWithPoint() < static_cast<size_t>(options_.kim_min_matches)) continue;
    cv::Mat pd;
    cv::Mat(static_cast<int>(kp.keypoints.size()), 128, CV_8U, const_cast<std::uint8_t*>(kp.descriptors.data())).convertTo(pd, CV_32F);
    std::vector<std::vector<cv::DMatch>> knn;
    matcher.knnMatch(qd, pd, knn, 2);
    std::vector<cv::Point2f> a, b;
    std::vector<std::pair<int, int>> pairs;
    for (const auto& m : knn) {
      if (m.size() < 2 || m[0].distance > options_.kim_ratio * m[1].distance) continue;
      a.emplace_back(query.keypoints[static_cast<size_t>(m[0].queryIdx)].x(), query.keypoints[static_cast<size_t>(m[0].queryIdx)].y());
      b.emplace_back(kp.keypoints[static_cast<size_t>(m[0].trainIdx)].x(), kp.keypoints[static_cast<size_t>(m[0].trainIdx)].y());
      pairs.emplace_back(m[0].queryIdx, m[0].trainIdx);
    }
    if (a.size() < 8) continue;
    std::vector<unsigned char> mask;
    cv::setRNGSeed(1234567);
    const cv::Mat h = cv::findHomography(a, b, cv::RANSAC, options_.kim_homography_px, mask, 2000, 0.995);
    if (h.empty()) continue;
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    std::vector<std::pair<Eigen::Vector2d, Eigen::Vector3d>> corr;
    for (size_t i = 0; i < pairs.size(); ++i) {
      if (!mask[i]) continue;
      const Eigen::Vector3d& x = kp.points[static_cast<size_t>(pairs[i].second)];
      if (!x.allFinite()) continue;
      cv::Point2d u;
      if (!Undistorted(camera, query.keypoints[static_cast<size_t>(pairs[i].first)], &u)) continue;
      obj.emplace_back(x.x(), x.y(), x.z());
      img.push_back(u);
      corr.emplace_back(query.keypoints[static_cast<size_t>(pairs[i].first)].head<2>().cast<double>(), x);
    }
    if (static_cast<int>(obj.size()) < options_.kim_min_matches) continue;
    ++references;
    cv::Mat rvec, tvec;
    std::vector<int> inl;
    cv::setRNGSeed(1234567);
    if (!cv::solvePnPRansac(obj, img, k, cv::noArray(), rvec, tvec, false, 1000,
                            static_cast<float>(options_.ransac_threshold_px), 0.999, inl, cv::SOLVEPNP_EPNP) ||
        inl.size() < 6) {
      continue;
    }
    Candidate c{prior.id, FromRvecTvec(rvec, tvec), {}};
    for (int i : inl) c.inliers.push_back(corr[static_cast<size_t>(i)]);
    candidates.push_back(std::move(c));
  }
  r.seconds["matching_and_pnp"] = Since(t);
  r.num_candidates = static_cast<int>(candidates.size());
  if (references == 0) return Fail(r, "no reference image");
  if (static_cast<int>(candidates.size()) < options_.kim_min_candidates) return Fail(r, "too few candidate poses");
  // Median filter on the candidate camera centres (seed 001 sec. 2.4).
  std::vector<Eigen::Vector3d> centres;
  for (const Candidate& c : candidates) centres.push_back(c.pose.InverseTranslation());
  Eigen::Vector3d median;
  for (int d = 0; d < 3; ++d) {
    std::vector<double> v;
    for (const Eigen::Vector3d& c : centres) v.push_back(c[d]);
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    median[d] = v[v.size() / 2];
  }
  std::vector<double> dist;
  for (const Eigen::Vector3d& c : centres) dist.push_back((c - median).norm());
  std::vector<double> sorted = dist;
  std::sort(sorted.begin(), sorted.end());
  const double limit = options_.kim_candidate_factor * std::max(sorted[sorted.size() / 2], 0.05);
  std::vector<Eigen::Quaterniond> qs;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector3d>> all;
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (dist[i] > limit) continue;
    Eigen::Quaterniond q = candidates[i].pose.rotation;
    if (!qs.empty() && q.dot(qs[0]) < 0) q.coeffs() *= -1;
    qs.push_back(q);
    mean += centres[i];
    all.insert(all.end(), candidates[i].inliers.begin(), candidates[i].inliers.end());
    r.reference_images.push_back(map_.images[image_index_.at(candidates[i].image_id)].name);
  }
  if (static_cast<int>(qs.size()) < options_.kim_min_candidates) return Fail(r, "candidate poses disagree");
  mean /= static_cast<double>(qs.size());
  const Eigen::Quaterniond q = AverageQuaternions(qs);
  r.cam_from_map = Rigid3d(q, -(q * mean));
  double sq = 0;
  int n = 0;
  for (const auto& [xy, x] : all) {
    const double e = ReprojectionError(camera, r.cam_from_map, xy, x);
    if (e <= options_.ransac_threshold_px) {
      sq += e * e;
      ++n;
    }
  }
  r.num_matches = static_cast<int>(all.size());
  r.num_inliers = n;
  r.reprojection_rms_px = n ? std::sqrt(sq / n) : 0;
  r.localized = true;
  return r;
}

}  // namespace geoloc
