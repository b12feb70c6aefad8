// Neighbours, PCA and Hough (Boulch & Marlet 2012) normals, region growing: known geometry with fixed seeds.
#include "mapping/scan_mapping/normals.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "formats/core/error.h"

namespace geoloc {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// Two walls meeting at a right-angle corner along the z axis: wall A in the plane y = 0 (x in [0, 6]), wall B in
// x = 0 (y in [0, 6]); z in [0, 4]; 8 cm spacing (the first column 4 cm from the edge), noise along the normal.
struct Corner {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> true_normal;
  std::vector<double> edge_distance;  // to the corner edge, metres
};

Corner MakeCorner(std::uint64_t seed, double noise_m = 0.01) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_m);
  Corner c;
  for (double s = 0.04; s < 6; s += 0.08) {
    for (double z = 0.04; z < 4; z += 0.08) {
      c.points.emplace_back(s + 10, noise(rng) + 10, z);
      c.true_normal.emplace_back(0, 1, 0);
      c.edge_distance.push_back(s);
      c.points.emplace_back(noise(rng) + 10, s + 10, z);
      c.true_normal.emplace_back(1, 0, 0);
      c.edge_distance.push_back(s);
    }
  }
  return c;
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

TEST(NeighbourGraphTest, ExactNearestNeighboursWithThePointFirst) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-5, 5);
  std::vector<Eigen::Vector3d> pts(2000);
  for (auto& p : pts) p = Eigen::Vector3d(u(rng), u(rng), u(rng));
  const NeighbourGraph g = NearestNeighbours(pts, 8, 2);
  ASSERT_EQ(g.size(), pts.size());
  for (size_t i = 0; i < pts.size(); i += 97) {
    std::vector<std::pair<double, int>> all;
    for (size_t j = 0; j < pts.size(); ++j) all.emplace_back((pts[j] - pts[i]).squaredNorm(), static_cast<int>(j));
    std::sort(all.begin(), all.end());
    EXPECT_EQ(g.Of(i)[0], static_cast<int>(i));
    for (int k = 1; k < 8; ++k) EXPECT_EQ(g.Of(i)[k], all[static_cast<size_t>(k)].second) << "point " << i << " neighbour " << k;
  }
  EXPECT_THROW(NearestNeighbours(pts, 0, 1), InputError);
}

struct CornerErrors {
  double second_column, flat;  // median angle to the point's own wall normal, degrees: 12 cm from the edge, > 0.5 m
};

CornerErrors Errors(const Corner& c, const PointNormals& n) {
  std::vector<double> second, flat;
  for (size_t i = 0; i < c.points.size(); ++i) {
    const double e = std::acos(std::min(1.0, std::abs(n.normal[i].dot(c.true_normal[i])))) / kDeg;
    if (c.edge_distance[i] > 0.1 && c.edge_distance[i] < 0.15) second.push_back(e);
    if (c.edge_distance[i] > 0.5) flat.push_back(e);
  }
  return {Median(second), Median(flat)};
}

TEST(NormalsTest, HoughKeepsTheCornerSharpWherePcaBendsIt) {
  // 3 mm noise (a terrestrial scanner at a few tens of metres): the second column of points, 12 cm from the edge,
  // has neighbours on both walls; PCA bends its normal towards the other wall, the vote keeps its own.
  const Corner c = MakeCorner(5, 0.003);
  const NeighbourGraph g = NearestNeighbours(c.points, 30, 2);
  NormalOptions o;
  o.method = "pca";
  const PointNormals pca = EstimateNormals(c.points, g, o);
  o.method = "hough";
  const PointNormals hough = EstimateNormals(c.points, g, o);
  EXPECT_EQ(pca.undefined, 0u);
  const CornerErrors ep = Errors(c, pca), eh = Errors(c, hough);
  EXPECT_GT(ep.second_column, 8.0);
  EXPECT_LT(eh.second_column, 2.0);
  EXPECT_LT(ep.flat, 1.5);  // flat: both are the least-squares plane of the neighbours
  EXPECT_LT(eh.flat, 1.5);
  // Oriented towards the origin of the frame (the scene is at +10 m).
  for (size_t i = 0; i < c.points.size(); i += 101) EXPECT_LE(hough.normal[i].dot(c.points[i]), 0.0);
  // 1 cm noise on the same 8 cm grid: triplet normals scatter, the vote is less sharp but still better than PCA.
  const Corner noisy = MakeCorner(5, 0.01);
  const NeighbourGraph gn = NearestNeighbours(noisy.points, 30, 2);
  o.method = "pca";
  const CornerErrors np = Errors(noisy, EstimateNormals(noisy.points, gn, o));
  o.method = "hough";
  const CornerErrors nh = Errors(noisy, EstimateNormals(noisy.points, gn, o));
  EXPECT_LT(nh.second_column, 0.6 * np.second_column) << "PCA " << np.second_column << " deg";
}

TEST(NormalsTest, ResultsDoNotDependOnTheThreadCount) {
  const Corner c = MakeCorner(9);
  const NeighbourGraph g1 = NearestNeighbours(c.points, 16, 1), g2 = NearestNeighbours(c.points, 16, 2);
  EXPECT_EQ(g1.index, g2.index);
  NormalOptions o;
  o.method = "hough";
  o.threads = 1;
  const PointNormals a = EstimateNormals(c.points, g1, o);
  o.threads = 2;
  const PointNormals b = EstimateNormals(c.points, g1, o);
  for (size_t i = 0; i < a.normal.size(); ++i) ASSERT_EQ(a.normal[i], b.normal[i]) << i;
}

TEST(NormalsTest, BadOptionsAndDegenerateNeighbourhoods) {
  NormalOptions o;
  o.method = "jet";
  EXPECT_THROW(o.Check(), InputError);
  o = NormalOptions();
  o.hough_inlier_m = 0;
  EXPECT_THROW(o.Check(), InputError);
  // Points on a line have no normal: undefined, zero, counted.
  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 100; ++i) line.emplace_back(0.1 * i, 0, 0);
  const PointNormals n = EstimateNormals(line, NearestNeighbours(line, 8, 1), NormalOptions());
  EXPECT_EQ(n.undefined, line.size());
  EXPECT_EQ(n.normal[5], Eigen::Vector3d::Zero());
}

TEST(RegionGrowingTest, TwoWallsOfACornerAreTwoRegions) {
  const Corner c = MakeCorner(11);
  const NeighbourGraph g = NearestNeighbours(c.points, 17, 2);
  NormalOptions no;
  no.method = "hough";
  const PointNormals n = EstimateNormals(c.points, g, no);
  RegionGrowingOptions ro;
  const std::vector<char> all(c.points.size(), 1);
  const auto regions = GrowRegions(n, g, all, ro);
  ASSERT_EQ(regions.size(), 2u);
  for (const auto& r : regions) {
    EXPECT_GT(r.size(), 0.45 * c.points.size());
    // One wall per region: all members share (almost all) the same true normal.
    size_t a = 0;
    for (int i : r) a += c.true_normal[static_cast<size_t>(i)].x() > 0.5;
    EXPECT_TRUE(a < r.size() / 50 || a > r.size() - r.size() / 50) << a << " of " << r.size();
  }
  // Candidates restrict the growth: wall B only.
  std::vector<char> only_b(c.points.size(), 0);
  for (size_t i = 0; i < c.points.size(); ++i) only_b[i] = c.true_normal[i].x() > 0.5;
  const auto rb = GrowRegions(n, g, only_b, ro);
  ASSERT_EQ(rb.size(), 1u);
  for (int i : rb[0]) EXPECT_TRUE(only_b[static_cast<size_t>(i)]);
}

}  // namespace
}  // namespace geoloc
