#pragma once
// Keypoint maps from prior images of known pose and a laser point cloud (seed 001, sec. 2.1): SIFT keypoints of
// each image, each given the 3D position where its viewing ray first meets the cloud. A keypoint keeps no point
// when the ray meets nothing, meets the surface at a grazing angle, meets a surface that is not locally flat, or
// lands on a depth discontinuity (probe rays around the keypoint disagree with the local plane): a wrong depth is
// worse than none, since the localizer trusts every 2D-3D match it is given.
#include <optional>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/camera/triangulation.h"
#include "formats/features/features.h"
#include "formats/geometry/point_raycaster.h"
#include "formats/geometry/rigid3.h"
#include "formats/map_package/map_package.h"
#include "mapping/image_mapping/free_space.h"

namespace geoloc {

struct PosedImagesOptions {
  FeatureOptions features;
  double max_range_m = 150;          // rays are cast this far, metres
  double max_incidence_deg = 80;     // angle between the ray and the surface normal, degrees
  double max_plane_rms_m = 0.05;     // local flatness of the surface around the hit, metres
  bool accept_rough_surfaces = true; // not flat: keep the laser points' median depth when they agree (see .cc)
  double max_lateral_px = 8.0;       // a cloud point must lie this close to the ray (in pixels at its depth)
  int max_rim_skips = 8;             // discs grazed farther than that from their point that the ray passes behind
  double probe_offset_px = 1.5;      // probe rays at max(probe_offset_px, probe_scale * keypoint scale) around
  double probe_scale = 0.5;          // each keypoint (8 directions), px

  int max_background_probes = 0;     // probes (of 8) allowed to meet a surface behind the local plane
  bool no_hit_probe_is_background = false;  // a probe that meets nothing counts as background
  double max_probe_depth_error = 0.04;  // probe depth vs the local plane, relative to the depth
  double min_probe_depth_error_m = 0.05;  // ... but never tighter than this, metres
  // Multi-view check (docs/architecture.md): each 3D point's keypoint, matched in the verify_neighbours nearest
  // prior images (centres within verify_max_distance_m, views within 75 deg), must reproject within verify_px.
  int min_views = 1;                 // 2: keep only points confirmed by another view; 1: keep unconfirmed ones too
  bool drop_contradicted = true;     // drop points another view contradicts (and none confirms)
  double verify_px = 3.0;            // a matched keypoint this close to the reprojection confirms the point, px
  double contradict_px = 10.0;       // one farther than this contradicts it, px
  double verify_max_distance_m = 40; // metres
  int verify_neighbours = 6;
  int verify_checks = 32;            // FLANN leaf checks of the descriptor matching in the multi-view check
  // Keypoints the laser gave no point (rays above the scanner's field of view, depth edges, ...) may take one
  // triangulated from their matches in the same neighbouring prior images (known poses): at least
  // triangulate_min_views views (this one included), rays at least triangulate_min_angle_deg apart, every view's
  // reprojection within triangulate_max_px after the refinement (views beyond it are dropped one by one).
  bool triangulate = true;
  int triangulate_neighbours = 10;   // nearest prior images searched for its matches (as verify_neighbours)
  int triangulate_min_views = 2;
  double triangulate_min_angle_deg = 1.0;
  double triangulate_max_px = 1.5;
  int threads = 0;                   // worker threads, 0 = all cores
  void Check() const;                // throws InputError naming the bad field
};

struct PosedImage {
  std::string name;       // stored in the package, relative to the image root
  std::string path;       // file to read
  Camera camera;
  Rigid3d cam_from_map;
};

struct PosedImagesSummary {
  size_t images = 0, keypoints = 0, with_point = 0;
  size_t dropped_no_hit = 0, dropped_grazing = 0, dropped_not_flat = 0, dropped_discontinuity = 0;
  size_t dropped_contradicted = 0, dropped_unverified = 0, verified = 0;
  size_t dropped_unobserved = 0;  // the space in front of the hit was never seen empty by a scanner
  size_t triangulated = 0;        // of the keypoints without a laser point, given a triangulated one (counted in with_point)
  double seconds_features = 0, seconds_raycast = 0, seconds_verify = 0, seconds_total = 0;  // features/raycast summed over threads
  std::string BriefReport() const;
};

// Appends the images (ids after the map's largest) and their keypoints to `map`. The cloud must be in the map
// frame. Throws InputError naming the image for an unreadable image or one whose size differs from its camera's;
// nothing is appended then.
// With `free_space`, hits whose ray crossed space no scanner saw empty are dropped (see free_space.h).
PosedImagesSummary AddPosedImages(const std::vector<PosedImage>& images, const PointRaycaster& cloud,
                                  const PosedImagesOptions& options, MapPackage* map,
                                  const ScannerFreeSpace* free_space = nullptr);

}  // namespace geoloc
