#pragma once
// Camera models with COLMAP's names, ids and parameter order (COLMAP src/colmap/sensor/models.h), so that
// cameras.txt/cameras.bin files map one to one:
//   id 0 SIMPLE_PINHOLE  f, cx, cy
//   id 1 PINHOLE         fx, fy, cx, cy
//   id 2 SIMPLE_RADIAL   f, cx, cy, k
//   id 3 RADIAL          f, cx, cy, k1, k2
//   id 4 OPENCV          fx, fy, cx, cy, k1, k2, p1, p2
//   id 6 FULL_OPENCV     fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6
// Focal lengths and principal point in pixels. Pixel convention (COLMAP's): the centre of the top-left pixel is
// (0.5, 0.5), so the image spans [0, width] x [0, height].
// "cam" coordinates are normalized image-plane coordinates (u, v) = (X/Z, Y/Z) of a point in the camera frame
// (x right, y down, z forward). The distortion maps undistorted (u, v) to distorted (ud, vd):
//   r2 = u^2 + v^2,  R = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)
//   ud = u R + 2 p1 u v + p2 (r2 + 2 u^2),  vd = v R + p1 (r2 + 2 v^2) + 2 p2 u v
// with the coefficients a model lacks set to zero (SIMPLE_RADIAL: k1 = k).
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace geoloc {

enum class CameraModelId : int {
  kSimplePinhole = 0,
  kPinhole = 1,
  kSimpleRadial = 2,
  kRadial = 3,
  kOpenCV = 4,
  kFullOpenCV = 6,
};

// "SIMPLE_PINHOLE", ... ; throws InputError naming the known models for an unknown name.
CameraModelId CameraModelFromName(const std::string& name);
// COLMAP numeric id -> model; throws InputError for ids geoloc does not support.
CameraModelId CameraModelFromId(int id);
const char* CameraModelName(CameraModelId id);
int CameraModelNumParams(CameraModelId id);
// Comma-separated parameter names, e.g. "fx, fy, cx, cy, k1, k2, p1, p2".
const char* CameraModelParamsInfo(CameraModelId id);

// Distortion coefficients in the common form above, from a model's parameter vector.
template <typename T>
struct DistortionCoeffs {
  T k1 = T(0), k2 = T(0), k3 = T(0), k4 = T(0), k5 = T(0), k6 = T(0), p1 = T(0), p2 = T(0);
};

// Focal lengths (fx, fy), principal point and distortion of `params` (templated for Ceres' automatic
// differentiation; T = double or ceres::Jet).
template <typename T>
void SplitParams(CameraModelId id, const T* params, T* fx, T* fy, T* cx, T* cy, DistortionCoeffs<T>* d) {
  *fx = *fy = *cx = *cy = T(0);
  switch (id) {
    case CameraModelId::kSimplePinhole:
    case CameraModelId::kSimpleRadial:
    case CameraModelId::kRadial:
      *fx = *fy = params[0];
      *cx = params[1];
      *cy = params[2];
      if (id == CameraModelId::kSimpleRadial) d->k1 = params[3];
      if (id == CameraModelId::kRadial) {
        d->k1 = params[3];
        d->k2 = params[4];
      }
      break;
    case CameraModelId::kPinhole:
    case CameraModelId::kOpenCV:
    case CameraModelId::kFullOpenCV:
      *fx = params[0];
      *fy = params[1];
      *cx = params[2];
      *cy = params[3];
      if (id != CameraModelId::kPinhole) {
        d->k1 = params[4];
        d->k2 = params[5];
        d->p1 = params[6];
        d->p2 = params[7];
      }
      if (id == CameraModelId::kFullOpenCV) {
        d->k3 = params[8];
        d->k4 = params[9];
        d->k5 = params[10];
        d->k6 = params[11];
      }
      break;
  }
}

template <typename T>
void Distort(const DistortionCoeffs<T>& d, T u, T v, T* ud, T* vd) {
  const T r2 = u * u + v * v;
  const T num = T(1) + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  const T den = T(1) + r2 * (d.k4 + r2 * (d.k5 + r2 * d.k6));
  const T radial = num / den;
  *ud = u * radial + T(2) * d.p1 * u * v + d.p2 * (r2 + T(2) * u * u);
  *vd = v * radial + d.p1 * (r2 + T(2) * v * v) + T(2) * d.p2 * u * v;
}

// Pixel coordinates of normalized camera coordinates (u, v).
template <typename T>
void ImgFromCam(CameraModelId id, const T* params, T u, T v, T* x, T* y) {
  T fx, fy, cx, cy;
  DistortionCoeffs<T> d;
  SplitParams(id, params, &fx, &fy, &cx, &cy, &d);
  T ud, vd;
  Distort(d, u, v, &ud, &vd);
  *x = fx * ud + cx;
  *y = fy * vd + cy;
}

// Jacobian d(ud, vd) / d(u, v) of the distortion, analytic (checked against numeric differences in the tests).
Eigen::Matrix2d DistortionJacobian(const DistortionCoeffs<double>& d, double u, double v);

struct Camera {
  CameraModelId model_id = CameraModelId::kPinhole;
  int width = 0;   // pixels
  int height = 0;  // pixels
  std::vector<double> params;

  // A camera with the given focal length (pixels), the principal point at the image centre, no distortion.
  static Camera Create(CameraModelId model_id, double focal_length_px, int width, int height);

  // Throws InputError naming `source` and the offending field unless the camera is usable: known parameter count,
  // finite parameters, positive focal lengths and size, principal point inside the image.
  void Check(const std::string& source = "camera") const;

  double MeanFocalLength() const;
  Eigen::Vector2d PrincipalPoint() const;
  DistortionCoeffs<double> Distortion() const;
  bool HasDistortion() const;

  // Normalized (u, v) -> pixel.
  Eigen::Vector2d ImgFromCam(const Eigen::Vector2d& uv) const;
  // Pixel -> normalized (u, v), inverting the distortion by Newton's method; nullopt when it does not converge
  // (far outside the region where the distortion polynomial is invertible).
  std::optional<Eigen::Vector2d> CamFromImg(const Eigen::Vector2d& xy) const;
  // Point in the camera frame (metres) -> pixel; nullopt for points at or behind the camera (z <= 1e-12).
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& p_in_cam) const;
  // Jacobian of Project w.r.t. the point in the camera frame (2x3), for z > 0.
  Eigen::Matrix<double, 2, 3> ProjectJacobian(const Eigen::Vector3d& p_in_cam) const;
  // Pixel -> unit ray direction in the camera frame.
  std::optional<Eigen::Vector3d> RayFromImg(const Eigen::Vector2d& xy) const;
  // Pixel of this (distorted) camera -> pixel of the same camera without distortion (same fx, fy, cx, cy).
  std::optional<Eigen::Vector2d> UndistortPixel(const Eigen::Vector2d& xy) const;
  // The PINHOLE camera with the same fx, fy, cx, cy and size: the target of UndistortPixel.
  Camera UndistortedPinhole() const;
  // The same camera with its focal length(s) multiplied by `factor` (fx and fy for the models that have both).
  Camera WithFocalScaled(double factor) const;
};

}  // namespace geoloc
