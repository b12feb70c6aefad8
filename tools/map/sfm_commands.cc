#include "tools/map/sfm_commands.h"

#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>

#include "formats/camera/pose_files.h"
#include "formats/colmap/colmap_database.h"
#include "formats/colmap/colmap_model.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/sha256.h"
#include "formats/features/features.h"
#include "formats/geodesy/crs.h"
#include "formats/image/exif.h"
#include "formats/map_package/map_package_io.h"
#include "localization/retrieval/descriptor_index.h"
#include "formats/pointcloud/point_cloud.h"
#include "mapping/scan_mapping/scan_mapper.h"
#include "mapping/sfm_mapping/colmap_sfm.h"
#include "tools/common/cli.h"
#include "tools/map/image_commands.h"
#include "tools/map/provenance.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

struct BuildSfmOptions {
  std::string images_dir, image_list, poses, camera, map, out, input_crs, workspace, colmap_workspace, colmap_model;
  int camera_id = -1;
  int index_trees = DescriptorIndexOptions().num_trees;
  ColmapRunOptions run;
  SfmImportOptions import;
  std::string colmap_descriptors;  // empty = by the workspace (geoloc's features/ or COLMAP's own SIFT)
  bool walls = false;              // run the scan-mapping steps on the triangulated points
  ScanMapperOptions walls_options;
};

// The scan-mapping steps (planes, outlines, levels, segments, corners) on the 3D points the import kept, in the map
// frame, whose z must be the vertical (checked against the points' own estimate); layers flagged "sfm".
void AddWallsFromSfmPoints(const MapPackage& from, ScanMapperOptions options, MapPackage* m, nlohmann::ordered_json* params) {
  PointCloud cloud;
  for (const ImageKeypoints& k : from.keypoints) {
    for (const Eigen::Vector3d& p : k.points) {
      if (std::isfinite(p.x())) cloud.xyz.push_back(p);
    }
  }
  options.estimate_vertical = false;  // the map frame stays the poses' frame
  options.check_axis_order = false;   // SfM points of a facade (little ground) look sideways to that check; the tilt warning below holds
  MapPackage walls;
  const ScanMapperSummary sum = BuildScanMap(cloud, options, &walls);
  const double tilt_deg = sum.vertical_normals.success ? sum.vertical_normals.tilt_deg : -1;
  std::cout << "walls from " << cloud.size() << " SfM points (keypoint observations): " << sum.BriefReport() << "\n";
  if (tilt_deg < 0) {
    GEOLOC_LOG(kWarning) << "the SfM points give no vertical estimate (" << sum.vertical_normals.reason << "): the map's z axis is taken as the vertical unchecked";
  } else if (tilt_deg > 3) {
    GEOLOC_LOG(kWarning) << "the SfM points' facades say the vertical is " << tilt_deg << " deg from the map's z axis: either the frame's z is not up (the "
                            "walls are then unreliable: give poses in a frame with z up, e.g. georeferenced) or the points hold facades of one "
                            "direction only (the estimate is then ambiguous)";
  }
  for (VerticalPlane p : walls.planes) {
    p.source = "sfm";
    m->planes.push_back(p);
  }
  m->outlines = walls.outlines;
  m->levels = walls.levels;
  m->segments = walls.segments;
  m->corners = walls.corners;
  (*params)["walls"] = {{"from", "sfm points (one per keypoint observation)"}, {"points", cloud.size()}, {"planes", walls.planes.size()},
                        {"levels", walls.levels.size()}, {"vertical_tilt_deg", tilt_deg}, {"voxel_m", options.voxel_m},
                        {"ransac_threshold_m", options.ransac_threshold_m}, {"min_plane_points", options.min_plane_points}};
}

// Without a camera file: the camera of the first image's EXIF 35 mm equivalent focal length (SIMPLE_RADIAL,
// principal point at the centre), refined by COLMAP's bundle adjustment.
Camera CameraFromExif(const std::string& path) {
  const ImageGeoTags tags = ReadImageGeoTags(path);
  if (!tags.focal_length_35mm || !(*tags.focal_length_35mm > 0)) {
    throw InputError(path, "EXIF FocalLengthIn35mmFilm", "missing", "give --camera (COLMAP cameras.txt): the image has no 35 mm equivalent focal length");
  }
  const GreyImage grey = ReadGreyImage(path, 1e9, 8);
  const int w = grey.full_width, h = grey.full_height;
  const double f_px = *tags.focal_length_35mm / 36.0 * std::max(w, h);
  GEOLOC_LOG(kWarning) << path << ": no --camera: intrinsics from EXIF (35 mm equivalent " << *tags.focal_length_35mm << " mm -> " << f_px
                       << " px, principal point at the centre), refined by COLMAP's bundle adjustment (the refined camera: <workspace>/cameras.txt)";
  return Camera::Create(CameraModelId::kSimpleRadial, f_px, w, h);
}

int RunBuildSfm(BuildSfmOptions o) {
  o.import.Check();
  const bool import_only = !o.colmap_workspace.empty();
  if (import_only && !o.poses.empty()) throw InputError("--poses", "value", o.poses, "not with --colmap-workspace (the workspace's model has the poses)");
  if (!o.map.empty() && !o.input_crs.empty()) throw InputError("--input-crs", "value", o.input_crs, "only for a new map (an existing --map keeps its georeference)");
  if (o.map.empty() && fs::exists(o.out)) throw InputError(o.out, "file", "exists", "build-sfm writes a new map; remove the file, or add to it with --map");
  if (!o.map.empty() && !import_only && o.poses.empty()) {
    throw InputError("--map", "value", o.map, "free SfM (no --poses) has its own arbitrary frame and scale: it cannot be added to an existing map; "
                                              "give the images' poses in the map frame, or build a new map");
  }

  MapPackage m;
  if (!o.map.empty()) m = ReadMapPackage(o.map);
  const std::string parent = m.revision;
  nlohmann::ordered_json in = nlohmann::ordered_json::array();
  ColmapRunSummary run;
  std::string model_dir, db_path;
  bool posed = false;
  size_t input_images = 0;
  if (import_only) {
    db_path = (fs::path(o.colmap_workspace) / "database.db").string();
    model_dir = !o.colmap_model.empty() ? o.colmap_model : (fs::path(o.colmap_workspace) / "sparse" / "0").string();
    if (o.colmap_descriptors.empty()) {
      const fs::path tag = fs::path(o.colmap_workspace) / "features" / "OPTIONS";
      std::string options;
      if (std::ifstream t(tag); t) std::getline(t, options);
      const bool geoloc_ws = fs::exists(tag);
      o.colmap_descriptors = geoloc_ws && options.find("descriptors=l1root") == std::string::npos ? "geoloc" : "colmap-l1root";
      GEOLOC_LOG(kInfo) << "descriptors of " << db_path << ": "
                        << (!geoloc_ws ? "COLMAP's own SIFT, converted from L1-root to L2 normalization"
                                       : o.colmap_descriptors == "geoloc" ? "geoloc's L2 SIFT (an older geoloc-map build-sfm workspace)"
                                                                          : "geoloc's SIFT as handed to COLMAP (L1-root), converted back to L2");
    }
    o.import.descriptors = o.colmap_descriptors;
    if (!o.map.empty()) GEOLOC_LOG(kWarning) << "importing a COLMAP model into an existing map: its frame is taken as the map frame";
  } else {
    const std::vector<std::string> names = ReadImageNames(o.images_dir, o.image_list);
    if (names.size() < 2) throw InputError(o.images_dir, "images", std::to_string(names.size()), "SfM needs at least 2 images");
    Camera camera;
    if (!o.camera.empty()) {
      camera = SelectCamera(ReadCamerasFile(o.camera), o.camera_id, o.camera);
      in.push_back({{"file", o.camera}, {"sha256", FileSha256(o.camera)}});
    } else {
      camera = CameraFromExif((fs::path(o.images_dir) / names[0]).string());
      o.run.refine_intrinsics = true;
    }
    input_images = names.size();
    o.import.expected_images = names;
    std::vector<SfmImage> images;
    std::map<std::string, Rigid3d> poses;
    if (!o.poses.empty()) {
      for (const NamedPose& p : ReadPosesFile(o.poses)) poses[p.name] = p.cam_from_world;
      posed = true;
      in.push_back({{"file", o.poses}, {"sha256", FileSha256(o.poses)}});
    }
    for (const std::string& n : names) {
      SfmImage im{n, std::nullopt};
      if (posed) {
        const auto it = poses.find(n);
        if (it == poses.end()) throw InputError(o.poses, "pose", n, "no pose for this image; every image needs one (choose them with --image-list)");
        im.cam_from_map = it->second;
      }
      images.push_back(im);
    }
    o.run.workspace = !o.workspace.empty() ? o.workspace : o.out + ".colmap";
    run = RunColmapReconstruction(o.images_dir, images, camera, o.run);
    std::cout << run.BriefReport() << "\n";
    model_dir = run.model_dir;
    db_path = (fs::path(o.run.workspace) / "database.db").string();
    o.import.descriptors = "colmap-l1root";  // RunColmapReconstruction hands COLMAP RootSIFT
  }
  const colmap::Model model = colmap::ReadModel(model_dir);
  if (!import_only) {
    // The cameras as COLMAP left them (refined when --refine-intrinsics or no --camera): the queries' camera file.
    const std::string cams = (fs::path(o.run.workspace) / "cameras.txt").string();
    WriteCamerasFile(cams, model.cameras);
    std::cout << "cameras of the reconstruction" << (o.run.refine_intrinsics ? " (refined)" : "") << ": " << cams
              << " (geoloc-localize --camera)\n";
  }
  const colmap::Database db(db_path);
  const SfmImportSummary sum = ImportColmapReconstruction(model, db, o.import, Sim3d(), &m);
  std::cout << sum.BriefReport() << "\n";
  if (!sum.not_registered.empty()) {
    GEOLOC_LOG(kWarning) << sum.not_registered.size() << " images of " << db_path << " were not registered by COLMAP and are not in the map";
  }
  if (sum.with_point == 0) throw InputError(model_dir, "keypoints with a 3D point", "0", "the reconstruction gave no keypoint a 3D point");

  if (o.map.empty()) {
    if (!o.input_crs.empty()) {
      m.georeference = Georeference(Crs::Parse(o.input_crs, "--input-crs"), Sim3d());
      m.georeference_quality.method = "input-crs";
    } else if (posed) {
      GEOLOC_LOG(kWarning) << "no --input-crs: the new map is in the frame of the poses, not georeferenced";
    } else if (import_only) {
      GEOLOC_LOG(kWarning) << "no --input-crs: the new map is in the imported model's frame, not georeferenced";
    } else {
      GEOLOC_LOG(kWarning) << "free SfM (no --poses): the map is in COLMAP's arbitrary frame and scale, not georeferenced; "
                              "georeference it with `geoloc-map georef --gps-from-exif` or --gcp";
    }
    m.title = "keypoint map from a COLMAP reconstruction of " + std::to_string(sum.images) + " images";
  }
  const auto& f = o.run.features;
  nlohmann::ordered_json params = {
      {"source", import_only ? "colmap-workspace" : (posed ? "colmap point_triangulator (known poses)" : "colmap mapper (free SfM)")},
      {"frame", posed || import_only ? "poses" : "colmap-arbitrary"},
      {"colmap_version", import_only ? "unknown (imported)" : run.colmap_version},
      {"colmap_workspace", import_only ? o.colmap_workspace : o.run.workspace},
      {"model", model_dir},
      {"descriptors", o.import.descriptors},
      {"features", {{"type", "SIFT-128-uint8 (OpenCV)"}, {"max_features", f.max_features}, {"equalization", f.equalization},
                    {"contrast_threshold", f.contrast_threshold}, {"edge_threshold", f.edge_threshold}, {"octave_layers", f.octave_layers}}},
      {"matcher", o.run.matcher}, {"max_ratio", o.run.max_ratio}, {"init_min_inliers", o.run.init_min_inliers}, {"refine_intrinsics", o.run.refine_intrinsics},
      {"min_track_length", o.import.min_track_length}, {"max_reprojection_error_px", o.import.max_reprojection_error_px},
      {"min_triangulation_angle_deg", o.import.min_triangulation_angle_deg}, {"input_crs", o.input_crs},
      {"summary", {{"input_images", input_images}, {"registered", sum.images}, {"not_registered", sum.not_registered},
                   {"keypoints", sum.keypoints}, {"with_point", sum.with_point}, {"points3d", sum.points3d}, {"points3d_used", sum.points3d_used},
                   {"dropped_short_track", sum.dropped_short_track}, {"dropped_reprojection", sum.dropped_reprojection}, {"dropped_angle", sum.dropped_angle},
                   {"median_reprojection_px", sum.median_reprojection_px}, {"verified_pairs", run.verified_pairs}}}};
  if (o.walls) {
    if (!m.planes.empty()) throw InputError(o.map, "planes", std::to_string(m.planes.size()), "--walls needs a map without walls (this one has planes already)");
    AddWallsFromSfmPoints(m, o.walls_options, &m, &params);
  }
  in.push_back({{"file", db_path}, {"sha256", FileSha256(db_path)}});
  m.provenance.push_back(MakeProvenance("prior_images, keypoints (sfm)", params, in));
  m.parent_revision = parent;
  if (o.index_trees > 0) StoreDescriptorIndex(&m, o.index_trees);
  WriteMapPackage(o.out, &m);
  std::cout << "wrote " << o.out << " revision " << m.revision << ": " << m.images.size() << " prior images"
            << (m.descriptor_index ? ", with the descriptor index" : "") << "\n";
  return cli::kExitOk;
}

}  // namespace

void AddSfmCommands(CLI::App& app) {
  auto o = std::make_shared<BuildSfmOptions>();
  CLI::App* c = app.add_subcommand(
      "build-sfm",
      "Keypoint map from an SfM reconstruction by COLMAP: geoloc's SIFT features imported into COLMAP, matched, and "
      "triangulated with the known poses (--poses: point_triangulator) or reconstructed freely (mapper); or import an "
      "existing COLMAP workspace (--colmap-workspace). Every keypoint on a checked track gets its 3D point");
  c->add_option("--images", o->images_dir, "Directory of the images")->check(CLI::ExistingDirectory);
  c->add_option("--image-list", o->image_list, "Names (relative to --images) of the images, one per line (default: every image of --images)")->check(CLI::ExistingFile);
  c->add_option("--poses", o->poses, "Known poses (docs/formats/poses.md): triangulate with them (map frame = their frame); without: free SfM")->check(CLI::ExistingFile);
  c->add_option("--camera", o->camera, "COLMAP cameras.txt with the images' camera (kept fixed unless --refine-intrinsics); default: from the first image's EXIF 35 mm equivalent focal length, refined")->check(CLI::ExistingFile);
  c->add_option("--camera-id", o->camera_id, "Camera of --camera to use when it holds several");
  c->add_option("--out", o->out, "Map package to write")->required();
  c->add_option("--map", o->map, "Add the images to this map (same frame) instead of starting a new one")->check(CLI::ExistingFile);
  c->add_option("--input-crs", o->input_crs, "New map: CRS of the poses' frame (EPSG:<code>, UTM:32N, ENU:lat,lon,h); default: not georeferenced");
  c->add_option("--workspace", o->workspace, "COLMAP workspace (database.db, features/, sparse/, logs/); reruns reuse it (default: <out>.colmap)");
  c->add_option("--colmap-workspace", o->colmap_workspace, "Import this existing COLMAP workspace (database.db and sparse/0) instead of running COLMAP")->check(CLI::ExistingDirectory);
  c->add_option("--colmap-model", o->colmap_model, "With --colmap-workspace: the model directory (text or binary; default <workspace>/sparse/0)")->check(CLI::ExistingDirectory);
  c->add_option("--colmap-descriptors", o->colmap_descriptors, "With --colmap-workspace: colmap-l1root (COLMAP's own SIFT, or geoloc's as build-sfm hands it to COLMAP) or geoloc (L2 SIFT as it is); default: by the workspace")
      ->check(CLI::IsMember({"geoloc", "colmap-l1root"}));
  c->add_option("--colmap", o->run.colmap, "The colmap executable")->capture_default_str();
  c->add_option("--colmap-version", o->run.required_version, "COLMAP version required (prefix of `colmap help`'s; empty = any)")->capture_default_str();
  c->add_option("--matcher", o->run.matcher, "exhaustive, or sequential (images in order: drives, video)")->check(CLI::IsMember({"exhaustive", "sequential"}))->capture_default_str();
  c->add_option("--sequential-overlap", o->run.sequential_overlap, "Sequential matcher: neighbours matched on each side")->capture_default_str();
  c->add_option("--max-ratio", o->run.max_ratio, "COLMAP matching ratio test")->capture_default_str();
  c->add_option("--init-min-inliers", o->run.init_min_inliers, "Free SfM: verified matches an initial image pair needs (COLMAP Mapper.init_min_num_inliers)")->capture_default_str();
  c->add_flag("--refine-intrinsics", o->run.refine_intrinsics, "Let COLMAP's bundle adjustment refine the focal length (and distortion)");
  c->add_option("--threads", o->run.threads, "Threads for features and COLMAP (0 = all cores)")->capture_default_str();
  auto& f = o->run.features;
  c->add_option("--max-features", f.max_features, "SIFT keypoints kept per image, strongest first (0 = all)")->capture_default_str();
  c->add_option("--equalization", f.equalization, "Contrast normalization before SIFT: none, global (seed 001) or clahe")->capture_default_str();
  c->add_option("--contrast-threshold", f.contrast_threshold, "SIFT DoG contrast threshold")->capture_default_str();
  c->add_option("--min-track-length", o->import.min_track_length, "Images a 3D point must be seen in")->capture_default_str();
  c->add_option("--max-reprojection-error", o->import.max_reprojection_error_px, "Largest reprojection error of a keypoint's 3D point (and the track's mean), px")->capture_default_str();
  c->add_option("--min-triangulation-angle", o->import.min_triangulation_angle_deg, "Smallest largest angle between a track's rays, degrees")->capture_default_str();
  c->add_flag("--walls", o->walls, "Also run the scan-mapping steps (vertical planes, outlines, levels, segments, corners) on the triangulated points, flagged sfm; the map's z must be up");
  c->add_option("--walls-voxel", o->walls_options.voxel_m, "--walls: voxel size, metres")->capture_default_str();
  c->add_option("--walls-min-points", o->walls_options.min_plane_points, "--walls: smallest plane, points after downsampling")->capture_default_str();
  c->add_option("--walls-ransac-threshold", o->walls_options.ransac_threshold_m, "--walls: point-to-plane inlier distance, metres")->capture_default_str();
  c->add_option("--index-trees", o->index_trees, "Store the ground localizer's descriptor index with this many kd-trees (0 = none)")->capture_default_str();
  cli::SetRun(c, [o] {
    if (o->colmap_workspace.empty() && o->images_dir.empty()) throw InputError("--images", "value", "(none)", "give --images (to run COLMAP) or --colmap-workspace (to import)");
    return RunBuildSfm(*o);
  });
}

}  // namespace geoloc::tools
