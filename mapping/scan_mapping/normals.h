#pragma once
// Neighbourhoods, normals and region growing of a (downsampled) scan, the steps 3 and 4 of seed 000 section 4.1:
//  - the k nearest neighbours of every point, computed once and shared by the normals and the region growing;
//  - normals two ways: PCA over the neighbours, or Fast and Robust Normal Estimation (Boulch & Marlet, SGP 2012): a
//    randomized Hough transform of the planes through random neighbour triplets, which picks the plane most of the
//    neighbourhood lies on instead of averaging the planes of an edge or corner (PCA bends the normals of both walls
//    towards each other within a neighbourhood radius of a building corner);
//  - region growing with the normal-angle threshold tau (PCL's algorithm: seeds in order of increasing surface
//    variation, deterministic).
// PCL is used inside normals.cc only.
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace geoloc {

// Voxel-grid downsampling to the centroid of each occupied voxel of `voxel_m` metres (64-bit keys: no overflow on
// large extents, unlike pcl::VoxelGrid's 32-bit indices); deterministic order.
std::vector<Eigen::Vector3d> VoxelDownsample(const std::vector<Eigen::Vector3d>& points, double voxel_m);

struct NeighbourGraph {
  int k = 0;               // neighbours per point, the point itself first
  std::vector<int> index;  // size() * k entries; -1 pads a point with fewer than k neighbours
  size_t size() const { return k > 0 ? index.size() / static_cast<size_t>(k) : 0; }
  const int* Of(size_t i) const { return index.data() + i * static_cast<size_t>(k); }
};

// A kd-tree (FLANN, through PCL) over the points, queried for exact k nearest neighbours. Thread-safe queries.
class NeighbourIndex {
 public:
  explicit NeighbourIndex(const std::vector<Eigen::Vector3d>& points);
  ~NeighbourIndex();
  NeighbourIndex(const NeighbourIndex&) = delete;
  NeighbourIndex& operator=(const NeighbourIndex&) = delete;
  // The k nearest neighbours of every point; threads <= 0: all cores.
  NeighbourGraph Graph(int k, int threads) const;
  // The k nearest neighbours of point i, the point itself first.
  void Neighbours(size_t i, int k, std::vector<int>* out) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Exact k nearest neighbours of every point (a NeighbourIndex built and queried once); threads <= 0: all cores.
NeighbourGraph NearestNeighbours(const std::vector<Eigen::Vector3d>& points, int k, int threads);

struct NormalOptions {
  std::string method = "pca";     // "pca", or "hough" (Boulch & Marlet 2012)
  int neighbours = 16;            // neighbours of the PCA normal and of the surface variation (at most the graph's k)
  int hough_neighbours = 30;      // neighbours whose triplets vote (at most the graph's k): the paper's K; a vote
                                  // needs enough triplets on one side of an edge, and baselines long against the noise
  int hough_triplets = 100;       // random neighbour triplets voting per point
  int hough_bins = 8;             // accumulator cells across the radius of the (equal-area projected) hemisphere:
                                  // about 90 / 8 = 11 deg per cell (triplet normals scatter by several degrees)
  int hough_shifts = 3;           // accumulators shifted by fractions of a cell (the paper's rotations, against
                                  // a plane's votes split over cell borders)
  int hough_candidates = 4;       // fullest accumulator cells whose planes are checked against the neighbourhood
  double hough_min_curvature = 0.01;  // the vote runs where the neighbourhood is not flat (surface variation at least
                                      // this; 1 cm noise on a wall sampled every 8 cm gives about 0.005): elsewhere
                                      // the PCA normal is the least-squares plane the vote would refit anyway
  double hough_inlier_m = 0.02;   // after the vote, the normal is refitted (PCA) on the neighbours within this
                                  // distance of the voted plane, metres (about twice the range noise)
  std::uint64_t seed = 0;         // triplet sampling (per point: results do not depend on the thread count)
  int threads = 0;                // <= 0: all cores
  bool Check() const;             // throws InputError naming the bad field
};

struct PointNormals {
  std::vector<Eigen::Vector3d> normal;  // unit, oriented towards the origin of the frame; zero when undefined
  std::vector<float> curvature;         // surface variation lambda_0 / (lambda_0 + lambda_1 + lambda_2) of the
                                        // PCA of the neighbours (in [0, 1/3])
  size_t undefined = 0;                 // points with too few distinct neighbours
};

// `index`, when given, supplies the Hough vote's larger neighbourhoods (hough_neighbours beyond the graph's k) for
// the few points that vote, so that the graph itself can stay small; without it the graph's k is the limit.
PointNormals EstimateNormals(const std::vector<Eigen::Vector3d>& points, const NeighbourGraph& graph, const NormalOptions& options,
                             const NeighbourIndex* index = nullptr);

struct RegionGrowingOptions {
  double angle_deg = 5.0;   // tau: a neighbour joins when its normal is within this of the current point's
  double curvature = 0.05;  // a joined point grows the region further only below this surface variation
  int neighbours = 16;      // neighbours examined per point (at most the graph's k)
  int min_points = 100;     // smaller regions are dropped
};

// Regions over the points with candidate[i] != 0 (only candidates join or are examined), in seed order.
std::vector<std::vector<int>> GrowRegions(const PointNormals& normals, const NeighbourGraph& graph,
                                          const std::vector<char>& candidate, const RegionGrowingOptions& options);

}  // namespace geoloc
