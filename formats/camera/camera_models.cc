#include "formats/camera/camera_models.h"

#include <Eigen/LU>
#include <cmath>
#include <sstream>

#include "formats/core/error.h"

namespace geoloc {
namespace {
struct ModelInfo {
  CameraModelId id;
  const char* name;
  int num_params;
  const char* params_info;
};
constexpr ModelInfo kModels[] = {
    {CameraModelId::kSimplePinhole, "SIMPLE_PINHOLE", 3, "f, cx, cy"},
    {CameraModelId::kPinhole, "PINHOLE", 4, "fx, fy, cx, cy"},
    {CameraModelId::kSimpleRadial, "SIMPLE_RADIAL", 4, "f, cx, cy, k"},
    {CameraModelId::kRadial, "RADIAL", 5, "f, cx, cy, k1, k2"},
    {CameraModelId::kOpenCV, "OPENCV", 8, "fx, fy, cx, cy, k1, k2, p1, p2"},
    {CameraModelId::kFullOpenCV, "FULL_OPENCV", 12, "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6"},
};

const ModelInfo& Info(CameraModelId id) {
  for (const ModelInfo& m : kModels) {
    if (m.id == id) return m;
  }
  GEOLOC_CHECK(false, "unknown CameraModelId " + std::to_string(static_cast<int>(id)));
  return kModels[0];  // unreachable
}

std::string KnownModels() {
  std::string s;
  for (const ModelInfo& m : kModels) s += (s.empty() ? "" : ", ") + std::string(m.name);
  return s;
}
}  // namespace

CameraModelId CameraModelFromName(const std::string& name) {
  for (const ModelInfo& m : kModels) {
    if (name == m.name) return m.id;
  }
  throw InputError("camera", "model", name, "expected one of " + KnownModels());
}

CameraModelId CameraModelFromId(int id) {
  for (const ModelInfo& m : kModels) {
    if (static_cast<int>(m.id) == id) return m.id;
  }
  throw InputError("camera", "model id", std::to_string(id),
                   "expected a COLMAP model id geoloc supports (0-4, 6: " + KnownModels() + ")");
}

const char* CameraModelName(CameraModelId id) { return Info(id).name; }
int CameraModelNumParams(CameraModelId id) { return Info(id).num_params; }
const char* CameraModelParamsInfo(CameraModelId id) { return Info(id).params_info; }

Eigen::Matrix2d DistortionJacobian(const DistortionCoeffs<double>& d, double u, double v) {
  const double r2 = u * u + v * v;
  const double num = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  const double den = 1 + r2 * (d.k4 + r2 * (d.k5 + r2 * d.k6));
  const double dnum = d.k1 + r2 * (2 * d.k2 + 3 * r2 * d.k3);
  const double dden = d.k4 + r2 * (2 * d.k5 + 3 * r2 * d.k6);
  const double radial = num / den;
  const double dradial = (dnum * den - num * dden) / (den * den);  // d radial / d r2
  Eigen::Matrix2d j;
  j(0, 0) = radial + 2 * u * u * dradial + 2 * d.p1 * v + 6 * d.p2 * u;
  j(0, 1) = 2 * u * v * dradial + 2 * d.p1 * u + 2 * d.p2 * v;
  j(1, 0) = 2 * u * v * dradial + 2 * d.p1 * u + 2 * d.p2 * v;
  j(1, 1) = radial + 2 * v * v * dradial + 6 * d.p1 * v + 2 * d.p2 * u;
  return j;
}

Camera Camera::Create(CameraModelId model_id, double focal_length_px, int width, int height) {
  Camera c;
  c.model_id = model_id;
  c.width = width;
  c.height = height;
  c.params.assign(static_cast<size_t>(CameraModelNumParams(model_id)), 0.0);
  const double cx = 0.5 * width, cy = 0.5 * height;
  switch (model_id) {
    case CameraModelId::kSimplePinhole:
    case CameraModelId::kSimpleRadial:
    case CameraModelId::kRadial:
      c.params[0] = focal_length_px;
      c.params[1] = cx;
      c.params[2] = cy;
      break;
    case CameraModelId::kPinhole:
    case CameraModelId::kOpenCV:
    case CameraModelId::kFullOpenCV:
      c.params[0] = c.params[1] = focal_length_px;
      c.params[2] = cx;
      c.params[3] = cy;
      break;
  }
  return c;
}

void Camera::Check(const std::string& source) const {
  ErrorCollector errors(source + " (" + CameraModelName(model_id) + ")");
  const int n = CameraModelNumParams(model_id);
  if (static_cast<int>(params.size()) != n) {
    errors.Add("params", std::to_string(params.size()) + " values",
               "expected " + std::to_string(n) + " (" + CameraModelParamsInfo(model_id) + ")");
    errors.ThrowIfAny();
  }
  if (width <= 0) errors.Add("width", std::to_string(width), "expected a positive number of pixels");
  if (height <= 0) errors.Add("height", std::to_string(height), "expected a positive number of pixels");
  for (size_t i = 0; i < params.size(); ++i) {
    if (!std::isfinite(params[i])) errors.Add("params[" + std::to_string(i) + "]", FormatValue(params[i]), "expected a finite value");
  }
  errors.ThrowIfAny();
  double fx, fy, cx, cy;
  DistortionCoeffs<double> d;
  SplitParams(model_id, params.data(), &fx, &fy, &cx, &cy, &d);
  if (!(fx > 0)) errors.Add("focal length (fx)", FormatValue(fx), "expected > 0 pixels");
  if (!(fy > 0)) errors.Add("focal length (fy)", FormatValue(fy), "expected > 0 pixels");
  if (cx < 0 || cx > width) errors.Add("cx", FormatValue(cx), "expected inside [0, width=" + std::to_string(width) + "] pixels");
  if (cy < 0 || cy > height) errors.Add("cy", FormatValue(cy), "expected inside [0, height=" + std::to_string(height) + "] pixels");
  errors.ThrowIfAny();
}

double Camera::MeanFocalLength() const {
  double fx, fy, cx, cy;
  DistortionCoeffs<double> d;
  SplitParams(model_id, params.data(), &fx, &fy, &cx, &cy, &d);
  return 0.5 * (fx + fy);
}

Eigen::Vector2d Camera::PrincipalPoint() const {
  double fx, fy, cx, cy;
  DistortionCoeffs<double> d;
  SplitParams(model_id, params.data(), &fx, &fy, &cx, &cy, &d);
  return {cx, cy};
}

DistortionCoeffs<double> Camera::Distortion() const {
  double fx, fy, cx, cy;
  DistortionCoeffs<double> d;
  SplitParams(model_id, params.data(), &fx, &fy, &cx, &cy, &d);
  return d;
}

bool Camera::HasDistortion() const {
  const DistortionCoeffs<double> d = Distortion();
  return d.k1 != 0 || d.k2 != 0 || d.k3 != 0 || d.k4 != 0 || d.k5 != 0 || d.k6 != 0 || d.p1 != 0 || d.p2 != 0;
}

Eigen::Vector2d Camera::ImgFromCam(const Eigen::Vector2d& uv) const {
  Eigen::Vector2d xy;
  geoloc::ImgFromCam(model_id, params.data(), uv.x(), uv.y(), &xy.x(), &xy.y());
  return xy;
}

std::optional<Eigen::Vector2d> Camera::CamFromImg(const Eigen::Vector2d& xy) const {
  double fx, fy, cx, cy;
  DistortionCoeffs<double> d;
  SplitParams(model_id, params.data(), &fx, &fy, &cx, &cy, &d);
  const Eigen::Vector2d target((xy.x() - cx) / fx, (xy.y() - cy) / fy);
  if (!HasDistortion()) return target;
  // Newton's method on Distort(uv) = target, starting from the distorted point itself.
  Eigen::Vector2d uv = target;
  for (int iter = 0; iter < 100; ++iter) {
    Eigen::Vector2d f;
    Distort(d, uv.x(), uv.y(), &f.x(), &f.y());
    const Eigen::Vector2d residual = f - target;
    if (residual.squaredNorm() < 1e-26) return uv;
    const Eigen::Matrix2d j = DistortionJacobian(d, uv.x(), uv.y());
    const double det = j.determinant();
    if (!(std::abs(det) > 1e-12)) return std::nullopt;  // distortion not invertible here
    uv -= j.inverse() * residual;
    if (!uv.allFinite()) return std::nullopt;
  }
  Eigen::Vector2d f;
  Distort(d, uv.x(), uv.y(), &f.x(), &f.y());
  if ((f - target).norm() < 1e-10) return uv;
  return std::nullopt;
}

std::optional<Eigen::Vector2d> Camera::Project(const Eigen::Vector3d& p_in_cam) const {
  if (!(p_in_cam.z() > 1e-12)) return std::nullopt;
  return ImgFromCam(Eigen::Vector2d(p_in_cam.x() / p_in_cam.z(), p_in_cam.y() / p_in_cam.z()));
}

Eigen::Matrix<double, 2, 3> Camera::ProjectJacobian(const Eigen::Vector3d& p) const {
  double fx, fy, cx, cy;
  DistortionCoeffs<double> d;
  SplitParams(model_id, params.data(), &fx, &fy, &cx, &cy, &d);
  const double iz = 1.0 / p.z();
  const double u = p.x() * iz, v = p.y() * iz;
  Eigen::Matrix<double, 2, 3> duv_dp;
  duv_dp << iz, 0, -u * iz, 0, iz, -v * iz;
  const Eigen::Matrix2d f = Eigen::Vector2d(fx, fy).asDiagonal();
  return f * DistortionJacobian(d, u, v) * duv_dp;
}

std::optional<Eigen::Vector3d> Camera::RayFromImg(const Eigen::Vector2d& xy) const {
  const std::optional<Eigen::Vector2d> uv = CamFromImg(xy);
  if (!uv) return std::nullopt;
  return Eigen::Vector3d(uv->x(), uv->y(), 1.0).normalized();
}

Camera Camera::UndistortedPinhole() const {
  double fx, fy, cx, cy;
  DistortionCoeffs<double> d;
  SplitParams(model_id, params.data(), &fx, &fy, &cx, &cy, &d);
  Camera c;
  c.model_id = CameraModelId::kPinhole;
  c.width = width;
  c.height = height;
  c.params = {fx, fy, cx, cy};
  return c;
}

std::optional<Eigen::Vector2d> Camera::UndistortPixel(const Eigen::Vector2d& xy) const {
  const std::optional<Eigen::Vector2d> uv = CamFromImg(xy);
  if (!uv) return std::nullopt;
  return UndistortedPinhole().ImgFromCam(*uv);
}

Camera Camera::WithFocalScaled(double factor) const {
  Camera c = *this;
  c.params[0] *= factor;
  if (model_id == CameraModelId::kPinhole || model_id == CameraModelId::kOpenCV || model_id == CameraModelId::kFullOpenCV) {
    c.params[1] *= factor;
  }
  return c;
}

}  // namespace geoloc
