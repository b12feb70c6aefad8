#pragma once
// Overhead photos registered from overlapping photos that are already localized: the resection step of aerial
// triangulation (and of incremental SfM, e.g. COLMAP's image registration). The shape matcher of seed 000 refuses
// a photo whose view holds too little of the map (no corner, wall tops in one direction, a look-alike roof within
// the GPS window); a survey's photos overlap, and where a refused photo shares texture with two or more localized
// ones, the SIFT matches it has with both are points of the scene those localized poses triangulate. PnP (RANSAC)
// on those points and a Ceres refinement give its 6-DoF pose, checked against its own sensor priors (altitude, GPS,
// gimbal gravity) as the shape matcher's poses are.
//
// Points: a keypoint seen in two or more localized photos is triangulated from them (a minimum intersection angle,
// a reprojection check in each). Where those cannot register the photo (too few: it overlaps one neighbour only,
// or its neighbours overlap each other little; or refused by a gate) and the map's surfaces are given
// (OverheadSurfaces), a second try adds the matched keypoints that do not triangulate, ended on the surfaces: a
// localized photo's ray, going down, stops at the first height level whose closed footprints contain it (a flat
// roof) or at the ground plane; where a footprint is open both are candidates. Points on pitched roofs, on facades
// or wrongly matched are PnP outliers. Before either, each localized photo's matches are verified as an image pair:
// a photo with too few matches consistent with one essential matrix does not overlap the photo (a shared texture,
// repeated facades: every match wrong) and gives none; beside such photos the right matches of the overlapping
// ones can be too few a share for RANSAC to find.
// The pose's covariance is the reprojection covariance of the refinement plus the covariances of the localized photos
// whose points are inliers, weighted by their shares of the inlier observations: their pose errors move and turn the
// points they triangulate together, and the photo registered on them inherits those errors (on the low synthetic
// scenes its attitude errors were 10-30 times what the reprojection alone said).
#include <Eigen/Core>
#include <string>
#include <vector>

#include <optional>
#include <utility>

#include "formats/camera/camera_models.h"
#include "formats/features/features.h"
#include "formats/geometry/rigid3.h"
#include "localization/ground/ground_localizer.h"
#include "localization/overhead/overhead_localizer.h"

namespace geoloc {

// The map as a 2.5D block model for rays from above: the ground plane (fitted to the feet of the walls) and, per
// height level, its segments (closed footprints: the flat roofs at that level).
struct OverheadSurfaces {
  bool has_ground = false;
  Eigen::Vector3d ground = Eigen::Vector3d::Zero();  // z = ground[0] + ground[1] x + ground[2] y, map frame metres
  struct Level {
    double z_m = 0;
    std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> segments;
  };
  std::vector<Level> levels;  // highest first
  double height_sigma_m = 0.3;  // 1-sigma of a surface's height (the ground's fit, a roof's flatness), metres
  bool empty() const { return levels.empty() && !has_ground; }
  // The ground plane (weighted least squares over the feet of the walls within 1.5 m of their weighted median) and
  // the levels of `map`; an empty model for a map without walls.
  static OverheadSurfaces FromMap(const MapPackage& map);
  // Where a ray ends on a surface: the point and the surface (an index into `levels`, or kGround).
  static constexpr int kGround = -1;
  struct Hit {
    Eigen::Vector3d x;
    int surface;
  };
  // Where a ray from `origin` (map frame) along `dir` (pointing down) can end: usually one point.
  std::vector<Hit> Candidates(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) const;
  // A surface as a plane n . x = h (map frame; n's z component 1): a level's roof or the ground.
  std::pair<Eigen::Vector3d, double> Plane(int surface) const;
  // Where the ray meets that plane (nullopt: parallel to it, or behind the origin).
  std::optional<Eigen::Vector3d> Intersect(int surface, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double height_offset_m = 0) const;
};

struct NeighbourRegistrationOptions {
  double ratio = 0.8;                        // Lowe's ratio test of the SIFT matches of the photo to each localized one
  // Two-view geometric verification of each localized photo's matches (as COLMAP verifies image pairs before it
  // registers an image): the essential matrix by RANSAC (OpenCV's USAC) on the normalized coordinates, inliers
  // within this many pixels of their epipolar lines; a localized photo with fewer inliers than
  // min_two_view_inliers does not overlap the photo and gives no match, a verified one all its matches (0: no
  // verification).
  double two_view_threshold_px = 4.0;
  int min_two_view_inliers = 15;
  int min_views = 2;                         // localized photos a 3D point is triangulated from, at least
  double min_triangulation_angle_deg = 3.0;  // the widest angle between its rays, at least (degrees)
  double max_triangulation_error_px = 2.0;   // its reprojection error in each of those photos, at most (px)
  double ransac_threshold_px = 3.0;          // PnP RANSAC inlier threshold (px)
  int min_inliers = 40;                      // PnP inliers after the refinement, at least
  double min_inlier_area_share = 0.1;        // the inliers' bounding box covers at least this share of the image
  double max_rms_px = 2.0;                   // reprojection RMS of the inliers, at most (px; the neighbours' pose errors move their points)
  double prior_gate_probability = 0.999;     // refined centre inside this chi-square quantile of the GPS and altitude priors
  // The pose's gravity against the gimbal's (which is not in the registration): within this many sigmas of their
  // difference, sqrt(gimbal_tilt_sigma^2 + the pose's own tilt sigma^2) (0: not checked).
  double gimbal_tilt_sigma_deg = 0.2;        // 1-sigma of the gimbal's tilt (pitch, roll), degrees
  double max_tilt_sigmas = 3.0;
  double max_position_sigma_m = 0.5;         // worst-axis position sigma, at most (metres; before the fusion)
  bool fuse_priors = true;                   // the altitude and the gimbal's gravity fused into the pose once they passed their gates
  void Check() const;                        // throws InputError naming the bad field
};

// One independent cause of pose errors (a shape-matched pose, a registration's own measurement, a surface's height):
// its covariance, and a pose's sensitivity to it (the pose error is the sum over its sources of sensitivity x error).
struct PoseErrorSource {
  std::string id;  // the photo's name, or "surface <level index>" / "surface ground"
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 6> sensitivity = Eigen::Matrix<double, 6, 6>::Identity();
};

// The pose covariance the sources give: sum of sensitivity x covariance x sensitivity^T (symmetrized).
Eigen::Matrix<double, 6, 6> SumOfSources(const std::vector<PoseErrorSource>& sources);

// A localized photo: its pose, intrinsics, features and how well its position is known.
struct LocalizedOverheadPhoto {
  std::string name;
  Camera camera;
  Rigid3d cam_from_map;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();  // of [w rad, centre m], as LocalizationResult
  const ImageFeatures* features = nullptr;
  // Where its pose error comes from (the sum over them is `covariance`): a photo registered on photos that share
  // sources inherits their errors together, not as independent ones. Empty: the pose is its own single source.
  std::vector<PoseErrorSource> sources;
};

struct NeighbourMatchCount {
  std::string name;
  int matches = 0;      // ratio-test matches with the photo
  int verified = 0;     // of them, consistent with one relative pose (two-view geometric verification)
  int used = 0;         // given to the registration: all the matches of a verified pair, none of another
  int inliers = 0;      // of them, observations of PnP inliers
};

struct NeighbourRegistration {
  // method "overhead-neighbours"; localized or not with the reason; scores: points, inliers, prior chi-square,
  // tilt from the gimbal. reference_images: the localized photos whose points are inliers.
  LocalizationResult result;
  int num_points = 0;                            // triangulated 3D points matched to the photo
  std::vector<NeighbourMatchCount> neighbours;   // per localized photo given
  // Which gate refused a refined pose: the gimbal's gravity or the position sigma (the pose itself stands on its
  // points: it can still test another estimate of the photo, within its sigma); kOther for every other refusal.
  enum class RefusedBy { kNone, kGimbal, kPositionSigma, kOther };
  RefusedBy refused_by = RefusedBy::kNone;
  // The registered pose's error sources (result.covariance is their sum): those it inherits from the localized
  // photos' and the surfaces', and its own measurement under the id "" (the caller names it).
  std::vector<PoseErrorSource> sources;
};

// Registers `photo` (intrinsics `camera`, sensor prior `prior`) from `localized` (two or more overlapping
// localized photos; one with `surfaces`). `tilt_sigma_deg` is the gimbal's; `altitude` and GPS priors gate the pose as
// OverheadLocalizerOptions::prior_gate_probability does. Thread-safe; throws InputError for bad options.
// With `surfaces` (not empty), where the triangulated points cannot register the photo the matched keypoints are
// cast onto them (a second try), and one localized photo can be enough.
NeighbourRegistration RegisterFromLocalizedNeighbours(const ImageFeatures& photo, const Camera& camera, const OverheadPrior& prior,
                                                      const std::vector<LocalizedOverheadPhoto>& localized,
                                                      const NeighbourRegistrationOptions& options, const OverheadSurfaces& surfaces = {});

}  // namespace geoloc
