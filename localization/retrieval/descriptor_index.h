#pragma once
// The in-memory descriptor index of a map: every SIFT descriptor of the map's prior images in one FLANN forest (OpenCV's flann module) of
// randomized kd-trees (Muja & Lowe 2009), searched approximately with a bounded number of leaf checks. The ground
// localizer matches query descriptors against it to retrieve prior images and 2D-3D matches in one pass.
#include <cstdint>
#include <memory>
#include <vector>

#include "formats/map_package/map_package.h"

namespace geoloc {

struct DescriptorIndexOptions {
  int num_trees = 4;             // randomized kd-trees in the forest
  int checks = 32;               // leaves visited per query (speed / recall trade-off; docs/benchmarks.md: 32 and 64 gave the same poses)
  bool only_with_points = true;  // index only keypoints that have a 3D point (the only ones PnP can use)
  unsigned seed = 1;             // of the random kd-tree splits
  bool Check() const;            // throws InputError naming the bad field
};

struct DescriptorMatch {
  int image_id = -1;        // prior image of the map
  int keypoint = -1;        // index into that image's keypoints
  float distance_sq = 0;    // squared L2 distance between the descriptors
};

class DescriptorIndex {
 public:
  // Throws InputError if the keypoints hold no descriptor to index, or descriptors are not SIFT-128-uint8.
  // With `stored` (a map's StoredDescriptorIndex) of the same kind and build options, the trees are read from it
  // instead of being built (the same index, in a fraction of the time); otherwise they are built.
  DescriptorIndex(const std::vector<ImageKeypoints>& keypoints, const DescriptorIndexOptions& options = DescriptorIndexOptions(),
                  const StoredDescriptorIndex* stored = nullptr);
  ~DescriptorIndex();
  DescriptorIndex(const DescriptorIndex&) = delete;
  DescriptorIndex& operator=(const DescriptorIndex&) = delete;

  size_t size() const { return refs_.size(); }
  // True when the trees were read from a stored index rather than built.
  bool loaded_from_storage() const { return loaded_; }
  // The trees for the map package (kind kStoredKind, params = StoredParams(options)); keypoints_sha256 left empty.
  StoredDescriptorIndex Serialize() const;
  static constexpr const char* kStoredKind = "cvflann-kdtree-1";
  static std::string StoredParams(const DescriptorIndexOptions& options);
  // The k nearest map descriptors of each of the n query descriptors (row-major n x 128), nearest first.
  // Thread-safe for concurrent searches.
  std::vector<std::vector<DescriptorMatch>> Search(const std::uint8_t* descriptors, size_t n, int k) const;

 private:
  struct Impl;
  DescriptorIndexOptions options_;
  std::vector<std::pair<int, int>> refs_;  // (image id, keypoint) of every indexed row
  std::unique_ptr<Impl> impl_;
  bool loaded_ = false;
};

}  // namespace geoloc
