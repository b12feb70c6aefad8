#pragma once
// The overhead-image localizer (seed 000, sections 3-6): the 6-DoF pose of a low-altitude nadir drone photo
// against a facade-only map (wall-top line segments per height level, corner points), by shape matching.
//
//  1. Target: line segments of the image (OpenCV's FastLineDetector: Canny edges fitted by segments), undistorted
//     and, when the gimbal attitude is known, rectified to an exact nadir view by the rotation-only homography
//     K R_nadir^T R_prior K^-1 (exact at every depth: the camera centre does not move).
//  2. Templates: the map's wall-top segments, each placed in the nadir image at the scale of its height level,
//     f / (camera height - h_l) px per metre (sec. 4.3). "multi-level" scores a camera position by all levels at
//     once, each at its own scale; "single-scale" (Zhang et al. 2014) puts every level at one scale.
//  3. Rotation: Hough-spectrum alignment (Censi et al. 2005) of template and target, several peaks and their pi
//     twins as hypotheses, restricted to the gimbal yaw prior when there is one.
//  4. Translation: Fast Directional Chamfer Matching (fdcm.h) over the search region (a window around the GPS
//     prior, or the whole map), coarse grid then local descent over x, y, yaw and camera height.
//  5. 6-DoF: the map's corner points (x, y, h_l) projected with that pose, matched to intersections of image
//     segments with the same two directions, then a robust Ceres refinement of the full pose (no nadir assumption,
//     sec. 6), re-association, and the covariance.
// Every result has a status and a reason; nothing is reported localized without agreeing corners.
#include <Eigen/Core>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/flight_log/flight_log.h"
#include "formats/geometry/rigid3.h"
#include "formats/image/exif.h"
#include "formats/map_package/map_package.h"
#include "localization/ground/ground_localizer.h"
#include "localization/overhead/fdcm.h"
#include "localization/overhead/hough_rotation.h"

namespace geoloc {

// What the drone's sensors say, in the map frame.
struct OverheadPrior {
  std::optional<double> camera_z_m;             // camera centre height in the map frame, metres
  double camera_z_sigma_m = 1.0;                // its 1-sigma uncertainty
  std::string altitude_source;                  // where camera_z_m came from (for the result)
  std::optional<Eigen::Vector2d> position_xy;   // camera centre x, y in the map frame (GPS), metres
  double position_sigma_m = 5.0;                // its 1-sigma horizontal error
  // Camera attitude from the gimbal, map_from_cam. `has_yaw` false: only the tilt is known (no georeference to
  // turn a true-north yaw into the map frame), the yaw is searched over the full circle.
  std::optional<Eigen::Matrix3d> map_from_cam_attitude;
  bool has_yaw = false;
  double yaw_sigma_deg = 5.0;
  // The camera's focal length known to this relative 1-sigma (0: exact, unless refine_focal): adjusted with that
  // prior, the pose's covariance its marginal over the focal (scores focal_factor, focal_sigma_rel).
  double focal_sigma_rel = 0;
  std::vector<std::string> warnings;            // what was assumed (e.g. the take-off height)
};

struct OverheadPriorOptions {
  std::optional<double> camera_z_m;    // --altitude: camera height in the map frame; overrides the EXIF/XMP values
  std::optional<double> takeoff_z_m;   // map z of the take-off point (XMP RelativeAltitude refers to it)
  double altitude_sigma_m = 1.0;       // assumed 1-sigma error of the altitude, metres
  double yaw_sigma_deg = 5.0;          // assumed 1-sigma error of the gimbal yaw, degrees
  double min_gps_sigma_m = 2.0;        // floor of the GPS horizontal sigma (EXIF GPSHPositioningError or this)
  bool use_gps = true;
  bool use_attitude = true;            // gimbal pitch/roll (rectification) and yaw
};

// The prior of one image from its EXIF/XMP tags and the map (the map z of the ground, its georeference).
// Altitude: `camera_z_m`; else XMP RelativeAltitude + the take-off z (given, or the map's ground estimated from
// the bottoms of its walls, with a warning); else EXIF GPSAltitude through the georeference (with a warning:
// GPS heights are poor). None: camera_z_m stays empty.
// `flight_log`: the tags came through TagsFromFlightLog; the fields it filled are named as the log's in the
// sources, and their sigmas grow by what the capture time's uncertainty moves them (speed x time sigma).
OverheadPrior MakeOverheadPrior(const ImageGeoTags& tags, const MapPackage& map, const OverheadPriorOptions& options,
                                const FlightLogMatch* flight_log = nullptr);

// GPS fixes of photos close in time share most of their error when it is a slowly varying bias (a first-order
// Gauss-Markov process of correlation time tau, as single-frequency receivers have over minutes). A localized photo
// measures its fix's error; a photo dt away from it then has the prior fix - rho x that error, rho = exp(-|dt| /
// tau), with sigma sqrt(sigma^2 (1 - rho^2) + rho^2 sigma_centre^2) (sigma: its own fix's), and a warning saying
// so. A prior without a GPS position is returned as it is. Throws InputError for tau <= 0.
struct LocalizedNeighbour {
  std::string name;
  double time_s = 0;                                    // capture instant, seconds (the same clock as the photo's)
  Eigen::Vector2d fix_xy = Eigen::Vector2d::Zero();     // its GPS fix, map frame, metres
  Eigen::Vector2d centre_xy = Eigen::Vector2d::Zero();  // its localized camera centre, map frame, metres
  double centre_sigma_m = 0;                            // that centre's sigma (RMS per axis), metres
};
OverheadPrior PriorCorrectedByNeighbour(const OverheadPrior& prior, double time_s, const LocalizedNeighbour& neighbour, double correlation_time_s);

// The map z of the ground: the point-weighted median of the walls' lowest points. NaN without planes.
double EstimateGroundZ(const MapPackage& map);

struct OverheadLocalizerOptions {
  std::string strategy = "multi-level";  // or "single-scale" (one scale for every level, Zhang et al. 2014)
  int detail_size_px = 2000;             // segments are detected at this long side (the image is reduced to it)
  int working_size_px = 800;             // FDCM works at this long side
  double min_segment_px = 15;            // shortest image segment kept, at the detail size
  bool colour_edges = true;              // also detect segments on the chroma channels (Lab a, b) of colour photos
  double chroma_gain = 2.0;              // ... after stretching their contrast about 128 by this factor (a and b span a fraction of the 8 bits)
  double extend_segments_px = 80;        // each detected segment grows along its line, up to this far at either end (detail px; 0: off), while the image gradient keeps its edge
  bool facades = true;                   // low views: wall feet, vertical building edges and foot corners of the facades in view join the 6-DoF refinement
  bool wall_top_heights = true;          // the 6-DoF refinement puts wall tops and corners at their own tops (outlines), not at the levels
  bool search_wall_top_heights = true;   // ... and so does the chamfer search (each wall top at its own top's scale; false: its level's, as seed 000 has it)
  FdcmOptions fdcm;
  HoughSpectrumOptions hough;
  int max_rotation_peaks = 4;            // Hough peaks kept (each gives two yaw hypotheses)
  double search_sigmas = 3.0;            // search window = GPS prior +- this x sigma (+ 5 m)
  double search_radius_m = 0;            // without GPS: half-size of the window around the map centre (0: the map's extent)
  double coarse_step_px = 6.0;           // coarse grid step, working px at the highest level's scale (well inside the truncation)
  int refine_candidates = 6;             // coarse minima refined by local descent
  double min_template_px = 0.4;          // template length in view below this x the working long side is padded with the truncation cost
  double min_template_alt_px = 0.7;      // ... and the minima under this longer padding are verified too (0: off): a pose seeing one wall top can outscore the roof by its mean
  double max_chamfer_px = 8.0;           // best mean directional distance above this: no match (working px)
  double ambiguity_margin = 0.05;        // a distinct minimum within this relative cost of the best: ambiguous
  double ambiguity_distance_m = 3.0;     // ... when its camera centre is this far from the best's
  double outrank_corner_ratio = 2.0;     // of two verified poses far apart, one on >= min_corners corners and this many times the other's, which has
                                         // < min_corners, stands: no ambiguity (0: any two are ambiguous)
  double outrank_prior_chi2 = 9.21;      // ... and of two the sensors tell apart (GPS, altitude and gimbal tilt chi-square lower by this, 2 ln 100:
                                         // odds of 100 to 1), the one they favour (0: never)
  bool rivals_refused_by_priors = true;  // a pose on < min_corners corners is refused as ambiguous against a verified pose elsewhere that fits the
                                         // photo better (as many corners or more, at a lower chamfer cost) and that the prior gate alone refused
  int verify_hypotheses = 3;             // distinct chamfer minima (this far apart) refined in 6-DoF and verified; the verified one is kept
  int verify_hypotheses_no_gps = 10;     // ... without a GPS fix (look-alikes abound over a whole map: the truth verified too makes a wrong pose "ambiguous")
  double verify_cost_margin = 0.5;       // ... among those within this relative chamfer cost of the best ...
  double verify_cost_margin_px = 1.5;    // ... or within this many working px of it (a low view: a roof's clean inner step can beat its true, facade-fringed edge)
  double corner_radius_px = 30;          // first corner association radius, px at the detail size
  double corner_angle_deg = 12;          // image segment vs projected map segment direction
  double corner_end_px = 30;             // an image corner must lie this close to an end of both segments (detail px; line detectors stop 12-28 px short of corners)
  bool fitted_line_corners = true;       // a map corner no pair of segments meets at is sought where the lines fitted to its two walls' segments meet
  double corner_inlier_px = 3.0;         // reprojection error of an inlier corner, px at the detail size ...
  double corner_inlier_m = 0.10;         // ... or this much of the map (its corners' accuracy) at the corner's depth, when more
  int min_corners = 4;                   // inlier corners for a localized status ...
  double min_line_spread = 0.2;          // ... or 2 corners and line points in two directions (min/max eigenvalue of their direction tensor)
  int spread_points_per_wall = 4;        // ... each wall top counting at most this many of its points there (0: all; a short wall between two corners is a direction too)
  double line_angle_deg = 4;             // image segment vs projected wall top direction, for line residuals
  double line_sample_px = 25;            // image segments give a line residual every this many px (detail px)
  double tilt_sigma_deg = 0.2;           // 1-sigma of the gimbal tilt prior in the adjustment (stabilized gimbal: ~0.1-0.3 deg)
  bool refine_focal = false;             // also adjust the focal length (a factor on the camera's; score focal_factor, result estimated_camera)
  double max_position_sigma_m = 0.75;    // pose covariance: larger RMS position sigma per axis means not localized, metres (0: no limit)
  double map_sigma_m = 0.03;             // the map's own accuracy (wall tops, corners), metres: each image residual's variance in the covariance adds it at its depth
  bool jackknife_covariance = true;      // the centre covariance widened to the delete-one-correspondence jackknife's (each corner, each map line) where it is larger
  double min_explained_share = 0.6;      // wall tops in view (by length) that image edges must explain at the final pose
  bool altitude_restart = false;         // a minimum refined onto fewer than min_corners corners is refined again from the altitude's height (the better of the two stands); off: mixed on the benchmarks (docs/benchmarks.md, session 24)
  bool facade_shift_retry = true;        // a refused pose whose facades in view (>= 400 px) the photo leaves unexplained is refined again from where each seen foot goes to its top's edge
  double min_facade_share = 0.15;        // facade lines in view (seen feet, vertical edges) that image edges must explain for a pose on < min_corners corners ...
  double min_facade_view_px = 400;       // ... when at least this long in view (detail px)
  bool no_gps_few_corners_need_facades = true;  // without a GPS fix, a pose on < min_corners corners needs min_facade_view_px of facades in view explained
  double single_corner_facade_share = 0.45;  // with a GPS prior, one corner and wall tops in two directions suffice when the facades in view are explained this well (0: never)
  double gps_decides_max_sigmas = 2.0;   // with a GPS prior, 0-1 corners and wall tops in two directions suffice when the pose is at most this many GPS sigmas from the fix (0: never) ...
  double gps_decides_max_tilt_sigmas = 3.0;  // ... and its gravity at most this many tilt_sigma_deg from the gimbal's, as for one corner
                                             // confirmed by its facades (0: no tilt check)
  double few_corners_max_tilt_sigmas = 3.0;  // any pose on fewer than min_corners corners: its gravity at most this many tilt_sigma_deg
                                             // from the gimbal's (0: no check)
  double max_rms_px = 3.0;               // final RMS of corners and line points above this (detail px): not localized
  double max_rms_few_corners_px = 1.0;   // ... and above this when fewer than min_corners corners agree ...
  double max_rms_few_corners_m = 0.04;   // ... or above this much of the map at the corners' depth, when more (the wall tops' accuracy) ...
  double max_rms_facades_confirm_px = 2.0;  // ... unless the facades in view confirm the pose (explained >= single_corner_facade_share): then this
  double max_refine_shift_m = 5.0;       // refined centre farther than this from the chamfer pose: diverged
  double prior_gate_probability = 0.999;  // refined centre outside this chi-square quantile of the GPS and altitude priors: not localized (0: off)
  double few_corner_prior_gate_probability = 0.95;  // the same gate for poses on 0-1 corners (facades or the GPS fix decide); 0: as the others
  double max_tilt_deg = 20;              // gimbal further from nadir: oblique, not localized
  double min_clearance_m = 3.0;          // camera must be this far above the highest level
  int min_image_segments = 4;            // fewer: "no edges"
  double min_edge_length = 1.0;          // ... or a total segment length below this x the long image side: "no edges"
  std::string debug_dir;                 // non-empty: write drawings of each stage here (PNG), for diagnosis
  bool refine_6dof = true;               // false: stop after the chamfer search (nadir pose, reported as not localized)
  void Check() const;                    // throws InputError naming the bad field
};

// Line segments of an image in original pixel coordinates (distorted), detected at the detail size.
struct ImageLines {
  int width = 0, height = 0;  // of the original image, px
  double detail_scale = 1;    // detail px per original px
  std::vector<Segment2d> segments;
  // Copies of segments grown along their lines where the image gradient keeps their edge (extend_segments_px):
  // image corners are sought on both; the chamfer search and the line residuals use `segments`.
  std::vector<Segment2d> grown_segments;
};
ImageLines DetectImageLines(const std::string& path, const OverheadLocalizerOptions& options);

// The template: one 2D segment per wall top, with its height.
struct TemplateSegment {
  Eigen::Vector2d a, b;  // map x, y, metres
  double z_m = 0;        // height of its level (the chamfer search's scale without search_wall_top_heights)
  int level_id = -1;
  double top_z_m = 0;    // the 6-DoF refinement's height: the wall's own top from its outline (median along it) when > 0.15 m from z_m, else z_m
  Eigen::Vector2d outward = Eigen::Vector2d::Zero();  // unit normal to the wall's outer side (zero: unknown)
  double foot_z_m = std::numeric_limits<double>::quiet_NaN();  // the wall's foot: its plane's lowest scanned point (NaN: unknown)
};

// What the verification measured of a refined pose: the evidence its acceptance rules weigh. Pixels are original
// image px unless said.
struct OverheadPoseEvidence {
  int corner_inliers = 0;               // top corners that agree after the adjustment
  size_t line_points = 0;               // line observations (wall tops and facades)
  double line_direction_spread = 0;     // wall-top directions: smaller / larger eigenvalue of their tensor (0: one direction)
  double explained_wall_share = 0;      // of the wall tops in view, the share the image edges explain
  double facade_px_in_view = 0;         // facade lines (feet, vertical edges) in view, detail px
  double explained_facade_share = 0;    // ... the share the image edges explain
  std::optional<double> gps_offset_m;   // the camera's horizontal distance to the GPS fix, metres (none: no GPS)
  double gps_sigma_m = 0;               // the fix's sigma, metres
  std::optional<double> tilt_from_gimbal_deg;  // gravity in the camera frame against the gimbal's, degrees (none: no gimbal attitude)
  double prior_chi2 = 0;                // Mahalanobis distance of the camera centre to the GPS fix and the altitude
  int prior_dof = 1;                    // ... its degrees of freedom (1 altitude, + 2 with GPS)
  double altitude_offset_m = 0;         // camera z minus the altitude prior, metres
  double refinement_shift_m = 0;        // the camera's move from its chamfer pose, metres
  double reprojection_rms_px = 0;       // corners and wall tops
  double detail_px = 1;                 // original px per detail px (the px options are detail px)
  double focal_px = 0;                  // the refined focal length
  double corner_depth_m = 0;            // mean depth of the agreeing corners (0: none)
  bool has_covariance = false;
  double position_sigma_m = 0;          // RMS position sigma per axis (LocalizationResult::PositionSigmaM), metres
};

struct OverheadPoseDecision {
  bool accepted = false;
  std::string reason;                       // why not (empty when accepted)
  bool facades_confirm = false;             // the facades in view are explained as well as a single-corner pose needs
  bool single_corner_with_facades = false;  // one corner admitted by its facades (inside a GPS window)
  bool decided_by_gps = false;              // no corner or one, admitted by the GPS fix
  bool refused_by_priors_only = false;      // refused by the sensor-prior gate, every other rule passed
};

// The acceptance rules of a refined overhead pose, in order (the first that fails is the reason): enough corners
// (or fewer, confirmed by the facades or decided by the GPS fix), the wall tops and facades in view explained, the
// no-GPS few-corner rule, the refinement's shift, the prior gate, the RMS gates and the covariance.
OverheadPoseDecision DecideOverheadPose(const OverheadPoseEvidence& evidence, const OverheadLocalizerOptions& options);

// Of the verified hypotheses of one photo (each a LocalizationResult with scores corner_inliers and
// chamfer_mean_px), the one kept: the only localized one; of two far apart that refine to one pose (4 sigmas,
// 1 deg), the one on more corners (score same_pose_hypotheses); of one on >= min_corners corners and one on fewer and
// at most 1 / outrank_corner_ratio of them, the first (outranked_hypotheses); of two whose sensor chi-square (scores
// prior_chi2 and tilt_from_gimbal_deg) differ by outrank_prior_chi2, the lower (outranked_by_priors_hypotheses); any
// other two: "ambiguous". A kept pose on < min_corners corners against a hypothesis refused by the prior gate alone
// (score refused_by_priors_only) that fits the photo better: "ambiguous" (rivals_refused_by_priors; scores
// rival_*). None localized: the first (the best chamfer minimum's result). Throws
// std::invalid_argument when `verified` is empty.
LocalizationResult ChooseVerifiedPose(std::vector<LocalizationResult> verified, const OverheadLocalizerOptions& options);

class OverheadLocalizer {
 public:
  // Throws InputError when the map has no line segments or no height levels.
  OverheadLocalizer(const MapPackage& map, const OverheadLocalizerOptions& options);

  // Thread-safe. `result.scores` gets the chamfer cost, coverage, hypotheses; `seconds` the stage timings.
  LocalizationResult Localize(const ImageLines& lines, const Camera& camera, const OverheadPrior& prior) const;

  const std::vector<TemplateSegment>& template_segments() const { return template_; }
  const OverheadLocalizerOptions& options() const { return options_; }

  // The chamfer cost of a nadir camera (centre x, y, height z, yaw) against a chamfer map of the rectified
  // target at `scale` (working px per original px), by FDCM or brute force; exposed for tests and benchmarks.
  // `min_template`: the padded template length (a fraction of the map's long side; < 0: options().min_template_px).
  double ChamferCostAt(const DirectionalChamferMap& dcm, const Camera& camera, double scale, const Eigen::Vector3d& centre,
                       double yaw_rad, bool brute_force = false, double min_template = -1) const;

 private:
  const MapPackage& map_;
  OverheadLocalizerOptions options_;
  std::vector<TemplateSegment> template_;
  std::map<int, Eigen::Vector2d> outward_of_segment_;  // by LevelSegment id: unit normal to the outer side, zero if unknown
  std::map<int, double> foot_of_plane_;  // by plane id: the wall's foot, its lowest scanned point (map z, metres)
  double FootOf(int plane_id) const {
    const auto it = foot_of_plane_.find(plane_id);
    return it == foot_of_plane_.end() ? std::numeric_limits<double>::quiet_NaN() : it->second;
  }
  double max_level_z_ = 0, single_scale_z_ = 0;
  Eigen::Vector2d map_min_, map_max_;
  // The height a template segment is placed at in the chamfer search (its scale f / (camera z - it)).
  double SearchZ(const TemplateSegment& t) const;
};

// The p-quantile of the chi-square distribution with `dof` = 1-3 degrees of freedom (closed-form CDFs, bisection);
// the overhead localizer's prior gate. Throws InputError outside those.
double ChiSquareQuantile(int dof, double p);

// world_from_cam of a nadir camera with yaw `yaw_rad` in the map frame: camera x = map (cos, sin, 0), camera
// y = map (sin, -cos, 0), camera z = straight down.
Eigen::Matrix3d NadirMapFromCam(double yaw_rad);

// Two overlapping nadir photos: the similarity that maps image B onto image A, x_A = scale R(rotation) (x_B - c_B) +
// c_A + translation (pixels of A, centres c), found by the overhead localizer's modules alone: the rotation from
// the Hough spectra of their line segments (with its pi twin), the translation by FDCM of B's segments against A's
// edges over a window of +- max_shift x A's size. `scale` is known (altitude and focal length ratio).
struct PairAlignment {
  double rotation_rad = 0, scale = 1;
  Eigen::Vector2d translation_px = Eigen::Vector2d::Zero();
  double chamfer_px = 0;        // mean directional distance at the optimum, working px
  int rotation_hypotheses = 0;
  bool rotation_from_prior = false;  // no Hough peak near the rotation prior: the prior itself was refined
};
// Optional priors (e.g. from the gimbal yaws and GPS fixes): rotation hypotheses within `rotation_window_rad` of
// `rotation_prior_rad`, and the translation window centred on `shift_prior_px` (pixels of A).
struct PairPriors {
  std::optional<double> rotation_prior_rad;
  double rotation_window_rad = 0.26;
  std::optional<Eigen::Vector2d> shift_prior_px;
};
PairAlignment AlignOverlappingNadirImages(const ImageLines& a, const ImageLines& b, double scale, const OverheadLocalizerOptions& options,
                                          double max_shift = 0.6, const PairPriors& priors = PairPriors());

}  // namespace geoloc
