#include <gtest/gtest.h>

#include <random>

#include "formats/core/error.h"
#include "formats/geodesy/similarity_fit.h"

namespace geoloc {
namespace {

TEST(SimilarityFitTest, RecoversAKnownSim3WithTwentyPercentOutliers) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-100, 100), big(-500, 500);
  const Sim3d truth(1.0003, Eigen::Quaterniond(Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.1, 0.2, 1).normalized())),
                    Eigen::Vector3d(593139.4689, 5763197.8189, 42.0));
  std::vector<Eigen::Vector3d> src, dst;
  std::vector<bool> outlier;
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), 0.2 * u(rng));
    src.push_back(p);
    const bool bad = i % 5 == 0;  // 20 % wrong control points
    dst.push_back(bad ? truth * p + Eigen::Vector3d(big(rng), big(rng), big(rng)) : truth * p);
    outlier.push_back(bad);
  }
  const SimilarityFitResult r = FitSimilarityRansac(src, dst, {}, SimilarityFitOptions());
  ASSERT_TRUE(r.success) << r.reason;
  EXPECT_EQ(r.num_inliers, 40);
  for (size_t i = 0; i < src.size(); ++i) EXPECT_EQ(r.inliers[i], !outlier[i]) << i;
  EXPECT_NEAR(r.target_from_source.scale, truth.scale, 1e-9);
  EXPECT_LT(RotationAngleBetween(r.target_from_source.rotation, truth.rotation), 1e-9);
  EXPECT_LT((r.target_from_source.translation - truth.translation).norm(), 1e-6);
  EXPECT_LT(r.rms_m, 1e-6);
}

TEST(SimilarityFitTest, NoisyPointsRigidModeAndWeights) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-50, 50);
  std::normal_distribution<double> noise(0, 0.01);
  const Sim3d truth(1.0, Eigen::Quaterniond(Eigen::AngleAxisd(-0.4, Eigen::Vector3d::UnitZ())), Eigen::Vector3d(10, 20, 30));
  std::vector<Eigen::Vector3d> src, dst;
  for (int i = 0; i < 30; ++i) {
    src.emplace_back(u(rng), u(rng), u(rng));
    dst.push_back(truth * src.back() + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  }
  SimilarityFitOptions o;
  o.estimate_scale = false;
  const SimilarityFitResult r = FitSimilarityRansac(src, dst, std::vector<double>(30, 4.0), o);
  ASSERT_TRUE(r.success);
  EXPECT_EQ(r.target_from_source.scale, 1.0);
  EXPECT_NEAR(r.rms_m, 0.01 * std::sqrt(3.0), 0.008);
  EXPECT_LT((r.target_from_source.translation - truth.translation).norm(), 0.02);
}

TEST(SimilarityFitTest, DegenerateInputIsAStatusBadInputAnError) {
  // Collinear points: the rotation about the line is undetermined.
  std::vector<Eigen::Vector3d> line = {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}};
  const SimilarityFitResult r = FitSimilarityRansac(line, line, {}, SimilarityFitOptions());
  EXPECT_FALSE(r.success);
  EXPECT_FALSE(r.reason.empty());
  const SimilarityFitResult few = FitSimilarityRansac({{0, 0, 0}, {1, 0, 0}}, {{0, 0, 0}, {1, 0, 0}}, {}, SimilarityFitOptions());
  EXPECT_FALSE(few.success);
  EXPECT_NE(few.reason.find("at least 3"), std::string::npos);
  EXPECT_THROW(FitSimilarityRansac({{0, 0, 0}}, {}, {}, SimilarityFitOptions()), InputError);
  EXPECT_THROW(FitSimilarityRansac({{NAN, 0, 0}}, {{0, 0, 0}}, {}, SimilarityFitOptions()), InputError);
  SimilarityFitOptions bad;
  bad.inlier_threshold_m = 0;
  EXPECT_THROW(bad.Check(), InputError);
}

}  // namespace
}  // namespace geoloc
