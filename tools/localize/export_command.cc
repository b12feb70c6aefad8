#include "tools/localize/export_command.h"

#include <gdal.h>
#include <ogr_api.h>
#include <ogr_srs_api.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/geodesy/crs.h"
#include "tools/common/cli.h"
#include "tools/common/gdal_export.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

struct ExportOptions {
  std::string results, format = "GeoJSON", out, crs;
};

// One feature per image: its camera centre as a point (WGS84 lon/lat/h), or no geometry when not localized.
int RunExport(const ExportOptions& o) {
  static const std::map<std::string, std::string> kDrivers = {{"GeoJSON", "GeoJSON"}, {"KML", "KML"}, {"GPKG", "GPKG"}, {"CSV", "CSV"}};
  const auto drv = kDrivers.find(o.format);
  if (drv == kDrivers.end()) throw InputError("--format", "format", o.format, "expected GeoJSON, KML, GPKG or CSV");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(o.results)) {
    if (e.path().extension() == ".json") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(o.results, "results", "0 JSON files", "expected the --out-dir of geoloc-localize image");
  std::string t_srs;
  if (!o.crs.empty()) {
    const Crs target = Crs::Parse(o.crs, "--crs");
    if (target.ProjString().empty()) throw InputError("--crs", "CRS", o.crs, "expected a CRS with an EPSG code");
    t_srs = target.kind() == Crs::Kind::kGeodetic ? "EPSG:4326" : target.ProjString();
    if (o.format == "KML" && t_srs != "EPSG:4326") throw InputError("--crs", "CRS", o.crs, "KML is always WGS84 lon/lat");
  }

  GDALAllRegister();
  GDALDriverH mem = GDALGetDriverByName("Memory");
  GDALDatasetH ds = GDALCreate(mem, "results", 0, 0, 0, GDT_Unknown, nullptr);
  OGRSpatialReferenceH wgs84 = OSRNewSpatialReference(nullptr);
  OSRImportFromEPSG(wgs84, 4979);
  OSRSetAxisMappingStrategy(wgs84, OAMS_TRADITIONAL_GIS_ORDER);
  OGRLayerH layer = GDALDatasetCreateLayer(ds, "camera_poses", wgs84, wkbPoint25D, nullptr);
  const auto add_field = [&](const char* name, OGRFieldType type) {
    OGRFieldDefnH f = OGR_Fld_Create(name, type);
    OGR_L_CreateField(layer, f, 1);
    OGR_Fld_Destroy(f);
  };
  for (const char* s : {"image", "status", "reason", "method", "map_revision", "crs"}) add_field(s, OFTString);
  for (const char* d : {"lat_deg", "lon_deg", "h_ellipsoidal_m", "crs_x", "crs_y", "crs_h", "heading_deg", "pitch_deg", "roll_deg",
                        "omega_deg", "phi_deg", "kappa_deg", "sigma_position_m", "sigma_rotation_deg", "reprojection_rms_px"}) {
    add_field(d, OFTReal);
  }
  add_field("num_inliers", OFTInteger);
  int with_position = 0;
  for (const fs::path& f : files) {
    std::ifstream in(f);
    const auto j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_discarded() || !j.contains("status")) throw InputError(f.string(), "JSON", "unparsable", "expected a geoloc-localize result");
    OGRFeatureH feat = OGR_F_Create(OGR_L_GetLayerDefn(layer));
    const auto set_s = [&](const char* k, const std::string& v) { OGR_F_SetFieldString(feat, OGR_F_GetFieldIndex(feat, k), v.c_str()); };
    const auto set_d = [&](const char* k, const nlohmann::json& v) {
      if (v.is_number()) OGR_F_SetFieldDouble(feat, OGR_F_GetFieldIndex(feat, k), v.get<double>());
    };
    set_s("image", fs::path(j.value("image", "")).filename().string());
    set_s("status", j.value("status", ""));
    set_s("reason", j.value("reason", ""));
    set_s("method", j.value("method", ""));
    set_s("map_revision", j.value("map_revision", ""));
    if (j.contains("num_inliers")) OGR_F_SetFieldInteger(feat, OGR_F_GetFieldIndex(feat, "num_inliers"), j["num_inliers"].get<int>());
    if (j.value("status", "") == "localized") {
      set_d("reprojection_rms_px", j.value("reprojection_rms_px", nlohmann::json()));
      if (j.contains("pose")) {
        set_d("sigma_position_m", j["pose"].value("sigma_position_m", nlohmann::json()));
        set_d("sigma_rotation_deg", j["pose"].value("sigma_rotation_deg", nlohmann::json()));
      }
      if (j.contains("geo")) {
        const auto& g = j["geo"];
        set_s("crs", g.value("crs", ""));
        for (const char* k : {"lat_deg", "lon_deg", "h_ellipsoidal_m", "heading_deg", "pitch_deg", "roll_deg", "omega_deg", "phi_deg", "kappa_deg"}) {
          set_d(k, g.value(k, nlohmann::json()));
        }
        if (g.contains("position_in_crs")) {
          set_d("crs_x", g["position_in_crs"][0]);
          set_d("crs_y", g["position_in_crs"][1]);
          set_d("crs_h", g["position_in_crs"][2]);
        }
        OGRGeometryH pt = OGR_G_CreateGeometry(wkbPoint25D);
        OGR_G_SetPoint(pt, 0, g["lon_deg"].get<double>(), g["lat_deg"].get<double>(), g["h_ellipsoidal_m"].get<double>());
        OGR_F_SetGeometryDirectly(feat, pt);
        ++with_position;
      }
    }
    if (OGR_L_CreateFeature(layer, feat) != OGRERR_NONE) throw InternalError("OGR could not add a feature");
    OGR_F_Destroy(feat);
  }
  OSRDestroySpatialReference(wgs84);
  if (with_position == 0) {
    GEOLOC_LOG(kWarning) << o.results << ": no result has an Earth position (none localized, or the map is not georeferenced)";
  }

  std::vector<std::string> args = {"-f", drv->second};
  if (!t_srs.empty()) args.insert(args.end(), {"-t_srs", t_srs});
  if (o.format == "CSV") args.insert(args.end(), {"-lco", "GEOMETRY=AS_XYZ"});
  try {
    VectorTranslateAtomically(ds, args, o.out, o.format);
  } catch (...) {
    GDALClose(ds);
    throw;
  }
  GDALClose(ds);
  std::cout << "exported " << files.size() << " results (" << with_position << " with an Earth position) to " << o.out << " ("
            << o.format << ", " << (t_srs.empty() ? "WGS84 lon/lat/h" : t_srs) << ")\n";
  return cli::kExitOk;
}

}  // namespace

void AddExportCommand(CLI::App& app) {
  auto o = std::make_shared<ExportOptions>();
  CLI::App* c = app.add_subcommand("export", "Write localization results to GIS formats (GDAL/OGR): one point per camera centre with "
                                             "status, reason, lat/lon/h, CRS coordinates, heading/pitch/roll, omega/phi/kappa, sigmas, "
                                             "inliers and map revision; images not localized have no geometry");
  c->add_option("--results", o->results, "Directory of result JSON files (geoloc-localize image --out-dir)")->required()->check(CLI::ExistingDirectory);
  c->add_option("--format", o->format, "GeoJSON, KML, GPKG or CSV")->capture_default_str();
  c->add_option("--out", o->out, "Output file (written atomically)")->required();
  c->add_option("--crs", o->crs, "Reproject the points to this CRS (EPSG:<code>, UTM:<zone><N|S>; default WGS84 lon/lat/h)");
  cli::SetRun(c, [o] { return RunExport(*o); });
}

}  // namespace geoloc::tools
