#include "tools/localize/image_command.h"

#include <algorithm>
#include <array>
#include <cstdio>
#include <atomic>
#include <mutex>
#include <thread>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <set>
#include <sstream>

#include "formats/camera/pose_files.h"
#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/progress.h"
#include "formats/core/version.h"
#include "formats/core/parallel.h"
#include "formats/features/features.h"
#include "formats/image/exif.h"
#include "formats/map_package/map_package_io.h"
#include "formats/flight_log/flight_log.h"
#include "formats/results/results_store.h"
#include "localization/ground/ground_localizer.h"
#include "localization/overhead/neighbour_registration.h"
#include "localization/overhead/overhead_localizer.h"
#include "localization/overhead/photo_retrieval.h"
#include "tools/common/cli.h"
#include "tools/localize/plots.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::string Fmt(double v, int decimals) { return FormatFixed(v, decimals); }

// The 35 mm equivalent focal length of EXIF is rounded to a millimetre (24 mm: 2 %) and assumes the sensor's crop
// factor: such a focal is known to a few per cent.
constexpr double kExifFocalSigma = 0.02;

struct ImageCliOptions {
  std::string map, camera, out_dir;
  std::vector<std::string> images;
  int camera_id = -1;
  double gps_radius_m = 50;
  bool focal_from_exif = false;
  std::string mode = "ground";  // or "overhead"
  GroundLocalizerOptions loc;
  OverheadLocalizerOptions overhead;
  OverheadPriorOptions prior;
  // Overhead: the camera's focal length known to this relative 1-sigma (--focal-sigma; < 0, auto: exact for a camera
  // file, kExifFocalSigma for intrinsics from the EXIF 35 mm equivalent focal length).
  double focal_sigma = -1;
  double altitude_m = std::nan(""), takeoff_z_m = std::nan("");
  std::string flight_log;          // overhead: a flight-log CSV giving photos without position tags their prior
  double photo_utc_offset_h = std::nan("");  // camera clock minus UTC, hours (NaN: the photos' OffsetTimeOriginal)
  FlightLogMatchOptions log_match;
  double gps_correlation_s = 0;    // batch, overhead: > 0: refused photos retried with a localized neighbour's GPS error (s)
  bool register_from_neighbours = false;  // batch, overhead: refused photos registered from overlapping localized ones
  NeighbourRegistrationOptions neighbours;
  int neighbour_max_photos = 6;           // localized photos tried per refused photo, the nearest
  std::string neighbour_candidates = "auto";  // auto: around the GPS fix, else by retrieval; gps-time: ... else by capture time; retrieval
  int neighbour_rounds = 10;              // passes (photos registered in one are neighbours in the next; it stops at a round that registers none)
  bool neighbour_map_surfaces = true;     // where triangulation fails: matched keypoints ended on the map's ground and roofs
};

nlohmann::ordered_json OptionsJson(const ImageCliOptions& c) {
  if (c.mode == "overhead") {
    const OverheadLocalizerOptions& o = c.overhead;
    return {{"mode", "overhead"}, {"strategy", o.strategy}, {"working_size_px", o.working_size_px}, {"detail_size_px", o.detail_size_px}, {"extend_segments_px", o.extend_segments_px}, {"map_sigma_m", o.map_sigma_m},
            {"jackknife_covariance", o.jackknife_covariance}, {"refine_focal", o.refine_focal}, {"focal_sigma", c.focal_sigma < 0 ? nlohmann::ordered_json("auto") : nlohmann::ordered_json(c.focal_sigma)}, {"rivals_refused_by_priors", o.rivals_refused_by_priors}, {"fdcm_orientations", o.fdcm.num_orientations}, {"fdcm_truncation_px", o.fdcm.truncation_px},
            {"search_sigmas", o.search_sigmas}, {"min_template_px", o.min_template_px}, {"min_template_alt_px", o.min_template_alt_px}, {"max_chamfer_px", o.max_chamfer_px}, {"min_corners", o.min_corners}, {"overhead_max_position_sigma_m", o.max_position_sigma_m},
            {"corner_end_px", o.corner_end_px}, {"fitted_line_corners", o.fitted_line_corners}, {"facade_shift_retry", o.facade_shift_retry}, {"altitude_restart", o.altitude_restart}, {"spread_points_per_wall", o.spread_points_per_wall},
            {"corner_inlier_px", o.corner_inlier_px}, {"corner_inlier_m", o.corner_inlier_m}, {"facades", o.facades}, {"wall_top_heights", o.wall_top_heights}, {"search_wall_top_heights", o.search_wall_top_heights},
            {"prior_gate_probability", o.prior_gate_probability}, {"few_corner_prior_gate_probability", o.few_corner_prior_gate_probability},
            {"no_gps_few_corners_need_facades", o.no_gps_few_corners_need_facades}, {"single_corner_facade_share", o.single_corner_facade_share},
            {"gps_decides_max_sigmas", o.gps_decides_max_sigmas}, {"gps_decides_max_tilt_sigmas", o.gps_decides_max_tilt_sigmas}, {"few_corners_max_tilt_sigmas", o.few_corners_max_tilt_sigmas},
            {"tilt_sigma_deg", o.tilt_sigma_deg},
            {"min_facade_share", o.min_facade_share}, {"verify_cost_margin_px", o.verify_cost_margin_px},
            {"verify_hypotheses", o.verify_hypotheses}, {"hypothesis_distance_m", o.ambiguity_distance_m}, {"outrank_corner_ratio", o.outrank_corner_ratio}, {"outrank_prior_chi2", o.outrank_prior_chi2}, {"verify_hypotheses_no_gps", o.verify_hypotheses_no_gps},
            {"max_rms_facades_confirm_px", o.max_rms_facades_confirm_px}, {"max_rms_few_corners_m", o.max_rms_few_corners_m},
            {"use_gps", c.prior.use_gps}, {"use_attitude", c.prior.use_attitude}, {"flight_log", c.flight_log},
            {"photo_utc_offset_h", std::isfinite(c.photo_utc_offset_h) ? nlohmann::ordered_json(c.photo_utc_offset_h) : nlohmann::ordered_json()},
            {"flight_log_gps_sigma_m", c.log_match.gps_sigma_m}, {"flight_log_clock_sigma_s", c.log_match.clock_sigma_s},
            {"flight_log_photo_events", c.log_match.use_photo_events}, {"gps_correlation_s", c.gps_correlation_s},
            {"register_from_neighbours", c.register_from_neighbours}, {"neighbour_min_inliers", c.neighbours.min_inliers}, {"neighbour_max_photos", c.neighbour_max_photos}, {"neighbour_candidates", c.neighbour_candidates},
            {"neighbour_rounds", c.neighbour_rounds}, {"neighbour_map_surfaces", c.neighbour_map_surfaces}};
  }
  const GroundLocalizerOptions& o = c.loc;
  return {{"mode", "ground"}, {"method", o.method}, {"index_trees", o.index.num_trees}, {"index_checks", o.index.checks},
          {"mutual_trees", o.mutual_trees}, {"mutual_checks", o.mutual_checks}, {"gps_radius_m", c.gps_radius_m}, {"ratio", o.ratio}, {"knn", o.knn}, {"num_references", o.num_references},
          {"ransac_threshold_px", o.ransac_threshold_px}, {"min_inliers", o.min_inliers}, {"max_position_sigma_m", o.max_position_sigma_m},
          {"equalization", o.features.equalization}, {"max_features", o.features.max_features}, {"first_octave", o.features.first_octave}, {"estimate_focal", o.estimate_focal}};
}

// A result's {"qvec_wxyz", "tvec_m"} of cam_from_map, and back (from an object holding "cam_from_map").
nlohmann::ordered_json CamFromMapJson(const Rigid3d& cam_from_map) {
  const Eigen::Vector4d q = QuaternionToWxyz(cam_from_map.rotation);
  const Eigen::Vector3d& t = cam_from_map.translation;
  return {{"qvec_wxyz", {q[0], q[1], q[2], q[3]}}, {"tvec_m", {t.x(), t.y(), t.z()}}};
}
template <typename Json>
Rigid3d CamFromMapOfJson(const Json& pose) {
  const auto& q = pose.at("cam_from_map").at("qvec_wxyz");
  const auto& t = pose.at("cam_from_map").at("tvec_m");
  return Rigid3d(QuaternionFromWxyz(Eigen::Vector4d(q.at(0).template get<double>(), q.at(1).template get<double>(), q.at(2).template get<double>(), q.at(3).template get<double>())),
                 Eigen::Vector3d(t.at(0).template get<double>(), t.at(1).template get<double>(), t.at(2).template get<double>()));
}

nlohmann::ordered_json ResultJson(const LocalizationResult& r, const MapPackage& map, const std::string& image, const Camera& camera,
                                  const std::string& camera_source, const nlohmann::ordered_json& options) {
  nlohmann::ordered_json j;
  j["image"] = image;
  j["status"] = r.status;
  j["reason"] = r.reason;
  j["method"] = r.method;
  j["map_revision"] = map.revision;
  j["tool"] = std::string("geoloc-localize ") + kVersionString;
  j["camera_source"] = camera_source;
  const Camera& used = r.estimated_camera ? *r.estimated_camera : camera;
  if (r.estimated_camera) j["camera_source"] = camera_source + "; focal length estimated by the localizer";
  j["camera"] = {{"model", CameraModelName(used.model_id)}, {"width", used.width}, {"height", used.height}, {"params", used.params}};
  j["num_features"] = r.num_features;
  j["num_matches"] = r.num_matches;
  j["num_inliers"] = r.num_inliers;
  j["num_candidates"] = r.num_candidates;
  j["reference_images"] = r.reference_images;
  j["seconds"] = r.seconds;
  if (!r.scores.empty()) j["scores"] = r.scores;
  if (!r.warnings.empty()) j["warnings"] = r.warnings;
  j["options"] = options;
  if (!r.localized && r.num_inliers == 0 && !r.has_pose) return j;
  j["reprojection_rms_px"] = r.reprojection_rms_px;
  const Eigen::Vector3d c = r.CameraCentre();
  // A pose that was not accepted is still written (for diagnosis), under a name that says so.
  const std::string key = r.localized ? "pose" : "rejected_pose";
  j[key]["cam_from_map"] = CamFromMapJson(r.cam_from_map);
  j[key]["centre_in_map_m"] = {c.x(), c.y(), c.z()};
  if (r.has_covariance) {
    std::vector<double> cov(r.covariance.data(), r.covariance.data() + 36);
    j[key]["sigma_position_m"] = r.PositionSigmaM();
    j[key]["sigma_position_max_m"] = r.MaxPositionSigmaM();
    j[key]["sigma_rotation_deg"] = r.RotationSigmaDeg();
    j[key]["covariance_w_rad_centre_m"] = cov;
  }
  if (r.localized && map.georeference.IsGeoreferenced()) {
    const CameraGeoPose g = map.georeference.GeoPoseFromCamFromMap(r.cam_from_map);
    j["geo"] = {{"crs", map.georeference.crs().ToString()},
                {"lat_deg", g.position.lat_deg}, {"lon_deg", g.position.lon_deg}, {"h_ellipsoidal_m", g.position.h_m},
                {"position_in_crs", {g.position_in_crs.x(), g.position_in_crs.y(), g.position_in_crs.z()}},
                {"heading_deg", g.hpr.heading_deg}, {"pitch_deg", g.hpr.pitch_deg}, {"roll_deg", g.hpr.roll_deg}};
    if (g.opk) {
      j["geo"]["omega_deg"] = g.opk->omega_deg;
      j["geo"]["phi_deg"] = g.opk->phi_deg;
      j["geo"]["kappa_deg"] = g.opk->kappa_deg;
    }
  }
  return j;
}

// What localizing one image file needs, shared by `image` and `batch`.
struct LocalizeContext {
  const MapPackage* map = nullptr;
  const GroundLocalizer* localizer = nullptr;
  const OverheadLocalizer* overhead = nullptr;
  std::optional<Camera> file_camera;
  std::string camera_file;
  double gps_radius_m = 0;
  ImageCliOptions cli;
  std::shared_ptr<const FlightLog> flight_log;  // overhead, --flight-log
};

// The EXIF/XMP tags of an image; formats Exiv2 does not know (e.g. PGM) carry none: empty tags.
ImageGeoTags TagsOrNone(const std::string& path) {
  try {
    return ReadImageGeoTags(path);
  } catch (const InputError&) {
    return ImageGeoTags();
  }
}

// The camera of an image of `width` x `height` px: the camera file's (checked against the size), or from the EXIF
// 35 mm equivalent focal length with a warning.
Camera CameraOfImage(const std::string& path, int width, int height, const ImageGeoTags& tags, const LocalizeContext& ctx,
                     std::string* camera_source, int size_tolerance_px = 0) {
  if (ctx.file_camera) {
    *camera_source = "camera file " + ctx.camera_file;
    if (std::abs(ctx.file_camera->width - width) > size_tolerance_px || std::abs(ctx.file_camera->height - height) > size_tolerance_px) {
      throw InputError(path, "size", std::to_string(width) + "x" + std::to_string(height),
                       "the camera of " + ctx.camera_file + " is " + std::to_string(ctx.file_camera->width) + "x" + std::to_string(ctx.file_camera->height));
    }
    return *ctx.file_camera;
  }
  if (tags.focal_length_35mm && *tags.focal_length_35mm > 0) {
    // 35 mm equivalent: the long image side spans 36 mm.
    const double f_px = *tags.focal_length_35mm / 36.0 * std::max(width, height);
    *camera_source = "EXIF FocalLengthIn35mmFilm (no distortion known)";
    GEOLOC_LOG(kWarning) << path << ": intrinsics from EXIF (35 mm equivalent focal length " << *tags.focal_length_35mm
                         << " mm -> " << f_px << " px), principal point at the centre, no distortion"
                         << (ctx.cli.mode == "overhead" && ctx.cli.focal_sigma < 0 && !ctx.cli.overhead.refine_focal
                                 ? "; its focal taken as known to " + Fmt(100 * kExifFocalSigma, 0) + " % (--focal-sigma): adjusted, the pose's covariance includes it"
                                 : ctx.cli.mode == "overhead" && ctx.cli.focal_sigma == 0 && !ctx.cli.overhead.refine_focal
                                       ? "; its focal held exact (--focal-sigma 0): a focal 1 % off moves the camera's height by 1 % of its depth unseen by the covariance"
                                       : "");
    return Camera::Create(CameraModelId::kSimpleRadial, f_px, width, height);
  }
  if (ctx.cli.mode == "ground" && ctx.cli.loc.estimate_focal) {
    *camera_source = "nominal (focal = long image side), focal length estimated by the localizer";
    GEOLOC_LOG(kWarning) << path << ": no intrinsics: the focal length search starts from the long image side, principal point at the centre, no distortion";
    return Camera::Create(CameraModelId::kSimpleRadial, std::max(width, height), width, height);
  }
  throw InputError(path, "intrinsics", "none", "give --camera (COLMAP cameras.txt) or --estimate-focal: the image has no EXIF focal length");
}

// Overhead mode: the sensor prior of a photo from its EXIF/XMP tags, or from the flight log for those it lacks
// (`tags` gets the photo's tags with the log's filled in).
OverheadPrior OverheadPriorOfFile(const std::string& path, const LocalizeContext& ctx, ImageGeoTags* tags, std::optional<FlightLogMatch>* log_match) {
  *tags = TagsOrNone(path);
  if (ctx.flight_log && !HasOwnPositionTags(*tags)) {
    log_match->emplace();
    *tags = TagsFromFlightLog(*ctx.flight_log, *tags, path, ctx.cli.log_match, &**log_match);
  }
  OverheadPriorOptions po = ctx.cli.prior;
  if (std::isfinite(ctx.cli.altitude_m)) po.camera_z_m = ctx.cli.altitude_m;
  if (std::isfinite(ctx.cli.takeoff_z_m)) po.takeoff_z_m = ctx.cli.takeoff_z_m;
  return MakeOverheadPrior(*tags, *ctx.map, po, *log_match ? &**log_match : nullptr);
}

// The capture instant of a photo on one clock for the whole archive (for time differences): UTC with
// --photo-utc-offset or the photo's OffsetTimeOriginal, else the camera clock itself. None without DateTimeOriginal.
std::optional<double> CaptureClockTime(const ImageGeoTags& tags, const std::string& path, const LocalizeContext& ctx) {
  if (!tags.datetime_original) return std::nullopt;
  const std::optional<double> offset = ctx.cli.log_match.utc_offset_h ? ctx.cli.log_match.utc_offset_h
                                       : tags.offset_time_original   ? std::nullopt
                                                                     : std::optional<double>(0.0);
  return PhotoCaptureTimeUtc(tags, path, offset).time_utc_s;
}

// Overhead mode: line segments, the sensor prior, the shape-matching localizer. `neighbour`: a localized photo
// whose GPS error corrects this one's fix (--gps-correlation-time).
nlohmann::ordered_json LocalizeOverheadFile(const std::string& path, const LocalizeContext& ctx, LocalizationResult* r,
                                            const LocalizedNeighbour* neighbour = nullptr) {
  const auto t0 = Clock::now();
  const ImageLines lines = DetectImageLines(path, ctx.cli.overhead);
  const double seconds_lines = std::chrono::duration<double>(Clock::now() - t0).count();
  ImageGeoTags tags;
  std::optional<FlightLogMatch> log_match;
  OverheadPrior prior = OverheadPriorOfFile(path, ctx, &tags, &log_match);
  std::string camera_source;
  const Camera camera = CameraOfImage(path, lines.width, lines.height, tags, ctx, &camera_source, 8);
  prior.focal_sigma_rel = ctx.cli.focal_sigma >= 0 ? ctx.cli.focal_sigma : ctx.file_camera ? 0.0 : kExifFocalSigma;
  std::optional<double> capture_s;
  if (neighbour) {
    capture_s = CaptureClockTime(tags, path, ctx);
    if (!capture_s) throw InputError(path, "EXIF DateTimeOriginal", "none", "a GPS correction by a neighbour needs the capture time");
    prior = PriorCorrectedByNeighbour(prior, *capture_s, *neighbour, ctx.cli.gps_correlation_s);
  }
  if (!prior.camera_z_m) {
    throw InputError(path, "altitude", "none", "no XMP RelativeAltitude and no GPS altitude with a georeferenced map: give --altitude (camera z in the map frame, metres) or the drone's --flight-log");
  }
  if (tags.gimbal_pitch_deg && !prior.map_from_cam_attitude) {
    GEOLOC_LOG(kDebug) << path << ": gimbal attitude ignored (--no-attitude)";
  }
  for (const std::string& w : prior.warnings) GEOLOC_LOG(kWarning) << path << ": " << w;
  *r = ctx.overhead->Localize(lines, camera, prior);
  r->seconds["lines"] = seconds_lines;
  r->seconds["total"] = std::chrono::duration<double>(Clock::now() - t0).count();
  nlohmann::ordered_json j = ResultJson(*r, *ctx.map, path, camera, camera_source, OptionsJson(ctx.cli));
  j["altitude_source"] = prior.altitude_source;
  j["focal_sigma_rel"] = prior.focal_sigma_rel;
  j["prior_camera_z_m"] = *prior.camera_z_m;
  j["gps_prior_used"] = prior.position_xy.has_value();
  j["attitude_prior_used"] = prior.map_from_cam_attitude.has_value();
  j["yaw_prior_used"] = prior.map_from_cam_attitude.has_value() && prior.has_yaw;
  if (log_match) {
    const FlightLogState& st = log_match->state;
    j["flight_log"] = {{"file", ctx.cli.flight_log}, {"capture_time_utc", FormatUtcTime(log_match->capture.time_utc_s)},
                       {"utc_offset_source", log_match->capture.offset_source}, {"time_sigma_s", log_match->time_sigma_s},
                       {"horizontal_speed_mps", st.horizontal_speed_mps}, {"vertical_speed_mps", st.vertical_speed_mps},
                       {"filled", log_match->filled}, {"from_photo_event", log_match->from_photo_event}};
    if (log_match->photo_event_offset_s) j["flight_log"]["nearest_photo_event_s"] = *log_match->photo_event_offset_s;
  }
  if (neighbour && prior.position_xy) {
    j["gps_corrected_by"] = {{"image", neighbour->name}, {"dt_s", std::abs(*capture_s - neighbour->time_s)},
                             {"correlation_time_s", ctx.cli.gps_correlation_s}, {"prior_sigma_m", prior.position_sigma_m}};
  }
  return j;
}

// Localizes one image file; bad input (unreadable, truncated, wrong size, no intrinsics) becomes status "error".
nlohmann::ordered_json LocalizeImageFile(const std::string& path, const LocalizeContext& ctx, LocalizationResult* r,
                                         const LocalizedNeighbour* neighbour = nullptr) {
  const auto t0 = Clock::now();
  *r = LocalizationResult();
  try {
    if (ctx.overhead) return LocalizeOverheadFile(path, ctx, r, neighbour);
    ImageFeatures f = ExtractFeaturesFromFile(path, ctx.cli.loc.features);
    const double seconds_features = std::chrono::duration<double>(Clock::now() - t0).count();
    const ImageGeoTags tags = TagsOrNone(path);
    std::string camera_source;
    const Camera camera = CameraOfImage(path, f.width, f.height, tags, ctx, &camera_source);
    // EXIF GPS restricts the search when the map is georeferenced and the fix has an altitude (the test is 3D).
    std::optional<Eigen::Vector3d> gps;
    if (ctx.gps_radius_m > 0 && tags.gps_lat_deg && tags.gps_lon_deg && tags.gps_altitude_m && ctx.map->georeference.IsGeoreferenced()) {
      gps = ctx.map->georeference.MapFromGeodetic({*tags.gps_lat_deg, *tags.gps_lon_deg, *tags.gps_altitude_m});
    }
    *r = ctx.localizer->Localize(f, camera, gps);
    r->seconds["features"] = seconds_features;
    r->seconds["total"] = std::chrono::duration<double>(Clock::now() - t0).count();
    nlohmann::ordered_json j = ResultJson(*r, *ctx.map, path, camera, camera_source, OptionsJson(ctx.cli));
    j["gps_prior_used"] = gps.has_value();
    return j;
  } catch (const InputError& e) {
    // One bad image must not stop an archive: it gets a status of its own.
    r->status = "error";
    r->reason = e.what();
    return {{"image", path}, {"status", "error"}, {"reason", e.what()}, {"map_revision", ctx.map->revision}};
  }
}

std::string ResultLine(const std::string& path, const LocalizationResult& r) {
  std::ostringstream s;
  s << fs::path(path).filename().string() << "  " << r.status;
  if (r.localized) {
    const Eigen::Vector3d c = r.CameraCentre();
    s << std::fixed << std::setprecision(3) << "  centre " << c.x() << " " << c.y() << " " << c.z() << " m  inliers "
      << r.num_inliers << "  rms " << std::setprecision(2) << r.reprojection_rms_px << " px  " << std::setprecision(3)
      << r.seconds.at("total") << " s";
  } else {
    s << "  (" << r.reason << ")";
  }
  return s.str();
}

struct LoadedMap {
  MapPackage map;
  std::unique_ptr<GroundLocalizer> localizer;
  std::unique_ptr<OverheadLocalizer> overhead;
  LocalizeContext ctx;
};

std::unique_ptr<LoadedMap> LoadForLocalization(ImageCliOptions& o) {
  if (o.loc.method == "kim2015" && o.loc.features.equalization == "none") o.loc.features.equalization = "global";
  o.loc.gps_radius_m = o.gps_radius_m;
  o.loc.Check();
  if (o.mode != "ground" && o.mode != "overhead") throw InputError("--mode", "value", o.mode, "expected ground or overhead");
  if (o.gps_correlation_s != 0 && (o.mode != "overhead" || !(o.gps_correlation_s > 0))) {
    throw InputError("--gps-correlation-time", "value", std::to_string(o.gps_correlation_s), "> 0 seconds, in --mode overhead (drone photos)");
  }
  if (o.register_from_neighbours) {
    if (o.mode != "overhead") throw InputError("--register-from-neighbours", "mode", o.mode, "registration from neighbours is for --mode overhead (drone photos)");
    o.neighbours.gimbal_tilt_sigma_deg = o.overhead.tilt_sigma_deg;
    o.neighbours.Check();
    if (o.neighbour_max_photos < o.neighbours.min_views) throw InputError("--neighbour-max-photos", "value", std::to_string(o.neighbour_max_photos), ">= 2");
    if (o.neighbour_rounds < 1) throw InputError("--neighbour-rounds", "value", std::to_string(o.neighbour_rounds), ">= 1");
    if (o.neighbour_candidates != "auto" && o.neighbour_candidates != "gps-time" && o.neighbour_candidates != "retrieval") {
      throw InputError("--neighbour-candidates", "value", o.neighbour_candidates, "auto, gps-time or retrieval");
    }
  }
  auto lm = std::make_unique<LoadedMap>();
  const auto t_load = Clock::now();
  if (o.mode == "overhead") {
    o.overhead.Check();
    lm->map = ReadMapPackage(o.map, MapReadOptions{false, true});  // shape matching needs no keypoints
    try {
      lm->overhead = std::make_unique<OverheadLocalizer>(lm->map, o.overhead);
    } catch (const InputError& e) {
      throw InputError(o.map + ": " + e.what());
    }
    GEOLOC_LOG(kInfo) << o.map << ": " << lm->overhead->template_segments().size() << " wall-top segments, " << lm->map.levels.size()
                      << " height levels, " << lm->map.corners.size() << " corners; loaded in "
                      << std::chrono::duration<double>(Clock::now() - t_load).count() << " s";
  } else {
    lm->map = ReadMapPackage(o.map);
    try {
      lm->localizer = std::make_unique<GroundLocalizer>(lm->map, o.loc);
    } catch (const InputError& e) {
      throw InputError(o.map + ": " + e.what());
    }
    GEOLOC_LOG(kInfo) << o.map << ": " << lm->map.images.size() << " prior images; loaded and indexed in "
                      << std::chrono::duration<double>(Clock::now() - t_load).count() << " s";
  }
  if (!o.camera.empty()) {
    const auto cams = ReadCamerasFile(o.camera);
    if (o.camera_id >= 0) {
      if (!cams.count(o.camera_id)) throw InputError(o.camera, "CAMERA_ID", std::to_string(o.camera_id), "no such camera");
      lm->ctx.file_camera = cams.at(o.camera_id);
    } else {
      if (cams.size() != 1) throw InputError(o.camera, "cameras", std::to_string(cams.size()), "several cameras: choose one with --camera-id");
      lm->ctx.file_camera = cams.begin()->second;
    }
  }
  lm->ctx.map = &lm->map;
  lm->ctx.localizer = lm->localizer.get();
  lm->ctx.overhead = lm->overhead.get();
  lm->ctx.camera_file = o.camera;
  lm->ctx.gps_radius_m = o.gps_radius_m;
  if (std::isfinite(o.photo_utc_offset_h)) o.log_match.utc_offset_h = o.photo_utc_offset_h;
  if (!o.flight_log.empty()) {
    if (o.mode != "overhead") throw InputError("--flight-log", "mode", o.mode, "a flight log is read in --mode overhead only (drone photos)");
    o.log_match.Check();
    auto log = std::make_shared<FlightLog>(ReadFlightLog(o.flight_log));
    GEOLOC_LOG(kInfo) << o.flight_log << ": " << log->layout << " flight log, " << log->samples.size() << " samples from "
                      << FormatUtcTime(log->samples.front().time_utc_s) << " to " << FormatUtcTime(log->samples.back().time_utc_s) << ", "
                      << log->photo_event_times_s.size() << " photo events";
    lm->ctx.flight_log = std::move(log);
  }
  lm->ctx.cli = o;
  return lm;
}

int RunImage(ImageCliOptions o) {
  if (!o.out_dir.empty()) {  // <stem>.json per image: two images of one name would overwrite each other's result
    std::map<std::string, std::string> by_stem;
    for (const std::string& path : o.images) {
      const auto [it, inserted] = by_stem.emplace(fs::path(path).stem().string(), path);
      if (!inserted && it->second != path) {
        throw InputError("--image", "file names", it->second + " and " + path,
                         "both would write " + it->first + ".json in --out-dir; localize them in separate runs, or use batch (one results file keyed by path)");
      }
    }
  }
  const auto lm = LoadForLocalization(o);
  if (!o.out_dir.empty()) fs::create_directories(o.out_dir);
  int localized = 0;
  for (const std::string& path : o.images) {
    LocalizationResult r;
    const nlohmann::ordered_json j = LocalizeImageFile(path, lm->ctx, &r);
    if (r.localized) ++localized;
    std::cout << ResultLine(path, r) << "\n";
    if (!o.out_dir.empty()) {
      WriteFileAtomically((fs::path(o.out_dir) / (fs::path(path).stem().string() + ".json")).string(), j.dump(2) + "\n");
    } else if (o.images.size() == 1) {
      std::cout << j.dump(2) << "\n";
    }
  }
  std::cout << localized << "/" << o.images.size() << " localized\n";
  return localized == static_cast<int>(o.images.size()) ? cli::kExitOk : cli::kExitPartial;
}

// ---- batch ----

struct EvalOptions {
  std::string results, ground_truth, map, only, plots;
};
int RunEval(const EvalOptions& o);

struct BatchOptions {
  ImageCliOptions image;
  std::string input;      // directory or list file
  std::string shard;      // "K/N"
  int workers = 0;
  std::string ground_truth, plots;  // optional: evaluate the whole results file at the end
};

// Batch, --gps-correlation-time: GPS errors of photos close in time are nearly the same (a slowly varying bias).
// Each photo refused with a GPS prior ("not_localized") is localized once more with its fix corrected by the error
// that its nearest localized photo in time (within 3 correlation times) measured: PriorCorrectedByNeighbour. A
// photo retried before (its result has gps_corrected_by) is not retried again; the new result replaces the old.
void RetryWithNeighbourGps(const BatchOptions& o, const LoadedMap& lm, ResultsStore* store, int n_threads) {
  const double tau = o.image.gps_correlation_s;
  struct Shot {
    std::string key, path;
    std::optional<double> time_s;
    bool localized = false, retry = false;
    LocalizedNeighbour self;  // fix and centre (localized photos)
  };
  std::vector<Shot> shots;
  size_t refused_without_time = 0;  // refused photos that cannot be retried: no capture time
  for (const StoredResult& sr : store->ReadAll()) {
    const nlohmann::json j = nlohmann::json::parse(sr.json, nullptr, false);
    if (j.is_discarded() || sr.status == "error") continue;
    Shot s;
    s.key = sr.key;
    s.path = sr.image;
    s.localized = sr.status == "localized";
    s.retry = sr.status == "not_localized" && j.value("gps_prior_used", false) && !j.contains("gps_corrected_by");
    if (!s.localized && !s.retry) continue;
    try {
      ImageGeoTags tags;
      std::optional<FlightLogMatch> log_match;
      const OverheadPrior prior = OverheadPriorOfFile(s.path, lm.ctx, &tags, &log_match);
      s.time_s = CaptureClockTime(tags, s.path, lm.ctx);
      if (!s.time_s && s.retry) ++refused_without_time;
      if (!s.time_s || !prior.position_xy) continue;
      s.self.name = fs::path(s.path).filename().string();
      s.self.time_s = *s.time_s;
      s.self.fix_xy = *prior.position_xy;
      if (s.localized) {
        const auto& c = j.at("pose").at("centre_in_map_m");
        s.self.centre_xy = Eigen::Vector2d(c.at(0).get<double>(), c.at(1).get<double>());
        s.self.centre_sigma_m = j.at("pose").value("sigma_position_m", 0.0);
      }
    } catch (const std::exception& e) {
      GEOLOC_LOG(kWarning) << s.path << ": not used for GPS corrections (" << e.what() << ")";
      continue;
    }
    shots.push_back(s);
  }
  struct Retry {
    const Shot* shot;
    LocalizedNeighbour neighbour;
  };
  std::vector<Retry> retries;
  for (const Shot& s : shots) {
    if (!s.retry) continue;
    const Shot* best = nullptr;
    for (const Shot& n : shots) {
      if (n.localized && std::abs(*n.time_s - *s.time_s) <= 3 * tau && (!best || std::abs(*n.time_s - *s.time_s) < std::abs(*best->time_s - *s.time_s))) best = &n;
    }
    if (best) retries.push_back({&s, best->self});
  }
  std::atomic<size_t> localized{0};
  ProgressReporter progress("GPS corrected by neighbours", retries.size(), ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "images", "localized"});
  ParallelFor(retries.size(), n_threads, 1, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      LocalizationResult r;
      const nlohmann::ordered_json j = LocalizeImageFile(retries[i].shot->path, lm.ctx, &r, &retries[i].neighbour);
      store->Put({retries[i].shot->key, retries[i].shot->path, j["status"].get<std::string>(), j.dump(2) + "\n"});
      if (r.localized) ++localized;
      progress.Add(1, r.localized ? 1 : 0);
    }
  });
  progress.Finish();
  std::cout << "GPS corrected by neighbours (correlation time " << tau << " s): " << retries.size() << " refused photos retried, " << localized
            << " localized" << (refused_without_time ? ", " + std::to_string(refused_without_time) + " refused photos without a capture time (EXIF DateTimeOriginal) not retried" : "")
            << "\n";
}

// Batch, --register-from-neighbours: each photo the shape matcher refused is registered from the localized photos
// that overlap it (RegisterFromLocalizedNeighbours: SIFT matches, points triangulated from two or more of them, PnP,
// the sensor priors' gate). Candidates: the localized photos whose centres lie within the refused photo's ground
// footprint diagonal (plus 3 GPS sigmas) of its GPS fix, nearest first; without a fix, those that share the most
// SIFT descriptors with it (PhotoRetrieval over every localized photo: no capture time needed, and the survey's
// neighbouring strips found too); --neighbour-candidates gps-time: without a fix, the nearest in capture time (as
// before session 25); retrieval: by retrieval for every photo.
// Photos registered in one round are neighbours in the next (at most neighbour_rounds). A photo whose candidates
// have not changed since its last try is not tried again. The result replaces the refused one, which is kept in it
// under "shape_matching"; a failed try is recorded in the refused result under "neighbour_registration".
// A registered pose's error sources, its own measurement's named after the photo: the photos registered on it later
// inherit its errors and those of the photos it rests on together. They are written with the pose
// (`pose.error_sources`) and read back by a later run of the pass (a resumed or repeated one).
std::vector<PoseErrorSource> NamedSources(const NeighbourRegistration& reg, const std::string& name) {
  std::vector<PoseErrorSource> sources = reg.sources;
  for (PoseErrorSource& k : sources) {
    if (k.id.empty()) k.id = name;
  }
  return sources;
}

std::vector<double> RowMajor(const Eigen::Matrix<double, 6, 6>& m) {
  std::vector<double> v;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) v.push_back(m(r, c));
  }
  return v;
}

nlohmann::ordered_json ErrorSourcesJson(const std::vector<PoseErrorSource>& sources) {
  nlohmann::ordered_json a = nlohmann::ordered_json::array();
  for (const PoseErrorSource& k : sources) a.push_back({{"id", k.id}, {"covariance", RowMajor(k.covariance)}, {"sensitivity", RowMajor(k.sensitivity)}});
  return a;
}

// The 6x6 matrix `object[key]` of a result, 36 finite numbers row-major (`where`, `field` name it in errors).
Eigen::Matrix<double, 6, 6> Matrix6OfJson(const nlohmann::json& object, const char* key, const std::string& where, const std::string& field) {
  if (!object.contains(key) || !object[key].is_array() || object[key].size() != 36) {
    throw InputError(where, field, object.contains(key) ? object[key].dump().substr(0, 40) : "missing", "36 numbers");
  }
  Eigen::Matrix<double, 6, 6> m;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) {
      const nlohmann::json& x = object[key][static_cast<size_t>(6 * r + c)];
      if (!x.is_number() || !std::isfinite(x.get<double>())) throw InputError(where, field, x.dump(), "finite numbers");
      m(r, c) = x.get<double>();
    }
  }
  return m;
}

// `pose.error_sources` of a result (`where` names it in errors): each source's 6x6 matrices finite, the covariances
// symmetric, and their sum the pose's covariance (else the file was edited or mixed: an error, not a silent guess).
std::vector<PoseErrorSource> ErrorSourcesOfJson(const nlohmann::json& pose, const Eigen::Matrix<double, 6, 6>& covariance, const std::string& where) {
  std::vector<PoseErrorSource> sources;
  if (!pose.contains("error_sources")) return sources;
  const auto matrix = [&](const nlohmann::json& k, const char* key, size_t i) {
    return Matrix6OfJson(k, key, where, "pose.error_sources[" + std::to_string(i) + "]." + key);
  };
  const nlohmann::json& a = pose["error_sources"];
  if (!a.is_array()) throw InputError(where, "pose.error_sources", a.dump().substr(0, 40), "an array");
  for (size_t i = 0; i < a.size(); ++i) {
    if (!a[i].contains("id") || !a[i]["id"].is_string()) throw InputError(where, "pose.error_sources[" + std::to_string(i) + "].id", "missing", "a string");
    PoseErrorSource k{a[i]["id"].get<std::string>(), matrix(a[i], "covariance", i), matrix(a[i], "sensitivity", i)};
    if ((k.covariance - k.covariance.transpose()).norm() > 1e-9 * (1 + k.covariance.norm())) {
      throw InputError(where, "pose.error_sources[" + std::to_string(i) + "].covariance", "asymmetric", "a symmetric 6x6 matrix");
    }
    sources.push_back(std::move(k));
  }
  const double off = (SumOfSources(sources) - covariance).norm();
  if (off > 1e-6 * covariance.norm() + 1e-15) {
    throw InputError(where, "pose.error_sources", "sum " + Fmt(off, 9) + " from covariance_w_rad_centre_m", "sources whose sum is the pose's covariance");
  }
  return sources;
}

// Per localized photo a registration tried: its matches and inlier points.
nlohmann::ordered_json NeighboursJson(const NeighbourRegistration& reg) {
  nlohmann::ordered_json tried = nlohmann::ordered_json::array();
  for (const NeighbourMatchCount& n : reg.neighbours) tried.push_back({{"image", n.name}, {"matches", n.matches}, {"verified_matches", n.verified}, {"used", n.used > 0}, {"inlier_points", n.inliers}});
  return tried;
}

void RegisterFromNeighbours(const BatchOptions& o, const LoadedMap& lm, ResultsStore* store, int n_threads) {
  const ImageCliOptions& cli = o.image;
  struct Shot {
    std::string key, path;
    nlohmann::json result;
    bool localized = false;
    std::optional<Eigen::Vector2d> fix_xy;  // GPS fix in the map frame
    double fix_sigma_m = 0, footprint_m = 0;
    std::optional<double> time_s;
    Eigen::Vector2d centre_xy = Eigen::Vector2d::Zero();
    LocalizedOverheadPhoto photo;  // localized ones
    std::vector<std::string> tried_with;
  };
  std::vector<Shot> shots;
  const double ground_z = EstimateGroundZ(*lm.ctx.map);
  // The map's surfaces serve the rounds (refused photos), not the cross-check: a check resting on one neighbour's
  // rays would test a weak pose against another (on the unseen low scene two 1-corner poses 0.9 and 1.1 m off
  // replaced each other by registrations on each other, 1.0 and 1.4 m off).
  const OverheadSurfaces surfaces = cli.neighbour_map_surfaces ? OverheadSurfaces::FromMap(*lm.ctx.map) : OverheadSurfaces();
  const int min_neighbours = surfaces.empty() ? cli.neighbours.min_views : 1;
  size_t refused_without_position = 0;
  // A localized pose without a covariance (not computed) is not a neighbour: its errors would be unknown.
  const auto localized_from = [](Shot& s, const nlohmann::json& result) {
    s.result = result;
    s.localized = true;
    const nlohmann::json& cam = s.result.at("camera");
    s.photo.camera.model_id = CameraModelFromName(cam.at("model").get<std::string>());
    s.photo.camera.width = cam.at("width").get<int>();
    s.photo.camera.height = cam.at("height").get<int>();
    s.photo.camera.params = cam.at("params").get<std::vector<double>>();
    s.photo.camera.Check(s.path + " result camera");
    s.photo.cam_from_map = CamFromMapOfJson(s.result.at("pose"));
    s.photo.covariance = Matrix6OfJson(s.result.at("pose"), "covariance_w_rad_centre_m", s.path + " result", "pose.covariance_w_rad_centre_m");
    s.photo.sources = ErrorSourcesOfJson(s.result.at("pose"), s.photo.covariance, s.path + " result");
    s.photo.name = fs::path(s.path).filename().string();
    s.centre_xy = s.photo.cam_from_map.InverseTranslation().head<2>();
  };
  for (const StoredResult& sr : store->ReadAll()) {
    Shot s;
    s.result = nlohmann::json::parse(sr.json, nullptr, false);
    if (s.result.is_discarded() || sr.status == "error") continue;
    s.key = sr.key;
    s.path = sr.image;
    try {
      if (sr.status == "localized") localized_from(s, nlohmann::json(s.result));
      ImageGeoTags tags;
      std::optional<FlightLogMatch> log_match;
      const OverheadPrior prior = OverheadPriorOfFile(s.path, lm.ctx, &tags, &log_match);
      s.time_s = CaptureClockTime(tags, s.path, lm.ctx);
      if (prior.position_xy) s.fix_xy = *prior.position_xy, s.fix_sigma_m = prior.position_sigma_m;
      if (!s.localized && cli.neighbour_candidates == "gps-time" && !s.fix_xy && !s.time_s) ++refused_without_position;
      if (prior.camera_z_m && lm.ctx.file_camera) {
        const Camera& c = *lm.ctx.file_camera;
        s.footprint_m = std::max(0.0, *prior.camera_z_m - ground_z) * std::hypot(c.width, c.height) / c.MeanFocalLength();
      }
      if (s.footprint_m <= 0) s.footprint_m = 1e9;  // no camera file: no footprint, the nearest photos
      if (s.result.contains("neighbour_registration")) {
        for (const auto& n : s.result["neighbour_registration"].value("tried_with", nlohmann::json::array())) s.tried_with.push_back(n.get<std::string>());
      }
    } catch (const std::exception& e) {
      GEOLOC_LOG(kWarning) << s.path << ": left out of the registration from neighbours (" << e.what() << ")";
      continue;
    }
    shots.push_back(std::move(s));
  }
  std::map<std::string, std::shared_ptr<const ImageFeatures>> features;  // by path
  FeatureOptions fo;
  fo.first_octave = 0;      // the native resolution: overlapping nadir photos at one altitude share their scale
  fo.max_features = 6000;
  const auto ensure_features = [&](std::vector<std::string> need) {
    std::sort(need.begin(), need.end());
    need.erase(std::unique(need.begin(), need.end()), need.end());
    need.erase(std::remove_if(need.begin(), need.end(), [&](const std::string& p) { return features.count(p) > 0; }), need.end());
    std::vector<std::shared_ptr<const ImageFeatures>> extracted(need.size());
    ParallelFor(need.size(), n_threads, 1, [&](size_t begin, size_t end) {
      for (size_t i = begin; i < end; ++i) {
        try {
          extracted[i] = std::make_shared<const ImageFeatures>(ExtractFeaturesFromFile(need[i], fo));
        } catch (const InputError& e) {
          GEOLOC_LOG(kWarning) << need[i] << ": no features for the registration from neighbours (" << e.what() << ")";
          extracted[i] = std::make_shared<const ImageFeatures>();
        }
      }
    });
    for (size_t i = 0; i < need.size(); ++i) features[need[i]] = extracted[i];
  };
  // The result of a registered photo: the registration's, the shape matcher's prior keys carried over, what it was
  // registered from, and the shape-matching result it replaces.
  const auto registered_json = [&](const NeighbourRegistration& reg, const std::vector<PoseErrorSource>& sources, const Shot& s, const Camera& camera, int round,
                                   nlohmann::ordered_json shape_matching) {
    nlohmann::ordered_json j = ResultJson(reg.result, *lm.ctx.map, s.path, camera, s.result.value("camera_source", std::string()), OptionsJson(cli));
    if (!sources.empty()) j["pose"]["error_sources"] = ErrorSourcesJson(sources);
    for (const char* key : {"altitude_source", "prior_camera_z_m", "gps_prior_used", "attitude_prior_used", "yaw_prior_used"}) {
      if (s.result.contains(key)) j[key] = s.result[key];
    }
    j["registered_from"] = {{"points", reg.num_points}, {"round", round}, {"neighbours", NeighboursJson(reg)}};
    j["shape_matching"] = std::move(shape_matching);
    return j;
  };
  // The neighbour_max_photos localized photos (other than `self`) of smallest `distance` (nullopt: not a candidate).
  const auto nearest = [&](const Shot* self, const auto& distance) {
    std::vector<std::pair<double, const Shot*>> near;
    for (const Shot& n : shots) {
      if (!n.localized || &n == self) continue;
      if (const std::optional<double> d = distance(n)) near.emplace_back(*d, &n);
    }
    std::sort(near.begin(), near.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    if (near.size() > static_cast<size_t>(cli.neighbour_max_photos)) near.resize(static_cast<size_t>(cli.neighbour_max_photos));
    std::vector<const Shot*> out;
    for (const auto& [d, n] : near) out.push_back(n);
    return out;
  };
  // ... by their centres within `radius` metres of `xy`; without a GPS fix, by capture time (a survey's strip neighbours).
  const auto nearest_localized = [&](const Eigen::Vector2d& xy, double radius, const Shot* self) {
    return nearest(self, [&](const Shot& n) -> std::optional<double> {
      const double d = (n.centre_xy - xy).norm();
      return d <= radius ? std::optional<double>(d) : std::nullopt;
    });
  };
  const auto nearest_in_time = [&](double time_s, const Shot* self) {
    return nearest(self, [&](const Shot& n) { return n.time_s ? std::optional<double>(std::abs(*n.time_s - time_s)) : std::nullopt; });
  };
  // First the cross-check: a pose the shape matcher accepted on fewer than min_corners corners (decided by its
  // facades, two directions of wall tops or the GPS fix) is registered from its localized neighbours too. Where the
  // registration stands and the two disagree by more than 3 sigmas of their difference and 1 m (survey photos at
  // a campus's edge: shape poses 4-5 m off on one corner), the weak pose is the look-alike: the registered one
  // replaces it (its evidence hundreds of triangulated points), the shape pose kept under "shape_matching"; where
  // the registration cannot stand itself (its sigma or its gravity only), the shape pose is refused.
  // A disagreement below this many metres is never a look-alike. (1 m while the registrations' sigmas were too
  // small; with their covariance propagated from their neighbours, 0 of 77 registered poses of the benchmarks lay
  // beyond 3 sigmas, and every disagreement of 0.3-0.8 m between a few-corner pose and a registration that stood on the
  // low scenes but one had the registration nearer the truth: seed 42 photo 42, 0.66 m off on one corner at a
  // 0.11 m sigma, its registration 0.04 m off, 4.5 sigmas apart.)
  constexpr double kCrossCheckMinM = 0.5;
  int checked = 0, replaced = 0, refused = 0;
  {
    std::vector<std::pair<Shot*, std::vector<const Shot*>>> checks;
    for (Shot& s : shots) {
      if (!s.localized || s.result.value("method", std::string()) == "overhead-neighbours" || s.result.contains("neighbour_check")) continue;
      const double corners = s.result.contains("scores") ? s.result["scores"].value("corner_inliers", 0.0) : 0.0;
      if (corners >= cli.overhead.min_corners) continue;
      std::vector<const Shot*> near = nearest_localized(s.centre_xy, s.footprint_m, &s);
      if (static_cast<int>(near.size()) >= cli.neighbours.min_views) checks.emplace_back(&s, near);
    }
    std::vector<std::string> need;
    for (const auto& [s, near] : checks) {
      need.push_back(s->path);
      for (const Shot* n : near) need.push_back(n->path);
    }
    ensure_features(need);
    std::vector<nlohmann::ordered_json> checked_results(checks.size());
    std::vector<char> was_replaced(checks.size(), 0);
    ProgressReporter progress("cross-checking few-corner poses with their neighbours", checks.size(),
                              ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "images", "replaced"});
    ParallelFor(checks.size(), n_threads, 1, [&](size_t begin, size_t end) {
      for (size_t i = begin; i < end; ++i) {
        Shot& s = *checks[i].first;
        std::vector<LocalizedOverheadPhoto> localized;
        for (const Shot* n : checks[i].second) {
          LocalizedOverheadPhoto p = n->photo;
          p.features = features.at(n->path).get();
          localized.push_back(p);
        }
        nlohmann::ordered_json j = nlohmann::ordered_json::parse(s.result.dump());
        try {
          ImageGeoTags tags;
          std::optional<FlightLogMatch> log_match;
          const OverheadPrior prior = OverheadPriorOfFile(s.path, lm.ctx, &tags, &log_match);
          const NeighbourRegistration reg = RegisterFromLocalizedNeighbours(*features.at(s.path), s.photo.camera, prior, localized, cli.neighbours);
          nlohmann::ordered_json check = {{"registered", reg.result.localized}, {"reason", reg.result.reason}, {"points", reg.num_points}};
          // A registration refused only for its position sigma or its gravity (its position stands on hundreds of
          // points: at least twice the inliers a registration needs) still tests the shape pose, within its sigma.
          const bool usable = reg.result.localized ||
                              (reg.result.has_pose && reg.result.has_covariance && reg.result.num_inliers >= 2 * cli.neighbours.min_inliers &&
                               (reg.refused_by == NeighbourRegistration::RefusedBy::kPositionSigma || reg.refused_by == NeighbourRegistration::RefusedBy::kGimbal));
          if (usable) {
            const double d = (reg.result.CameraCentre() - s.photo.cam_from_map.InverseTranslation()).norm();
            const double sigma_shape = s.result.at("pose").value("sigma_position_max_m", 0.0);
            const double sigma = std::hypot(sigma_shape, reg.result.MaxPositionSigmaM());
            check["distance_m"] = d;
            check["sigmas"] = sigma > 0 ? d / sigma : 0.0;
            check["registered_pose"] = {{"cam_from_map", CamFromMapJson(reg.result.cam_from_map)}, {"sigma_position_max_m", reg.result.MaxPositionSigmaM()}};
            // Only a discrepancy of half a metre or more: below it the neighbours' own errors (a shape pose 0.4 m
            // off with a 6 cm sigma among them) would replace right poses.
            const bool inconsistent = d > 3 * sigma && d > kCrossCheckMinM;
            if (inconsistent && !reg.result.localized) {
              // Two answers that disagree, and the registration too uncertain to stand: neither is reported.
              j["status"] = "not_localized";
              j["reason"] = "inconsistent with its localized neighbours: the pose on " + Fmt(s.result["scores"].value("corner_inliers", 0.0), 0) + " corners is " + Fmt(d, 2) +
                            " m (" + Fmt(d / sigma, 1) + " sigmas) from the pose they register (" + std::to_string(reg.num_points) + " points, its sigma " +
                            Fmt(reg.result.MaxPositionSigmaM(), 2) + " m)";
              j["rejected_pose"] = j["pose"];
              j.erase("pose");
              j.erase("geo");
              was_replaced[i] = 2;
            } else if (inconsistent) {
              nlohmann::ordered_json rj = registered_json(
                  reg, NamedSources(reg, s.photo.name), s, s.photo.camera, 0,
                  {{"status", "localized"}, {"reason", "replaced: " + Fmt(d, 2) + " m (" + Fmt(d / sigma, 1) + " sigmas) from the pose its localized neighbours register"},
                   {"pose", s.result.at("pose")}, {"scores", s.result.value("scores", nlohmann::json::object())}});
              rj["neighbour_check"] = check;
              j = rj;
              was_replaced[i] = 1;
            }
          }
          if (was_replaced[i] != 1) j["neighbour_check"] = check;
        } catch (const InputError& e) {
          j["neighbour_check"] = {{"registered", false}, {"reason", std::string("error: ") + e.what()}};
        }
        checked_results[i] = j;
        progress.Add(1, was_replaced[i] == 1 ? 1 : 0);
      }
    });
    progress.Finish();
    for (size_t i = 0; i < checks.size(); ++i) {
      Shot& s = *checks[i].first;
      store->Put({s.key, s.path, checked_results[i]["status"].get<std::string>(), checked_results[i].dump(2) + "\n"});
      if (was_replaced[i] == 1) {
        localized_from(s, nlohmann::json::parse(checked_results[i].dump()));  // its sources with it
        ++replaced;
      } else if (was_replaced[i] == 2) {
        s.result = nlohmann::json::parse(checked_results[i].dump());
        s.localized = false;
        ++refused;
      } else {
        s.result = nlohmann::json::parse(checked_results[i].dump());
      }
    }
    checked = static_cast<int>(checks.size());
    std::cout << "cross-check of few-corner poses with their neighbours: " << checked << " checked, " << replaced << " replaced by the registered pose, " << refused
              << " refused (inconsistent, the registration unable to stand itself)\n";
  }
  int registered_total = 0, tried_total = 0;
  for (int round = 0; round < cli.neighbour_rounds; ++round) {
    struct Try {
      Shot* shot;
      std::vector<const Shot*> neighbours;
      std::string by;  // how the candidates were found: "gps", "time" or "retrieval"
    };
    // Retrieval, where it ranks the candidates: one index over every localized photo's descriptors this round.
    const auto by_retrieval = [&](const Shot& s) { return cli.neighbour_candidates == "retrieval" || (cli.neighbour_candidates == "auto" && !s.fix_xy); };
    std::unique_ptr<PhotoRetrieval> retrieval;
    std::vector<const Shot*> indexed;  // retrieval's photo index -> shot
    if (std::any_of(shots.begin(), shots.end(), [&](const Shot& s) { return !s.localized && by_retrieval(s); })) {
      std::vector<std::string> need;
      for (const Shot& s : shots) {
        if (s.localized || by_retrieval(s)) need.push_back(s.path);
      }
      ensure_features(need);
      std::vector<const ImageFeatures*> indexed_features;
      for (const Shot& s : shots) {
        if (!s.localized) continue;
        indexed.push_back(&s);
        indexed_features.push_back(features.at(s.path).get());
      }
      retrieval = std::make_unique<PhotoRetrieval>(indexed_features, PhotoRetrievalOptions());
    }
    std::vector<Try> tries;
    for (Shot& s : shots) {
      if (s.localized) continue;
      Try t{&s, {}, ""};
      if (by_retrieval(s)) {
        t.by = "retrieval";
        for (const RetrievedPhoto& r : retrieval->Rank(*features.at(s.path))) {
          if (static_cast<int>(t.neighbours.size()) == cli.neighbour_max_photos) break;
          t.neighbours.push_back(indexed[static_cast<size_t>(r.index)]);
        }
      } else if (s.fix_xy) {
        t.by = "gps";
        t.neighbours = nearest_localized(*s.fix_xy, s.footprint_m + 3 * s.fix_sigma_m, &s);
      } else if (s.time_s) {
        t.by = "time";
        t.neighbours = nearest_in_time(*s.time_s, &s);
      } else {
        continue;  // gps-time, neither known (counted)
      }
      if (static_cast<int>(t.neighbours.size()) < min_neighbours) continue;
      std::vector<std::string> names;
      for (const Shot* n : t.neighbours) names.push_back(n->photo.name);
      std::sort(names.begin(), names.end());
      if (names == s.tried_with) continue;  // the same candidates as the last try
      tries.push_back(t);
    }
    if (tries.empty()) break;
    // Features of every photo this round needs, once.
    std::vector<std::string> need;
    for (const Try& t : tries) {
      need.push_back(t.shot->path);
      for (const Shot* n : t.neighbours) need.push_back(n->path);
    }
    ensure_features(need);
    std::atomic<int> registered{0};
    std::vector<char> now_localized(tries.size(), 0);
    std::vector<nlohmann::ordered_json> new_results(tries.size());
    ProgressReporter progress("registering from neighbours, round " + std::to_string(round + 1), tries.size(),
                              ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "images", "localized"});
    ParallelFor(tries.size(), n_threads, 1, [&](size_t begin, size_t end) {
      for (size_t i = begin; i < end; ++i) {
        Shot& s = *tries[i].shot;
        std::vector<LocalizedOverheadPhoto> localized;
        std::vector<std::string> names;
        for (const Shot* n : tries[i].neighbours) {
          LocalizedOverheadPhoto p = n->photo;
          p.features = features.at(n->path).get();
          localized.push_back(p);
          names.push_back(p.name);
        }
        std::sort(names.begin(), names.end());
        nlohmann::ordered_json j;
        bool ok = false;
        try {
          ImageGeoTags tags;
          std::optional<FlightLogMatch> log_match;
          const OverheadPrior prior = OverheadPriorOfFile(s.path, lm.ctx, &tags, &log_match);
          const ImageFeatures& f = *features.at(s.path);
          std::string camera_source;
          const Camera camera = CameraOfImage(s.path, f.width, f.height, tags, lm.ctx, &camera_source, 8);
          const NeighbourRegistration reg = RegisterFromLocalizedNeighbours(f, camera, prior, localized, cli.neighbours, surfaces);
          if (reg.result.localized) {
            // (its own measurement under the name localized_from gives it)
            j = registered_json(reg, NamedSources(reg, fs::path(s.path).filename().string()), s, camera, round + 1, {{"status", s.result.value("status", std::string())}, {"reason", s.result.value("reason", std::string())}});
            j["registered_from"]["candidates_by"] = tries[i].by;
            ok = true;
          } else {
            j = s.result;
            j["neighbour_registration"] = {{"reason", reg.result.reason}, {"points", reg.num_points}, {"round", round + 1}, {"neighbours", NeighboursJson(reg)}, {"tried_with", names},
                                           {"candidates_by", tries[i].by}};
            if (!reg.result.scores.empty()) j["neighbour_registration"]["scores"] = reg.result.scores;
            if (reg.result.has_pose) {  // for diagnosis, as a refused shape-matching pose is kept
              j["neighbour_registration"]["rejected_pose"] = {{"cam_from_map", CamFromMapJson(reg.result.cam_from_map)}};
            }
          }
        } catch (const InputError& e) {
          j = s.result;
          j["neighbour_registration"] = {{"reason", std::string("error: ") + e.what()}, {"tried_with", names}};
        }
        s.tried_with = names;
        new_results[i] = j;
        now_localized[i] = ok;
        if (ok) ++registered;
        progress.Add(1, ok ? 1 : 0);
      }
    });
    progress.Finish();
    for (size_t i = 0; i < tries.size(); ++i) {
      Shot& s = *tries[i].shot;
      store->Put({s.key, s.path, new_results[i]["status"].get<std::string>(), new_results[i].dump(2) + "\n"});
      s.result = nlohmann::json::parse(new_results[i].dump());
      if (now_localized[i]) {
        localized_from(s, s.result);  // its sources with it
      }
    }
    tried_total += static_cast<int>(tries.size());
    registered_total += registered;
    std::cout << "registered from neighbours, round " << round + 1 << ": " << tries.size() << " refused photos tried, " << registered << " localized\n";
    if (registered == 0) break;
  }
  std::cout << "registration from neighbours: " << tried_total << " tries, " << registered_total << " photos localized"
            << (refused_without_position ? ", " + std::to_string(refused_without_position) + " refused photos without GPS fix or capture time not tried" : "") << "\n";
}

int RunBatch(BatchOptions o) {
  if (o.image.out_dir.empty()) throw InputError("--out", "value", "", "batch needs a results file");
  // The archive: every image file of a directory (recursively) or the lines of a list file, sorted. Each image's
  // key in the results file is its path relative to the archive directory (or the list line as given).
  struct ArchiveImage {
    std::string key, path;
  };
  std::vector<ArchiveImage> images;
  size_t skipped_non_images = 0;
  if (fs::is_directory(o.input)) {
    for (const auto& e : fs::recursive_directory_iterator(o.input)) {
      if (!e.is_regular_file()) continue;
      if (HasImageExtension(e.path().string())) {
        images.push_back({fs::relative(e.path(), o.input).generic_string(), e.path().string()});
      } else {
        ++skipped_non_images;
      }
    }
  } else {
    std::ifstream in(o.input);
    if (!in) throw InputError(o.input, "file", "unreadable", "expected a directory of images or a list of image paths");
    for (std::string line; std::getline(in, line);) {
      line.erase(line.find_last_not_of(" \t\r") + 1);
      if (!line.empty() && line[0] != '#') images.push_back({line, line});
    }
  }
  std::sort(images.begin(), images.end(), [](const ArchiveImage& a, const ArchiveImage& b) { return a.key < b.key; });
  const size_t listed = images.size();
  images.erase(std::unique(images.begin(), images.end(), [](const ArchiveImage& a, const ArchiveImage& b) { return a.key == b.key; }), images.end());
  if (images.size() < listed) GEOLOC_LOG(kWarning) << o.input << ": " << listed - images.size() << " images listed twice: each is localized once";
  if (images.empty()) throw InputError(o.input, "images", "0", "no image file found");
  // Shard K/N: a deterministic split of the sorted archive, for several machines.
  if (!o.shard.empty()) {
    int k = 0, n = 0;
    char tail = 0;
    if (std::sscanf(o.shard.c_str(), "%d/%d%c", &k, &n, &tail) != 2 || n < 1 || k < 1 || k > n) {
      throw InputError("--shard", "value", o.shard, "expected K/N with 1 <= K <= N, e.g. 2/4");
    }
    std::vector<ArchiveImage> mine;
    for (size_t i = 0; i < images.size(); ++i) {
      if (static_cast<int>(i % static_cast<size_t>(n)) == k - 1) mine.push_back(images[i]);
    }
    images.swap(mine);
  }
  // The map's revision first (cheap: without keypoints), so that a refused resume costs no index build.
  const std::string revision = ReadMapPackage(o.image.map, MapReadOptions{false, true}).revision;
  const std::string options = OptionsJson(o.image).dump();
  ResultsStore store = ResultsStore::OpenForWriting(o.image.out_dir, revision, options);
  if (store.options_json() != options) {
    GEOLOC_LOG(kWarning) << o.image.out_dir << ": resuming with other options than the file was started with (" << store.options_json()
                         << " -> " << options << "); each result records its own options";
  }
  // Resume: results already stored (same map revision, checked on open) are kept.
  const std::set<std::string> done = store.Keys();
  std::vector<ArchiveImage> todo;
  for (const ArchiveImage& im : images) {
    if (!done.count(im.key)) todo.push_back(im);
  }
  const size_t done_before = images.size() - todo.size();
  const auto lm = LoadForLocalization(o.image);
  GEOLOC_LOG(kInfo) << images.size() << " images" << (o.shard.empty() ? "" : " in shard " + o.shard) << ": " << done_before
                    << " already done, " << todo.size() << " to localize" << (skipped_non_images ? ", " + std::to_string(skipped_non_images) + " non-image files skipped" : "");
  std::atomic<size_t> next{0}, localized{0};
  std::mutex summary_mutex;
  std::map<std::string, int> reasons;
  std::map<std::string, double> stage_seconds;  // summed over the images of this run
  const auto t_start = Clock::now();
  ProgressReporter::Options popt;
  popt.unit = "images";
  popt.share_label = "localized";
  ProgressReporter progress("localizing", todo.size(), popt);
  const auto work = [&] {
    for (size_t i; (i = next.fetch_add(1)) < todo.size();) {
      LocalizationResult r;
      const nlohmann::ordered_json j = LocalizeImageFile(todo[i].path, lm->ctx, &r);
      store.Put({todo[i].key, todo[i].path, j["status"].get<std::string>(), j.dump(2) + "\n"});
      if (r.localized) ++localized;
      {
        std::lock_guard<std::mutex> lock(summary_mutex);
        for (const auto& [stage, t] : r.seconds) stage_seconds[stage] += t;
        // Reasons of one kind are counted together (their details vary); an error keeps its whole message (file, field).
        ++reasons[r.status + (r.localized ? "" : ": " + (r.status == "error" ? r.reason : r.reason.substr(0, r.reason.find(':'))))];
        if (progress.mode() != ProgressReporter::Mode::kBar) GEOLOC_LOG(kDebug) << ResultLine(todo[i].path, r);
      }
      progress.Add(1, r.localized ? 1 : 0);
    }
  };
  const int n_threads = o.workers > 0 ? o.workers : std::max(1u, std::thread::hardware_concurrency());
  // Parallelism is over images: OpenCV's own threads inside each worker would only oversubscribe the cores.
  if (n_threads > 1) cv::setNumThreads(1);
  std::vector<std::thread> pool;
  for (int t = 1; t < n_threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  progress.Finish();
  std::cout << "batch: " << images.size() << " images, " << done_before << " done before, " << todo.size() << " localized now by "
            << n_threads << " workers: " << localized << " localized\n";
  if (o.image.gps_correlation_s > 0) RetryWithNeighbourGps(o, *lm, &store, n_threads);
  if (o.image.register_from_neighbours) RegisterFromNeighbours(o, *lm, &store, n_threads);
  for (const auto& [reason, n] : reasons) std::cout << "  " << n << " x " << reason << "\n";
  const double wall = std::chrono::duration<double>(Clock::now() - t_start).count();
  if (!todo.empty()) {
    std::cout << std::fixed << std::setprecision(2) << "timings: " << wall << " s wall, " << static_cast<double>(todo.size()) / wall
              << " images/s; mean per image:";
    for (const auto& [stage, t] : stage_seconds) std::cout << " " << stage << " " << std::setprecision(3) << t / static_cast<double>(todo.size()) << " s";
    std::cout << "\n" << std::defaultfloat;
  }
  std::cout << "results in " << o.image.out_dir << " (" << store.Count() << " images, map revision " << lm->map.revision.substr(0, 12) << ")\n";
  if (!o.ground_truth.empty()) {
    std::cout << "\nevaluation of " << o.image.out_dir << " against " << o.ground_truth << ":\n";
    RunEval({o.image.out_dir, o.ground_truth, o.image.map, "", o.plots});
  }
  return localized == todo.size() ? cli::kExitOk : cli::kExitPartial;
}

// ---- eval ----

int RunEval(const EvalOptions& o) {
  // Ground truth: a poses file, a COLMAP text model (its images.txt; e.g. a reference reconstruction), or Strecha's
  // gt_dense_cameras directory (<image>.camera files).
  std::vector<NamedPose> gt;
  if (!fs::is_directory(o.ground_truth)) {
    gt = ReadPosesFile(o.ground_truth);
  } else if (fs::exists(fs::path(o.ground_truth) / "images.txt")) {
    gt = ReadColmapImagesFile((fs::path(o.ground_truth) / "images.txt").string());
  } else {
    for (const StrechaCamera& c : ReadStrechaCameras(o.ground_truth)) gt.push_back({c.name, c.cam_from_world, 0});
  }
  std::map<std::string, Rigid3d> gt_by_stem;
  for (const NamedPose& p : gt) gt_by_stem[fs::path(p.name).stem().string()] = p.cam_from_world;
  // GT poses are in the frame the map was created from (--input-crs frame): the map's georeference undoes the
  // shift, when there was one.
  Sim3d map_from_gt;
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> walls;  // for the plan view
  std::vector<Eigen::Vector2d> priors;
  std::vector<Eigen::Vector3d> wall_top_samples;  // every 0.5 m along the level segments, at their level (overhead coverage)
  std::vector<double> wall_top_direction;         // per sample: its segment's direction in [0, pi), radians
  std::vector<Eigen::Vector3d> top_corners;  // the map's corners a nadir view sees (CornersSeenFromAbove)
  if (!o.map.empty()) {
    const MapPackage m = ReadMapPackage(o.map, MapReadOptions{false, true});
    for (const VerticalPlane& p : m.planes) walls.emplace_back(p.a, p.b);
    std::map<int, double> level_z;
    for (const HeightLevel& l : m.levels) level_z[l.id] = l.z_m;
    for (const LevelSegment& sg : m.segments) {
      if (!level_z.count(sg.level_id)) continue;
      const int n = std::max(1, static_cast<int>((sg.b - sg.a).norm() / 0.5));
      for (int i = 0; i < n; ++i) {
        const Eigen::Vector2d xy = sg.a + (sg.b - sg.a) * ((i + 0.5) / n);
        wall_top_samples.emplace_back(xy.x(), xy.y(), level_z[sg.level_id]);
        wall_top_direction.push_back(std::fmod(std::atan2(sg.b.y() - sg.a.y(), sg.b.x() - sg.a.x()) + 2 * M_PI, M_PI));
      }
    }
    for (const LevelCorner* c : CornersSeenFromAbove(m)) top_corners.push_back(c->point);
    for (const PriorImage& im : m.images) priors.push_back(im.cam_from_map.InverseTranslation().head<2>());
    if (m.georeference_quality.method == "input-crs") {
      map_from_gt = m.georeference.crs_from_map().Inverse();
    } else if (const auto s = MapFromScanFrame(m)) {
      map_from_gt = *s;  // a map built from laser scans: ground truth in the scans' frame
    }
  }
  // Results: a directory of geoloc-localize JSON files, or a COLMAP text model (images.txt), e.g. from the
  // peer runs of benchmarks/, restricted to --only when given.
  struct Entry {
    std::string stem, status, reason;
    std::optional<Rigid3d> cam_from_map;
    std::optional<Rigid3d> rejected_cam_from_map;  // a not-localized result's rejected pose (written for diagnosis)
    std::optional<Camera> overhead_camera;  // overhead results: their camera, for the map coverage at the true pose
    bool camera_unreadable = false;         // an overhead result whose camera field could not be read
    bool rejected_pose_unreadable = false;  // a not-localized result whose rejected_pose could not be read
    std::optional<double> sigma_position_max_m = std::nullopt;  // a localized result's reported position sigma along its worst axis
    std::string method = std::string();                          // the result's method ("overhead-neighbours", ...)
  };
  std::vector<Entry> entries;
  std::set<std::string> only;
  if (!o.only.empty()) {
    std::ifstream in(o.only);
    for (std::string line; std::getline(in, line);) {
      line.erase(line.find_last_not_of(" \t\r") + 1);
      if (!line.empty() && line[0] != '#') only.insert(fs::path(line).stem().string());
    }
  }
  if (fs::exists(fs::path(o.results) / "images.txt")) {
    std::set<std::string> seen;
    for (const NamedPose& p : ReadColmapImagesFile((fs::path(o.results) / "images.txt").string())) {
      Entry e{fs::path(p.name).stem().string(), "localized", "registered by COLMAP", p.cam_from_world, std::nullopt, std::nullopt};
      seen.insert(e.stem);
      entries.push_back(e);
    }
    for (const std::string& s : only) {
      if (!seen.count(s)) entries.push_back({s, "not_localized", "not registered by COLMAP", std::nullopt, std::nullopt, std::nullopt});
    }
  } else {
    for (const StoredResult& sr : ReadResults(o.results)) {
      const auto j = nlohmann::json::parse(sr.json, nullptr, false);
      if (j.is_discarded() || !j.contains("status") || !j.contains("image")) throw InputError(o.results + ": " + sr.key, "JSON", "unparsable", "expected a geoloc-localize result");
      Entry e{fs::path(j["image"].get<std::string>()).stem().string(), j["status"], j.value("reason", ""), std::nullopt, std::nullopt, std::nullopt};
      if (j.value("method", "").rfind("overhead", 0) == 0 && j.contains("camera") && j["camera"].is_object()) {
        try {
          Camera c;
          c.model_id = CameraModelFromName(j["camera"]["model"].get<std::string>());
          c.width = j["camera"]["width"].get<int>();
          c.height = j["camera"]["height"].get<int>();
          c.params = j["camera"]["params"].get<std::vector<double>>();
          c.Check(o.results + ": " + sr.key + " camera");
          e.overhead_camera = c;
        } catch (const std::exception&) {
          e.camera_unreadable = true;  // no coverage figure for this one; counted in the coverage line
        }
      }
      const auto pose_of = [&](const char* key) { return CamFromMapOfJson(j.at(key)); };
      e.method = j.value("method", "");
      if (e.status == "localized") {
        e.cam_from_map = pose_of("pose");
        if (j["pose"].contains("sigma_position_max_m") && j["pose"]["sigma_position_max_m"].is_number()) {
          e.sigma_position_max_m = j["pose"]["sigma_position_max_m"].get<double>();
        }
      } else if (j.contains("rejected_pose")) {
        try {
          e.rejected_cam_from_map = pose_of("rejected_pose");
        } catch (const std::exception&) {
          e.rejected_pose_unreadable = true;  // loses its diagnosis column; counted in the rejected-poses line
        }
      }
      entries.push_back(e);
    }
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.stem < b.stem; });
  std::vector<double> pos, rot;
  int localized = 0, total = 0, without_gt = 0;
  std::map<std::string, int> reasons;
  std::vector<double> horiz, vert, yaw_err;
  std::vector<PlanViewCamera> plan;
  std::vector<double> rejected_errors;  // position errors of the rejected poses of not-localized results, metres
  std::vector<double> error_in_sigmas;  // position error / reported sigma (worst axis) of the localized results
  std::map<std::string, std::vector<double>> error_in_sigmas_by_method;
  int rejected_unreadable = 0;
  // Overhead photos over ground the map does not cover cannot be localized and must not be: how much wall top the
  // true pose sees (>= 10 m in the image: "over mapped walls").
  int over_mapped = 0, over_mapped_localized = 0, unmapped = 0, unmapped_localized = 0, coverage_unknown = 0;
  // What a pose can rest on: the map corners in the true view (0, 1, 2-3, >= 4: a 6-DoF pose needs 2 with wall tops
  // in two directions, or 4), photos and localized photos per bin.
  std::array<int, 4> corner_bin_total{}, corner_bin_localized{};
  // A nadir view of wall tops in one direction only and no corner (a long wall, parallel walls) does not fix the
  // translation along them: only a prior can. "Constrained": a corner in view, or >= 5 m of wall top in each of two
  // directions >= 20 deg apart.
  int constrained = 0, constrained_localized = 0, one_direction = 0, one_direction_localized = 0;
  std::cout << "image              status           position error m   rotation error deg   horizontal m   height m   yaw deg\n";
  for (const Entry& e : entries) {
    if (!only.empty() && !only.count(e.stem)) continue;
    const auto it = gt_by_stem.find(e.stem);
    if (it == gt_by_stem.end()) {
      ++without_gt;
      continue;
    }
    ++total;
    const Rigid3d gt_cam_from_map(it->second.rotation * map_from_gt.rotation.conjugate(),
                                  it->second.translation - it->second.rotation * map_from_gt.rotation.conjugate() * map_from_gt.translation);
    plan.push_back({gt_cam_from_map.InverseTranslation().head<2>(), std::nullopt});
    coverage_unknown += e.camera_unreadable && !wall_top_samples.empty();
    std::string corners_note;  // overhead photos: the map corners in the true view, at the end of the image's line
    if (e.overhead_camera && !wall_top_samples.empty()) {
      int in_view = 0;
      std::vector<double> directions_in_view;
      for (size_t k = 0; k < wall_top_samples.size(); ++k) {
        const auto q = e.overhead_camera->Project(gt_cam_from_map * wall_top_samples[k]);
        const bool seen = q && q->x() >= 0 && q->y() >= 0 && q->x() < e.overhead_camera->width && q->y() < e.overhead_camera->height;
        in_view += seen;
        if (seen) directions_in_view.push_back(wall_top_direction[k]);
      }
      const bool mapped = in_view * 0.5 >= 10.0;
      (mapped ? over_mapped : unmapped) += 1;
      (mapped ? over_mapped_localized : unmapped_localized) += e.status == "localized";
      int corners_in_view = 0;
      for (const Eigen::Vector3d& x : top_corners) {
        const auto q = e.overhead_camera->Project(gt_cam_from_map * x);
        corners_in_view += q && q->x() >= 0 && q->y() >= 0 && q->x() < e.overhead_camera->width && q->y() < e.overhead_camera->height;
      }
      // Samples per degree of direction; the dominant direction has the most within 10 deg, and the samples >= 20 deg
      // from it are the second direction.
      std::array<int, 180> per_degree{};
      for (const double a : directions_in_view) ++per_degree[std::min(179, static_cast<int>(a * 180 / M_PI))];
      const auto within = [&](int centre, int lo, int hi) {  // samples lo..hi degrees (inclusive) from centre, both sides
        int n = 0;
        for (int d = 0; d < 180; ++d) {
          const int off = std::min(std::abs(d - centre), 180 - std::abs(d - centre));
          n += off >= lo && off <= hi ? per_degree[d] : 0;
        }
        return n;
      };
      int best = 0, dominant = 0;
      for (int d = 0; d < 180; ++d) {
        const int n = within(d, 0, 10);
        if (n > best) best = n, dominant = d;
      }
      const bool two_directions = best >= 10 && within(dominant, 20, 90) >= 10;
      if (mapped) {
        const bool c = corners_in_view > 0 || two_directions;
        (c ? constrained : one_direction) += 1;
        (c ? constrained_localized : one_direction_localized) += e.status == "localized";
      }
      corners_note = "   [" + std::to_string(corners_in_view) + " map corners in view" + (corners_in_view == 0 && !two_directions && mapped ? ", walls in one direction" : "") + "]";
      const int bin = corners_in_view >= 4 ? 3 : corners_in_view >= 2 ? 2 : corners_in_view;
      ++corner_bin_total[bin];
      corner_bin_localized[bin] += e.status == "localized";
    }
    if (e.status != "localized") {
      ++reasons[e.reason.substr(0, e.reason.find(':'))];
      rejected_unreadable += e.rejected_pose_unreadable;
      std::cout << std::left << std::setw(19) << e.stem << std::setw(17) << e.status << "-                  -";
      if (e.rejected_cam_from_map) {
        // The refused pose's error, for diagnosis: a right pose refused costs recall, a wrong one refused is the gate working.
        const double rpe = (e.rejected_cam_from_map->InverseTranslation() - gt_cam_from_map.InverseTranslation()).norm();
        rejected_errors.push_back(rpe);
        std::cout << "   (rejected pose " << std::fixed << std::setprecision(2) << rpe << " m off)";
      }
      std::cout << corners_note << "\n";
      continue;
    }
    ++localized;
    const Rigid3d& est = *e.cam_from_map;
    plan.back().estimate = est.InverseTranslation().head<2>();
    const double pe = (est.InverseTranslation() - gt_cam_from_map.InverseTranslation()).norm();
    const double re = RotationAngleBetween(est.rotation, gt_cam_from_map.rotation) * 180 / 3.14159265358979323846;
    pos.push_back(pe);
    rot.push_back(re);
    if (e.sigma_position_max_m && *e.sigma_position_max_m > 0) {
      error_in_sigmas.push_back(pe / *e.sigma_position_max_m);
      error_in_sigmas_by_method[e.method].push_back(pe / *e.sigma_position_max_m);
    }
    const Eigen::Vector3d dc = est.InverseTranslation() - gt_cam_from_map.InverseTranslation();
    // Yaw: the turn about the map's vertical of map_from_cam(estimate) * map_from_cam(truth)^-1.
    const Eigen::Matrix3d d = (est.rotation.conjugate() * gt_cam_from_map.rotation).toRotationMatrix();
    const double ye = std::abs(std::atan2(d(1, 0), d(0, 0))) * 180 / 3.14159265358979323846;
    horiz.push_back(dc.head<2>().norm());
    vert.push_back(std::abs(dc.z()));
    yaw_err.push_back(ye);
    std::cout << std::left << std::setw(19) << e.stem << std::setw(17) << e.status << std::right << std::fixed << std::setprecision(4)
              << std::setw(10) << pe << std::setw(20) << re << std::setw(15) << horiz.back() << std::setw(11) << vert.back() << std::setw(10) << ye << corners_note << "\n";
  }
  const auto stat = [](std::vector<double> v, double q) {
    if (v.empty()) return std::nan("");
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
  };
  const auto recall = [&](double pm, double rd) {
    int n = 0;
    for (size_t i = 0; i < pos.size(); ++i) n += pos[i] <= pm && rot[i] <= rd;
    return total ? 100.0 * n / total : 0.0;
  };
  std::cout << std::setprecision(1) << "\nlocalized " << localized << "/" << total << " ("
            << (total ? 100.0 * localized / total : 0.0) << " %)";
  if (without_gt) std::cout << "; " << without_gt << " results without ground truth ignored";
  std::cout << "\n";
  if (over_mapped + unmapped + coverage_unknown > 0) {
    std::cout << "  over mapped walls (>= 10 m of wall top in view at the true pose): " << over_mapped_localized << "/" << over_mapped << " localized"
              << " (" << (over_mapped ? 100.0 * over_mapped_localized / over_mapped : 0.0) << " %); " << unmapped
              << " see no mapped wall (" << unmapped_localized << " of them localized)";
    if (coverage_unknown > 0) std::cout << "; " << coverage_unknown << " without a readable camera in their result (not counted)";
    std::cout << "\n";
    if (!top_corners.empty()) {
      static const char* const kBins[] = {"0", "1", "2-3", ">= 4"};
      std::cout << "  by map corners in view at the true pose:";
      for (int b = 0; b < 4; ++b) {
        std::cout << (b ? ";" : "") << " " << kBins[b] << ": " << corner_bin_localized[b] << "/" << corner_bin_total[b];
      }
      std::cout << " localized\n";
      std::cout << "  by what the true view fixes: a corner or wall tops in two directions " << constrained_localized << "/" << constrained << " localized ("
                << (constrained ? 100.0 * constrained_localized / constrained : 0.0) << " %); wall tops in one direction, no corner (the translation along "
                << "them rests on the priors) " << one_direction_localized << "/" << one_direction << "\n";
    }
  }
  for (const auto& [reason, n] : reasons) std::cout << "  not localized: " << n << " x " << reason << "\n";
  if (!rejected_errors.empty() || rejected_unreadable > 0) {
    const auto near = std::count_if(rejected_errors.begin(), rejected_errors.end(), [](double x) { return x <= 0.5; });
    std::cout << "  rejected poses: " << rejected_errors.size() << ", of them " << near << " within 0.5 m of the truth (refused though right), "
              << rejected_errors.size() - static_cast<size_t>(near) << " farther (refused and wrong)";
    if (rejected_unreadable > 0) std::cout << "; " << rejected_unreadable << " unreadable (not counted)";
    std::cout << "\n";
  }
  const auto mean = [](const std::vector<double>& v) {
    double sum = 0;
    for (const double x : v) sum += x;
    return v.empty() ? std::nan("") : sum / static_cast<double>(v.size());
  };
  std::cout << std::setprecision(4) << "position error m: median " << stat(pos, 0.5) << ", mean " << mean(pos) << ", 90 % " << stat(pos, 0.9)
            << ", max " << stat(pos, 1.0) << "\nrotation error deg: median " << stat(rot, 0.5) << ", mean " << mean(rot) << ", 90 % " << stat(rot, 0.9)
            << ", max " << stat(rot, 1.0) << "\nhorizontal error m: median " << stat(horiz, 0.5) << ", 90 % " << stat(horiz, 0.9)
            << "; height error m: median " << stat(vert, 0.5) << "; yaw error deg: median " << stat(yaw_err, 0.5) << ", 90 % " << stat(yaw_err, 0.9)
            << "\n" << std::setprecision(1) << "recall (0.25 m, 2 deg) " << recall(0.25, 2)
            << " %, (0.5 m, 5 deg) " << recall(0.5, 5) << " %, (5 m, 10 deg) " << recall(5, 10) << " %\n";
  if (!error_in_sigmas.empty()) {
    // How honest the reported covariance is: the position error in units of the reported sigma along its worst axis
    // (a calibrated 3D Gaussian: median about 1.5 or less, beyond 3 rarely).
    const auto beyond = std::count_if(error_in_sigmas.begin(), error_in_sigmas.end(), [](double x) { return x > 3; });
    std::cout << "position error / reported sigma (worst axis): median " << stat(error_in_sigmas, 0.5) << ", 90 % " << stat(error_in_sigmas, 0.9)
              << "; beyond 3 sigmas " << beyond << " of " << error_in_sigmas.size() << "\n";
    if (error_in_sigmas_by_method.size() > 1) {  // the shape matcher's poses and the registered ones apart
      for (auto& [method, v] : error_in_sigmas_by_method) {
        std::cout << "  " << (method.empty() ? "(no method)" : method) << ": median " << stat(v, 0.5) << ", 90 % " << stat(v, 0.9) << "; beyond 3 sigmas "
                  << std::count_if(v.begin(), v.end(), [](double x) { return x > 3; }) << " of " << v.size() << "\n";
      }
    }
  }
  if (!o.plots.empty()) {
    const std::string label = fs::path(o.results).filename().string();
    WriteErrorCdfPlot((fs::path(o.plots) / "error_cdf").string(), {{label, pos, total}}, {{label, rot, total}});
    WritePlanViewPlot((fs::path(o.plots) / "plan_view").string(), walls, priors, plan);
    std::cout << "plots: " << (fs::path(o.plots) / "error_cdf").string() << ".png/.svg, " << (fs::path(o.plots) / "plan_view").string()
              << ".png/.svg" << (o.map.empty() ? " (no --map: no walls drawn)" : walls.empty() ? " (the map has no walls)" : "") << "\n";
  }
  return cli::kExitOk;
}

// The options of the ground (street) mode, shared by `image` and `batch`.
void AddGroundOptions(CLI::App* c, ImageCliOptions& o) {
  auto& l = o.loc;
  c->add_option("--method", l.method, "default (global index, LO-RANSAC PnP, Ceres refinement) or kim2015 (the seed 001 pipeline)")
      ->check(CLI::IsMember({"default", "kim2015"}))->capture_default_str();
  c->add_flag("--estimate-focal", l.estimate_focal, "Unknown focal length: search it (1/4x-4x the camera's or EXIF's; 1.0 x the long image "
                                                   "side when neither gives one) by PnP over a focal grid; the result carries the estimate");
  c->add_option("--equalization", l.features.equalization, "Contrast normalization before SIFT: none, global or clahe (kim2015: global unless given)")->capture_default_str();
  c->add_option("--max-features", l.features.max_features, "SIFT keypoints of the query, strongest first")->capture_default_str();
  c->add_option("--first-octave", l.features.first_octave, "SIFT first octave of the query: 0 starts at its native resolution, -1 doubles the image "
                "first (finer keypoints, about 3x the time; KITTI on one core: 0.42 instead of 0.13 s per query, median error 0.6 instead of 1.2 cm)")
      ->check(CLI::IsMember({-1, 0}))->capture_default_str();
  c->add_option("--ratio", l.ratio, "Ratio test against the nearest descriptor of another 3D point")->capture_default_str();
  c->add_option("--references", l.num_references, "Best-voted prior images whose matches enter PnP")->capture_default_str();
  c->add_option("--ransac-threshold", l.ransac_threshold_px, "PnP inlier threshold, px")->capture_default_str();
  c->add_option("--min-inliers", l.min_inliers, "Fewest PnP inliers for a localized status")->capture_default_str();
  c->add_option("--max-position-sigma", l.max_position_sigma_m, "Largest position sigma of the pose covariance along its worst axis, "
                                                                "metres, for a localized status (0: no limit)")->capture_default_str();
  c->add_option("--index-trees", l.index.num_trees, "Randomized kd-trees of the descriptor index")->capture_default_str();
  c->add_option("--index-checks", l.index.checks, "Leaves visited per descriptor search")->capture_default_str();
  c->add_option("--mutual-trees", l.mutual_trees, "Randomized kd-trees over the query's descriptors for the query-side check of each match")->capture_default_str();
  c->add_option("--mutual-checks", l.mutual_checks, "Leaves visited per search of that check (0 = exact brute-force search)")->capture_default_str();
  c->add_option("--gps-radius", o.gps_radius_m, "With EXIF GPS (and a georeferenced map): ignore prior images and poses farther than this, metres (0 = ignore GPS)")->capture_default_str();
}

// The options of the overhead (drone) mode, shared by `image` and `batch`.
void AddOverheadOptions(CLI::App* c, ImageCliOptions& o) {
  c->add_option("--mode", o.mode, "ground: street-level photos against the map's prior images; overhead: nadir drone photos "
                                  "against the map's wall-top segments and corners (shape matching, seed 000)")
      ->check(CLI::IsMember({"ground", "overhead"}))->capture_default_str();
  auto& v = o.overhead;
  c->add_option("--strategy", v.strategy, "overhead: multi-level (each height level at its own scale) or single-scale (one scale for all, Zhang et al. 2014)")
      ->check(CLI::IsMember({"multi-level", "single-scale"}))->capture_default_str();
  c->add_option("--altitude", o.altitude_m, "overhead: camera height in the map frame, metres (overrides XMP RelativeAltitude and GPS)");
  c->add_option("--takeoff-z", o.takeoff_z_m, "overhead: map z of the take-off point that XMP RelativeAltitude refers to, metres "
                                             "(default: the map's ground, from the wall bottoms, with a warning)");
  c->add_option("--flight-log", o.flight_log, "overhead: drone flight log (AirData CSV in feet or metres, or geoloc's CSV; docs/formats/flight-log.md): "
                "photos lacking EXIF GPS, XMP RelativeAltitude or gimbal tags get them from the log at their EXIF capture time (their own tags win)")
      ->check(CLI::ExistingFile);
  c->add_option("--photo-utc-offset", o.photo_utc_offset_h, "overhead, --flight-log: the camera clock minus UTC, hours (e.g. 2 for CEST; "
                "default: each photo's EXIF OffsetTimeOriginal, an error when it has none)");
  c->add_option("--flight-log-clock-sigma", o.log_match.clock_sigma_s, "overhead, --flight-log: 1-sigma error of the camera clock against the log's, "
                "seconds (with the capture time's resolution it widens the position, height and yaw priors by speed x time)")->capture_default_str();
  c->add_option("--flight-log-gps-sigma", o.log_match.gps_sigma_m, "overhead, --flight-log: 1-sigma horizontal error of the log's GPS fixes, metres")->capture_default_str();
  c->add_flag("--flight-log-photo-events", o.log_match.use_photo_events, "overhead, --flight-log: take each capture instant from the log's photo "
              "event (AirData isPhoto) when exactly one lies inside the photo's DateTimeOriginal second: a sample interval instead of a second "
              "(the event's lag behind the shutter is the log's)");
  c->add_option("--flight-log-max-gap", o.log_match.max_gap_s, "overhead, --flight-log: longest gap between log samples to interpolate across, seconds")->capture_default_str();
  c->add_option("--altitude-sigma", o.prior.altitude_sigma_m, "overhead: 1-sigma error of the altitude, metres (the search spans 3 sigma)")->capture_default_str();
  c->add_option("--yaw-sigma", o.prior.yaw_sigma_deg, "overhead: 1-sigma error of the gimbal yaw, degrees")->capture_default_str();
  cli::AddFalseFlag(c, "--no-gps", &o.prior.use_gps, "overhead: ignore the EXIF GPS position (search the whole map, or --search-radius)");
  cli::AddFalseFlag(c, "--no-attitude", &o.prior.use_attitude, "overhead: ignore the XMP gimbal attitude (assume nadir, search every yaw)");
  c->add_option("--search-radius", v.search_radius_m, "overhead, without GPS: half-size of the search window around the map centre, metres (0 = the whole map)")->capture_default_str();
  c->add_option("--working-size", v.working_size_px, "overhead: long side of the chamfer-matching image, px")->capture_default_str();
  c->add_option("--min-template", v.min_template_px, "overhead: a chamfer placement with less map line in view than this times the working long "
                "side is padded with the truncation cost for the rest (a pose seeing one wall top cannot outscore one seeing the roof)")->capture_default_str();
  c->add_option("--min-template-alt", v.min_template_alt_px, "overhead: the chamfer minima under this longer padding (same units) are verified "
                "too, those farther than --hypothesis-distance from the others (0 = off)")->capture_default_str();
  c->add_option("--detail-size", v.detail_size_px, "overhead: long side at which line segments are detected, px")->capture_default_str();
  cli::AddFalseFlag(c, "--no-colour-edges", &v.colour_edges, "overhead: detect line segments on the luminance only (default: also on the "
                                                         "Lab chroma channels, for roofs as bright as the ground around them)");
  c->add_option("--map-sigma", v.map_sigma_m, "overhead: the map's own accuracy (wall tops, corners), metres: the reported covariance adds it to "
                "every image residual at its depth (0 = image residuals only)")
      ->check(CLI::Range(0.0, 10.0))
      ->capture_default_str();
  c->add_option("--extend-segments", v.extend_segments_px, "overhead: grow each detected line segment along its line, up to this far at either end, while the image gradient keeps its edge (px at the detail size; 0 = off)")
      ->check(CLI::Range(0.0, 1000.0))
      ->capture_default_str();
  c->add_option("--chroma-gain", v.chroma_gain, "overhead: contrast stretch of the Lab chroma channels about 128 before their line detection (1 = none)")
      ->capture_default_str();
  cli::AddFalseFlag(c, "--no-wall-top-heights", &v.wall_top_heights, "overhead: refine with wall tops and corners at their levels' heights (default: "
                                                                 "at each wall's own top from its outline when that is more than 0.15 m from its level)");
  cli::AddFalseFlag(c, "--no-search-wall-top-heights", &v.search_wall_top_heights, "overhead: place the chamfer search's templates at their levels' "
              "heights, one scale per level as seed 000 has it (default: each wall top at its own top's scale, as the refinement)");
  cli::AddFalseFlag(c, "--no-facades", &v.facades, "overhead: refine with the wall tops only (default: also the feet of the walls, the vertical "
                                               "building edges and their foot corners where a facade faces the camera, as low views show them)");
  c->add_option("--prior-gate", v.prior_gate_probability, "overhead: a refined camera outside this chi-square quantile of the GPS and altitude "
                                                        "priors (their sigmas) is not localized; 0 turns the gate off")->capture_default_str();
  cli::AddFalseFlag(c, "--no-gps-few-corners-without-facades", &v.no_gps_few_corners_need_facades, "overhead, without GPS: localize on 2-3 corners with "
              "no facades in view too (default: at least 400 px of facades in view explained by the photo's edges, or 4 corners: look-alike roofs)");
  c->add_option("--few-corner-prior-gate", v.few_corner_prior_gate_probability, "overhead: the same for a pose on no corner or one (decided by its facades "
                "or the GPS fix, resting on the priors most): a tighter quantile; 0: --prior-gate")->capture_default_str();
  c->add_option("--single-corner-facade-share", v.single_corner_facade_share, "overhead: with a GPS position, one corner and wall tops in two directions localize "
                "a photo when at least this share of the facade lines in view (>= 400 px) is explained by its edges; 0: never (4 corners, or 2 and two directions)")
      ->capture_default_str();
  c->add_option("--tilt-sigma", v.tilt_sigma_deg, "overhead: 1-sigma error of the gimbal's tilt (pitch, roll), degrees: the weight of its gravity in the "
                "6-DoF adjustment (a stabilized gimbal: 0.1-0.3)")->capture_default_str();
  c->add_option("--gps-decides-max-sigmas", v.gps_decides_max_sigmas, "overhead: with a GPS position, no corner or one and wall tops in two "
                "directions localize a photo when the pose is at most this many GPS sigmas from the fix, those sigmas are at most 8 m (look-alike "
                "corners inside roofs lie 8-17 m off) and the facades in view, if any, confirm it (--single-corner-facade-share); 0: never")->capture_default_str();
  c->add_option("--gps-decides-max-tilt-sigmas", v.gps_decides_max_tilt_sigmas, "overhead: ... and when gravity in the refined camera is at most this "
                "many --tilt-sigma from the gimbal's (a look-alike near the fix fits its lines by tilting the camera); the same for one corner "
                "confirmed by its facades (--single-corner-facade-share); 0: no tilt check")->capture_default_str();
  c->add_option("--few-corners-max-tilt-sigmas", v.few_corners_max_tilt_sigmas, "overhead: any pose on fewer than --min-corners corners is refused "
                "when gravity in the refined camera is more than this many --tilt-sigma from the gimbal's (the lines tilt it: \"inconsistent with "
                "the gimbal\"); 0: no check")->capture_default_str();
  c->add_option("--max-rms-few-corners-m", v.max_rms_few_corners_m, "overhead: the RMS gates of poses on few corners (1 px, or "
                "--max-rms-facades-confirm) are never below this many metres of the map at the corners' depth (the wall tops' accuracy; 0: px only)")
      ->capture_default_str();
  c->add_option("--max-rms-facades-confirm", v.max_rms_facades_confirm_px, "overhead: a pose on fewer than --min-corners corners ends at most 1 px RMS "
                "(detail px), or at most this when its facades in view are explained as well as --single-corner-facade-share asks")->capture_default_str();
  c->add_option("--min-facade-share", v.min_facade_share, "overhead: a pose on fewer than --min-corners corners whose facade lines in view "
                "(>= 400 px) are explained less than this is unverified")->capture_default_str();
  c->add_option("--corner-inlier-m", v.corner_inlier_m, "overhead: a corner agrees within 3 px (detail size) or within this many metres of the map "
                "at its depth, whichever is more (the map corners' accuracy; 0: 3 px only)")->capture_default_str();
  c->add_option("--corner-end", v.corner_end_px, "overhead: an image corner must lie this close to an end of both its segments, px at the detail size")
      ->capture_default_str();
  c->add_flag("--altitude-restart", v.altitude_restart, "overhead: a chamfer minimum that refines onto fewer than --min-corners corners is refined "
              "again from the altitude's height, both verified, the one on more corners standing where they are one pose (default: off; on the "
              "benchmarks it fixed one pose and added two 0.5 m off, docs/benchmarks.md)");
  c->add_option("--overhead-max-position-sigma", v.max_position_sigma_m, "overhead: largest RMS position sigma per axis of a localized pose, metres "
                "(above it: \"poorly constrained\"; 0: no limit)")->capture_default_str();
  c->add_option("--focal-sigma", o.focal_sigma, "overhead: the camera's focal length known to this relative 1-sigma (0.02: 2 %): adjusted with "
                "that prior in the final bundle adjustment, the pose's covariance its marginal over the focal (scores focal_factor, focal_sigma_rel; "
                "the result's camera holds the estimate); 0: exact, unless --refine-focal (default: exact for a --camera file, 0.02 for intrinsics "
                "from the EXIF 35 mm equivalent focal length)")
      ->check(CLI::Range(0.0, 0.49));
  c->add_flag("--refine-focal", v.refine_focal, "overhead: also adjust the focal length in the final bundle adjustment (from the camera file's or "
              "EXIF's; for a focal a few per cent off: the chamfer search needs it close, its scale is focal / height; the result's camera and score "
              "focal_factor carry the estimate; default: the focal is fixed; ground mode: --estimate-focal)");
  cli::AddFalseFlag(c, "--no-prior-refused-rivals", &v.rivals_refused_by_priors, "overhead: let the sensors decide a pose on fewer than --min-corners corners "
              "even where a pose elsewhere fits the photo better and only the prior gate refused it (default: neither is reported, \"ambiguous\")");
  cli::AddFalseFlag(c, "--no-jackknife-covariance", &v.jackknife_covariance, "overhead: report the covariance of the adjustment's model alone (default: the "
              "centre's covariance widened to the delete-one jackknife's, the pose re-solved without each corner and each map line, where that is larger: "
              "one wrong correspondence that the rest fit shows in it; score jackknife_position_sigma_m)");
  cli::AddFalseFlag(c, "--no-facade-shift-retry", &v.facade_shift_retry, "overhead: refine each chamfer minimum once (default: a refused pose whose "
              "facades in view, >= 400 px at the detail size, the photo leaves unexplained is refined again from where each seen wall's foot goes to "
              "its top's edge: a low view's wall top can settle on its own facade's foot, a parallel edge a few px away)");
  cli::AddFalseFlag(c, "--no-fitted-line-corners", &v.fitted_line_corners, "overhead: seek an image corner only where two of its walls' image segments "
              "meet (default: also where the lines fitted to all of each wall's segments meet, a segment of each ending there)");
  c->add_option("--verify-hypotheses", v.verify_hypotheses, "overhead: distinct chamfer minima (within 50 % or 1.5 working px of the best cost) refined in 6-DoF and "
                                                           "verified; the verified one is kept, two verified: ambiguous")->capture_default_str();
  c->add_option("--hypothesis-distance", v.ambiguity_distance_m, "overhead: chamfer minima closer than this are one hypothesis, metres (the "
                "candidates verified are this far apart at least)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  c->add_option("--outrank-corner-ratio", v.outrank_corner_ratio, "overhead: of two verified poses far apart, one on --min-corners corners or more and "
                "this many times the other's (which has fewer) stands instead of an ambiguity (0: any two are ambiguous)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  c->add_option("--outrank-prior-chi2", v.outrank_prior_chi2, "overhead: ... and of two verified poses far apart that the sensors tell apart (the "
                "chi-square of GPS, altitude and gimbal tilt lower by this: 9.21 = odds of 100 to 1), the one they favour (0: ambiguous)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  c->add_option("--verify-hypotheses-no-gps", v.verify_hypotheses_no_gps, "overhead: the same without a GPS position (a search over the whole map or "
                "--search-radius)")->capture_default_str();
  c->add_option("--refine-candidates", v.refine_candidates, "overhead: coarse chamfer minima per yaw hypothesis refined by local descent")->capture_default_str();
  c->add_option("--max-chamfer", v.max_chamfer_px, "overhead: best mean directional chamfer distance above this means no match, working px")->capture_default_str();
  c->add_option("--debug-dir", v.debug_dir, "overhead: write drawings of the chamfer match and the corners here (PNG; one image at a time)");
  c->add_option("--min-corners", v.min_corners, "overhead: fewest inlier corner correspondences for a localized status")->capture_default_str();
  c->add_option("--spread-points-per-wall", v.spread_points_per_wall, "overhead: in the spread of the wall-top directions (2 corners need it >= 0.2, "
                "min/max eigenvalue of the direction tensor of the inlier line points) each wall top counts at most this many of its points "
                "(0: all; the short wall between two corners is a direction too)")->capture_default_str();
}

}  // namespace

void AddImageCommand(CLI::App& app) {
  auto o = std::make_shared<ImageCliOptions>();
  CLI::App* c = app.add_subcommand("image", "Localize street-level images against a map's prior images, or (--mode overhead) nadir "
                                            "drone images against its facade outlines (6-DoF pose, Earth position when the map is "
                                            "georeferenced); JSON per image");
  c->add_option("--map", o->map, "Map package: with prior images and keypoints (geoloc-map add-images) for ground images; with levels, segments and corners (geoloc-map build) for overhead")->required()->check(CLI::ExistingFile);
  c->add_option("--image", o->images, "Query image file(s)")->required();
  c->add_option("--camera", o->camera, "COLMAP cameras.txt with the query camera (default: from EXIF, with a warning)")->check(CLI::ExistingFile);
  c->add_option("--camera-id", o->camera_id, "Camera of --camera when it holds several");
  c->add_option("--out-dir", o->out_dir, "Write <image stem>.json per image here (default: print the JSON of a single image)");
  AddGroundOptions(c, *o);
  AddOverheadOptions(c, *o);
  cli::SetRun(c, [o] { return RunImage(*o); });
}

void AddBatchCommand(CLI::App& app) {
  auto o = std::make_shared<BatchOptions>();
  CLI::App* c = app.add_subcommand("batch", "Localize an archive of images with N workers sharing one map index; each result is stored "
                                            "in one SQLite results file as it finishes (one durable transaction); a rerun resumes where "
                                            "it stopped");
  c->add_option("--map", o->image.map, "Map package with prior images and keypoints")->required()->check(CLI::ExistingFile);
  c->add_option("--images", o->input, "Directory of images (searched recursively) or a file listing image paths")->required()->check(CLI::ExistingPath);
  c->add_option("--out", o->image.out_dir, "Results file (one SQLite file, docs/formats/results.md; created, or resumed when it holds results "
                                           "of the same map revision)")->required();
  c->add_option("--camera", o->image.camera, "COLMAP cameras.txt with the camera (default: from EXIF, with a warning)")->check(CLI::ExistingFile);
  c->add_option("--camera-id", o->image.camera_id, "Camera of --camera when it holds several");
  c->add_option("--workers", o->workers, "Parallel workers (0 = all cores)")->capture_default_str();
  c->add_option("--shard", o->shard, "K/N: only the K-th of N deterministic parts of the sorted archive (several machines)");
  c->add_option("--ground-truth", o->ground_truth, "Poses file: print the error statistics of the whole results file at the end (as eval --map M)")->check(CLI::ExistingFile);
  c->add_option("--plots", o->plots, "With --ground-truth: the plots of eval --plots into this directory");
  AddGroundOptions(c, o->image);
  AddOverheadOptions(c, o->image);
  c->add_option("--gps-correlation-time", o->image.gps_correlation_s, "overhead: the drone GPS error is a slowly varying bias of this correlation "
                "time, seconds (first-order Gauss-Markov): after the pass over the archive, each photo refused with a GPS prior is localized "
                "once more with its fix corrected by the error its nearest localized photo in time measured (within 3 correlation times; "
                "rho = exp(-dt / tau), sigma x sqrt(1 - rho^2)); 0: off, every fix on its own")->capture_default_str();
  c->add_flag("--register-from-neighbours", o->image.register_from_neighbours, "overhead: after the pass over the archive, register each refused photo "
              "from the localized photos that overlap it (SIFT matches, points triangulated from 2 or more of them, PnP, the sensor priors' gate; "
              "method overhead-neighbours); first every pose the shape matcher accepted on fewer than --min-corners corners is "
              "registered from its neighbours too, and replaced (or refused) where the two disagree by 3 sigmas and 1 m");
  c->add_option("--neighbour-min-inliers", o->image.neighbours.min_inliers, "With --register-from-neighbours: PnP inliers a registered pose needs")->capture_default_str();
  c->add_option("--neighbour-max-photos", o->image.neighbour_max_photos, "With --register-from-neighbours: localized photos tried per refused photo, "
                "the nearest to its GPS fix (within its footprint diagonal + 3 GPS sigmas), the best retrieved or the nearest in capture time "
                "(--neighbour-candidates)")->capture_default_str();
  c->add_option("--neighbour-candidates", o->image.neighbour_candidates, "With --register-from-neighbours: where a refused photo's candidates "
                "come from: auto = around its GPS fix, and without a fix the localized photos sharing the most SIFT descriptors with it "
                "(retrieval: its 1500 largest-scale keypoints vote for the photos holding a descriptor within 0.7 x the distance of their 8th nearest); gps-time = without a fix, the nearest in capture "
                "time (photos with neither are not tried); retrieval = by retrieval for every photo")->capture_default_str();
  c->add_option("--neighbour-rounds", o->image.neighbour_rounds, "With --register-from-neighbours: rounds at most (photos registered in one are "
                "neighbours in the next; the pass stops at a round that registers none)")->capture_default_str();
  c->add_option("--neighbour-map-surfaces", o->image.neighbour_map_surfaces, "With --register-from-neighbours: a keypoint seen in one localized "
                "photo ends on the map's surfaces (that photo's ray down to the first height level whose closed footprints hold it, "
                "else the ground plane fitted to the walls' feet) where the triangulated points cannot register the photo (too few, or "
                "refused by a gate), so that one overlapping localized photo can do (not in the cross-check); false: triangulated "
                "points only (2 or more localized photos)")->capture_default_str();
  c->add_option("--neighbour-tilt-sigmas", o->image.neighbours.max_tilt_sigmas, "With --register-from-neighbours: a registered pose's gravity "
                "at most this many sigmas from the gimbal's (sigma: --tilt-sigma and the pose's own tilt sigma combined; 0: not checked)")->capture_default_str();
  cli::SetRun(c, [o] { return RunBatch(*o); });
}

void AddEvalCommand(CLI::App& app) {
  auto o = std::make_shared<EvalOptions>();
  CLI::App* c = app.add_subcommand("eval", "Compare localization results (JSON directory) with ground-truth poses: per-image errors, "
                                           "medians, recall at (0.25 m, 2 deg), (0.5 m, 5 deg), (5 m, 10 deg)");
  c->add_option("--results", o->results, "Results file (geoloc-localize batch --out), a directory of result JSON files (image --out-dir), or a COLMAP text "
                                  "model directory (images.txt)")->required()->check(CLI::ExistingPath);
  c->add_option("--ground-truth", o->ground_truth, "Poses file (docs/formats/poses.md), COLMAP text model directory (images.txt) or Strecha gt_dense_cameras directory (*.camera), in the frame the map was created "
                                            "from (the scans' frame for a scan-built map)")->required()->check(CLI::ExistingPath);
  c->add_option("--map", o->map, "The map: its georeference says how that frame relates to the map frame (default: the same)")->check(CLI::ExistingFile);
  c->add_option("--only", o->only, "Evaluate only these images (one name per line); with a COLMAP model, the ones missing count as not localized")->check(CLI::ExistingFile);
  c->add_option("--plots", o->plots, "Directory for the plots: error_cdf and plan_view (walls from --map), each as PNG and SVG");
  cli::SetRun(c, [o] { return RunEval(*o); });
}

}  // namespace geoloc::tools
