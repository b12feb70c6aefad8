#include "localization/overhead/photo_retrieval.h"

#include <algorithm>
#include <numeric>

#include "formats/core/error.h"
#include "formats/map_package/map_package.h"
#include "localization/retrieval/descriptor_index.h"

namespace geoloc {
namespace {

// The indices of the `n` largest-scale keypoints of `f` (all when it has fewer), in their order in `f`.
std::vector<size_t> LargestScale(const ImageFeatures& f, int n) {
  std::vector<size_t> order(f.size());
  std::iota(order.begin(), order.end(), size_t{0});
  if (order.size() > static_cast<size_t>(n)) {
    std::nth_element(order.begin(), order.begin() + n, order.end(), [&](size_t a, size_t b) { return f.keypoints[a][2] > f.keypoints[b][2]; });
    order.resize(static_cast<size_t>(n));
    std::sort(order.begin(), order.end());
  }
  return order;
}

std::vector<std::uint8_t> DescriptorsOf(const ImageFeatures& f, const std::vector<size_t>& rows) {
  std::vector<std::uint8_t> d(rows.size() * 128);
  for (size_t i = 0; i < rows.size(); ++i) std::copy_n(f.descriptors.begin() + static_cast<std::ptrdiff_t>(rows[i] * 128), 128, d.begin() + static_cast<std::ptrdiff_t>(i * 128));
  return d;
}

}  // namespace

void PhotoRetrievalOptions::Check() const {
  if (keypoints_per_photo < 1) throw InputError("photo retrieval options", "keypoints_per_photo", std::to_string(keypoints_per_photo), "expected >= 1");
  if (nearest < 2 || nearest > 64) throw InputError("photo retrieval options", "nearest", std::to_string(nearest), "expected 2-64");
  if (!(ratio > 0 && ratio < 1)) throw InputError("photo retrieval options", "ratio", std::to_string(ratio), "expected in (0, 1)");
  if (min_votes < 1) throw InputError("photo retrieval options", "min_votes", std::to_string(min_votes), "expected >= 1");
}

PhotoRetrieval::PhotoRetrieval(const std::vector<const ImageFeatures*>& photos, const PhotoRetrievalOptions& options) : options_(options) {
  options_.Check();
  std::vector<ImageKeypoints> keypoints;
  for (size_t i = 0; i < photos.size(); ++i) {
    const ImageFeatures* f = photos[i];
    if (!f || f->size() == 0 || f->descriptors.size() != 128 * f->size()) continue;
    const std::vector<size_t> rows = LargestScale(*f, options_.keypoints_per_photo);
    ImageKeypoints k;
    k.image_id = static_cast<int>(i);
    for (size_t r : rows) k.keypoints.push_back(f->keypoints[r]);
    k.descriptors = DescriptorsOf(*f, rows);
    keypoints.push_back(std::move(k));
  }
  if (keypoints.empty()) return;
  DescriptorIndexOptions io;
  io.only_with_points = false;  // photos, not a map: no keypoint has a 3D point
  index_ = std::make_unique<DescriptorIndex>(keypoints, io);
}

PhotoRetrieval::~PhotoRetrieval() = default;

size_t PhotoRetrieval::indexed_descriptors() const { return index_ ? index_->size() : 0; }

std::vector<RetrievedPhoto> PhotoRetrieval::Rank(const ImageFeatures& query, int exclude) const {
  std::vector<RetrievedPhoto> ranked;
  if (!index_ || query.size() == 0 || query.descriptors.size() != 128 * query.size()) return ranked;
  const std::vector<size_t> rows = LargestScale(query, options_.keypoints_per_photo);
  const std::vector<std::uint8_t> d = DescriptorsOf(query, rows);
  // One more neighbour than asked when the query itself is indexed: its own descriptors come first.
  const int k = options_.nearest + (exclude >= 0 ? 1 : 0);
  const std::vector<std::vector<DescriptorMatch>> found = index_->Search(d.data(), rows.size(), k);
  std::vector<int> votes;
  const double ratio_sq = options_.ratio * options_.ratio;
  std::vector<int> voted;
  std::vector<const DescriptorMatch*> others;
  for (const std::vector<DescriptorMatch>& matches : found) {
    others.clear();
    for (const DescriptorMatch& m : matches) {
      if (m.image_id >= 0 && m.image_id != exclude && others.size() < static_cast<size_t>(options_.nearest)) others.push_back(&m);
    }
    if (others.size() < static_cast<size_t>(options_.nearest)) continue;  // too few indexed descriptors for a background
    const double background_sq = others.back()->distance_sq;  // the nearest-th of the other photos' descriptors
    voted.clear();
    for (const DescriptorMatch* m : others) {  // nearest first
      if (m->distance_sq > ratio_sq * background_sq) break;
      if (std::find(voted.begin(), voted.end(), m->image_id) != voted.end()) continue;
      voted.push_back(m->image_id);
      if (static_cast<size_t>(m->image_id) >= votes.size()) votes.resize(static_cast<size_t>(m->image_id) + 1, 0);
      ++votes[static_cast<size_t>(m->image_id)];
    }
  }
  for (size_t i = 0; i < votes.size(); ++i) {
    if (votes[i] >= options_.min_votes) ranked.push_back({static_cast<int>(i), votes[i]});
  }
  std::stable_sort(ranked.begin(), ranked.end(), [](const RetrievedPhoto& a, const RetrievedPhoto& b) { return a.votes > b.votes; });
  return ranked;
}

}  // namespace geoloc
