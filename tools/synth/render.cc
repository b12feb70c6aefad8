#include "tools/synth/render.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "formats/core/error.h"
#include "tools/synth/rng.h"

namespace geoloc::synth {
namespace {

constexpr std::uint64_t kTextureSeed = 0x5eed5eedULL;

// Smooth value noise in [0, 1) at `scale` metres.
double ValueNoise(double x, double y, double scale, std::uint64_t seed) {
  const double fx = x / scale, fy = y / scale;
  const double ix = std::floor(fx), iy = std::floor(fy);
  const double tx = fx - ix, ty = fy - iy;
  const double sx = tx * tx * (3 - 2 * tx), sy = ty * ty * (3 - 2 * ty);
  const auto X = static_cast<std::int64_t>(ix), Y = static_cast<std::int64_t>(iy);
  const double a = Hash01(X, Y, 0, seed), b = Hash01(X + 1, Y, 0, seed);
  const double c = Hash01(X, Y + 1, 0, seed), d = Hash01(X + 1, Y + 1, 0, seed);
  return (a * (1 - sx) + b * sx) * (1 - sy) + (c * (1 - sx) + d * sx) * sy;
}

// Blends a detail value towards its mean when the pixel footprint exceeds the detail's size (cheap anti-aliasing).
double Fade(double value, double mean, double footprint_m, double detail_m) {
  const double w = std::clamp(2.0 - 2.0 * footprint_m / detail_m, 0.0, 1.0);
  return mean + w * (value - mean);
}

Eigen::Vector3d GroundAlbedo(const Eigen::Vector3d& p, double footprint) {
  const double patch = ValueNoise(p.x(), p.y(), 9.0, kTextureSeed + 1);
  const Eigen::Vector3d grass(60, 125, 85), pavement(135, 138, 140);  // BGR
  const double m = std::clamp((patch - 0.35) * 3.0, 0.0, 1.0);
  Eigen::Vector3d base = (1 - m) * grass + m * pavement;
  const double fine = Fade(ValueNoise(p.x(), p.y(), 0.35, kTextureSeed + 2), 0.5, footprint, 0.35);
  return base * (0.8 + 0.4 * fine);
}

Eigen::Vector3d RoofAlbedo(int roof, const Eigen::Vector3d& p, double footprint) {
  static const Eigen::Vector3d kPalette[] = {{175, 175, 170}, {70, 85, 165}, {75, 75, 80}, {205, 205, 200},
                                             {110, 145, 115}, {120, 150, 190}, {95, 105, 120}};
  const int k = static_cast<int>(Hash01(roof, 7, 3, kTextureSeed) * 7) % 7;
  const double fine = Fade(ValueNoise(p.x(), p.y(), 0.25, kTextureSeed + 3 + static_cast<std::uint64_t>(roof)), 0.5, footprint, 0.25);
  return kPalette[k] * (0.9 + 0.2 * fine);
}

Eigen::Vector3d WallAlbedo(const WallTruth& w, const Eigen::Vector3d& p, double footprint) {
  const Eigen::Vector2d dir = (w.b - w.a).normalized();
  const double u = (p.head<2>() - w.a).dot(dir);
  const double v = p.z() - std::min(w.z_bottom_a, w.z_bottom_b);
  static const Eigen::Vector3d kBrick[] = {{60, 80, 150}, {110, 160, 190}, {175, 185, 190}, {85, 100, 120}};
  const Eigen::Vector3d base = kBrick[static_cast<int>(Hash01(w.id, 1, 9, kTextureSeed) * 4) % 4];
  // Windows: a grid of 2.6 m bays and 3.3 m floors.
  const double bay = 2.6, floor_h = 3.3;
  const double bu = u - bay * std::floor(u / bay), fv = v - floor_h * std::floor(v / floor_h);
  const auto bay_i = static_cast<std::int64_t>(std::floor(u / bay));
  const auto floor_i = static_cast<std::int64_t>(std::floor(v / floor_h));
  if (v > 0.5 && bu > 0.6 && bu < 1.9 && fv > 0.9 && fv < 2.4) {
    const double g = 45 + 50 * Hash01(bay_i, floor_i, w.id, kTextureSeed + 5);
    const double frame = (bu < 0.68 || bu > 1.82 || fv < 0.98 || fv > 2.32 || std::abs(bu - 1.25) < 0.04) ? 1.0 : 0.0;
    Eigen::Vector3d glass(g + 25, g + 10, g);
    const Eigen::Vector3d white(215, 215, 215);
    // Real windows differ: blinds pulled down to different heights, curtains of different widths and colours.
    // Without this every bay looks the same, which no real facade does (and which aliases feature matching).
    const double blind = Hash01(bay_i, floor_i, w.id, kTextureSeed + 7);
    if (blind > 0.35 && fv > 2.32 - (blind - 0.35) * 2.0) {
      const double slat = Fade(std::fmod(fv, 0.06) < 0.012 ? 1.0 : 0.0, 0.2, footprint, 0.06);
      glass = Eigen::Vector3d(200, 205, 205) * (1 - 0.3 * slat);
    }
    static const Eigen::Vector3d kCurtain[] = {{60, 60, 150}, {150, 170, 190}, {90, 140, 90}, {170, 120, 80}};
    const double curtain = Hash01(bay_i, floor_i, w.id, kTextureSeed + 8);
    if (curtain > 0.5 && (bu < 0.68 + 0.6 * (curtain - 0.5) || bu > 1.82 - 0.4 * (curtain - 0.5))) {
      glass = kCurtain[static_cast<int>(curtain * 97) % 4];
    }
    return Fade(frame, 0.15, footprint, 0.08) * white + (1 - Fade(frame, 0.15, footprint, 0.08)) * glass;
  }
  // Bricks: 0.24 x 0.075 m in running bond, 1 cm mortar.
  const double bw = 0.24, bh = 0.075;
  const auto row = static_cast<std::int64_t>(std::floor(v / bh));
  const double uu = u + (row % 2 ? 0.5 * bw : 0.0);
  const auto col = static_cast<std::int64_t>(std::floor(uu / bw));
  const double du = uu - bw * std::floor(uu / bw), dv = v - bh * std::floor(v / bh);
  const double mortar = (du < 0.01 || dv < 0.01) ? 1.0 : 0.0;
  const double var = Hash01(col, row, w.id, kTextureSeed + 6);
  // Weathering: large stains that differ along the facade.
  const double stain = ValueNoise(u, v, 1.3, kTextureSeed + 9 + static_cast<std::uint64_t>(w.id));
  const Eigen::Vector3d brick = base * (0.8 + 0.4 * var) * (0.8 + 0.4 * stain);
  const Eigen::Vector3d mortar_c(180, 185, 190);
  const double m = Fade(mortar, 0.12, footprint, 0.02);
  const Eigen::Vector3d detail = m * mortar_c + (1 - m) * brick;
  const Eigen::Vector3d mean = 0.12 * mortar_c + 0.88 * base;
  const double fade = std::clamp(2.0 - 2.0 * footprint / bh, 0.0, 1.0);
  return mean + fade * (detail - mean);
}

}  // namespace

bool RenderOptions::Check() const {
  if (!(sun_direction.norm() > 0.1) || sun_direction.z() <= 0) throw InputError("render options", "sun_direction", "", "expected a direction above the horizon");
  if (!(ambient >= 0 && ambient <= 1)) throw InputError("render options", "ambient", FormatValue(ambient), "expected 0-1");
  if (!(noise_sigma >= 0 && noise_sigma < 50)) throw InputError("render options", "noise_sigma", FormatValue(noise_sigma), "expected 0-50 grey levels");
  if (!(blur_sigma_px >= 0 && blur_sigma_px < 20)) throw InputError("render options", "blur_sigma_px", FormatValue(blur_sigma_px), "expected 0-20 px");
  if (threads < 1) throw InputError("render options", "threads", std::to_string(threads), "expected >= 1");
  return true;
}

cv::Mat RenderImage(const MeshRaycaster& rc, const SceneGeometry& scene, const Camera& camera,
                    const Rigid3d& cam_from_world, const RenderOptions& o, std::uint64_t noise_seed) {
  o.Check();
  camera.Check("render camera");
  cv::Mat image(camera.height, camera.width, CV_8UC3);
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const Eigen::Vector3d centre = world_from_cam.translation;
  const Eigen::Matrix3d r_world_from_cam = world_from_cam.rotation.toRotationMatrix();
  const Eigen::Vector3d sun = o.sun_direction.normalized();
  const double pixel_angle = 1.0 / camera.MeanFocalLength();  // radians per pixel near the centre
  const Eigen::Vector3d sky(235, 205, 175);

  auto render_rows = [&](int r0, int r1) {
    for (int r = r0; r < r1; ++r) {
      auto* row = image.ptr<cv::Vec3b>(r);
      for (int c = 0; c < camera.width; ++c) {
        Eigen::Vector3d colour = sky;
        const std::optional<Eigen::Vector3d> ray = camera.RayFromImg(Eigen::Vector2d(c + 0.5, r + 0.5));
        if (ray) {
          const Eigen::Vector3d dir = (r_world_from_cam * *ray).normalized();
          const std::optional<RayHit> hit = rc.Intersect(centre, dir);
          if (hit) {
            const SurfaceKind kind = scene.triangle_kind[hit->triangle];
            const int surface = scene.triangle_surface[hit->triangle];
            const double cos_view = std::max(0.05, std::abs(hit->normal.dot(dir)));
            const double footprint = hit->distance_m * pixel_angle / cos_view;
            Eigen::Vector3d albedo;
            if (kind == SurfaceKind::kGround) {
              albedo = GroundAlbedo(hit->point, footprint);
            } else if (kind == SurfaceKind::kRoof) {
              albedo = RoofAlbedo(surface, hit->point, footprint);
            } else {
              albedo = WallAlbedo(scene.walls[static_cast<size_t>(surface)], hit->point, footprint);
            }
            double light = o.ambient;
            const double lambert = hit->normal.dot(sun);
            if (lambert > 0 && !(o.shadows && rc.Occluded(hit->point + 1e-4 * hit->normal, sun, 1e4))) {
              light += (1.0 - o.ambient) * lambert;
            }
            colour = albedo * light;
          }
        }
        row[c] = cv::Vec3b(cv::saturate_cast<uchar>(colour[0]), cv::saturate_cast<uchar>(colour[1]),
                           cv::saturate_cast<uchar>(colour[2]));
      }
    }
  };
  if (o.threads == 1) {
    render_rows(0, camera.height);
  } else {
    std::vector<std::thread> pool;
    const int n = o.threads;
    for (int t = 0; t < n; ++t) {
      pool.emplace_back([&, t] {
        for (int r = t; r < camera.height; r += n) render_rows(r, r + 1);
      });
    }
    for (std::thread& th : pool) th.join();
  }
  if (o.blur_sigma_px > 0) cv::GaussianBlur(image, image, cv::Size(0, 0), o.blur_sigma_px);
  if (o.noise_sigma > 0) {
    cv::Mat noise(image.size(), CV_16SC3);
    cv::RNG rng(noise_seed);
    rng.fill(noise, cv::RNG::NORMAL, 0, o.noise_sigma);
    cv::Mat tmp;
    image.convertTo(tmp, CV_16SC3);
    tmp += noise;
    tmp.convertTo(image, CV_8UC3);
  }
  return image;
}

cv::Mat RenderLabels(const MeshRaycaster& rc, const SceneGeometry& scene, const Camera& camera,
                     const Rigid3d& cam_from_world) {
  camera.Check("render camera");
  cv::Mat labels(camera.height, camera.width, CV_32S);
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const Eigen::Matrix3d r = world_from_cam.rotation.toRotationMatrix();
  for (int y = 0; y < camera.height; ++y) {
    int* row = labels.ptr<int>(y);
    for (int x = 0; x < camera.width; ++x) {
      row[x] = -1;
      const std::optional<Eigen::Vector3d> ray = camera.RayFromImg(Eigen::Vector2d(x + 0.5, y + 0.5));
      if (!ray) continue;
      const std::optional<RayHit> hit = rc.Intersect(world_from_cam.translation, (r * *ray).normalized());
      if (!hit) continue;
      const SurfaceKind kind = scene.triangle_kind[hit->triangle];
      const int surface = scene.triangle_surface[hit->triangle];
      row[x] = kind == SurfaceKind::kGround ? 0 : (kind == SurfaceKind::kWall ? kWallLabelBase : kRoofLabelBase) + surface;
    }
  }
  return labels;
}

}  // namespace geoloc::synth
