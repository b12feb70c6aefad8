#include "mapping/scan_mapping/normals.h"

#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <deque>
#include <numeric>
#include <unordered_map>

#include "formats/core/error.h"
#include "formats/core/parallel.h"

namespace geoloc {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

std::uint64_t SplitMix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// PCA of a set of points: normal (smallest eigenvector) and surface variation. False when degenerate.
bool Pca(const std::vector<Eigen::Vector3d>& pts, const int* idx, int n, Eigen::Vector3d* normal, float* curvature,
         Eigen::Vector3d* centroid = nullptr) {
  if (n < 3) return false;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int j = 0; j < n; ++j) mean += pts[static_cast<size_t>(idx[j])];
  mean /= n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int j = 0; j < n; ++j) {
    const Eigen::Vector3d d = pts[static_cast<size_t>(idx[j])] - mean;
    cov.noalias() += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(cov);
  const Eigen::Vector3d ev = es.eigenvalues();
  const double sum = ev.sum();
  if (!(sum > 0) || !(ev(1) > 1e-12 * sum)) return false;  // all points on a line (or one point)
  *normal = es.eigenvectors().col(0).normalized();
  if (centroid) *centroid = mean;
  if (curvature) *curvature = static_cast<float>(std::max(0.0, ev(0)) / sum);
  return true;
}

}  // namespace

std::vector<Eigen::Vector3d> VoxelDownsample(const std::vector<Eigen::Vector3d>& pts, double voxel) {
  struct Acc {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int n = 0;
  };
  std::unordered_map<std::uint64_t, Acc> cells;
  cells.reserve(pts.size() / 2);
  for (const Eigen::Vector3d& p : pts) {
    const auto ix = static_cast<std::int64_t>(std::floor(p.x() / voxel)), iy = static_cast<std::int64_t>(std::floor(p.y() / voxel)),
               iz = static_cast<std::int64_t>(std::floor(p.z() / voxel));
    const std::uint64_t key = (static_cast<std::uint64_t>(ix & 0x1FFFFF) << 42) | (static_cast<std::uint64_t>(iy & 0x1FFFFF) << 21) |
                              static_cast<std::uint64_t>(iz & 0x1FFFFF);
    Acc& a = cells[key];
    a.sum += p;
    ++a.n;
  }
  std::vector<std::pair<std::uint64_t, Eigen::Vector3d>> out;
  out.reserve(cells.size());
  for (const auto& [key, a] : cells) out.emplace_back(key, a.sum / a.n);
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.first < b.first; });  // deterministic order
  std::vector<Eigen::Vector3d> result;
  result.reserve(out.size());
  for (const auto& kv : out) result.push_back(kv.second);
  return result;
}

struct NeighbourIndex::Impl {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud{new pcl::PointCloud<pcl::PointXYZ>};
  pcl::KdTreeFLANN<pcl::PointXYZ> tree{true};  // sorted results: nearest first
};

NeighbourIndex::NeighbourIndex(const std::vector<Eigen::Vector3d>& points) : impl_(std::make_unique<Impl>()) {
  impl_->cloud->resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    (*impl_->cloud)[i] = pcl::PointXYZ(static_cast<float>(points[i].x()), static_cast<float>(points[i].y()), static_cast<float>(points[i].z()));
  }
  if (!points.empty()) impl_->tree.setInputCloud(impl_->cloud);
}

NeighbourIndex::~NeighbourIndex() = default;

void NeighbourIndex::Neighbours(size_t i, int k, std::vector<int>* out) const {
  out->clear();
  if (i >= impl_->cloud->size()) return;
  pcl::Indices idx;
  std::vector<float> d2;
  const int n = impl_->tree.nearestKSearch(static_cast<pcl::index_t>(i), k, idx, d2);
  // The point first (duplicates at distance 0 may come before it).
  out->push_back(static_cast<int>(i));
  for (int j = 0; j < n && static_cast<int>(out->size()) < k; ++j) {
    if (idx[static_cast<size_t>(j)] != static_cast<int>(i)) out->push_back(idx[static_cast<size_t>(j)]);
  }
}

NeighbourGraph NeighbourIndex::Graph(int k, int threads) const {
  if (k < 1) throw InputError("neighbour graph", "k", std::to_string(k), "expected >= 1");
  NeighbourGraph g;
  g.k = k;
  const size_t n = impl_->cloud->size();
  g.index.assign(n * static_cast<size_t>(k), -1);
  ParallelFor(n, threads, 4096, [&](size_t begin, size_t end) {
    std::vector<int> nb;
    for (size_t i = begin; i < end; ++i) {
      Neighbours(i, k, &nb);
      std::copy(nb.begin(), nb.end(), g.index.begin() + static_cast<long>(i * static_cast<size_t>(k)));
    }
  });
  return g;
}

NeighbourGraph NearestNeighbours(const std::vector<Eigen::Vector3d>& points, int k, int threads) {
  if (k < 1) throw InputError("neighbour graph", "k", std::to_string(k), "expected >= 1");
  return NeighbourIndex(points).Graph(k, threads);
}

bool NormalOptions::Check() const {
  auto bad = [](const char* field, double v, const char* expected) { throw InputError("normal options", field, FormatValue(v), expected); };
  if (method != "pca" && method != "hough") throw InputError("normal options", "method", method, "expected pca or hough");
  if (neighbours < 3) bad("neighbours", neighbours, "expected >= 3");
  if (hough_neighbours < 4) bad("hough_neighbours", hough_neighbours, "expected >= 4");
  if (hough_triplets < 10) bad("hough_triplets", hough_triplets, "expected >= 10");
  if (hough_bins < 2 || hough_bins > 100) bad("hough_bins", hough_bins, "expected 2-100");
  if (hough_candidates < 1) bad("hough_candidates", hough_candidates, "expected >= 1");
  if (hough_shifts < 1 || hough_shifts > 8) bad("hough_shifts", hough_shifts, "expected 1-8");
  if (!(hough_min_curvature >= 0)) bad("hough_min_curvature", hough_min_curvature, "expected >= 0");
  if (!(hough_inlier_m > 0)) bad("hough_inlier_m", hough_inlier_m, "expected > 0 m");
  return true;
}

PointNormals EstimateNormals(const std::vector<Eigen::Vector3d>& pts, const NeighbourGraph& graph, const NormalOptions& o,
                             const NeighbourIndex* index) {
  o.Check();
  if (graph.size() != pts.size()) {
    throw InputError("normals", "neighbour graph", std::to_string(graph.size()) + " points", "expected " + std::to_string(pts.size()));
  }
  const int k = std::min(o.neighbours, graph.k);
  const int kh = index ? o.hough_neighbours : std::min(o.hough_neighbours, graph.k);
  PointNormals out;
  out.normal.assign(pts.size(), Eigen::Vector3d::Zero());
  out.curvature.assign(pts.size(), 1.0f / 3.0f);
  std::vector<char> undefined(pts.size(), 0);
  const bool hough = o.method == "hough";
  const double cell = std::sqrt(2.0) / o.hough_bins;  // Lambert azimuthal equal-area disc of radius sqrt(2)
  ParallelFor(pts.size(), o.threads, 2048, [&](size_t begin, size_t end) {
    std::vector<int> nb, nbh;
    std::vector<Eigen::Vector3d> votes;
    std::vector<Eigen::Vector2d> disc;
    std::vector<std::pair<std::int64_t, int>> keys;
    std::vector<int> inliers;
    for (size_t i = begin; i < end; ++i) {
      nb.clear();
      const int* g = graph.Of(i);
      for (int j = 0; j < k; ++j) {
        if (g[j] >= 0) nb.push_back(g[j]);
      }
      Eigen::Vector3d n;
      float curv = 1.0f / 3.0f;
      if (!Pca(pts, nb.data(), static_cast<int>(nb.size()), &n, &curv)) {
        undefined[i] = 1;
        continue;
      }
      out.curvature[i] = curv;
      if (hough && nb.size() >= 4 && curv >= o.hough_min_curvature) {
        nbh.clear();
        if (kh > graph.k) {
          index->Neighbours(i, kh, &nbh);
        } else {
          for (int j = 0; j < kh; ++j) {
            if (g[j] >= 0) nbh.push_back(g[j]);
          }
        }
        // Votes of random triplets (plane normals, sign-free), oriented into the hemisphere around their mean
        // axis (the largest eigenvector of sum w w^T: the planes of an edge or corner all lie well inside it, and
        // the hemisphere's rim, where +w and -w land far apart, holds the fewest votes), then projected to the
        // equal-area (Lambert azimuthal) disc of that hemisphere.
        std::uint64_t state = SplitMix64(o.seed ^ (0xA5A5A5A5ULL + i));
        auto next = [&state](size_t m) {
          state = SplitMix64(state);
          return static_cast<size_t>(state % m);
        };
        votes.clear();
        disc.clear();
        const size_t m = nbh.size();
        Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
        for (int t = 0; t < o.hough_triplets; ++t) {
          const size_t a = next(m), b = next(m), c = next(m);
          if (a == b || b == c || a == c) continue;
          const Eigen::Vector3d u = pts[static_cast<size_t>(nbh[b])] - pts[static_cast<size_t>(nbh[a])];
          const Eigen::Vector3d v = pts[static_cast<size_t>(nbh[c])] - pts[static_cast<size_t>(nbh[a])];
          Eigen::Vector3d w = u.cross(v);
          const double len = w.norm();
          if (!(len > 0.1 * u.norm() * v.norm())) continue;  // nearly collinear triplet: its plane is unstable
          w /= len;
          votes.push_back(w);
          scatter.noalias() += w * w.transpose();
        }
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> pole_es;
        pole_es.computeDirect(scatter);
        const Eigen::Vector3d pole = pole_es.eigenvectors().col(2).normalized();
        const Eigen::Vector3d e1 = pole.unitOrthogonal(), e2 = pole.cross(e1);
        for (Eigen::Vector3d& w : votes) {
          if (w.dot(pole) < 0) w = -w;
          const double z = std::min(1.0, w.dot(pole)), x = w.dot(e1), y = w.dot(e2);
          const double r = std::sqrt(std::max(0.0, 2.0 * (1.0 - z))), h = std::hypot(x, y);
          disc.emplace_back(h > 1e-12 ? Eigen::Vector2d(r * x / h, r * y / h) : Eigen::Vector2d::Zero());
        }
        if (votes.size() >= 5) {
          // The fullest cells of every shifted accumulator propose planes ...
          struct Cell {
            int count;
            int shift;
            std::int64_t key;
          };
          std::vector<Cell> cells;
          auto key_of = [&](const Eigen::Vector2d& q, double shift) {
            const auto cx = static_cast<std::int64_t>(std::floor((q.x() + shift) / cell)) + 1000;
            const auto cy = static_cast<std::int64_t>(std::floor((q.y() + shift) / cell)) + 1000;
            return cx * 4096 + cy;
          };
          for (int s = 0; s < o.hough_shifts; ++s) {
            const double shift = cell * s / o.hough_shifts;
            keys.clear();
            for (size_t v = 0; v < disc.size(); ++v) keys.emplace_back(key_of(disc[v], shift), static_cast<int>(v));
            std::sort(keys.begin(), keys.end());
            for (size_t a = 0; a < keys.size();) {
              size_t b = a;
              while (b < keys.size() && keys[b].first == keys[a].first) ++b;
              cells.push_back({static_cast<int>(b - a), s, keys[a].first});
              a = b;
            }
          }
          std::sort(cells.begin(), cells.end(), [](const Cell& x, const Cell& y) { return x.count != y.count ? x.count > y.count : x.key < y.key; });
          // ... and the neighbourhood decides: each proposal (the mean of its cell's votes) is refitted, iterated, on
          // the neighbours within hough_inlier_m of it; the plane with the most of them wins. The consensus step
          // rejects cells that regular sampling fills (triplets along one scan line share a plane no surface has).
          size_t best_support = 0;
          for (size_t c = 0; c < std::min<size_t>(cells.size(), static_cast<size_t>(o.hough_candidates)); ++c) {
            const double shift = cell * cells[c].shift / o.hough_shifts;
            Eigen::Vector3d mean = Eigen::Vector3d::Zero();
            for (size_t v = 0; v < disc.size(); ++v) {
              if (key_of(disc[v], shift) == cells[c].key) mean += votes[v];
            }
            if (!(mean.norm() > 0)) continue;
            Eigen::Vector3d pn = mean.normalized();
            // The plane through the neighbours closest to the point along pn (the point itself is noisy).
            const double d0 = pn.dot(pts[i]);
            std::vector<double> close;
            for (int q : nbh) {
              const double r0 = pn.dot(pts[static_cast<size_t>(q)]) - d0;
              if (std::abs(r0) < 2 * o.hough_inlier_m) close.push_back(r0);
            }
            double pd = d0;
            if (!close.empty()) {
              std::nth_element(close.begin(), close.begin() + static_cast<long>(close.size() / 2), close.end());
              pd += close[close.size() / 2];
            }
            size_t support = 0;
            for (int iter = 0; iter < 3; ++iter) {
              inliers.clear();
              for (int q : nbh) {
                if (std::abs(pn.dot(pts[static_cast<size_t>(q)]) - pd) < o.hough_inlier_m) inliers.push_back(q);
              }
              support = inliers.size();
              Eigen::Vector3d nr, centroid;
              if (inliers.size() < 5 || !Pca(pts, inliers.data(), static_cast<int>(inliers.size()), &nr, nullptr, &centroid)) break;
              if (std::abs(nr.dot(pn)) < std::cos(30 * kDeg)) break;
              pn = nr.dot(pn) < 0 ? -nr : nr;
              pd = pn.dot(centroid);
            }
            // The point must lie on the plane it gets (at an edge, on either side).
            if (std::abs(pn.dot(pts[i]) - pd) > 2 * o.hough_inlier_m) continue;
            if (support > best_support) best_support = support, n = pn;
          }
        }
      }
      if (n.dot(-pts[i]) < 0) n = -n;  // towards the frame's origin, as PCL orients normals
      out.normal[i] = n;
    }
  });
  out.undefined = static_cast<size_t>(std::count(undefined.begin(), undefined.end(), 1));
  return out;
}

std::vector<std::vector<int>> GrowRegions(const PointNormals& normals, const NeighbourGraph& graph, const std::vector<char>& candidate,
                                          const RegionGrowingOptions& o) {
  const size_t n = normals.normal.size();
  if (graph.size() != n || candidate.size() != n) throw InputError("region growing", "inputs", "", "normals, graph and candidates differ in size");
  const int k = std::min(o.neighbours + 1, graph.k);  // + the point itself
  const double cos_tau = std::cos(o.angle_deg * kDeg);
  std::vector<int> order;
  for (size_t i = 0; i < n; ++i) {
    if (candidate[i] && normals.normal[i].squaredNorm() > 0.5) order.push_back(static_cast<int>(i));
  }
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return normals.curvature[static_cast<size_t>(a)] < normals.curvature[static_cast<size_t>(b)]; });
  std::vector<char> labelled(n, 0);
  std::vector<std::vector<int>> regions;
  std::deque<int> queue;
  for (int seed : order) {
    if (labelled[static_cast<size_t>(seed)]) continue;
    std::vector<int> region{seed};
    labelled[static_cast<size_t>(seed)] = 1;
    queue.assign(1, seed);
    while (!queue.empty()) {
      const int cur = queue.front();
      queue.pop_front();
      const Eigen::Vector3d& nc = normals.normal[static_cast<size_t>(cur)];
      const int* g = graph.Of(static_cast<size_t>(cur));
      for (int j = 1; j < k; ++j) {
        const int q = g[j];
        if (q < 0 || labelled[static_cast<size_t>(q)] || !candidate[static_cast<size_t>(q)]) continue;
        const Eigen::Vector3d& nq = normals.normal[static_cast<size_t>(q)];
        if (nq.squaredNorm() < 0.5 || std::abs(nc.dot(nq)) < cos_tau) continue;
        labelled[static_cast<size_t>(q)] = 1;
        region.push_back(q);
        if (normals.curvature[static_cast<size_t>(q)] < o.curvature) queue.push_back(q);
      }
    }
    if (static_cast<int>(region.size()) >= o.min_points) regions.push_back(std::move(region));
  }
  return regions;
}

}  // namespace geoloc
