#pragma once
// The map package: the contract between geoloc's mapping tools (which write it) and its localizers (which read
// it). In memory, this struct; on disk, one GeoPackage file (docs/formats/map-package.md, map_package_io.h).
// Every coordinate here is in the map frame (metres, z up); the georeference maps it to a real CRS.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/geodesy/georeference.h"
#include "formats/geometry/rigid3.h"

namespace geoloc {

// The on-disk format version this build writes. Readers accept every minor version of the same major.
inline constexpr int kMapFormatMajor = 1;
inline constexpr int kMapFormatMinor = 2;  // 1.1: the optional stored descriptor index; 1.2: VerticalPlane::outward

struct VerticalPlane {
  int id = 0;
  Eigen::Vector2d normal = Eigen::Vector2d::UnitX();  // horizontal unit normal (map frame)
  double offset_m = 0;                                // normal . p for points p of the plane
  Eigen::Vector2d a = Eigen::Vector2d::Zero();        // footprint segment, map xy metres
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  double z_min_m = 0, z_max_m = 0;                    // vertical extent of its points
  int num_points = 0;
  double rms_m = 0;                                   // RMS point-to-plane distance of the inliers
  std::string source = "scan";                        // "scan", "sfm" or "ground-truth"
  bool outward = false;  // true: `normal` points out of the building, to the side the scanner (or the cameras)
                         // saw; false: its sign is arbitrary (a free-standing wall, a wall on a roof, no evidence)
};

// The alpha-shape outline of a plane's points, a closed ring in the map frame (on the plane).
struct PlaneOutline {
  int plane_id = 0;
  double alpha_m = 0;
  std::vector<Eigen::Vector3d> ring;
};

struct HeightLevel {
  int id = 0;
  double z_m = 0;      // weighted average height of the level (seed 000, eq. 5)
  double weight = 0;   // share of the clusters' points at this level
};

// A 2D line segment of one height level: the footprint of a wall whose height range reaches that level.
struct LevelSegment {
  int id = 0;
  int level_id = 0;
  int plane_id = -1;  // the wall it comes from, -1 if none
  Eigen::Vector2d a = Eigen::Vector2d::Zero(), b = Eigen::Vector2d::Zero();
};

// Where two segments of a level meet: (x, y, h_l).
struct LevelCorner {
  int id = 0;
  int level_id = 0;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  int segment_a = -1, segment_b = -1;
};

struct PriorImage {
  int id = 0;
  std::string name;        // file name relative to the image root the map was built from
  Camera camera;
  Rigid3d cam_from_map;
  std::string image_sha256;  // of the image file, when known
};

// Keypoints of one prior image: positions, SIFT descriptors, and 3D map points (NaN when a keypoint has none).
struct ImageKeypoints {
  int image_id = 0;
  std::string descriptor_type = "SIFT-128-uint8";
  std::vector<Eigen::Vector4f> keypoints;  // x px, y px, scale px, orientation rad
  std::vector<std::uint8_t> descriptors;   // row-major, keypoints.size() x 128
  std::vector<Eigen::Vector3d> points;     // map frame metres, one per keypoint, NaN = none
  size_t NumWithPoint() const;
};

struct LayerProvenance {
  std::string layer;            // "planes", "keypoints", "georeference", ...
  std::string tool;             // "geoloc-map 0.1.0"
  std::string command_line;
  std::string parameters_json;  // every option, with its value
  std::string inputs_json;      // [{"file": ..., "sha256": ...}]
  std::string time_utc;         // ISO 8601
};

// How the georeference was obtained and how good it is.
struct GeoreferenceQuality {
  std::string method = "none";  // "none", "gcp", "gps", "ground-truth"
  int num_points = 0, num_inliers = 0;
  double rms_m = 0;
  std::string residuals_json = "[]";
};

// A built descriptor index stored with the map (`geoloc-map index`): derived data, not part of the revision, valid
// only for the keypoints layer whose checksum it names (a stale one is ignored with a warning, never used).
struct StoredDescriptorIndex {
  std::string kind;              // what built it and how it is read back, e.g. "cvflann-kdtree-1"
  std::string params;            // the build options as JSON (trees, seed, which keypoints)
  std::string keypoints_sha256;  // checksum of the keypoints layer it indexes
  std::vector<std::uint8_t> data;
};

struct MapPackage {
  int format_major = kMapFormatMajor;
  int format_minor = kMapFormatMinor;
  std::string revision;         // content hash (set by WriteMapPackage / verified by ReadMapPackage)
  std::string parent_revision;  // revision this one was derived from, empty for a new map
  std::string title;
  Georeference georeference;    // not georeferenced by default
  GeoreferenceQuality georeference_quality;
  std::vector<VerticalPlane> planes;
  std::vector<PlaneOutline> outlines;
  std::vector<HeightLevel> levels;
  std::vector<LevelSegment> segments;
  std::vector<LevelCorner> corners;
  std::vector<PriorImage> images;
  std::vector<ImageKeypoints> keypoints;
  std::vector<LayerProvenance> provenance;
  std::optional<StoredDescriptorIndex> descriptor_index;  // read with the keypoints; see StoredDescriptorIndex

  // Throws InputError naming `source`, the layer, the record and the field for broken references (a segment of
  // an unknown level, keypoints of an unknown image, descriptor sizes that disagree), duplicate ids and
  // non-finite values.
  void Check(const std::string& source) const;
};

// The scan frame -> map frame similarity of a map built by `geoloc-map build` from laser scans: its provenance
// records map = R (scan - shift) (the vertical correction R and the local-origin shift). Empty for other maps.
std::optional<Sim3d> MapFromScanFrame(const MapPackage& map);

// True for a map whose frame has no known scale: made by free SfM (`build-sfm` without poses: provenance
// "frame": "colmap-arbitrary") and not scaled since (a later provenance record with "map_scaled_by").
bool MapFrameIsUnscaled(const MapPackage& map);

// The corners a nadir view sees: of the corners at one x, y (within 0.3 m; one per level its walls reach) the
// highest, skipping corners whose segments the map lacks. Pointers into map.corners, in their order.
std::vector<const LevelCorner*> CornersSeenFromAbove(const MapPackage& map);

// Multiplies every coordinate of the map frame by `scale` (> 0): planes, outlines, levels, segments, corners, the
// prior images' camera centres and the keypoints' 3D points. Orientations and descriptors do not change.
void ScaleMapFrame(double scale, MapPackage* map);

}  // namespace geoloc
