#include "tools/map/scan_commands.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <nlohmann/json.hpp>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/progress.h"
#include "formats/core/sha256.h"
#include "formats/core/version.h"
#include "formats/geometry/mesh_raycaster.h"
#include "formats/geometry/polygon2.h"
#include "formats/map_package/map_package_io.h"
#include "formats/pointcloud/cloud_file.h"
#include "formats/pointcloud/las.h"
#include "formats/pointcloud/ply.h"
#include "formats/pointcloud/text_cloud.h"
#include "formats/text/csv.h"
#include "mapping/scan_mapping/normals.h"
#include "mapping/scan_mapping/scan_filter.h"
#include "mapping/scan_mapping/scan_mapper.h"
#include "mapping/scan_mapping/station_alignment.h"
#include "tools/common/cli.h"
#include "tools/map/provenance.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;


PointCloud ReadScan(const std::string& path, const std::string& columns) { return ReadPointCloudFile(path, columns); }

struct BuildOptions {
  std::vector<std::string> scans;
  std::string out, scan_crs;
  std::string columns = "x,y,z";  // of text scans
  bool refine_alignment = false;   // GICP of each station against the ones before it
  StationAlignmentOptions alignment;
  ScanMapperOptions mapper;
  ScanFilterOptions filter;
  std::string station_positions;  // CSV file,x,y,z: the scanner position of each scan file, in its coordinates
};

// Scanner positions per scan file (matched by path as given, or by file name).
std::map<std::string, Eigen::Vector3d> ReadStationPositions(const std::string& path) {
  std::map<std::string, Eigen::Vector3d> out;
  if (path.empty()) return out;
  const CsvTable t = ReadCsvFile(path);
  const int f = t.RequireColumn({"file"}), x = t.RequireColumn({"x"}), y = t.RequireColumn({"y"}), z = t.RequireColumn({"z"});
  for (size_t r = 0; r < t.rows.size(); ++r) out[t.rows[r][static_cast<size_t>(f)]] = Eigen::Vector3d(t.GetDouble(r, x), t.GetDouble(r, y), t.GetDouble(r, z));
  return out;
}

int RunBuild(const BuildOptions& o) {
  std::vector<PointCloud> stations;
  const std::map<std::string, Eigen::Vector3d> positions = ReadStationPositions(o.station_positions);
  ScanFilterSummary filtered;
  {
    ProgressReporter progress("reading scans", o.scans.size(), ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "files", ""});
    for (const std::string& f : o.scans) {
      stations.push_back(ReadScan(f, o.columns));
      if (stations.back().size() == 0) GEOLOC_LOG(kWarning) << f << ": the scan is empty";
      if (o.filter.Active()) {
        std::optional<Eigen::Vector3d> station;
        auto it = positions.find(f);
        if (it == positions.end()) it = positions.find(fs::path(f).filename().string());
        if (it != positions.end()) station = it->second;
        const ScanFilterSummary s = FilterScan(f, o.filter, station, &stations.back());
        GEOLOC_LOG(kDebug) << f << ": " << s.BriefReport();
        filtered.input += s.input, filtered.kept += s.kept, filtered.removed_class += s.removed_class;
        filtered.removed_intensity += s.removed_intensity, filtered.removed_range += s.removed_range;
      }
      progress.Add();
    }
  }
  if (o.filter.Active()) {
    std::cout << "filters: " << filtered.BriefReport() << "\n";
    if (filtered.kept == 0) throw InputError(o.scans[0], "filters", "0 points kept", "the class, intensity and range filters removed every point");
  }
  nlohmann::ordered_json corrections = nlohmann::ordered_json::array();
  if (o.refine_alignment && stations.size() > 1) {
    // Align in a local frame (float precision of PCL): shift by the first station's first point.
    const Eigen::Vector3d local = stations[0].size() ? stations[0].xyz[0] : Eigen::Vector3d::Zero();
    for (PointCloud& c : stations)
      for (Eigen::Vector3d& p : c.xyz) p -= local;
    const std::vector<StationCorrection> fixes = AlignStations(&stations, o.alignment);
    for (PointCloud& c : stations)
      for (Eigen::Vector3d& p : c.xyz) p += local;
    std::cout << "station alignment (GICP against the stations before it; " << o.scans[0] << " is the reference):\n";
    std::cout << std::fixed << std::setprecision(4);
    for (const StationCorrection& c : fixes) {
      std::cout << "  " << o.scans[c.station] << ": moved " << c.translation_m << " m, turned " << c.rotation_deg << " deg, RMS "
                << c.rms_before_m << " -> " << c.rms_after_m << " m" << (c.reason == "ok" ? "" : "  (" + c.reason + ")") << "\n";
      const Eigen::Vector4d q = QuaternionToWxyz(c.corrected_from_input.rotation);
      corrections.push_back({{"file", o.scans[c.station]}, {"applied", c.reason == "ok"}, {"translation_m", c.translation_m},
                             {"rotation_deg", c.rotation_deg}, {"rms_before_m", c.rms_before_m}, {"rms_after_m", c.rms_after_m},
                             {"qvec_wxyz", {q[0], q[1], q[2], q[3]}},
                             {"tvec_local", {c.corrected_from_input.translation.x(), c.corrected_from_input.translation.y(), c.corrected_from_input.translation.z()}},
                             {"local_origin", {local.x(), local.y(), local.z()}}});
    }
  }
  PointCloud all;
  for (PointCloud& c : stations) all.xyz.insert(all.xyz.end(), c.xyz.begin(), c.xyz.end());
  stations.clear();
  // Real scans carry UTM/RD coordinates: shift them to a local origin, kept in the georeference.
  Eigen::Vector3d shift = Eigen::Vector3d::Zero();
  double max_abs = 0;
  for (const Eigen::Vector3d& p : all.xyz) max_abs = std::max(max_abs, p.cwiseAbs().maxCoeff());
  if (max_abs > 2000 && !all.xyz.empty()) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& p : all.xyz) mean += p;
    mean /= static_cast<double>(all.xyz.size());
    shift = Eigen::Vector3d(std::floor(mean.x()), std::floor(mean.y()), std::floor(mean.z()));
    for (Eigen::Vector3d& p : all.xyz) p -= shift;
  }
  MapPackage m;
  const ScanMapperSummary sum = BuildScanMap(all, o.mapper, &m);
  std::cout << sum.BriefReport() << "\n";
  const Eigen::Matrix3d r = sum.map_from_scan_rotation;
  if (!o.scan_crs.empty()) {
    // map = R (scan - shift)  =>  scan (CRS) = R^T map + shift
    m.georeference = Georeference(Crs::Parse(o.scan_crs, "--scan-crs"), Sim3d(1.0, Eigen::Quaterniond(Eigen::Matrix3d(r.transpose())), shift));
    m.georeference_quality.method = "scan-crs";
  } else if (shift.norm() > 0) {
    GEOLOC_LOG(kWarning) << "the scan coordinates were shifted by " << shift.transpose() << " m; without --scan-crs the map is not georeferenced";
  }
  const Eigen::Quaterniond q(r);
  nlohmann::ordered_json params = {
      {"voxel_m", o.mapper.voxel_m}, {"normal_method", o.mapper.normal_method}, {"normal_neighbours", o.mapper.normal_neighbours}, {"hough_neighbours", o.mapper.hough_neighbours}, {"region_angle_deg", o.mapper.region_angle_deg},
      {"region_curvature", o.mapper.region_curvature}, {"region_neighbours", o.mapper.region_neighbours},
      {"min_cluster_points", o.mapper.min_cluster_points}, {"wall_normal_tolerance_deg", o.mapper.wall_normal_tolerance_deg},
      {"ransac_threshold_m", o.mapper.ransac_threshold_m}, {"ransac_iterations", o.mapper.ransac_iterations},
      {"min_plane_points", o.mapper.min_plane_points}, {"merge_angle_deg", o.mapper.merge_angle_deg}, {"merge_offset_m", o.mapper.merge_offset_m},
      {"merge_gap_m", o.mapper.merge_gap_m}, {"alpha_m", o.mapper.alpha_m}, {"min_outline_area_m2", o.mapper.min_outline_area_m2}, {"num_levels", o.mapper.num_levels},
      {"level_bin_m", o.mapper.level_bin_m}, {"min_level_weight", o.mapper.min_level_weight}, {"level_tolerance_m", o.mapper.level_tolerance_m}, {"corner_max_gap_m", o.mapper.corner_max_gap_m},
      {"seed", o.mapper.seed}, {"outlier_neighbours", o.mapper.outlier_neighbours}, {"outlier_std_ratio", o.mapper.outlier_std_ratio},
      {"filter", {{"classes", o.filter.classes}, {"min_intensity", o.filter.min_intensity}, {"max_intensity", o.filter.max_intensity},
                  {"min_range_m", o.filter.min_range_m}, {"max_range_m", o.filter.max_range_m}, {"station_positions", o.station_positions}}}, {"scan_crs", o.scan_crs}, {"plane_detector", o.mapper.plane_detector}, {"estimate_vertical", o.mapper.estimate_vertical},
      {"map_from_scan", {{"qvec_wxyz", {q.w(), q.x(), q.y(), q.z()}}, {"shift_subtracted_first", {shift.x(), shift.y(), shift.z()}}}},
      {"vertical_tilt_deg", sum.vertical_normals.tilt_deg}, {"station_corrections", corrections}};
  nlohmann::ordered_json inputs = nlohmann::ordered_json::array();
  for (const std::string& f : o.scans) inputs.push_back({{"file", f}, {"bytes", fs::file_size(f)}, {"sha256", FileSha256(f)}});
  m.provenance.push_back(MakeProvenance("vertical_planes, outlines, height_levels, segments, corners", params, inputs));
  m.title = "map from " + std::to_string(o.scans.size()) + " laser scans";
  WriteMapPackage(o.out, &m);
  std::cout << "wrote " << o.out << " revision " << m.revision << ": " << m.planes.size() << " planes, " << m.levels.size()
            << " levels, " << m.segments.size() << " segments, " << m.corners.size() << " corners\n";
  return cli::kExitOk;
}

// ---------------------------------------------------------------------------------------------------------------
// Evaluation against a synthetic scene's ground truth (the scans must be that scene's, unshifted).

double Angle(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return std::acos(std::min(1.0, std::abs(a.dot(b)))) * 180.0 / M_PI; }

// A true wall of a geoloc-synth scene (scene.json "walls"; docs/formats/synthetic-scene.md).
struct TrueWall {
  Eigen::Vector2d a, b, n;  // footprint ends and outward normal, map xy
  double offset = 0;        // n . p on the wall plane
  double zb_a = 0, zb_b = 0, zt = 0;
  double zb() const { return std::min(zb_a, zb_b); }
};

std::vector<TrueWall> ReadTrueWalls(const nlohmann::json& gt) {
  std::vector<TrueWall> walls;
  for (const auto& w : gt.at("walls")) {
    TrueWall x;
    x.a = {w["a"][0].get<double>(), w["a"][1].get<double>()};
    x.b = {w["b"][0].get<double>(), w["b"][1].get<double>()};
    x.n = {w["normal"][0].get<double>(), w["normal"][1].get<double>()};
    x.offset = w["offset"].get<double>();
    x.zb_a = w["z_bottom_a"].get<double>();
    x.zb_b = w["z_bottom_b"].get<double>();
    x.zt = w["z_top"].get<double>();
    walls.push_back(x);
  }
  return walls;
}

int RunEval(const std::string& map_path, const std::string& scene_dir) {
  const MapPackage m = ReadMapPackage(map_path, MapReadOptions{false, true});
  std::ifstream in((fs::path(scene_dir) / "scene.json").string());
  if (!in) throw InputError(scene_dir, "scene.json", "", "cannot open the ground truth");
  const nlohmann::json gt = nlohmann::json::parse(in);
  // The map frame is the scan frame turned by the vertical correction (recorded in the provenance).
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  for (const LayerProvenance& p : m.provenance) {
    const nlohmann::json j = nlohmann::json::parse(p.parameters_json, nullptr, false);
    if (j.is_object() && j.contains("map_from_scan")) {
      const auto& q = j["map_from_scan"]["qvec_wxyz"];
      r = Eigen::Quaterniond(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>()).toRotationMatrix();
      const auto& s = j["map_from_scan"]["shift_subtracted_first"];
      if (s[0].get<double>() != 0 || s[1].get<double>() != 0 || s[2].get<double>() != 0) {
        throw InputError(map_path, "map_from_scan", "shifted", "the evaluation needs a map built from the scene's own (unshifted) scans");
      }
    }
  }
  // Ground-truth points per wall, from the scene's scans.
  struct Wall : TrueWall {
    int points = 0;
    std::set<std::pair<int, int>> cells;  // observed 20 cm cells (u along the wall, z)
  };
  std::vector<Wall> walls;
  for (const TrueWall& w : ReadTrueWalls(gt)) walls.push_back(Wall{w, 0, {}});
  size_t total_points = 0;
  for (const auto& st : gt.at("scanner").at("stations")) {
    const LasPoints las = ReadLas((fs::path(scene_dir) / st["file"].get<std::string>()).string());
    total_points += las.size();
    for (size_t i = 0; i < las.size(); ++i) {
      if (las.user_data[i] != 1) continue;
      const Eigen::Vector3d& p = las.xyz[i];
      for (Wall& w : walls) {
        const Eigen::Vector2d d = (w.b - w.a).normalized();
        const double u = (p.head<2>() - w.a).dot(d);
        if (std::abs(w.n.dot(p.head<2>()) - w.offset) < 0.05 && u >= 0 && u <= (w.b - w.a).norm() && p.z() >= w.zb() - 0.05 && p.z() <= w.zt + 0.05) {
          ++w.points;
          w.cells.emplace(static_cast<int>(std::floor(u / 0.2)), static_cast<int>(std::floor(p.z() / 0.2)));
          break;
        }
      }
    }
  }
  // Map planes in the scene frame (scan = R^T map) and their outlines in (u along the wall, z).
  const Eigen::Matrix2d r2 = r.topLeftCorner<2, 2>().transpose();
  const auto inside = [](const std::vector<std::vector<Eigen::Vector2d>>& rings, const Eigen::Vector2d& p) {
    for (const auto& poly : rings) {
      if (PointInPolygon(poly, p)) return true;
    }
    return false;
  };
  std::map<int, std::vector<const PlaneOutline*>> outlines_of;  // a plane's outline may have several parts
  for (const PlaneOutline& ol : m.outlines) outlines_of[ol.plane_id].push_back(&ol);
  using Rings = std::vector<std::vector<Eigen::Vector2d>>;
  auto outline_uv = [&](const VerticalPlane& p, const Eigen::Vector2d& origin, const Eigen::Vector2d& d) {
    Rings rings;
    const auto it = outlines_of.find(p.id);
    if (it == outlines_of.end()) return rings;
    for (const PlaneOutline* ol : it->second) {
      std::vector<Eigen::Vector2d> uv;
      for (const Eigen::Vector3d& v : ol->ring) {
        const Eigen::Vector3d s = r.transpose() * v;
        uv.emplace_back(d.dot(s.head<2>() - origin), s.z());
      }
      if (uv.size() >= 3) rings.push_back(std::move(uv));
    }
    return rings;
  };
  int observable = 0, recovered = 0;
  double sum_angle = 0, sum_offset = 0;
  std::vector<bool> used(m.planes.size(), false);
  std::map<int, std::vector<size_t>> walls_of_plane;  // map plane -> recovered true walls
  for (size_t wi = 0; wi < walls.size(); ++wi) {
    const Wall& w = walls[wi];
    if (w.points < 200) continue;
    ++observable;
    const Eigen::Vector2d d = (w.b - w.a).normalized();
    int best = -1;
    double best_cov = 0, best_angle = 0, best_off = 0;
    for (size_t k = 0; k < m.planes.size(); ++k) {
      const VerticalPlane& p = m.planes[k];
      const Eigen::Vector2d n = (r2 * p.normal).normalized();
      const double angle = Angle(n, w.n);
      const Eigen::Vector2d pa = r2 * p.a, pb = r2 * p.b;
      const double off = std::abs(w.n.dot(0.5 * (pa + pb)) - w.offset);
      if (angle > 2.0 || off > 0.2) continue;
      // Coverage of the observed part of the true wall (its 20 cm cells holding scan points) by the plane's
      // alpha-shape outline: occluded parts of a wall are not the mapper's to find.
      const Rings uv = outline_uv(p, w.a, d);
      if (uv.empty()) continue;
      int covered = 0;
      for (const auto& [cu, cz] : w.cells) covered += inside(uv, {0.2 * cu + 0.1, 0.2 * cz + 0.1});
      const double cov = w.cells.empty() ? 0 : static_cast<double>(covered) / static_cast<double>(w.cells.size());
      if (cov > best_cov) best = static_cast<int>(k), best_cov = cov, best_angle = angle, best_off = off;
    }
    if (best >= 0 && best_cov >= 0.5) {
      ++recovered;
      used[static_cast<size_t>(best)] = true;
      walls_of_plane[best].push_back(wi);
      sum_angle += best_angle;
      sum_offset += best_off;
    } else {
      GEOLOC_LOG(kDebug) << "missed wall (" << w.a.transpose() << ") -> (" << w.b.transpose() << "), " << w.points
                         << " points, z " << w.zb() << " .. " << w.zt << (best >= 0 ? ", best coverage " + std::to_string(best_cov) : ", no plane nearby");
    }
  }
  // Line of sight from the stations to a point of a true wall: the walls of the scene as occluders (roofs sit on
  // them), within the scanner's range and elevation limits; the point must face the station.
  TriangleMesh wall_mesh;
  for (const TrueWall& w : walls) {
    const int v = static_cast<int>(wall_mesh.vertices.size());
    wall_mesh.vertices.emplace_back(w.a.x(), w.a.y(), w.zb_a);
    wall_mesh.vertices.emplace_back(w.b.x(), w.b.y(), w.zb_b);
    wall_mesh.vertices.emplace_back(w.b.x(), w.b.y(), w.zt);
    wall_mesh.vertices.emplace_back(w.a.x(), w.a.y(), w.zt);
    wall_mesh.triangles.emplace_back(v, v + 1, v + 2);
    wall_mesh.triangles.emplace_back(v, v + 2, v + 3);
  }
  const MeshRaycaster occluders(std::move(wall_mesh));
  const nlohmann::json& scanner = gt.at("scanner");
  const double max_range = scanner.value("max_range_m", 80.0);
  const double min_elev = scanner.value("min_elevation_deg", -40.0) * M_PI / 180, max_elev = scanner.value("max_elevation_deg", 75.0) * M_PI / 180;
  std::vector<Eigen::Vector3d> stations;
  for (const auto& st : scanner.at("stations")) stations.emplace_back(st["position"][0].get<double>(), st["position"][1].get<double>(), st["position"][2].get<double>());
  const auto visible = [&](const Wall& w, const Eigen::Vector2d& xy, double z) {
    const Eigen::Vector3d x(xy.x(), xy.y(), z);
    for (const Eigen::Vector3d& s : stations) {
      const Eigen::Vector3d ray = x - s;
      const double dist = ray.norm();
      if (dist > max_range || w.n.dot(s.head<2>()) - w.offset <= 0) continue;  // out of range, or behind the wall
      const double elev = std::asin(ray.z() / dist);
      if (elev < min_elev || elev > max_elev) continue;
      if (!occluders.Occluded(s, ray / dist, dist - 0.05)) return true;
    }
    return false;
  };
  // Outline IoU per map plane: its outline against the union of the true wall rectangles it recovered.
  double sum_iou = 0, sum_iou_observed = 0;
  for (const auto& [k, wis] : walls_of_plane) {
    const Wall& w0 = walls[wis[0]];
    const Eigen::Vector2d d = (w0.b - w0.a).normalized();
    const Rings uv = outline_uv(m.planes[static_cast<size_t>(k)], w0.a, d);
    Eigen::AlignedBox2d box;
    for (const auto& ring : uv) {
      for (const Eigen::Vector2d& q : ring) box.extend(q);
    }
    std::vector<Eigen::AlignedBox2d> rects;
    for (size_t wi : wis) {
      const Wall& w = walls[wi];
      const double u0 = d.dot(w.a - w0.a), u1 = d.dot(w.b - w0.a);
      rects.emplace_back(Eigen::Vector2d(std::min(u0, u1), w.zb()), Eigen::Vector2d(std::max(u0, u1), w.zt));
      box.extend(rects.back());
    }
    int inter = 0, uni = 0, inter_obs = 0, uni_obs = 0;
    for (double u = box.min().x() + 0.05; u < box.max().x(); u += 0.1) {
      for (double z = box.min().y() + 0.05; z < box.max().y(); z += 0.1) {
        const bool a = inside(uv, {u, z});
        bool b = false, seen = false;
        for (size_t j = 0; j < rects.size(); ++j) {
          if (!rects[j].contains(Eigen::Vector2d(u, z))) continue;
          b = true;
          seen = seen || visible(walls[wis[j]], w0.a + u * d, z);
        }
        inter += a && b;
        uni += a || b;
        inter_obs += a && seen;
        uni_obs += a || seen;
      }
    }
    const double iou = uni ? static_cast<double>(inter) / uni : 0, iou_obs = uni_obs ? static_cast<double>(inter_obs) / uni_obs : 0;
    GEOLOC_LOG(kDebug) << "plane " << k << ": outline IoU " << iou << " against the true rectangles, " << iou_obs << " against their part in a station's line of sight";
    sum_iou += iou;
    sum_iou_observed += iou_obs;
  }
  int spurious = 0;
  for (size_t k = 0; k < m.planes.size(); ++k) {
    if (!used[k] && m.planes[k].num_points > 0.01 * static_cast<double>(total_points)) ++spurious;
  }
  const size_t matched_planes = walls_of_plane.size();
  // Outer sides (format 1.2): a matched plane's normal, where the mapper says it points out, against its true wall's.
  int sides_known = 0, sides_wrong = 0;
  for (const auto& [k, wis] : walls_of_plane) {
    const VerticalPlane& p = m.planes[static_cast<size_t>(k)];
    if (!p.outward) continue;
    ++sides_known;
    if ((r2 * p.normal).dot(walls[wis[0]].n) < 0) {
      ++sides_wrong;
      GEOLOC_LOG(kDebug) << "plane " << k << ": outer side wrong (true wall (" << walls[wis[0]].a.transpose() << ") -> (" << walls[wis[0]].b.transpose() << "))";
    }
  }
  std::cout << std::fixed << std::setprecision(3);
  std::cout << "| measure | value | target |\n|---|---|---|\n";
  std::cout << "| walls with >= 200 points recovered (outline covers >= 50 % of the observed wall) | " << recovered << "/" << observable << " ("
            << (observable ? 100.0 * recovered / observable : 0.0) << " %) | >= 98 % |\n";
  std::cout << "| mean normal error of recovered walls | " << (recovered ? sum_angle / recovered : 0.0) << " deg | < 0.5 deg |\n";
  std::cout << "| mean offset error | " << (recovered ? 100.0 * sum_offset / recovered : 0.0) << " cm | < 2 cm |\n";
  std::cout << "| mean outline IoU (alpha shape vs the true wall rectangles of its plane) | " << (matched_planes ? sum_iou / matched_planes : 0.0) << " | >= 0.9 |\n";
  std::cout << "| mean outline IoU against the part of those rectangles in line of sight of a station (walls occlude; range, elevation limits) | "
            << (matched_planes ? sum_iou_observed / matched_planes : 0.0) << " | |\n";
  std::cout << "| spurious planes with > 1 % of the points | " << spurious << " | 0 |\n";
  std::cout << "| matched planes with their outer side known (open ground on one side) | " << sides_known << "/" << matched_planes << " | |\n";
  std::cout << "| outer sides wrong | " << sides_wrong << " | 0 |\n";
  int levels_total = 0, levels_found = 0;
  double total_walls = 0;
  for (const auto& l : gt.at("height_levels")) total_walls += l["num_walls"].get<double>();
  for (const auto& l : gt.at("height_levels")) {
    if (l["num_walls"].get<double>() < 0.1 * total_walls) continue;
    ++levels_total;
    double best = 1e9;
    for (const HeightLevel& h : m.levels) best = std::min(best, std::abs(h.z_m - l["z"].get<double>()));
    levels_found += best <= 0.15;
    std::cout << "| level " << l["z"].get<double>() << " m | nearest map level " << (best < 1e8 ? best : -1.0) << " m away | <= 0.15 m |\n";
  }
  std::cout << "| true levels (>= 10 % of walls) found within 0.15 m | " << levels_found << "/" << levels_total << " | all |\n";
  return cli::kExitOk;
}

// PCA against Hough (Boulch & Marlet) normals on a synthetic scene's scans, by the distance of each downsampled wall
// point to the nearest edge of its true wall (building corners, wall tops and feet).
struct NormalsEvalOptions {
  std::string scene;
  double voxel_m = 0.08;
  int normal_k = 16, hough_k = 30, threads = 0;
};

int RunEvalNormals(const NormalsEvalOptions& o) {
  std::ifstream in((fs::path(o.scene) / "scene.json").string());
  if (!in) throw InputError(o.scene, "scene.json", "", "cannot open the ground truth");
  const nlohmann::json gt = nlohmann::json::parse(in);
  std::vector<Eigen::Vector3d> raw;
  for (const auto& st : gt.at("scanner").at("stations")) {
    const LasPoints las = ReadLas((fs::path(o.scene) / st["file"].get<std::string>()).string());
    raw.insert(raw.end(), las.xyz.begin(), las.xyz.end());
  }
  const std::vector<Eigen::Vector3d> pts = VoxelDownsample(raw, o.voxel_m);
  raw.clear();
  auto t0 = std::chrono::steady_clock::now();
  const NeighbourIndex index(pts);
  const NeighbourGraph graph = index.Graph(o.normal_k, o.threads);  // as the mapper: larger Hough neighbourhoods on demand
  const double t_graph = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  NormalOptions no;
  no.neighbours = o.normal_k;
  no.hough_neighbours = o.hough_k;
  no.threads = o.threads;
  std::map<std::string, PointNormals> normals;
  std::map<std::string, double> seconds;
  for (const char* method : {"pca", "hough"}) {
    no.method = method;
    t0 = std::chrono::steady_clock::now();
    normals[method] = EstimateNormals(pts, graph, no, &index);
    seconds[method] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  // The true wall of each point (within 3 cm of its plane, inside its rectangle) and the distance to its edges.
  const double bins[] = {0, 0.1, 0.2, 0.3, 0.5, 1e9};
  std::map<std::string, std::vector<std::vector<double>>> errors;
  for (const char* m : {"pca", "hough"}) errors[m].resize(5);
  const std::vector<TrueWall> walls = ReadTrueWalls(gt);
  for (size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3d& p = pts[i];
    for (const TrueWall& w : walls) {
      const Eigen::Vector2d& n = w.n;
      if (std::abs(n.dot(p.head<2>()) - w.offset) > 0.03) continue;
      const double len = (w.b - w.a).norm(), u = (p.head<2>() - w.a).dot((w.b - w.a) / len);
      const double zb = w.zb(), zt = w.zt;
      if (u < 0 || u > len || p.z() < zb || p.z() > zt) continue;
      const double edge = std::min({u, len - u, p.z() - zb, zt - p.z()});
      size_t bin = 0;
      while (bin + 1 < 5 && edge >= bins[bin + 1]) ++bin;
      for (const char* m : {"pca", "hough"}) {
        const Eigen::Vector3d& e = normals[m].normal[i];
        if (e.squaredNorm() < 0.5) continue;
        errors[m][bin].push_back(std::acos(std::min(1.0, std::abs(e.dot(Eigen::Vector3d(n.x(), n.y(), 0))))) * 180.0 / M_PI);
      }
      break;
    }
  }
  auto quantile = [](std::vector<double> v, double q) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
  };
  std::cout << std::fixed << std::setprecision(2);
  std::cout << pts.size() << " points after " << o.voxel_m << " m voxels; kd-tree and neighbours (k " << o.normal_k << ") " << t_graph
            << " s; normals: PCA (k " << o.normal_k << ") " << seconds["pca"] << " s, Hough (k " << o.hough_k << ", " << no.hough_triplets
            << " triplets where the surface variation is >= " << no.hough_min_curvature << ") " << seconds["hough"] << " s\n";
  std::cout << "| distance to the wall's nearest edge | wall points | PCA median / 90 % error | Hough median / 90 % error |\n|---|---|---|---|\n";
  for (size_t b = 0; b < 5; ++b) {
    std::cout << "| " << bins[b] << (b == 4 ? "+ m" : " - " + std::to_string(bins[b + 1]).substr(0, 4) + " m") << " | " << errors["pca"][b].size() << " | "
              << quantile(errors["pca"][b], 0.5) << " / " << quantile(errors["pca"][b], 0.9) << " deg | " << quantile(errors["hough"][b], 0.5)
              << " / " << quantile(errors["hough"][b], 0.9) << " deg |\n";
  }
  return cli::kExitOk;
}

// Share of the edge length of official building footprints (a GeoJSON of polygons in the map's CRS) that lies within
// `tolerance_m` of a segment of the map, sampled every 0.25 m.
// The map's height levels against the roof heights of an LoD1 CityJSON model (one height per building: the top of
// its block), in the map's CRS heights.
void EvalLod1Heights(const MapPackage& m, const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "file", path, "cannot open for reading");
  const nlohmann::json cj = nlohmann::json::parse(in, nullptr, false);
  if (!cj.is_object() || !cj.contains("CityObjects") || !cj.contains("vertices")) throw InputError(path, "CityJSON", "", "expected CityObjects and vertices");
  Eigen::Vector3d scale(1, 1, 1), translate(0, 0, 0);
  if (cj.contains("transform")) {
    for (int k = 0; k < 3; ++k) scale[k] = cj["transform"]["scale"][k].get<double>(), translate[k] = cj["transform"]["translate"][k].get<double>();
  }
  const auto& verts = cj["vertices"];
  std::vector<double> levels_crs;
  for (const HeightLevel& l : m.levels) {
    // A level is a height in the map frame; in the CRS at the map's centre (the map frame is level).
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const VerticalPlane& p : m.planes) c.head<2>() += 0.5 * (p.a + p.b);
    if (!m.planes.empty()) c /= static_cast<double>(m.planes.size());
    c.z() = l.z_m;
    levels_crs.push_back(m.georeference.CrsFromMap(c).z());
  }
  std::vector<double> roof, ground, dist;
  std::function<void(const nlohmann::json&, double*, double*)> walk = [&](const nlohmann::json& b, double* lo, double* hi) {
    if (b.is_number_integer()) {
      const auto i = b.get<size_t>();
      if (i >= verts.size()) throw InputError(path, "boundaries", std::to_string(i), "vertex index beyond the " + std::to_string(verts.size()) + " vertices");
      const double z = verts[i][2].get<double>() * scale.z() + translate.z();
      *lo = std::min(*lo, z), *hi = std::max(*hi, z);
    } else if (b.is_array()) {
      for (const auto& x : b) walk(x, lo, hi);
    }
  };
  for (const auto& [id, o] : cj["CityObjects"].items()) {
    if (o.value("type", "") != "Building" || !o.contains("geometry")) continue;
    double lo = 1e30, hi = -1e30;
    for (const auto& g : o["geometry"]) walk(g["boundaries"], &lo, &hi);
    if (hi < lo) continue;
    roof.push_back(hi);
    ground.push_back(lo);
    double best = 1e30;
    for (double l : levels_crs) best = std::min(best, std::abs(l - hi));
    dist.push_back(best);
  }
  if (roof.empty()) throw InputError(path, "CityObjects", "0 buildings", "expected Building objects with geometry");
  std::vector<double> sorted = dist;
  std::sort(sorted.begin(), sorted.end());
  auto share = [&](double tol) { return 100.0 * static_cast<double>(std::count_if(dist.begin(), dist.end(), [&](double d) { return d <= tol; })) / static_cast<double>(dist.size()); };
  std::vector<double> rs = roof;
  std::sort(rs.begin(), rs.end());
  std::cout << std::fixed << std::setprecision(2) << "LoD1 model " << path << ": " << roof.size() << " buildings, roof heights " << rs.front() << " .. "
            << rs.back() << " m (median " << rs[rs.size() / 2] << "); map levels (CRS heights):";
  for (double l : levels_crs) std::cout << " " << l;
  std::cout << "\n";
  if (levels_crs.empty()) {
    std::cout << "the map has no height level: no building roof is matched\n";
    return;
  }
  std::cout << "buildings whose LoD1 roof height is within 0.5 m of a map level: " << share(0.5) << " %, within 1 m: " << share(1.0)
            << " %, within 2 m: " << share(2.0) << " %; median distance " << sorted[sorted.size() / 2] << " m\n";
  for (double l : levels_crs) {
    double best = 1e30;
    for (double r : roof) best = std::min(best, std::abs(r - l));
    std::cout << "  map level " << l << " m: nearest LoD1 roof " << best << " m away\n";
  }
}

int RunEvalFootprints(const std::string& map_path, const std::string& footprints, double tolerance_m, const std::string& lod1) {
  const MapPackage m = ReadMapPackage(map_path, MapReadOptions{false, true});
  if (!m.georeference.IsGeoreferenced()) throw InputError(map_path, "georeference", "none", "footprints need a georeferenced map");
  std::ifstream in(footprints);
  if (!in) throw InputError(footprints, "file", footprints, "cannot open for reading");
  const nlohmann::json fc = nlohmann::json::parse(in, nullptr, false);
  if (!fc.is_object() || !fc.contains("features")) throw InputError(footprints, "GeoJSON", "", "expected a FeatureCollection");
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> segs;
  for (const LevelSegment& s : m.segments) {
    segs.emplace_back(m.georeference.CrsFromMap({s.a.x(), s.a.y(), 0}).head<2>(), m.georeference.CrsFromMap({s.b.x(), s.b.y(), 0}).head<2>());
  }
  double total = 0, near = 0;
  int polygons = 0;
  auto dist = [&](const Eigen::Vector2d& p) {
    double best = 1e300;
    for (const auto& [a, b] : segs) best = std::min(best, DistanceToSegment(p, a, b));
    return best;
  };
  std::vector<std::vector<std::vector<Eigen::Vector2d>>> polygons_xy;  // per footprint its rings (outer, holes)
  auto ring = [&](const nlohmann::json& r) {
    polygons_xy.back().emplace_back();
    for (size_t i = 0; i < r.size(); ++i) polygons_xy.back().back().emplace_back(r[i][0].get<double>(), r[i][1].get<double>());
    for (size_t i = 0; i + 1 < r.size(); ++i) {
      const Eigen::Vector2d a(r[i][0].get<double>(), r[i][1].get<double>()), b(r[i + 1][0].get<double>(), r[i + 1][1].get<double>());
      const double len = (b - a).norm();
      const int n = std::max(1, static_cast<int>(std::ceil(len / 0.25)));
      for (int k = 0; k < n; ++k) {
        const Eigen::Vector2d p = a + (b - a) * ((k + 0.5) / n);
        total += len / n;
        if (dist(p) <= tolerance_m) near += len / n;
      }
    }
  };
  for (const auto& f : fc["features"]) {
    const auto& g = f["geometry"];
    if (g.is_null()) continue;
    ++polygons;
    if (g["type"] == "Polygon") {
      polygons_xy.emplace_back();
      for (const auto& r : g["coordinates"]) ring(r);
    } else if (g["type"] == "MultiPolygon") {
      for (const auto& poly : g["coordinates"]) {
        polygons_xy.emplace_back();
        for (const auto& r : poly) ring(r);
      }
    }
  }
  // The walls' outer sides (format 1.2) against the footprints: a plane whose footprint runs along a footprint edge
  // (its middle within the tolerance, parallel within 10 deg) must have the building on its inner side.
  int sides_known = 0, sides_matched = 0, sides_wrong = 0;
  const auto inside = [](const std::vector<std::vector<Eigen::Vector2d>>& rings, const Eigen::Vector2d& p) {
    bool is_in = false;  // even-odd over the rings: a courtyard (a hole) is outside
    for (const auto& r : rings) is_in ^= PointInPolygon(r, p);
    return is_in;
  };
  for (const VerticalPlane& p : m.planes) {
    if (!p.outward) continue;
    ++sides_known;
    const Eigen::Vector2d a = m.georeference.CrsFromMap({p.a.x(), p.a.y(), 0}).head<2>(), b = m.georeference.CrsFromMap({p.b.x(), p.b.y(), 0}).head<2>();
    const Eigen::Vector2d mid = 0.5 * (a + b);
    const Eigen::Vector2d mid_map = 0.5 * (p.a + p.b);
    const Eigen::Vector2d n = (m.georeference.CrsFromMap({mid_map.x() + p.normal.x(), mid_map.y() + p.normal.y(), 0}).head<2>() - mid).normalized();
    const Eigen::Vector2d d = (b - a).normalized();
    for (const auto& rings : polygons_xy) {
      bool along = false;
      for (const auto& r : rings) {
        for (size_t i = 0; i + 1 < r.size() && !along; ++i) {
          const Eigen::Vector2d e = r[i + 1] - r[i];
          along = e.norm() > 0 && std::abs(e.normalized().dot(d)) >= std::cos(10 * M_PI / 180) && DistanceToSegment(mid, r[i], r[i + 1]) <= tolerance_m;
        }
      }
      if (!along) continue;
      ++sides_matched;
      if (inside(rings, mid + 0.5 * n) || !inside(rings, mid - 0.5 * n)) ++sides_wrong;
      break;
    }
  }
  std::cout << std::fixed << std::setprecision(1) << polygons << " footprints, " << total << " m of edges; within "
            << tolerance_m << " m of a map segment: " << near << " m (" << (total > 0 ? 100.0 * near / total : 0.0)
            << " %); the map has " << m.planes.size() << " planes, " << m.segments.size() << " segments\n";
  std::cout << "walls with their outer side known: " << sides_known << "; along a footprint edge: " << sides_matched << ", of them facing into "
            << "the footprint (wrong): " << sides_wrong << "\n";
  if (!lod1.empty()) EvalLod1Heights(m, lod1);
  return cli::kExitOk;
}

}  // namespace

void AddScanCommands(CLI::App& app) {
  auto o = std::make_shared<BuildOptions>();
  CLI::App* build = app.add_subcommand("build", "Build map layers from laser scans (LAS 1.0-1.4 or PLY, already registered in one "
                                                "frame): vertical planes, alpha-shape outlines, height levels, segments, corners");
  build->add_option("--scans", o->scans, "Scan files (.las, .ply, .pcd, .xyz/.pts/.txt/.csv); LAZ must be decompressed first")->required()->check(CLI::ExistingFile);
  build->add_option("--columns", o->columns, "Columns of text scans: x, y, z, intensity, classification or - (skipped)")->capture_default_str();
  build->add_option("--out", o->out, "Map package to write (.gpkg)")->required();
  build->add_option("--scan-crs", o->scan_crs, "CRS of the scan coordinates (EPSG:<code>, UTM:<zone><N|S>); georeferences the map");
  ScanMapperOptions& mo = o->mapper;
  auto vertical = std::make_shared<std::string>("auto");
  build->add_option("--vertical", *vertical, "estimate: turn the scans so that the estimated vertical is z; input: keep their z "
                                             "axis; auto: input when --scan-crs is given (georeferenced heights are vertical), else estimate")
      ->capture_default_str()->check(CLI::IsMember({"auto", "estimate", "input"}));
  build->add_flag("--refine-alignment", o->refine_alignment, "Refine the station-to-station registration with GICP and report the corrections");
  build->add_option("--align-max-distance", o->alignment.max_correspondence_m, "GICP correspondence distance: about the expected misalignment, metres")->capture_default_str();
  build->add_option("--plane-detector", mo.plane_detector, "region-growing (seed 000) or cgal-efficient-ransac (the peer, for comparison)")
      ->capture_default_str()->check(CLI::IsMember({"region-growing", "cgal-efficient-ransac"}));
  build->add_option("--classes", o->filter.classes, "Keep only these ASPRS classes (e.g. 6 = building; default: all)")->delimiter(',');
  build->add_option("--min-intensity", o->filter.min_intensity, "Keep points with intensity >= this (-1: no limit)")->capture_default_str();
  build->add_option("--max-intensity", o->filter.max_intensity, "Keep points with intensity <= this (-1: no limit)")->capture_default_str();
  build->add_option("--min-range", o->filter.min_range_m, "Drop points closer than this to their station, metres (0: no limit; needs --station-positions)")->capture_default_str();
  build->add_option("--max-range", o->filter.max_range_m, "Drop points farther than this from their station, metres (0: no limit; needs --station-positions)")->capture_default_str();
  build->add_option("--station-positions", o->station_positions, "CSV with columns file,x,y,z: the scanner position of each scan file, in its coordinates")->check(CLI::ExistingFile);
  build->add_option("--outlier-k", mo.outlier_neighbours, "Statistical outlier removal on the downsampled points: neighbours (0: off)")->capture_default_str();
  build->add_option("--outlier-std", mo.outlier_std_ratio, "... limit: standard deviations above the mean neighbour distance")->capture_default_str();
  build->add_option("--voxel", mo.voxel_m, "Voxel size of the downsampling, metres")->capture_default_str();
  build->add_option("--normals", mo.normal_method, "pca, or hough: Boulch & Marlet 2012 (randomized Hough over neighbour triplets, "
                    "sharp at building corners)")->capture_default_str()->check(CLI::IsMember({"pca", "hough"}));
  build->add_option("--normal-k", mo.normal_neighbours, "Neighbours of the normals")->capture_default_str();
  build->add_option("--hough-k", mo.hough_neighbours, "Neighbours whose triplets vote (--normals hough)")->capture_default_str();
  build->add_option("--threads", mo.threads, "Threads of the neighbour search and the normals (0: all cores; results do not depend on it)")->capture_default_str();
  build->add_option("--region-angle", mo.region_angle_deg, "tau: normal angle for region growing, degrees")->capture_default_str();
  build->add_option("--min-cluster-points", mo.min_cluster_points, "Smallest region kept (downsampled points)")->capture_default_str();
  build->add_option("--ransac-threshold", mo.ransac_threshold_m, "Point-to-plane inlier distance, metres")->capture_default_str();
  build->add_option("--min-plane-points", mo.min_plane_points, "Smallest plane kept (downsampled points)")->capture_default_str();
  build->add_option("--alpha", mo.alpha_m, "Alpha-shape radius, metres (0: 4 x voxel)")->capture_default_str();
  build->add_option("--min-outline-area", mo.min_outline_area_m2, "Smallest part of a wall's alpha shape kept as an outline, m^2")->capture_default_str();
  build->add_option("--levels", mo.num_levels, "n_s: number of height levels")->capture_default_str();
  build->add_option("--min-level-weight", mo.min_level_weight, "Smallest share of the wall points a level must hold")->capture_default_str();
  build->add_option("--level-bin", mo.level_bin_m, "Bin width of the height histogram, metres")->capture_default_str();
  build->add_option("--seed", mo.seed, "RANSAC seed")->capture_default_str();
  cli::SetRun(build, [o, vertical] {
    o->mapper.estimate_vertical = *vertical == "estimate" || (*vertical == "auto" && o->scan_crs.empty());
    return RunBuild(*o);
  });

  auto map = std::make_shared<std::string>(), scene = std::make_shared<std::string>();
  CLI::App* ev = app.add_subcommand("eval-scan-map", "Compare a map built from a synthetic scene's scans with the scene's ground "
                                                     "truth: wall recall, normal and offset errors, outline IoU, spurious planes, levels");
  ev->add_option("--map", *map, "Map package built by `geoloc-map build` from the scene's scans")->required()->check(CLI::ExistingFile);
  ev->add_option("--scene", *scene, "geoloc-synth output directory")->required()->check(CLI::ExistingDirectory);
  cli::SetRun(ev, [map, scene] { return RunEval(*map, *scene); });

  auto no = std::make_shared<NormalsEvalOptions>();
  CLI::App* en = app.add_subcommand("eval-normals", "PCA against Hough (Boulch & Marlet 2012) normals on a synthetic scene's scans, by "
                                                    "distance to the nearest wall edge (building corners, wall tops and feet)");
  en->add_option("--scene", no->scene, "geoloc-synth output directory")->required()->check(CLI::ExistingDirectory);
  en->add_option("--voxel", no->voxel_m, "Voxel size of the downsampling, metres")->capture_default_str();
  en->add_option("--normal-k", no->normal_k, "Neighbours of the PCA normals")->capture_default_str();
  en->add_option("--hough-k", no->hough_k, "Neighbours whose triplets vote")->capture_default_str();
  en->add_option("--threads", no->threads, "Threads (0: all cores)")->capture_default_str();
  cli::SetRun(en, [no] { return RunEvalNormals(*no); });

  auto fmap = std::make_shared<std::string>(), fp = std::make_shared<std::string>();
  auto tol = std::make_shared<double>(0.5);
  CLI::App* ef = app.add_subcommand("eval-footprints", "Share of official building footprints' edge length (GeoJSON polygons in the "
                                                       "map's CRS) within a tolerance of the map's segments");
  ef->add_option("--map", *fmap, "Georeferenced map package")->required()->check(CLI::ExistingFile);
  ef->add_option("--footprints", *fp, "GeoJSON FeatureCollection of footprint polygons, in the map's CRS")->required()->check(CLI::ExistingFile);
  ef->add_option("--tolerance", *tol, "Distance to a segment that counts as found, metres")->capture_default_str();
  auto lod1 = std::make_shared<std::string>();
  ef->add_option("--lod1", *lod1, "CityJSON LoD1 model of the same buildings (same CRS, heights of its vertical datum): the map's "
                                  "levels against the buildings' roof heights")->check(CLI::ExistingFile);
  cli::SetRun(ef, [fmap, fp, tol, lod1] { return RunEvalFootprints(*fmap, *fp, *tol, *lod1); });
}

}  // namespace geoloc::tools
