#pragma once
// geoloc-synth's library: a complete synthetic scene on disk with exact ground truth (docs/formats/synthetic-scene.md):
// scans per station (LAS 1.4), nadir drone photos and street-level photos (JPEG with EXIF/XMP), control points,
// and scene.json with every pose, intrinsics, wall, roof, level and corner.
#include <cstdint>
#include <string>

#include "formats/camera/camera_models.h"
#include "formats/geodesy/geodesy.h"
#include "tools/synth/campus.h"
#include "tools/synth/cityjson.h"
#include "tools/synth/render.h"
#include "tools/synth/scanner.h"

namespace geoloc::synth {

struct DroneOptions {
  int num_images = 20;
  double min_altitude_m = 30;    // above the take-off point (ground at the map origin)
  double max_altitude_m = 150;
  double max_tilt_deg = 3;       // off-nadir tilt, uniform in [0, max]
  int width_px = 2000;
  int height_px = 1500;
  double focal_length_mm = 4.5;
  double sensor_width_mm = 6.3;  // with focal_length_mm: fx = focal / sensor_width * width
  double k1 = 0;                 // radial distortion; non-zero gives a SIMPLE_RADIAL camera
  double gps_sigma_m = 3;        // 1-sigma horizontal error of the EXIF GPS position
  double gps_correlation_s = 0;  // > 0: that error is a first-order Gauss-Markov process over the flight time with this
                                 // correlation time (a slowly varying bias); 0: independent per photo
  double altitude_sigma_m = 0.3; // 1-sigma error of the reported relative altitude
  double yaw_sigma_deg = 2;      // 1-sigma error of the reported gimbal yaw
  double tilt_sigma_deg = 0;     // 1-sigma error of the reported gimbal tilt (pitch, roll), per horizontal axis; 0: exact
  // Every photo has an EXIF capture time: the drone takes off from the map origin at 10:00:00 UTC (2026-06-01)
  // and flies straight from one photo position to the next in their order at `speed_mps`.
  double speed_mps = 8;
  // > 0: a survey instead of photos over random roofs: parallel strips (lawnmower, alternate directions, the image's
  // long side across them) over the roofs' bounding box at one altitude (the middle of the altitude range), photos
  // this share of their ground footprint apart along a strip minus one (forward overlap) and survey_side_overlap
  // across strips; num_images caps it (the first photos of the flight). The yaw follows the strip, the tilt as for
  // the random photos.
  double survey_forward_overlap = 0;
  double survey_side_overlap = 0.6;
  double hover_s = 2;            // ... hovering this long at each photo position, the photo in its middle (0: flying through)
  double utc_offset_h = 1;       // the camera clock minus UTC (DateTimeOriginal is local time; no OffsetTimeOriginal is written)
  int subsec_digits = 2;         // SubSecTimeOriginal's digits, truncated (0: none, whole seconds as DJI cameras write)
  bool flight_log = false;       // also write flight_log.csv: AirData's CSV layout (metres), 10 Hz, the sensors' errors as in the tags
  bool position_tags = true;     // false: the photos carry no GPS, XMP RelativeAltitude or gimbal tags (the flight log has them)
};

struct StreetOptions {
  int num_priors = 20;           // street images with known poses (map building)
  int num_queries = 20;          // street images to localize (poses in the ground truth only)
  int views_per_spot = 3;        // priors come in sideways runs of this many views ...
  double view_step_m = 2.5;      // ... this far apart
  int width_px = 1280;
  int height_px = 720;
  double focal_px = 1000;
  double camera_height_m = 1.6;  // above the ground
  double min_distance_m = 8;     // from the facade looked at
  double max_distance_m = 22;
  double gps_sigma_m = 5;        // phone-grade EXIF GPS
};

struct SceneOptions {
  std::uint64_t seed = 1;
  CampusOptions campus;
  std::string cityjson;            // non-empty: real buildings from this CityJSON file instead of the campus
  CityJsonOptions cityjson_options;
  ScannerOptions scanner;
  std::vector<Eigen::Vector2d> stations;  // given station positions (map x, y metres); empty: chosen automatically
  DroneOptions drone;
  StreetOptions street;
  RenderOptions render;
  // Georeference: where the scene's map origin lies on Earth, and the map frame's rotation from grid north.
  // (For CityJSON input the file's CRS and coordinates decide instead: map axes = CRS axes.)
  Geodetic origin{52.0, 4.37, 0.0};
  std::string crs;                 // empty: the UTM zone of the origin
  double map_yaw_deg = std::nan("");  // NaN: drawn from the seed
  int num_control_points = 8;
  double control_point_sigma_m = 0.01;
  bool write_ply = false;          // also write each station as binary PLY
  bool Check() const;
};

struct SceneSummary {
  int num_buildings = 0, num_walls = 0, num_roofs = 0, num_corners = 0, num_levels = 0;
  std::uint64_t num_scan_points = 0, roof_points = 0;
  int num_drone_images = 0, num_street_priors = 0, num_street_queries = 0;
  double seconds_geometry = 0, seconds_scans = 0, seconds_drone = 0, seconds_street = 0, seconds_total = 0;
  std::string BriefReport() const;
};

// Writes the scene into `out_dir` (created if missing; existing scene files are replaced atomically).
SceneSummary GenerateScene(const SceneOptions& options, const std::string& out_dir);

}  // namespace geoloc::synth
