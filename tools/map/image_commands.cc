#include "tools/map/image_commands.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <set>
#include <sstream>

#include "formats/camera/pose_files.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/sha256.h"
#include "formats/core/version.h"
#include "formats/features/features.h"
#include "formats/geodesy/crs.h"
#include "formats/geometry/angles.h"
#include "formats/map_package/map_package_io.h"
#include "formats/pointcloud/cloud_file.h"
#include "localization/retrieval/descriptor_index.h"
#include "mapping/image_mapping/posed_images.h"
#include "tools/common/cli.h"
#include "tools/map/provenance.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

struct AddImagesCliOptions {
  std::string map, out, images_dir, image_list, poses, camera, input_frame = "map", input_crs, columns = "x,y,z", stations;
  FreeSpaceOptions free_space;
  std::vector<std::string> clouds;
  bool create = false;
  int camera_id = -1;
  int index_trees = DescriptorIndexOptions().num_trees;  // 0 = store no descriptor index
  PosedImagesOptions mapping;
  PointRaycasterOptions raycaster;
};

}  // namespace

Camera SelectCamera(const std::map<int, Camera>& cameras, int camera_id, const std::string& camera_file) {
  if (camera_id >= 0) {
    const auto it = cameras.find(camera_id);
    if (it == cameras.end()) throw InputError(camera_file, "CAMERA_ID", std::to_string(camera_id), "no such camera in the file");
    return it->second;
  }
  if (cameras.size() != 1) throw InputError(camera_file, "cameras", std::to_string(cameras.size()), "the file holds several cameras: choose one with --camera-id");
  return cameras.begin()->second;
}

std::vector<std::string> ReadImageNames(const std::string& images_dir, const std::string& image_list) {
  std::vector<std::string> names;
  if (!image_list.empty()) {
    std::ifstream in(image_list);
    if (!in) throw InputError(image_list, "file", "unreadable", "expected one image name per line");
    for (std::string line; std::getline(in, line);) {
      line.erase(line.find_last_not_of(" \t\r") + 1);
      if (!line.empty() && line[0] != '#') names.push_back(line);
    }
  } else {
    for (const auto& e : fs::directory_iterator(images_dir)) {
      if (e.is_regular_file() && HasImageExtension(e.path().string())) names.push_back(e.path().filename().string());
    }
    std::sort(names.begin(), names.end());
  }
  return names;
}

void StoreDescriptorIndex(MapPackage* m, int num_trees) {
  DescriptorIndexOptions io;
  io.num_trees = num_trees;
  io.only_with_points = true;  // as GroundLocalizer builds it
  const auto t0 = std::chrono::steady_clock::now();
  const DescriptorIndex index(m->keypoints, io);
  StoredDescriptorIndex stored = index.Serialize();
  stored.keypoints_sha256 = KeypointsLayerChecksum(*m);
  GEOLOC_LOG(kInfo) << "descriptor index: " << index.size() << " descriptors, " << num_trees << " trees, " << stored.data.size() / 1e6
                    << " MB, built in " << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() << " s";
  m->descriptor_index = std::move(stored);
}

namespace {

// scan frame -> map frame of a map built by `geoloc-map build`.
Sim3d MapFromScans(const MapPackage& m, const std::string& map_path) {
  if (const auto s = MapFromScanFrame(m)) return *s;
  throw InputError(map_path, "provenance", "no map_from_scan",
                   "--input-frame scans needs a map built by `geoloc-map build` from laser scans");
}

int RunAddImages(const AddImagesCliOptions& o) {
  o.mapping.Check();
  o.raycaster.Check();
  if (o.input_frame != "map" && o.input_frame != "scans") {
    throw InputError("--input-frame", "value", o.input_frame, "expected map or scans");
  }
  if (o.create && o.input_frame == "scans") throw InputError("--input-frame", "value", "scans", "a new map (--create) has no scan frame");
  if (!o.create && !o.input_crs.empty()) throw InputError("--input-crs", "value", o.input_crs, "only with --create (an existing map keeps its georeference)");
  const std::string out = o.out.empty() ? o.map : o.out;

  // Inputs first, all checked before any work.
  const std::vector<NamedPose> poses = ReadPosesFile(o.poses);
  const std::map<int, Camera> cameras = ReadCamerasFile(o.camera);
  const Camera camera = SelectCamera(cameras, o.camera_id, o.camera);
  const std::vector<std::string> names = ReadImageNames(o.images_dir, o.image_list);
  if (names.empty()) throw InputError(o.images_dir, "images", "0", "no image to add");
  std::map<std::string, const NamedPose*> by_name;
  for (const NamedPose& p : poses) by_name[p.name] = &p;
  std::vector<std::string> unposed, missing;
  for (const std::string& n : names) {
    if (!by_name.count(n)) unposed.push_back(n);
    if (!fs::is_regular_file(fs::path(o.images_dir) / n)) missing.push_back(n);
  }
  if (!unposed.empty()) {
    throw InputError(o.poses, "poses", std::to_string(unposed.size()) + " images without a pose (first: " + unposed[0] + ")",
                     "every image to add needs a pose; choose the images with --image-list");
  }
  if (!missing.empty()) {
    throw InputError(o.images_dir, "images", std::to_string(missing.size()) + " missing (first: " + missing[0] + ")",
                     "every listed image must exist in --images");
  }
  if (o.image_list.empty() && poses.size() != names.size()) {
    std::set<std::string> have(names.begin(), names.end());
    for (const NamedPose& p : poses) {
      if (!have.count(p.name)) throw InputError(o.poses + ":" + std::to_string(p.line), "name", p.name, "no such image in " + o.images_dir);
    }
  }

  MapPackage m;
  if (o.create) {
    if (fs::exists(o.map) && o.out.empty()) throw InputError(o.map, "file", "exists", "--create writes a new map; remove the file or give --out");
  } else {
    m = ReadMapPackage(o.map);
  }
  const std::string parent = m.revision;

  std::vector<Eigen::Vector3d> points;
  std::vector<int> source_ids;
  std::vector<std::pair<std::string, std::string>> inputs;
  for (const std::string& f : o.clouds) {
    PointCloud c = ReadPointCloudFile(f, o.columns);
    if (c.size() == 0) throw InputError(f, "points", "0", "the cloud is empty");
    points.insert(points.end(), c.xyz.begin(), c.xyz.end());
    if (!o.stations.empty()) {
      if (c.point_source_id.size() != c.size()) {
        throw InputError(f, "point_source_id", "missing", "--stations needs clouds whose points carry the station id (LAS point source id)");
      }
      source_ids.insert(source_ids.end(), c.point_source_id.begin(), c.point_source_id.end());
    }
    inputs.emplace_back(f, FileSha256(f));
  }
  std::vector<ScannerStation> stations;
  if (!o.stations.empty()) {
    stations = ReadStationsFile(o.stations);
    inputs.emplace_back(o.stations, FileSha256(o.stations));
  }
  // input frame -> map frame
  Sim3d map_from_input;
  if (o.create) {
    double max_abs = 0;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& p : points) {
      max_abs = std::max(max_abs, p.cwiseAbs().maxCoeff());
      mean += p;
    }
    mean /= static_cast<double>(points.size());
    const Eigen::Vector3d shift = max_abs > 2000 ? Eigen::Vector3d(mean.array().floor()) : Eigen::Vector3d::Zero();
    map_from_input = Sim3d(1.0, Eigen::Quaterniond::Identity(), -shift);
    if (!o.input_crs.empty()) {
      m.georeference = Georeference(Crs::Parse(o.input_crs, "--input-crs"), map_from_input.Inverse());
      m.georeference_quality.method = "input-crs";
    } else {
      GEOLOC_LOG(kWarning) << "no --input-crs: the new map is not georeferenced";
    }
    m.title = "keypoint map from " + std::to_string(names.size()) + " posed images";
  } else if (o.input_frame == "scans") {
    map_from_input = MapFromScans(m, o.map);
  }
  for (Eigen::Vector3d& p : points) p = map_from_input * p;
  for (ScannerStation& st : stations) st.position = map_from_input * st.position;
  std::unique_ptr<ScannerFreeSpace> free_space;
  if (!stations.empty()) {
    free_space = std::make_unique<ScannerFreeSpace>(stations, points, source_ids, o.free_space);
    GEOLOC_LOG(kInfo) << "free space of " << free_space->num_stations() << " scanner stations from " << free_space->points_used() << " points";
  } else {
    GEOLOC_LOG(kWarning) << "no --stations: rays that cross surfaces no scanner saw (and meet the wall behind) cannot be detected";
  }
  const Rigid3d input_from_map(map_from_input.rotation.conjugate(), map_from_input.rotation.conjugate() * (-map_from_input.translation));
  GEOLOC_CHECK(std::abs(map_from_input.scale - 1.0) < 1e-12, "the input frame must be metric");

  std::vector<PosedImage> images;
  for (const std::string& n : names) {
    PosedImage im;
    im.name = n;
    im.path = (fs::path(o.images_dir) / n).string();
    im.camera = camera;
    im.cam_from_map = by_name[n]->cam_from_world * input_from_map;
    images.push_back(im);
  }
  GEOLOC_LOG(kInfo) << "ray casting into " << points.size() << " points";
  const PointRaycaster cloud(std::move(points), o.raycaster);
  const PosedImagesSummary sum = AddPosedImages(images, cloud, o.mapping, &m, free_space.get());
  std::cout << sum.BriefReport() << "\n";
  if (sum.with_point == 0) {
    throw InputError(o.poses, "keypoints with a 3D point", "0",
                     "no keypoint ray met the cloud: are the poses and the cloud in the same frame (--input-frame)?");
  }

  const auto& f = o.mapping.features;
  nlohmann::ordered_json params = {
      {"features", {{"type", "SIFT-128-uint8 (OpenCV)"}, {"max_features", f.max_features}, {"equalization", f.equalization},
                    {"contrast_threshold", f.contrast_threshold}, {"edge_threshold", f.edge_threshold}, {"octave_layers", f.octave_layers}}},
      {"raycaster", {{"spacing_cell_m", o.raycaster.spacing_cell_m}, {"radius_scale", o.raycaster.radius_scale},
                     {"min_radius_m", o.raycaster.min_radius_m}, {"max_radius_m", o.raycaster.max_radius_m}}},
      {"max_range_m", o.mapping.max_range_m}, {"max_incidence_deg", o.mapping.max_incidence_deg},
      {"max_plane_rms_m", o.mapping.max_plane_rms_m}, {"accept_rough_surfaces", o.mapping.accept_rough_surfaces}, {"probe_offset_px", o.mapping.probe_offset_px},
      {"max_probe_depth_error", o.mapping.max_probe_depth_error}, {"max_lateral_px", o.mapping.max_lateral_px}, {"max_rim_skips", o.mapping.max_rim_skips},
      {"stations", o.stations}, {"free_space_cell_deg", o.free_space.cell_deg}, {"min_views", o.mapping.min_views}, {"verify_px", o.mapping.verify_px}, {"contradict_px", o.mapping.contradict_px}, {"verify_neighbours", o.mapping.verify_neighbours}, {"verify_checks", o.mapping.verify_checks},
      {"triangulate", o.mapping.triangulate}, {"triangulate_neighbours", o.mapping.triangulate_neighbours}, {"triangulate_min_views", o.mapping.triangulate_min_views},
      {"triangulate_min_angle_deg", o.mapping.triangulate_min_angle_deg}, {"triangulate_max_px", o.mapping.triangulate_max_px},
      {"verify_max_distance_m", o.mapping.verify_max_distance_m}, {"input_frame", o.input_frame}, {"input_crs", o.input_crs},
      {"summary", {{"images", sum.images}, {"keypoints", sum.keypoints}, {"with_point", sum.with_point},
                   {"dropped_no_hit", sum.dropped_no_hit}, {"dropped_grazing", sum.dropped_grazing},
                   {"dropped_not_flat", sum.dropped_not_flat}, {"dropped_discontinuity", sum.dropped_discontinuity}, {"dropped_unobserved", sum.dropped_unobserved},
                   {"dropped_contradicted", sum.dropped_contradicted}, {"dropped_unverified", sum.dropped_unverified}, {"verified", sum.verified},
                   {"triangulated", sum.triangulated}}}};
  nlohmann::ordered_json in = nlohmann::ordered_json::array();
  in.push_back({{"file", o.poses}, {"sha256", FileSha256(o.poses)}});
  in.push_back({{"file", o.camera}, {"sha256", FileSha256(o.camera)}});
  for (const auto& [file, sha] : inputs) in.push_back({{"file", file}, {"sha256", sha}});
  m.provenance.push_back(MakeProvenance("prior_images, keypoints", params, in));
  m.parent_revision = parent;
  if (o.index_trees > 0) StoreDescriptorIndex(&m, o.index_trees);
  WriteMapPackage(out, &m);
  std::cout << "wrote " << out << " revision " << m.revision << ": " << m.images.size() << " prior images"
            << (m.descriptor_index ? ", with the descriptor index" : "") << "\n";
  return cli::kExitOk;
}

// The same keypoint in two maps of the same image and features: the same position (to 0.05 px), scale (to 1 %) and
// orientation (to 0.01 rad: SIFT gives one position several orientations, each with its own descriptor, match
// and 3D point); the orders of the two maps may differ. Returns, for each keypoint of `a`, its index in `b` or -1.
std::vector<long> SameKeypoints(const ImageKeypoints& a, const ImageKeypoints& b) {
  std::multimap<std::pair<long, long>, size_t> at;
  for (size_t k = 0; k < b.keypoints.size(); ++k) at.emplace(std::make_pair(std::lround(b.keypoints[k].x() * 20), std::lround(b.keypoints[k].y() * 20)), k);
  std::vector<long> same(a.keypoints.size(), -1);
  for (size_t k = 0; k < a.keypoints.size(); ++k) {
    const Eigen::Vector4f& ka = a.keypoints[k];
    const auto [first, last] = at.equal_range({std::lround(ka.x() * 20), std::lround(ka.y() * 20)});
    double best = 0.01;  // rad
    for (auto j = first; j != last; ++j) {
      const Eigen::Vector4f& kb = b.keypoints[j->second];
      if (std::abs(kb.z() - ka.z()) > 0.01 * ka.z()) continue;
      const double dw = std::abs(std::remainder(static_cast<double>(kb.w()) - ka.w(), 2 * kPi));
      if (dw <= best) {
        best = dw;
        same[k] = static_cast<long>(j->second);
      }
    }
  }
  return same;
}

// fill-points: keypoints of this map's prior images that have no 3D point take the point another keypoint map of
// the same images and the same features (build-sfm with the prior poses) triangulated for them. Laser rays miss
// what lies above the scanner's field of view; multi-view triangulation reaches it. Where both maps have a point,
// they must agree within max_depth_disagreement of the depth, or the keypoint keeps neither (one of them is wrong).
struct FillPointsOptions {
  std::string map, from, out;
  double max_depth_disagreement = 0.05;  // |depth here - depth there| / depth here, at most
  bool drop_disagreeing = true;
  double max_pose_mismatch_m = 0.01;     // the same image's camera centre in the two maps, metres
  int index_trees = DescriptorIndexOptions().num_trees;
};

int RunFillPoints(const FillPointsOptions& o) {
  if (!(o.max_depth_disagreement > 0)) throw InputError("--max-disagreement", "value", FormatValue(o.max_depth_disagreement), "expected > 0");
  MapPackage m = ReadMapPackage(o.map);
  const MapPackage f = ReadMapPackage(o.from);
  if (m.keypoints.empty()) throw InputError(o.map, "keypoints", "0", "the map has no keypoints to fill");
  if (f.keypoints.empty()) throw InputError(o.from, "keypoints", "0", "the map has no keypoints to take points from");
  // this map's frame from the other's: through both georeferences (the same CRS), or the same frame.
  Sim3d here_from_there;
  if (m.georeference.IsGeoreferenced() || f.georeference.IsGeoreferenced()) {
    if (!m.georeference.IsGeoreferenced() || !f.georeference.IsGeoreferenced() || m.georeference.crs() != f.georeference.crs()) {
      throw InputError(o.from, "georeference", f.georeference.IsGeoreferenced() ? f.georeference.crs().ToString() : "none",
                       "expected the CRS of " + o.map + " (" + (m.georeference.IsGeoreferenced() ? m.georeference.crs().ToString() : "none") + ")");
    }
    here_from_there = m.georeference.crs_from_map().Inverse() * f.georeference.crs_from_map();
  }
  std::map<int, ImageKeypoints*> kps;
  for (ImageKeypoints& k : m.keypoints) kps[k.image_id] = &k;
  std::map<std::string, std::pair<const PriorImage*, const ImageKeypoints*>> theirs;
  std::map<int, const ImageKeypoints*> fkps;
  for (const ImageKeypoints& k : f.keypoints) fkps[k.image_id] = &k;
  for (const PriorImage& im : f.images) {
    if (fkps.count(im.id)) theirs[im.name] = {&im, fkps.at(im.id)};
  }
  size_t images = 0, keypoints = 0, same = 0, before = 0, filled = 0, agreeing = 0, disagreeing = 0;
  for (const PriorImage& im : m.images) {
    if (!kps.count(im.id)) continue;
    ImageKeypoints& a = *kps.at(im.id);
    keypoints += a.keypoints.size();
    before += a.NumWithPoint();
    const auto it = theirs.find(im.name);
    if (it == theirs.end()) continue;
    const Eigen::Vector3d centre = im.cam_from_map.InverseTranslation();
    const Eigen::Vector3d their_centre = here_from_there * it->second.first->cam_from_map.InverseTranslation();
    if ((centre - their_centre).norm() > o.max_pose_mismatch_m) {
      throw InputError(o.from, "pose of " + im.name, FormatValue((centre - their_centre).norm()) + " m from " + o.map + "'s",
                       "the two maps must hold the same prior poses (within " + FormatValue(o.max_pose_mismatch_m) + " m)");
    }
    ++images;
    const ImageKeypoints& b = *it->second.second;
    const std::vector<long> in_b = SameKeypoints(a, b);
    for (size_t k = 0; k < a.keypoints.size(); ++k) {
      if (in_b[k] < 0) continue;
      ++same;
      const Eigen::Vector3d& pb = b.points[static_cast<size_t>(in_b[k])];
      if (!pb.allFinite()) continue;
      const Eigen::Vector3d theirs_here = here_from_there * pb;
      Eigen::Vector3d& p = a.points[k];
      if (!p.allFinite()) {
        p = theirs_here;
        ++filled;
        continue;
      }
      const double depth = (p - centre).norm();
      if (std::abs((theirs_here - centre).norm() - depth) <= o.max_depth_disagreement * depth) {
        ++agreeing;
      } else {
        ++disagreeing;
        if (o.drop_disagreeing) p = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
      }
    }
  }
  if (images == 0) throw InputError(o.from, "prior images", "none in common", "no prior image of " + o.map + " has the same name there");
  if (same == 0) throw InputError(o.from, "keypoints", "none in common", "the maps' keypoints differ (build-sfm imports add-images' features only with the same feature options)");
  size_t after = 0;
  for (const ImageKeypoints& k : m.keypoints) after += k.NumWithPoint();
  const auto pct = [&](size_t n) { return FormatValue(std::round(1000.0 * static_cast<double>(n) / static_cast<double>(std::max<size_t>(1, keypoints))) / 10.0); };
  std::cout << images << " prior images in common, " << same << " of their " << keypoints << " keypoints the same in both maps; " << filled
            << " given the other map's point, " << agreeing << " points agree within " << 100 * o.max_depth_disagreement << " % of the depth, "
            << disagreeing << " disagree" << (o.drop_disagreeing ? " (dropped)" : " (kept)") << "; keypoints with a 3D point: " << before
            << " (" << pct(before) << " %) -> " << after << " (" << pct(after) << " %)\n";
  const nlohmann::ordered_json params = {
      {"from_map", o.from}, {"from_revision", f.revision}, {"max_depth_disagreement", o.max_depth_disagreement}, {"drop_disagreeing", o.drop_disagreeing},
      {"summary", {{"images", images}, {"same_keypoints", same}, {"filled", filled}, {"agreeing", agreeing}, {"disagreeing", disagreeing},
                   {"with_point_before", before}, {"with_point_after", after}}}};
  nlohmann::ordered_json in = nlohmann::ordered_json::array();
  in.push_back({{"file", o.from}, {"sha256", FileSha256(o.from)}});
  m.provenance.push_back(MakeProvenance("keypoints", params, in));
  m.parent_revision = m.revision;
  m.descriptor_index.reset();
  if (o.index_trees > 0) StoreDescriptorIndex(&m, o.index_trees);
  const std::string out = o.out.empty() ? o.map : o.out;
  WriteMapPackage(out, &m);
  std::cout << "wrote " << out << " revision " << m.revision << (m.descriptor_index ? ", with the descriptor index" : "") << "\n";
  return cli::kExitOk;
}

// The check of issue 6: keypoints matched between two prior images of known pose (SIFT, ratio test, mutual); the
// 3D point one image gave its keypoint must reproject onto the matched keypoint of the other.
// Share of each prior image's keypoints with a point of `cloud_files` (in `frame`: crs, map or scans) projected
// within `tolerance_px`: what the laser could give at most, before any ray-casting check.
void ReportCloudCoverage(const MapPackage& m, const std::string& map_path, const std::vector<std::string>& cloud_files,
                         const std::string& frame, double tolerance_px) {
  Sim3d map_from_cloud;
  if (frame == "scans") {
    map_from_cloud = MapFromScans(m, map_path);
  } else if (frame == "crs") {
    if (!m.georeference.IsGeoreferenced()) throw InputError(map_path, "georeference", "none", "--cloud-frame crs needs a georeferenced map");
    map_from_cloud = m.georeference.crs_from_map().Inverse();
  } else if (frame != "map") {
    throw InputError("--cloud-frame", "value", frame, "expected crs, map or scans");
  }
  std::vector<Eigen::Vector3d> pts;
  for (const std::string& f : cloud_files) {
    const PointCloud c = ReadPointCloudFile(f, "x,y,z");
    for (const Eigen::Vector3d& p : c.xyz) pts.push_back(map_from_cloud * p);
  }
  std::map<int, const ImageKeypoints*> kps;
  for (const ImageKeypoints& k : m.keypoints) kps[k.image_id] = &k;
  size_t total = 0, covered = 0;
  const double cell = std::max(1.0, tolerance_px);
  for (const PriorImage& im : m.images) {
    const ImageKeypoints& k = *kps.at(im.id);
    std::map<std::pair<int, int>, std::vector<Eigen::Vector2d>> grid;
    for (const Eigen::Vector3d& p : pts) {
      const Eigen::Vector3d c = im.cam_from_map * p;
      if (c.z() < 0.1) continue;
      const auto xy = im.camera.Project(c);
      if (!xy || xy->x() < 0 || xy->y() < 0 || xy->x() >= im.camera.width || xy->y() >= im.camera.height) continue;
      grid[{static_cast<int>(xy->x() / cell), static_cast<int>(xy->y() / cell)}].push_back(*xy);
    }
    size_t n = 0;
    for (const Eigen::Vector4f& kp : k.keypoints) {
      const Eigen::Vector2d x = kp.head<2>().cast<double>();
      bool hit = false;
      for (int du = -1; du <= 1 && !hit; ++du) {
        for (int dv = -1; dv <= 1 && !hit; ++dv) {
          const auto it = grid.find({static_cast<int>(x.x() / cell) + du, static_cast<int>(x.y() / cell) + dv});
          if (it == grid.end()) continue;
          for (const Eigen::Vector2d& q : it->second) hit = hit || (q - x).norm() <= tolerance_px;
        }
      }
      n += hit;
    }
    total += k.keypoints.size();
    covered += n;
  }
  std::cout << std::fixed << std::setprecision(1) << "cloud coverage: " << pts.size() << " cloud points projected with the poses; "
            << covered << " of " << total << " keypoints (" << 100.0 * static_cast<double>(covered) / static_cast<double>(std::max<size_t>(1, total))
            << " %) have one within " << tolerance_px << " px (the most ray casting could give them, before its checks)\n";
}

// Depth of each keypoint's 3D point in `m` against the same keypoint's point in `other` (the same prior images with
// the same features, e.g. a laser map and an SfM map of the same frames), by the other map's depth.
void CompareKeypointDepths(const MapPackage& m, const std::string& other_path) {
  const MapPackage o = ReadMapPackage(other_path);
  std::map<std::string, std::pair<const PriorImage*, const ImageKeypoints*>> theirs;
  std::map<int, const ImageKeypoints*> okps;
  for (const ImageKeypoints& k : o.keypoints) okps[k.image_id] = &k;
  for (const PriorImage& im : o.images) {
    if (okps.count(im.id)) theirs[im.name] = {&im, okps.at(im.id)};
  }
  std::map<int, const ImageKeypoints*> kps;
  for (const ImageKeypoints& k : m.keypoints) kps[k.image_id] = &k;
  const double bins[] = {0, 10, 20, 30, 40, 50, 1e9};
  std::vector<std::vector<double>> ratio(6);
  size_t images = 0, skipped = 0;
  for (const PriorImage& im : m.images) {
    const auto it = theirs.find(im.name);
    if (it == theirs.end() || !kps.count(im.id)) continue;
    const ImageKeypoints& a = *kps.at(im.id);
    const ImageKeypoints& b = *it->second.second;
    const std::vector<long> in_b = SameKeypoints(a, b);
    const Eigen::Vector3d ca = im.cam_from_map.InverseTranslation(), cb = it->second.first->cam_from_map.InverseTranslation();
    size_t same = 0;
    for (size_t k = 0; k < a.keypoints.size(); ++k) {
      if (in_b[k] < 0) continue;
      ++same;
      const Eigen::Vector3d& pa = a.points[k];
      const Eigen::Vector3d& pb = b.points[static_cast<size_t>(in_b[k])];
      if (!pa.allFinite() || !pb.allFinite()) continue;
      const double da = (pa - ca).norm(), db = (pb - cb).norm();
      if (!(db > 0)) continue;
      size_t bin = 0;
      while (bin + 1 < 6 && db >= bins[bin + 1]) ++bin;
      ratio[bin].push_back(da / db);
    }
    if (same * 2 < a.keypoints.size()) ++skipped;
    else ++images;
  }
  std::cout << "depth against " << other_path << " (" << images << " common images with mostly the same keypoints"
            << (skipped ? ", " + std::to_string(skipped) + " sharing fewer than half of them" : "") << "): this map's depth / the other's, by the other's depth\n";
  for (size_t b = 0; b < 6; ++b) {
    std::vector<double>& v = ratio[b];
    if (v.empty()) continue;
    std::sort(v.begin(), v.end());
    std::cout << "  " << bins[b] << (b == 5 ? "+ m" : "-" + std::to_string(static_cast<int>(bins[b + 1])) + " m") << ": " << v.size()
              << " keypoints, 10 % " << v[v.size() / 10] << ", median " << v[v.size() / 2] << ", 90 % " << v[v.size() * 9 / 10] << "\n";
  }
}

// Keypoints of image A matched (SIFT, ratio 0.8, mutual) to image B; A's 3D points reprojected into B through
// B's known pose. Matches off their epipolar line by more than the tolerance reproject outside it whatever the
// depth: they are wrong matches (or moving objects), a check of the matching rather than of the depths, counted apart.
struct PairCheck {
  std::vector<double> errors;             // px, every matched keypoint of A with a 3D point
  std::vector<double> on_epipolar_errors; // px, those whose match lies within the tolerance of its epipolar line
  std::vector<double> epipolar;           // px, every match (with or without a 3D point)
  std::vector<double> depth_ratio;        // ray-cast depth / two-view triangulated depth
};

struct ViewKeypoints {
  const Camera* camera;
  Rigid3d cam_from_map;
  const std::vector<Eigen::Vector4f>* keypoints;
  const std::vector<std::uint8_t>* descriptors;
};

PairCheck CheckPair(const ViewKeypoints& a, const std::vector<Eigen::Vector3d>& points_a, const ViewKeypoints& b, double tolerance_px) {
  PairCheck out;
  const auto& kpa = *a.keypoints;
  const auto& kpb = *b.keypoints;
  if (kpa.empty() || kpb.empty()) return out;
  const cv::Mat da(static_cast<int>(kpa.size()), 128, CV_8U, const_cast<std::uint8_t*>(a.descriptors->data()));
  const cv::Mat db(static_cast<int>(kpb.size()), 128, CV_8U, const_cast<std::uint8_t*>(b.descriptors->data()));
  cv::Mat fa, fb;
  da.convertTo(fa, CV_32F);
  db.convertTo(fb, CV_32F);
  cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> ab, ba;
  matcher.knnMatch(fa, fb, ab, 2);
  matcher.knnMatch(fb, fa, ba, 1);
  const Rigid3d b_from_a = b.cam_from_map * a.cam_from_map.Inverse();
  Eigen::Matrix3d tx;
  tx << 0, -b_from_a.translation.z(), b_from_a.translation.y(), b_from_a.translation.z(), 0, -b_from_a.translation.x(),
      -b_from_a.translation.y(), b_from_a.translation.x(), 0;
  const Eigen::Matrix3d essential = tx * b_from_a.rotation.toRotationMatrix();
  const Rigid3d ma = a.cam_from_map.Inverse(), mb = b.cam_from_map.Inverse();
  for (const auto& mm : ab) {
    if (mm.size() < 2 || mm[0].distance > 0.8f * mm[1].distance) continue;
    if (ba[static_cast<size_t>(mm[0].trainIdx)].empty() || ba[static_cast<size_t>(mm[0].trainIdx)][0].trainIdx != mm[0].queryIdx) continue;
    const Eigen::Vector2d xya = kpa[static_cast<size_t>(mm[0].queryIdx)].head<2>().cast<double>();
    const Eigen::Vector2d xyb = kpb[static_cast<size_t>(mm[0].trainIdx)].head<2>().cast<double>();
    double epipolar_px = 0;
    const auto ua = a.camera->CamFromImg(xya);
    const auto ub = b.camera->CamFromImg(xyb);
    if (ua && ub) {
      const Eigen::Vector3d xa(ua->x(), ua->y(), 1), xb(ub->x(), ub->y(), 1);
      const Eigen::Vector3d l = essential * xa;
      epipolar_px = std::abs(xb.dot(l)) / l.head<2>().norm() * b.camera->MeanFocalLength();
      out.epipolar.push_back(epipolar_px);
    }
    const Eigen::Vector3d& p = points_a[static_cast<size_t>(mm[0].queryIdx)];
    if (!p.allFinite()) continue;
    // Two-view midpoint triangulation with the known poses, depth along A's ray.
    const auto ra = a.camera->RayFromImg(xya);
    const auto rb = b.camera->RayFromImg(xyb);
    if (ra && rb) {
      const Eigen::Vector3d ray_a = ma.rotation * *ra, ray_b = mb.rotation * *rb, w = ma.translation - mb.translation;
      const double aa = ray_a.dot(ray_a), bb = ray_a.dot(ray_b), cc = ray_b.dot(ray_b), dd = ray_a.dot(w), ee = ray_b.dot(w);
      const double den = aa * cc - bb * bb;
      if (den > 1e-6) {
        const double sa = (bb * ee - cc * dd) / den;
        if (sa > 0) out.depth_ratio.push_back((p - ma.translation).norm() / sa);
      }
    }
    const auto xy = b.camera->Project(b.cam_from_map * p);
    if (!xy) continue;
    out.errors.push_back((*xy - xyb).norm());
    if (epipolar_px <= tolerance_px) out.on_epipolar_errors.push_back(out.errors.back());
  }
  return out;
}

double ShareWithin(const std::vector<double>& v, double tolerance) {
  if (v.empty()) return 0.0;
  return 100.0 * static_cast<double>(std::count_if(v.begin(), v.end(), [&](double e) { return e <= tolerance; })) / static_cast<double>(v.size());
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// "M lie farther than T px from their epipolar line (...); of the other K, S % reproject within T px".
std::string EpipolarSplit(const PairCheck& t, double tolerance_px) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << t.errors.size() - t.on_epipolar_errors.size() << " lie farther than " << tolerance_px
    << " px from their epipolar line (wrong matches or moving objects: no depth reprojects them within it); of the other "
    << t.on_epipolar_errors.size() << ", " << ShareWithin(t.on_epipolar_errors, tolerance_px) << " % reproject within " << tolerance_px << " px";
  return s.str();
}

void PrintPairTotals(const PairCheck& t, double tolerance_px, const std::string& what) {
  std::cout << std::fixed << std::setprecision(1) << what << ": " << t.errors.size() << " matched keypoints with a 3D point, "
            << ShareWithin(t.errors, tolerance_px) << " % reproject within " << tolerance_px << " px, median " << std::setprecision(2)
            << Median(t.errors) << " px\n  of those, " << EpipolarSplit(t, tolerance_px) << "\n";
}

void Append(const PairCheck& from, PairCheck* to) {
  to->errors.insert(to->errors.end(), from.errors.begin(), from.errors.end());
  to->on_epipolar_errors.insert(to->on_epipolar_errors.end(), from.on_epipolar_errors.begin(), from.on_epipolar_errors.end());
  to->epipolar.insert(to->epipolar.end(), from.epipolar.begin(), from.epipolar.end());
  to->depth_ratio.insert(to->depth_ratio.end(), from.depth_ratio.begin(), from.depth_ratio.end());
}

// Images of known pose that are not in the map (held out): none of the map's checks (the multi-view check of
// add-images uses the other prior images) has seen them, so their reprojection errors are an independent check.
struct HeldOutCheck {
  std::string images_dir, list, poses, camera, frame = "crs";
  int neighbours = 2;  // nearest prior images (camera centres) each held-out image is compared with
};

void RunHeldOutCheck(const MapPackage& m, const std::string& map_path, const HeldOutCheck& h, double tolerance_px,
                     const std::map<int, const ImageKeypoints*>& kps) {
  Sim3d map_from_input;
  if (h.frame == "scans") {
    map_from_input = MapFromScans(m, map_path);
  } else if (h.frame == "crs") {
    if (!m.georeference.IsGeoreferenced()) throw InputError(map_path, "georeference", "none", "--check-frame crs needs a georeferenced map");
    map_from_input = m.georeference.crs_from_map().Inverse();
  }
  if (std::abs(map_from_input.scale - 1.0) > 1e-9) throw InputError(map_path, "georeference scale", FormatValue(map_from_input.scale), "held-out poses need a metric map frame");
  const Sim3d input_from_map_sim = map_from_input.Inverse();
  const Rigid3d input_from_map(input_from_map_sim.rotation, input_from_map_sim.translation);
  const std::vector<NamedPose> poses = ReadPosesFile(h.poses);
  std::map<std::string, const NamedPose*> by_name;
  for (const NamedPose& p : poses) by_name[p.name] = &p;
  const std::map<int, Camera> cameras = ReadCamerasFile(h.camera);
  const Camera camera = SelectCamera(cameras, -1, h.camera);
  const std::vector<std::string> names = ReadImageNames(h.images_dir, h.list);
  std::set<std::string> in_map;
  for (const PriorImage& im : m.images) in_map.insert(im.name);
  PairCheck total;
  size_t checked_images = 0;
  std::cout << "held-out image        prior images        checked  within " << tolerance_px << " px  median px\n";
  for (const std::string& n : names) {
    if (in_map.count(n)) continue;
    if (!by_name.count(n)) throw InputError(h.poses, "poses", n, "no pose for this held-out image");
    const Rigid3d cam_from_map = by_name.at(n)->cam_from_world * input_from_map;
    const ImageFeatures f = ExtractFeaturesFromFile((fs::path(h.images_dir) / n).string(), FeatureOptions());
    if (f.width != camera.width || f.height != camera.height) {
      throw InputError(h.camera, "size", std::to_string(camera.width) + "x" + std::to_string(camera.height), n + " is " + std::to_string(f.width) + "x" + std::to_string(f.height));
    }
    std::vector<std::pair<double, const PriorImage*>> near;
    for (const PriorImage& im : m.images) near.emplace_back((im.cam_from_map.InverseTranslation() - cam_from_map.InverseTranslation()).norm(), &im);
    std::sort(near.begin(), near.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
    const ViewKeypoints b{&camera, cam_from_map, &f.keypoints, &f.descriptors};
    PairCheck here;
    std::string used;
    for (size_t i = 0; i < near.size() && static_cast<int>(i) < h.neighbours; ++i) {
      const PriorImage& a = *near[i].second;
      const ImageKeypoints& ka = *kps.at(a.id);
      Append(CheckPair(ViewKeypoints{&a.camera, a.cam_from_map, &ka.keypoints, &ka.descriptors}, ka.points, b, tolerance_px), &here);
      used += (used.empty() ? "" : " ") + fs::path(a.name).stem().string();
    }
    std::cout << std::left << std::setw(22) << n << std::setw(20) << used << std::right << std::setw(8) << here.errors.size()
              << std::fixed << std::setprecision(1) << std::setw(12) << ShareWithin(here.errors, tolerance_px) << " %" << std::setw(11)
              << std::setprecision(2) << Median(here.errors) << "\n";
    Append(here, &total);
    ++checked_images;
  }
  if (checked_images == 0) throw InputError(h.images_dir, "held-out images", "0", "every listed image is in the map");
  PrintPairTotals(total, tolerance_px, "held out (" + std::to_string(checked_images) + " images, each against its " + std::to_string(h.neighbours) + " nearest prior images)");
}

int RunEvalKeypoints(const std::string& map_path, int gap, double tolerance_px, const std::vector<std::string>& clouds,
                     const std::string& cloud_frame, const std::string& compare_map, const HeldOutCheck& held_out) {
  const MapPackage m = ReadMapPackage(map_path);
  if (m.images.size() < 2) throw InputError(map_path, "prior images", std::to_string(m.images.size()), "expected at least 2");
  if (!clouds.empty()) ReportCloudCoverage(m, map_path, clouds, cloud_frame, tolerance_px);
  if (!compare_map.empty()) CompareKeypointDepths(m, compare_map);
  std::map<int, const ImageKeypoints*> kps;
  for (const ImageKeypoints& k : m.keypoints) kps[k.image_id] = &k;
  PairCheck total;
  size_t keypoints = 0, with_point = 0;
  std::cout << "image                with 3D point   checked  within " << tolerance_px << " px  median px\n";
  for (size_t i = 0; i < m.images.size(); ++i) {
    const PriorImage& a = m.images[i];
    const ImageKeypoints& ka = *kps.at(a.id);
    keypoints += ka.keypoints.size();
    with_point += ka.NumWithPoint();
    if (i + static_cast<size_t>(gap) >= m.images.size()) {
      std::cout << std::left << std::setw(20) << a.name << std::right << std::fixed << std::setprecision(1) << std::setw(8)
                << 100.0 * static_cast<double>(ka.NumWithPoint()) / static_cast<double>(std::max<size_t>(1, ka.keypoints.size())) << " %"
                << std::setw(12) << "-" << "\n";
      continue;
    }
    const PriorImage& b = m.images[i + static_cast<size_t>(gap)];
    const ImageKeypoints& kb = *kps.at(b.id);
    const PairCheck pair = CheckPair(ViewKeypoints{&a.camera, a.cam_from_map, &ka.keypoints, &ka.descriptors}, ka.points,
                                     ViewKeypoints{&b.camera, b.cam_from_map, &kb.keypoints, &kb.descriptors}, tolerance_px);
    std::cout << std::left << std::setw(20) << a.name << std::right << std::fixed << std::setprecision(1) << std::setw(8)
              << 100.0 * static_cast<double>(ka.NumWithPoint()) / static_cast<double>(std::max<size_t>(1, ka.keypoints.size())) << " %"
              << std::setw(12) << pair.errors.size() << std::setw(12) << ShareWithin(pair.errors, tolerance_px) << " %"
              << std::setw(11) << std::setprecision(2) << Median(pair.errors) << "\n";
    Append(pair, &total);
  }
  std::vector<double>& epipolar = total.epipolar;
  std::sort(epipolar.begin(), epipolar.end());
  if (!epipolar.empty()) std::cout << "distance of the matched keypoints to their epipolar lines (a check of the poses): median " << epipolar[epipolar.size() / 2] << " px, 90 % " << epipolar[epipolar.size() * 9 / 10] << " px\n";
  std::vector<double>& depth_ratio = total.depth_ratio;
  std::sort(depth_ratio.begin(), depth_ratio.end());
  if (!depth_ratio.empty()) std::cout << "ray-cast depth / two-view triangulated depth: 10 % " << depth_ratio[depth_ratio.size() / 10] << ", median " << depth_ratio[depth_ratio.size() / 2] << ", 90 % " << depth_ratio[depth_ratio.size() * 9 / 10] << "\n";
  std::cout << "of the " << total.errors.size() << " matched keypoints with a 3D point, " << EpipolarSplit(total, tolerance_px) << "\n";
  if (!held_out.images_dir.empty()) RunHeldOutCheck(m, map_path, held_out, tolerance_px, kps);
  std::cout << std::setprecision(1) << "total: " << keypoints << " keypoints, " << 100.0 * static_cast<double>(with_point) / static_cast<double>(std::max<size_t>(1, keypoints))
            << " % with a 3D point; " << total.errors.size() << " matched keypoints checked, " << ShareWithin(total.errors, tolerance_px)
            << " % reproject within " << tolerance_px << " px, median " << std::setprecision(2) << Median(total.errors) << " px\n";
  return cli::kExitOk;
}

}  // namespace

void AddImageCommands(CLI::App& app) {
  auto o = std::make_shared<AddImagesCliOptions>();
  CLI::App* c = app.add_subcommand(
      "add-images",
      "Add prior images of known pose: SIFT keypoints, each given the 3D point where its ray first meets the laser "
      "cloud (keypoints whose ray meets nothing, meets a surface at a grazing angle or lands on a depth edge keep none)");
  c->add_option("--map", o->map, "Map package to add to (or to create with --create)")->required();
  c->add_option("--out", o->out, "Package to write (default: --map, replaced atomically; the new revision records the old as parent)");
  c->add_flag("--create", o->create, "Start a new map from these images and the cloud");
  c->add_option("--input-crs", o->input_crs, "With --create: CRS of the cloud and pose coordinates (EPSG:<code>, UTM:32N, ENU:lat,lon,h)");
  c->add_option("--images", o->images_dir, "Directory of the images")->required()->check(CLI::ExistingDirectory);
  c->add_option("--image-list", o->image_list, "Names (relative to --images) of the images to add, one per line (default: every image of --images)")->check(CLI::ExistingFile);
  c->add_option("--poses", o->poses, "Poses file (docs/formats/poses.md), in the frame given by --input-frame")->required()->check(CLI::ExistingFile);
  c->add_option("--camera", o->camera, "COLMAP cameras.txt with the images' camera")->required()->check(CLI::ExistingFile);
  c->add_option("--camera-id", o->camera_id, "Camera of --camera to use when it holds several");
  c->add_option("--cloud", o->clouds, "Laser point cloud files (.las, .ply, .pcd, .xyz/.pts/.csv) in the same frame as the poses")->required()->check(CLI::ExistingFile);
  c->add_option("--stations", o->stations, "CSV id,x,y,z of the scanner stations (same frame as the clouds; id = the LAS point source id of their points): drop hits whose ray crossed space no scanner saw empty")->check(CLI::ExistingFile);
  c->add_option("--free-space-cell", o->free_space.cell_deg, "Angular cell of the stations' range images, degrees")->capture_default_str();
  c->add_option("--columns", o->columns, "Columns of text clouds")->capture_default_str();
  c->add_option("--input-frame", o->input_frame, "Frame of poses and cloud: map, or scans (the coordinates of the scans the map was built from)")->capture_default_str();
  auto& f = o->mapping.features;
  c->add_option("--max-features", f.max_features, "SIFT keypoints kept per image, strongest first (0 = all)")->capture_default_str();
  c->add_option("--equalization", f.equalization, "Contrast normalization before SIFT: none, global (seed 001) or clahe")->capture_default_str();
  c->add_option("--contrast-threshold", f.contrast_threshold, "SIFT DoG contrast threshold")->capture_default_str();
  c->add_option("--max-range", o->mapping.max_range_m, "Longest ray, metres")->capture_default_str();
  c->add_option("--max-incidence", o->mapping.max_incidence_deg, "Largest angle between a ray and the surface normal, degrees")->capture_default_str();
  cli::AddFalseFlag(c, "--no-rough-surfaces", &o->mapping.accept_rough_surfaces, "Drop keypoints on surfaces that are no plane (vegetation) instead of taking the laser points' median depth");
  c->add_option("--max-plane-rms", o->mapping.max_plane_rms_m, "Largest RMS of the local surface around a hit, metres")->capture_default_str();
  c->add_option("--probe-offset", o->mapping.probe_offset_px, "Offset of the depth-edge probe rays, px")->capture_default_str();
  c->add_option("--max-probe-error", o->mapping.max_probe_depth_error, "Largest probe depth deviation from the local plane, share of the depth")->capture_default_str();
  c->add_option("--max-lateral", o->mapping.max_lateral_px, "A cloud point must lie this close to a keypoint's ray, px at its depth")->capture_default_str();
  c->add_option("--rim-skips", o->mapping.max_rim_skips, "Foreground discs a ray may pass behind when it only grazes their rim (their point beyond --max-lateral)")->capture_default_str();
  cli::AddFalseFlag(c, "--no-triangulate", &o->mapping.triangulate, "Keypoints the laser gives no point (above the scanner's view, depth edges) keep none "
                                                          "(default: they take one triangulated from their matches in the nearest prior images, known poses)");
  c->add_option("--tri-neighbours", o->mapping.triangulate_neighbours, "Nearest prior images searched for a keypoint's matches to triangulate")->capture_default_str();
  c->add_option("--tri-min-views", o->mapping.triangulate_min_views, "With --triangulate: fewest views of a triangulated point (its own included)")->capture_default_str();
  c->add_option("--tri-min-angle", o->mapping.triangulate_min_angle_deg, "With --triangulate: smallest angle between its own ray and another view's, degrees")->capture_default_str();
  c->add_option("--tri-max-px", o->mapping.triangulate_max_px, "With --triangulate: largest reprojection error in each kept view, px")->capture_default_str();
  c->add_option("--background-probes", o->mapping.max_background_probes, "Probe rays (of 8) that may meet a surface behind the keypoint's plane (an occluding edge)")->capture_default_str();
  c->add_flag("--no-hit-probes-background", o->mapping.no_hit_probe_is_background, "Count a probe ray that meets nothing as background");
  c->add_option("--probe-scale", o->mapping.probe_scale, "Probe rays at this many keypoint scales from the keypoint")->capture_default_str();
  c->add_option("--max-planarity", o->raycaster.max_planarity_ratio, "Smallest/middle eigenvalue of the support points' covariance, at most (points on a line have no plane)")->capture_default_str();
  c->add_option("--disc-scale", o->raycaster.radius_scale, "Disc radius of each cloud point, in local point spacings")->capture_default_str();
  c->add_option("--max-disc-radius", o->raycaster.max_radius_m, "Largest disc radius, metres")->capture_default_str();
  c->add_option("--min-views", o->mapping.min_views, "2: keep only 3D points another prior image confirms (matched keypoint reprojects within --verify-px); 1: keep unconfirmed points too")->capture_default_str();
  c->add_option("--verify-px", o->mapping.verify_px, "Reprojection error that confirms a point in another view, px")->capture_default_str();
  c->add_option("--contradict-px", o->mapping.contradict_px, "Reprojection error in another view that contradicts a point (dropped unless confirmed elsewhere), px")->capture_default_str();
  c->add_option("--verify-neighbours", o->mapping.verify_neighbours, "Nearest prior images each point is checked in")->capture_default_str();
  c->add_option("--verify-checks", o->mapping.verify_checks, "FLANN leaf checks of the descriptor matching of the multi-view check (more: slower, a few more matches)")->capture_default_str();
  c->add_option("--threads", o->mapping.threads, "Worker threads (0 = all cores)")->capture_default_str();
  c->add_option("--index-trees", o->index_trees, "Store the ground localizer's descriptor index with this many kd-trees (as geoloc-localize "
                                                 "--index-trees; 0 = none: the localizer then builds it at every start)")->capture_default_str();
  cli::SetRun(c, [o] { return RunAddImages(*o); });

  auto index_map = std::make_shared<std::string>();
  auto index_out = std::make_shared<std::string>();
  auto trees = std::make_shared<int>(DescriptorIndexOptions().num_trees);
  CLI::App* ix = app.add_subcommand("index", "Build the ground localizer's descriptor index (FLANN kd-trees over the keypoints with a 3D "
                                             "point) and store it in the map, so that opening the map only reads it. Derived data: the "
                                             "map's revision does not change");
  ix->add_option("--map", *index_map, "Map package with keypoints")->required()->check(CLI::ExistingFile);
  ix->add_option("--out", *index_out, "Package to write (default: --map, replaced atomically)");
  ix->add_option("--trees", *trees, "Randomized kd-trees (as geoloc-localize --index-trees)")->capture_default_str()->check(CLI::Range(1, 64));
  cli::SetRun(ix, [index_map, index_out, trees] {
    MapPackage m = ReadMapPackage(*index_map, MapReadOptions{true, true, false});
    if (m.keypoints.empty()) throw InputError(*index_map, "keypoints", "0", "the map has no keypoints to index (geoloc-map add-images)");
    StoreDescriptorIndex(&m, *trees);
    const std::string out = index_out->empty() ? *index_map : *index_out;
    const std::string revision = m.revision;
    const int minor = m.format_minor, major = m.format_major;
    WriteMapPackage(out, &m);
    const bool upgraded = minor != m.format_minor || major != m.format_major;
    if (m.revision != revision && !upgraded) throw InternalError("storing the descriptor index changed the map revision");
    std::cout << "wrote " << out << " (revision " << m.revision.substr(0, 12)
              << (upgraded ? ", new: the package was upgraded to format " + std::to_string(m.format_major) + "." + std::to_string(m.format_minor)
                           : ", unchanged")
              << ") with a descriptor index of " << m.descriptor_index->data.size() / 1e6 << " MB\n";
    return cli::kExitOk;
  });

  auto fo = std::make_shared<FillPointsOptions>();
  CLI::App* fp = app.add_subcommand("fill-points", "Give keypoints without a 3D point the point another keypoint map of the same prior images "
                                                   "and features triangulated (build-sfm --poses of the images add-images ray-cast); where both "
                                                   "have one they must agree, else the keypoint keeps none");
  fp->add_option("--map", fo->map, "Keypoint map to fill (add-images)")->required()->check(CLI::ExistingFile);
  fp->add_option("--from", fo->from, "Keypoint map of the same images, poses and features (build-sfm)")->required()->check(CLI::ExistingFile);
  fp->add_option("--out", fo->out, "Package to write (default: --map, replaced atomically; the new revision records the old as parent)");
  fp->add_option("--max-disagreement", fo->max_depth_disagreement, "Largest depth difference of a keypoint's two points, share of the depth")->capture_default_str();
  cli::AddFalseFlag(fp, "--keep-disagreeing", &fo->drop_disagreeing, "Keep this map's point where the two disagree (default: drop it)");
  fp->add_option("--index-trees", fo->index_trees, "Store the descriptor index with this many kd-trees (0 = none)")->capture_default_str()->check(CLI::Range(0, 64));
  cli::SetRun(fp, [fo] { return RunFillPoints(*fo); });

  auto map = std::make_shared<std::string>();
  auto gap = std::make_shared<int>(1);
  auto tol = std::make_shared<double>(2.0);
  CLI::App* e = app.add_subcommand("eval-keypoints", "Check the 3D points of a keypoint map: keypoints matched between prior images "
                                                      "(SIFT, ratio 0.8, mutual) must reproject onto each other through the known poses");
  e->add_option("--map", *map, "Map package with prior images")->required()->check(CLI::ExistingFile);
  e->add_option("--gap", *gap, "Compare each prior image with the one this many places after it")->capture_default_str();
  e->add_option("--tolerance", *tol, "Reprojection error that counts as correct, px")->capture_default_str();
  auto clouds = std::make_shared<std::vector<std::string>>();
  e->add_option("--cloud", *clouds, "Also project these clouds with the poses: the share of keypoints with a cloud point within "
                                    "--tolerance px")->check(CLI::ExistingFile);
  auto cloud_frame = std::make_shared<std::string>("crs");
  e->add_option("--cloud-frame", *cloud_frame, "Frame of the --cloud coordinates: crs (the map's CRS, as add-images --create "
                                               "--input-crs takes them), map, or scans (the scans a `geoloc-map build` map came from)")
      ->capture_default_str()->check(CLI::IsMember({"crs", "map", "scans"}));
  auto compare = std::make_shared<std::string>();
  e->add_option("--compare-map", *compare, "Another keypoint map of the same prior images with the same features (e.g. build-sfm of "
                                           "the frames add-images ray-cast): the depth ratio of their 3D points, by depth")->check(CLI::ExistingFile);
  auto held = std::make_shared<HeldOutCheck>();
  e->add_option("--check-images", held->images_dir, "Also check against images of known pose that are NOT in the map (held out: none of "
                                                    "add-images' checks saw them): each is matched with its nearest prior images")->check(CLI::ExistingDirectory);
  e->add_option("--check-list", held->list, "Names (relative to --check-images) of the held-out images (default: every image there not in the map)")->check(CLI::ExistingFile);
  e->add_option("--check-poses", held->poses, "Poses file (docs/formats/poses.md) of the held-out images")->check(CLI::ExistingFile);
  e->add_option("--check-camera", held->camera, "COLMAP cameras.txt of the held-out images")->check(CLI::ExistingFile);
  e->add_option("--check-frame", held->frame, "Frame of --check-poses: crs (as add-images --create --input-crs took them), map, or scans")
      ->capture_default_str()->check(CLI::IsMember({"crs", "map", "scans"}));
  e->add_option("--check-neighbours", held->neighbours, "Nearest prior images each held-out image is matched with")->capture_default_str()->check(CLI::PositiveNumber);
  cli::SetRun(e, [map, gap, tol, clouds, cloud_frame, compare, held] {
    if (!held->images_dir.empty() && (held->poses.empty() || held->camera.empty())) {
      throw InputError("--check-images", "value", held->images_dir, "needs --check-poses and --check-camera");
    }
    return RunEvalKeypoints(*map, *gap, *tol, *clouds, *cloud_frame, *compare, *held);
  });
}

}  // namespace geoloc::tools
