#pragma once
// Which photos of a set overlap a query photo, from their SIFT descriptors alone: the image-retrieval step of
// incremental SfM (COLMAP's vocabulary-tree matching, Schoenberger et al. 2016) done by voting over one FLANN
// forest of every photo's descriptors (the map's DescriptorIndex, Muja & Lowe 2009). Each of the query's
// descriptors looks at its `nearest` nearest indexed descriptors; the farthest of them is the background (a scene
// point is seen in a few photos, not in that many), and every photo whose nearest descriptor among them lies within
// `ratio` x the background distance gets a vote: Lowe's ratio test against the background rather than the second
// nearest, which in overlapping photos is often the same point's twin. (Votes for the nearest descriptor's photo
// alone, and its near-ties, gave every photo of the real Chia flight 300-570 votes, overlapping or not.) The
// registration from neighbours ranks its candidates so where a photo has no GPS fix.
#include <memory>
#include <string>
#include <vector>

#include "formats/features/features.h"

namespace geoloc {

class DescriptorIndex;

struct PhotoRetrievalOptions {
  int keypoints_per_photo = 1500;  // the largest-scale keypoints of each photo indexed (and of the query searched)
  int nearest = 8;                 // nearest indexed descriptors looked at per query descriptor; the farthest is the background
  double ratio = 0.7;              // a photo votes when its nearest among them is within ratio x the background distance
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
