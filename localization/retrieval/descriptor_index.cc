#include "localization/retrieval/descriptor_index.h"

#include <opencv2/core/utility.hpp>
#include <opencv2/flann/dist.h>
#include <opencv2/flann/kdtree_index.h>
#include <opencv2/flann/matrix.h>
#include <opencv2/flann/params.h>

#include <sys/mman.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <cstdlib>
#include <new>
#include <string>

#include "formats/core/error.h"

namespace geoloc {

bool DescriptorIndexOptions::Check() const {
  if (num_trees < 1 || num_trees > 64) throw InputError("descriptor index options", "num_trees", std::to_string(num_trees), "expected 1-64");
  if (checks < 1) throw InputError("descriptor index options", "checks", std::to_string(checks), "expected >= 1");
  return true;
}

// The copy of the indexed descriptors FLANN searches (tens of MB for a large map): allocated on 2 MB boundaries
// and advised to use transparent huge pages, so that filling it costs few page faults; never zero-filled.
class ByteBuffer {
 public:
  ByteBuffer() = default;
  explicit ByteBuffer(size_t n) {
    constexpr size_t kHuge = 2u << 20;
    const size_t bytes = (std::max<size_t>(1, n) + kHuge - 1) / kHuge * kHuge;
    void* p = nullptr;
    if (posix_memalign(&p, kHuge, bytes) != 0) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
    madvise(p, bytes, MADV_HUGEPAGE);  // a hint: ignored where THP is off
#endif
    data_ = static_cast<std::uint8_t*>(p);
  }
  ~ByteBuffer() { std::free(data_); }
  ByteBuffer(const ByteBuffer&) = delete;
  ByteBuffer& operator=(const ByteBuffer&) = delete;
  ByteBuffer& operator=(ByteBuffer&& o) noexcept {
    std::swap(data_, o.data_);
    return *this;
  }
  std::uint8_t* data() { return data_; }

 private:
  std::uint8_t* data_ = nullptr;
};

// FLANN's randomized kd-trees (OpenCV's bundled copy, used through its templates rather than cv::flann::Index,
// which would clone the whole descriptor matrix and read and write its trees through named files only).
// L2 over the uint8 descriptors themselves (squared distances accumulated in float: exact for SIFT's integers).
using KdTrees = cvflann::KDTreeIndex<cvflann::L2<unsigned char>>;

struct DescriptorIndex::Impl {
  ByteBuffer data;  // the trees keep a pointer to it
  std::unique_ptr<KdTrees> index;
};

namespace {

// The stored trees: a small header (magic, rows, trees) then FLANN's saveIndex stream.
constexpr char kMagic[8] = {'G', 'L', 'K', 'D', 'T', 'R', '0', '1'};
struct StoredHeader {
  char magic[8];
  std::uint64_t rows;
  std::int32_t trees;
  std::int32_t dims;
};

}  // namespace

std::string DescriptorIndex::StoredParams(const DescriptorIndexOptions& o) {
  return "{\"num_trees\": " + std::to_string(o.num_trees) + ", \"seed\": " + std::to_string(o.seed) +
         ", \"only_with_points\": " + (o.only_with_points ? "true" : "false") + ", \"descriptor\": \"SIFT-128-uint8\", \"distance\": \"L2 squared\"}";
}

StoredDescriptorIndex DescriptorIndex::Serialize() const {
  char* buffer = nullptr;
  size_t size = 0;
  FILE* f = open_memstream(&buffer, &size);
  if (!f) throw InternalError("open_memstream failed");
  StoredHeader h{};
  std::memcpy(h.magic, kMagic, sizeof kMagic);
  h.rows = refs_.size();
  h.trees = options_.num_trees;
  h.dims = 128;
  std::fwrite(&h, sizeof h, 1, f);
  impl_->index->saveIndex(f);
  std::fclose(f);
  StoredDescriptorIndex s;
  s.kind = kStoredKind;
  s.params = StoredParams(options_);
  s.data.assign(reinterpret_cast<const std::uint8_t*>(buffer), reinterpret_cast<const std::uint8_t*>(buffer) + size);
  std::free(buffer);
  return s;
}

DescriptorIndex::DescriptorIndex(const std::vector<ImageKeypoints>& keypoints, const DescriptorIndexOptions& options,
                                 const StoredDescriptorIndex* stored)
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
  impl_->data = ByteBuffer(n * 128);
  refs_.reserve(n);
  size_t row = 0;
  for (const ImageKeypoints& k : keypoints) {
    for (size_t i = 0; i < k.keypoints.size(); ++i) {
      if (options.only_with_points && !k.points[i].allFinite()) continue;
      const std::uint8_t* d = &k.descriptors[128 * i];
      std::memcpy(impl_->data.data() + 128 * row, d, 128);
      refs_.emplace_back(k.image_id, static_cast<int>(i));
      ++row;
    }
  }
  // (Debian's libflann seeds its trees from std::random_device, which makes every run different: not used.)
  const cvflann::Matrix<unsigned char> matrix(impl_->data.data(), n, 128);
  impl_->index = std::make_unique<KdTrees>(matrix, cvflann::KDTreeIndexParams(options.num_trees));
  if (stored && stored->kind == kStoredKind && stored->params == StoredParams(options)) {
    StoredHeader h{};
    if (stored->data.size() < sizeof h) throw InputError("stored descriptor index", "size", std::to_string(stored->data.size()), "too short");
    std::memcpy(&h, stored->data.data(), sizeof h);
    if (std::memcmp(h.magic, kMagic, sizeof kMagic) != 0 || h.rows != n || h.trees != options.num_trees || h.dims != 128) {
      throw InputError("stored descriptor index", "header", std::to_string(h.rows) + " rows, " + std::to_string(h.trees) + " trees",
                       "does not describe these " + std::to_string(n) + " descriptors");
    }
    FILE* f = fmemopen(const_cast<std::uint8_t*>(stored->data.data()), stored->data.size(), "rb");
    if (!f) throw InternalError("fmemopen failed");
    std::fseek(f, static_cast<long>(sizeof h), SEEK_SET);
    try {
      impl_->index->loadIndex(f);
    } catch (...) {
      std::fclose(f);
      throw InputError("stored descriptor index", "trees", std::to_string(stored->data.size()) + " bytes", "FLANN cannot read them");
    }
    const bool complete = std::ftell(f) == static_cast<long>(stored->data.size());
    std::fclose(f);
    if (!complete) throw InputError("stored descriptor index", "trees", std::to_string(stored->data.size()) + " bytes", "FLANN did not read them all");
    loaded_ = true;
    return;
  }
  // OpenCV's copy of FLANN draws its random kd-tree splits from cv::theRNG() (per thread): seeded here, the same
  // map always gives the same index and the same localization results.
  cv::setRNGSeed(static_cast<int>(options.seed));
  impl_->index->buildIndex();
}

DescriptorIndex::~DescriptorIndex() = default;

std::vector<std::vector<DescriptorMatch>> DescriptorIndex::Search(const std::uint8_t* descriptors, size_t n, int k) const {
  std::vector<std::vector<DescriptorMatch>> out(n);
  if (n == 0 || k < 1) return out;
  const int kk = std::min<int>(k, static_cast<int>(refs_.size()));
  std::vector<int> indices(n * static_cast<size_t>(kk), -1);
  std::vector<float> dists(n * static_cast<size_t>(kk), 0.f);
  const cvflann::Matrix<unsigned char> q(const_cast<unsigned char*>(descriptors), n, 128);  // read only
  cvflann::Matrix<int> qi(indices.data(), n, static_cast<size_t>(kk));
  cvflann::Matrix<float> qd(dists.data(), n, static_cast<size_t>(kk));
  impl_->index->knnSearch(q, qi, qd, kk, cvflann::SearchParams(options_.checks));
  for (size_t i = 0; i < n; ++i) {
    for (int j = 0; j < kk; ++j) {
      const size_t at = i * static_cast<size_t>(kk) + static_cast<size_t>(j);
      const int r = indices[at];
      if (r < 0 || static_cast<size_t>(r) >= refs_.size()) continue;
      out[i].push_back(DescriptorMatch{refs_[static_cast<size_t>(r)].first, refs_[static_cast<size_t>(r)].second, dists[at]});
    }
  }
  return out;
}

}  // namespace geoloc
