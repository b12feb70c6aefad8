#pragma once
// Which photos of a set overlap a query photo, from their SIFT descriptors alone: the image-retrieval step of
// incremental SfM (COLMAP's vocabulary-tree matching, Schoenberger et al. 2016) done by voting over one FLANN
// forest of every photo's descriptors (the map's DescriptorIndex, Muja & Lowe 2009). Each of the query's
// descriptors votes for the photo that holds its nearest descriptor, and for every other photo whose nearest
// descriptor is nearly as near (a scene point seen in several overlapping photos has a near-twin in each). The
// registration from neighbours ranks its candidates so where a photo has no GPS fix and no capture time.
#include <memory>
#include <string>
#include <vector>

#include "formats/features/features.h"

namespace geoloc {

class DescriptorIndex;

struct PhotoRetrievalOptions {
  int keypoints_per_photo = 1500;  // the largest-scale keypoints of each photo indexed (and of the query searched)
  int nearest = 5;                 // nearest indexed descriptors looked at per query descriptor
  double tie_ratio = 0.8;          // a photo's nearest among them votes when within distance(nearest) / tie_ratio
  int min_votes = 15;              // a photo ranks with this many votes at least
  void Check() const;              // throws InputError naming the bad field
};

struct RetrievedPhoto {
  int index = -1;  // into the photos given
  int votes = 0;
};

class PhotoRetrieval {
 public:
  // Indexes `photos` (their descriptors are copied; photos without any are never ranked). Throws InputError for bad
  // options.
  PhotoRetrieval(const std::vector<const ImageFeatures*>& photos, const PhotoRetrievalOptions& options);
  ~PhotoRetrieval();
  PhotoRetrieval(const PhotoRetrieval&) = delete;
  PhotoRetrieval& operator=(const PhotoRetrieval&) = delete;

  // The photos with min_votes votes or more from `query`, most votes first (ties: lower index first). `exclude`
  // (an index into the photos, or -1) never ranks: the query itself when it is one of them. Thread-safe.
  std::vector<RetrievedPhoto> Rank(const ImageFeatures& query, int exclude = -1) const;

  size_t indexed_descriptors() const;

 private:
  PhotoRetrievalOptions options_;
  std::unique_ptr<DescriptorIndex> index_;  // null when no photo has descriptors
};

}  // namespace geoloc
