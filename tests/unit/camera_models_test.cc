#include <gtest/gtest.h>

#include <random>

#include "formats/camera/camera_models.h"
#include "formats/core/error.h"

namespace geoloc {
namespace {

// One camera per model with realistic parameters (a 1242x375 KITTI-like and a 4000x3000 drone-like camera).
std::vector<Camera> TestCameras() {
  std::vector<Camera> cams;
  auto make = [&](CameraModelId id, std::vector<double> p) {
    Camera c;
    c.model_id = id;
    c.width = 4000;
    c.height = 3000;
    c.params = std::move(p);
    cams.push_back(c);
  };
  make(CameraModelId::kSimplePinhole, {3000, 2000, 1500});
  make(CameraModelId::kPinhole, {3000, 3010, 2010, 1490});
  make(CameraModelId::kSimpleRadial, {3000, 2000, 1500, -0.05});
  make(CameraModelId::kRadial, {3000, 2000, 1500, -0.08, 0.02});
  make(CameraModelId::kOpenCV, {3000, 3010, 2010, 1490, -0.1, 0.03, 1e-3, -5e-4});
  make(CameraModelId::kFullOpenCV, {3000, 3010, 2010, 1490, -0.1, 0.03, 1e-3, -5e-4, 0.001, 0.01, 0.002, 0.0005});
  return cams;
}

TEST(CameraModelsTest, NamesIdsAndParameterCountsMatchColmap) {
  EXPECT_EQ(CameraModelFromName("SIMPLE_PINHOLE"), CameraModelId::kSimplePinhole);
  EXPECT_EQ(CameraModelFromName("FULL_OPENCV"), CameraModelId::kFullOpenCV);
  EXPECT_EQ(CameraModelFromId(4), CameraModelId::kOpenCV);
  EXPECT_EQ(CameraModelNumParams(CameraModelId::kOpenCV), 8);
  EXPECT_EQ(CameraModelNumParams(CameraModelId::kFullOpenCV), 12);
  EXPECT_STREQ(CameraModelName(CameraModelId::kRadial), "RADIAL");
  EXPECT_STREQ(CameraModelParamsInfo(CameraModelId::kSimpleRadial), "f, cx, cy, k");
  try {
    CameraModelFromName("FISHEYE_42");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("FISHEYE_42"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("OPENCV"), std::string::npos);
  }
  EXPECT_THROW(CameraModelFromId(5), InputError);  // OPENCV_FISHEYE: not supported
}

TEST(CameraModelsTest, ProjectUnprojectRoundTrip) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> ux(50, 3950), uy(50, 2950);
  for (const Camera& cam : TestCameras()) {
    cam.Check();
    for (int i = 0; i < 500; ++i) {
      const Eigen::Vector2d px(ux(rng), uy(rng));
      const auto uv = cam.CamFromImg(px);
      ASSERT_TRUE(uv.has_value()) << CameraModelName(cam.model_id) << " " << px.transpose();
      EXPECT_LT((cam.ImgFromCam(*uv) - px).norm(), 1e-8) << CameraModelName(cam.model_id);
      const auto ray = cam.RayFromImg(px);
      ASSERT_TRUE(ray.has_value());
      const auto back = cam.Project(*ray * 17.0);
      ASSERT_TRUE(back.has_value());
      EXPECT_LT((*back - px).norm(), 1e-8);
    }
  }
}

TEST(CameraModelsTest, PointsBehindTheCameraDoNotProject) {
  const Camera cam = TestCameras()[1];
  EXPECT_FALSE(cam.Project(Eigen::Vector3d(0, 0, -1)).has_value());
  EXPECT_FALSE(cam.Project(Eigen::Vector3d(1, 1, 0)).has_value());
}

TEST(CameraModelsTest, DistortionJacobianMatchesNumericDifferences) {
  for (const Camera& cam : TestCameras()) {
    const DistortionCoeffs<double> d = cam.Distortion();
    for (const Eigen::Vector2d& uv : {Eigen::Vector2d(0.1, -0.2), Eigen::Vector2d(-0.5, 0.4), Eigen::Vector2d(0, 0)}) {
      const Eigen::Matrix2d j = DistortionJacobian(d, uv.x(), uv.y());
      const double h = 1e-6;
      for (int k = 0; k < 2; ++k) {
        Eigen::Vector2d p = uv, m = uv;
        p[k] += h;
        m[k] -= h;
        Eigen::Vector2d fp, fm;
        Distort(d, p.x(), p.y(), &fp.x(), &fp.y());
        Distort(d, m.x(), m.y(), &fm.x(), &fm.y());
        EXPECT_LT((j.col(k) - (fp - fm) / (2 * h)).norm(), 1e-7) << CameraModelName(cam.model_id);
      }
    }
  }
}

TEST(CameraModelsTest, ProjectJacobianMatchesNumericDifferences) {
  for (const Camera& cam : TestCameras()) {
    const Eigen::Vector3d p(0.8, -0.5, 4.0);
    const Eigen::Matrix<double, 2, 3> j = cam.ProjectJacobian(p);
    const double h = 1e-6;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d a = p, b = p;
      a[k] += h;
      b[k] -= h;
      const Eigen::Vector2d numeric = (*cam.Project(a) - *cam.Project(b)) / (2 * h);
      EXPECT_LT((j.col(k) - numeric).norm(), 1e-4 * numeric.norm() + 1e-6) << CameraModelName(cam.model_id);
    }
  }
}

TEST(CameraModelsTest, UndistortPixelMatchesIdealPinhole) {
  const Camera cam = TestCameras()[4];  // OPENCV
  const Camera pinhole = cam.UndistortedPinhole();
  const Eigen::Vector3d p(1.0, 0.7, 3.0);
  const Eigen::Vector2d distorted = *cam.Project(p);
  const Eigen::Vector2d ideal = *pinhole.Project(p);
  EXPECT_GT((distorted - ideal).norm(), 1.0);  // the distortion is real
  EXPECT_LT((*cam.UndistortPixel(distorted) - ideal).norm(), 1e-8);
  // The principal point does not move.
  EXPECT_LT((*cam.UndistortPixel(cam.PrincipalPoint()) - cam.PrincipalPoint()).norm(), 1e-9);
}

TEST(CameraModelsTest, CheckNamesTheBadField) {
  Camera c = Camera::Create(CameraModelId::kPinhole, 1000, 640, 480);
  EXPECT_NO_THROW(c.Check());
  c.params.pop_back();
  EXPECT_THROW(c.Check(), InputError);
  c = Camera::Create(CameraModelId::kPinhole, -5, 640, 480);
  try {
    c.Check("cameras.txt:3");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cameras.txt:3"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("fx"), std::string::npos) << e.what();
  }
  c = Camera::Create(CameraModelId::kPinhole, 1000, 640, 480);
  c.params[2] = NAN;
  EXPECT_THROW(c.Check(), InputError);
  c = Camera::Create(CameraModelId::kPinhole, 1000, 0, 480);
  EXPECT_THROW(c.Check(), InputError);
}

}  // namespace
}  // namespace geoloc
