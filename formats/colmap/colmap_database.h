#pragma once
// COLMAP's feature database (SQLite; COLMAP 3.8 src/base/database.cc): cameras, images, keypoints and descriptors,
// read-only. Keypoints are float32 rows of 2 (x y), 4 (x y scale orientation) or 6 (x y a11 a12 a21 a22) columns in
// COLMAP's pixel convention (top-left pixel centre = 0.5); descriptors uint8 rows of 128 (COLMAP's SIFT, L1-root
// normalized unless extracted with --SiftExtraction.normalization L2, or whatever feature_importer was given).
#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"

namespace geoloc::colmap {

struct DatabaseImage {
  int image_id = 0;
  int camera_id = 0;
  std::string name;
};

class Database {
 public:
  // Opens read-only. Throws InputError naming the file when it is not a COLMAP database (missing tables).
  explicit Database(const std::string& path);
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  std::map<int, Camera> ReadCameras() const;
  std::vector<DatabaseImage> ReadImages() const;  // by image id
  // x px, y px, scale px, orientation rad. Empty when the image has no keypoints row. Throws InputError for a
  // blob whose size disagrees with rows x cols, or an unsupported column count.
  std::vector<Eigen::Vector4f> ReadKeypoints(int image_id) const;
  // Row-major rows x 128. Throws InputError for another column count or a size mismatch.
  std::vector<std::uint8_t> ReadDescriptors(int image_id) const;
  // Image pairs with verified geometry (two_view_geometries rows with inliers).
  size_t NumVerifiedPairs() const;
  const std::string& path() const { return path_; }

 private:
  struct Impl;
  std::string path_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace geoloc::colmap
