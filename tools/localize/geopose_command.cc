#include "tools/localize/geopose_command.h"

#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "formats/core/error.h"
#include "formats/geodesy/georeference.h"
#include "formats/geometry/rigid3.h"
#include "tools/common/cli.h"

namespace geoloc::tools {
namespace {

struct GeoposeOptions {
  std::string crs;           // the map's CRS
  std::string crs_from_map;  // "s,qw,qx,qy,qz,tx,ty,tz"
  std::string cam_from_map;  // "qw,qx,qy,qz,tx,ty,tz"
  std::string enu_origin;    // "lat,lon,h", optional
};

int RunGeopose(const GeoposeOptions& o) {
  const Crs crs = Crs::Parse(o.crs, "--crs");
  const std::vector<double> s = cli::ParseNumberList(o.crs_from_map, "--crs-from-map", 8, "scale,qw,qx,qy,qz,tx,ty,tz");
  const std::vector<double> c = cli::ParseNumberList(o.cam_from_map, "--cam-from-map", 7, "qw,qx,qy,qz,tx,ty,tz");
  const Sim3d crs_from_map(s[0], QuaternionFromWxyz({s[1], s[2], s[3], s[4]}), {s[5], s[6], s[7]});
  const Rigid3d cam_from_map(QuaternionFromWxyz({c[0], c[1], c[2], c[3]}), {c[4], c[5], c[6]});
  std::optional<Geodetic> origin;
  if (!o.enu_origin.empty()) {
    const std::vector<double> g = cli::ParseNumberList(o.enu_origin, "--enu-origin", 3, "lat,lon,h");
    origin = Geodetic{g[0], g[1], g[2]};
  }
  const Georeference georef(crs, crs_from_map, origin);
  const CameraGeoPose pose = georef.GeoPoseFromCamFromMap(cam_from_map);

  nlohmann::ordered_json j;
  j["crs"] = crs.ToString();
  j["crs_name"] = crs.Name();
  j["position"] = {{"lat_deg", pose.position.lat_deg},
                   {"lon_deg", pose.position.lon_deg},
                   {"h_ellipsoidal_m", pose.position.h_m}};
  j["position_in_crs"] = {pose.position_in_crs.x(), pose.position_in_crs.y(), pose.position_in_crs.z()};
  j["heading_pitch_roll_deg"] = {{"heading", pose.hpr.heading_deg},
                                 {"pitch", pose.hpr.pitch_deg},
                                 {"roll", pose.hpr.roll_deg},
                                 {"reference", "true north, local ENU at the camera"}};
  if (pose.opk) {
    j["omega_phi_kappa_deg"] = {{"omega", pose.opk->omega_deg},
                                {"phi", pose.opk->phi_deg},
                                {"kappa", pose.opk->kappa_deg},
                                {"reference", "CRS axes (grid north), PATB convention"}};
    j["meridian_convergence_deg"] = pose.meridian_convergence_deg;
  }
  std::cout << j.dump(2) << "\n";
  return cli::kExitOk;
}

}  // namespace

void AddGeoposeCommand(CLI::App& app) {
  auto o = std::make_shared<GeoposeOptions>();
  CLI::App* cmd = app.add_subcommand(
      "geopose",
      "Print the Earth pose (JSON) of a camera given its cam_from_map pose and the map's georeference. "
      "Angles in degrees, lengths in metres; conventions in docs/frames.md.");
  cmd->add_option("--crs", o->crs, "The map's Cartesian CRS: EPSG:<projected code>, UTM:<zone><N|S>, ECEF or "
                                    "ENU:<lat>,<lon>,<h>")
      ->required();
  cmd->add_option("--crs-from-map", o->crs_from_map,
                  "Similarity map -> CRS: scale,qw,qx,qy,qz,tx,ty,tz (quaternion w first; t in CRS metres)")
      ->required();
  cmd->add_option("--cam-from-map", o->cam_from_map,
                  "Camera pose: qw,qx,qy,qz,tx,ty,tz mapping map points to the camera frame (x right, y down, "
                  "z forward), as COLMAP's images.txt")
      ->required();
  cmd->add_option("--enu-origin", o->enu_origin, "lat,lon,h of the map's ENU origin (default: the map origin)");
  cli::SetRun(cmd, [o] { return RunGeopose(*o); });
}

}  // namespace geoloc::tools
