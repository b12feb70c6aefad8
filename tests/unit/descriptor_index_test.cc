#include <gtest/gtest.h>

#include <random>

#include "formats/core/error.h"
#include "localization/retrieval/descriptor_index.h"

namespace geoloc {
namespace {

std::vector<ImageKeypoints> RandomKeypoints(int images, int per_image, std::mt19937* rng) {
  std::vector<ImageKeypoints> out;
  for (int i = 0; i < images; ++i) {
    ImageKeypoints k;
    k.image_id = 100 + i;
    for (int j = 0; j < per_image; ++j) {
      k.keypoints.emplace_back(1.0f * static_cast<float>(j), 2.0f, 1.5f, 0.0f);
      for (int d = 0; d < 128; ++d) k.descriptors.push_back(static_cast<std::uint8_t>((*rng)() % 120));
      k.points.push_back(j % 4 == 3 ? Eigen::Vector3d::Constant(NAN) : Eigen::Vector3d(j, i, 0));
    }
    out.push_back(std::move(k));
  }
  return out;
}

TEST(DescriptorIndexTest, FindsTheIndexedDescriptorsAndSkipsKeypointsWithoutPoints) {
  std::mt19937 rng(3);
  const std::vector<ImageKeypoints> kps = RandomKeypoints(5, 400, &rng);
  const DescriptorIndex index(kps);
  EXPECT_EQ(index.size(), 5u * 300u);  // one keypoint in four has no 3D point
  // Query with noisy copies of indexed descriptors: the nearest neighbour is the original.
  std::vector<std::uint8_t> queries;
  std::vector<std::pair<int, int>> truth;
  std::uniform_int_distribution<int> noise(-3, 3);
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 400; j += 8) {
      if (j % 4 == 3) continue;
      for (int d = 0; d < 128; ++d) queries.push_back(static_cast<std::uint8_t>(std::clamp(kps[static_cast<size_t>(i)].descriptors[static_cast<size_t>(128 * j + d)] + noise(rng), 0, 255)));
      truth.emplace_back(100 + i, j);
    }
  }
  const auto matches = index.Search(queries.data(), truth.size(), 2);
  ASSERT_EQ(matches.size(), truth.size());
  int correct = 0;
  for (size_t q = 0; q < truth.size(); ++q) {
    ASSERT_EQ(matches[q].size(), 2u);
    EXPECT_LE(matches[q][0].distance_sq, matches[q][1].distance_sq);
    correct += matches[q][0].image_id == truth[q].first && matches[q][0].keypoint == truth[q].second;
  }
  EXPECT_GE(correct, static_cast<int>(0.95 * static_cast<double>(truth.size())));
}

// A serialized index read back gives exactly the searches of the built one; other build options are not read.
TEST(DescriptorIndexTest, StoredTreesGiveTheSameSearches) {
  std::mt19937 rng(5);
  const std::vector<ImageKeypoints> kps = RandomKeypoints(4, 300, &rng);
  DescriptorIndexOptions o;
  o.num_trees = 2;
  const DescriptorIndex built(kps, o);
  EXPECT_FALSE(built.loaded_from_storage());
  const StoredDescriptorIndex stored = built.Serialize();
  EXPECT_EQ(stored.kind, DescriptorIndex::kStoredKind);
  EXPECT_GT(stored.data.size(), 1000u);
  const DescriptorIndex loaded(kps, o, &stored);
  EXPECT_TRUE(loaded.loaded_from_storage());
  std::vector<std::uint8_t> queries(50 * 128);
  for (std::uint8_t& q : queries) q = static_cast<std::uint8_t>(rng() % 120);
  const auto a = built.Search(queries.data(), 50, 3), b = loaded.Search(queries.data(), 50, 3);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].size(), b[i].size());
    for (size_t j = 0; j < a[i].size(); ++j) {
      EXPECT_EQ(a[i][j].image_id, b[i][j].image_id);
      EXPECT_EQ(a[i][j].keypoint, b[i][j].keypoint);
      EXPECT_EQ(a[i][j].distance_sq, b[i][j].distance_sq);
    }
  }
  DescriptorIndexOptions other = o;
  other.num_trees = 3;
  EXPECT_FALSE(DescriptorIndex(kps, other, &stored).loaded_from_storage());
}

TEST(DescriptorIndexTest, EmptyMapsAndForeignDescriptorsAreInputErrors) {
  EXPECT_THROW(DescriptorIndex(std::vector<ImageKeypoints>{}), InputError);
  std::mt19937 rng(4);
  std::vector<ImageKeypoints> kps = RandomKeypoints(1, 10, &rng);
  kps[0].descriptor_type = "ORB-32-uint8";
  EXPECT_THROW(DescriptorIndex{kps}, InputError);
  DescriptorIndexOptions o;
  o.num_trees = 0;
  EXPECT_THROW(o.Check(), InputError);
}

}  // namespace
}  // namespace geoloc
