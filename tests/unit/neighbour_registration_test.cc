// Registration of an overhead photo from localized overlapping photos on a problem with a known answer: scene points
// with unique random descriptors, seen by nadir cameras of known poses; the photo's pose is recovered from the
// points its localized neighbours triangulate, and each refusal names its reason.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <random>
#include <set>

#include "formats/core/error.h"
#include "formats/geometry/angles.h"
#include "localization/overhead/neighbour_registration.h"
#include "localization/overhead/photo_retrieval.h"

namespace geoloc {
namespace {

constexpr int kWidth = 2000, kHeight = 1500;
constexpr double kFocal = 1400;

Rigid3d NadirCamFromMap(const Eigen::Vector3d& centre, double yaw_deg, double tilt_deg = 0) {
  // map_from_cam: x right, y down, z along the view (down), turned by yaw about the vertical, tilted about x.
  const Eigen::Matrix3d nadir = (Eigen::Matrix3d() << 1, 0, 0, 0, -1, 0, 0, 0, -1).finished();
  const Eigen::Matrix3d map_from_cam = Eigen::AngleAxisd(DegToRad(yaw_deg), Eigen::Vector3d::UnitZ()).toRotationMatrix() * nadir *
                                       Eigen::AngleAxisd(DegToRad(tilt_deg), Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Quaterniond q(map_from_cam.transpose());
  return Rigid3d(q, -(q * centre));
}

struct Scene {
  std::vector<Eigen::Vector3d> points;
  std::vector<std::array<std::uint8_t, 128>> descriptors;
};

Scene MakeScene(int n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> xy(-40, 40), roof(0, 1);
  std::uniform_int_distribution<int> byte(0, 255);
  Scene s;
  for (int i = 0; i < n; ++i) {
    const double x = xy(rng), y = xy(rng);
    const double z = (x > 0 && y > 0) ? 18 : (roof(rng) < 0.1 ? 0.5 : 0);  // a roof at 18 m, ground, a little clutter
    s.points.emplace_back(x, y, z);
    std::array<std::uint8_t, 128> d{};
    for (auto& b : d) b = static_cast<std::uint8_t>(byte(rng));
    s.descriptors.push_back(d);
  }
  return s;
}

ImageFeatures Observe(const Scene& s, const Camera& camera, const Rigid3d& cam_from_map, double noise_px, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, noise_px);
  ImageFeatures f;
  f.width = camera.width;
  f.height = camera.height;
  for (size_t i = 0; i < s.points.size(); ++i) {
    const auto px = camera.Project(cam_from_map * s.points[i]);
    if (!px || px->x() < 0 || px->y() < 0 || px->x() >= camera.width || px->y() >= camera.height) continue;
    f.keypoints.emplace_back(static_cast<float>(px->x() + noise(rng)), static_cast<float>(px->y() + noise(rng)), 2.f, 0.f);
    f.descriptors.insert(f.descriptors.end(), s.descriptors[i].begin(), s.descriptors[i].end());
  }
  return f;
}

struct KnownScene {
  Scene scene = MakeScene(3000, 7);
  Camera camera = Camera::Create(CameraModelId::kSimplePinhole, kFocal, kWidth, kHeight);
  std::vector<Rigid3d> poses = {NadirCamFromMap({-8, 0, 60}, 10), NadirCamFromMap({8, 2, 61}, 12), NadirCamFromMap({0, 10, 59}, 8)};
  std::vector<ImageFeatures> features;
  std::vector<LocalizedOverheadPhoto> localized;
  Rigid3d truth = NadirCamFromMap({2, -6, 60.5}, 11, 1.0);
  OverheadPrior prior;
  KnownScene() {
    for (size_t i = 0; i < poses.size(); ++i) features.push_back(Observe(scene, camera, poses[i], 0.3, 100 + static_cast<std::uint32_t>(i)));
    Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
    cov.diagonal() << 1e-6, 1e-6, 1e-6, 0.05 * 0.05, 0.05 * 0.05, 0.05 * 0.05;  // 0.06 deg, 5 cm
    for (size_t i = 0; i < poses.size(); ++i) localized.push_back({"n" + std::to_string(i) + ".jpg", camera, poses[i], cov, &features[i], {}});
    prior.camera_z_m = 60.4;
    prior.camera_z_sigma_m = 0.3;
    prior.position_xy = Eigen::Vector2d(3, -4);
    prior.position_sigma_m = 3;
    prior.map_from_cam_attitude = truth.rotation.conjugate().toRotationMatrix();
    prior.has_yaw = true;
  }
};

TEST(NeighbourRegistration, RecoversTheKnownPose) {
  KnownScene s;
  const ImageFeatures photo = Observe(s.scene, s.camera, s.truth, 0.3, 5);
  const NeighbourRegistration reg = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, s.localized, NeighbourRegistrationOptions());
  ASSERT_TRUE(reg.result.localized) << reg.result.reason;
  EXPECT_EQ(reg.refused_by, NeighbourRegistration::RefusedBy::kNone);
  EXPECT_EQ(reg.result.method, "overhead-neighbours");
  EXPECT_LT((reg.result.CameraCentre() - s.truth.InverseTranslation()).norm(), 0.05);
  EXPECT_LT(RadToDeg(reg.result.cam_from_map.rotation.angularDistance(s.truth.rotation)), 0.05);
  EXPECT_GT(reg.num_points, 500);
  EXPECT_LT(reg.result.reprojection_rms_px, 0.8);
  ASSERT_TRUE(reg.result.has_covariance);
  // The neighbours' own 5 cm are in the reported sigma (weighted by their shares of the inliers).
  EXPECT_GE(reg.result.MaxPositionSigmaM(), 0.05);
  EXPECT_LT(reg.result.MaxPositionSigmaM(), 0.2);
  EXPECT_EQ(reg.neighbours.size(), 3u);
  for (const NeighbourMatchCount& n : reg.neighbours) EXPECT_GT(n.inliers, 100) << n.name;
}

TEST(NeighbourRegistration, TheAltitudeIsFusedIntoThePose) {
  // The localized photos' poses all 0.4 m too high, one error they share (all registered on one pose: one error
  // source, z sigma 0.1 m): the points they triangulate are 0.4 m too high, and so is the photo registered on
  // them; the barometer (at the truth, 5 cm) pulls it back.
  KnownScene s;
  for (LocalizedOverheadPhoto& p : s.localized) {
    const Eigen::Vector3d c = p.cam_from_map.InverseTranslation() + Eigen::Vector3d(0, 0, 0.4);
    p.cam_from_map = Rigid3d(p.cam_from_map.rotation, -(p.cam_from_map.rotation * c));
    p.covariance(5, 5) = 0.1 * 0.1;
    p.sources = {{"root.jpg", p.covariance, Eigen::Matrix<double, 6, 6>::Identity()}};
  }
  const ImageFeatures photo = Observe(s.scene, s.camera, s.truth, 0.3, 5);
  OverheadPrior prior = s.prior;
  prior.camera_z_m = s.truth.InverseTranslation().z();
  prior.camera_z_sigma_m = 0.05;
  NeighbourRegistrationOptions o;
  {
    // Were their errors independent, a shared 0.4 m would be 8 sigmas of their mean: the barometer refuses it.
    std::vector<LocalizedOverheadPhoto> independent = s.localized;
    for (LocalizedOverheadPhoto& p : independent) p.sources.clear();
    const auto reg = RegisterFromLocalizedNeighbours(photo, s.camera, prior, independent, o);
    EXPECT_FALSE(reg.result.localized);
    EXPECT_NE(reg.result.reason.find("inconsistent with the sensor priors"), std::string::npos) << reg.result.reason;
  }
  o.fuse_priors = false;
  const auto unfused = RegisterFromLocalizedNeighbours(photo, s.camera, prior, s.localized, o);
  ASSERT_TRUE(unfused.result.localized) << unfused.result.reason;
  EXPECT_NEAR(unfused.result.CameraCentre().z() - s.truth.InverseTranslation().z(), 0.4, 0.05);
  o.fuse_priors = true;
  const auto fused = RegisterFromLocalizedNeighbours(photo, s.camera, prior, s.localized, o);
  ASSERT_TRUE(fused.result.localized) << fused.result.reason;
  // Weighted by their variances, the barometer's 0.05^2 against the shared source's 0.1^2: 0.4 x 0.2 m remain.
  EXPECT_NEAR(fused.result.CameraCentre().z() - s.truth.InverseTranslation().z(), 0.4 * 0.05 * 0.05 / (0.05 * 0.05 + 0.1 * 0.1), 0.03);
  EXPECT_LT(fused.result.MaxPositionSigmaM(), unfused.result.MaxPositionSigmaM());
}

// The position-sigma gate weighs the registration with the gimbal's gravity fused (a tilt and a shift of a nadir
// camera explain the points alike; the gravity tells them apart), not yet with the altitude.
TEST(NeighbourRegistration, ThePositionGateWeighsTheGravity) {
  // Neighbours known to 1 cm; the photo's keypoints noisy (1.5 px) and in a band across it (5 % of its height): its
  // own measurement decides the sigma, and its tilt about the band and its shift across it are entangled.
  KnownScene s;
  for (LocalizedOverheadPhoto& p : s.localized) p.covariance.diagonal() << Eigen::Vector3d::Constant(1e-9), Eigen::Vector3d::Constant(1e-4);
  ImageFeatures photo;
  {
    const ImageFeatures all = Observe(s.scene, s.camera, s.truth, 1.5, 5);
    photo.width = all.width;
    photo.height = all.height;
    for (size_t i = 0; i < all.size(); ++i) {
      const Eigen::Vector4f& k = all.keypoints[i];
      if (std::abs(k.y() - kHeight / 2.0) > kHeight / 40.0) continue;
      photo.keypoints.push_back(k);
      photo.descriptors.insert(photo.descriptors.end(), all.descriptors.begin() + static_cast<std::ptrdiff_t>(128 * i), all.descriptors.begin() + static_cast<std::ptrdiff_t>(128 * (i + 1)));
    }
  }
  NeighbourRegistrationOptions o;
  o.min_inlier_area_share = 0;  // the band is 5 % of the photo
  o.fuse_priors = false;
  const auto alone = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, s.localized, o);
  ASSERT_TRUE(alone.result.localized) << alone.result.reason;
  o.fuse_priors = true;
  OverheadPrior no_altitude = s.prior;
  no_altitude.camera_z_m.reset();
  const auto with_gravity = RegisterFromLocalizedNeighbours(photo, s.camera, no_altitude, s.localized, o);
  ASSERT_TRUE(with_gravity.result.localized) << with_gravity.result.reason;
  const double sigma_alone = alone.result.MaxPositionSigmaM(), sigma_gravity = with_gravity.result.MaxPositionSigmaM();
  ASSERT_LT(sigma_gravity, 0.9 * sigma_alone);
  // A gate between the two: the registration alone is refused by it, with the gravity it passes (the altitude too).
  o.max_position_sigma_m = 0.5 * (sigma_alone + sigma_gravity);
  o.fuse_priors = false;
  const auto refused = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, s.localized, o);
  EXPECT_FALSE(refused.result.localized);
  EXPECT_EQ(refused.refused_by, NeighbourRegistration::RefusedBy::kPositionSigma) << refused.result.reason;
  o.fuse_priors = true;
  const auto passed = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, s.localized, o);
  EXPECT_TRUE(passed.result.localized) << passed.result.reason;
  EXPECT_LT((passed.result.CameraCentre() - s.truth.InverseTranslation()).norm(), 3 * passed.result.MaxPositionSigmaM());
}

TEST(NeighbourRegistration, RefusalsNameTheirReason) {
  KnownScene s;
  const ImageFeatures photo = Observe(s.scene, s.camera, s.truth, 0.3, 5);
  NeighbourRegistrationOptions o;
  // One localized photo triangulates nothing.
  {
    const auto reg = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, {s.localized[0]}, o);
    EXPECT_FALSE(reg.result.localized);
    EXPECT_NE(reg.result.reason.find("too few localized neighbours"), std::string::npos) << reg.result.reason;
  }
  // A photo of another place: its descriptors match nothing.
  {
    const ImageFeatures other = Observe(MakeScene(3000, 99), s.camera, s.truth, 0.3, 5);
    const auto reg = RegisterFromLocalizedNeighbours(other, s.camera, s.prior, s.localized, o);
    EXPECT_FALSE(reg.result.localized);
    EXPECT_NE(reg.result.reason.find("too few points"), std::string::npos) << reg.result.reason;
  }
  // A GPS fix 20 m off (3 m sigma): the sensors refuse the pose.
  {
    OverheadPrior far = s.prior;
    far.position_xy = Eigen::Vector2d(22, -6);
    const auto reg = RegisterFromLocalizedNeighbours(photo, s.camera, far, s.localized, o);
    EXPECT_FALSE(reg.result.localized);
    EXPECT_TRUE(reg.result.has_pose);
    EXPECT_NE(reg.result.reason.find("inconsistent with the sensor priors"), std::string::npos) << reg.result.reason;
    EXPECT_EQ(reg.refused_by, NeighbourRegistration::RefusedBy::kOther);
  }
  // A gimbal 2 deg off the photo's gravity.
  {
    OverheadPrior tilted = s.prior;
    tilted.map_from_cam_attitude = NadirCamFromMap({0, 0, 0}, 11, 3.0).rotation.conjugate().toRotationMatrix();
    const auto reg = RegisterFromLocalizedNeighbours(photo, s.camera, tilted, s.localized, o);
    EXPECT_FALSE(reg.result.localized);
    EXPECT_NE(reg.result.reason.find("inconsistent with the gimbal"), std::string::npos) << reg.result.reason;
    EXPECT_EQ(reg.refused_by, NeighbourRegistration::RefusedBy::kGimbal);
  }
  // Localized photos 10 cm apart see the points from one place: no intersection angle.
  {
    std::vector<ImageFeatures> f;
    const std::vector<Rigid3d> poses = {NadirCamFromMap({0, 0, 60}, 10), NadirCamFromMap({0.1, 0, 60}, 10)};
    for (size_t i = 0; i < poses.size(); ++i) f.push_back(Observe(s.scene, s.camera, poses[i], 0.3, 200 + static_cast<std::uint32_t>(i)));
    const std::vector<LocalizedOverheadPhoto> close = {{"a.jpg", s.camera, poses[0], s.localized[0].covariance, &f[0], {}}, {"b.jpg", s.camera, poses[1], s.localized[0].covariance, &f[1], {}}};
    const auto reg = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, close, o);
    EXPECT_FALSE(reg.result.localized);
    EXPECT_NE(reg.result.reason.find("too few points"), std::string::npos) << reg.result.reason;
  }
  // Bad options are refused, naming the field.
  o.min_views = 1;
  EXPECT_THROW(RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, s.localized, o), InputError);
}


}  // namespace
}  // namespace geoloc

namespace geoloc {
namespace {

// The known scene's surfaces: the ground z = 0 and a flat roof at 18 m over the quadrant x, y in [0, 40].
OverheadSurfaces QuadrantSurfaces(bool closed) {
  OverheadSurfaces s;
  s.has_ground = true;  // z = 0
  OverheadSurfaces::Level roof;
  roof.z_m = 18;
  const Eigen::Vector2d c[] = {{0, 0}, {40, 0}, {40, 40}, {0, 40}};
  for (int i = 0; i < (closed ? 4 : 2); ++i) roof.segments.emplace_back(c[i], c[(i + 1) % 4]);
  s.levels.push_back(roof);
  return s;
}

TEST(OverheadSurfaces, ARayEndsOnTheFirstRoofItMeetsOrOnTheGround) {
  const OverheadSurfaces closed = QuadrantSurfaces(true);
  const Eigen::Vector3d down(0, 0, -1);
  auto ends = closed.Candidates({10, 10, 60}, down);
  ASSERT_EQ(ends.size(), 1u);
  EXPECT_NEAR(ends[0].x.z(), 18, 1e-9);
  EXPECT_EQ(ends[0].surface, 0);
  ends = closed.Candidates({-10, 10, 60}, down);
  ASSERT_EQ(ends.size(), 1u);
  EXPECT_NEAR(ends[0].x.z(), 0, 1e-9);
  EXPECT_EQ(ends[0].surface, OverheadSurfaces::kGround);
  // Oblique: the ray from (-5, 10, 60) towards +x crosses 18 m at x = 37 (inside), the ground beyond.
  ends = closed.Candidates({-5, 10, 60}, Eigen::Vector3d(1, 0, -1).normalized());
  ASSERT_EQ(ends.size(), 1u);
  EXPECT_NEAR(ends[0].x.x(), 37, 1e-9);
  // An open footprint (two of its four walls mapped): the roof and the ground are both candidates.
  ends = QuadrantSurfaces(false).Candidates({10, 10, 60}, down);
  ASSERT_EQ(ends.size(), 2u);
  EXPECT_NEAR(ends[0].x.z(), 18, 1e-9);
  EXPECT_NEAR(ends[1].x.z(), 0, 1e-9);
  EXPECT_EQ(ends[1].surface, OverheadSurfaces::kGround);
  // A ray that does not go down ends nowhere.
  EXPECT_TRUE(closed.Candidates({10, 10, 60}, Eigen::Vector3d(1, 0, 0)).empty());
}

TEST(OverheadSurfaces, FromMapFitsTheGroundToTheWallsFeet) {
  MapPackage m;
  m.levels = {{0, 12.0, 0.5}, {1, 20.0, 0.5}};
  // Ground z = 0.5 + 0.01 x - 0.02 y; six walls on it, one on a roof at 12 m (not ground).
  const Eigen::Vector2d mids[] = {{0, 0}, {50, 0}, {0, 50}, {50, 50}, {-40, 20}, {25, -30}, {10, 10}};
  for (int i = 0; i < 7; ++i) {
    VerticalPlane p;
    p.id = i;
    p.a = mids[i] - Eigen::Vector2d(2, 0);
    p.b = mids[i] + Eigen::Vector2d(2, 0);
    p.normal = {0, 1};
    p.offset_m = mids[i].y();
    p.z_min_m = i == 6 ? 12.0 : 0.5 + 0.01 * mids[i].x() - 0.02 * mids[i].y();
    p.z_max_m = 20;
    p.num_points = 1000;
    m.planes.push_back(p);
  }
  m.segments = {{0, 1, 0, {0, 0}, {10, 0}}, {1, 0, 1, {0, 0}, {0, 10}}};
  const OverheadSurfaces s = OverheadSurfaces::FromMap(m);
  EXPECT_NEAR(s.ground.x(), 0.5, 1e-6);
  EXPECT_NEAR(s.ground.y(), 0.01, 1e-6);
  EXPECT_NEAR(s.ground.z(), -0.02, 1e-6);
  ASSERT_EQ(s.levels.size(), 2u);
  EXPECT_EQ(s.levels[0].z_m, 20.0);  // highest first
  EXPECT_EQ(s.levels[0].segments.size(), 1u);
  EXPECT_TRUE(s.has_ground);
  EXPECT_TRUE(OverheadSurfaces::FromMap(MapPackage()).empty());
  // Roofs only (no ground): a ray outside every footprint ends nowhere.
  OverheadSurfaces roofs = QuadrantSurfaces(true);
  roofs.has_ground = false;
  EXPECT_FALSE(roofs.empty());
  EXPECT_TRUE(roofs.Candidates({-10, 10, 60}, {0, 0, -1}).empty());
}

// One localized neighbour triangulates nothing; its rays ended on the map's surfaces register the photo.
TEST(NeighbourRegistration, OneNeighbourWithTheMapsSurfaces) {
  KnownScene s;
  const ImageFeatures photo = Observe(s.scene, s.camera, s.truth, 0.3, 5);
  const std::vector<LocalizedOverheadPhoto> one = {s.localized[0]};
  NeighbourRegistrationOptions o;
  const auto without = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, one, o);
  EXPECT_FALSE(without.result.localized);
  EXPECT_NE(without.result.reason.find("too few localized neighbours"), std::string::npos) << without.result.reason;
  const auto reg = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, one, o, QuadrantSurfaces(true));
  ASSERT_TRUE(reg.result.localized) << reg.result.reason;
  EXPECT_LT((reg.result.CameraCentre() - s.truth.InverseTranslation()).norm(), 0.1);
  EXPECT_LT(RadToDeg(reg.result.cam_from_map.rotation.angularDistance(s.truth.rotation)), 0.1);
  EXPECT_EQ(reg.result.scores.at("triangulated_points"), 0);
  EXPECT_GT(reg.result.scores.at("surface_inliers"), 500);
  // The clutter (10 % of the ground points at 0.5 m) is outliers, not a pull: the roof and the ground hold the pose.
  EXPECT_LT(reg.result.reprojection_rms_px, 1.0);
  ASSERT_TRUE(reg.result.has_covariance);
  EXPECT_GE(reg.result.MaxPositionSigmaM(), 0.05);  // the neighbour's own 5 cm
  // With three neighbours the triangulated points suffice: none is cast (one neighbour's rays would carry its error).
  const auto three = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, s.localized, o, QuadrantSurfaces(true));
  ASSERT_TRUE(three.result.localized) << three.result.reason;
  EXPECT_EQ(three.result.scores.count("surface_points"), 0u);
  EXPECT_GT(three.result.scores.at("triangulated_points"), 500);
  // A map whose roof is 3 m too high: the roof's points become outliers, the ground's hold the pose.
  OverheadSurfaces wrong = QuadrantSurfaces(true);
  wrong.levels[0].z_m = 21;
  const auto off = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, one, o, wrong);
  ASSERT_TRUE(off.result.localized) << off.result.reason;
  EXPECT_LT((off.result.CameraCentre() - s.truth.InverseTranslation()).norm(), 0.2);
  EXPECT_LT(off.result.scores.at("surface_inliers"), reg.result.scores.at("surface_inliers"));
}

// The centre covariance a registered pose inherits from the sources named `ids` (all but its own measurement: empty).
Eigen::Matrix3d InheritedCentreCovariance(const NeighbourRegistration& reg, const std::vector<std::string>& ids = {}) {
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (size_t k = 1; k < reg.sources.size(); ++k) {
    const PoseErrorSource& src = reg.sources[k];
    if (!ids.empty() && std::find(ids.begin(), ids.end(), src.id) == ids.end()) continue;
    sum += (src.sensitivity * src.covariance * src.sensitivity.transpose()).block<3, 3>(3, 3);
  }
  return sum;
}

// A pose drawn from its covariance (of [w, C]: rotation R exp([w]x), centre C + dC).
Rigid3d Draw(const Rigid3d& cam_from_map, const Eigen::Matrix<double, 6, 6>& covariance, std::mt19937* rng) {
  std::normal_distribution<double> n01(0, 1);
  Eigen::Matrix<double, 6, 1> z;
  for (int k = 0; k < 6; ++k) z(k) = n01(*rng);
  const Eigen::Matrix<double, 6, 1> d = Eigen::LLT<Eigen::Matrix<double, 6, 6>>(covariance).matrixL() * z;
  const Eigen::Vector3d w = d.head<3>();
  const Eigen::Quaterniond r = (cam_from_map.rotation * Eigen::Quaterniond(Eigen::AngleAxisd(w.norm(), w.normalized()))).normalized();
  const Eigen::Vector3d c = cam_from_map.InverseTranslation() + d.tail<3>();
  return Rigid3d(r, -(r * c));
}

// The covariance a registered pose inherits is the spread its neighbours' pose errors give it: 30 draws of their
// errors from their stated covariances, the registered centres' spread against the prediction, axis by axis; for
// points triangulated from three neighbours and for one neighbour's rays cast on the map's surfaces.
TEST(NeighbourRegistration, TheInheritedCovarianceIsTheSpreadOfTheNeighboursErrors) {
  KnownScene s;
  // Errors the triangulation's 2 px tolerance keeps consistent: 0.02 deg, 3 cm (1 sigma).
  for (LocalizedOverheadPhoto& p : s.localized) p.covariance.diagonal() << Eigen::Vector3d::Constant(std::pow(DegToRad(0.02), 2)), Eigen::Vector3d::Constant(0.03 * 0.03);
  const ImageFeatures photo = Observe(s.scene, s.camera, s.truth, 0.3, 5);
  NeighbourRegistrationOptions o;
  o.fuse_priors = false;  // the registration alone, every draw accepted
  o.prior_gate_probability = 0;
  o.max_tilt_sigmas = 0;
  o.max_position_sigma_m = 10;
  for (const bool cast : {false, true}) {
    SCOPED_TRACE(cast ? "one neighbour, cast on the surfaces" : "three neighbours, triangulated");
    const std::vector<LocalizedOverheadPhoto> neighbours = cast ? std::vector<LocalizedOverheadPhoto>{s.localized[0]} : s.localized;
    const OverheadSurfaces surfaces = cast ? QuadrantSurfaces(true) : OverheadSurfaces();
    const NeighbourRegistration nominal = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, neighbours, o, surfaces);
    ASSERT_TRUE(nominal.result.localized) << nominal.result.reason;
    std::vector<std::string> ids;
    for (const LocalizedOverheadPhoto& p : neighbours) ids.push_back(p.name);
    const Eigen::Matrix3d predicted = InheritedCentreCovariance(nominal, ids);
    std::mt19937 rng(cast ? 21 : 11);
    std::vector<Eigen::Vector3d> centres;
    for (int draw = 0; draw < 30; ++draw) {
      std::vector<LocalizedOverheadPhoto> drawn = neighbours;
      for (LocalizedOverheadPhoto& p : drawn) p.cam_from_map = Draw(p.cam_from_map, p.covariance, &rng);
      const NeighbourRegistration reg = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, drawn, o, surfaces);
      ASSERT_TRUE(reg.result.localized) << reg.result.reason;
      centres.push_back(reg.result.CameraCentre());
    }
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& c : centres) mean += c / static_cast<double>(centres.size());
    Eigen::Matrix3d spread = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3d& c : centres) spread += (c - mean) * (c - mean).transpose() / static_cast<double>(centres.size() - 1);
    for (int k = 0; k < 3; ++k) {
      const double ratio = std::sqrt(spread(k, k) / predicted(k, k));
      EXPECT_GT(ratio, 0.6) << "axis " << k << ": spread " << std::sqrt(spread(k, k)) << " m, predicted " << std::sqrt(predicted(k, k)) << " m";
      EXPECT_LT(ratio, 1.6) << "axis " << k << ": spread " << std::sqrt(spread(k, k)) << " m, predicted " << std::sqrt(predicted(k, k)) << " m";
    }
    // The reported covariance holds the prediction (and the photo's own measurement).
    EXPECT_GE(nominal.result.covariance(5, 5), predicted(2, 2));
  }
}

// A repeated texture: 50 of the photo's keypoints copied elsewhere in it (the same descriptors 300 px away). Each
// neighbour keypoint they match is then claimed twice and matches neither: the copies add no false match, the
// originals are lost, and the pose is the same.
TEST(NeighbourRegistration, ANeighbourKeypointClaimedTwiceMatchesNeither) {
  KnownScene s;
  const ImageFeatures photo = Observe(s.scene, s.camera, s.truth, 0.3, 5);
  ImageFeatures repeated = photo;
  for (size_t i = 0; i < 50; ++i) {
    Eigen::Vector4f k = photo.keypoints[i];
    k.x() = std::fmod(k.x() + 300.f, static_cast<float>(kWidth));
    repeated.keypoints.push_back(k);
    repeated.descriptors.insert(repeated.descriptors.end(), photo.descriptors.begin() + 128 * static_cast<std::ptrdiff_t>(i),
                                photo.descriptors.begin() + 128 * static_cast<std::ptrdiff_t>(i + 1));
  }
  const NeighbourRegistration a = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, s.localized, NeighbourRegistrationOptions());
  const NeighbourRegistration b = RegisterFromLocalizedNeighbours(repeated, s.camera, s.prior, s.localized, NeighbourRegistrationOptions());
  ASSERT_TRUE(a.result.localized && b.result.localized) << a.result.reason << " / " << b.result.reason;
  int lost = 0;
  for (size_t n = 0; n < s.localized.size(); ++n) {
    EXPECT_LE(b.neighbours[n].matches, a.neighbours[n].matches) << "neighbour " << n;
    lost += a.neighbours[n].matches - b.neighbours[n].matches;
  }
  EXPECT_GE(lost, 40);  // the originals that each neighbour matched (most of the 50, in view of most neighbours)
  EXPECT_LT((b.result.CameraCentre() - s.truth.InverseTranslation()).norm(), 0.1);
}

// A photo that overlaps its one true neighbour in a strip only (low survey photo 11 of the benchmark: 63 right
// matches among 428), beside four localized photos that do not overlap it but share its texture (every match
// wrong: the photo's descriptors at random places in them). Without the two-view verification the right points
// are 7 % of those PnP sees and RANSAC finds no pose; with it the four give no match and the strip registers the
// photo on the map's surfaces.
TEST(NeighbourRegistration, TwoViewVerificationDropsTheMatchesOfPhotosThatDoNotOverlap) {
  KnownScene s;
  const ImageFeatures photo = Observe(s.scene, s.camera, s.truth, 0.3, 5);
  Scene strip;  // the scene points of the strip x < -30 m
  for (size_t i = 0; i < s.scene.points.size(); ++i) {
    if (s.scene.points[i].x() >= -30) continue;
    strip.points.push_back(s.scene.points[i]);
    strip.descriptors.push_back(s.scene.descriptors[i]);
  }
  const Rigid3d strip_pose = NadirCamFromMap({-45, -5, 60}, 10);
  const ImageFeatures strip_features = Observe(strip, s.camera, strip_pose, 0.3, 200);
  std::vector<ImageFeatures> junk(4);
  std::mt19937 rng(33);
  std::uniform_real_distribution<float> u(0, kWidth), v(0, kHeight);
  std::uniform_int_distribution<size_t> pick(0, photo.size() - 1);
  std::vector<LocalizedOverheadPhoto> localized;
  for (size_t j = 0; j < junk.size(); ++j) {
    junk[j].width = kWidth;
    junk[j].height = kHeight;
    std::set<size_t> used;
    while (used.size() < 500) used.insert(pick(rng));
    for (const size_t q : used) {
      junk[j].keypoints.emplace_back(u(rng), v(rng), 2.f, 0.f);
      junk[j].descriptors.insert(junk[j].descriptors.end(), photo.descriptors.begin() + 128 * static_cast<std::ptrdiff_t>(q),
                                 photo.descriptors.begin() + 128 * static_cast<std::ptrdiff_t>(q + 1));
    }
  }
  const Eigen::Matrix<double, 6, 6> cov = s.localized[0].covariance;
  localized.push_back({"strip.jpg", s.camera, strip_pose, cov, &strip_features, {}});
  for (size_t j = 0; j < junk.size(); ++j) {
    localized.push_back({"junk" + std::to_string(j) + ".jpg", s.camera, NadirCamFromMap({60.0 + 20 * j, 60, 60}, 30), cov, &junk[j], {}});
  }
  NeighbourRegistrationOptions o;
  const NeighbourRegistration reg = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, localized, o, QuadrantSurfaces(true));
  ASSERT_TRUE(reg.result.localized) << reg.result.reason;
  EXPECT_LT((reg.result.CameraCentre() - s.truth.InverseTranslation()).norm(), 0.1);
  ASSERT_EQ(reg.neighbours.size(), 5u);
  EXPECT_GT(reg.neighbours[0].matches, 60);
  EXPECT_GE(reg.neighbours[0].verified, reg.neighbours[0].matches - 5);  // the strip's matches are right: nearly all consistent
  EXPECT_EQ(reg.neighbours[0].used, reg.neighbours[0].matches);
  for (size_t j = 1; j < reg.neighbours.size(); ++j) {
    EXPECT_EQ(reg.neighbours[j].matches, 500) << reg.neighbours[j].name;
    EXPECT_LT(reg.neighbours[j].verified, o.min_two_view_inliers) << reg.neighbours[j].name;
    EXPECT_EQ(reg.neighbours[j].used, 0) << reg.neighbours[j].name;
    EXPECT_EQ(reg.neighbours[j].inliers, 0) << reg.neighbours[j].name;
  }
  o.two_view_threshold_px = 0;  // unverified
  const NeighbourRegistration unverified = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, localized, o, QuadrantSurfaces(true));
  EXPECT_FALSE(unverified.result.localized);
  EXPECT_EQ(unverified.neighbours[1].used, 500);
  // Bad options name their field.
  o.min_two_view_inliers = 4;
  EXPECT_THROW(RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, localized, o), InputError);
  o.min_two_view_inliers = 15;
  o.two_view_threshold_px = -1;
  EXPECT_THROW(RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, localized, o), InputError);
}

// A photo registered on a registered photo and on that photo's own neighbours inherits each of their errors once:
// the sources by name, the registered photo's own measurement (unnamed in its registration) under its name.
TEST(NeighbourRegistration, AChainOfRegistrationsInheritsEachSourceOnce) {
  KnownScene s;
  const ImageFeatures photo = Observe(s.scene, s.camera, s.truth, 0.3, 5);
  const NeighbourRegistration first = RegisterFromLocalizedNeighbours(photo, s.camera, s.prior, s.localized, NeighbourRegistrationOptions());
  ASSERT_TRUE(first.result.localized) << first.result.reason;
  ASSERT_EQ(first.sources.size(), 4u);  // its own measurement and the three neighbours
  EXPECT_EQ(first.sources[0].id, "");
  LocalizedOverheadPhoto registered{"r.jpg", s.camera, first.result.cam_from_map, first.result.covariance, &photo, first.sources};
  std::vector<LocalizedOverheadPhoto> neighbours = s.localized;
  neighbours.push_back(registered);
  const Rigid3d next_truth = NadirCamFromMap({4, -2, 60.2}, 9);
  const ImageFeatures next = Observe(s.scene, s.camera, next_truth, 0.3, 6);
  OverheadPrior prior = s.prior;
  prior.position_xy = Eigen::Vector2d(4, -2);
  prior.map_from_cam_attitude = next_truth.rotation.conjugate().toRotationMatrix();
  const NeighbourRegistration second = RegisterFromLocalizedNeighbours(next, s.camera, prior, neighbours, NeighbourRegistrationOptions());
  ASSERT_TRUE(second.result.localized) << second.result.reason;
  std::set<std::string> ids;
  for (const PoseErrorSource& k : second.sources) EXPECT_TRUE(ids.insert(k.id).second) << "source " << k.id << " twice";
  EXPECT_EQ(ids, (std::set<std::string>{"", "n0.jpg", "n1.jpg", "n2.jpg", "r.jpg"}));
  // The reported covariance is the sum over the sources.
  Eigen::Matrix<double, 6, 6> sum = Eigen::Matrix<double, 6, 6>::Zero();
  for (const PoseErrorSource& k : second.sources) sum += k.sensitivity * k.covariance * k.sensitivity.transpose();
  EXPECT_LT((sum - second.result.covariance).norm(), 1e-9 * second.result.covariance.norm());
}


// Retrieval of overlapping photos by descriptor votes: a strip of nadir photos 30 m apart at 30 m over flat ground
// (footprints 43 x 32 m); a query between two of them shares most of its points with those two, less with the next
// ones out, none with the far end. Descriptors are observed with noise (+-4 levels per byte).
TEST(PhotoRetrieval, RanksThePhotosThatShareTheQuerysPoints) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> x(-110, 110), y(-25, 25);
  std::uniform_int_distribution<int> byte(0, 255), jitter(-4, 4);
  Scene s;
  for (int i = 0; i < 5000; ++i) {
    s.points.emplace_back(x(rng), y(rng), 0);
    std::array<std::uint8_t, 128> d{};
    for (auto& b : d) b = static_cast<std::uint8_t>(byte(rng));
    s.descriptors.push_back(d);
  }
  const Camera camera = Camera::Create(CameraModelId::kSimplePinhole, kFocal, kWidth, kHeight);
  const auto observe = [&](double cx, std::uint32_t seed) {
    ImageFeatures f = Observe(s, camera, NadirCamFromMap({cx, 0, 30}, 0), 0.3, seed);
    std::mt19937 r(seed);
    for (auto& b : f.descriptors) b = static_cast<std::uint8_t>(std::clamp(b + jitter(r), 0, 255));
    return f;
  };
  std::vector<ImageFeatures> strip;
  for (const double cx : {-75.0, -45.0, -15.0, 15.0, 45.0, 75.0}) strip.push_back(observe(cx, 200 + static_cast<std::uint32_t>(strip.size())));
  strip.push_back(ImageFeatures{});  // a photo without features: never ranked
  const ImageFeatures query = observe(3, 300);
  std::vector<const ImageFeatures*> photos;
  for (const ImageFeatures& f : strip) photos.push_back(&f);
  const PhotoRetrieval retrieval(photos, PhotoRetrievalOptions());
  EXPECT_EQ(retrieval.indexed_descriptors(), [&] { size_t n = 0; for (const auto& f : strip) n += f.size(); return n; }());
  const std::vector<RetrievedPhoto> ranked = retrieval.Rank(query);
  ASSERT_GE(ranked.size(), 2u);
  // The two photos 12 and 18 m away (overlaps 72 % and 58 % of the width) first, the nearer one on top.
  EXPECT_EQ(ranked[0].index, 3);
  EXPECT_EQ(ranked[1].index, 2);
  EXPECT_GT(ranked[1].votes, 200);
  for (size_t i = 2; i < ranked.size(); ++i) EXPECT_LT(ranked[i].votes, ranked[1].votes / 2) << ranked[i].index;
  for (const RetrievedPhoto& r : ranked) {
    EXPECT_NE(r.index, 0) << "75 m from the query: no shared point";
    EXPECT_NE(r.index, 5);
    EXPECT_NE(r.index, 6);
  }
  // The query among the indexed photos: it never ranks itself, and its neighbours still do.
  photos.push_back(&query);
  const PhotoRetrieval with_query(photos, PhotoRetrievalOptions());
  const std::vector<RetrievedPhoto> again = with_query.Rank(query, static_cast<int>(photos.size()) - 1);
  ASSERT_GE(again.size(), 2u);
  EXPECT_EQ(again[0].index, 3);
  EXPECT_EQ(again[1].index, 2);
  for (const RetrievedPhoto& r : again) EXPECT_NE(r.index, static_cast<int>(photos.size()) - 1);
  // Bad options name their field.
  PhotoRetrievalOptions bad;
  bad.ratio = 1.5;
  try {
    PhotoRetrieval r(photos, bad);
    FAIL() << "accepted ratio 1.5";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("ratio"), std::string::npos) << e.what();
  }
}
}  // namespace
}  // namespace geoloc
