#include "tools/localize/export_command.h"

#include <gdal.h>
#include <ogr_api.h>
#include <ogr_srs_api.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/geodesy/crs.h"
#include "formats/image/exif.h"
#include "formats/results/results_store.h"
#include "tools/common/cli.h"
#include "tools/common/gdal_export.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

struct ExportOptions {
  std::string results, format = "GeoJSON", out, crs;
  bool in_place = false;
};

// One result as the exporters need it.
struct Row {
  std::string key, image, name;  // name: the image's name in photogrammetry exports (its archive-relative path)
  Json j;
  bool localized = false, has_geo = false;
  Eigen::Vector4d qvec_wxyz = Eigen::Vector4d::Zero();  // cam_from_map
  Eigen::Vector3d tvec_m = Eigen::Vector3d::Zero();
};

std::vector<Row> ReadRows(const std::string& path) {
  std::vector<Row> rows;
  for (const StoredResult& r : ReadResults(path)) {
    Row row;
    row.key = r.key;
    row.image = r.image;
    row.j = Json::parse(r.json, nullptr, false);
    if (row.j.is_discarded() || !row.j.is_object() || !row.j.contains("status")) {
      throw InputError(path + ": " + r.key, "JSON", "unparsable", "expected a geoloc-localize result");
    }
    if (row.image.empty()) row.image = row.j.value("image", "");
    // An archive-relative key keeps its folders; an absolute one (a list file of full paths) gives the file name.
    row.name = fs::path(r.key).has_extension() && fs::path(r.key).is_relative() ? r.key : fs::path(row.image).filename().string();
    row.localized = row.j["status"] == "localized" && row.j.contains("pose");
    if (row.localized) {
      const Json& q = row.j["pose"]["cam_from_map"]["qvec_wxyz"];
      const Json& t = row.j["pose"]["cam_from_map"]["tvec_m"];
      for (int i = 0; i < 4; ++i) row.qvec_wxyz[i] = q[i].get<double>();
      for (int i = 0; i < 3; ++i) row.tvec_m[i] = t[i].get<double>();
    }
    row.has_geo = row.localized && row.j.contains("geo");
    rows.push_back(std::move(row));
  }
  return rows;
}

// A directory output written beside its target, then renamed over it (the previous export survives a crash).
class AtomicDirectory {
 public:
  explicit AtomicDirectory(const std::string& out) : out_(out) {
    const fs::path p = fs::absolute(out);
    temp_ = p.parent_path() / (".tmp-" + std::to_string(::getpid()) + "-" + p.filename().string());
    fs::remove_all(temp_);
    fs::create_directories(temp_);
  }
  ~AtomicDirectory() {
    std::error_code ec;
    if (!committed_) fs::remove_all(temp_, ec);
  }
  const fs::path& path() const { return temp_; }
  void Commit() {
    std::error_code ec;
    if (fs::exists(out_)) {
      if (!fs::is_directory(out_)) throw InputError(out_, "output", "a file", "expected a directory (or nothing) at --out");
      fs::remove_all(out_, ec);
    }
    fs::rename(temp_, out_, ec);
    if (ec) throw InputError(out_, "output", out_, "cannot move the export into place: " + ec.message());
    committed_ = true;
  }

 private:
  std::string out_;
  fs::path temp_;
  bool committed_ = false;
};

std::string Fixed(double v, int decimals) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(decimals) << v;
  return s.str();
}

// ---- GIS formats through OGR ----

int ExportOgr(const ExportOptions& o, const std::vector<Row>& rows) {
  static const std::map<std::string, std::string> kDrivers = {
      {"GeoJSON", "GeoJSON"}, {"KML", "LIBKML"}, {"GPKG", "GPKG"}, {"CSV", "CSV"}, {"Shapefile", "ESRI Shapefile"}};
  const std::string driver = kDrivers.at(o.format);
  std::string t_srs;
  std::optional<CrsTransformer> area_check;
  if (!o.crs.empty()) {
    const Crs target = Crs::Parse(o.crs, "--crs");
    if (target.ProjString().empty()) throw InputError("--crs", "CRS", o.crs, "expected a CRS with an EPSG code");
    t_srs = target.kind() == Crs::Kind::kGeodetic ? "EPSG:4326" : target.ProjString();
    if (o.format == "KML" && t_srs != "EPSG:4326") throw InputError("--crs", "CRS", o.crs, "KML is always WGS84 lon/lat");
    area_check.emplace(Crs::Parse("WGS84", "WGS84"), target);  // refuses points outside the CRS's area of use
  }
  const bool shapefile = o.format == "Shapefile";
  // Shapefile field names have at most 10 characters.
  const auto field = [&](const char* name, const char* short_name) { return shapefile ? short_name : name; };

  GDALAllRegister();
  GDALDatasetH ds = GDALCreate(GDALGetDriverByName("Memory"), "results", 0, 0, 0, GDT_Unknown, nullptr);
  OGRSpatialReferenceH wgs84 = OSRNewSpatialReference(nullptr);
  OSRImportFromEPSG(wgs84, 4979);
  OSRSetAxisMappingStrategy(wgs84, OAMS_TRADITIONAL_GIS_ORDER);
  OGRLayerH layer = GDALDatasetCreateLayer(ds, "camera_poses", wgs84, wkbPoint25D, nullptr);
  const auto add_field = [](OGRLayerH l, const char* name, OGRFieldType type) {
    OGRFieldDefnH f = OGR_Fld_Create(name, type);
    OGR_L_CreateField(l, f, 1);
    OGR_Fld_Destroy(f);
  };
  struct Field {
    const char *name, *short_name;
    OGRFieldType type;
  };
  const std::vector<Field> fields = {
      {"image", "image", OFTString}, {"status", "status", OFTString}, {"reason", "reason", OFTString}, {"method", "method", OFTString},
      {"map_revision", "map_rev", OFTString}, {"crs", "crs", OFTString}, {"lat_deg", "lat_deg", OFTReal}, {"lon_deg", "lon_deg", OFTReal},
      {"h_ellipsoidal_m", "h_ell_m", OFTReal}, {"crs_x", "crs_x", OFTReal}, {"crs_y", "crs_y", OFTReal}, {"crs_h", "crs_h", OFTReal},
      {"heading_deg", "heading", OFTReal}, {"pitch_deg", "pitch", OFTReal}, {"roll_deg", "roll", OFTReal}, {"omega_deg", "omega", OFTReal},
      {"phi_deg", "phi", OFTReal}, {"kappa_deg", "kappa", OFTReal}, {"sigma_position_m", "sigma_pos", OFTReal},
      {"sigma_rotation_deg", "sigma_rot", OFTReal}, {"reprojection_rms_px", "rms_px", OFTReal}, {"num_inliers", "inliers", OFTInteger}};
  for (const Field& f : fields) add_field(layer, field(f.name, f.short_name), f.type);
  // KML: a second layer of <Camera> placemarks (LIBKML writes one from the heading/tilt/roll fields), so that
  // Google Earth flies to each camera's view; the point layer stays for the attributes.
  OGRLayerH views = nullptr;
  if (o.format == "KML") {
    views = GDALDatasetCreateLayer(ds, "camera_views", wgs84, wkbPoint25D, nullptr);
    for (const char* n : {"name", "altitudeMode"}) add_field(views, n, OFTString);
    for (const char* n : {"heading", "tilt", "roll"}) add_field(views, n, OFTReal);
  }
  int with_position = 0;
  for (const Row& row : rows) {
    const Json& j = row.j;
    OGRFeatureH feat = OGR_F_Create(OGR_L_GetLayerDefn(layer));
    const auto index = [&](const char* k) {
      for (const Field& f : fields) {
        if (std::string(f.name) == k) return OGR_F_GetFieldIndex(feat, field(f.name, f.short_name));
      }
      throw InternalError(std::string("export: no field ") + k);
    };
    const auto set_s = [&](const char* k, const std::string& v) { OGR_F_SetFieldString(feat, index(k), v.c_str()); };
    const auto set_d = [&](const char* k, const Json& v) {
      if (v.is_number()) OGR_F_SetFieldDouble(feat, index(k), v.get<double>());
    };
    set_s("image", row.name);
    set_s("status", j.value("status", ""));
    set_s("reason", j.value("reason", ""));
    set_s("method", j.value("method", ""));
    set_s("map_revision", j.value("map_revision", ""));
    if (j.contains("num_inliers")) OGR_F_SetFieldInteger(feat, index("num_inliers"), j["num_inliers"].get<int>());
    if (row.localized) {
      set_d("reprojection_rms_px", j.value("reprojection_rms_px", Json()));
      set_d("sigma_position_m", j["pose"].value("sigma_position_m", Json()));
      set_d("sigma_rotation_deg", j["pose"].value("sigma_rotation_deg", Json()));
    }
    if (row.has_geo) {
      const Json& g = j["geo"];
      set_s("crs", g.value("crs", ""));
      for (const char* k : {"lat_deg", "lon_deg", "h_ellipsoidal_m", "heading_deg", "pitch_deg", "roll_deg", "omega_deg", "phi_deg", "kappa_deg"}) {
        set_d(k, g.value(k, Json()));
      }
      if (g.contains("position_in_crs")) {
        set_d("crs_x", g["position_in_crs"][0]);
        set_d("crs_y", g["position_in_crs"][1]);
        set_d("crs_h", g["position_in_crs"][2]);
      }
      const double lat = g["lat_deg"].get<double>(), lon = g["lon_deg"].get<double>(), h = g["h_ellipsoidal_m"].get<double>();
      if (area_check) {
        try {
          area_check->Transform(Eigen::Vector3d(lat, lon, h));
        } catch (const InputError& e) {
          throw InputError("--crs", "CRS", o.crs, "cannot hold camera " + row.name + ": " + e.what());
        }
      }
      OGRGeometryH pt = OGR_G_CreateGeometry(wkbPoint25D);
      OGR_G_SetPoint(pt, 0, lon, lat, h);
      OGR_F_SetGeometryDirectly(feat, pt);
      ++with_position;
      if (views) {
        OGRFeatureH v = OGR_F_Create(OGR_L_GetLayerDefn(views));
        OGR_F_SetFieldString(v, OGR_F_GetFieldIndex(v, "name"), row.name.c_str());
        OGR_F_SetFieldString(v, OGR_F_GetFieldIndex(v, "altitudeMode"), "absolute");
        // KML Camera: heading clockwise from north; tilt 0 = looking straight down, 90 = at the horizon.
        OGR_F_SetFieldDouble(v, OGR_F_GetFieldIndex(v, "heading"), g["heading_deg"].get<double>());
        OGR_F_SetFieldDouble(v, OGR_F_GetFieldIndex(v, "tilt"), g["pitch_deg"].get<double>() + 90.0);
        OGR_F_SetFieldDouble(v, OGR_F_GetFieldIndex(v, "roll"), g["roll_deg"].get<double>());
        // KML altitudes are above sea level (EGM96), not the ellipsoid.
        OGRGeometryH vp = OGR_G_CreateGeometry(wkbPoint25D);
        OGR_G_SetPoint(vp, 0, lon, lat, Egm96HeightFromEllipsoidal({lat, lon, h}));
        OGR_F_SetGeometryDirectly(v, vp);
        if (OGR_L_CreateFeature(views, v) != OGRERR_NONE) throw InternalError("OGR could not add a camera view");
        OGR_F_Destroy(v);
      }
    }
    if (OGR_L_CreateFeature(layer, feat) != OGRERR_NONE) throw InternalError("OGR could not add a feature");
    OGR_F_Destroy(feat);
  }
  OSRDestroySpatialReference(wgs84);
  if (with_position == 0) {
    GEOLOC_LOG(kWarning) << o.results << ": no result has an Earth position (none localized, or the map is not georeferenced)";
  }
  std::vector<std::string> args = {"-f", driver};
  if (!t_srs.empty()) args.insert(args.end(), {"-t_srs", t_srs});
  if (o.format == "CSV") args.insert(args.end(), {"-lco", "GEOMETRY=AS_XYZ"});
  try {
    VectorTranslateAtomically(ds, args, o.out, o.format);
  } catch (...) {
    GDALClose(ds);
    throw;
  }
  GDALClose(ds);
  std::cout << "exported " << rows.size() << " results (" << with_position << " with an Earth position) to " << o.out << " ("
            << o.format << ", " << (t_srs.empty() ? "WGS84 lon/lat/h" : t_srs) << (o.format == "KML" ? "; camera views in layer camera_views" : "")
            << (shapefile ? "; a directory of .shp/.dbf/.prj" : "") << ")\n";
  return cli::kExitOk;
}

// ---- photogrammetry formats ----

// Cameras by identical intrinsics, in order of first use: id (1-based) per row.
struct CameraTable {
  std::vector<Json> cameras;
  std::map<std::string, int> id_of;  // the camera JSON dump -> id
  int Add(const Row& row) {
    if (!row.j.contains("camera")) {
      throw InputError(row.key, "camera", "missing", "this result was written by an older geoloc that stored no intrinsics: localize the image again");
    }
    const std::string key = row.j["camera"].dump();
    const auto [it, fresh] = id_of.emplace(key, static_cast<int>(cameras.size()) + 1);
    if (fresh) cameras.push_back(row.j["camera"]);
    return it->second;
  }
};

std::string ParamsText(const Json& camera, const char* sep) {
  std::ostringstream s;
  s << std::setprecision(17);
  bool first = true;
  for (const Json& p : camera["params"]) {
    s << (first ? "" : sep) << p.get<double>();
    first = false;
  }
  return s.str();
}

// COLMAP text model (cameras.txt, images.txt, points3D.txt; doc/format.rst), poses cam_from_map in the map frame.
int ExportColmap(const ExportOptions& o, const std::vector<Row>& rows) {
  AtomicDirectory dir(o.out);
  CameraTable cams;
  std::ostringstream images;
  images << std::setprecision(17) << "# Image list with two lines of data per image:\n"
         << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
         << "# geoloc-localize export: cam_from_map poses in the map frame of revision "
         << (rows.empty() ? "" : rows.front().j.value("map_revision", "")) << "\n";
  int n = 0;
  for (const Row& row : rows) {
    if (!row.localized) continue;
    const int cam = cams.Add(row);
    images << ++n << " " << row.qvec_wxyz[0] << " " << row.qvec_wxyz[1] << " " << row.qvec_wxyz[2] << " " << row.qvec_wxyz[3] << " "
           << row.tvec_m.x() << " " << row.tvec_m.y() << " " << row.tvec_m.z() << " " << cam << " " << row.name << "\n\n";
  }
  if (n == 0) throw InputError(o.results, "results", "0 localized", "nothing to export as a COLMAP model");
  std::ostringstream cameras;
  cameras << "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n# Number of cameras: "
          << cams.cameras.size() << "\n";
  for (size_t i = 0; i < cams.cameras.size(); ++i) {
    const Json& c = cams.cameras[i];
    cameras << i + 1 << " " << c["model"].get<std::string>() << " " << c["width"].get<int>() << " " << c["height"].get<int>() << " "
            << ParamsText(c, " ") << "\n";
  }
  WriteFileAtomically((dir.path() / "cameras.txt").string(), cameras.str());
  WriteFileAtomically((dir.path() / "images.txt").string(), images.str());
  WriteFileAtomically((dir.path() / "points3D.txt").string(), "# 3D point list (none: geoloc exports poses only)\n");
  dir.Commit();
  std::cout << "exported " << n << " localized images (" << cams.cameras.size() << " cameras) of " << rows.size()
            << " results to " << o.out << " (COLMAP text model, cam_from_map in the map frame)\n";
  return cli::kExitOk;
}

// kapture 1.1: sensors/sensors.txt, records_camera.txt, trajectories.txt (world-to-device poses, map frame).
int ExportKapture(const ExportOptions& o, const std::vector<Row>& rows) {
  AtomicDirectory dir(o.out);
  fs::create_directories(dir.path() / "sensors");
  const std::string header = "# kapture format: 1.1\n";
  CameraTable cams;
  std::ostringstream records, trajectories;
  records << header << "# timestamp, device_id, image_path\n";
  trajectories << header << "# timestamp, device_id, qw, qx, qy, qz, tx, ty, tz\n" << std::setprecision(17);
  int n = 0;
  for (const Row& row : rows) {
    if (!row.localized) continue;
    const int cam = cams.Add(row);
    const std::string device = "cam" + std::to_string(cam);
    records << n << ", " << device << ", " << row.name << "\n";
    trajectories << n << ", " << device << ", " << row.qvec_wxyz[0] << ", " << row.qvec_wxyz[1] << ", " << row.qvec_wxyz[2] << ", "
                 << row.qvec_wxyz[3] << ", " << row.tvec_m.x() << ", " << row.tvec_m.y() << ", " << row.tvec_m.z() << "\n";
    ++n;
  }
  if (n == 0) throw InputError(o.results, "results", "0 localized", "nothing to export as kapture");
  std::ostringstream sensors;
  sensors << header << "# sensor_device_id, name, sensor_type, [sensor_params]+\n";
  for (size_t i = 0; i < cams.cameras.size(); ++i) {
    const Json& c = cams.cameras[i];
    sensors << "cam" << i + 1 << ", camera " << i + 1 << ", camera, " << c["model"].get<std::string>() << ", " << c["width"].get<int>()
            << ", " << c["height"].get<int>() << ", " << ParamsText(c, ", ") << "\n";
  }
  WriteFileAtomically((dir.path() / "sensors" / "sensors.txt").string(), sensors.str());
  WriteFileAtomically((dir.path() / "sensors" / "records_camera.txt").string(), records.str());
  WriteFileAtomically((dir.path() / "sensors" / "trajectories.txt").string(), trajectories.str());
  dir.Commit();
  std::cout << "exported " << n << " localized images (" << cams.cameras.size() << " cameras) of " << rows.size() << " results to "
            << o.out << " (kapture 1.1, world-to-device poses in the map frame)\n";
  return cli::kExitOk;
}

// OPK text (Pix4D / Metashape "imageName X Y Z Omega Phi Kappa"): the map's projected CRS, degrees.
int ExportOpk(const ExportOptions& o, const std::vector<Row>& rows) {
  std::ostringstream out;
  out << "imageName X Y Z Omega Phi Kappa\n";
  std::string crs;
  int n = 0, without_opk = 0;
  for (const Row& row : rows) {
    if (!row.has_geo) continue;
    const Json& g = row.j["geo"];
    if (!g.contains("omega_deg") || !g.contains("position_in_crs")) {
      ++without_opk;
      continue;
    }
    if (crs.empty()) crs = g.value("crs", "");
    if (g.value("crs", "") != crs) throw InputError(row.key, "crs", g.value("crs", ""), "results in two CRSs (" + crs + "): one OPK file holds one CRS");
    const Json& p = g["position_in_crs"];
    out << row.name << " " << Fixed(p[0].get<double>(), 4) << " " << Fixed(p[1].get<double>(), 4) << " " << Fixed(p[2].get<double>(), 4) << " "
        << Fixed(g["omega_deg"].get<double>(), 6) << " " << Fixed(g["phi_deg"].get<double>(), 6) << " " << Fixed(g["kappa_deg"].get<double>(), 6) << "\n";
    ++n;
  }
  if (!o.crs.empty() && Crs::Parse(o.crs, "--crs") != Crs::Parse(crs.empty() ? "LOCAL" : crs, "results CRS")) {
    throw InputError("--crs", "CRS", o.crs, "omega/phi/kappa are given in the map's CRS (" + crs + "); export OPK without --crs");
  }
  if (n == 0) {
    throw InputError(o.results, "results", "0 with omega/phi/kappa", "OPK needs localized results of a map georeferenced in a projected CRS");
  }
  WriteFileAtomically(o.out, out.str());
  std::cout << "exported " << n << " cameras of " << rows.size() << " results to " << o.out << " (OPK, " << crs << ", metres and degrees"
            << (without_opk ? "; " + std::to_string(without_opk) + " localized without OPK angles (not a projected CRS)" : "") << ")\n";
  return cli::kExitOk;
}

// EXIF/XMP write-back into copies of the images (or the originals with --in-place), each written atomically.
int ExportExif(const ExportOptions& o, const std::vector<Row>& rows) {
  if (!o.in_place && o.out.empty()) throw InputError("--out", "value", "", "give the directory for the tagged copies, or --in-place");
  int n = 0, skipped = 0;
  for (const Row& row : rows) {
    if (!row.has_geo) {
      ++skipped;
      continue;
    }
    if (!fs::is_regular_file(row.image)) throw InputError(row.image, "image", "missing", "the localized image is no longer at this path");
    const fs::path target = o.in_place ? fs::path(row.image) : fs::path(o.out) / row.name;
    if (!o.in_place && fs::exists(target) && fs::equivalent(target, row.image)) {
      throw InputError(target.string(), "output", "the original image", "--out would overwrite the originals: use --in-place for that");
    }
    fs::create_directories(target.parent_path());
    const fs::path temp = target.parent_path() / (".tmp-" + std::to_string(::getpid()) + "-" + target.filename().string());
    fs::copy_file(row.image, temp, fs::copy_options::overwrite_existing);
    try {
      const Json& g = row.j["geo"];
      PoseGeoTags t;
      t.lat_deg = g["lat_deg"].get<double>();
      t.lon_deg = g["lon_deg"].get<double>();
      t.h_ellipsoidal_m = g["h_ellipsoidal_m"].get<double>();
      t.altitude_msl_m = Egm96HeightFromEllipsoidal({t.lat_deg, t.lon_deg, t.h_ellipsoidal_m});
      t.heading_deg = g["heading_deg"].get<double>();
      t.pitch_deg = g["pitch_deg"].get<double>();
      t.roll_deg = g["roll_deg"].get<double>();
      if (row.j["pose"].contains("sigma_position_m")) t.sigma_position_m = row.j["pose"]["sigma_position_m"].get<double>();
      t.map_revision = row.j.value("map_revision", "");
      WritePoseGeoTags(temp.string(), t);
      fs::rename(temp, target);
    } catch (...) {
      std::error_code ec;
      fs::remove(temp, ec);
      throw;
    }
    ++n;
  }
  if (n == 0) throw InputError(o.results, "results", "0 localized with an Earth position", "nothing to write back");
  std::cout << "wrote GPS and orientation tags into " << n << " images " << (o.in_place ? "in place" : "copied to " + o.out) << "; "
            << skipped << " results not localized (or not georeferenced) left untouched\n";
  return cli::kExitOk;
}

int RunExport(const ExportOptions& o) {
  static const std::vector<std::string> kFormats = {"GeoJSON", "KML", "GPKG", "CSV", "Shapefile", "COLMAP", "kapture", "OPK", "EXIF"};
  if (std::find(kFormats.begin(), kFormats.end(), o.format) == kFormats.end()) {
    throw InputError("--format", "format", o.format, "expected GeoJSON, KML, GPKG, CSV, Shapefile, COLMAP, kapture, OPK or EXIF");
  }
  if (o.format != "EXIF" && o.out.empty()) throw InputError("--out", "value", "", "--out is required for " + o.format);
  if (o.in_place && o.format != "EXIF") throw InputError("--in-place", "value", "true", "only the EXIF write-back works in place");
  if (!o.crs.empty() && (o.format == "COLMAP" || o.format == "kapture" || o.format == "EXIF")) {
    throw InputError("--crs", "CRS", o.crs, o.format + " is written in the map frame (COLMAP, kapture) or WGS84 (EXIF): no --crs");
  }
  const std::vector<Row> rows = ReadRows(o.results);
  if (o.format == "COLMAP") return ExportColmap(o, rows);
  if (o.format == "kapture") return ExportKapture(o, rows);
  if (o.format == "OPK") return ExportOpk(o, rows);
  if (o.format == "EXIF") return ExportExif(o, rows);
  return ExportOgr(o, rows);
}

}  // namespace

void AddExportCommand(CLI::App& app) {
  auto o = std::make_shared<ExportOptions>();
  CLI::App* c = app.add_subcommand(
      "export",
      "Write localization results for GIS (GDAL/OGR: one point per camera centre with status, reason, lat/lon/h, CRS coordinates, "
      "heading/pitch/roll, omega/phi/kappa, sigmas, inliers and map revision; images not localized have no geometry), for "
      "photogrammetry (COLMAP text model, kapture, OPK) or back into the images (EXIF GPS + XMP yaw/pitch/roll)");
  c->add_option("--results", o->results, "Results file (geoloc-localize batch --out) or directory of result JSON files (image --out-dir)")
      ->required()
      ->check(CLI::ExistingPath);
  c->add_option("--format", o->format,
                "GeoJSON, KML (Google Earth: points + oriented camera views), GPKG, CSV, Shapefile (a directory), COLMAP (a directory: "
                "cameras.txt, images.txt, points3D.txt; map frame), kapture (a directory, version 1.1; map frame), OPK (text: name E N h "
                "omega phi kappa in the map's projected CRS), EXIF (tagged copies in --out, or --in-place)")
      ->capture_default_str();
  c->add_option("--out", o->out, "Output file or directory (written atomically: a temporary beside it, then renamed)");
  c->add_option("--crs", o->crs, "GIS formats: reproject the points to this CRS (EPSG:<code>, UTM:<zone><N|S>; default WGS84 lon/lat/h); "
                                 "refused when a camera lies outside the CRS's area of use");
  c->add_flag("--in-place", o->in_place, "EXIF: write the tags into the original images (each replaced atomically)");
  cli::SetRun(c, [o] { return RunExport(*o); });
}

}  // namespace geoloc::tools
