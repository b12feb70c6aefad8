// geoloc-synth: writes a deterministic synthetic campus scene with exact ground truth
// (docs/formats/synthetic-scene.md). A thin CLI over tools/synth/generate.h.
#include <iostream>
#include <sstream>
#include <thread>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "tools/common/cli.h"
#include "tools/synth/generate.h"

int main(int argc, char** argv) {
  CLI::App app{"geoloc-synth: generate a synthetic campus scene with exact ground truth: simulated ground laser "
               "scans (LAS 1.4), nadir drone photos and street-level photos (JPEG with EXIF/XMP), control points "
               "and scene.json. The same seed gives byte-identical files."};
  geoloc::cli::AddCommonOptions(app, "geoloc-synth");
  app.require_subcommand(0, 1);
  geoloc::synth::SceneOptions o;
  std::string out_dir, origin_text = "52.0,4.37,0", drone_alt = "30,150", levels_text = "6,10,14,18,24";
  o.render.threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  app.add_option("--out", out_dir, "Output directory (created; scene files in it are replaced atomically)")->required();
  app.add_option("--seed", o.seed, "Random seed")->capture_default_str();
  app.add_option("--buildings", o.campus.num_buildings, "Number of buildings (1-200)")->capture_default_str();
  app.add_option("--levels", levels_text, "Roof heights above the campus base, metres, comma-separated")->capture_default_str();
  app.add_option("--pitched-roofs", o.campus.pitched_roof_fraction, "Share of single-block buildings with low-pitched hip roofs (0-1)")->capture_default_str();
  app.add_option("--ground-slope", o.campus.ground_slope, "Slope of the ground plane, rise per metre")->capture_default_str();
  app.add_option("--stations", o.scanner.num_stations, "Laser scanner stations")->capture_default_str();
  std::vector<std::string> station_texts;
  app.add_option("--station", station_texts, "A scanner station at map x,y metres (repeatable; replaces the automatic --stations)");
  app.add_option("--scan-step", o.scanner.horizontal_step_deg, "Angular step of the scanner, degrees (horizontal and vertical)")->capture_default_str();
  app.add_option("--range-noise", o.scanner.range_noise_m, "Range noise of the scanner, metres (1 sigma)")->capture_default_str();
  app.add_option("--max-range", o.scanner.max_range_m, "Maximum range of the scanner, metres")->capture_default_str();
  app.add_option("--dropout", o.scanner.dropout, "Probability that a laser return is lost")->capture_default_str();
  app.add_option("--drone-images", o.drone.num_images, "Nadir drone images")->capture_default_str();
  app.add_option("--drone-altitude", drone_alt, "Drone altitude range above take-off, metres: min,max")->capture_default_str();
  app.add_option("--drone-tilt", o.drone.max_tilt_deg, "Maximum off-nadir tilt of the drone camera, degrees")->capture_default_str();
  app.add_option("--drone-gimbal-tilt-sigma", o.drone.tilt_sigma_deg, "1-sigma error of the gimbal tilt written to the drone photos' XMP (pitch, "
                 "roll), degrees per horizontal axis; 0: exact")->capture_default_str();
  app.add_option("--drone-width", o.drone.width_px, "Drone image width, pixels")->capture_default_str();
  app.add_option("--drone-height", o.drone.height_px, "Drone image height, pixels")->capture_default_str();
  app.add_option("--drone-k1", o.drone.k1, "Radial distortion k1 of the drone camera (0: SIMPLE_PINHOLE)")->capture_default_str();
  app.add_option("--drone-gps-sigma", o.drone.gps_sigma_m, "1-sigma horizontal error of the drone's EXIF GPS, metres")->capture_default_str();
  app.add_option("--drone-gps-correlation-time", o.drone.gps_correlation_s, "Correlation time of the drone GPS error along the flight, seconds "
                 "(first-order Gauss-Markov: a slowly varying bias; 0: independent per photo)")->capture_default_str();
  app.add_option("--drone-speed", o.drone.speed_mps, "Flight speed through the photo positions (in their order), m/s: the EXIF capture times")->capture_default_str();
  std::string survey_text;
  app.add_option("--drone-survey", survey_text, "Fly a survey instead of photos over random roofs: FORWARD,SIDE overlaps (0-0.95, e.g. 0.7,0.6) "
                 "of parallel strips over the buildings at the middle of --drone-altitude; --drone-images caps the photos (the first of the flight)");
  app.add_option("--drone-hover", o.drone.hover_s, "Hover at each photo position this long, seconds, the photo in the middle (0: fly through)")->capture_default_str();
  app.add_option("--drone-subsec-digits", o.drone.subsec_digits, "Digits of the photos' SubSecTimeOriginal, truncated (0: none, whole seconds)")->capture_default_str();
  app.add_option("--drone-utc-offset", o.drone.utc_offset_h, "The drone camera's clock minus UTC, hours (EXIF DateTimeOriginal is local)")->capture_default_str();
  app.add_option("--drone-flight-log", o.drone.flight_log, "Also write flight_log.csv (AirData CSV layout, metres, 10 Hz)")->capture_default_str();
  app.add_option("--drone-position-tags", o.drone.position_tags, "Write EXIF GPS, XMP RelativeAltitude and gimbal tags into the drone photos "
                 "(false: only the flight log has them)")->capture_default_str();
  app.add_option("--street-priors", o.street.num_priors, "Street-level prior images (known poses)")->capture_default_str();
  app.add_option("--street-views-per-spot", o.street.views_per_spot, "Priors come in sideways runs of this many overlapping views")->capture_default_str();
  app.add_option("--street-view-step", o.street.view_step_m, "Distance between the views of a run, metres")->capture_default_str();
  app.add_option("--street-queries", o.street.num_queries, "Street-level query images")->capture_default_str();
  app.add_option("--origin", origin_text, "Geodetic position of the map origin: lat,lon,h (degrees, degrees, metres)")->capture_default_str();
  app.add_option("--cityjson", o.cityjson, "Real buildings from a CityJSON file (1.0-2.0) instead of the procedural campus")
      ->check(CLI::ExistingFile);
  app.add_option("--cityjson-crs", o.cityjson_options.default_crs, "CRS of a CityJSON file that names none")->capture_default_str();
  app.add_option("--cityjson-radius", o.cityjson_options.radius_m, "Keep only CityJSON buildings within this many metres of the first (0: all)")->capture_default_str();
  app.add_option("--cityjson-lod", o.cityjson_options.lod, "CityJSON LoD to use (default: the highest of each object)");
  app.add_option("--crs", o.crs, "CRS of the georeference (default: the UTM zone of the origin)");
  app.add_option("--control-points", o.num_control_points, "Number of control points (building corners)")->capture_default_str();
  app.add_option("--noise", o.render.noise_sigma, "Image noise, grey levels (1 sigma)")->capture_default_str();
  app.add_option("--blur", o.render.blur_sigma_px, "Image blur, pixels (Gaussian sigma, 0 = none)")->capture_default_str();
  app.add_flag("--ply", o.write_ply, "Also write every station as binary PLY beside its LAS file");
  bool no_shadows = false;
  app.add_flag("--no-shadows", no_shadows, "Render without cast shadows");
  app.add_option("--threads", o.render.threads, "Render threads (output is identical for any count; default: all cores)");
  geoloc::cli::SetRun(&app, [&]() {
    o.campus.level_heights_m = geoloc::cli::ParseNumberList(levels_text, "--levels", 0, "heights in metres");
    o.scanner.vertical_step_deg = o.scanner.horizontal_step_deg;
    const std::vector<double> alt = geoloc::cli::ParseNumberList(drone_alt, "--drone-altitude", 2, "min,max metres");
    o.drone.min_altitude_m = alt[0];
    o.drone.max_altitude_m = alt[1];
    if (!survey_text.empty()) {
      const std::vector<double> ov = geoloc::cli::ParseNumberList(survey_text, "--drone-survey", 2, "forward,side overlaps");
      o.drone.survey_forward_overlap = ov[0];
      o.drone.survey_side_overlap = ov[1];
      if (!(ov[0] > 0)) throw geoloc::InputError("--drone-survey", "forward overlap", survey_text, "expected > 0");
    }
    const std::vector<double> g = geoloc::cli::ParseNumberList(origin_text, "--origin", 3, "lat,lon,h");
    o.origin = geoloc::Geodetic{g[0], g[1], g[2]};
    o.render.shadows = !no_shadows;
    for (const std::string& t : station_texts) {
      const std::vector<double> xy = geoloc::cli::ParseNumberList(t, "--station", 2, "x,y metres");
      o.stations.emplace_back(xy[0], xy[1]);
    }
    const geoloc::synth::SceneSummary s = geoloc::synth::GenerateScene(o, out_dir);
    std::cout << "geoloc-synth: wrote " << out_dir << ": " << s.BriefReport() << "\n";
    return geoloc::cli::kExitOk;
  });
  return geoloc::cli::RunApp(app, argc, argv);
}
