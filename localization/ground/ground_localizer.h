#pragma once
// The ground-image localizer: the 6-DoF pose of a street-level image against a frozen map package whose prior
// images carry keypoints with 3D points (docs/architecture.md, "Localization").
//
// Two methods, selectable:
//  - "kim2015", the seed 001 pipeline (sections 2.2-2.4): histogram equalization, SIFT, ratio-test matching to
//    every prior image, homography RANSAC against mismatches, reference images = prior images with enough verified
//    matches, one EPnP-RANSAC pose per reference (candidate poses), rejection of candidates whose camera centre is
//    far from the median, mean of the rest (rotations averaged as quaternions, Markley et al. 2007);
//  - "default": retrieval through one FLANN index over all map descriptors with a ratio test against the nearest
//    descriptor of a *different* 3D point (so that a point seen in several prior images is not rejected as
//    ambiguous), votes per prior image, all 2D-3D matches of the best-voted images in one LO-RANSAC PnP (OpenCV
//    USAC: P3P minimal solver, local optimization), then a Ceres refinement with a Cauchy loss over the inliers
//    and the pose covariance from it.
// Both return a status and a reason; a pose is reported as localized only when enough inliers agree.
#include <Eigen/Core>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/features/features.h"
#include "formats/geometry/rigid3.h"
#include "formats/map_package/map_package.h"
#include "localization/retrieval/descriptor_index.h"

namespace geoloc {

// The default SIFT options of a query image: FeatureOptions with first_octave 0 (the maps keep -1).
inline FeatureOptions QueryFeatureOptions() {
  FeatureOptions o;
  o.first_octave = 0;
  return o;
}

struct GroundLocalizerOptions {
  std::string method = "default";   // "default" or "kim2015"
  // Of the query; the map's equalization (kim2015 forces global equalization). SIFT from the query's native
  // resolution (first_octave 0; the maps keep the doubled first octave, -1): 3x faster queries at the issue-7
  // targets (KITTI 0.13 s on one core, 0.7-1.2 cm; Strecha 2.6 / 4.5 mm); -1 for the finest keypoints (KITTI
  // 0.44-0.59 cm, 0.42 s).
  FeatureOptions features = QueryFeatureOptions();
  DescriptorIndexOptions index;
  // default method
  int knn = 8;                       // neighbours fetched per query descriptor from the global index
  double ratio = 0.8;                // Lowe ratio, against the nearest descriptor of a different 3D point
  double same_point_m = 0.2;         // neighbours whose 3D points are closer than this count as the same point
  bool mutual_check = true;          // the map descriptor's distinctive nearest query descriptor must be the match
  int mutual_trees = 2;              // that search: randomized kd-trees over the query's descriptors ...
  int mutual_checks = 32;            // ... and their leaf checks (0: exact search, brute force)
  int num_references = 10;           // best-voted prior images whose matches enter PnP
  double ransac_threshold_px = 6.0;  // PnP inlier reprojection error, px
  int ransac_iterations = 10000;
  double ransac_confidence = 0.9999;
  int min_inliers = 20;              // fewer PnP inliers: not localized
  double min_inlier_ratio = 0.1;     // inliers / matches, at least
  double refine_loss_px = 2.0;       // scale of the Cauchy loss of the refinement, px
  double max_refined_rms_px = 4.0;   // a refinement ending above this reprojection RMS: not localized
  double max_position_sigma_m = 0.25; // a pose whose covariance gives a larger position sigma along its worst
                                      // axis (metres): not localized, "poorly constrained" (0: no limit). The
                                      // covariance sees pixel noise, not the map's errors: with the focal
                                      // estimated, real errors reached 1-4x it (docs/benchmarks.md, session 12)
  double ambiguity_ratio = 0.5;      // a second PnP hypothesis with this share of the best one's inliers ...
  double ambiguity_distance_m = 0.5; // ... and a camera centre this far away ...
  double ambiguity_angle_deg = 2.0;  // ... or turned this much: ambiguous, not localized
  // kim2015
  double kim_ratio = 0.7;            // Lowe ratio per prior image
  double kim_homography_px = 8.0;    // homography RANSAC threshold, px
  int kim_min_matches = 20;          // verified matches (with 3D points) for a reference image
  double kim_candidate_factor = 2.0; // candidates farther than factor x median distance from the median centre are outliers
  int kim_min_candidates = 2;        // fewer agreeing candidates: not localized
  // optional prior (from EXIF GPS), in the map frame
  double gps_radius_m = 0;           // > 0: prior images and candidate poses farther than this from the prior are ignored
  // Unknown focal length (default method): PnP over focal lengths 1/4x-4x the given one (coarse steps of 2^(1/4),
  // then 2^(1/32) and a parabola), scored by the MSAC cost of all 2D-3D matches; the best focal replaces the camera's.
  bool estimate_focal = false;
  // Without estimate_focal: the intrinsics check. The pose is also refined with the focal 2^(+-1/8) (about 9 %)
  // longer and shorter; when one of them fits the inliers with a robust cost below this share of the given focal's,
  // the camera's focal length is wrong (a confident pose would be metres off): not localized. 0 = no check.
  double focal_check_ratio = 0.95;
  void Check() const;                // throws InputError naming the bad field
};

struct LocalizationResult {
  bool localized = false;
  std::string status = "not_localized";  // "localized" or "not_localized"
  std::string reason;                    // "ok", "too few features", "no reference image", ...
  std::string method;
  Rigid3d cam_from_map;
  bool has_pose = false;                 // cam_from_map holds an estimate (possibly rejected: see status)
  // Covariance of [w, C], 6x6: w the rotation perturbation in the map frame (rad; cam_from_map rotation =
  // R * exp([w]x)), C the camera centre in the map frame (m). From the refinement, scaled by the residual
  // variance; zero (has_covariance = false) when the method does not compute one.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  bool has_covariance = false;
  int num_features = 0, num_matches = 0, num_inliers = 0, num_candidates = 0;
  std::vector<std::string> reference_images;  // names of the prior images whose matches were used
  double reprojection_rms_px = 0;
  std::map<std::string, double> seconds;       // per stage: features, matching, pnp, refinement, total
  std::map<std::string, double> scores;        // method-specific measures (overhead: chamfer cost, coverage, ...)
  std::vector<std::string> warnings;           // what was assumed (e.g. intrinsics or take-off height)
  std::optional<Camera> estimated_camera;      // the intrinsics when the localizer estimated them (estimate_focal)
  Eigen::Vector3d CameraCentre() const { return cam_from_map.InverseTranslation(); }
  double PositionSigmaM() const;               // sqrt(trace(cov(C)) / 3): RMS per axis, metres
  double MaxPositionSigmaM() const;            // sqrt(largest eigenvalue of cov(C)): the worst axis, metres
  double RotationSigmaDeg() const;             // sqrt(trace(cov(w)) / 3), degrees
};

class GroundLocalizer {
 public:
  // Builds the descriptor index of the map (kept by reference: the map must outlive the localizer).
  // Throws InputError when the map has no prior images or no keypoint with a 3D point.
  GroundLocalizer(const MapPackage& map, const GroundLocalizerOptions& options);
  ~GroundLocalizer();

  // Localizes one image's features. `gps_prior_in_map`: the camera position from EXIF GPS, when known.
  // Thread-safe (the index is read-only).
  LocalizationResult Localize(const ImageFeatures& query, const Camera& camera,
                              const std::optional<Eigen::Vector3d>& gps_prior_in_map = std::nullopt) const;

  const GroundLocalizerOptions& options() const { return options_; }

 private:
  LocalizationResult LocalizeDefault(const ImageFeatures& query, Camera camera,
                                     const std::optional<Eigen::Vector3d>& gps_prior) const;
  LocalizationResult LocalizeKim2015(const ImageFeatures& query, const Camera& camera,
                                     const std::optional<Eigen::Vector3d>& gps_prior) const;

  const MapPackage& map_;
  GroundLocalizerOptions options_;
  std::unique_ptr<DescriptorIndex> index_;
  std::map<int, size_t> image_index_;     // image id -> index into map_.images
  std::map<int, size_t> keypoint_index_;  // image id -> index into map_.keypoints
};

// Refines cam_from_map by minimizing the reprojection error of the 2D-3D matches with a Cauchy loss (Ceres), and
// computes the covariance of [w, C] (rotation perturbation in the map frame, camera centre in metres) scaled by
// the residual variance. Returns false if the solver fails. With `focal_factor` (in: the start, > 0), the focal
// length is refined too, as camera.WithFocalScaled(*focal_factor) (out: the solution), the covariance is the
// pose's marginal over the unknown focal, and `focal_sigma_rel` (when given and the covariance is computed) gets
// the focal's own sigma, relative (of log focal).
bool RefinePose(const Camera& camera, const std::vector<Eigen::Vector2d>& points2d,
                const std::vector<Eigen::Vector3d>& points3d, double loss_scale_px, Rigid3d* cam_from_map,
                Eigen::Matrix<double, 6, 6>* covariance, bool* has_covariance, double* focal_factor = nullptr,
                double* focal_sigma_rel = nullptr);

}  // namespace geoloc
