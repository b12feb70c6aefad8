#include "mapping/image_mapping/posed_images.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <opencv2/core.hpp>
#include <opencv2/flann.hpp>
#include <sstream>

#include "formats/core/parallel.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/progress.h"
#include "formats/core/sha256.h"
#include "formats/geometry/angles.h"

namespace geoloc {

void PosedImagesOptions::Check() const {
  features.Check();
  ErrorCollector errors("posed image options");
  if (!(max_range_m > 0)) errors.Add("max_range_m", FormatValue(max_range_m), "expected > 0 m");
  if (!(max_incidence_deg > 0 && max_incidence_deg < 90)) {
    errors.Add("max_incidence_deg", FormatValue(max_incidence_deg), "expected in (0, 90) degrees");
  }
  if (!(max_plane_rms_m > 0)) errors.Add("max_plane_rms_m", FormatValue(max_plane_rms_m), "expected > 0 m");
  if (verify_checks < 1) errors.Add("verify_checks", std::to_string(verify_checks), "expected >= 1");
  if (!(max_lateral_px > 0)) errors.Add("max_lateral_px", FormatValue(max_lateral_px), "expected > 0 px");
  if (!(probe_offset_px > 0)) errors.Add("probe_offset_px", FormatValue(probe_offset_px), "expected > 0 px");
  if (!(max_probe_depth_error > 0)) errors.Add("max_probe_depth_error", FormatValue(max_probe_depth_error), "expected > 0");
  if (!(min_probe_depth_error_m >= 0)) errors.Add("min_probe_depth_error_m", FormatValue(min_probe_depth_error_m), "expected >= 0 m");
  if (min_views < 1 || min_views > 2) errors.Add("min_views", std::to_string(min_views), "expected 1 or 2");
  if (!(verify_px > 0)) errors.Add("verify_px", FormatValue(verify_px), "expected > 0 px");
  if (!(contradict_px >= verify_px)) errors.Add("contradict_px", FormatValue(contradict_px), "expected >= verify_px");
  if (!(verify_max_distance_m > 0)) errors.Add("verify_max_distance_m", FormatValue(verify_max_distance_m), "expected > 0 m");
  if (verify_neighbours < 1) errors.Add("verify_neighbours", std::to_string(verify_neighbours), "expected >= 1");
  if (threads < 0) errors.Add("threads", std::to_string(threads), "expected >= 0");
  if (triangulate_neighbours < 1) errors.Add("triangulate_neighbours", std::to_string(triangulate_neighbours), "expected >= 1");
  if (triangulate_min_views < 2) errors.Add("triangulate_min_views", std::to_string(triangulate_min_views), "expected >= 2");
  if (!(triangulate_min_angle_deg > 0 && triangulate_min_angle_deg < 90)) errors.Add("triangulate_min_angle_deg", FormatValue(triangulate_min_angle_deg), "expected in (0, 90) degrees");
  if (!(triangulate_max_px > 0)) errors.Add("triangulate_max_px", FormatValue(triangulate_max_px), "expected > 0 px");
  errors.ThrowIfAny();
}

std::string PosedImagesSummary::BriefReport() const {
  std::ostringstream s;
  const auto pct = [&](size_t n) { return keypoints ? 100.0 * static_cast<double>(n) / static_cast<double>(keypoints) : 0.0; };
  s.setf(std::ios::fixed);
  s.precision(1);
  s << images << " images, " << keypoints << " keypoints, " << with_point << " with a 3D point (" << pct(with_point)
    << " %); dropped: no hit " << dropped_no_hit << " (" << pct(dropped_no_hit) << " %), grazing " << dropped_grazing
    << " (" << pct(dropped_grazing) << " %), not flat " << dropped_not_flat << " (" << pct(dropped_not_flat)
    << " %), depth discontinuity " << dropped_discontinuity << " (" << pct(dropped_discontinuity) << " %), space in front unobserved by the scanners "
    << dropped_unobserved << " (" << pct(dropped_unobserved) << " %), contradicted by another view "
    << dropped_contradicted << " (" << pct(dropped_contradicted) << " %), unverified " << dropped_unverified << " (" << pct(dropped_unverified)
    << " %); " << verified << " confirmed by another view; " << triangulated << " triangulated from other prior images (with no laser point); "
    << seconds_total << " s (SIFT " << seconds_features << " s and ray casting " << seconds_raycast << " s summed over the threads, multi-view check "
    << seconds_verify << " s)";
  return s.str();
}

namespace {

enum class KeypointOutcome { kPoint, kNoHit, kGrazing, kNotFlat, kDiscontinuity, kUnobserved };

struct Caster {
  const PointRaycaster& cloud;
  const PosedImagesOptions& o;
  const double cos_max_incidence;
  const ScannerFreeSpace* free_space;

  // The first disc along the ray whose cloud point lies within max_lateral_px of it. Discs are larger than a pixel
  // far from the scanner: a ray that only grazes the rim of a foreground disc (its point several pixels away) would
  // take that disc's depth; it goes on behind it instead (a few times at most), and the probe rays, the free-space
  // test and the other views then judge the surface it meets.
  std::optional<PointRayHit> CloseHit(const Camera& camera, const Eigen::Vector3d& centre, const Eigen::Vector3d& dir) const {
    double start = 1e-3;
    for (int step = 0; step < o.max_rim_skips + 1; ++step) {
      auto hit = cloud.IntersectDisc(centre, dir, o.max_range_m, start);
      if (!hit) return std::nullopt;
      if (hit->lateral_m <= o.max_lateral_px * hit->distance_m / camera.MeanFocalLength()) {
        cloud.Refine(centre, dir, o.max_range_m, start, &*hit);
        return hit;
      }
      start = hit->distance_m + 0.01;
    }
    return std::nullopt;
  }

  KeypointOutcome Cast(const Camera& camera, const Rigid3d& map_from_cam, const Eigen::Vector2d& xy, double scale_px,
                       Eigen::Vector3d* point) const {
    const auto ray_cam = camera.RayFromImg(xy);
    if (!ray_cam) return KeypointOutcome::kNoHit;
    const Eigen::Vector3d centre = map_from_cam.translation;
    const Eigen::Vector3d dir = (map_from_cam.rotation * *ray_cam).normalized();
    const auto hit = CloseHit(camera, centre, dir);
    if (!hit) return KeypointOutcome::kNoHit;
    const double tolerance = std::max(o.min_probe_depth_error_m, o.max_probe_depth_error * hit->distance_m);
    // A surface that is no plane (vegetation) keeps the median depth of the laser points along the ray when they
    // agree within the probe tolerance; the probes then expect that same depth.
    const bool planar = hit->refined && hit->plane_rms_m <= o.max_plane_rms_m;
    const bool rough_ok = !planar && o.accept_rough_surfaces && hit->depth_support >= 3 && hit->depth_mad_m <= 0.5 * tolerance;
    if (!planar && !rough_ok) return KeypointOutcome::kNotFlat;
    if (planar && std::abs(hit->normal.dot(dir)) < cos_max_incidence) return KeypointOutcome::kGrazing;
    const Eigen::Vector3d hit_point = planar ? hit->point : centre + hit->depth_median_m * dir;
    const Eigen::Vector3d normal = planar ? hit->normal : Eigen::Vector3d(-dir);
    // Probe rays: each must meet the same local surface where it predicts.
    // The probes cover the keypoint's own support region (its SIFT scale), where the descriptor was computed.
    const double offset = std::max(o.probe_offset_px, o.probe_scale * scale_px);
    static const double kOffsets[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {0.7071, 0.7071}, {-0.7071, 0.7071}, {0.7071, -0.7071}, {-0.7071, -0.7071}};
    int background_probes = 0;
    for (const auto& off : kOffsets) {
      const auto probe_cam = camera.RayFromImg(xy + offset * Eigen::Vector2d(off[0], off[1]));
      if (!probe_cam) return KeypointOutcome::kDiscontinuity;
      const Eigen::Vector3d pdir = (map_from_cam.rotation * *probe_cam).normalized();
      const double denom = normal.dot(pdir);
      if (std::abs(denom) < 1e-9) return KeypointOutcome::kDiscontinuity;
      const double expected = normal.dot(hit_point - centre) / denom;
      const auto probe = CloseHit(camera, centre, pdir);
      if (probe && std::abs(probe->distance_m - expected) <= tolerance) continue;
      // A probe that meets a surface behind the local plane (or nothing) looks past an occluding edge of the
      // surface the keypoint is on; one that meets a surface in front of it means the keypoint may be background.
      const bool behind = !probe ? o.no_hit_probe_is_background : probe->distance_m > expected + tolerance;
      if (!behind || ++background_probes > o.max_background_probes) return KeypointOutcome::kDiscontinuity;
    }
    if (free_space && !free_space->RayFreeUpTo(centre, dir, (hit_point - centre).norm())) return KeypointOutcome::kUnobserved;
    *point = hit_point;
    return KeypointOutcome::kPoint;
  }
};

// Multi-view check of the ray-cast points: a keypoint matched (SIFT ratio test, mutual) in a nearby prior image
// must reproject there within verify_px. A ray that passes through a hole of the cloud (a facade the scanner
// never saw) meets the surface behind it: that point is on a real surface, but not the one the image shows, and
// only another view can tell.
void VerifyAcrossImages(const std::vector<PriorImage>& images, const PosedImagesOptions& o,
                        std::vector<ImageKeypoints>* keypoints, PosedImagesSummary* sum) {
  const size_t n = images.size();
  std::vector<cv::Mat> desc(n);
  std::vector<std::unique_ptr<cv::flann::Index>> index(n);
  ParallelFor(n, o.threads, 1, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      const ImageKeypoints& k = (*keypoints)[i];
      cv::Mat(static_cast<int>(k.keypoints.size()), 128, CV_8U, const_cast<std::uint8_t*>(k.descriptors.data())).convertTo(desc[i], CV_32F);
      // OpenCV's FLANN draws its random kd-tree splits from this thread's cv::theRNG(): seeded per image, so the
      // trees (and the map) do not depend on which thread built which image's index, nor on what it built before.
      cv::setRNGSeed(static_cast<int>(0x5eed + i));
      if (!desc[i].empty()) index[i] = std::make_unique<cv::flann::Index>(desc[i], cv::flann::KDTreeIndexParams(4), cvflann::FLANN_DIST_L2);
    }
  });
  // Neighbours of each image: the nearest centres with a similar viewing direction.
  std::vector<std::vector<size_t>> neighbours(n);
  for (size_t i = 0; i < n; ++i) {
    std::vector<std::pair<double, size_t>> near;
    const Eigen::Vector3d ci = images[i].cam_from_map.InverseTranslation();
    const Eigen::Vector3d vi = images[i].cam_from_map.rotation.conjugate() * Eigen::Vector3d::UnitZ();
    for (size_t j = 0; j < n; ++j) {
      if (j == i || !index[j]) continue;
      const Eigen::Vector3d cj = images[j].cam_from_map.InverseTranslation();
      const Eigen::Vector3d vj = images[j].cam_from_map.rotation.conjugate() * Eigen::Vector3d::UnitZ();
      const double d = (ci - cj).norm();
      if (d < o.verify_max_distance_m && vi.dot(vj) > std::cos(75.0 * 3.14159265358979323846 / 180.0)) near.emplace_back(d, j);
    }
    std::sort(near.begin(), near.end());
    const int keep = o.triangulate ? std::max(o.verify_neighbours, o.triangulate_neighbours) : o.verify_neighbours;
    for (size_t k = 0; k < near.size() && static_cast<int>(k) < keep; ++k) neighbours[i].push_back(near[k].second);
  }
  // The matches of every neighbouring pair, computed once for both images (each unordered pair once, all
  // keypoints): SIFT ratio test from the first image, then the mutual check from the second. The multi-view check
  // and the triangulation below both read them.
  std::map<std::pair<size_t, size_t>, size_t> pair_at;
  std::vector<std::pair<size_t, size_t>> pairs;
  for (size_t i = 0; i < n; ++i) {
    for (size_t j : neighbours[i]) {
      const auto key = std::make_pair(std::min(i, j), std::max(i, j));
      if (pair_at.emplace(key, pairs.size()).second) pairs.push_back(key);
    }
  }
  std::vector<std::vector<std::pair<int, int>>> pair_matches(pairs.size());  // (keypoint of first, keypoint of second)
  ParallelFor(pairs.size(), o.threads, 1, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) {
      const auto [a, b] = pairs[p];
      if (!index[a] || !index[b]) continue;
      cv::Mat idx, dist;
      index[b]->knnSearch(desc[a], idx, dist, 2, cv::flann::SearchParams(o.verify_checks));
      std::vector<int> passed;
      for (int r = 0; r < desc[a].rows; ++r) {
        const int m = idx.at<int>(r, 0);
        if (m >= 0 && dist.at<float>(r, 0) < 0.64f * dist.at<float>(r, 1)) passed.push_back(r);
      }
      if (passed.empty()) continue;
      cv::Mat back_q(static_cast<int>(passed.size()), 128, CV_32F);
      for (size_t k = 0; k < passed.size(); ++k) desc[b].row(idx.at<int>(passed[k], 0)).copyTo(back_q.row(static_cast<int>(k)));
      cv::Mat back_idx, back_dist;
      index[a]->knnSearch(back_q, back_idx, back_dist, 1, cv::flann::SearchParams(o.verify_checks));
      for (size_t k = 0; k < passed.size(); ++k) {
        if (back_idx.at<int>(static_cast<int>(k), 0) == passed[k]) pair_matches[p].emplace_back(passed[k], idx.at<int>(passed[k], 0));
      }
    }
  });
  // Calls f(keypoint of i, keypoint of j) for each match of image i's keypoints in image j.
  const auto for_each_match = [&](size_t i, size_t j, const auto& f) {
    for (const auto& [first, second] : pair_matches[pair_at.at(std::make_pair(std::min(i, j), std::max(i, j)))]) {
      if (i < j) {
        f(first, second);
      } else {
        f(second, first);
      }
    }
  };
  std::vector<std::vector<std::uint8_t>> verified(n), contradicted(n);
  for (size_t i = 0; i < n; ++i) {
    verified[i].assign((*keypoints)[i].keypoints.size(), 0);
    contradicted[i].assign((*keypoints)[i].keypoints.size(), 0);
  }
  ParallelFor(n, o.threads, 1, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      const ImageKeypoints& ki = (*keypoints)[i];
      for (size_t nb = 0; nb < neighbours[i].size() && static_cast<int>(nb) < o.verify_neighbours; ++nb) {
        const size_t j = neighbours[i][nb];
        const ImageKeypoints& kj = (*keypoints)[j];
        for_each_match(i, j, [&](int k, int m) {
          const Eigen::Vector3d& x = ki.points[static_cast<size_t>(k)];
          if (!x.allFinite()) return;
          const auto xy = images[j].camera.Project(images[j].cam_from_map * x);
          const double e = xy ? (*xy - kj.keypoints[static_cast<size_t>(m)].head<2>().cast<double>()).norm() : 1e9;
          if (e <= o.verify_px) verified[i][static_cast<size_t>(k)] = 1;
          if (e > o.contradict_px) contradicted[i][static_cast<size_t>(k)] = 1;
        });
      }
    }
  });
  const Eigen::Vector3d nan = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  for (size_t i = 0; i < n; ++i) {
    ImageKeypoints& k = (*keypoints)[i];
    for (size_t p = 0; p < k.keypoints.size(); ++p) {
      if (!k.points[p].allFinite()) continue;
      if (verified[i][p]) {
        ++sum->verified;
      } else if (contradicted[i][p] && o.drop_contradicted) {  // never confirmed, contradicted
        k.points[p] = nan;
        --sum->with_point;
        ++sum->dropped_contradicted;
      } else if (o.min_views > 1) {
        k.points[p] = nan;
        --sum->with_point;
        ++sum->dropped_unverified;
      }
    }
  }
  if (!o.triangulate) return;
  // Triangulation of the keypoints left without a point, from their matches in the same neighbours (ratio test,
  // mutual), with the known poses. Computed for all images first, then stored (the matching reads no points).
  std::vector<std::vector<std::pair<size_t, Eigen::Vector3d>>> found(n);
  const double min_angle = o.triangulate_min_angle_deg * kPi / 180.0;
  ParallelFor(n, o.threads, 1, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      const ImageKeypoints& ki = (*keypoints)[i];
      std::vector<int> row_of(ki.keypoints.size(), -1);
      std::vector<int> rows;
      for (size_t k = 0; k < ki.keypoints.size(); ++k) {
        if (ki.points[k].allFinite()) continue;
        row_of[k] = static_cast<int>(rows.size());
        rows.push_back(static_cast<int>(k));
      }
      if (rows.empty()) continue;
      std::vector<std::vector<TriangulationView>> views(rows.size());
      for (size_t r = 0; r < rows.size(); ++r) {
        views[r].push_back({&images[i].camera, &images[i].cam_from_map, ki.keypoints[static_cast<size_t>(rows[r])].head<2>().cast<double>()});
      }
      for (size_t nb = 0; nb < neighbours[i].size() && static_cast<int>(nb) < o.triangulate_neighbours; ++nb) {
        const size_t j = neighbours[i][nb];
        const ImageKeypoints& kj = (*keypoints)[j];
        for_each_match(i, j, [&](int k, int m) {
          const int r = row_of[static_cast<size_t>(k)];
          if (r >= 0) views[static_cast<size_t>(r)].push_back({&images[j].camera, &images[j].cam_from_map, kj.keypoints[static_cast<size_t>(m)].head<2>().cast<double>()});
        });
      }
      for (size_t r = 0; r < rows.size(); ++r) {
        if (static_cast<int>(views[r].size()) < o.triangulate_min_views) continue;
        const auto x = TriangulateViews(views[r], o.triangulate_min_views, min_angle, o.triangulate_max_px);
        if (!x) continue;
        if ((*x - images[i].cam_from_map.InverseTranslation()).norm() > o.max_range_m) continue;
        found[i].emplace_back(static_cast<size_t>(rows[r]), *x);
      }
    }
  });
  for (size_t i = 0; i < n; ++i) {
    for (const auto& [k, x] : found[i]) (*keypoints)[i].points[k] = x;
    sum->triangulated += found[i].size();
    sum->with_point += found[i].size();
  }
}

}  // namespace

PosedImagesSummary AddPosedImages(const std::vector<PosedImage>& images, const PointRaycaster& cloud,
                                  const PosedImagesOptions& options, MapPackage* map,
                                  const ScannerFreeSpace* free_space) {
  options.Check();
  GEOLOC_CHECK(map != nullptr, "map is null");
  const auto t0 = std::chrono::steady_clock::now();
  for (const PosedImage& im : images) im.camera.Check(im.name);
  int next_id = 0;
  for (const PriorImage& p : map->images) next_id = std::max(next_id, p.id + 1);
  for (const PriorImage& p : map->images) {
    for (const PosedImage& im : images) {
      if (p.name == im.name) throw InputError(im.path, "name", im.name, "the map already holds a prior image of that name");
    }
  }

  std::vector<PriorImage> new_images(images.size());
  std::vector<ImageKeypoints> new_keypoints(images.size());
  std::vector<PosedImagesSummary> per_image(images.size());
  const Caster caster{cloud, options, std::cos(options.max_incidence_deg * 3.14159265358979323846 / 180.0), free_space};

  ProgressReporter::Options popt;
  popt.unit = "images";
  ProgressReporter progress("add-images", images.size(), popt);
  // One image per task; the first error stops the others from starting new images and is rethrown.
  ParallelFor(images.size(), options.threads, 1, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      const PosedImage& im = images[i];
      const auto ta = std::chrono::steady_clock::now();
      ImageFeatures f = ExtractFeaturesFromFile(im.path, options.features);
      if (f.width != im.camera.width || f.height != im.camera.height) {
        throw InputError(im.path, "size", std::to_string(f.width) + "x" + std::to_string(f.height),
                         "its camera is " + std::to_string(im.camera.width) + "x" + std::to_string(im.camera.height));
      }
      const auto tb = std::chrono::steady_clock::now();
      PosedImagesSummary& s = per_image[i];
      ImageKeypoints& kp = new_keypoints[i];
      kp.image_id = next_id + static_cast<int>(i);
      kp.keypoints = std::move(f.keypoints);
      kp.descriptors = std::move(f.descriptors);
      kp.points.assign(kp.keypoints.size(), Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
      const Rigid3d map_from_cam = im.cam_from_map.Inverse();
      for (size_t k = 0; k < kp.keypoints.size(); ++k) {
        Eigen::Vector3d p;
        switch (caster.Cast(im.camera, map_from_cam, kp.keypoints[k].head<2>().cast<double>(), kp.keypoints[k][2], &p)) {
          case KeypointOutcome::kPoint: kp.points[k] = p; ++s.with_point; break;
          case KeypointOutcome::kNoHit: ++s.dropped_no_hit; break;
          case KeypointOutcome::kGrazing: ++s.dropped_grazing; break;
          case KeypointOutcome::kNotFlat: ++s.dropped_not_flat; break;
          case KeypointOutcome::kDiscontinuity: ++s.dropped_discontinuity; break;
          case KeypointOutcome::kUnobserved: ++s.dropped_unobserved; break;
        }
      }
      s.keypoints = kp.keypoints.size();
      s.seconds_features = std::chrono::duration<double>(tb - ta).count();
      s.seconds_raycast = std::chrono::duration<double>(std::chrono::steady_clock::now() - tb).count();
      PriorImage& prior = new_images[i];
      prior.id = kp.image_id;
      prior.name = im.name;
      prior.camera = im.camera;
      prior.cam_from_map = im.cam_from_map;
      prior.image_sha256 = FileSha256(im.path);
      progress.Add();
    }
  });
  progress.Finish();

  PosedImagesSummary sum;
  sum.images = images.size();
  for (const PosedImagesSummary& s : per_image) {
    sum.keypoints += s.keypoints;
    sum.with_point += s.with_point;
    sum.dropped_no_hit += s.dropped_no_hit;
    sum.dropped_grazing += s.dropped_grazing;
    sum.dropped_not_flat += s.dropped_not_flat;
    sum.dropped_discontinuity += s.dropped_discontinuity;
    sum.dropped_unobserved += s.dropped_unobserved;
    sum.seconds_features += s.seconds_features;
    sum.seconds_raycast += s.seconds_raycast;
  }
  if (options.min_views > 1 || options.drop_contradicted || options.triangulate) {
    const auto tv = std::chrono::steady_clock::now();
    VerifyAcrossImages(new_images, options, &new_keypoints, &sum);
    sum.seconds_verify = std::chrono::duration<double>(std::chrono::steady_clock::now() - tv).count();
  }
  for (size_t i = 0; i < images.size(); ++i) {
    map->images.push_back(std::move(new_images[i]));
    map->keypoints.push_back(std::move(new_keypoints[i]));
  }
  sum.seconds_total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return sum;
}

}  // namespace geoloc
