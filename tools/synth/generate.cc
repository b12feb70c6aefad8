#include "tools/synth/generate.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <unistd.h>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/progress.h"
#include "formats/core/version.h"
#include "formats/flight_log/flight_log.h"
#include "formats/geodesy/georeference.h"
#include "formats/geometry/angles.h"
#include "formats/image/exif.h"
#include "formats/pointcloud/las.h"
#include "formats/pointcloud/ply.h"
#include "formats/text/csv.h"
#include "tools/synth/rng.h"

namespace geoloc::synth {
namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

nlohmann::ordered_json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
nlohmann::ordered_json Vec(const Eigen::Vector2d& v) { return {v.x(), v.y()}; }

nlohmann::ordered_json PoseJson(const Rigid3d& cam_from_world) {
  const Eigen::Vector4d q = QuaternionToWxyz(cam_from_world.rotation);
  return {{"qvec_wxyz", {q[0], q[1], q[2], q[3]}}, {"tvec", Vec(cam_from_world.translation)},
          {"centre_in_map", Vec(cam_from_world.InverseTranslation())}};
}

nlohmann::ordered_json CameraJson(const Camera& c) {
  return {{"model", CameraModelName(c.model_id)}, {"width", c.width}, {"height", c.height}, {"params", c.params}};
}

// Writes a JPEG with metadata atomically: encode, tag the temporary file with Exiv2, then rename.
void WriteTaggedJpeg(const std::string& path, const cv::Mat& image, const ImageGeoTags& tags) {
  std::vector<uchar> bytes;
  if (!cv::imencode(".jpg", image, bytes, {cv::IMWRITE_JPEG_QUALITY, 92})) {
    throw InternalError("OpenCV could not encode " + path);
  }
  const std::string temp = path + ".tmp-" + std::to_string(::getpid());
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) throw InputError(path, "output file", temp, "cannot create");
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    if (!out) throw InputError(path, "output file", temp, "write failed (disk full?)");
  }
  try {
    WriteImageGeoTags(temp, tags);
  } catch (...) {
    std::remove(temp.c_str());
    throw;
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    std::remove(temp.c_str());
    throw InputError(path, "output file", path, "cannot rename the temporary file onto it");
  }
}

// GPS position with horizontal/vertical noise (metres, ENU at the true position).
Geodetic NoisyPosition(const Geodetic& truth, double sigma_h, double sigma_v, Rng* rng) {
  const LocalEnu enu(truth);
  return enu.GeodeticFromEnu(Eigen::Vector3d(rng->Normal(0, sigma_h), rng->Normal(0, sigma_h), rng->Normal(0, sigma_v)));
}

// EXIF tags of a camera's GPS fix: the true position with noise, the accuracy it was drawn with, the image size.
ImageGeoTags GpsTags(const Geodetic& truth, double sigma_h, double sigma_v, const Camera& camera, const std::string& model, Rng* rng) {
  ImageGeoTags tags;
  const Geodetic gps = NoisyPosition(truth, sigma_h, sigma_v, rng);
  tags.gps_lat_deg = gps.lat_deg;
  tags.gps_lon_deg = gps.lon_deg;
  tags.gps_altitude_m = gps.h_m;
  tags.gps_horizontal_error_m = sigma_h;
  tags.make = "geoloc-synth";
  tags.model = model;
  tags.width_px = camera.width;
  tags.height_px = camera.height;
  return tags;
}

// The drone's take-off, 2026-06-01 10:00:00 UTC (seconds since 1970).
constexpr double kFlightStartUtcS = 1780308000.0;

// A flight log in AirData's CSV layout (metres), sampled at 10 Hz from the take-off to 5 s after the last way point:
// straight legs between the way points, along which the reported GPS fix, barometric height and gimbal angles
// go linearly from one way point's to the next's (at a photo's instant the log says what its tags say).
// datetime(utc) is whole seconds (truncated), time(millisecond) counts from the take-off; isPhoto marks the
// sample at or just after each photo's instant.
// A way point of the drone's flight (take-off, a photo's position or its hover's ends) with what the sensors
// report there.
struct WayPoint {
  double time_utc_s = 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // true, map frame
  Geodetic reported;                                 // GPS fix (lat, lon) as reported
  double reported_height_m = 0;                      // barometric height above take-off as reported
  double gimbal_heading_deg = 0, gimbal_pitch_deg = -90, gimbal_roll_deg = 0;
};

void WriteAirDataFlightLog(const std::string& path, const std::vector<WayPoint>& flight, const std::vector<double>& photo_times) {
  std::ostringstream out;
  WriteCsvRow(out, {"time(millisecond)", "datetime(utc)", "latitude", "longitude", "height_above_takeoff(meters)", "speed(m/s)", "isPhoto",
                    "gimbal_heading(degrees)", "gimbal_pitch(degrees)", "gimbal_roll(degrees)"});
  const double t0 = flight.front().time_utc_s, t_end = flight.back().time_utc_s + 5.0;
  size_t leg = 1, next_photo = 0;
  const auto num = [](double v, int precision) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.*f", precision, v);
    return std::string(buf);
  };
  for (long long k = 0; t0 + 0.1 * static_cast<double>(k) <= t_end + 1e-9; ++k) {
    const double t = t0 + 0.1 * static_cast<double>(k);
    while (leg + 1 < flight.size() && flight[leg].time_utc_s < t) ++leg;
    const WayPoint& a = flight[leg - 1];
    const WayPoint& b = flight[std::min(leg, flight.size() - 1)];
    const double span = b.time_utc_s - a.time_utc_s;
    const double u = span > 0 ? std::clamp((t - a.time_utc_s) / span, 0.0, 1.0) : 1.0;
    const auto lerp = [u](double x, double y) { return x + u * (y - x); };
    const double heading = WrapDeg360(a.gimbal_heading_deg + u * WrapDeg180(b.gimbal_heading_deg - a.gimbal_heading_deg));
    const bool moving = span > 0 && t < b.time_utc_s;
    const double speed = moving ? (b.centre - a.centre).norm() / span : 0.0;
    // isPhoto: the first sample at or after a photo's instant (photo_times increase).
    bool photo = false;
    for (; next_photo < photo_times.size() && photo_times[next_photo] <= t; ++next_photo) photo = true;
    const std::string utc = FormatUtcTime(std::floor(t + 1e-9));
    WriteCsvRow(out, {std::to_string(100 * k), utc.substr(0, 10) + " " + utc.substr(11, 8),
                      num(lerp(a.reported.lat_deg, b.reported.lat_deg), 9), num(lerp(a.reported.lon_deg, b.reported.lon_deg), 9),
                      num(lerp(a.reported_height_m, b.reported_height_m), 3), num(speed, 2), photo ? "1" : "0", num(heading, 3),
                      num(lerp(a.gimbal_pitch_deg, b.gimbal_pitch_deg), 3), num(lerp(a.gimbal_roll_deg, b.gimbal_roll_deg), 3)});
  }
  WriteFileAtomically(path, out.str());
}

Rigid3d CamFromWorld(const Eigen::Matrix3d& world_from_cam_r, const Eigen::Vector3d& centre) {
  const Eigen::Matrix3d r = world_from_cam_r.transpose();
  return Rigid3d(r, -(r * centre));
}

}  // namespace

bool SceneOptions::Check() const {
  campus.Check();
  scanner.Check();
  render.Check();
  CheckGeodetic(origin, "scene origin");
  if (drone.num_images < 0 || street.num_priors < 0 || street.num_queries < 0) throw InputError("scene options", "image counts", "negative", "expected >= 0");
  if (street.views_per_spot < 1) throw InputError("scene options", "views_per_spot", std::to_string(street.views_per_spot), "expected >= 1");
  if (!(street.view_step_m >= 0 && street.view_step_m < 50)) throw InputError("scene options", "view_step_m", FormatValue(street.view_step_m), "expected 0-50 m");
  if (!(drone.min_altitude_m > 0 && drone.min_altitude_m <= drone.max_altitude_m)) throw InputError("scene options", "drone altitude range", FormatValue(drone.min_altitude_m) + "-" + FormatValue(drone.max_altitude_m), "expected 0 < min <= max metres");
  if (!(drone.max_tilt_deg >= 0 && drone.max_tilt_deg <= 30)) throw InputError("scene options", "drone max_tilt_deg", FormatValue(drone.max_tilt_deg), "expected 0-30 deg");
  if (!(drone.subsec_digits >= 0 && drone.subsec_digits <= 3)) throw InputError("scene options", "drone subsec_digits", std::to_string(drone.subsec_digits), "expected 0-3");
  if (!(drone.gps_correlation_s >= 0)) throw InputError("scene options", "drone gps_correlation_s", FormatValue(drone.gps_correlation_s), "expected >= 0 s");
  if (!(drone.hover_s >= 0 && drone.hover_s <= 60)) throw InputError("scene options", "drone hover_s", FormatValue(drone.hover_s), "expected 0-60 s");
  if (!(drone.survey_forward_overlap >= 0 && drone.survey_forward_overlap < 0.95)) throw InputError("scene options", "drone survey_forward_overlap", FormatValue(drone.survey_forward_overlap), "expected 0 (no survey) to 0.95");
  if (!(drone.survey_side_overlap >= 0 && drone.survey_side_overlap < 0.95)) throw InputError("scene options", "drone survey_side_overlap", FormatValue(drone.survey_side_overlap), "expected 0-0.95");
  if (!(drone.speed_mps > 0 && drone.speed_mps <= 30)) throw InputError("scene options", "drone speed_mps", FormatValue(drone.speed_mps), "expected 0-30 m/s");
  if (!(std::abs(drone.utc_offset_h) <= 14)) throw InputError("scene options", "drone utc_offset_h", FormatValue(drone.utc_offset_h), "expected -14 to 14 hours");
  if (!(drone.tilt_sigma_deg >= 0 && drone.tilt_sigma_deg <= 5)) throw InputError("scene options", "drone tilt_sigma_deg", FormatValue(drone.tilt_sigma_deg), "expected 0-5 deg");
  if (drone.width_px < 16 || drone.height_px < 16 || street.width_px < 16 || street.height_px < 16) throw InputError("scene options", "image size", "", "expected at least 16 x 16 pixels");
  if (!(drone.focal_length_mm > 0 && drone.sensor_width_mm > 0 && street.focal_px > 0)) throw InputError("scene options", "focal length", "", "expected > 0");
  if (!(street.min_distance_m > 1 && street.min_distance_m < street.max_distance_m)) throw InputError("scene options", "street distance range", "", "expected 1 < min < max metres");
  if (num_control_points < 0) throw InputError("scene options", "num_control_points", std::to_string(num_control_points), "expected >= 0");
  return true;
}

std::string SceneSummary::BriefReport() const {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(2);
  out << num_buildings << " buildings, " << num_walls << " walls, " << num_roofs << " roofs, " << num_levels
      << " height levels, " << num_corners << " corners; " << num_scan_points << " scan points (" << roof_points
      << " on roofs); " << num_drone_images << " drone, " << num_street_priors << " prior and " << num_street_queries
      << " query street images. Time: geometry " << seconds_geometry << " s, scans " << seconds_scans
      << " s, drone " << seconds_drone << " s, street " << seconds_street << " s, total " << seconds_total << " s";
  return out.str();
}

SceneSummary GenerateScene(const SceneOptions& o, const std::string& out_dir) {
  o.Check();
  const auto t_start = Clock::now();
  SceneSummary sum;
  namespace fs = std::filesystem;
  for (const char* sub : {"", "scans", "drone", "street"}) fs::create_directories(fs::path(out_dir) / sub);

  // 1. Geometry and georeference.
  auto t = Clock::now();
  SceneGeometry scene_storage;
  Crs crs;
  Sim3d crs_from_map;
  Geodetic enu_origin = o.origin;
  double map_yaw = 0;
  if (!o.cityjson.empty()) {
    CityJsonScene imported = ImportCityJson(o.cityjson, o.cityjson_options);
    GEOLOC_LOG(kInfo) << o.cityjson << ": " << imported.BriefReport();
    crs = imported.crs;
    crs_from_map = Sim3d(1.0, Eigen::Quaterniond::Identity(), imported.crs_from_map_translation);
    const Eigen::Vector3d g = CrsTransformer(crs, Crs::Geodetic()).Transform(imported.crs_from_map_translation);
    enu_origin = Geodetic{g.x(), g.y(), g.z()};
    scene_storage = std::move(imported.geometry);
  } else {
    scene_storage = GenerateCampus(o.campus, o.seed);
    Rng geo_rng(o.seed, "georeference");
    map_yaw = std::isnan(o.map_yaw_deg) ? geo_rng.Uniform(-180, 180) : o.map_yaw_deg;
    crs = o.crs.empty() ? Crs::Utm(StandardUtmZone(o.origin.lat_deg, o.origin.lon_deg), o.origin.lat_deg >= 0)
                        : Crs::Parse(o.crs, "--crs");
    const Eigen::Vector3d origin_in_crs =
        CrsTransformer(Crs::Geodetic(), crs).Transform(Eigen::Vector3d(o.origin.lat_deg, o.origin.lon_deg, o.origin.h_m));
    crs_from_map = Sim3d(1.0, Eigen::Quaterniond(Eigen::AngleAxisd(DegToRad(map_yaw), Eigen::Vector3d::UnitZ())),
                         origin_in_crs);
  }
  const SceneGeometry& scene = scene_storage;
  const MeshRaycaster raycaster(scene.mesh);
  const Georeference georef(crs, crs_from_map, enu_origin);
  sum.seconds_geometry = Since(t);
  double max_roof = -1e9;
  for (const RoofTruth& r : scene.roofs) max_roof = std::max(max_roof, r.z_ridge);

  nlohmann::ordered_json gt;
  gt["format"] = "geoloc-synthetic-scene";
  gt["version"] = "1.1";
  gt["generator"] = std::string("geoloc-synth ") + kVersionString;
  gt["seed"] = o.seed;
  gt["source"] = scene.source;
  gt["georeference"] = {{"crs", crs.ToString()},
                        {"crs_name", crs.Name()},
                        {"crs_from_map", {{"scale", 1.0},
                                          {"qvec_wxyz", {QuaternionToWxyz(crs_from_map.rotation)[0], QuaternionToWxyz(crs_from_map.rotation)[1],
                                                         QuaternionToWxyz(crs_from_map.rotation)[2], QuaternionToWxyz(crs_from_map.rotation)[3]}},
                                          {"tvec", Vec(crs_from_map.translation)}}},
                        {"map_yaw_deg", map_yaw},
                        {"enu_origin", {{"lat_deg", enu_origin.lat_deg}, {"lon_deg", enu_origin.lon_deg}, {"h_m", enu_origin.h_m}}}};
  gt["ground_plane"] = {{"z_equals", "a*x + b*y + c"}, {"a", scene.ground_plane[0]}, {"b", scene.ground_plane[1]}, {"c", scene.ground_plane[2]}};
  nlohmann::ordered_json walls = nlohmann::ordered_json::array();
  for (const WallTruth& w : scene.walls) {
    walls.push_back({{"id", w.id}, {"building", w.building}, {"part", w.part}, {"a", Vec(w.a)}, {"b", Vec(w.b)},
                     {"z_bottom_a", w.z_bottom_a}, {"z_bottom_b", w.z_bottom_b}, {"z_top", w.z_top},
                     {"normal", Vec(w.normal)}, {"offset", w.offset}});
  }
  gt["walls"] = walls;
  nlohmann::ordered_json roofs = nlohmann::ordered_json::array();
  for (const RoofTruth& r : scene.roofs) {
    nlohmann::ordered_json outline = nlohmann::ordered_json::array();
    for (const Eigen::Vector2d& p : r.outline) outline.push_back(Vec(p));
    roofs.push_back({{"id", r.id}, {"building", r.building}, {"part", r.part}, {"outline", outline},
                     {"z_eave", r.z_eave}, {"z_ridge", r.z_ridge}, {"pitched", r.pitched}});
  }
  gt["roofs"] = roofs;
  nlohmann::ordered_json levels = nlohmann::ordered_json::array();
  for (const HeightLevel& l : scene.levels) levels.push_back({{"z", l.z}, {"num_walls", l.num_walls}, {"wall_area_m2", l.wall_area}});
  gt["height_levels"] = levels;
  nlohmann::ordered_json corners = nlohmann::ordered_json::array();
  for (const CornerTruth& c : scene.corners) corners.push_back({{"point", Vec(c.point)}, {"building", c.building}});
  gt["corners"] = corners;

  // 2. Laser scans.
  t = Clock::now();
  std::vector<Eigen::Vector3d> stations;
  if (o.stations.empty()) {
    stations = ChooseStations(scene, o.scanner, o.seed);
  } else {
    for (size_t i = 0; i < o.stations.size(); ++i) {
      const Eigen::Vector2d& xy = o.stations[i];
      if (!xy.allFinite() || scene.InsideBuilding(xy, 0.5)) {
        throw InputError("--station", "station " + std::to_string(i + 1), FormatValue(xy.x()) + "," + FormatValue(xy.y()),
                         "a station must stand on the ground, at least 0.5 m from every building");
      }
      stations.emplace_back(xy.x(), xy.y(), scene.GroundZ(xy.x(), xy.y()) + o.scanner.height_m);
    }
  }
  nlohmann::ordered_json stations_json = nlohmann::ordered_json::array();
  {
    ProgressReporter progress("scanning", stations.size(), ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "stations", ""});
    for (size_t i = 0; i < stations.size(); ++i) {
      const ScanStation st = SimulateScan(raycaster, scene, static_cast<int>(i), stations[i], o.scanner, o.seed);
      LasPoints las;
      las.xyz.reserve(st.points.size());
      for (const ScanPoint& p : st.points) {
        las.xyz.push_back(p.position);
        las.intensity.push_back(p.intensity);
        las.classification.push_back(p.kind == SurfaceKind::kGround ? 2 : 6);  // ASPRS: 2 ground, 6 building
        las.user_data.push_back(static_cast<std::uint8_t>(p.kind));          // 0 ground, 1 wall, 2 roof
        las.point_source_id.push_back(static_cast<std::uint16_t>(i));
        if (p.kind == SurfaceKind::kRoof) ++sum.roof_points;
      }
      char name[64];
      std::snprintf(name, sizeof(name), "scans/station_%03zu.las", i);
      LasWriteOptions lo;
      lo.offset = Eigen::Vector3d::Zero();
      lo.generating_software = std::string("geoloc-synth ") + kVersionString;
      lo.wkt = "LOCAL_CS[\"geoloc synthetic map frame (georeference in scene.json)\",LOCAL_DATUM[\"geoloc map\",0],"
               "UNIT[\"metre\",1],AXIS[\"X\",OTHER],AXIS[\"Y\",OTHER]]";
      lo.file_source_id = static_cast<std::uint16_t>(i);
      WriteLas((fs::path(out_dir) / name).string(), las, lo);
      if (o.write_ply) {
        std::string ply_name = name;
        ply_name.replace(ply_name.size() - 4, 4, ".ply");
        WritePly((fs::path(out_dir) / ply_name).string(), las, "geoloc synthetic scan, map frame (georeference in scene.json)");
      }
      sum.num_scan_points += st.points.size();
      stations_json.push_back({{"id", st.id}, {"file", name}, {"position", Vec(st.position)}, {"points", st.points.size()},
                               {"rays", st.rays}, {"misses", st.misses}, {"dropouts", st.dropouts}});
      progress.Add();
    }
  }
  gt["scanner"] = {{"range_noise_m", o.scanner.range_noise_m}, {"horizontal_step_deg", o.scanner.horizontal_step_deg},
                   {"vertical_step_deg", o.scanner.vertical_step_deg}, {"max_range_m", o.scanner.max_range_m},
                   {"las_user_data", "0 ground, 1 wall, 2 roof"}, {"stations", stations_json}};
  sum.seconds_scans = Since(t);

  // 3. Nadir drone images.
  t = Clock::now();
  Camera drone_cam = Camera::Create(o.drone.k1 != 0 ? CameraModelId::kSimpleRadial : CameraModelId::kSimplePinhole,
                                    o.drone.focal_length_mm / o.drone.sensor_width_mm * o.drone.width_px,
                                    o.drone.width_px, o.drone.height_px);
  if (o.drone.k1 != 0) drone_cam.params[3] = o.drone.k1;
  const double ground0 = scene.GroundZ(0, 0);
  const double min_alt = std::max(o.drone.min_altitude_m, max_roof - ground0 + 10.0);
  if (o.drone.num_images > 0 && min_alt > o.drone.max_altitude_m) {
    throw InputError("scene options", "drone max_altitude_m", FormatValue(o.drone.max_altitude_m),
                     "the highest roof is at " + FormatValue(max_roof - ground0) + " m: fly at least 10 m above it");
  }
  nlohmann::ordered_json images = nlohmann::ordered_json::array();
  Rng drone_rng(o.seed, "drone");
  // The flight through the photo positions: its way points (take-off, then each photo) with what the sensors
  // report there; the flight log interpolates between them.
  std::vector<WayPoint> flight;
  std::vector<double> photo_times;  // UTC seconds
  Rng gps_rng(o.seed, "gps-gauss-markov");
  Eigen::Vector2d gps_error = Eigen::Vector2d::Zero();  // east, north, metres (gps_correlation_s > 0)
  {
    WayPoint takeoff;
    takeoff.time_utc_s = kFlightStartUtcS;
    takeoff.centre = Eigen::Vector3d(0, 0, ground0);
    takeoff.reported = georef.GeodeticFromMap(takeoff.centre);
    flight.push_back(takeoff);
  }
  {
    ProgressReporter progress("drone images", static_cast<std::uint64_t>(o.drone.num_images), ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "images", ""});
    // A survey: the photo positions and headings of its strips over the roofs' bounding box (see DroneOptions).
    std::vector<Eigen::Vector3d> survey;  // x, y, heading (degrees)
    const double survey_alt = 0.5 * (min_alt + o.drone.max_altitude_m);
    if (o.drone.survey_forward_overlap > 0) {
      Eigen::Vector2d lo(1e18, 1e18), hi(-1e18, -1e18);
      for (const RoofTruth& roof : scene.roofs) {
        for (const Eigen::Vector2d& c : roof.outline) lo = lo.cwiseMin(c), hi = hi.cwiseMax(c);
      }
      // Strips along map y (heading 0 or 180: north or south), the image's long side (width) across them (east).
      const double across = survey_alt * drone_cam.width / drone_cam.MeanFocalLength();
      const double along = survey_alt * drone_cam.height / drone_cam.MeanFocalLength();
      const double step_across = (1 - o.drone.survey_side_overlap) * across, step_along = (1 - o.drone.survey_forward_overlap) * along;
      const int strips = std::max(1, static_cast<int>(std::ceil((hi.x() - lo.x()) / step_across)) + 1);
      const int per_strip = std::max(1, static_cast<int>(std::ceil((hi.y() - lo.y()) / step_along)) + 1);
      for (int k = 0; k < strips && static_cast<int>(survey.size()) < o.drone.num_images; ++k) {
        for (int m = 0; m < per_strip && static_cast<int>(survey.size()) < o.drone.num_images; ++m) {
          const bool north = k % 2 == 0;
          const double y = north ? lo.y() + m * step_along : lo.y() + (per_strip - 1 - m) * step_along;
          survey.emplace_back(lo.x() + k * step_across, y, north ? 0.0 : 180.0);
        }
      }
    }
    const int num_photos = o.drone.survey_forward_overlap > 0 ? static_cast<int>(survey.size()) : o.drone.num_images;
    for (int i = 0; i < num_photos; ++i) {
      double alt = survey_alt, heading = 0;
      Eigen::Vector2d xy;
      if (o.drone.survey_forward_overlap > 0) {
        xy = survey[static_cast<size_t>(i)].head<2>();
        heading = survey[static_cast<size_t>(i)].z();
      } else {
        // Above a random roof, offset by up to a quarter of the ground footprint of the image, so that every image
        // sees buildings even where they are sparse.
        alt = drone_rng.Uniform(min_alt, o.drone.max_altitude_m);
        const RoofTruth& roof = scene.roofs[static_cast<size_t>(drone_rng.UniformInt(0, static_cast<int>(scene.roofs.size()) - 1))];
        Eigen::Vector2d roof_centre = Eigen::Vector2d::Zero();
        for (const Eigen::Vector2d& c : roof.outline) roof_centre += c;
        roof_centre /= static_cast<double>(roof.outline.size());
        const double reach = 0.25 * alt * drone_cam.height / drone_cam.MeanFocalLength();
        xy = roof_centre + Eigen::Vector2d(drone_rng.Uniform(-reach, reach), drone_rng.Uniform(-reach, reach));
        heading = drone_rng.Uniform(0, 360);
      }
      const double tilt = drone_rng.Uniform(0, o.drone.max_tilt_deg), tilt_dir = drone_rng.Uniform(0, 2 * kPi);
      const Eigen::Matrix3d nadir = EnuFromCamRotation({heading, -90, 0});  // map axes as east/north/up
      const Eigen::Matrix3d world_from_cam =
          Eigen::AngleAxisd(DegToRad(tilt), Eigen::Vector3d(std::cos(tilt_dir), std::sin(tilt_dir), 0)).toRotationMatrix() * nadir;
      const Eigen::Vector3d centre(xy.x(), xy.y(), ground0 + alt);
      const Rigid3d cam_from_world = CamFromWorld(world_from_cam, centre);
      const cv::Mat img = RenderImage(raycaster, scene, drone_cam, cam_from_world, o.render, Rng::Mix(o.seed, "drone-noise-" + std::to_string(i)));
      const CameraGeoPose geo = georef.GeoPoseFromCamFromMap(cam_from_world);
      ImageGeoTags tags = GpsTags(geo.position, o.drone.gps_sigma_m, 1.5 * o.drone.gps_sigma_m, drone_cam, "synthetic nadir camera", &drone_rng);
      tags.relative_altitude_m = alt + drone_rng.Normal(0, o.drone.altitude_sigma_m);
      tags.absolute_altitude_m = *tags.gps_altitude_m;
      tags.gimbal_yaw_deg = WrapDeg180(geo.hpr.heading_deg + drone_rng.Normal(0, o.drone.yaw_sigma_deg));
      tags.gimbal_pitch_deg = geo.hpr.pitch_deg;
      tags.gimbal_roll_deg = geo.hpr.roll_deg;
      if (o.drone.tilt_sigma_deg > 0) {
        // The gimbal's gravity off by a small turn about a horizontal axis (both components ~ N(0, sigma)), from a
        // generator of its own: the photos, poses and other tags are those of the scene without the error. Its pitch
        // and roll from the turned attitude (near nadir they are not independent of the heading: the reported yaw
        // keeps its own error above).
        Rng tilt_rng(o.seed, "gimbal-tilt-" + std::to_string(i));
        const Eigen::Vector3d turn(DegToRad(tilt_rng.Normal(0, o.drone.tilt_sigma_deg)), DegToRad(tilt_rng.Normal(0, o.drone.tilt_sigma_deg)), 0);
        const Eigen::Matrix3d reported = Eigen::AngleAxisd(turn.norm(), turn.norm() > 0 ? Eigen::Vector3d(turn.normalized()) : Eigen::Vector3d::UnitX()).toRotationMatrix() * world_from_cam;
        const CameraGeoPose reported_geo = georef.GeoPoseFromCamFromMap(CamFromWorld(reported, centre));
        tags.gimbal_yaw_deg = WrapDeg180(*tags.gimbal_yaw_deg + reported_geo.hpr.heading_deg - geo.hpr.heading_deg);
        tags.gimbal_pitch_deg = reported_geo.hpr.pitch_deg;
        tags.gimbal_roll_deg = reported_geo.hpr.roll_deg;
      }
      tags.flight_yaw_deg = tags.gimbal_yaw_deg;
      tags.flight_pitch_deg = 0.0;
      tags.flight_roll_deg = 0.0;
      tags.focal_length_mm = o.drone.focal_length_mm;
      tags.focal_length_35mm = o.drone.focal_length_mm * 36.0 / o.drone.sensor_width_mm;
      WayPoint w;
      w.centre = centre;
      // Arrives, hovers hover_s and shoots in the middle of it (hover 0: flies through the photo position).
      w.time_utc_s = flight.back().time_utc_s + (centre - flight.back().centre).norm() / o.drone.speed_mps;
      const double arrive_s = w.time_utc_s;
      w.time_utc_s += 0.5 * o.drone.hover_s;
      if (o.drone.gps_correlation_s > 0) {
        // The GPS error as a first-order Gauss-Markov process over the flight (a slowly varying bias, as single-
        // frequency receivers have): e_k = rho e_(k-1) + sqrt(1 - rho^2) n_k, rho = exp(-dt / tau), each axis
        // N(0, sigma) at every instant. From a generator of its own: the photos and other tags stay the scene's.
        const double rho = photo_times.empty() ? 0.0 : std::exp(-(w.time_utc_s - photo_times.back()) / o.drone.gps_correlation_s);
        const double innovation = o.drone.gps_sigma_m * std::sqrt(1 - rho * rho);
        gps_error = rho * gps_error + Eigen::Vector2d(gps_rng.Normal(0, innovation), gps_rng.Normal(0, innovation));
        const Geodetic fix = LocalEnu(geo.position).GeodeticFromEnu(Eigen::Vector3d(gps_error.x(), gps_error.y(), 0));
        tags.gps_lat_deg = fix.lat_deg;
        tags.gps_lon_deg = fix.lon_deg;
      }
      w.reported = Geodetic{*tags.gps_lat_deg, *tags.gps_lon_deg, *tags.gps_altitude_m};
      w.reported_height_m = *tags.relative_altitude_m;
      w.gimbal_heading_deg = WrapDeg360(*tags.gimbal_yaw_deg);
      w.gimbal_pitch_deg = *tags.gimbal_pitch_deg;
      w.gimbal_roll_deg = *tags.gimbal_roll_deg;
      if (flight.size() == 1) {  // the take-off's gimbal as the first photo's
        flight[0].gimbal_heading_deg = w.gimbal_heading_deg;
        flight[0].gimbal_pitch_deg = w.gimbal_pitch_deg;
        flight[0].gimbal_roll_deg = w.gimbal_roll_deg;
      }
      if (o.drone.hover_s > 0) {
        WayPoint arrive = w;
        arrive.time_utc_s = arrive_s;
        WayPoint leave = arrive;
        leave.time_utc_s = arrive_s + o.drone.hover_s;
        flight.push_back(arrive);
        flight.push_back(leave);
      } else {
        flight.push_back(w);
      }
      photo_times.push_back(w.time_utc_s);
      // The capture time in the camera's local clock, truncated to SubSecTimeOriginal's digits.
      const double local_s = w.time_utc_s + o.drone.utc_offset_h * 3600.0;
      const std::string local = FormatUtcTime(std::floor(local_s));  // "YYYY-MM-DDTHH:MM:SS.000Z"
      tags.datetime_original = local.substr(0, 4) + ":" + local.substr(5, 2) + ":" + local.substr(8, 2) + " " + local.substr(11, 8);
      if (o.drone.subsec_digits > 0) {
        const double scale = std::pow(10.0, o.drone.subsec_digits);
        char subsec[32];
        std::snprintf(subsec, sizeof(subsec), "%0*d", std::clamp(o.drone.subsec_digits, 1, 3),
                      std::min(static_cast<int>(scale) - 1, static_cast<int>(std::floor((local_s - std::floor(local_s)) * scale))));
        tags.subsec_time_original = subsec;
      }
      const ImageGeoTags reported = tags;
      if (!o.drone.position_tags) {
        tags.gps_lat_deg.reset();
        tags.gps_lon_deg.reset();
        tags.gps_altitude_m.reset();
        tags.gps_horizontal_error_m.reset();
        tags.relative_altitude_m.reset();
        tags.absolute_altitude_m.reset();
        tags.gimbal_yaw_deg.reset();
        tags.gimbal_pitch_deg.reset();
        tags.gimbal_roll_deg.reset();
        tags.flight_yaw_deg.reset();
        tags.flight_pitch_deg.reset();
        tags.flight_roll_deg.reset();
      }
      char name[64];
      std::snprintf(name, sizeof(name), "drone/drone_%03d.jpg", i);
      WriteTaggedJpeg((fs::path(out_dir) / name).string(), img, tags);
      images.push_back({{"file", name}, {"kind", "drone"}, {"camera", "drone"}, {"cam_from_map", PoseJson(cam_from_world)},
                        {"altitude_above_takeoff_m", alt}, {"tilt_deg", tilt},
                        {"geodetic", {{"lat_deg", geo.position.lat_deg}, {"lon_deg", geo.position.lon_deg}, {"h_m", geo.position.h_m}}},
                        {"heading_pitch_roll_deg", {geo.hpr.heading_deg, geo.hpr.pitch_deg, geo.hpr.roll_deg}},
                        {"capture_time_utc", FormatUtcTime(w.time_utc_s)},
                        {"exif", {{"gps_lat_deg", *reported.gps_lat_deg}, {"gps_lon_deg", *reported.gps_lon_deg}, {"gps_h_m", *reported.gps_altitude_m},
                                  {"relative_altitude_m", *reported.relative_altitude_m}, {"gimbal_yaw_deg", *reported.gimbal_yaw_deg},
                                  {"datetime_original", *tags.datetime_original}, {"subsec_time_original", tags.subsec_time_original.value_or("")},
                                  {"position_tags_written", o.drone.position_tags}}}});
      ++sum.num_drone_images;
      progress.Add();
    }
  }
  if (o.drone.flight_log && o.drone.num_images > 0) {
    WriteAirDataFlightLog((fs::path(out_dir) / "flight_log.csv").string(), flight, photo_times);
  }
  sum.seconds_drone = Since(t);

  // 4. Street-level images: priors looking at facades, and queries near them.
  t = Clock::now();
  const Camera street_cam = Camera::Create(CameraModelId::kPinhole, o.street.focal_px, o.street.width_px, o.street.height_px);
  Rng street_rng(o.seed, "street");
  struct StreetPose {
    Eigen::Vector3d centre;
    HeadingPitchRoll hpr;  // relative to the map axes
  };
  auto valid_position = [&](const Eigen::Vector3d& c) { return !scene.InsideBuilding(c.head<2>(), 1.5); };
  auto sample_prior = [&]() -> StreetPose {
    for (int tries = 0; tries < 10000; ++tries) {
      const WallTruth& w = scene.walls[static_cast<size_t>(street_rng.UniformInt(0, static_cast<int>(scene.walls.size()) - 1))];
      // Ground-level facades (real terrain: within 3 m of the fitted ground plane).
      if (w.Length() < 6 || std::abs(w.z_bottom_a - scene.GroundZ(w.a.x(), w.a.y())) > 3.0) continue;
      const Eigen::Vector2d target = w.a + street_rng.Uniform(0.2, 0.8) * (w.b - w.a);
      const double dist = street_rng.Uniform(o.street.min_distance_m, o.street.max_distance_m);
      const double side = street_rng.Uniform(-0.5, 0.5);
      const Eigen::Vector2d dir_along = (w.b - w.a).normalized();
      const Eigen::Vector2d xy = target + dist * w.normal + side * dist * dir_along;
      const Eigen::Vector3d c(xy.x(), xy.y(), scene.GroundZ(xy.x(), xy.y()) + o.street.camera_height_m);
      if (!valid_position(c)) continue;
      const Eigen::Vector3d target3(target.x(), target.y(), c.z() + 3.0);
      const Eigen::Vector3d to_target = (target3 - c).normalized();
      const auto hit = raycaster.Intersect(c, to_target);
      if (!hit || scene.triangle_surface[hit->triangle] != w.id) continue;  // the facade must be visible
      StreetPose p;
      p.centre = c;
      p.hpr.heading_deg = WrapDeg360(RadToDeg(std::atan2(to_target.x(), to_target.y())) + street_rng.Normal(0, 8));
      p.hpr.pitch_deg = street_rng.Uniform(2, 12);
      p.hpr.roll_deg = street_rng.Normal(0, 1);
      return p;
    }
    throw InputError("street images", "facades", "", "no free position in front of a ground-level facade was found");
  };
  // Priors come in short sideways runs of views_per_spot images, view_step_m apart, as a surveyor walking along a
  // facade takes them: neighbouring priors overlap, so a map can check each prior's 3D points in another view.
  std::vector<StreetPose> priors;
  while (static_cast<int>(priors.size()) < o.street.num_priors) {
    const StreetPose spot = sample_prior();
    const double h = DegToRad(spot.hpr.heading_deg);
    const Eigen::Vector3d side(std::cos(h), -std::sin(h), 0);  // to the right of the viewing direction (map axes)
    const int n = std::min(o.street.views_per_spot, o.street.num_priors - static_cast<int>(priors.size()));
    for (int k = 0; k < n; ++k) {
      StreetPose v = spot;
      v.centre += (k - 0.5 * (n - 1)) * o.street.view_step_m * side;
      v.centre.z() = scene.GroundZ(v.centre.x(), v.centre.y()) + o.street.camera_height_m;
      if (k > 0) v.hpr.heading_deg = WrapDeg360(v.hpr.heading_deg + street_rng.Normal(0, 3));
      if (valid_position(v.centre)) priors.push_back(v);
    }
  }
  std::vector<StreetPose> queries;
  for (int i = 0; i < o.street.num_queries; ++i) {
    StreetPose q;
    for (int tries = 0;; ++tries) {
      if (priors.empty() || tries > 1000) {
        q = sample_prior();
        break;
      }
      const StreetPose& base = priors[static_cast<size_t>(street_rng.UniformInt(0, static_cast<int>(priors.size()) - 1))];
      q = base;
      q.centre += Eigen::Vector3d(street_rng.Normal(0, 1.5), street_rng.Normal(0, 1.5), 0);
      q.centre.z() = scene.GroundZ(q.centre.x(), q.centre.y()) + o.street.camera_height_m;
      q.hpr.heading_deg = WrapDeg360(q.hpr.heading_deg + street_rng.Normal(0, 8));
      q.hpr.pitch_deg = std::clamp(q.hpr.pitch_deg + street_rng.Normal(0, 2), 0.0, 15.0);
      if (valid_position(q.centre)) break;
    }
    queries.push_back(q);
  }
  {
    ProgressReporter progress("street images", priors.size() + queries.size(), ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "images", ""});
    for (int set = 0; set < 2; ++set) {
      const std::vector<StreetPose>& poses = set == 0 ? priors : queries;
      for (size_t i = 0; i < poses.size(); ++i) {
        const Rigid3d cam_from_world = CamFromWorld(EnuFromCamRotation(poses[i].hpr), poses[i].centre);
        const std::string stream = (set == 0 ? "prior-noise-" : "query-noise-") + std::to_string(i);
        const cv::Mat img = RenderImage(raycaster, scene, street_cam, cam_from_world, o.render, Rng::Mix(o.seed, stream));
        const CameraGeoPose geo = georef.GeoPoseFromCamFromMap(cam_from_world);
        ImageGeoTags tags = GpsTags(geo.position, o.street.gps_sigma_m, 2 * o.street.gps_sigma_m, street_cam, "synthetic street camera", &street_rng);
        tags.focal_length_35mm = o.street.focal_px * 36.0 / o.street.width_px;
        char name[64];
        std::snprintf(name, sizeof(name), "street/%s_%03zu.jpg", set == 0 ? "prior" : "query", i);
        WriteTaggedJpeg((fs::path(out_dir) / name).string(), img, tags);
        images.push_back({{"file", name}, {"kind", set == 0 ? "street-prior" : "street-query"}, {"camera", "street"},
                          {"cam_from_map", PoseJson(cam_from_world)},
                          {"geodetic", {{"lat_deg", geo.position.lat_deg}, {"lon_deg", geo.position.lon_deg}, {"h_m", geo.position.h_m}}},
                          {"heading_pitch_roll_deg", {geo.hpr.heading_deg, geo.hpr.pitch_deg, geo.hpr.roll_deg}},
                          {"exif", {{"gps_lat_deg", *tags.gps_lat_deg}, {"gps_lon_deg", *tags.gps_lon_deg}, {"gps_h_m", *tags.gps_altitude_m}}}});
        (set == 0 ? sum.num_street_priors : sum.num_street_queries)++;
        progress.Add();
      }
    }
  }
  sum.seconds_street = Since(t);
  gt["cameras"] = {{"drone", CameraJson(drone_cam)}, {"street", CameraJson(street_cam)}};
  gt["images"] = images;

  // 5. Control points: building corners, surveyed in the CRS with noise.
  Rng gcp_rng(o.seed, "control-points");
  std::vector<size_t> idx(scene.corners.size());
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  for (size_t i = idx.size(); i > 1; --i) std::swap(idx[i - 1], idx[static_cast<size_t>(gcp_rng.UniformInt(0, static_cast<int>(i) - 1))]);
  std::ostringstream csv;
  csv << "# geoloc synthetic control points: map x,y,z (m) and surveyed E,N,h in " << crs.ToString()
      << " (h ellipsoidal, m) and WGS84 lat,lon,h; surveyed values carry Gaussian noise of sigma_m per axis\n";
  WriteCsvRow(csv, {"name", "x", "y", "z", "E", "N", "h", "lat", "lon", "h_ellipsoidal", "sigma_m"});
  const CrsTransformer to_geo(crs, Crs::Geodetic());
  const int n_gcp = std::min(o.num_control_points, static_cast<int>(idx.size()));
  for (int k = 0; k < n_gcp; ++k) {
    const Eigen::Vector3d p = scene.corners[idx[static_cast<size_t>(k)]].point;
    const Eigen::Vector3d e = georef.CrsFromMap(p) + Eigen::Vector3d(gcp_rng.Normal(0, o.control_point_sigma_m), gcp_rng.Normal(0, o.control_point_sigma_m), gcp_rng.Normal(0, o.control_point_sigma_m));
    const Eigen::Vector3d g = to_geo.Transform(e);
    char buf[11][40];
    const double vals[] = {p.x(), p.y(), p.z(), e.x(), e.y(), e.z()};
    for (int j = 0; j < 6; ++j) std::snprintf(buf[j], 40, "%.4f", vals[j]);
    std::snprintf(buf[6], 40, "%.10f", g.x());
    std::snprintf(buf[7], 40, "%.10f", g.y());
    std::snprintf(buf[8], 40, "%.4f", g.z());
    std::snprintf(buf[9], 40, "%.4f", o.control_point_sigma_m);
    WriteCsvRow(csv, {"gcp" + std::to_string(k), buf[0], buf[1], buf[2], buf[3], buf[4], buf[5], buf[6], buf[7], buf[8], buf[9]});
  }
  WriteFileAtomically((fs::path(out_dir) / "control_points.csv").string(), csv.str());

  sum.num_buildings = scene.num_buildings;
  sum.num_walls = static_cast<int>(scene.walls.size());
  sum.num_roofs = static_cast<int>(scene.roofs.size());
  sum.num_corners = static_cast<int>(scene.corners.size());
  sum.num_levels = static_cast<int>(scene.levels.size());
  gt["summary"] = {{"scan_points", sum.num_scan_points}, {"roof_points", sum.roof_points}};
  WriteFileAtomically((fs::path(out_dir) / "scene.json").string(), gt.dump(1) + "\n");
  sum.seconds_total = Since(t_start);
  return sum;
}

}  // namespace geoloc::synth
