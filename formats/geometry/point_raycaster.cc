#include "formats/geometry/point_raycaster.h"

#include <embree3/rtcore.h>

#include "formats/geometry/embree_ray.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>
#include <unordered_map>

#include "formats/core/error.h"

namespace geoloc {

void PointRaycasterOptions::Check() const {
  ErrorCollector errors("point raycaster options");
  if (!(spacing_cell_m > 0)) errors.Add("spacing_cell_m", FormatValue(spacing_cell_m), "expected > 0 m");
  if (!(radius_scale > 0)) errors.Add("radius_scale", FormatValue(radius_scale), "expected > 0");
  if (!(min_radius_m > 0) || !(max_radius_m >= min_radius_m)) {
    errors.Add("min_radius_m/max_radius_m", FormatValue(min_radius_m) + "/" + FormatValue(max_radius_m),
               "expected 0 < min <= max");
  }
  if (!(support_radius_scale >= 1)) {
    errors.Add("support_radius_scale", FormatValue(support_radius_scale), "expected >= 1");
  }
  if (!(max_planarity_ratio > 0 && max_planarity_ratio <= 1)) errors.Add("max_planarity_ratio", FormatValue(max_planarity_ratio), "expected in (0, 1]");
  if (min_support_points < 3) errors.Add("min_support_points", std::to_string(min_support_points), "expected >= 3");
  errors.ThrowIfAny();
}

namespace {

// A sparse uniform grid of point indices: cells sorted by key, each a range of `order`.
class CellGrid {
 public:
  CellGrid(const std::vector<Eigen::Vector3d>& points, double cell_m) : cell_m_(cell_m) {
    std::vector<std::uint64_t> keys(points.size());
    for (size_t i = 0; i < points.size(); ++i) keys[i] = Key(Cell(points[i]));
    order_.resize(points.size());
    std::iota(order_.begin(), order_.end(), 0u);
    std::sort(order_.begin(), order_.end(), [&](std::uint32_t a, std::uint32_t b) {
      return keys[a] != keys[b] ? keys[a] < keys[b] : a < b;
    });
    cells_.reserve(points.size() / 4 + 1);
    for (size_t i = 0; i < order_.size();) {
      size_t j = i;
      while (j < order_.size() && keys[order_[j]] == keys[order_[i]]) ++j;
      cells_.emplace(keys[order_[i]], std::make_pair(static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(j)));
      i = j;
    }
  }
  Eigen::Vector3i Cell(const Eigen::Vector3d& p) const {
    return (p / cell_m_).array().floor().cast<int>();
  }
  static std::uint64_t Key(const Eigen::Vector3i& c) {
    // 21 bits per axis, offset to positive: +-1e6 cells.
    const auto u = [](int v) { return static_cast<std::uint64_t>(v + (1 << 20)) & 0x1FFFFFu; };
    return (u(c.x()) << 42) | (u(c.y()) << 21) | u(c.z());
  }
  // Number of points in the cell of p.
  std::uint32_t Count(const Eigen::Vector3d& p) const {
    const auto it = cells_.find(Key(Cell(p)));
    return it == cells_.end() ? 0 : it->second.second - it->second.first;
  }
  template <typename F>
  void ForEachNear(const Eigen::Vector3d& p, double radius, F&& f) const {
    const Eigen::Vector3i lo = Cell(p - Eigen::Vector3d::Constant(radius));
    const Eigen::Vector3i hi = Cell(p + Eigen::Vector3d::Constant(radius));
    for (int x = lo.x(); x <= hi.x(); ++x)
      for (int y = lo.y(); y <= hi.y(); ++y)
        for (int z = lo.z(); z <= hi.z(); ++z) {
          const auto it = cells_.find(Key({x, y, z}));
          if (it == cells_.end()) continue;
          for (std::uint32_t k = it->second.first; k < it->second.second; ++k) f(order_[k]);
        }
  }

 private:
  double cell_m_;
  std::vector<std::uint32_t> order_;
  std::unordered_map<std::uint64_t, std::pair<std::uint32_t, std::uint32_t>> cells_;
};

}  // namespace

struct PointRaycaster::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  std::unique_ptr<CellGrid> fine_grid;  // for the support neighbourhoods
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // Embree gets points - origin in float
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

PointRaycaster::PointRaycaster(std::vector<Eigen::Vector3d> points, const PointRaycasterOptions& options)
    : options_(options), points_(std::move(points)), impl_(new Impl) {
  options_.Check();
  if (points_.empty()) throw InputError("point cloud", "points", "0", "cannot ray cast into an empty cloud");
  if (points_.size() >= std::numeric_limits<std::uint32_t>::max()) {
    throw InputError("point cloud", "points", std::to_string(points_.size()), "expected fewer than 2^32 points");
  }
  Eigen::Vector3d lo = points_[0], hi = points_[0];
  for (size_t i = 0; i < points_.size(); ++i) {
    if (!points_[i].allFinite()) {
      throw InputError("point cloud", "point " + std::to_string(i), "non-finite", "expected finite coordinates");
    }
    lo = lo.cwiseMin(points_[i]);
    hi = hi.cwiseMax(points_[i]);
  }
  impl_->origin = (lo + hi) / 2;
  const double extent_cells = (hi - lo).maxCoeff() / options_.spacing_cell_m;
  if (extent_cells > 2.0e6) {
    throw InputError("point cloud", "extent", FormatValue((hi - lo).maxCoeff()) + " m",
                     "too large for the density grid at spacing_cell_m = " + FormatValue(options_.spacing_cell_m));
  }
  // Local spacing of a surface sampled by n points in a cell of side h: about h / sqrt(n).
  const CellGrid density(points_, options_.spacing_cell_m);
  radii_.resize(points_.size());
  for (size_t i = 0; i < points_.size(); ++i) {
    const double n = std::max<std::uint32_t>(1, density.Count(points_[i]));
    const double spacing = options_.spacing_cell_m / std::sqrt(n);
    radii_[i] = static_cast<float>(
        std::clamp(options_.radius_scale * spacing, options_.min_radius_m, options_.max_radius_m));
  }
  impl_->fine_grid = std::make_unique<CellGrid>(points_, std::max(0.05, options_.spacing_cell_m / 4));

  impl_->device = rtcNewDevice("threads=1");
  if (!impl_->device) throw InternalError("Embree: rtcNewDevice failed");
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_MEDIUM);
  RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_DISC_POINT);
  auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4,
                                                         4 * sizeof(float), points_.size()));
  for (size_t i = 0; i < points_.size(); ++i) {
    const Eigen::Vector3d p = points_[i] - impl_->origin;
    vb[4 * i + 0] = static_cast<float>(p.x());
    vb[4 * i + 1] = static_cast<float>(p.y());
    vb[4 * i + 2] = static_cast<float>(p.z());
    vb[4 * i + 3] = radii_[i];
  }
  rtcCommitGeometry(geom);
  rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(impl_->scene);
}

PointRaycaster::~PointRaycaster() = default;

std::optional<PointRayHit> PointRaycaster::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                                     double max_m, double min_m) const {
  std::optional<PointRayHit> hit = IntersectDisc(origin, direction, max_m, min_m);
  if (hit) Refine(origin, direction, max_m, min_m, &*hit);
  return hit;
}

std::optional<PointRayHit> PointRaycaster::IntersectDisc(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                                         double max_m, double min_m) const {
  const Eigen::Vector3d o = origin - impl_->origin;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh = internal::MakeRayHit(o, direction, min_m, max_m);
  rtcIntersect1(impl_->scene, &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return std::nullopt;

  PointRayHit hit;
  hit.point_index = rh.hit.primID;
  hit.distance_m = rh.ray.tfar;
  hit.point = origin + hit.distance_m * direction;
  hit.normal = -direction;
  {
    const Eigen::Vector3d d = points_[hit.point_index] - origin;
    hit.lateral_m = (d - d.dot(direction) * direction).norm();
  }
  return hit;
}

void PointRaycaster::Refine(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double max_m, double min_m,
                            PointRayHit* hit_out) const {
  PointRayHit& hit = *hit_out;
  // Refine: PCA plane of the cloud points within the support radius of the disc hit.
  const double support = options_.support_radius_scale * radii_[hit.point_index];
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::vector<std::uint32_t> near;
  impl_->fine_grid->ForEachNear(hit.point, support, [&](std::uint32_t i) {
    if ((points_[i] - hit.point).squaredNorm() <= support * support) near.push_back(i);
  });
  hit.support_points = static_cast<int>(near.size());
  {
    const double max_lateral = 1.5 * radii_[hit.point_index];
    std::vector<double> depths;
    for (std::uint32_t i : near) {
      const Eigen::Vector3d d = points_[i] - origin;
      const double t = d.dot(direction);
      if ((d - t * direction).norm() <= max_lateral) depths.push_back(t);
    }
    if (!depths.empty()) {
      std::nth_element(depths.begin(), depths.begin() + static_cast<long>(depths.size() / 2), depths.end());
      hit.depth_median_m = depths[depths.size() / 2];
      for (double& t : depths) t = std::abs(t - hit.depth_median_m);
      std::nth_element(depths.begin(), depths.begin() + static_cast<long>(depths.size() / 2), depths.end());
      hit.depth_mad_m = depths[depths.size() / 2];
      hit.depth_support = static_cast<int>(depths.size());
    }
  }
  if (static_cast<int>(near.size()) < options_.min_support_points) return;
  for (std::uint32_t i : near) sum += points_[i] - hit.point;
  const Eigen::Vector3d mean = hit.point + sum / static_cast<double>(near.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::uint32_t i : near) {
    const Eigen::Vector3d d = points_[i] - mean;
    cov += d * d.transpose();
  }
  cov /= static_cast<double>(near.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  // Points along a line (one scan ring) leave the plane's normal undetermined: no refinement then.
  if (!(eig.eigenvalues()(0) <= options_.max_planarity_ratio * eig.eigenvalues()(1))) return;
  Eigen::Vector3d n = eig.eigenvectors().col(0);
  const double denom = n.dot(direction);
  if (std::abs(denom) < 1e-6) return;  // ray parallel to the local plane: leave unrefined
  const double t = n.dot(mean - origin) / denom;
  if (!(t > min_m) || !(t < max_m) || std::abs(t - hit.distance_m) > support) return;
  if (denom > 0) n = -n;
  hit.distance_m = t;
  hit.point = origin + t * direction;
  hit.normal = n;
  hit.plane_rms_m = std::sqrt(std::max(0.0, eig.eigenvalues()(0)));
  hit.refined = true;
}

}  // namespace geoloc
