#pragma once
// Keypoint maps from an SfM reconstruction made by COLMAP (issue 6 path B): geoloc extracts its own SIFT features
// (formats/features, the same extractor the localizers use on queries, so map and query descriptors are alike),
// hands them to COLMAP through `feature_importer` (as RootSIFT, the form COLMAP's matcher is tuned for; converted
// back to L2 on import), lets COLMAP match them (`exhaustive_matcher` or
// `sequential_matcher`) and reconstruct: `point_triangulator` when the poses are known (KITTI, Strecha, surveyed
// images), `mapper` (free incremental SfM) otherwise. The reconstruction is then imported: every registered image
// becomes a prior image, every keypoint whose track passed the checks gets its track's 3D point.
// `ImportColmapReconstruction` also imports workspaces COLMAP made on its own (its own SIFT: descriptors converted
// from its L1-root normalization to geoloc's L2 form).
//
// The `colmap` CLI is a separate program: its version is checked (3.8 unless told otherwise), each stage's output
// is captured in <workspace>/logs/<stage>.log, a failing stage throws with the tail of its log, and every image
// COLMAP did not register is counted and named (COLMAP drops images silently).
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/features/features.h"
#include "formats/geometry/rigid3.h"
#include "formats/map_package/map_package.h"

namespace geoloc {

namespace colmap {
struct Model;
class Database;
}  // namespace colmap

struct SfmImportOptions {
  int min_track_length = 2;            // a 3D point seen in fewer images is not used
  double max_reprojection_error_px = 2.0;  // the point's reprojection into this image (and its mean error), px
  double min_triangulation_angle_deg = 1.5;  // largest angle between the track's rays, at least, degrees
  // Descriptors of the database: "colmap-l1root" (COLMAP's own SIFT with its default L1-root normalization, and
  // geoloc's SIFT as RunColmapReconstruction hands it to COLMAP: converted back to L2-normalized SIFT) or "geoloc"
  // (L2 SIFT used as it is: workspaces whose features/OPTIONS lacks "descriptors=l1root").
  std::string descriptors = "geoloc";
  // The images the reconstruction was asked for (their absence is reported as not registered); empty = every
  // image of the database.
  std::vector<std::string> expected_images;
  void Check() const;  // throws InputError naming the bad field
};

struct SfmImportSummary {
  size_t images = 0, keypoints = 0, with_point = 0;
  size_t points3d = 0, points3d_used = 0;
  size_t dropped_short_track = 0, dropped_reprojection = 0, dropped_angle = 0;  // keypoints
  double median_reprojection_px = 0;  // of the keypoints given a point, into their own image
  std::vector<std::string> not_registered;  // expected images (or the database's) that the model lacks
  std::string BriefReport() const;
};

// Appends the model's registered images (ids after the map's largest; names as in the model) and their keypoints
// to `map`, in the model's world frame (`map_from_model` maps it to the map frame: identity when COLMAP
// triangulated with the map's poses). The database must be the one the model was made from: an image of the model
// missing from it, or whose keypoint count differs from its 2D points in the model, throws InputError naming the
// image; nothing is appended then.
SfmImportSummary ImportColmapReconstruction(const colmap::Model& model, const colmap::Database& database,
                                            const SfmImportOptions& options, const Sim3d& map_from_model, MapPackage* map);

struct ColmapRunOptions {
  std::string colmap = "colmap";     // the executable
  std::string required_version = "3.8";  // "COLMAP <version>" in `colmap help`; empty = any
  std::string workspace;             // database.db, features/, input/, sparse/, logs/ (created)
  std::string matcher = "exhaustive";  // "exhaustive" or "sequential" (image order: video, drives)
  int sequential_overlap = 10;       // sequential matcher: neighbours on each side
  int threads = 0;                   // 0 = all cores
  double max_ratio = 0.8;            // COLMAP SiftMatching.max_ratio
  bool refine_intrinsics = false;    // let COLMAP's bundle adjustment refine focal length and principal point
  int init_min_inliers = 100;        // mapper: verified matches an initial image pair needs (COLMAP's default)
  FeatureOptions features;
  void Check() const;
};

struct ColmapRunSummary {
  std::string colmap_version;
  double seconds_features = 0, seconds_import = 0, seconds_matching = 0, seconds_reconstruction = 0;
  size_t verified_pairs = 0;
  std::string model_dir;             // the reconstruction imported (sparse/tri or sparse/<k>)
  size_t models = 0;                 // mapper: models COLMAP made (the largest is used)
  std::string BriefReport() const;
};

struct SfmImage {
  std::string name;  // relative to the image directory
  std::optional<Rigid3d> cam_from_map;  // all set (point_triangulator) or none (mapper)
};

// Runs features, matching and the reconstruction in options.workspace and returns the model directory's summary.
// Throws InputError for a missing or wrong-version colmap, images without the camera's size, a failing stage (with
// its log's tail). Reruns reuse the database (COLMAP skips images and pairs it already has).
ColmapRunSummary RunColmapReconstruction(const std::string& image_dir, const std::vector<SfmImage>& images, const Camera& camera,
                                         const ColmapRunOptions& options);

// "COLMAP 3.8" -> "3.8"; throws InputError when `colmap` cannot be run.
std::string ColmapVersion(const std::string& colmap);

}  // namespace geoloc
