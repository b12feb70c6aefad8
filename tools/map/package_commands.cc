#include "tools/map/package_commands.h"

#include <gdal_utils.h>
#include <gdal_priv.h>
#include <ogr_api.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/sha256.h"
#include "formats/core/version.h"
#include "formats/geodesy/similarity_fit.h"
#include "formats/image/exif.h"
#include "formats/map_package/map_package_io.h"
#include "formats/text/csv.h"
#include "tools/common/cli.h"
#include "tools/common/gdal_export.h"
#include "tools/map/provenance.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------------------------
// import-synthetic: the exact map of a synthetic scene, from its ground truth.

MapPackage MapFromSyntheticScene(const std::string& scene_dir) {
  const std::string path = (fs::path(scene_dir) / "scene.json").string();
  std::ifstream in(path);
  if (!in) throw InputError(path, "file", path, "cannot open for reading (is this a geoloc-synth output directory?)");
  nlohmann::json gt;
  try {
    gt = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path, "JSON", "", std::string("not valid JSON: ") + e.what());
  }
  if (gt.value("format", "") != "geoloc-synthetic-scene") throw InputError(path, "format", gt.value("format", "(missing)"), "expected geoloc-synthetic-scene");
  if (gt.value("version", "").rfind("1.", 0) != 0) throw InputError(path, "version", gt.value("version", ""), "expected 1.x");
  MapPackage m;
  try {
    m.title = "ground truth of synthetic scene " + scene_dir;
    const auto& g = gt.at("georeference");
    const auto& q = g.at("crs_from_map").at("qvec_wxyz");
    const auto& t = g.at("crs_from_map").at("tvec");
    m.georeference = Georeference(Crs::Parse(g.at("crs").get<std::string>()),
                                  Sim3d(g.at("crs_from_map").at("scale").get<double>(),
                                        QuaternionFromWxyz({q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>()}),
                                        {t[0].get<double>(), t[1].get<double>(), t[2].get<double>()}),
                                  Geodetic{g.at("enu_origin").at("lat_deg").get<double>(), g.at("enu_origin").at("lon_deg").get<double>(),
                                           g.at("enu_origin").at("h_m").get<double>()});
    m.georeference_quality.method = "ground-truth";
    for (const auto& w : gt.at("walls")) {
      VerticalPlane p;
      p.id = w.at("id").get<int>();
      p.normal = {w.at("normal")[0].get<double>(), w.at("normal")[1].get<double>()};
      p.offset_m = w.at("offset").get<double>();
      p.a = {w.at("a")[0].get<double>(), w.at("a")[1].get<double>()};
      p.b = {w.at("b")[0].get<double>(), w.at("b")[1].get<double>()};
      const double za = w.at("z_bottom_a").get<double>(), zb = w.at("z_bottom_b").get<double>();
      p.z_min_m = std::min(za, zb);
      p.z_max_m = w.at("z_top").get<double>();
      p.source = "ground-truth";
      p.outward = true;  // the scene's wall normals point out of their buildings
      m.planes.push_back(p);
      PlaneOutline o;
      o.plane_id = p.id;
      o.ring = {{p.a.x(), p.a.y(), za}, {p.b.x(), p.b.y(), zb}, {p.b.x(), p.b.y(), p.z_max_m}, {p.a.x(), p.a.y(), p.z_max_m}};
      m.outlines.push_back(o);
    }
    double total_area = 0;
    for (const auto& l : gt.at("height_levels")) total_area += l.at("wall_area_m2").get<double>();
    int lid = 0;
    for (const auto& l : gt.at("height_levels")) {
      m.levels.push_back(HeightLevel{lid++, l.at("z").get<double>(), total_area > 0 ? l.at("wall_area_m2").get<double>() / total_area : 0.0});
    }
    // Segments: every wall whose height range reaches the level (seed 000, section 4.1).
    int sid = 0;
    for (const HeightLevel& l : m.levels) {
      for (const VerticalPlane& p : m.planes) {
        if (p.z_min_m <= l.z_m + 1e-6 && p.z_max_m >= l.z_m - 1e-6) m.segments.push_back(LevelSegment{sid++, l.id, p.id, p.a, p.b});
      }
    }
    int cid = 0;
    for (const auto& c : gt.at("corners")) {
      const Eigen::Vector3d pt(c.at("point")[0].get<double>(), c.at("point")[1].get<double>(), c.at("point")[2].get<double>());
      LevelCorner corner;
      corner.id = cid++;
      corner.point = pt;
      for (const HeightLevel& l : m.levels) {
        if (std::abs(l.z_m - pt.z()) < 1e-3) corner.level_id = l.id;
      }
      for (const LevelSegment& s : m.segments) {
        if (s.level_id != corner.level_id) continue;
        if ((s.a - pt.head<2>()).norm() < 1e-3 || (s.b - pt.head<2>()).norm() < 1e-3) {
          (corner.segment_a < 0 ? corner.segment_a : corner.segment_b) = s.id;
        }
      }
      m.corners.push_back(corner);
    }
    std::map<std::string, Camera> cameras;
    for (const auto& [name, c] : gt.at("cameras").items()) {
      Camera cam;
      cam.model_id = CameraModelFromName(c.at("model").get<std::string>());
      cam.width = c.at("width").get<int>();
      cam.height = c.at("height").get<int>();
      cam.params = c.at("params").get<std::vector<double>>();
      cameras[name] = cam;
    }
    int iid = 0;
    for (const auto& im : gt.at("images")) {
      if (im.at("kind").get<std::string>() != "street-prior") continue;
      PriorImage p;
      p.id = iid++;
      p.name = im.at("file").get<std::string>();
      p.camera = cameras.at(im.at("camera").get<std::string>());
      const auto& pq = im.at("cam_from_map").at("qvec_wxyz");
      const auto& pt = im.at("cam_from_map").at("tvec");
      p.cam_from_map = Rigid3d(QuaternionFromWxyz({pq[0].get<double>(), pq[1].get<double>(), pq[2].get<double>(), pq[3].get<double>()}),
                               {pt[0].get<double>(), pt[1].get<double>(), pt[2].get<double>()});
      const std::string file = (fs::path(scene_dir) / p.name).string();
      if (fs::exists(file)) p.image_sha256 = FileSha256(file);
      m.images.push_back(p);
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path, "ground truth", "", std::string("unexpected structure: ") + e.what());
  }
  m.provenance.push_back(MakeProvenanceOfFiles("all layers (synthetic ground truth, not built from sensor data)",
                                    {{"scene", scene_dir}}, {path}));
  return m;
}

// ---------------------------------------------------------------------------------------------------------------
// info

void PrintInfo(const std::string& path, const MapPackage& m, std::ostream& out) {
  out << "map package: " << path << "\n";
  out << "  format: " << m.format_major << "." << m.format_minor << "\n";
  out << "  revision: " << m.revision << (m.parent_revision.empty() ? "" : "\n  parent revision: " + m.parent_revision) << "\n";
  if (!m.title.empty()) out << "  title: " << m.title << "\n";
  const Georeference& g = m.georeference;
  out << "  CRS: " << g.crs().ToString() << " (" << g.crs().Name() << ")\n";
  Eigen::AlignedBox3d box;
  for (const VerticalPlane& p : m.planes) {
    box.extend(Eigen::Vector3d(p.a.x(), p.a.y(), p.z_min_m));
    box.extend(Eigen::Vector3d(p.b.x(), p.b.y(), p.z_max_m));
  }
  for (const PriorImage& im : m.images) box.extend(im.cam_from_map.InverseTranslation());
  out << std::fixed << std::setprecision(3);
  if (!box.isEmpty()) {
    out << "  extent (map, m): x " << box.min().x() << " .. " << box.max().x() << ", y " << box.min().y() << " .. "
        << box.max().y() << ", z " << box.min().z() << " .. " << box.max().z() << "\n";
    if (g.IsGeoreferenced()) {
      // The map frame may be turned against north: take the extremes over the box's eight corners.
      double lat0 = 90, lat1 = -90, lon0 = 540, lon1 = -540;
      for (int k = 0; k < 8; ++k) {
        const Geodetic c = g.GeodeticFromMap(box.corner(static_cast<Eigen::AlignedBox3d::CornerType>(k)));
        lat0 = std::min(lat0, c.lat_deg), lat1 = std::max(lat1, c.lat_deg);
        lon0 = std::min(lon0, c.lon_deg), lon1 = std::max(lon1, c.lon_deg);
      }
      out << std::setprecision(7) << "  extent (WGS84): lat " << lat0 << " .. " << lat1 << ", lon " << lon0 << " .. " << lon1
          << std::setprecision(3) << "\n";
    }
  }
  const GeoreferenceQuality& q = m.georeference_quality;
  out << "  georeference: " << q.method;
  if (q.num_points > 0) out << ", " << q.num_inliers << "/" << q.num_points << " points, RMS " << q.rms_m << " m";
  out << "\n";
  size_t kp = 0, kp3 = 0;
  for (const ImageKeypoints& k : m.keypoints) {
    kp += k.keypoints.size();
    kp3 += k.NumWithPoint();
  }
  const auto outward = std::count_if(m.planes.begin(), m.planes.end(), [](const VerticalPlane& p) { return p.outward; });
  out << "  layers: " << m.planes.size() << " vertical planes (" << outward << " with their outer side known), " << m.outlines.size() << " outlines, " << m.levels.size()
      << " height levels, " << m.segments.size() << " segments, " << m.corners.size() << " corners, " << m.images.size()
      << " prior images, " << kp << " keypoints (" << kp3 << " with 3D points)\n";
  for (const HeightLevel& l : m.levels) out << "    level " << l.id << ": z " << l.z_m << " m, weight " << l.weight << "\n";
  out << "  provenance:\n";
  for (const LayerProvenance& p : m.provenance) out << "    " << p.layer << ": " << p.tool << " at " << p.time_utc << ": " << p.command_line << "\n";
}

// ---------------------------------------------------------------------------------------------------------------
// export through GDALVectorTranslate (the library behind ogr2ogr).

const std::set<std::string> kGisLayers = {"vertical_planes", "outlines", "segments", "corners", "prior_images", "keypoint_points"};

int RunExport(const std::string& map_path, const std::string& layer, const std::string& format, const std::string& out_path,
              const std::string& crs_text) {
  ReadMapPackage(map_path, MapReadOptions{false, true});  // validate first
  if (!kGisLayers.count(layer)) {
    std::string names;
    for (const std::string& l : kGisLayers) names += (names.empty() ? "" : ", ") + l;
    throw InputError("--layer", "layer", layer, "expected one of " + names);
  }
  static const std::map<std::string, std::string> kDrivers = {{"GeoJSON", "GeoJSON"}, {"KML", "KML"}, {"GPKG", "GPKG"},
                                                              {"Shapefile", "ESRI Shapefile"}, {"CSV", "CSV"}};
  const auto drv = kDrivers.find(format);
  if (drv == kDrivers.end()) throw InputError("--format", "format", format, "expected GeoJSON, KML, GPKG, Shapefile or CSV");
  std::string t_srs;
  if (!crs_text.empty()) {
    const Crs target = Crs::Parse(crs_text, "--crs");
    if (target.ProjString().empty()) throw InputError("--crs", "CRS", crs_text, "expected a CRS with an EPSG code");
    t_srs = target.ProjString();
    if (target.kind() == Crs::Kind::kGeodetic) t_srs = "EPSG:4326";
  } else if (format == "KML") {
    t_srs = "EPSG:4326";  // KML is always WGS84
  }
  GDALAllRegister();
  GDALDatasetH src = GDALOpenEx(map_path.c_str(), GDAL_OF_VECTOR | GDAL_OF_READONLY, nullptr, nullptr, nullptr);
  if (!src) throw InputError(map_path, "file", map_path, std::string("GDAL cannot open it: ") + CPLGetLastErrorMsg());
  std::vector<std::string> args = {"-f", drv->second};
  // Binary columns (map-frame BLOBs) have no place in GIS exports: select the other fields.
  if (OGRLayerH lyr = GDALDatasetGetLayerByName(src, layer.c_str())) {
    OGRFeatureDefnH defn = OGR_L_GetLayerDefn(lyr);
    std::string select;
    for (int i = 0; i < OGR_FD_GetFieldCount(defn); ++i) {
      OGRFieldDefnH f = OGR_FD_GetFieldDefn(defn, i);
      if (OGR_Fld_GetType(f) == OFTBinary) continue;
      select += (select.empty() ? "" : ",") + std::string(OGR_Fld_GetNameRef(f));
    }
    args.insert(args.end(), {"-select", select});
  }
  if (!t_srs.empty()) args.insert(args.end(), {"-t_srs", t_srs});
  if (format == "CSV") args.insert(args.end(), {"-lco", "GEOMETRY=AS_WKT"});
  args.push_back(layer);
  try {
    VectorTranslateAtomically(src, args, out_path, format);
  } catch (...) {
    GDALClose(src);
    throw;
  }
  GDALClose(src);
  GEOLOC_LOG(kInfo) << "exported " << layer << " of " << map_path << " to " << out_path << " (" << format
                    << (t_srs.empty() ? "" : ", " + t_srs) << ")";
  return cli::kExitOk;
}

// ---------------------------------------------------------------------------------------------------------------
// georef from ground control points

struct GeorefOptions {
  std::string map, out, gcp, gcp_crs = "WGS84", map_crs, columns;
  std::string gps_csv;     // name,lat,lon,h[,sigma_m] of prior images
  std::string gps_images;  // directory of the prior images: their EXIF GPS
  std::optional<double> threshold_m, max_rms_m;
};

// Corresponding points for the fit: map coordinates and surveyed coordinates in the surveyed CRS's order.
struct Correspondences {
  std::string source;  // file or directory, for messages
  std::vector<std::string> names;
  std::vector<Eigen::Vector3d> map;
  std::vector<Eigen::Vector3d> surveyed;  // (lat, lon, h) or (E, N, h)
  std::vector<double> weights;            // empty: all 1
};

Correspondences FromControlPoints(const GeorefOptions& o, const Crs& gcp_crs) {
  const CsvTable t = ReadCsvFile(o.gcp);
  const int cx = t.RequireColumn({"x", "map_x"}), cy = t.RequireColumn({"y", "map_y"}), cz = t.RequireColumn({"z", "map_z"});
  std::vector<int> sc;
  if (!o.columns.empty()) {
    std::stringstream ss(o.columns);
    std::string name;
    while (std::getline(ss, name, ',')) sc.push_back(t.RequireColumn({name}));
    if (sc.size() != 3) throw InputError("--columns", "columns", o.columns, "expected 3 column names");
  } else if (gcp_crs.IsGeographic()) {
    sc = {t.RequireColumn({"lat", "latitude"}), t.RequireColumn({"lon", "longitude", "lng"}), t.RequireColumn({"h_ellipsoidal", "h", "height", "alt"})};
  } else {
    sc = {t.RequireColumn({"E", "easting"}), t.RequireColumn({"N", "northing"}), t.RequireColumn({"h", "height", "elevation"})};
  }
  const int cn = t.FindColumn("name");
  Correspondences c;
  c.source = o.gcp;
  ErrorCollector errors(o.gcp);
  for (size_t r = 0; r < t.rows.size(); ++r) {
    try {
      c.map.emplace_back(t.GetDouble(r, cx), t.GetDouble(r, cy), t.GetDouble(r, cz));
      c.surveyed.emplace_back(t.GetDouble(r, sc[0]), t.GetDouble(r, sc[1]), t.GetDouble(r, sc[2]));
      c.names.push_back(cn >= 0 ? t.rows[r][static_cast<size_t>(cn)] : "line " + std::to_string(t.line_numbers[r]));
    } catch (const InputError& e) {
      errors.Add("line " + std::to_string(t.line_numbers[r]), "", e.what());
    }
  }
  errors.ThrowIfAny();
  return c;
}

// GPS positions of the map's prior images (camera centres), like COLMAP's model_aligner, weighted by 1/sigma^2.
Correspondences FromGps(const GeorefOptions& o, const MapPackage& m) {
  Correspondences c;
  std::map<std::string, const PriorImage*> by_name;
  for (const PriorImage& im : m.images) by_name[im.name] = &im;
  auto add = [&](const std::string& name, double lat, double lon, double h, double sigma) {
    const auto it = by_name.find(name);
    if (it == by_name.end()) return false;
    c.names.push_back(name);
    c.map.push_back(it->second->cam_from_map.InverseTranslation());
    c.surveyed.emplace_back(lat, lon, h);
    c.weights.push_back(1.0 / (sigma * sigma));
    return true;
  };
  if (!o.gps_csv.empty()) {
    c.source = o.gps_csv;
    const CsvTable t = ReadCsvFile(o.gps_csv);
    const int cn = t.RequireColumn({"name", "image"}), ca = t.RequireColumn({"lat", "latitude"}), cb = t.RequireColumn({"lon", "longitude"});
    const int ch = t.RequireColumn({"h", "height", "alt", "altitude"}), cs = t.FindColumn("sigma_m");
    int unknown = 0;
    for (size_t r = 0; r < t.rows.size(); ++r) {
      const double sigma = cs >= 0 ? t.GetDouble(r, cs) : 5.0;
      if (!(sigma > 0)) throw InputError(o.gps_csv + ":" + std::to_string(t.line_numbers[r]), "sigma_m", FormatValue(sigma), "expected > 0 metres");
      if (!add(t.rows[r][static_cast<size_t>(cn)], t.GetDouble(r, ca), t.GetDouble(r, cb), t.GetDouble(r, ch), sigma)) ++unknown;
    }
    if (unknown) GEOLOC_LOG(kWarning) << o.gps_csv << ": " << unknown << " rows name no prior image of the map (ignored)";
  } else {
    c.source = o.gps_images;
    int missing = 0;
    for (const PriorImage& im : m.images) {
      const std::string file = (fs::path(o.gps_images) / im.name).string();
      if (!fs::exists(file)) {
        ++missing;
        continue;
      }
      const ImageGeoTags tags = ReadImageGeoTags(file);
      // A 7-DoF fit needs all three coordinates: a fix without altitude is left out, not given a made-up height.
      if (!tags.gps_lat_deg || !tags.gps_lon_deg || !tags.gps_altitude_m) {
        ++missing;
        continue;
      }
      add(im.name, *tags.gps_lat_deg, *tags.gps_lon_deg, *tags.gps_altitude_m, tags.gps_horizontal_error_m.value_or(5.0));
    }
    if (missing) GEOLOC_LOG(kWarning) << o.gps_images << ": " << missing << " of " << m.images.size() << " prior images have no file or no EXIF GPS latitude, longitude and altitude (ignored)";
  }
  return c;
}

int RunGeoref(const GeorefOptions& o) {
  const bool gps = !o.gps_csv.empty() || !o.gps_images.empty();
  if (gps == !o.gcp.empty() || (!o.gps_csv.empty() && !o.gps_images.empty())) {
    throw InputError("georef", "--gcp / --gps / --gps-from-exif", "", "give exactly one of --gcp, --gps and --gps-from-exif");
  }
  MapPackage m = ReadMapPackage(o.map);
  const Crs gcp_crs = gps ? Crs::Geodetic() : Crs::Parse(o.gcp_crs, "--gcp-crs");
  const Correspondences c = gps ? FromGps(o, m) : FromControlPoints(o, gcp_crs);
  // A free-SfM map has no scale: the fit's scale is then the map's, and the map is rescaled to metres below.
  const bool unscaled = MapFrameIsUnscaled(m);
  if (unscaled) GEOLOC_LOG(kInfo) << o.map << ": the map frame has no scale (free SfM): the fit's scale makes it metric";
  // GPS is good to metres, surveyed control points to centimetres.
  const double threshold = o.threshold_m.value_or(gps ? 15.0 : 0.5);
  const double max_rms = o.max_rms_m.value_or(gps ? 10.0 : 0.25);
  // The map's CRS: given, the surveyed projected CRS, or the UTM zone of the first point.
  auto default_crs = [&](bool swapped) {
    if (!o.map_crs.empty()) return Crs::Parse(o.map_crs, "--map-crs");
    if (!gcp_crs.IsGeographic()) return gcp_crs;
    if (c.surveyed.empty()) throw InputError(c.source, "points", "0", "no usable points");
    const double lat = swapped ? c.surveyed[0].y() : c.surveyed[0].x(), lon = swapped ? c.surveyed[0].x() : c.surveyed[0].y();
    CheckGeodetic(Geodetic{lat, lon, 0}, c.source + ": " + c.names[0]);
    return Crs::Utm(StandardUtmZone(lat, lon), lat >= 0);
  };
  struct Attempt {
    Crs crs;
    std::vector<Eigen::Vector3d> dst;
    SimilarityFitResult fit;
    std::string why;
  };
  // Fits with the surveyed coordinates read in the given order; `why` says which sanity check failed.
  auto attempt = [&](bool swapped) {
    Attempt a;
    a.crs = default_crs(swapped);
    const CrsTransformer to_map_crs(gcp_crs, a.crs);
    ErrorCollector errors(c.source);
    for (size_t i = 0; i < c.surveyed.size(); ++i) {
      Eigen::Vector3d p = c.surveyed[i];
      if (swapped) std::swap(p.x(), p.y());
      try {
        a.dst.push_back(to_map_crs.Transform(p));
      } catch (const InputError& e) {
        errors.Add(c.names[i], "", e.what());
      }
    }
    errors.ThrowIfAny();
    SimilarityFitOptions fo;
    fo.inlier_threshold_m = threshold;
    a.fit = FitSimilarityRansac(c.map, a.dst, c.weights, fo);
    const double s = a.fit.target_from_source.scale;
    if (!a.fit.success) {
      a.why = "no consistent similarity: " + a.fit.reason;
    } else if (!unscaled && (s < 0.5 || s > 2.0)) {  // a map in metres maps to a CRS in metres with a scale near 1
      a.why = "scale " + FormatValue(s) + " is implausible for a map in metres (expected about 1)";
    } else if (a.fit.rms_m > max_rms) {
      a.why = "RMS residual " + FormatValue(a.fit.rms_m) + " m is above --max-rms " + FormatValue(max_rms) + " m";
    } else if (a.fit.num_inliers < std::max(3, static_cast<int>(0.5 * static_cast<double>(c.map.size()) + 0.5))) {
      a.why = "only " + std::to_string(a.fit.num_inliers) + " of " + std::to_string(c.map.size()) + " points agree";
    }
    return a;
  };
  const Attempt a = attempt(false);
  const SimilarityFitResult& fit = a.fit;
  std::cout << (gps ? "GPS positions: " : "control points: ") << c.map.size() << ", map CRS " << a.crs.ToString() << " ("
            << a.crs.Name() << ")\n";
  std::cout << std::fixed << std::setprecision(4);
  nlohmann::ordered_json residuals = nlohmann::ordered_json::array();
  for (size_t i = 0; i < c.map.size(); ++i) {
    std::cout << "  " << std::setw(12) << std::left << c.names[i] << std::right << " residual " << std::setw(10)
              << fit.residuals_m[i] << " m" << (fit.success && !fit.inliers[i] ? "  REJECTED" : "") << "\n";
    residuals.push_back({{"name", c.names[i]}, {"residual_m", fit.residuals_m[i]}, {"inlier", static_cast<bool>(fit.inliers[i])}});
  }
  if (fit.success) {
    std::cout << "fit: " << fit.num_inliers << "/" << c.map.size() << " inliers, RMS " << fit.rms_m << " m, scale "
              << std::setprecision(8) << fit.target_from_source.scale << std::setprecision(4) << "\n";
  }
  if (!a.why.empty()) {
    std::string hint;
    if (gcp_crs.IsGeographic()) {
      // The classic mistake: latitude and longitude swapped. If the swapped reading fits, say so.
      try {
        if (attempt(true).why.empty()) hint = "; latitude and longitude look swapped: read as (lon, lat) the points fit";
      } catch (const InputError&) {
      }
    }
    if (hint.empty()) hint = "; are the points in " + gcp_crs.ToString() + " and the map coordinates right?";
    throw InputError(c.source, gps ? "GPS positions" : "control points", std::to_string(c.map.size()) + " points", a.why + hint);
  }
  m.parent_revision = m.revision;
  Sim3d crs_from_map = fit.target_from_source;
  nlohmann::ordered_json params = {{"method", gps ? "gps" : "gcp"}, {"surveyed_crs", gcp_crs.ToString()},
                                   {"map_crs", a.crs.ToString()}, {"threshold_m", threshold}, {"max_rms_m", max_rms}};
  if (unscaled) {
    // Metres from here on: scale the map frame itself, so that the georeference is rigid as for any other map.
    const double scale = crs_from_map.scale;
    const std::string index_checksum_before = m.descriptor_index ? m.descriptor_index->keypoints_sha256 : "";
    const bool index_current = m.descriptor_index && index_checksum_before == KeypointsLayerChecksum(m);
    ScaleMapFrame(scale, &m);
    // The stored descriptor index indexes the same descriptors of the same keypoints: still valid.
    if (index_current) m.descriptor_index->keypoints_sha256 = KeypointsLayerChecksum(m);
    crs_from_map.scale = 1.0;
    params["map_scaled_by"] = scale;
    std::cout << "the map frame was scaled by " << std::setprecision(8) << scale << std::setprecision(4) << " to metres\n";
  }
  m.georeference = Georeference(a.crs, crs_from_map);
  m.georeference_quality.method = gps ? "gps" : "gcp";
  m.georeference_quality.num_points = static_cast<int>(c.map.size());
  m.georeference_quality.num_inliers = fit.num_inliers;
  m.georeference_quality.rms_m = fit.rms_m;
  m.georeference_quality.residuals_json = residuals.dump();
  m.provenance.push_back(MakeProvenanceOfFiles("georeference", params,
                                    fs::is_regular_file(c.source) ? std::vector<std::string>{c.source} : std::vector<std::string>{}));
  const std::string out = o.out.empty() ? o.map : o.out;
  WriteMapPackage(out, &m);
  std::cout << "wrote " << out << " revision " << m.revision << "\n";
  return cli::kExitOk;
}

}  // namespace

void AddPackageCommands(CLI::App& app) {

  auto scene = std::make_shared<std::string>(), out = std::make_shared<std::string>();
  CLI::App* imp = app.add_subcommand("import-synthetic", "Write the exact map of a geoloc-synth scene from its ground truth "
                                                         "(planes, outlines, levels, segments, corners, prior street images "
                                                         "with true poses; no keypoints). An oracle map for testing localizers: "
                                                         "it is not built from the scans");
  imp->add_option("--scene", *scene, "geoloc-synth output directory")->required()->check(CLI::ExistingDirectory);
  imp->add_option("--out", *out, "Map package to write (.gpkg)")->required();
  cli::SetRun(imp, [scene, out] {
    MapPackage m = MapFromSyntheticScene(*scene);
    WriteMapPackage(*out, &m);
    std::cout << "wrote " << *out << " revision " << m.revision << ": " << m.planes.size() << " planes, " << m.levels.size()
              << " levels, " << m.segments.size() << " segments, " << m.corners.size() << " corners, " << m.images.size()
              << " prior images\n";
    return cli::kExitOk;
  });

  auto info_path = std::make_shared<std::string>();
  CLI::App* info = app.add_subcommand("info", "Describe a map package: version, revision, CRS, extent, layers, georeference, provenance");
  info->add_option("map", *info_path, "Map package (.gpkg)")->required()->check(CLI::ExistingFile);
  cli::SetRun(info, [info_path] {
    PrintInfo(*info_path, ReadMapPackage(*info_path), std::cout);
    return cli::kExitOk;
  });

  auto val_path = std::make_shared<std::string>();
  CLI::App* val = app.add_subcommand("validate", "Check a map package: SQLite integrity, schema, version, checksums, references");
  val->add_option("map", *val_path, "Map package (.gpkg)")->required()->check(CLI::ExistingFile);
  cli::SetRun(val, [val_path] {
    const MapPackage m = ReadMapPackage(*val_path);
    std::cout << *val_path << ": valid geoloc map package " << m.format_major << "." << m.format_minor << ", revision " << m.revision << "\n";
    return cli::kExitOk;
  });

  auto up_path = std::make_shared<std::string>();
  CLI::App* up = app.add_subcommand("upgrade", "Migrate a map package to the format version this geoloc writes");
  up->add_option("map", *up_path, "Map package (.gpkg), rewritten in place atomically")->required()->check(CLI::ExistingFile);
  cli::SetRun(up, [up_path] {
    const std::string version = ReadMapFormatVersion(*up_path);
    const std::string ours = std::to_string(kMapFormatMajor) + "." + std::to_string(kMapFormatMinor);
    MapPackage m = ReadMapPackage(*up_path);  // refuses newer majors with a clear error
    if (version == ours) {
      std::cout << *up_path << ": already at format " << ours << ", nothing to do\n";
      return cli::kExitOk;
    }
    m.parent_revision = m.revision;
    WriteMapPackage(*up_path, &m);
    std::cout << *up_path << ": upgraded from format " << version << " to " << ours << ", revision " << m.revision << "\n";
    if (version == "1.0" || version == "1.1") {
      std::cout << "  its walls' outer sides stay unknown (format 1.2 stores them; `geoloc-map build` orients walls from the scans)\n";
    }
    return cli::kExitOk;
  });

  struct ExportArgs {
    std::string map, layer, format, out, crs;
  };
  auto ex = std::make_shared<ExportArgs>();
  CLI::App* exp = app.add_subcommand("export", "Export a GIS layer of a map package to GeoJSON, KML, GPKG, Shapefile or CSV (through GDAL)");
  exp->add_option("map", ex->map, "Map package (.gpkg)")->required()->check(CLI::ExistingFile);
  exp->add_option("--layer", ex->layer, "vertical_planes, outlines, segments, corners, prior_images or keypoint_points")->required();
  exp->add_option("--format", ex->format, "GeoJSON, KML, GPKG, Shapefile or CSV")->required();
  exp->add_option("--out", ex->out, "Output file (a directory for Shapefile), written atomically")->required();
  exp->add_option("--crs", ex->crs, "Target CRS (EPSG:<code>, UTM:<zone><N|S>, WGS84); default: the map's (KML: WGS84)");
  cli::SetRun(exp, [ex] { return RunExport(ex->map, ex->layer, ex->format, ex->out, ex->crs); });

  auto go = std::make_shared<GeorefOptions>();
  CLI::App* geo = app.add_subcommand("georef", "Georeference a map from ground control points or GPS positions of its prior "
                                               "images: a robust 7-DoF similarity (RANSAC + Umeyama, weighted) with per-point "
                                               "residuals and sanity checks");
  geo->add_option("--map", go->map, "Map package (.gpkg)")->required()->check(CLI::ExistingFile);
  geo->add_option("--gcp", go->gcp, "CSV with map coordinates x,y,z (m) and surveyed coordinates (lat,lon,h or E,N,h)")->check(CLI::ExistingFile);
  geo->add_option("--gps", go->gps_csv, "CSV of GPS positions of prior images: name,lat,lon,h[,sigma_m] (WGS84; sigma default 5 m)")->check(CLI::ExistingFile);
  geo->add_option("--gps-from-exif", go->gps_images, "Directory of the prior images: use their EXIF GPS (GPSHPositioningError as sigma, default 5 m)")->check(CLI::ExistingDirectory);
  geo->add_option("--gcp-crs", go->gcp_crs, "CRS of the surveyed coordinates")->capture_default_str();
  geo->add_option("--map-crs", go->map_crs, "CRS to georeference the map in (default: the GCPs' projected CRS, or the UTM zone of the first GCP)");
  geo->add_option("--columns", go->columns, "Surveyed coordinate columns a,b,c (default by CRS kind)");
  geo->add_option("--threshold", go->threshold_m, "Inlier threshold, metres (default 0.5 for control points, 15 for GPS)");
  geo->add_option("--max-rms", go->max_rms_m, "Refuse a fit whose inlier RMS exceeds this, metres (default 0.25 for control points, 10 for GPS)");
  geo->add_option("--out", go->out, "Output package (default: rewrite --map atomically, with the old revision as parent)");
  cli::SetRun(geo, [go] { return RunGeoref(*go); });
}

}  // namespace geoloc::tools
