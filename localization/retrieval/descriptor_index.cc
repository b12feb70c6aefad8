#include "localization/retrieval/descriptor_index.h"

#include <opencv2/core.hpp>
#include <opencv2/flann.hpp>

#include <string>

#include "formats/core/error.h"

namespace geoloc {

bool DescriptorIndexOptions::Check() const {
  if (num_trees < 1 || num_trees > 64) throw InputError("descriptor index options", "num_trees", std::to_string(num_trees), "expected 1-64");
  if (checks < 1) throw InputError("descriptor index options", "checks", std::to_string(checks), "expected >= 1");
  return true;
}

struct DescriptorIndex::Impl {
  std::vector<float> data;  // the index keeps a pointer to it
  std::unique_ptr<cv::flann::Index> index;
};

DescriptorIndex::DescriptorIndex(const std::vector<ImageKeypoints>& keypoints, const DescriptorIndexOptions& options)
    : options_(options), impl_(new Impl) {
  options.Check();
  size_t n = 0;
  for (const ImageKeypoints& k : keypoints) {
    if (k.descriptor_type != "SIFT-128-uint8") {
      throw InputError("descriptor index", "descriptor_type of image " + std::to_string(k.image_id), k.descriptor_type, "expected SIFT-128-uint8");
    }
    n += options.only_with_points ? k.NumWithPoint() : k.keypoints.size();
  }
  if (n == 0) throw InputError("descriptor index", "keypoints", "0", options.only_with_points ? "the map has no keypoint with a 3D point" : "the map has no keypoints");
  impl_->data.resize(n * 128);
  refs_.reserve(n);
  size_t row = 0;
  for (const ImageKeypoints& k : keypoints) {
    for (size_t i = 0; i < k.keypoints.size(); ++i) {
      if (options.only_with_points && !k.points[i].allFinite()) continue;
      const std::uint8_t* d = &k.descriptors[128 * i];
      float* out = &impl_->data[128 * row];
      for (int j = 0; j < 128; ++j) out[j] = static_cast<float>(d[j]);
      refs_.emplace_back(k.image_id, static_cast<int>(i));
      ++row;
    }
  }
  // OpenCV's copy of FLANN draws its random kd-tree splits from cv::theRNG() (per thread): seeded here, the same
  // map always gives the same index and the same localization results. (Debian's libflann seeds its trees from
  // std::random_device, which makes every run different.)
  const cv::Mat matrix(static_cast<int>(n), 128, CV_32F, impl_->data.data());
  cv::setRNGSeed(static_cast<int>(options.seed));
  impl_->index = std::make_unique<cv::flann::Index>(matrix, cv::flann::KDTreeIndexParams(options.num_trees), cvflann::FLANN_DIST_L2);
}

DescriptorIndex::~DescriptorIndex() = default;

std::vector<std::vector<DescriptorMatch>> DescriptorIndex::Search(const std::uint8_t* descriptors, size_t n, int k) const {
  std::vector<std::vector<DescriptorMatch>> out(n);
  if (n == 0 || k < 1) return out;
  const int kk = std::min<int>(k, static_cast<int>(refs_.size()));
  std::vector<float> query(n * 128);
  for (size_t i = 0; i < n * 128; ++i) query[i] = static_cast<float>(descriptors[i]);
  const cv::Mat q(static_cast<int>(n), 128, CV_32F, query.data());
  cv::Mat indices, dists;
  impl_->index->knnSearch(q, indices, dists, kk, cv::flann::SearchParams(options_.checks));
  for (size_t i = 0; i < n; ++i) {
    for (int j = 0; j < kk; ++j) {
      const int r = indices.at<int>(static_cast<int>(i), j);
      if (r < 0 || static_cast<size_t>(r) >= refs_.size()) continue;
      out[i].push_back(DescriptorMatch{refs_[static_cast<size_t>(r)].first, refs_[static_cast<size_t>(r)].second,
                                       dists.at<float>(static_cast<int>(i), j)});
    }
  }
  return out;
}

}  // namespace geoloc
