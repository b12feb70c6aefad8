#pragma once
// A ray-casting renderer for synthetic images with exact geometry: one ray through the centre of every pixel
// (COLMAP pixel convention), procedural textures (bricks and windows on walls, per-roof colours, ground noise),
// Lambertian sun light with optional cast shadows, then sensor noise and blur.
#include <opencv2/core.hpp>

#include "formats/camera/camera_models.h"
#include "formats/geometry/mesh_raycaster.h"
#include "formats/geometry/rigid3.h"
#include "tools/synth/scene.h"

namespace geoloc::synth {

struct RenderOptions {
  bool shadows = true;                                       // cast shadow rays towards the sun
  Eigen::Vector3d sun_direction = Eigen::Vector3d(0.45, 0.3, 0.84);  // towards the sun, map frame (normalized)
  double ambient = 0.45;                                     // share of light without sun
  double noise_sigma = 2.0;                                  // grey levels (0-255) of Gaussian sensor noise
  double blur_sigma_px = 0.0;                                // Gaussian blur, pixels (0 = none)
  int threads = 1;                                           // rows are rendered in parallel; output identical
  bool Check() const;
};

// Renders a BGR 8-bit image of the scene seen by `camera` at `cam_from_world`.
cv::Mat RenderImage(const MeshRaycaster& raycaster, const SceneGeometry& scene, const Camera& camera,
                    const Rigid3d& cam_from_world, const RenderOptions& options, std::uint64_t noise_seed);

// Renders what each pixel centre sees as a label (CV_32S): -1 sky, 0 ground, 1000000 + wall id, 2000000 + roof id.
// The exact geometry behind RenderImage, for tests and for ground-truth masks.
cv::Mat RenderLabels(const MeshRaycaster& raycaster, const SceneGeometry& scene, const Camera& camera,
                     const Rigid3d& cam_from_world);
inline constexpr int kWallLabelBase = 1000000;
inline constexpr int kRoofLabelBase = 2000000;

}  // namespace geoloc::synth
