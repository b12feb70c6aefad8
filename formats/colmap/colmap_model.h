#pragma once
// COLMAP sparse models (cameras, images, points3D) in COLMAP's text and binary formats, as COLMAP 3.8 writes them
// (its doc/format.rst), and COLMAP's feature database (colmap_database.h). geoloc reads models to import SfM
// reconstructions into map packages (`geoloc-map build-sfm`) and writes text models as the input of COLMAP's
// point_triangulator (known poses) and as an export.
//
// Binary layout (little endian): cameras.bin: uint64 n, then per camera int32 id, int32 model_id, uint64 width,
// uint64 height, double params[]. images.bin: uint64 n, then per image int32 id, double qw qx qy qz tx ty tz
// (cam_from_world), int32 camera_id, the name NUL-terminated, uint64 num_points2D, then per point double x, y,
// int64 point3D_id (-1 = none). points3D.bin: uint64 n, then per point uint64 id, double x y z, uint8 r g b,
// double error, uint64 track_length, then per element int32 image_id, int32 point2D_idx.
#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/geometry/rigid3.h"

namespace geoloc::colmap {

struct Image {
  int image_id = 0;
  int camera_id = 0;
  std::string name;
  Rigid3d cam_from_world;
  std::vector<Eigen::Vector2d> points2d;  // px, COLMAP's pixel convention (top-left pixel centre = 0.5)
  std::vector<std::int64_t> point3d_ids;  // one per point2d, -1 = none
};

struct TrackElement {
  int image_id = 0;
  int point2d_idx = 0;
};

struct Point3D {
  std::int64_t point3d_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();  // world frame of the model, its units
  std::uint8_t rgb[3] = {0, 0, 0};
  double error_px = -1;                           // mean reprojection error, px (-1 = unknown)
  std::vector<TrackElement> track;
};

struct Model {
  std::map<int, Camera> cameras;
  std::map<int, Image> images;
  std::map<std::int64_t, Point3D> points3d;
  std::string format;  // "text" or "binary": what it was read from
};

// Reads the model in `dir`: cameras.bin/images.bin/points3D.bin when present, else the .txt files. Throws
// InputError naming the file, the record and the field for a missing file, a truncated record, an unknown camera
// model, a non-finite value, a quaternion far from unit norm, an image whose camera is missing, or a track that
// names a missing image or point index.
Model ReadModel(const std::string& dir);
Model ReadTextModel(const std::string& dir);
Model ReadBinaryModel(const std::string& dir);

// Writes cameras.txt, images.txt and points3D.txt into `dir` (created), each file atomically.
void WriteTextModel(const std::string& dir, const Model& model);
// Writes cameras.bin, images.bin and points3D.bin (the layout above), each file atomically.
void WriteBinaryModel(const std::string& dir, const Model& model);

}  // namespace geoloc::colmap
