// SIFT features: reproducible, strongest first, bounded, and clear errors for images that are not usable.
#include "formats/features/features.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "formats/core/error.h"

namespace geoloc {
namespace {

cv::Mat Texture(int w, int h) {
  cv::Mat m(h, w, CV_8U);
  cv::RNG rng(7);
  rng.fill(m, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(m, m, cv::Size(0, 0), 2.0);
  cv::normalize(m, m, 0, 255, cv::NORM_MINMAX);
  return m;
}

TEST(Features, SameImageSameFeaturesStrongestFirstAndBounded) {
  const cv::Mat m = Texture(320, 240);
  FeatureOptions o;
  const ImageFeatures a = ExtractFeatures(m.data, m.cols, m.rows, o);
  const ImageFeatures b = ExtractFeatures(m.data, m.cols, m.rows, o);
  ASSERT_GT(a.size(), 50u);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.descriptors, b.descriptors);
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a.keypoints[i], b.keypoints[i]);
  EXPECT_EQ(a.descriptors.size(), a.size() * 128);
  o.max_features = 20;
  const ImageFeatures c = ExtractFeatures(m.data, m.cols, m.rows, o);
  EXPECT_EQ(c.size(), 20u);
  // The 20 kept are the first 20 of the full, strongest-first list.
  for (size_t i = 0; i < c.size(); ++i) EXPECT_EQ(c.keypoints[i], a.keypoints[i]);
  // Pixel convention: keypoints inside [0, w] x [0, h].
  for (const Eigen::Vector4f& k : a.keypoints) {
    EXPECT_GE(k.x(), 0.f);
    EXPECT_LE(k.x(), 320.f);
  }
}

// first_octave 0 (native resolution, no doubling): fewer, coarser keypoints, at the same image coordinates as the
// doubled scale space finds them (a keypoint seen by both: its nearest descriptor in the other set is at the same
// place), and 4 times fewer scale-space pixels.
TEST(Features, FirstOctaveZeroKeepsTheCoordinates) {
  const cv::Mat m = Texture(400, 300);
  FeatureOptions o;
  const ImageFeatures full = ExtractFeatures(m.data, m.cols, m.rows, o);
  o.first_octave = 0;
  const ImageFeatures native = ExtractFeatures(m.data, m.cols, m.rows, o);
  ASSERT_GT(native.size(), 30u);
  EXPECT_LT(native.size(), full.size());
  std::vector<double> offsets;
  for (size_t i = 0; i < native.size(); ++i) {
    int best = -1, second = 1 << 30, best_d = 1 << 30;
    for (size_t j = 0; j < full.size(); ++j) {
      int d = 0;
      for (int c = 0; c < 128; ++c) {
        const int e = native.descriptors[128 * i + static_cast<size_t>(c)] - full.descriptors[128 * j + static_cast<size_t>(c)];
        d += e * e;
      }
      if (d < best_d) {
        second = best_d;
        best_d = d;
        best = static_cast<int>(j);
      } else if (d < second) {
        second = d;
      }
    }
    if (best >= 0 && best_d < 0.36 * second) offsets.push_back((native.keypoints[i].head<2>() - full.keypoints[static_cast<size_t>(best)].head<2>()).norm());
  }
  ASSERT_GT(offsets.size(), 10u);
  std::nth_element(offsets.begin(), offsets.begin() + static_cast<long>(offsets.size() / 2), offsets.end());
  EXPECT_LT(offsets[offsets.size() / 2], 0.5) << "median offset of " << offsets.size() << " keypoints found by both, px";
  o.first_octave = 1;
  EXPECT_THROW(o.Check(), InputError);
}

TEST(Features, EqualizationOptionsRunAndBadOptionsAreRefused) {
  const cv::Mat m = Texture(200, 200) / 4;  // low contrast
  FeatureOptions o;
  const size_t plain = ExtractFeatures(m.data, m.cols, m.rows, o).size();
  o.equalization = "global";
  EXPECT_GT(ExtractFeatures(m.data, m.cols, m.rows, o).size(), plain);
  o.equalization = "clahe";
  EXPECT_GT(ExtractFeatures(m.data, m.cols, m.rows, o).size(), 0u);
  o.equalization = "sometimes";
  EXPECT_THROW(o.Check(), InputError);
}

TEST(Features, UnusableFilesGiveClearErrors) {
  const std::string dir = std::filesystem::temp_directory_path() / ("geoloc_features_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  FeatureOptions o;
  EXPECT_THROW(ExtractFeaturesFromFile(dir + "/missing.png", o), InputError);
  std::ofstream(dir + "/empty.jpg").close();
  EXPECT_THROW(ExtractFeaturesFromFile(dir + "/empty.jpg", o), InputError);
  cv::imwrite(dir + "/tiny.png", cv::Mat(4, 4, CV_8U, cv::Scalar(9)));
  EXPECT_THROW(ExtractFeaturesFromFile(dir + "/tiny.png", o), InputError);
  cv::imwrite(dir + "/ok.jpg", Texture(320, 240));
  EXPECT_GT(ExtractFeaturesFromFile(dir + "/ok.jpg", o).size(), 0u);
  // A size beyond max_image_pixels (200 MP by default: a 30000x30000 photo) is refused before it is decoded whole,
  // naming its size; here the same check with a small limit.
  FeatureOptions small_limit;
  small_limit.max_image_pixels = 320 * 240 - 1;
  try {
    ExtractFeaturesFromFile(dir + "/ok.jpg", small_limit);
    ADD_FAILURE() << "an image above max_image_pixels was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("about 320x240"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("larger than max_image_pixels"), std::string::npos) << e.what();
  }
  small_limit.max_image_pixels = 320 * 240;
  EXPECT_GT(ExtractFeaturesFromFile(dir + "/ok.jpg", small_limit).size(), 0u);
  {  // truncated copy
    std::ifstream in(dir + "/ok.jpg", std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(dir + "/cut.jpg", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  }
  try {
    ExtractFeaturesFromFile(dir + "/cut.jpg", o);
    ADD_FAILURE() << "a truncated JPEG was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace geoloc
