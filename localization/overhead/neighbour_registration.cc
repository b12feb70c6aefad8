#include "localization/overhead/neighbour_registration.h"

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/features2d.hpp>
#include <optional>
#include <sstream>

#include "formats/camera/triangulation.h"
#include "formats/core/error.h"
#include "formats/geometry/angles.h"
#include "formats/geometry/polygon2.h"

namespace geoloc {
namespace {

std::string Fmt(double v, int decimals = 2) { return FormatFixed(v, decimals); }

cv::Mat FloatDescriptors(const ImageFeatures& f) {
  const cv::Mat d(static_cast<int>(f.size()), 128, CV_8U, const_cast<std::uint8_t*>(f.descriptors.data()));
  cv::Mat out;
  d.convertTo(out, CV_32F);
  return out;
}

struct Observation {
  size_t photo;          // index into the localized photos
  Eigen::Vector2d xy;    // px
};

// Is `xy` inside the closed footprints of `segments`? Rays in 7 directions: +1 when at least 6 of them cross the
// segments an odd number of times, -1 when at most 1 does, 0 (open or ragged footprints) otherwise.
int InsideFootprints(const Eigen::Vector2d& xy, const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>>& segments) {
  int odd = 0;
  for (int k = 0; k < 7; ++k) {
    const double a = 0.1 + k * 2 * kPi / 7;
    odd += RayCrossings(xy, Eigen::Vector2d(std::cos(a), std::sin(a)), segments) % 2;
  }
  return odd >= 6 ? 1 : odd <= 1 ? -1 : 0;
}

// A point the photo is registered on, for PoseSensitivities: its pixel in the photo, its map position, the
// localized photos' observations it was made from, and (cast) the surface it was cast on.
struct InheritedPoint {
  Eigen::Vector2d xy;
  Eigen::Vector3d x;
  std::vector<Observation> obs;
  bool cast;
  int surface;
};

// A pose moved by d = [w rad, dC m] as its covariance is meant: rotation R exp([w]x), centre C + dC.
Rigid3d Perturbed(const Rigid3d& cam_from_map, const Eigen::Matrix<double, 6, 1>& d) {
  const Eigen::Vector3d w = d.head<3>();
  const Eigen::Quaterniond turn = w.norm() > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(w.norm(), w.normalized())) : Eigen::Quaterniond::Identity();
  const Eigen::Quaterniond rotation = (cam_from_map.rotation * turn).normalized();
  const Eigen::Vector3d centre = cam_from_map.InverseTranslation() + d.tail<3>();
  return Rigid3d(rotation, -(rotation * centre));
}

std::optional<Eigen::Vector2d> ProjectPx(const Camera& camera, const Rigid3d& cam_from_map, const Eigen::Vector3d& x) {
  const Eigen::Vector3d in_cam = cam_from_map * x;
  if (!(in_cam.z() > 0)) return std::nullopt;
  return camera.Project(in_cam);
}

constexpr double kStepRad = 1e-6, kStepM = 1e-5;  // central differences: rotation (rad), position (m)

// d(pixel)/d(pose) (2x6, the pose as Perturbed moves it) and d(pixel)/d(x) (2x3) by central differences.
bool ProjectionJacobians(const Camera& camera, const Rigid3d& cam_from_map, const Eigen::Vector3d& x, Eigen::Matrix<double, 2, 6>* d_pose,
                         Eigen::Matrix<double, 2, 3>* d_point) {
  for (int k = 0; k < 6; ++k) {
    Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
    const double step = k < 3 ? kStepRad : kStepM;
    d(k) = step;
    const auto a = ProjectPx(camera, Perturbed(cam_from_map, d), x), b = ProjectPx(camera, Perturbed(cam_from_map, -d), x);
    if (!a || !b) return false;
    d_pose->col(k) = (*a - *b) / (2 * step);
  }
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d d = kStepM * Eigen::Vector3d::Unit(k);
    const auto a = ProjectPx(camera, cam_from_map, x + d), b = ProjectPx(camera, cam_from_map, x - d);
    if (!a || !b) return false;
    d_point->col(k) = (*a - *b) / (2 * kStepM);
  }
  return true;
}

// The end of a localized photo's ray through `xy` on `surface`, the photo at `cam_from_map` and the surface
// `height_offset_m` higher.
std::optional<Eigen::Vector3d> CastEnd(const OverheadSurfaces& surfaces, int surface, const Camera& camera, const Rigid3d& cam_from_map, const Eigen::Vector2d& xy,
                                       double height_offset_m = 0) {
  const auto uv = camera.CamFromImg(xy);
  if (!uv) return std::nullopt;
  const Eigen::Vector3d dir = cam_from_map.rotation.conjugate() * Eigen::Vector3d(uv->x(), uv->y(), 1.0);
  return surfaces.Intersect(surface, cam_from_map.InverseTranslation(), dir, height_offset_m);
}

// The registered pose's sensitivities (first order) to the localized photos' poses (`by_photo`, 6x6 each, [w, C]
// as LocalizationResult's covariance) and to the surfaces' heights (`by_surface`, per surface). The pose minimizes
// the reprojection errors of `points` given their map positions x_i, so dpose = -M^-1 sum_i J_i^T P_i dx_i
// (Gauss-Newton, M = sum_i J_i^T J_i; J_i, P_i: the pixel's derivatives by the pose and by x_i). A triangulated x_i
// minimizes its reprojection errors in the photos it was made from, so dx_i = -N_i^-1 A_v^T B_v dphi_v for photo
// v's pose phi_v (N_i = sum_v A_v^T A_v; A_v, B_v: photo v's pixel derivatives by x_i and by phi_v); a cast x_i is
// its ray's end on its surface's plane, differentiated through the ray and the plane's height. False when the
// linearization is singular.
bool PoseSensitivities(const Camera& camera, const Rigid3d& cam_from_map, const std::vector<InheritedPoint>& points, const std::vector<LocalizedOverheadPhoto>& localized,
                       const OverheadSurfaces& surfaces, std::vector<Eigen::Matrix<double, 6, 6>>* by_photo, std::map<int, Eigen::Matrix<double, 6, 1>>* by_surface) {
  Eigen::Matrix<double, 6, 6> m = Eigen::Matrix<double, 6, 6>::Zero();
  by_photo->assign(localized.size(), Eigen::Matrix<double, 6, 6>::Zero());  // sum_i J^T P dx_i/dphi_v, then -M^-1 times it
  by_surface->clear();                                                      // sum_i J^T P dx_i/dh_s, then -M^-1 times it
  for (const InheritedPoint& p : points) {
    Eigen::Matrix<double, 2, 6> j;
    Eigen::Matrix<double, 2, 3> px_by_x;
    if (!ProjectionJacobians(camera, cam_from_map, p.x, &j, &px_by_x)) continue;
    m += j.transpose() * j;
    const Eigen::Matrix<double, 6, 3> jp = j.transpose() * px_by_x;
    if (p.cast) {
      const Observation& ob = p.obs.front();
      const LocalizedOverheadPhoto& v = localized[ob.photo];
      Eigen::Matrix<double, 3, 6> x_by_phi;
      bool ok = true;
      for (int k = 0; k < 6 && ok; ++k) {
        Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
        const double step = k < 3 ? kStepRad : kStepM;
        d(k) = step;
        const auto a = CastEnd(surfaces, p.surface, v.camera, Perturbed(v.cam_from_map, d), ob.xy);
        const auto b = CastEnd(surfaces, p.surface, v.camera, Perturbed(v.cam_from_map, -d), ob.xy);
        ok = a && b;
        if (ok) x_by_phi.col(k) = (*a - *b) / (2 * step);
      }
      const auto up = CastEnd(surfaces, p.surface, v.camera, v.cam_from_map, ob.xy, kStepM);
      const auto down = CastEnd(surfaces, p.surface, v.camera, v.cam_from_map, ob.xy, -kStepM);
      if (!ok || !up || !down) continue;
      (*by_photo)[ob.photo] += jp * x_by_phi;
      auto it = by_surface->try_emplace(p.surface, Eigen::Matrix<double, 6, 1>::Zero()).first;
      it->second += jp * ((*up - *down) / (2 * kStepM));
      continue;
    }
    Eigen::Matrix3d n = Eigen::Matrix3d::Zero();
    std::vector<std::pair<Eigen::Matrix<double, 2, 3>, Eigen::Matrix<double, 2, 6>>> views;  // (A_v, B_v)
    bool ok = true;
    for (const Observation& ob : p.obs) {
      const LocalizedOverheadPhoto& v = localized[ob.photo];
      Eigen::Matrix<double, 2, 6> b;
      Eigen::Matrix<double, 2, 3> a;
      if (!ProjectionJacobians(v.camera, v.cam_from_map, p.x, &b, &a)) {
        ok = false;
        break;
      }
      n += a.transpose() * a;
      views.emplace_back(a, b);
    }
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(n);
    if (!ok || lu.rank() < 3) continue;
    const Eigen::Matrix3d n_inv = lu.inverse();
    for (size_t k = 0; k < p.obs.size(); ++k) (*by_photo)[p.obs[k].photo] -= jp * (n_inv * views[k].first.transpose() * views[k].second);
  }
  const Eigen::FullPivLU<Eigen::Matrix<double, 6, 6>> lu(m);
  if (lu.rank() < 6) return false;
  const Eigen::Matrix<double, 6, 6> m_inv = lu.inverse();
  for (Eigen::Matrix<double, 6, 6>& g : *by_photo) g = -(m_inv * g);
  for (auto& [surface, g] : *by_surface) g = -(m_inv * g);
  for (const auto& g : *by_photo) {
    if (!g.allFinite()) return false;
  }
  for (const auto& [surface, g] : *by_surface) {
    if (!g.allFinite()) return false;
  }
  return true;
}

std::string SurfaceSourceId(int surface) { return surface == OverheadSurfaces::kGround ? "surface ground" : "surface " + std::to_string(surface); }

}  // namespace

Eigen::Matrix<double, 6, 6> SumOfSources(const std::vector<PoseErrorSource>& sources) {
  Eigen::Matrix<double, 6, 6> sum = Eigen::Matrix<double, 6, 6>::Zero();
  for (const PoseErrorSource& k : sources) sum += k.sensitivity * k.covariance * k.sensitivity.transpose();
  return 0.5 * (sum + sum.transpose());
}

OverheadSurfaces OverheadSurfaces::FromMap(const MapPackage& map) {
  OverheadSurfaces out;
  std::map<int, size_t> level_index;
  std::vector<HeightLevel> levels = map.levels;
  std::sort(levels.begin(), levels.end(), [](const HeightLevel& a, const HeightLevel& b) { return a.z_m > b.z_m; });
  for (const HeightLevel& l : levels) {
    level_index[l.id] = out.levels.size();
    out.levels.push_back({l.z_m, {}});
  }
  for (const LevelSegment& g : map.segments) {
    const auto it = level_index.find(g.level_id);
    if (it != level_index.end() && g.a.allFinite() && g.b.allFinite()) out.levels[it->second].segments.emplace_back(g.a, g.b);
  }
  // The ground: most walls stand on it; their feet near the weighted median foot height, fitted by a plane.
  const double median = EstimateGroundZ(map);
  if (!std::isfinite(median)) return OverheadSurfaces();
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  int used = 0;
  for (const VerticalPlane& p : map.planes) {
    if (!std::isfinite(p.z_min_m) || std::abs(p.z_min_m - median) > 1.5 || p.num_points <= 0) continue;
    const Eigen::Vector2d mid = 0.5 * (p.a + p.b);
    const Eigen::Vector3d row(1, mid.x(), mid.y());
    ata += p.num_points * row * row.transpose();
    atb += p.num_points * row * p.z_min_m;
    ++used;
  }
  out.has_ground = true;
  out.ground = Eigen::Vector3d(median, 0, 0);
  if (used >= 3) {
    // Weighted least squares of z = g0 + gx x + gy y (map coordinates of a campus: hundreds of metres).
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(ata);
    if (lu.rank() == 3) {
      const Eigen::Vector3d g = lu.solve(atb);
      if (g.allFinite() && std::hypot(g.y(), g.z()) < 0.2) out.ground = g;  // a slope beyond 20 % is no campus ground
    }
  }
  return out;
}

std::pair<Eigen::Vector3d, double> OverheadSurfaces::Plane(int surface) const {
  if (surface == kGround) return {Eigen::Vector3d(-ground.y(), -ground.z(), 1.0), ground.x()};
  GEOLOC_CHECK(surface >= 0 && static_cast<size_t>(surface) < levels.size(), "no such surface");
  return {Eigen::Vector3d::UnitZ(), levels[static_cast<size_t>(surface)].z_m};
}

std::optional<Eigen::Vector3d> OverheadSurfaces::Intersect(int surface, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double height_offset_m) const {
  const auto [n, h] = Plane(surface);
  const double den = n.dot(dir);
  if (!(std::abs(den) > 1e-9)) return std::nullopt;
  const double t = (h + height_offset_m - n.dot(origin)) / den;
  if (!(t > 0)) return std::nullopt;
  return origin + t * dir;
}

std::vector<OverheadSurfaces::Hit> OverheadSurfaces::Candidates(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) const {
  std::vector<Hit> out;
  if (!(dir.z() < -1e-6)) return out;
  for (size_t i = 0; i < levels.size(); ++i) {
    const Level& l = levels[i];
    if (origin.z() <= l.z_m) continue;
    const Eigen::Vector3d x = origin + ((l.z_m - origin.z()) / dir.z()) * dir;
    const int inside = InsideFootprints(x.head<2>(), l.segments);
    if (inside < 0) continue;
    out.push_back({x, static_cast<int>(i)});
    if (inside > 0) return out;  // the first roof the ray meets
  }
  if (!has_ground) return out;
  if (const auto x = Intersect(kGround, origin, dir)) out.push_back({*x, kGround});
  return out;
}

void NeighbourRegistrationOptions::Check() const {
  const auto bad = [](const std::string& field, double v, const std::string& expected) {
    throw InputError("neighbour registration options", field, Fmt(v, 4), expected);
  };
  if (!(ratio > 0 && ratio <= 1)) bad("ratio", ratio, "in (0, 1]");
  if (!(two_view_threshold_px >= 0)) bad("two_view_threshold_px", two_view_threshold_px, ">= 0 px (0: no two-view verification)");
  if (min_two_view_inliers < 5) bad("min_two_view_inliers", min_two_view_inliers, ">= 5 (the essential matrix's minimal sample)");
  if (min_views < 2) bad("min_views", min_views, ">= 2 (a point is triangulated from two localized photos at least)");
  if (!(min_triangulation_angle_deg > 0 && min_triangulation_angle_deg < 90)) bad("min_triangulation_angle_deg", min_triangulation_angle_deg, "in (0, 90) degrees");
  if (!(max_triangulation_error_px > 0)) bad("max_triangulation_error_px", max_triangulation_error_px, "> 0 px");
  if (!(ransac_threshold_px > 0)) bad("ransac_threshold_px", ransac_threshold_px, "> 0 px");
  if (min_inliers < 6) bad("min_inliers", min_inliers, ">= 6");
  if (!(min_inlier_area_share >= 0 && min_inlier_area_share < 1)) bad("min_inlier_area_share", min_inlier_area_share, "in [0, 1)");
  if (!(max_rms_px > 0)) bad("max_rms_px", max_rms_px, "> 0 px");
  if (!(prior_gate_probability >= 0 && prior_gate_probability < 1)) bad("prior_gate_probability", prior_gate_probability, "in [0, 1) (0: off)");
  if (!(gimbal_tilt_sigma_deg > 0)) bad("gimbal_tilt_sigma_deg", gimbal_tilt_sigma_deg, "> 0 degrees");
  if (!(max_tilt_sigmas >= 0)) bad("max_tilt_sigmas", max_tilt_sigmas, ">= 0 (0: not checked)");
  if (!(max_position_sigma_m > 0)) bad("max_position_sigma_m", max_position_sigma_m, "> 0 metres");
}

namespace {

// A sensor's linear observation of the pose error [w, C]: h . dx = residual, with its 1-sigma.
struct SensorRow {
  Eigen::Matrix<double, 1, 6> h;
  double residual;
  double sigma;
};

// One linear (Kalman) update of the pose and its covariance by independent sensor rows, in Joseph's form source by
// source: every source's sensitivity through (I - K H); the sensors' noise, this photo's own, joins its own
// measurement's source (the first). Returns the shift of [w, C].
Eigen::Matrix<double, 6, 1> FuseSensors(const std::vector<SensorRow>& rows, Rigid3d* cam_from_map, Eigen::Matrix<double, 6, 6>* cov, std::vector<PoseErrorSource>* sources) {
  const auto m = static_cast<Eigen::Index>(rows.size());
  Eigen::MatrixXd h(m, 6), noise = Eigen::MatrixXd::Zero(m, m);
  Eigen::VectorXd residual(m);
  for (Eigen::Index k = 0; k < m; ++k) {
    h.row(k) = rows[static_cast<size_t>(k)].h;
    residual(k) = rows[static_cast<size_t>(k)].residual;
    noise(k, k) = rows[static_cast<size_t>(k)].sigma * rows[static_cast<size_t>(k)].sigma;
  }
  const Eigen::MatrixXd gain = *cov * h.transpose() * (h * *cov * h.transpose() + noise).inverse();
  const Eigen::Matrix<double, 6, 1> dx = gain * residual;
  const Eigen::Matrix<double, 6, 6> keep = Eigen::Matrix<double, 6, 6>::Identity() - gain * h;
  Eigen::Matrix<double, 6, 6> fused = keep * *cov * keep.transpose() + gain * noise * gain.transpose();
  if (!sources->empty()) {
    for (PoseErrorSource& k : *sources) k.sensitivity = keep * k.sensitivity;
    PoseErrorSource& own = sources->front();
    own.covariance = own.sensitivity * own.covariance * own.sensitivity.transpose() + gain * noise * gain.transpose();
    own.sensitivity.setIdentity();
    fused = SumOfSources(*sources);
  }
  const Eigen::Vector3d w = dx.head<3>();
  const Eigen::Quaterniond turn = w.norm() > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(w.norm(), w.normalized())) : Eigen::Quaterniond::Identity();
  const Eigen::Quaterniond rotation = (cam_from_map->rotation * turn).normalized();
  const Eigen::Vector3d centre = cam_from_map->InverseTranslation() + dx.tail<3>();
  *cam_from_map = Rigid3d(rotation, -(rotation * centre));
  *cov = 0.5 * (fused + fused.transpose());
  return dx;
}

// The photo's keypoints matched to each localized photo's (ratio test).
struct NeighbourMatches {
  std::vector<std::vector<Observation>> seen_in;  // per photo keypoint
  std::vector<NeighbourMatchCount> counts;        // per localized photo
  int total = 0;
};

// The matches of one image pair consistent with one relative pose: RANSAC of the essential matrix on normalized
// coordinates (the distortion removed), inliers within `threshold_px` of their epipolar lines (in the photo's
// pixels). Returns a mask parallel to the matches (empty: no consistent pose).
std::vector<char> TwoViewInliers(const Camera& camera_a, const std::vector<Eigen::Vector2d>& xy_a, const Camera& camera_b,
                                 const std::vector<Eigen::Vector2d>& xy_b, double threshold_px) {
  std::vector<cv::Point2d> na, nb;
  std::vector<size_t> index;
  for (size_t i = 0; i < xy_a.size(); ++i) {
    const auto ua = camera_a.CamFromImg(xy_a[i]), ub = camera_b.CamFromImg(xy_b[i]);
    if (!ua || !ub) continue;
    na.emplace_back(ua->x(), ua->y());
    nb.emplace_back(ub->x(), ub->y());
    index.push_back(i);
  }
  if (na.size() < 5) return {};
  const double f = std::sqrt(camera_a.MeanFocalLength() * camera_b.MeanFocalLength());
  cv::Mat mask;
  // USAC (OpenCV's, with SPRT verification: a photo that does not overlap, all its matches wrong, is given up
  // early; plain RANSAC ran its 10000 iterations on each and took the low scene's pass from 31 to 51 s), 10000
  // iterations at most: a 20 % inlier share needs about 2000 for a 0.999 chance of one clean sample.
  const cv::Mat e = cv::findEssentialMat(na, nb, cv::Mat::eye(3, 3, CV_64F), cv::USAC_DEFAULT, 0.999, threshold_px / f, 10000, mask);
  if (e.empty() || mask.empty()) return {};
  std::vector<char> keep(xy_a.size(), 0);
  for (size_t k = 0; k < index.size(); ++k) keep[index[k]] = mask.at<uchar>(static_cast<int>(k)) != 0;
  return keep;
}

NeighbourMatches MatchToNeighbours(const ImageFeatures& photo, const Camera& camera, const std::vector<LocalizedOverheadPhoto>& localized,
                                   const NeighbourRegistrationOptions& o) {
  NeighbourMatches out;
  out.seen_in.resize(photo.size());
  const cv::Mat query = FloatDescriptors(photo);
  cv::BFMatcher matcher(cv::NORM_L2);
  const double ratio = o.ratio;
  for (size_t n = 0; n < localized.size(); ++n) {
    const ImageFeatures& f = *localized[n].features;
    NeighbourMatchCount count;
    count.name = localized[n].name;
    if (f.size() >= 2) {
      std::vector<std::vector<cv::DMatch>> knn;
      matcher.knnMatch(query, FloatDescriptors(f), knn, 2);
      // A neighbour keypoint that several of the photo's keypoints match (a repeated window, a facade's texture)
      // is no match for any of them.
      const auto passes = [ratio](const std::vector<cv::DMatch>& m) { return m.size() >= 2 && m[0].distance < ratio * m[1].distance; };
      std::vector<int> claims(f.size(), 0);
      for (const auto& m : knn) {
        if (passes(m)) ++claims[static_cast<size_t>(m[0].trainIdx)];
      }
      std::vector<std::pair<size_t, Eigen::Vector2d>> pair;  // photo keypoint, the neighbour's keypoint
      for (const auto& m : knn) {
        if (!passes(m) || claims[static_cast<size_t>(m[0].trainIdx)] > 1) continue;
        const Eigen::Vector4f& k = f.keypoints[static_cast<size_t>(m[0].trainIdx)];
        pair.emplace_back(static_cast<size_t>(m[0].queryIdx), Eigen::Vector2d(k.x(), k.y()));
      }
      count.matches = static_cast<int>(pair.size());
      // The pair verified, its matches are all kept: the essential matrix of points in a narrow band of the photo
      // is barely determined, and its inliers can leave out the right matches at the band's ends that fix the
      // pose (a test's band: 4 of 118 dropped took the position sigma from 0.14 to 1.7 m). Its wrong matches are
      // PnP's outliers, as before.
      bool verified = true;
      if (o.two_view_threshold_px > 0) {
        std::vector<Eigen::Vector2d> xy_photo, xy_neighbour;
        for (const auto& [q, xy] : pair) {
          xy_photo.emplace_back(photo.keypoints[q].x(), photo.keypoints[q].y());
          xy_neighbour.push_back(xy);
        }
        const std::vector<char> keep = TwoViewInliers(camera, xy_photo, localized[n].camera, xy_neighbour, o.two_view_threshold_px);
        count.verified = static_cast<int>(std::count(keep.begin(), keep.end(), 1));
        verified = count.verified >= o.min_two_view_inliers;
      } else {
        count.verified = count.matches;
      }
      if (verified) {
        for (const auto& [q, xy] : pair) out.seen_in[q].push_back({n, xy});
        count.used = count.matches;
      }
    }
    out.counts.push_back(count);
    out.total += count.used;
  }
  return out;
}

// One registration from the matches: triangulated points, and with `cast` the matched keypoints that do not
// triangulate ended on `surfaces`.
NeighbourRegistration Solve(const ImageFeatures& photo, const Camera& camera, const OverheadPrior& prior, const std::vector<LocalizedOverheadPhoto>& localized,
                            const NeighbourRegistrationOptions& o, const OverheadSurfaces& surfaces, const NeighbourMatches& matches, bool cast,
                            std::chrono::steady_clock::time_point t0) {
  NeighbourRegistration out;
  LocalizationResult& r = out.result;
  r.method = "overhead-neighbours";
  r.num_features = static_cast<int>(photo.size());
  const auto finish = [&](const std::string& reason, NeighbourRegistration::RefusedBy by = NeighbourRegistration::RefusedBy::kOther) -> NeighbourRegistration& {
    r.reason = reason;
    out.refused_by = r.localized ? NeighbourRegistration::RefusedBy::kNone : by;
    r.seconds["total"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  };
  out.neighbours = matches.counts;
  r.num_matches = matches.total;
  const std::vector<std::vector<Observation>>& seen_in = matches.seen_in;
  // Points of the scene: each photo keypoint seen in min_views localized photos, triangulated from them.
  std::vector<Eigen::Vector2d> points2d;
  std::vector<Eigen::Vector3d> points3d;
  std::vector<std::vector<size_t>> point_views;
  std::vector<std::vector<Observation>> point_obs;  // parallel to points3d: the localized photos' observations of it
  std::vector<char> point_cast;     // parallel to points3d: on the map's surfaces (1) or triangulated (0)
  std::vector<int> point_surface;   // parallel to points3d: the surface a cast point lies on
  std::vector<char> triangulated(photo.size(), 0);
  const double min_angle = DegToRad(o.min_triangulation_angle_deg);
  for (size_t q = 0; q < photo.size(); ++q) {
    const std::vector<Observation>& obs = seen_in[q];
    if (static_cast<int>(obs.size()) < o.min_views) continue;
    std::vector<TriangulationView> views;
    for (const Observation& ob : obs) views.push_back({&localized[ob.photo].camera, &localized[ob.photo].cam_from_map, ob.xy});
    const auto x = TriangulateViews(views, o.min_views, min_angle, o.max_triangulation_error_px);
    if (!x) continue;
    std::vector<size_t> kept_views;  // the views it fits (TriangulateViews may have dropped the worst)
    std::vector<Observation> kept_obs;
    for (const Observation& ob : obs) {
      const LocalizedOverheadPhoto& p = localized[ob.photo];
      const auto px = ProjectPx(p.camera, p.cam_from_map, *x);
      if (px && (*px - ob.xy).norm() <= o.max_triangulation_error_px) {
        kept_views.push_back(ob.photo);
        kept_obs.push_back(ob);
      }
    }
    points2d.emplace_back(photo.keypoints[q].x(), photo.keypoints[q].y());
    points3d.push_back(*x);
    point_views.push_back(kept_views);
    point_obs.push_back(kept_obs);
    point_cast.push_back(0);
    point_surface.push_back(OverheadSurfaces::kGround);
    triangulated[q] = 1;
  }
  const int num_triangulated = static_cast<int>(points3d.size());
  // The keypoints matched to a localized photo that do not triangulate: that photo's rays ended on the surfaces.
  int num_cast = 0;
  if (cast) {
    for (size_t q = 0; q < photo.size(); ++q) {
      if (triangulated[q] || seen_in[q].empty()) continue;
      const Observation& ob = seen_in[q].front();
      const LocalizedOverheadPhoto& p = localized[ob.photo];
      const auto uv = p.camera.CamFromImg(ob.xy);
      if (!uv) continue;
      const Eigen::Vector3d dir = p.cam_from_map.rotation.conjugate() * Eigen::Vector3d(uv->x(), uv->y(), 1.0);
      const std::vector<OverheadSurfaces::Hit> ends = surfaces.Candidates(p.cam_from_map.InverseTranslation(), dir.normalized());
      for (const OverheadSurfaces::Hit& end : ends) {
        points2d.emplace_back(photo.keypoints[q].x(), photo.keypoints[q].y());
        points3d.push_back(end.x);
        point_views.push_back({ob.photo});
        point_obs.push_back({ob});
        point_cast.push_back(1);
        point_surface.push_back(end.surface);
      }
      num_cast += !ends.empty();
    }
  }
  out.num_points = num_triangulated + num_cast;
  r.scores["triangulated_points"] = num_triangulated;
  if (cast) r.scores["surface_points"] = num_cast;
  if (out.num_points < o.min_inliers) {
    return finish("too few points: " + std::to_string(num_triangulated) + " of the photo's keypoints triangulated from " + std::to_string(o.min_views) +
                  " or more localized photos" + (cast ? ", " + std::to_string(num_cast) + " on the map's surfaces from one" : std::string()) +
                  " (at least " + std::to_string(o.min_inliers) + "; " + std::to_string(r.num_matches) + " matches)");
  }
  // PnP RANSAC on normalized coordinates (the distortion removed), then the Ceres refinement on the inliers.
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> normalized;
  std::vector<size_t> kept;
  for (size_t i = 0; i < points3d.size(); ++i) {
    const auto uv = camera.CamFromImg(points2d[i]);
    if (!uv) continue;
    object.emplace_back(points3d[i].x(), points3d[i].y(), points3d[i].z());
    normalized.emplace_back(uv->x(), uv->y());
    kept.push_back(i);
  }
  const double f_px = camera.MeanFocalLength();
  cv::Mat rvec, tvec;
  std::vector<int> ransac_inliers;
  // The points' mean is subtracted: map coordinates of hundreds of metres would cost the minimal solver precision.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : object) mean += Eigen::Vector3d(p.x, p.y, p.z);
  mean /= static_cast<double>(std::max<size_t>(1, object.size()));
  std::vector<cv::Point3d> centred;
  for (const auto& p : object) centred.emplace_back(p.x - mean.x(), p.y - mean.y(), p.z - mean.z());
  const bool solved = object.size() >= 6 && cv::solvePnPRansac(centred, normalized, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), rvec, tvec, false, cast ? 5000 : 2000,
                                                               o.ransac_threshold_px / f_px, 0.9999, ransac_inliers, cv::SOLVEPNP_EPNP);
  if (!solved || static_cast<int>(ransac_inliers.size()) < o.min_inliers) {
    return finish("too few PnP inliers: " + std::to_string(ransac_inliers.size()) + " of " + std::to_string(object.size()) + " points (at least " +
                  std::to_string(o.min_inliers) + ")");
  }
  cv::Mat rm;
  cv::Rodrigues(rvec, rm);
  Eigen::Matrix3d rot;
  cv::cv2eigen(rm, rot);
  Eigen::Vector3d t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  Rigid3d cam_from_map(Eigen::Quaterniond(rot), t - rot * mean);
  std::vector<Eigen::Vector2d> in2d;
  std::vector<Eigen::Vector3d> in3d;
  for (const int i : ransac_inliers) {
    in2d.push_back(points2d[kept[static_cast<size_t>(i)]]);
    in3d.push_back(points3d[kept[static_cast<size_t>(i)]]);
  }
  Eigen::Matrix<double, 6, 6> cov;
  bool has_cov = false;
  if (!RefinePose(camera, in2d, in3d, 1.0, &cam_from_map, &cov, &has_cov)) return finish("refinement failed");
  r.has_pose = true;
  r.cam_from_map = cam_from_map;
  // Inliers of the refined pose over all points, their RMS and extent.
  double sq = 0;
  int inliers = 0, cast_inliers = 0;
  Eigen::Vector2d lo(1e18, 1e18), hi(-1e18, -1e18);
  std::vector<int> per_photo(localized.size(), 0);
  std::vector<size_t> inlier_points;
  for (size_t i = 0; i < points3d.size(); ++i) {
    const auto px = camera.Project(cam_from_map * points3d[i]);
    if (!px) continue;
    const double e = (*px - points2d[i]).norm();
    if (e > o.ransac_threshold_px) continue;
    ++inliers;
    inlier_points.push_back(i);
    cast_inliers += point_cast[i];
    sq += e * e;
    lo = lo.cwiseMin(points2d[i]);
    hi = hi.cwiseMax(points2d[i]);
    for (const size_t v : point_views[i]) ++per_photo[v];
  }
  r.num_inliers = inliers;
  r.reprojection_rms_px = inliers ? std::sqrt(sq / inliers) : 0;
  for (size_t n = 0; n < localized.size(); ++n) {
    out.neighbours[n].inliers = per_photo[n];
    if (per_photo[n] > 0) r.reference_images.push_back(localized[n].name);
  }
  // The localized photos' own pose errors move and turn the points the photo is registered on, and the surfaces'
  // height errors lift or lower the points cast on them: the photo inherits both, propagated to first order
  // (PoseSensitivities, the sources below). The depth-to-baseline ratio of the triangulated points (the median over
  // the inliers) is reported: the larger it is, the more the neighbours' errors move the structure along the depth.
  {
    std::vector<double> ratios;
    for (const size_t i : inlier_points) {
      if (point_cast[i]) continue;
      double depth = 0, baseline = 0;
      for (const size_t v : point_views[i]) {
        depth += (localized[v].cam_from_map * points3d[i]).z() / static_cast<double>(point_views[i].size());
        for (const size_t w : point_views[i]) {
          baseline = std::max(baseline, (localized[v].cam_from_map.InverseTranslation() - localized[w].cam_from_map.InverseTranslation()).norm());
        }
      }
      if (baseline > 0) ratios.push_back(depth / baseline);
    }
    if (!ratios.empty()) {
      std::nth_element(ratios.begin(), ratios.begin() + static_cast<std::ptrdiff_t>(ratios.size() / 2), ratios.end());
      r.scores["depth_to_baseline"] = ratios[ratios.size() / 2];
    }
  }
  if (has_cov) {
    std::vector<InheritedPoint> used;
    for (const size_t i : inlier_points) used.push_back({points2d[i], points3d[i], point_obs[i], point_cast[i] != 0, point_surface[i]});
    std::vector<Eigen::Matrix<double, 6, 6>> by_photo;
    std::map<int, Eigen::Matrix<double, 6, 1>> by_surface;
    if (PoseSensitivities(camera, cam_from_map, used, localized, surfaces, &by_photo, &by_surface)) {
      // The sources: each localized photo's (itself, or those it was registered on), through its sensitivity; each
      // surface's height; a source shared by several photos (or a photo and a surface) adds up its sensitivities.
      std::map<std::string, PoseErrorSource> sources;
      const auto add = [&sources](const std::string& id, const PoseErrorSource& k, const Eigen::Matrix<double, 6, 6>& g) {
        auto [it, inserted] = sources.try_emplace(id, PoseErrorSource{id, k.covariance, Eigen::Matrix<double, 6, 6>::Zero()});
        it->second.sensitivity += g * k.sensitivity;
      };
      for (size_t n = 0; n < localized.size(); ++n) {
        if (per_photo[n] == 0) continue;
        if (localized[n].sources.empty()) {
          add(localized[n].name, {localized[n].name, localized[n].covariance, Eigen::Matrix<double, 6, 6>::Identity()}, by_photo[n]);
        } else {
          // (An unnamed source of a neighbour is its own measurement: it takes the neighbour's name.)
          for (const PoseErrorSource& k : localized[n].sources) add(k.id.empty() ? localized[n].name : k.id, k, by_photo[n]);
        }
      }
      for (const auto& [surface, g] : by_surface) {
        PoseErrorSource k{SurfaceSourceId(surface), Eigen::Matrix<double, 6, 6>::Zero(), Eigen::Matrix<double, 6, 6>::Zero()};
        k.covariance(0, 0) = surfaces.height_sigma_m * surfaces.height_sigma_m;
        k.sensitivity(0, 0) = 1;
        Eigen::Matrix<double, 6, 6> gm = Eigen::Matrix<double, 6, 6>::Zero();
        gm.col(0) = g;
        add(k.id, k, gm);
      }
      out.sources.push_back({"", cov, Eigen::Matrix<double, 6, 6>::Identity()});  // its own measurement
      for (auto& [id, k] : sources) out.sources.push_back(k);
      const Eigen::Matrix<double, 6, 6> inherited = SumOfSources(out.sources) - cov;
      r.scores["inherited_position_sigma_m"] = std::sqrt(std::max(0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(inherited.block<3, 3>(3, 3)).eigenvalues().maxCoeff()));
      cov = SumOfSources(out.sources);
    } else {
      has_cov = false;
    }
  }
  r.covariance = cov;
  r.has_covariance = has_cov;
  r.scores["pnp_inliers"] = inliers;
  if (cast) r.scores["surface_inliers"] = cast_inliers;
  const double area_share = inliers ? std::max(0.0, (hi - lo).x()) * std::max(0.0, (hi - lo).y()) / (static_cast<double>(camera.width) * camera.height) : 0;
  r.scores["inlier_area_share"] = area_share;
  if (inliers < o.min_inliers) return finish("too few inliers after the refinement: " + std::to_string(inliers) + " (at least " + std::to_string(o.min_inliers) + ")");
  if (area_share < o.min_inlier_area_share) {
    return finish("inliers in a corner of the photo: their extent covers " + Fmt(100 * area_share, 0) + " % of it (at least " + Fmt(100 * o.min_inlier_area_share, 0) + " %)");
  }
  if (r.reprojection_rms_px > o.max_rms_px) return finish("reprojection RMS " + Fmt(r.reprojection_rms_px) + " px is too high (at most " + Fmt(o.max_rms_px) + ")");
  // The sensors gate the pose as they gate the shape matcher's (chi-square of the centre against altitude and GPS).
  const Eigen::Vector3d c = cam_from_map.InverseTranslation();
  double chi2 = 0;
  int dof = 0;
  std::string prior_text;
  // (The innovations' variances: the sensor's and the registered centre's own, which the neighbours' errors at
  // depth / baseline make decimetres.)
  const Eigen::Matrix3d centre_cov = has_cov ? Eigen::Matrix3d(cov.block<3, 3>(3, 3)) : Eigen::Matrix3d::Zero();
  if (prior.camera_z_m) {
    chi2 += std::pow(c.z() - *prior.camera_z_m, 2) / (prior.camera_z_sigma_m * prior.camera_z_sigma_m + centre_cov(2, 2));
    ++dof;
    prior_text = Fmt(c.z() - *prior.camera_z_m) + " m from the altitude";
  }
  if (prior.position_xy) {
    const Eigen::Vector2d e = c.head<2>() - *prior.position_xy;
    const double d = e.norm();
    const Eigen::Matrix2d s2 = prior.position_sigma_m * prior.position_sigma_m * Eigen::Matrix2d::Identity() + centre_cov.block<2, 2>(0, 0);
    chi2 += e.dot(s2.ldlt().solve(e));
    dof += 2;
    prior_text += (prior_text.empty() ? "" : ", ") + Fmt(d, 1) + " m from the GPS fix";
  }
  r.scores["prior_chi2"] = chi2;
  if (o.prior_gate_probability > 0 && dof > 0) {
    const double gate = ChiSquareQuantile(dof, o.prior_gate_probability);
    if (chi2 > gate) {
      return finish("inconsistent with the sensor priors: the registered camera is " + prior_text + " (chi-square " + Fmt(chi2, 1) + " > " + Fmt(gate, 1) + ", " +
                    std::to_string(dof) + " degrees of freedom)");
    }
  }
  if (prior.map_from_cam_attitude && has_cov) {
    const Eigen::Vector3d up_pose = cam_from_map.rotation * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d up_gimbal = prior.map_from_cam_attitude->transpose() * Eigen::Vector3d::UnitZ();
    const double tilt_deg = RadToDeg(std::acos(std::clamp(up_pose.dot(up_gimbal), -1.0, 1.0)));
    // The pose's tilt sigma: its rotation perturbation about the horizontal map axes, the worse of the two.
    const double pose_tilt_sigma_deg = RadToDeg(std::sqrt(std::max(0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov.block<2, 2>(0, 0)).eigenvalues().maxCoeff())));
    const double limit_deg = o.max_tilt_sigmas * std::hypot(o.gimbal_tilt_sigma_deg, pose_tilt_sigma_deg);
    r.scores["tilt_from_gimbal_deg"] = tilt_deg;
    r.scores["tilt_sigma_deg"] = pose_tilt_sigma_deg;
    if (o.max_tilt_sigmas > 0 && tilt_deg > limit_deg) {
      return finish("inconsistent with the gimbal: the registered pose's gravity is " + Fmt(tilt_deg) + " deg from the gimbal's (at most " + Fmt(limit_deg) + ": " +
                    Fmt(o.max_tilt_sigmas, 1) + " x sqrt(gimbal " + Fmt(o.gimbal_tilt_sigma_deg) + "^2 + pose " + Fmt(pose_tilt_sigma_deg) + "^2))",
                    NeighbourRegistration::RefusedBy::kGimbal);
    }
  }
  if (!has_cov) return finish("degenerate: the pose covariance is rank-deficient");
  // The sensors that passed their gates are fused into the pose, as the shape matcher's adjustment weighs them,
  // first the gimbal's gravity (the rotation about the two horizontal map axes: over a near-planar scene a tilt
  // and a shift of the camera explain the points alike, the gravity tells them apart), then the altitude.
  bool fused = false;
  if (o.fuse_priors && prior.map_from_cam_attitude) {
    // The pose's gravity R exp([w]x) e_z against the gimbal's, in map axes to first order r = w x e_z = (w_y, -w_x, 0).
    const Eigen::Vector3d r_map = cam_from_map.rotation.conjugate() * (prior.map_from_cam_attitude->transpose() * Eigen::Vector3d::UnitZ()) - Eigen::Vector3d::UnitZ();
    const double sigma = DegToRad(o.gimbal_tilt_sigma_deg);
    SensorRow hx{Eigen::Matrix<double, 1, 6>::Zero(), r_map.x(), sigma}, hy{Eigen::Matrix<double, 1, 6>::Zero(), r_map.y(), sigma};
    hx.h(1) = 1;   // r_x = w_y
    hy.h(0) = -1;  // r_y = -w_x
    FuseSensors({hx, hy}, &cam_from_map, &cov, &out.sources);
    fused = true;
  }
  r.cam_from_map = cam_from_map;
  r.covariance = cov;
  // The registration (with the gravity) must stand on its own before the altitude refines it (a short baseline at
  // 10 times its depth left 1.5 m errors that the altitude's fusion would have hidden under a 0.24 m sigma).
  if (r.MaxPositionSigmaM() > o.max_position_sigma_m) {
    return finish("poorly constrained: position sigma " + Fmt(r.MaxPositionSigmaM()) + " m (at most " + Fmt(o.max_position_sigma_m) + ")",
                  NeighbourRegistration::RefusedBy::kPositionSigma);
  }
  // The altitude: the triangulated structure leaves the height at depth / baseline times the neighbours' errors;
  // the barometer knows it to a few decimetres.
  if (o.fuse_priors && prior.camera_z_m) {
    SensorRow hz{Eigen::Matrix<double, 1, 6>::Zero(), *prior.camera_z_m - cam_from_map.InverseTranslation().z(), prior.camera_z_sigma_m};
    hz.h(5) = 1;
    r.scores["fused_altitude_shift_m"] = FuseSensors({hz}, &cam_from_map, &cov, &out.sources)(5);
    fused = true;
  }
  r.cam_from_map = cam_from_map;
  r.covariance = cov;
  if (fused) {
    // The RMS at the fused pose (the inliers as counted above).
    double fused_sq = 0;
    int n = 0;
    for (size_t i = 0; i < points3d.size(); ++i) {
      const auto px = camera.Project(cam_from_map * points3d[i]);
      if (!px) continue;
      const double e = (*px - points2d[i]).norm();
      if (e > o.ransac_threshold_px) continue;
      fused_sq += e * e;
      ++n;
    }
    if (n > 0) r.reprojection_rms_px = std::sqrt(fused_sq / n);
  }
  r.localized = true;
  r.status = "localized";
  return finish("ok");
}

}  // namespace

// Triangulated points first; the map's surfaces only where those cannot register the photo (too few points, or
// refused by a gate): a pose on one neighbour's rays inherits that neighbour's error whole, where triangulation
// from several averages their errors and refuses their disagreements (on the unseen low scene, seed 42, casting
// beside 905 triangulated points took a photo from 0.10 to 0.50 m, after its main neighbour's 0.66 m).
NeighbourRegistration RegisterFromLocalizedNeighbours(const ImageFeatures& photo, const Camera& camera, const OverheadPrior& prior,
                                                      const std::vector<LocalizedOverheadPhoto>& localized,
                                                      const NeighbourRegistrationOptions& o, const OverheadSurfaces& surfaces) {
  o.Check();
  const auto t0 = std::chrono::steady_clock::now();
  const bool cast = !surfaces.empty();
  const auto refused = [&](const std::string& reason) {
    NeighbourRegistration out;
    out.result.method = "overhead-neighbours";
    out.result.num_features = static_cast<int>(photo.size());
    out.result.reason = reason;
    out.refused_by = NeighbourRegistration::RefusedBy::kOther;
    return out;
  };
  if (static_cast<int>(localized.size()) < (cast ? 1 : o.min_views)) {
    return refused("too few localized neighbours: " + std::to_string(localized.size()) + " (at least " + std::to_string(cast ? 1 : o.min_views) + ")");
  }
  if (photo.size() < static_cast<size_t>(o.min_inliers)) return refused("too few features: " + std::to_string(photo.size()));
  const NeighbourMatches matches = MatchToNeighbours(photo, camera, localized, o);
  std::optional<NeighbourRegistration> triangulated;
  if (static_cast<int>(localized.size()) >= o.min_views) {
    triangulated = Solve(photo, camera, prior, localized, o, surfaces, matches, false, t0);
    if (triangulated->result.localized || !cast) return *triangulated;
  }
  NeighbourRegistration on_surfaces = Solve(photo, camera, prior, localized, o, surfaces, matches, true, t0);
  if (triangulated) {
    on_surfaces.result.scores["triangulated_alone_refused"] = 1;
    if (!on_surfaces.result.localized) on_surfaces.result.reason += " (triangulated points alone: " + triangulated->result.reason + ")";
  }
  return on_surfaces;
}

}  // namespace geoloc
