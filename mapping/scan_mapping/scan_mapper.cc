#include "mapping/scan_mapping/scan_mapper.h"

#include <CGAL/Alpha_shape_2.h>
#include <CGAL/Alpha_shape_face_base_2.h>
#include <CGAL/Alpha_shape_vertex_base_2.h>
#include <CGAL/Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Shape_detection/Efficient_RANSAC.h>
#include <CGAL/property_map.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <random>
#include <sstream>
#include <unordered_map>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/parallel.h"
#include "mapping/scan_mapping/normals.h"

namespace geoloc {
namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
constexpr double kDeg = 3.14159265358979323846 / 180.0;

struct Plane2 {
  Eigen::Vector2d normal;
  double offset;
  std::vector<int> inliers;
};

// Least-squares line through the xy of the points (total least squares: PCA).
bool FitLine(const std::vector<Eigen::Vector3d>& pts, const std::vector<int>& idx, Eigen::Vector2d* normal, double* offset) {
  if (idx.size() < 2) return false;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (int i : idx) mean += pts[static_cast<size_t>(i)].head<2>();
  mean /= static_cast<double>(idx.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (int i : idx) {
    const Eigen::Vector2d d = pts[static_cast<size_t>(i)].head<2>() - mean;
    cov += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
  *normal = es.eigenvectors().col(0).normalized();
  *offset = normal->dot(mean);
  return true;
}

// RANSAC for vertical planes (lines in xy) in one cluster, then least-squares refits; repeated on the rest.
std::vector<Plane2> VerticalPlanes(const std::vector<Eigen::Vector3d>& pts, std::vector<int> idx, const ScanMapperOptions& o,
                                   std::mt19937_64* rng) {
  std::vector<Plane2> planes;
  while (static_cast<int>(idx.size()) >= o.min_plane_points) {
    Plane2 best;
    best.offset = 0;
    size_t best_count = 0;
    for (int it = 0; it < o.ransac_iterations; ++it) {
      const Eigen::Vector2d a = pts[static_cast<size_t>(idx[(*rng)() % idx.size()])].head<2>();
      const Eigen::Vector2d b = pts[static_cast<size_t>(idx[(*rng)() % idx.size()])].head<2>();
      if ((b - a).norm() < 0.3) continue;
      const Eigen::Vector2d d = (b - a).normalized();
      const Eigen::Vector2d n(-d.y(), d.x());
      const double off = n.dot(a);
      size_t count = 0;
      for (int i : idx) count += std::abs(n.dot(pts[static_cast<size_t>(i)].head<2>()) - off) < o.ransac_threshold_m;
      if (count > best_count) {
        best_count = count;
        best.normal = n;
        best.offset = off;
      }
    }
    if (static_cast<int>(best_count) < o.min_plane_points) break;
    // Refit on the inliers twice (the second pass with the refined line).
    for (int pass = 0; pass < 2; ++pass) {
      best.inliers.clear();
      for (int i : idx) {
        if (std::abs(best.normal.dot(pts[static_cast<size_t>(i)].head<2>()) - best.offset) < o.ransac_threshold_m) best.inliers.push_back(i);
      }
      FitLine(pts, best.inliers, &best.normal, &best.offset);
    }
    best.inliers.clear();
    std::vector<int> rest;
    for (int i : idx) {
      (std::abs(best.normal.dot(pts[static_cast<size_t>(i)].head<2>()) - best.offset) < o.ransac_threshold_m ? best.inliers : rest).push_back(i);
    }
    if (static_cast<int>(best.inliers.size()) < o.min_plane_points) break;
    planes.push_back(std::move(best));
    idx.swap(rest);
  }
  return planes;
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Tds = CGAL::Triangulation_data_structure_2<CGAL::Alpha_shape_vertex_base_2<K>, CGAL::Alpha_shape_face_base_2<K>>;
using AlphaShape = CGAL::Alpha_shape_2<CGAL::Delaunay_triangulation_2<K, Tds>>;

// The outer boundary rings of the alpha shape of 2D points (CGAL Alpha_shape_2, regularized), counter-clockwise,
// largest first, each at least `min_area` (m^2). The boundary is walked along the edges of the interior faces, each
// oriented with its face on the left: outer rings come out counter-clockwise and holes clockwise (dropped: an
// outline is the extent of a wall), and a vertex where two parts touch cannot merge or cut rings.
std::vector<std::vector<Eigen::Vector2d>> AlphaOutlines(const std::vector<Eigen::Vector2d>& uv, double alpha_m, double min_area) {
  std::vector<K::Point_2> points;
  points.reserve(uv.size());
  for (const Eigen::Vector2d& p : uv) points.emplace_back(p.x(), p.y());
  AlphaShape shape(points.begin(), points.end(), K::FT(alpha_m * alpha_m), AlphaShape::REGULARIZED);
  // Alpha from the point spacing: at least the smallest alpha that keeps all points in one solid component
  // (CGAL's optimal alpha), so that sparse far walls do not break into fragments.
  const auto optimal = shape.find_optimal_alpha(1);
  if (optimal != shape.alpha_end() && *optimal > K::FT(alpha_m * alpha_m)) shape.set_alpha(*optimal);
  using VH = AlphaShape::Vertex_handle;
  std::map<VH, std::vector<VH>> out_edges;  // boundary edges, interior on the left
  for (auto f = shape.finite_faces_begin(); f != shape.finite_faces_end(); ++f) {
    if (shape.classify(f) != AlphaShape::INTERIOR) continue;
    for (int i = 0; i < 3; ++i) {
      const auto nb = f->neighbor(i);
      if (!shape.is_infinite(nb) && shape.classify(nb) == AlphaShape::INTERIOR) continue;
      out_edges[f->vertex(AlphaShape::ccw(i))].push_back(f->vertex(AlphaShape::cw(i)));
    }
  }
  std::vector<std::pair<double, std::vector<Eigen::Vector2d>>> rings;
  for (auto& [start, targets] : out_edges) {
    while (!targets.empty()) {
      std::vector<Eigen::Vector2d> ring;
      VH cur = start;
      for (size_t guard = 0; guard <= 4 * uv.size() + 8; ++guard) {
        auto& outs = out_edges[cur];
        if (outs.empty()) break;
        const VH next = outs.back();
        outs.pop_back();
        ring.emplace_back(cur->point().x(), cur->point().y());
        cur = next;
        if (cur == start) break;  // closed
      }
      if (ring.size() < 3) continue;
      double area2 = 0;
      for (size_t i = 0; i < ring.size(); ++i) {
        const Eigen::Vector2d& p = ring[i];
        const Eigen::Vector2d& q = ring[(i + 1) % ring.size()];
        area2 += p.x() * q.y() - q.x() * p.y();
      }
      if (0.5 * area2 >= min_area) rings.emplace_back(0.5 * area2, std::move(ring));  // holes have negative area
    }
  }
  std::sort(rings.begin(), rings.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<std::vector<Eigen::Vector2d>> out;
  for (auto& r : rings) out.push_back(std::move(r.second));
  return out;
}

// Per plane (normal n, offset c, footprint [lo, hi] along d = n rotated by +90 deg, foot height): +1 when open
// ground lies in front of it on the +n side only, -1 on the -n side only, 0 otherwise. Ground: points of
// horizontal surfaces (|normal z| >= 0.9) 0.3-3 m from the plane, over its footprint less 0.5 m at each end (the
// walls meeting it at a corner), from 1 m below its foot to 2 m above it (sloping ground). Open: at least 20 such
// points, and at most a quarter as many 2-3 m from the plane above 2.5 m over its foot (a roof over that ground:
// the inside of an open-sided building part, an arcade; balconies and eaves are nearer the wall). One side only:
// at most a tenth as many ground points behind the wall (seen through windows and doors).
template <typename Found>
std::vector<int> OuterSides(const std::vector<Eigen::Vector3d>& pts, const std::vector<Eigen::Vector3d>& nrm, const std::vector<Found>& found,
                            const std::vector<double>& lo, const std::vector<double>& hi, const std::vector<double>& foot,
                            const std::vector<double>& top) {
  constexpr double kCell = 2.0, kNear = 0.3, kFar = 3.0, kCoverNear = 2.0, kEnd = 0.5, kBelow = 1.0, kAbove = 2.0, kCoverAbove = 2.5;
  constexpr double kGroundNz = 0.9;
  constexpr int kMinPoints = 20;
  const auto key = [](long long x, long long y) { return (x << 32) ^ (y & 0xffffffffLL); };
  std::unordered_map<long long, std::vector<int>> grid;
  for (size_t i = 0; i < pts.size(); ++i) {
    grid[key(static_cast<long long>(std::floor(pts[i].x() / kCell)), static_cast<long long>(std::floor(pts[i].y() / kCell)))].push_back(static_cast<int>(i));
  }
  std::vector<int> out(found.size(), 0);
  for (size_t k = 0; k < found.size(); ++k) {
    const Eigen::Vector2d n = found[k].plane.normal, d(-n.y(), n.x());
    const double c = found[k].plane.offset;
    if (hi[k] - lo[k] <= 2 * kEnd) continue;
    Eigen::Vector2d box_lo = Eigen::Vector2d::Constant(1e300), box_hi = Eigen::Vector2d::Constant(-1e300);
    for (const double t : {lo[k], hi[k]}) {
      for (const double r : {c - kFar, c + kFar}) {
        const Eigen::Vector2d q = t * d + r * n;
        box_lo = box_lo.cwiseMin(q), box_hi = box_hi.cwiseMax(q);
      }
    }
    int ground[2] = {0, 0}, cover[2] = {0, 0};  // [0]: the -n side, [1]: the +n side
    for (long long gx = static_cast<long long>(std::floor(box_lo.x() / kCell)); gx <= static_cast<long long>(std::floor(box_hi.x() / kCell)); ++gx) {
      for (long long gy = static_cast<long long>(std::floor(box_lo.y() / kCell)); gy <= static_cast<long long>(std::floor(box_hi.y() / kCell)); ++gy) {
        const auto it = grid.find(key(gx, gy));
        if (it == grid.end()) continue;
        for (const int i : it->second) {
          const Eigen::Vector3d& p = pts[static_cast<size_t>(i)];
          const double r = n.dot(p.head<2>()) - c, t = d.dot(p.head<2>());
          if (std::abs(r) < kNear || std::abs(r) > kFar || t < lo[k] + kEnd || t > hi[k] - kEnd) continue;
          const int side = r > 0 ? 1 : 0;
          if (p.z() >= foot[k] - kBelow && p.z() <= foot[k] + kAbove && std::abs(nrm[static_cast<size_t>(i)].z()) >= kGroundNz) ++ground[side];
          if (p.z() > foot[k] + kCoverAbove && p.z() <= top[k] + kAbove && std::abs(r) >= kCoverNear) ++cover[side];
        }
      }
    }
    const auto open = [&](int side) { return ground[side] >= kMinPoints && 4 * cover[side] <= ground[side] && 10 * ground[1 - side] <= ground[side]; };
    if (open(1)) out[k] = 1;
    else if (open(0)) out[k] = -1;
  }
  return out;
}

// The peer: CGAL's Efficient RANSAC (planes only) on all points with their normals; the vertical planes it finds
// (normal within the wall tolerance of horizontal) become our planes, refitted as lines in xy.
std::vector<Plane2> CgalVerticalPlanes(const std::vector<Eigen::Vector3d>& pts, const std::vector<Eigen::Vector3d>& nrm,
                                       const ScanMapperOptions& o) {
  // Each point carries its index: CGAL's octree reorders the input range during detection.
  using Pwn = std::tuple<K::Point_3, K::Vector_3, int>;
  using Traits = CGAL::Shape_detection::Efficient_RANSAC_traits<K, std::vector<Pwn>, CGAL::Nth_of_tuple_property_map<0, Pwn>,
                                                                CGAL::Nth_of_tuple_property_map<1, Pwn>>;
  using Ransac = CGAL::Shape_detection::Efficient_RANSAC<Traits>;
  using Plane = CGAL::Shape_detection::Plane<Traits>;
  std::vector<Pwn> points;
  points.reserve(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    if (nrm[i].squaredNorm() < 0.5) continue;
    points.emplace_back(K::Point_3(pts[i].x(), pts[i].y(), pts[i].z()), K::Vector_3(nrm[i].x(), nrm[i].y(), nrm[i].z()), static_cast<int>(i));
  }
  Ransac ransac;
  ransac.set_input(points);
  ransac.add_shape_factory<Plane>();
  Ransac::Parameters params;
  params.min_points = static_cast<std::size_t>(o.min_plane_points);
  params.epsilon = o.ransac_threshold_m;
  params.cluster_epsilon = 3 * o.voxel_m;
  params.normal_threshold = std::cos(o.region_angle_deg * kDeg * 2);
  params.probability = 0.05;
  ransac.detect(params);
  std::vector<Plane2> out;
  const double max_nz = std::sin(o.wall_normal_tolerance_deg * kDeg);
  for (const auto& shape : ransac.shapes()) {
    const Plane* plane = dynamic_cast<const Plane*>(shape.get());
    if (!plane) continue;
    const K::Vector_3 n = plane->plane_normal();
    const double len = std::sqrt(CGAL::to_double(n.squared_length()));
    if (!(len > 0) || std::abs(CGAL::to_double(n.z()) / len) > max_nz) continue;
    Plane2 p;
    for (std::size_t k : plane->indices_of_assigned_points()) p.inliers.push_back(std::get<2>(points[k]));
    FitLine(pts, p.inliers, &p.normal, &p.offset);
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace

bool ScanMapperOptions::Check() const {
  auto bad = [](const char* field, double v, const char* expected) { throw InputError("scan mapper options", field, FormatValue(v), expected); };
  if (!(voxel_m > 0.001 && voxel_m < 5)) bad("voxel_m", voxel_m, "expected 0.001-5 m");
  if (normal_neighbours < 5 || region_neighbours < 5) bad("neighbours", std::min(normal_neighbours, region_neighbours), "expected >= 5");
  if (!(region_angle_deg > 0 && region_angle_deg < 45)) bad("region_angle_deg", region_angle_deg, "expected 0-45 deg");
  if (!(ransac_threshold_m > 0)) bad("ransac_threshold_m", ransac_threshold_m, "expected > 0 m");
  if (min_plane_points < 3 || min_cluster_points < 3) bad("min points", std::min(min_plane_points, min_cluster_points), "expected >= 3");
  if (num_levels < 1 || num_levels > 20) bad("num_levels", num_levels, "expected 1-20");
  if (!(level_bin_m > 0)) bad("level_bin_m", level_bin_m, "expected > 0 m");
  if (!(min_level_weight >= 0 && min_level_weight < 1)) bad("min_level_weight", min_level_weight, "expected 0 <= w < 1");
  if (!(alpha_m >= 0)) bad("alpha_m", alpha_m, "expected >= 0 m (0: automatic)");
  if (outlier_neighbours < 0 || outlier_neighbours > 100) bad("outlier_neighbours", outlier_neighbours, "expected 0 (off) - 100");
  if (!(outlier_std_ratio > 0)) bad("outlier_std_ratio", outlier_std_ratio, "expected > 0");
  if (normal_method != "pca" && normal_method != "hough") throw InputError("scan mapper options", "normal_method", normal_method, "expected pca or hough");
  if (plane_detector != "region-growing" && plane_detector != "cgal-efficient-ransac") {
    throw InputError("scan mapper options", "plane_detector", plane_detector, "expected region-growing or cgal-efficient-ransac");
  }
  return true;
}

std::string ScanMapperSummary::BriefReport() const {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(3);
  out << input_points << " points -> " << downsampled_points << " after downsampling, " << outliers_removed << " outliers removed; " << clusters << " regions ("
      << vertical_clusters << " vertical); " << planes_before_merge << " planes, " << planes << " after merging, " << walls_outward << " with their outer side known; vertical: "
      << "normals " << vertical_normals.tilt_deg << " deg from z, PCA " << (vertical_pca.success ? std::to_string(vertical_pca.tilt_deg) + " deg" : "failed (" + vertical_pca.reason + ")")
      << "; time " << seconds_total << " s (downsample " << seconds_downsample << ", normals " << seconds_normals << ", plane detection "
      << seconds_detection << " of which regions " << seconds_regions << ", planes and merging " << seconds_planes << ", outlines " << seconds_outlines << ", levels " << seconds_levels << ")";
  for (const std::string& w : warnings) out << "\n  warning: " << w;
  return out.str();
}

ScanMapperSummary BuildScanMap(const PointCloud& cloud, const ScanMapperOptions& o, MapPackage* map) {
  o.Check();
  const auto t0 = Clock::now();
  ScanMapperSummary sum;
  sum.input_points = cloud.size();
  if (cloud.size() == 0) throw InputError("scan", "points", "0", "the scan is empty: no map can be built");
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (!cloud.xyz[i].allFinite()) throw InputError("scan", "point " + std::to_string(i), "non-finite", "expected finite coordinates");
    if (cloud.xyz[i].cwiseAbs().maxCoeff() > 1e5) {
      throw InputError("scan", "point " + std::to_string(i), FormatValue(cloud.xyz[i].cwiseAbs().maxCoeff()),
                       "coordinates beyond 100 km of the origin: shift the scan to a local frame first");
    }
  }
  // 1. Downsampling.
  auto t = Clock::now();
  std::vector<Eigen::Vector3d> pts = VoxelDownsample(cloud.xyz, o.voxel_m);
  sum.downsampled_points = pts.size();
  sum.seconds_downsample = Since(t);
  if (pts.size() < static_cast<size_t>(o.min_plane_points)) {
    throw InputError("scan", "points", std::to_string(pts.size()) + " after downsampling",
                     "too few points to find a wall of --min-plane-points " + std::to_string(o.min_plane_points));
  }
  // 2. Neighbours (once, for the normals and the region growing) and normals (PCA or Boulch & Marlet).
  t = Clock::now();
  // Statistical outlier removal (PCL's criterion on the downsampled points): a point whose mean distance to its
  // nearest neighbours exceeds the mean of all such distances by outlier_std_ratio standard deviations is dropped.
  if (o.outlier_neighbours > 0) {
    const NeighbourGraph sor = NearestNeighbours(pts, o.outlier_neighbours + 1, o.threads);
    std::vector<double> mean_dist(pts.size(), 0);
    for (size_t i = 0; i < pts.size(); ++i) {
      int n = 0;
      for (int j = 1; j <= o.outlier_neighbours; ++j) {
        const int q = sor.Of(i)[j];
        if (q >= 0) mean_dist[i] += (pts[static_cast<size_t>(q)] - pts[i]).norm(), ++n;
      }
      mean_dist[i] = n ? mean_dist[i] / n : 1e30;
    }
    double mu = 0, var = 0;
    for (double d : mean_dist) mu += std::min(d, 1e6);
    mu /= static_cast<double>(pts.size());
    for (double d : mean_dist) var += (std::min(d, 1e6) - mu) * (std::min(d, 1e6) - mu);
    const double limit = mu + o.outlier_std_ratio * std::sqrt(var / static_cast<double>(pts.size()));
    std::vector<Eigen::Vector3d> kept;
    kept.reserve(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) {
      if (mean_dist[i] <= limit) kept.push_back(pts[i]);
    }
    sum.outliers_removed = pts.size() - kept.size();
    pts.swap(kept);
    if (pts.size() < static_cast<size_t>(o.min_plane_points)) {
      throw InputError("scan", "points", std::to_string(pts.size()) + " after outlier removal", "too few points to find a wall");
    }
  }
  // The graph holds what every point needs; the Hough vote's larger neighbourhoods are queried for the points
  // that vote only (the non-flat ones, a few percent).
  const NeighbourIndex index(pts);
  const NeighbourGraph graph = index.Graph(std::max(o.normal_neighbours, o.region_neighbours + 1), o.threads);
  NormalOptions no;
  no.method = o.normal_method;
  no.neighbours = o.normal_neighbours;
  no.hough_neighbours = o.hough_neighbours;
  no.seed = o.seed;
  no.threads = o.threads;
  PointNormals pn = EstimateNormals(pts, graph, no, &index);
  std::vector<Eigen::Vector3d>& nrm = pn.normal;
  sum.seconds_normals = Since(t);
  // 3. The vertical direction; rotate points and normals so that it is +z.
  sum.vertical_pca = VerticalFromPca(pts);
  sum.vertical_normals = VerticalFromNormals(nrm);
  if (o.estimate_vertical && !sum.vertical_normals.success) throw InputError("scan", "vertical direction", "", sum.vertical_normals.reason);
  if (o.estimate_vertical && sum.vertical_pca.success &&
      std::acos(std::min(1.0, std::abs(sum.vertical_pca.up.dot(sum.vertical_normals.up)))) > 2 * kDeg) {
    sum.warnings.push_back("the PCA vertical differs from the normal-based one by more than 2 deg (the normal-based one is used)");
  }
  if (!o.estimate_vertical && sum.vertical_normals.success && sum.vertical_normals.tilt_deg > 1.0) {
    sum.warnings.push_back("the facade normals suggest a tilt of " + std::to_string(sum.vertical_normals.tilt_deg) +
                           " deg, but the input z axis is used as the vertical (estimate_vertical off)");
  }
  // A wrong axis order (a y-up export, columns swapped): the normal-based estimate starts from z and stays near it,
  // but the scan is flattest along another axis (a campus is wider than it is tall) and the surface facing that
  // axis (the ground a scanner stands on) outweighs the one facing z. Refused, never mapped sideways. (A scan of a
  // single facade with little ground looks the same: such clouds, e.g. SfM points, turn the check off.)
  if (o.check_axis_order && sum.vertical_pca.success) {
    const Eigen::Vector3d used = o.estimate_vertical ? sum.vertical_normals.up : Eigen::Vector3d::UnitZ();
    if (std::abs(sum.vertical_pca.up.dot(used)) < std::cos(45 * kDeg)) {
      size_t facing_pca = 0, facing_z = 0;
      for (const Eigen::Vector3d& n : nrm) {
        facing_pca += std::abs(n.dot(sum.vertical_pca.up)) > std::cos(10 * kDeg);
        facing_z += std::abs(n.dot(used)) > std::cos(10 * kDeg);
      }
      std::ostringstream up;
      up.precision(3);
      up << "(" << sum.vertical_pca.up.x() << ", " << sum.vertical_pca.up.y() << ", " << sum.vertical_pca.up.z() << ")";
      if (facing_pca > 3 * facing_z) {
        throw InputError("scan", "vertical direction", "flattest along " + up.str(),
                         "the scan is flattest along an axis far from its z axis, and its largest surface faces that axis: "
                         "a wrong axis order (z must be roughly up; text scans: reorder with --columns, e.g. x,z,y)?");
      }
      // Weaker evidence (a single tall facade looks like this too): mapped, with a warning.
      sum.warnings.push_back("the scan is flattest along " + up.str() + ", far from its z axis: if its axis order is wrong "
                             "(z must be roughly up), this map is sideways");
    }
  }
  const Eigen::Matrix3d r = o.estimate_vertical ? RotationToZUp(sum.vertical_normals.up) : Eigen::Matrix3d::Identity();
  sum.map_from_scan_rotation = r;
  for (size_t i = 0; i < pts.size(); ++i) {
    pts[i] = r * pts[i];
    nrm[i] = r * nrm[i];
  }
  const auto t_detect = Clock::now();
  struct Found {
    Plane2 plane;
  };
  std::vector<Found> found;
  struct ClusterHeight {
    double top;
    int size;
  };
  std::vector<ClusterHeight> cluster_heights;
  if (o.plane_detector == "cgal-efficient-ransac") {
    t = Clock::now();
    for (Plane2& p : CgalVerticalPlanes(pts, nrm, o)) found.push_back({std::move(p)});
    sum.vertical_clusters = found.size();
    sum.seconds_regions = Since(t);
  } else {
    // 4. Region growing, on the facade candidates only (normals within the wall tolerance of horizontal): ground
    // and roof points cannot hold a vertical plane, and leaving them out halves the work.
    t = Clock::now();
    const double max_nz = std::sin(o.wall_normal_tolerance_deg * kDeg);
    std::vector<char> candidates(pts.size(), 0);
    for (size_t i = 0; i < pts.size(); ++i) candidates[i] = nrm[i].squaredNorm() > 0.5 && std::abs(nrm[i].z()) < max_nz;
    RegionGrowingOptions ro;
    ro.angle_deg = o.region_angle_deg;
    ro.curvature = o.region_curvature;
    ro.neighbours = o.region_neighbours;
    ro.min_points = o.min_cluster_points;
    const std::vector<std::vector<int>> clusters = GrowRegions(pn, graph, candidates, ro);
    sum.clusters = clusters.size();
    sum.seconds_regions = Since(t);
    // 5. Vertical planes per vertical cluster.
    t = Clock::now();
    std::mt19937_64 rng(o.seed);
    for (const std::vector<int>& c : clusters) {
      // The wall-like points of every region: a region may hold a wall and the ground it meets.
      std::vector<int> wall_points;
      for (int i : c) {
        if (std::abs(nrm[static_cast<size_t>(i)].z()) < max_nz) wall_points.push_back(i);
      }
      if (static_cast<int>(wall_points.size()) < o.min_plane_points) continue;
      ++sum.vertical_clusters;
      for (Plane2& p : VerticalPlanes(pts, wall_points, o, &rng)) found.push_back({std::move(p)});
    }
  }
  sum.seconds_detection = Since(t_detect);
  sum.planes_before_merge = found.size();
  // 6. Merge coplanar neighbours (same line within the angle/offset tolerances, footprints touching).
  auto extent = [&](const Plane2& p, double* lo, double* hi) {
    const Eigen::Vector2d d(-p.normal.y(), p.normal.x());
    std::vector<double> s;
    for (int i : p.inliers) s.push_back(d.dot(pts[static_cast<size_t>(i)].head<2>()));
    *lo = Quantile(s, 0.005);
    *hi = Quantile(s, 0.995);
  };
  bool merged = true;
  while (merged) {
    merged = false;
    for (size_t i = 0; i < found.size() && !merged; ++i) {
      for (size_t j = i + 1; j < found.size() && !merged; ++j) {
        Plane2& a = found[i].plane;
        const Plane2& b = found[j].plane;
        const double dot = a.normal.dot(b.normal);
        if (std::abs(dot) < std::cos(o.merge_angle_deg * kDeg)) continue;
        const double b_off = dot > 0 ? b.offset : -b.offset;
        if (std::abs(a.offset - b_off) > o.merge_offset_m) continue;
        double alo, ahi, blo, bhi;
        extent(a, &alo, &ahi);
        Plane2 bb = b;
        if (dot < 0) bb.normal = -bb.normal, bb.offset = -bb.offset;
        extent(bb, &blo, &bhi);
        if (std::max(alo, blo) - std::min(ahi, bhi) > o.merge_gap_m) continue;
        a.inliers.insert(a.inliers.end(), b.inliers.begin(), b.inliers.end());
        FitLine(pts, a.inliers, &a.normal, &a.offset);
        found.erase(found.begin() + static_cast<long>(j));
        merged = true;
      }
    }
  }
  sum.planes = found.size();
  sum.seconds_planes = Since(t);
  if (found.empty()) throw InputError("scan", "vertical planes", "0", "no wall with at least " + std::to_string(o.min_plane_points) + " points: the scan has no vertical structure");
  // 6b. The outer side of every wall: ground scanners (and the cameras of an SfM survey) stand outside the
  // buildings and see the open ground in front of a facade, never behind it. A wall with such ground on one side
  // only gets its normal turned towards it; a wall seen from both sides (a free-standing wall, a glass facade), from
  // neither (a wall rising from a roof) or with a roof over the ground it faces keeps an arbitrary sign and
  // outward = false.
  std::vector<char> outward(found.size(), 0);
  // Near-extreme heights of each plane's points (scan density falls with height, the top samples lie within a beam
  // spacing of the true top): its foot and top, here and in the map.
  std::vector<double> foot(found.size()), top(found.size());
  for (size_t k = 0; k < found.size(); ++k) {
    std::vector<double> z;
    for (int i : found[k].plane.inliers) z.push_back(pts[static_cast<size_t>(i)].z());
    foot[k] = Quantile(z, 0.001);
    top[k] = Quantile(z, 0.999);
  }
  {
    std::vector<double> lo(found.size()), hi(found.size());  // footprints along the unflipped normals
    for (size_t k = 0; k < found.size(); ++k) extent(found[k].plane, &lo[k], &hi[k]);
    const std::vector<int> sides = OuterSides(pts, nrm, found, lo, hi, foot, top);
    for (size_t k = 0; k < found.size(); ++k) {
      if (sides[k] == 0) continue;
      outward[k] = 1;
      if (sides[k] < 0) found[k].plane.normal = -found[k].plane.normal, found[k].plane.offset = -found[k].plane.offset;
      ++sum.walls_outward;
    }
  }
  // Planes with their footprints and outlines.
  t = Clock::now();
  map->planes.clear();
  map->outlines.clear();
  const double alpha = o.alpha_m > 0 ? o.alpha_m : 4.0 * o.voxel_m;
  std::vector<std::vector<std::vector<Eigen::Vector2d>>> rings_uv(found.size());  // outlines per plane, (along the wall, z)
  // Alpha shapes, one plane per task (independent CGAL objects).
  ParallelFor(found.size(), o.threads, 1, [&](size_t begin, size_t end) {
    for (size_t k = begin; k < end; ++k) {
      const Plane2& p = found[k].plane;
      const Eigen::Vector2d d(-p.normal.y(), p.normal.x());
      std::vector<Eigen::Vector2d> uv;
      uv.reserve(p.inliers.size());
      for (int i : p.inliers) uv.emplace_back(d.dot(pts[static_cast<size_t>(i)].head<2>()), pts[static_cast<size_t>(i)].z());
      rings_uv[k] = AlphaOutlines(uv, alpha, o.min_outline_area_m2);
    }
  });
  for (size_t k = 0; k < found.size(); ++k) {
    const Plane2& p = found[k].plane;
    VerticalPlane vp;
    vp.id = static_cast<int>(k);
    vp.normal = p.normal;
    vp.offset_m = p.offset;
    double lo, hi;
    extent(p, &lo, &hi);
    const Eigen::Vector2d d(-p.normal.y(), p.normal.x());
    vp.a = lo * d + p.offset * p.normal;
    vp.b = hi * d + p.offset * p.normal;
    double ss = 0;
    for (int i : p.inliers) {
      const double r2 = p.normal.dot(pts[static_cast<size_t>(i)].head<2>()) - p.offset;
      ss += r2 * r2;
    }
    vp.z_min_m = foot[k];
    vp.z_max_m = top[k];
    cluster_heights.push_back({vp.z_max_m, static_cast<int>(p.inliers.size())});
    vp.num_points = static_cast<int>(p.inliers.size());
    vp.rms_m = std::sqrt(ss / static_cast<double>(p.inliers.size()));
    vp.source = "scan";
    vp.outward = outward[k] != 0;
    map->planes.push_back(vp);
    for (const std::vector<Eigen::Vector2d>& ring : rings_uv[k]) {
      PlaneOutline outline;
      outline.plane_id = vp.id;
      outline.alpha_m = alpha;
      for (const Eigen::Vector2d& w : ring) {
        const Eigen::Vector2d xy = w.x() * d + p.offset * p.normal;
        outline.ring.emplace_back(xy.x(), xy.y(), w.y());
      }
      map->outlines.push_back(std::move(outline));
    }
  }
  sum.seconds_outlines = Since(t);
  // 7. Height levels: histogram of the vertical clusters' (here: planes') top heights weighted by their sizes; the
  // top n_s bins; each level the size-weighted mean height of its clusters (seed 000, eq. 5).
  t = Clock::now();
  std::map<long long, double> hist;
  for (const ClusterHeight& c : cluster_heights) hist[static_cast<long long>(std::floor(c.top / o.level_bin_m))] += c.size;
  std::vector<std::pair<double, long long>> bins;
  for (const auto& [bin, w] : hist) bins.emplace_back(w, bin);
  std::sort(bins.rbegin(), bins.rend());
  std::vector<long long> chosen;
  double hist_total = 0;
  for (const auto& [w, bin] : bins) hist_total += w;
  for (const auto& [w, bin] : bins) {
    if (static_cast<int>(chosen.size()) >= o.num_levels) break;
    if (w < o.min_level_weight * hist_total) break;
    // Neighbouring bins belong to the same level: skip a bin next to a chosen one.
    bool near = false;
    for (long long c : chosen) near = near || std::abs(c - bin) <= 1;
    if (!near) chosen.push_back(bin);
  }
  std::sort(chosen.begin(), chosen.end());
  map->levels.clear();
  double total = 0;
  for (const ClusterHeight& c : cluster_heights) total += c.size;
  for (long long bin : chosen) {
    double wsum = 0, hsum = 0;
    for (const ClusterHeight& c : cluster_heights) {
      const long long b = static_cast<long long>(std::floor(c.top / o.level_bin_m));
      if (std::abs(b - bin) <= 1) {
        wsum += c.size;
        hsum += c.size * c.top;
      }
    }
    if (wsum > 0) map->levels.push_back(HeightLevel{static_cast<int>(map->levels.size()), hsum / wsum, wsum / total});
  }
  // 8. Segments per level: every wall whose height range reaches the level, restricted to the part of its
  // footprint where the wall does reach it (a facade with a tall and a low part is one plane: at the tall part's
  // level only the tall part's footprint counts). That part is where the wall's alpha-shape outline crosses a
  // horizontal line a little below the level. Corners where two segments meet.
  map->segments.clear();
  map->corners.clear();
  for (size_t li = 0; li < map->levels.size(); ++li) {
    const HeightLevel& l = map->levels[li];
    const double below = li > 0 ? l.z_m - map->levels[li - 1].z_m : 2.0;
    const double z_cut = l.z_m - std::min(0.75, 0.4 * below);
    std::vector<int> level_segments;
    for (const VerticalPlane& p : map->planes) {
      if (!(p.z_max_m >= l.z_m - o.level_tolerance_m && p.z_min_m <= l.z_m + o.level_tolerance_m)) continue;
      const std::vector<std::vector<Eigen::Vector2d>>& rings = rings_uv[static_cast<size_t>(p.id)];
      const Eigen::Vector2d d(-p.normal.y(), p.normal.x());
      std::vector<std::pair<double, double>> parts;
      if (!rings.empty() && p.z_min_m < z_cut) {
        std::vector<std::pair<double, double>> spans;  // where each outer ring crosses the cut
        for (const std::vector<Eigen::Vector2d>& ring : rings) {
          std::vector<double> cross;
          for (size_t i = 0; i < ring.size(); ++i) {
            const Eigen::Vector2d& e0 = ring[i];
            const Eigen::Vector2d& e1 = ring[(i + 1) % ring.size()];
            if ((e0.y() - z_cut) * (e1.y() - z_cut) < 0) cross.push_back(e0.x() + (z_cut - e0.y()) / (e1.y() - e0.y()) * (e1.x() - e0.x()));
          }
          std::sort(cross.begin(), cross.end());
          for (size_t i = 0; i + 1 < cross.size(); i += 2) spans.emplace_back(cross[i], cross[i + 1]);
        }
        std::sort(spans.begin(), spans.end());
        for (const auto& [lo, hi] : spans) {
          if (!parts.empty() && lo - parts.back().second <= o.merge_gap_m) parts.back().second = std::max(parts.back().second, hi);
          else parts.emplace_back(lo, hi);
        }
      } else {
        parts.emplace_back(d.dot(p.a), d.dot(p.b));  // no outline to cut (or a wall whose bottom is at the cut): its whole footprint
      }
      for (const auto& [lo, hi] : parts) {
        if (hi - lo < 1.0) continue;
        level_segments.push_back(static_cast<int>(map->segments.size()));
        map->segments.push_back(LevelSegment{static_cast<int>(map->segments.size()), l.id, p.id, lo * d + p.offset_m * p.normal,
                                             hi * d + p.offset_m * p.normal});
      }
    }
    for (size_t i = 0; i < level_segments.size(); ++i) {
      for (size_t j = i + 1; j < level_segments.size(); ++j) {
        const LevelSegment& s1 = map->segments[static_cast<size_t>(level_segments[i])];
        const LevelSegment& s2 = map->segments[static_cast<size_t>(level_segments[j])];
        const Eigen::Vector2d d1 = s1.b - s1.a, d2 = s2.b - s2.a;
        const double cross = d1.x() * d2.y() - d1.y() * d2.x();
        if (std::abs(cross) < std::sin(30 * kDeg) * d1.norm() * d2.norm()) continue;
        const Eigen::Vector2d w = s2.a - s1.a;
        const double t1 = (w.x() * d2.y() - w.y() * d2.x()) / cross;
        const Eigen::Vector2d x = s1.a + t1 * d1;
        auto gap = [&](const LevelSegment& s) { return std::min((x - s.a).norm(), (x - s.b).norm()); };
        auto on = [&](const LevelSegment& s) {
          const Eigen::Vector2d d = s.b - s.a;
          const double u = (x - s.a).dot(d) / d.squaredNorm();
          return u >= -1e-9 && u <= 1 + 1e-9;
        };
        // A corner: the intersection lies at (or just beyond) an end of both segments.
        if ((gap(s1) <= o.corner_max_gap_m || on(s1)) && (gap(s2) <= o.corner_max_gap_m || on(s2)) &&
            std::min(gap(s1), gap(s2)) <= o.corner_max_gap_m) {
          map->corners.push_back(LevelCorner{static_cast<int>(map->corners.size()), l.id, {x.x(), x.y(), l.z_m}, s1.id, s2.id});
        }
      }
    }
  }
  sum.seconds_levels = Since(t);
  sum.seconds_total = Since(t0);
  return sum;
}

}  // namespace geoloc
