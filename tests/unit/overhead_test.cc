// The overhead localizer's kernels and pipeline on problems with known answers: FDCM against brute-force chamfer
// matching, the Hough-spectrum rotation, and the whole localizer on line segments projected from a known pose.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <unistd.h>
#include <optional>
#include <random>
#include <tuple>
#include <algorithm>

#include "formats/core/error.h"
#include "formats/geometry/angles.h"
#include "localization/overhead/fdcm.h"
#include "localization/overhead/hough_rotation.h"
#include "localization/overhead/overhead_localizer.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace geoloc {
namespace {

std::vector<Segment2d> Rectangle(const Eigen::Vector2d& origin, double w, double h) {
  const Eigen::Vector2d a = origin, b = origin + Eigen::Vector2d(w, 0), c = origin + Eigen::Vector2d(w, h), d = origin + Eigen::Vector2d(0, h);
  return {{a, b}, {b, c}, {c, d}, {d, a}};
}

std::vector<Segment2d> Clutter(int n, int width, int height, std::mt19937& rng) {
  std::uniform_real_distribution<double> x(0, width), y(0, height), len(5, 25), ang(0, kPi);
  std::vector<Segment2d> out;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d p(x(rng), y(rng));
    const double a = ang(rng), l = len(rng);
    out.push_back({p, p + l * Eigen::Vector2d(std::cos(a), std::sin(a))});
  }
  return out;
}

TEST(ClipSegment, KnownCases) {
  Eigen::Vector2d a(-10, 5), b(20, 5);
  ASSERT_TRUE(ClipSegment(11, 11, &a, &b));
  EXPECT_NEAR(a.x(), 0, 1e-12);
  EXPECT_NEAR(b.x(), 10, 1e-12);
  Eigen::Vector2d c(-5, -5), d(-1, 20);
  EXPECT_FALSE(ClipSegment(11, 11, &c, &d));
}

TEST(Fdcm, SegmentCostMatchesBruteForce) {
  std::mt19937 rng(7);
  std::vector<Segment2d> edges = Rectangle({100, 80}, 180, 120);
  for (const Segment2d& s : Clutter(60, 400, 300, rng)) edges.push_back(s);
  const DirectionalChamferMap dcm(edges, 400, 300, FdcmOptions());
  std::uniform_real_distribution<double> x(0, 400), y(0, 300), ang(0, kPi), len(10, 150);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector2d p(x(rng), y(rng));
    const double a = ang(rng);
    const Eigen::Vector2d q = p + len(rng) * Eigen::Vector2d(std::cos(a), std::sin(a));
    ChamferCost fast, brute;
    dcm.AddSegmentCost(p, q, dcm.Channel(a), &fast);
    dcm.AddSegmentCostBruteForce(p, q, dcm.Channel(a), &brute);
    ASSERT_NEAR(fast.length_px, brute.length_px, 1e-6);
    if (fast.length_px < 5) continue;
    // The digital lines of a channel stay within a pixel of the segment: mean distances agree to ~1 px.
    EXPECT_NEAR(fast.Mean(20), brute.Mean(20), 1.5) << "segment " << p.transpose() << " -> " << q.transpose();
  }
}

TEST(Fdcm, PreparedPiecesCostTheSameAsSegments) {
  std::mt19937 rng(9);
  std::vector<Segment2d> edges = Clutter(200, 400, 300, rng);
  const DirectionalChamferMap dcm(edges, 400, 300, FdcmOptions());
  std::uniform_real_distribution<double> x(-50, 450), y(-50, 350), ang(0, kPi), len(10, 150), off(-30, 30);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector2d p(x(rng), y(rng));
    const double a = ang(rng);
    const Eigen::Vector2d q = p + len(rng) * Eigen::Vector2d(std::cos(a), std::sin(a)), t(off(rng), off(rng));
    std::vector<DirectionalChamferMap::Piece> pieces;
    dcm.AppendPieces(p, q, dcm.Channel(a), &pieces);
    ChamferCost whole, prepared;
    dcm.AddSegmentCost(p + t, q + t, dcm.Channel(a), &whole);
    dcm.AddPiecesCost(pieces.data(), pieces.size(), t, &prepared);
    // Pieces are clipped one by one: a remnant under half a pixel at the border is dropped.
    EXPECT_NEAR(whole.length_px, prepared.length_px, 0.5 * static_cast<double>(pieces.size()));
    if (whole.length_px > 5) {
      EXPECT_NEAR(whole.Mean(20), prepared.Mean(20), 1.5);
    }
  }
}

TEST(Fdcm, TranslationOptimumIsTheTruthForFdcmAndBruteForce) {
  std::mt19937 rng(3);
  const Eigen::Vector2d shift(37, -21);
  std::vector<Segment2d> tmpl = Rectangle({100, 100}, 150, 90);
  for (const Segment2d& s : Rectangle({280, 140}, 60, 60)) tmpl.push_back(s);
  std::vector<Segment2d> edges;
  for (const Segment2d& s : tmpl) edges.push_back({s.a + shift, s.b + shift});
  for (const Segment2d& s : Clutter(150, 500, 400, rng)) edges.push_back(s);
  const DirectionalChamferMap dcm(edges, 500, 400, FdcmOptions());
  const auto cost = [&](const Eigen::Vector2d& t, bool brute) {
    ChamferCost c;
    for (const Segment2d& s : tmpl) {
      if (brute) dcm.AddSegmentCostBruteForce(s.a + t, s.b + t, dcm.Channel(s.Angle()), &c);
      else dcm.AddSegmentCost(s.a + t, s.b + t, dcm.Channel(s.Angle()), &c);
    }
    return c.Mean(20);
  };
  for (bool brute : {false, true}) {
    double best = 1e9;
    Eigen::Vector2d arg = Eigen::Vector2d::Zero();
    for (int dy = -60; dy <= 60; ++dy) {
      for (int dx = -60; dx <= 60; ++dx) {
        const double c = cost(Eigen::Vector2d(dx, dy), brute);
        if (c < best) best = c, arg = Eigen::Vector2d(dx, dy);
      }
    }
    EXPECT_EQ(arg, shift) << (brute ? "brute force" : "FDCM");
    EXPECT_LT(best, 1.0);
  }
}

TEST(Fdcm, OrientationMatters) {
  // A single horizontal edge: a horizontal template on it costs 0, a vertical one crossing it does not.
  const DirectionalChamferMap dcm({{{50, 100}, {250, 100}}}, 300, 200, FdcmOptions());
  ChamferCost along, across;
  dcm.AddSegmentCost({60, 100}, {240, 100}, dcm.Channel(0), &along);
  dcm.AddSegmentCost({150, 60}, {150, 140}, dcm.Channel(kPi / 2), &across);
  EXPECT_LT(along.Mean(20), 0.5);
  EXPECT_GT(across.Mean(20), 10);
}

TEST(HoughRotation, RecoversAKnownRotation) {
  std::mt19937 rng(5);
  std::vector<Segment2d> tmpl;
  // An irregular layout: two rotated L shapes and a few stray walls (no 90 degree symmetry).
  tmpl.push_back({{0, 0}, {120, 0}});
  tmpl.push_back({{0, 0}, {0, 40}});
  tmpl.push_back({{200, 50}, {260, 130}});
  tmpl.push_back({{260, 130}, {230, 150}});
  tmpl.push_back({{-80, 60}, {-20, 200}});
  for (const double truth_deg : {23.4, 101.7, 163.2}) {
    const double t = DegToRad(truth_deg);
    const Eigen::Matrix2d r = Eigen::Rotation2Dd(t).toRotationMatrix();
    std::vector<Segment2d> target;
    for (const Segment2d& s : tmpl) target.push_back({r * s.a + Eigen::Vector2d(300, -40), r * s.b + Eigen::Vector2d(300, -40)});
    for (const Segment2d& s : Clutter(10, 300, 300, rng)) target.push_back(s);
    const auto peaks = SpectrumRotationPeaks(HoughSpectrum(tmpl, {}), HoughSpectrum(target, {}), 4, 0.3);
    ASSERT_FALSE(peaks.empty());
    EXPECT_NEAR(RadToDeg(peaks[0].angle_rad), std::fmod(truth_deg, 180.0), 0.5) << "truth " << truth_deg;
  }
}

// A map of two buildings at two heights, and the image line segments a nadir camera of known pose would see.
struct Scene {
  MapPackage map;
  Camera camera = Camera::Create(CameraModelId::kSimplePinhole, 1400, 2000, 1500);
  Rigid3d cam_from_map;
};

// A box building: four walls from corner `o`, w x h metres, turned by `angle` (radians), its top at level `level`.
void AddBox(Scene& s, const Eigen::Vector2d& o, double w, double h, double angle, int level) {
  const Eigen::Matrix2d r = Eigen::Rotation2Dd(angle).toRotationMatrix();
  const Eigen::Vector2d c[4] = {o, o + r * Eigen::Vector2d(w, 0), o + r * Eigen::Vector2d(w, h), o + r * Eigen::Vector2d(0, h)};
  const int first = static_cast<int>(s.map.segments.size());
  for (int i = 0; i < 4; ++i) {
    const int id = static_cast<int>(s.map.segments.size());
    s.map.planes.push_back(VerticalPlane{});
    s.map.planes.back().id = id;
    s.map.planes.back().z_min_m = 0;
    s.map.planes.back().z_max_m = s.map.levels[static_cast<size_t>(level)].z_m;
    s.map.planes.back().num_points = 1000;
    s.map.segments.push_back(LevelSegment{id, level, id, c[i], c[(i + 1) % 4]});
  }
  for (int i = 0; i < 4; ++i) {
    const double z = s.map.levels[static_cast<size_t>(level)].z_m;
    s.map.corners.push_back(LevelCorner{static_cast<int>(s.map.corners.size()), level, Eigen::Vector3d(c[i].x(), c[i].y(), z),
                                        first + (i + 3) % 4, first + i});
  }
}

// `far_buildings`: also buildings 150-260 m away (a campus around the three), one of them large and 4.6 deg off the
// near ones' orientation.
Scene MakeScene(double yaw_deg, double tilt_deg, const Eigen::Vector3d& centre = Eigen::Vector3d(-2, 3, 80), bool far_buildings = false) {
  Scene s;
  s.map.levels = {{0, 12.0, 0.5}, {1, 24.0, 0.5}};
  AddBox(s, {-30, -20}, 25, 40, 0.1, 1);
  AddBox(s, {5, -25}, 30, 18, 0.1, 0);
  AddBox(s, {8, 5}, 20, 20, -0.3, 0);
  if (far_buildings) {
    AddBox(s, {-250, 150}, 140, 70, 0.18, 1);
    AddBox(s, {180, -240}, 35, 22, 0.6, 0);
    AddBox(s, {200, 170}, 28, 45, -0.7, 1);
    AddBox(s, {-240, -200}, 40, 16, 1.1, 0);
  }
  const Eigen::Matrix3d tilt = Eigen::AngleAxisd(DegToRad(tilt_deg), Eigen::Vector3d(0.6, 0.8, 0)).toRotationMatrix();
  const Eigen::Matrix3d map_from_cam = tilt * NadirMapFromCam(DegToRad(yaw_deg));
  s.cam_from_map = Rigid3d(map_from_cam.transpose(), -(map_from_cam.transpose() * centre));
  return s;
}

// With `facades`, also the feet (z = 0) of the walls that face the camera and the vertical edges beside them, as a
// low view shows them (the boxes' walls come in fours, counter-clockwise or not: the outer side is away from the
// box's centre).
ImageLines ProjectLines(const Scene& s, std::mt19937& rng, bool facades = false) {
  ImageLines lines;
  lines.width = s.camera.width;
  lines.height = s.camera.height;
  std::normal_distribution<double> noise(0, 0.4);
  if (facades) {
    const Eigen::Vector3d c = s.cam_from_map.InverseTranslation();
    const auto project = [&](const Eigen::Vector2d& xy, double z) { return s.camera.Project(s.cam_from_map * Eigen::Vector3d(xy.x(), xy.y(), z)); };
    for (size_t first = 0; first + 4 <= s.map.segments.size(); first += 4) {
      Eigen::Vector2d mid = Eigen::Vector2d::Zero();
      for (size_t i = 0; i < 4; ++i) mid += 0.25 * s.map.segments[first + i].a;
      bool seen[4];
      for (size_t i = 0; i < 4; ++i) {
        const LevelSegment& w = s.map.segments[first + i];
        Eigen::Vector2d n(-(w.b - w.a).y(), (w.b - w.a).x());
        n.normalize();
        if (n.dot(w.a - mid) < 0) n = -n;
        seen[i] = n.dot(c.head<2>() - w.a) > 1.0;
        if (!seen[i]) continue;
        const auto pa = project(w.a, 0), pb = project(w.b, 0);
        if (pa && pb) lines.segments.push_back({*pa + (*pb - *pa) * 0.01, *pa + (*pb - *pa) * 0.99});
      }
      for (size_t i = 0; i < 4; ++i) {  // the edge at segment i's start, between walls i - 1 and i
        if (!seen[i] && !seen[(i + 3) % 4]) continue;
        const LevelSegment& w = s.map.segments[first + i];
        const auto pf = project(w.a, 0), pt = project(w.a, s.map.levels[static_cast<size_t>(w.level_id)].z_m);
        if (pf && pt) lines.segments.push_back({*pf + (*pt - *pf) * 0.02, *pf + (*pt - *pf) * 0.98});
      }
    }
  }
  for (const LevelSegment& seg : s.map.segments) {
    const double z = s.map.levels[static_cast<size_t>(seg.level_id)].z_m;
    // Each wall top as a few pieces, like a line detector breaks it.
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector2d a = seg.a + (seg.b - seg.a) * (k / 3.0 + 0.02), b = seg.a + (seg.b - seg.a) * ((k + 1) / 3.0 - 0.02);
      const auto pa = s.camera.Project(s.cam_from_map * Eigen::Vector3d(a.x(), a.y(), z));
      const auto pb = s.camera.Project(s.cam_from_map * Eigen::Vector3d(b.x(), b.y(), z));
      if (!pa || !pb) continue;
      lines.segments.push_back({*pa + Eigen::Vector2d(noise(rng), noise(rng)), *pb + Eigen::Vector2d(noise(rng), noise(rng))});
    }
    // The corner ends, so that segment ends meet at the corners.
    const auto pa = s.camera.Project(s.cam_from_map * Eigen::Vector3d(seg.a.x(), seg.a.y(), z));
    const auto pb = s.camera.Project(s.cam_from_map * Eigen::Vector3d(seg.b.x(), seg.b.y(), z));
    if (pa && pb) lines.segments.push_back({*pa + (*pb - *pa) * 0.0, *pa + (*pb - *pa) * 0.3});
    if (pa && pb) lines.segments.push_back({*pb + (*pa - *pb) * 0.3, *pb});
  }
  for (const Segment2d& c : Clutter(150, lines.width, lines.height, rng)) lines.segments.push_back(c);
  return lines;
}

// What a photo shows: the projected lines clipped to its frame.
ImageLines InFrame(ImageLines lines) {
  std::vector<Segment2d> in_frame;
  for (Segment2d g : lines.segments) {
    if (ClipSegment(lines.width, lines.height, &g.a, &g.b) && g.Length() > 5) in_frame.push_back(g);
  }
  lines.segments = in_frame;
  return lines;
}

// A localized pose within 0.1 m and 0.1 deg of the scene's.
void ExpectAtTruth(const LocalizationResult& r, const Scene& s, const Eigen::Vector3d& centre) {
  EXPECT_LT((r.CameraCentre() - centre).norm(), 0.1);
  EXPECT_LT(RadToDeg(RotationAngleBetween(r.cam_from_map.rotation, s.cam_from_map.rotation)), 0.1);
}

// Localized on `corners` corners by the GPS fix (gps_decides_max_sigmas).
bool DecidedByTheFix(const LocalizationResult& r, int corners) {
  const auto score = [&](const char* key) { const auto it = r.scores.find(key); return it == r.scores.end() ? -1.0 : it->second; };
  return r.localized && score("corner_inliers") == corners && score("decided_by_gps") == 1;
}

// Refused, for `reason`, with gps_decides_max_sigmas off.
void ExpectRefusedWithoutTheFix(const Scene& s, const ImageLines& lines, const OverheadPrior& prior, const std::string& reason) {
  OverheadLocalizerOptions off;
  off.gps_decides_max_sigmas = 0;
  const LocalizationResult r_off = OverheadLocalizer(s.map, off).Localize(lines, s.camera, prior);
  EXPECT_FALSE(r_off.localized);
  EXPECT_NE(r_off.reason.find(reason), std::string::npos) << r_off.reason;
}

// A drone's sensor prior over a scene: the altitude (1 m sigma), a GPS fix (3 m sigma; none without `gps_xy`) and
// the gimbal attitude with its yaw `yaw_off_deg` off the truth (5 deg sigma).
OverheadPrior MakePrior(const Scene& s, double camera_z_m, const std::optional<Eigen::Vector2d>& gps_xy, double yaw_off_deg) {
  OverheadPrior prior;
  prior.camera_z_m = camera_z_m;
  prior.camera_z_sigma_m = 1.0;
  if (gps_xy) {
    prior.position_xy = *gps_xy;
    prior.position_sigma_m = 3;
  }
  prior.map_from_cam_attitude = Eigen::AngleAxisd(DegToRad(yaw_off_deg), Eigen::Vector3d::UnitZ()).toRotationMatrix() * s.cam_from_map.rotation.toRotationMatrix().transpose();
  prior.has_yaw = true;
  prior.yaw_sigma_deg = 5;
  return prior;
}

// The acceptance rules alone, on the evidence of a refined pose: a pose on 4 corners with everything explained, and
// each rule's own case (values on either side of its limit, the defaults of OverheadLocalizerOptions).
TEST(DecideOverheadPose, EachRuleOnItsOwnEvidence) {
  const OverheadLocalizerOptions o;
  OverheadPoseEvidence good;
  good.corner_inliers = 4;
  good.line_points = 120;
  good.line_direction_spread = 0.8;
  good.explained_wall_share = 0.9;
  good.gps_offset_m = 2.0;
  good.gps_sigma_m = 3.0;
  good.tilt_from_gimbal_deg = 0.1;
  good.prior_chi2 = 1.0;
  good.prior_dof = 3;
  good.refinement_shift_m = 0.3;
  good.reprojection_rms_px = 0.5;
  good.focal_px = 1400;
  good.corner_depth_m = 20;
  good.has_covariance = true;
  good.position_sigma_m = 0.05;
  EXPECT_TRUE(DecideOverheadPose(good, o).accepted);
  const auto reason = [&](const OverheadPoseEvidence& e) { return DecideOverheadPose(e, o).reason; };
  const auto starts = [](const std::string& text, const std::string& head) { return text.rfind(head, 0) == 0; };

  // One corner 2.3 GPS sigmas from the fix (beyond the fix's say): refused, unless its facades in view are
  // explained (45 % and 400 px), the gimbal agreeing.
  OverheadPoseEvidence one = good;
  one.corner_inliers = 1;
  one.gps_offset_m = 7.0;
  EXPECT_TRUE(starts(reason(one), "too few corner correspondences: 1 corners agree")) << reason(one);
  one.facade_px_in_view = 1000;
  one.explained_facade_share = 0.5;
  const OverheadPoseDecision by_facades = DecideOverheadPose(one, o);
  EXPECT_TRUE(by_facades.accepted) << by_facades.reason;
  EXPECT_TRUE(by_facades.single_corner_with_facades);
  one.tilt_from_gimbal_deg = 0.7;  // beyond 3 x 0.2 deg
  EXPECT_FALSE(DecideOverheadPose(one, o).accepted);
  one.tilt_from_gimbal_deg = 0.1;
  one.gps_offset_m.reset();
  one.prior_dof = 1;
  EXPECT_FALSE(DecideOverheadPose(one, o).accepted);  // no GPS: never on one corner

  // No corner, wall tops in two directions, no facade in view: the GPS fix decides within 2 sigmas.
  OverheadPoseEvidence none = good;
  none.corner_inliers = 0;
  none.gps_offset_m = 5.0;  // 1.7 sigmas
  none.prior_chi2 = 3.0;
  const OverheadPoseDecision by_gps = DecideOverheadPose(none, o);
  EXPECT_TRUE(by_gps.accepted) << by_gps.reason;
  EXPECT_TRUE(by_gps.decided_by_gps);
  none.gps_offset_m = 7.0;  // 2.3 sigmas
  EXPECT_TRUE(starts(reason(none), "too few corner correspondences: 0 corners agree")) << reason(none);
  none.gps_offset_m = 5.0;
  none.gps_sigma_m = 5.0;  // 2 sigmas reach 10 m, beyond a roof look-alike's 8 m: a fix that coarse never decides
  EXPECT_FALSE(DecideOverheadPose(none, o).accepted);

  // Without GPS, 2 corners need 400 px of facades explained.
  OverheadPoseEvidence two = good;
  two.corner_inliers = 2;
  two.gps_offset_m.reset();
  two.prior_dof = 1;
  two.facade_px_in_view = 1350;
  two.explained_facade_share = 0.2;
  EXPECT_TRUE(starts(reason(two), "unconfirmed without GPS: 2 corners and 1350 px of facades in view, 270 px of them explained")) << reason(two);
  two.explained_facade_share = 0.4;
  EXPECT_TRUE(DecideOverheadPose(two, o).accepted) << reason(two);
  two.explained_facade_share = 0.1;  // below min_facade_share: unverified first
  EXPECT_TRUE(starts(reason(two), "unverified: image edges explain 10 % of the 1350 px of facade lines")) << reason(two);

  // On 2-3 corners the gimbal must agree too (3 x 0.2 deg); on 4 the corners decide.
  OverheadPoseEvidence tilted = good;
  tilted.corner_inliers = 2;
  tilted.tilt_from_gimbal_deg = 1.05;
  EXPECT_TRUE(starts(reason(tilted), "inconsistent with the gimbal: the pose on 2 corners has gravity 1.05 deg from the gimbal's (at most 0.60)"))
      << reason(tilted);
  tilted.tilt_from_gimbal_deg = 0.55;
  EXPECT_TRUE(DecideOverheadPose(tilted, o).accepted) << reason(tilted);
  tilted.tilt_from_gimbal_deg = 1.05;
  tilted.corner_inliers = 4;
  EXPECT_TRUE(DecideOverheadPose(tilted, o).accepted) << reason(tilted);
  OverheadLocalizerOptions no_tilt_check = o;
  no_tilt_check.few_corners_max_tilt_sigmas = 0;
  tilted.corner_inliers = 2;
  EXPECT_TRUE(DecideOverheadPose(tilted, no_tilt_check).accepted);

  // The wall tops in view explained, the shift, the priors, the RMS, the covariance.
  OverheadPoseEvidence e = good;
  e.explained_wall_share = 0.5;
  EXPECT_TRUE(starts(reason(e), "unverified: image edges explain 50 % of the wall tops")) << reason(e);
  e = good;
  e.refinement_shift_m = 6;
  EXPECT_TRUE(starts(reason(e), "refinement diverged")) << reason(e);
  e = good;
  e.prior_chi2 = 17;  // 3 dof, 0.999: 16.3
  EXPECT_TRUE(starts(reason(e), "inconsistent with the sensor priors: the refined camera is 2.0 m from the GPS fix")) << reason(e);
  e.corner_inliers = 1;  // on one corner the gate is the 95 % quantile (7.8) and comes after the corner rules
  e.facade_px_in_view = 1000;
  e.explained_facade_share = 0.5;
  e.prior_chi2 = 9;
  EXPECT_TRUE(starts(reason(e), "inconsistent with the sensor priors")) << reason(e);
  e = good;
  e.reprojection_rms_px = 3.5;
  EXPECT_TRUE(starts(reason(e), "reprojection RMS 3.50 px is too high")) << reason(e);
  e = good;
  e.corner_inliers = 2;
  e.reprojection_rms_px = 1.5;  // above 1 px, below 4 cm at 20 m depth (2.8 px): the map's accuracy allows it
  EXPECT_TRUE(DecideOverheadPose(e, o).accepted) << reason(e);
  e.corner_depth_m = 80;  // 4 cm at 80 m: 0.7 px, so the 1 px limit holds
  EXPECT_TRUE(starts(reason(e), "reprojection RMS 1.50 px is too high for a pose on 2 corners")) << reason(e);
  e = good;
  e.has_covariance = false;
  EXPECT_TRUE(starts(reason(e), "degenerate")) << reason(e);
  e = good;
  e.position_sigma_m = 0.8;  // above 0.75 m
  EXPECT_TRUE(starts(reason(e), "poorly constrained: position sigma 0.80 m (at most 0.75)")) << reason(e);
  e.position_sigma_m = 0.6;
  EXPECT_TRUE(DecideOverheadPose(e, o).accepted) << reason(e);
  OverheadLocalizerOptions no_limit;
  no_limit.max_position_sigma_m = 0;
  e.position_sigma_m = 5;
  EXPECT_TRUE(DecideOverheadPose(e, no_limit).accepted) << DecideOverheadPose(e, no_limit).reason;
  // Refused by the prior gate alone: marked, so that it rivals the photo's other poses; refused by the prior gate
  // and a later rule too: the prior gate's reason (the first that fails), not marked.
  e = good;
  e.prior_chi2 = 17;
  OverheadPoseDecision priors_only = DecideOverheadPose(e, o);
  EXPECT_FALSE(priors_only.accepted);
  EXPECT_TRUE(priors_only.refused_by_priors_only);
  EXPECT_TRUE(starts(priors_only.reason, "inconsistent with the sensor priors")) << priors_only.reason;
  e.position_sigma_m = 0.8;
  priors_only = DecideOverheadPose(e, o);
  EXPECT_FALSE(priors_only.refused_by_priors_only);
  EXPECT_TRUE(starts(priors_only.reason, "inconsistent with the sensor priors")) << priors_only.reason;
  EXPECT_FALSE(DecideOverheadPose(good, o).refused_by_priors_only);
}

// The choice among a photo's verified hypotheses: nadir poses at given camera centres, on given corners, with a
// 5 cm position sigma.
TEST(ChooseVerifiedPose, OnePoseOutranksOrAmbiguity) {
  const auto hypothesis = [](const Eigen::Vector3d& centre, int corners, bool localized) {
    LocalizationResult h;
    const Eigen::Matrix3d map_from_cam = NadirMapFromCam(0.3);
    h.cam_from_map = Rigid3d(map_from_cam.transpose(), -(map_from_cam.transpose() * centre));
    h.has_pose = true;
    h.localized = localized;
    h.status = localized ? "localized" : "not_localized";
    h.reason = localized ? "ok" : "too few corner correspondences";
    h.has_covariance = true;
    h.covariance.block<3, 3>(3, 3) = Eigen::Matrix3d::Identity() * 0.05 * 0.05;
    h.scores["corner_inliers"] = corners;
    h.scores["chamfer_mean_px"] = 1.0;
    return h;
  };
  const OverheadLocalizerOptions o;
  const Eigen::Vector3d here(10, 20, 60), there(93, 20, 60);
  // Only the second verifies: it is kept.
  LocalizationResult r = ChooseVerifiedPose({hypothesis(here, 1, false), hypothesis(there, 5, true)}, o);
  EXPECT_TRUE(r.localized);
  EXPECT_LT((r.CameraCentre() - there).norm(), 1e-9);
  EXPECT_EQ(r.scores.at("verified_hypotheses"), 2);
  // Two far apart on 2 and 3 corners: ambiguous, the first one's pose reported.
  r = ChooseVerifiedPose({hypothesis(here, 2, true), hypothesis(there, 3, true)}, o);
  EXPECT_FALSE(r.localized);
  EXPECT_EQ(r.reason.rfind("ambiguous: two chamfer minima 83.0 m apart both verify (2 and 3 corners", 0), 0u) << r.reason;
  EXPECT_DOUBLE_EQ(r.scores.at("second_minimum_distance_m"), 83.0);
  // 4 corners against 2: the 4 stand, in either order; 4 against 3 (less than twice): ambiguous; 5 against 4: both
  // stand on their own, ambiguous.
  for (const bool strong_first : {true, false}) {
    const LocalizationResult strong = hypothesis(there, 4, true), weak = hypothesis(here, 2, true);
    r = ChooseVerifiedPose(strong_first ? std::vector<LocalizationResult>{strong, weak} : std::vector<LocalizationResult>{weak, strong}, o);
    EXPECT_TRUE(r.localized) << r.reason;
    EXPECT_LT((r.CameraCentre() - there).norm(), 1e-9);
    EXPECT_EQ(r.scores.at("outranked_hypotheses"), 1);
  }
  EXPECT_FALSE(ChooseVerifiedPose({hypothesis(here, 3, true), hypothesis(there, 4, true)}, o).localized);
  EXPECT_FALSE(ChooseVerifiedPose({hypothesis(here, 4, true), hypothesis(there, 5, true)}, o).localized);
  OverheadLocalizerOptions off;
  off.outrank_corner_ratio = 0;
  EXPECT_FALSE(ChooseVerifiedPose({hypothesis(there, 4, true), hypothesis(here, 2, true)}, off).localized);
  // Two on 1 and 2 corners that the sensors tell apart: chi-square 6.0 + (0.55 / 0.2)^2 = 13.6 against 0.6 + 1.0, the
  // second stands; a difference under 9.21 stays ambiguous, and so does one without the sensors' scores.
  const auto with_sensors = [&](LocalizationResult h, double prior_chi2, double tilt_deg) {
    h.scores["prior_chi2"] = prior_chi2;
    h.scores["tilt_from_gimbal_deg"] = tilt_deg;
    return h;
  };
  r = ChooseVerifiedPose({with_sensors(hypothesis(here, 1, true), 6.0, 0.55), with_sensors(hypothesis(there, 2, true), 0.6, 0.2)}, o);
  EXPECT_TRUE(r.localized) << r.reason;
  EXPECT_LT((r.CameraCentre() - there).norm(), 1e-9);
  EXPECT_EQ(r.scores.at("outranked_by_priors_hypotheses"), 1);
  EXPECT_FALSE(ChooseVerifiedPose({with_sensors(hypothesis(here, 1, true), 6.0, 0.3), with_sensors(hypothesis(there, 2, true), 0.6, 0.2)}, o).localized);
  EXPECT_FALSE(ChooseVerifiedPose({hypothesis(here, 1, true), with_sensors(hypothesis(there, 2, true), 0.6, 0.2)}, o).localized);
  OverheadLocalizerOptions no_odds;
  no_odds.outrank_prior_chi2 = 0;
  EXPECT_FALSE(ChooseVerifiedPose({with_sensors(hypothesis(here, 1, true), 6.0, 0.55), with_sensors(hypothesis(there, 2, true), 0.6, 0.2)}, no_odds).localized);
  // Two minima that refined 0.1 m apart (within 4 x hypot(5 cm, 5 cm)): one pose, the one on more corners.
  r = ChooseVerifiedPose({hypothesis(here, 3, true), hypothesis(here + Eigen::Vector3d(0.1, 0, 0), 5, true)}, o);
  EXPECT_TRUE(r.localized);
  EXPECT_EQ(r.scores.at("corner_inliers"), 5);
  EXPECT_EQ(r.scores.at("same_pose_hypotheses"), 1);
  // A pose on no corner that the sensors admitted, against one 4.4 m away on one corner at a lower chamfer cost that
  // the prior gate alone refused (low survey photo 59: that one the truth, its GPS fix 2.9 sigmas off): ambiguous.
  const Eigen::Vector3d near(14.4, 20, 60);
  const auto rival = [&](int corners, double chamfer_px, bool by_priors_only) {
    LocalizationResult h = hypothesis(near, corners, false);
    h.reason = "inconsistent with the sensor priors: the refined camera is 8.7 m from the GPS fix";
    h.scores["chamfer_mean_px"] = chamfer_px;
    if (by_priors_only) h.scores["refused_by_priors_only"] = 1;
    return h;
  };
  LocalizationResult weak = hypothesis(here, 0, true);
  weak.scores["chamfer_mean_px"] = 3.1;
  for (const bool rival_first : {true, false}) {
    r = ChooseVerifiedPose(rival_first ? std::vector<LocalizationResult>{rival(1, 1.5, true), weak} : std::vector<LocalizationResult>{weak, rival(1, 1.5, true)}, o);
    EXPECT_FALSE(r.localized);
    EXPECT_EQ(r.reason.rfind("ambiguous: the pose on 0 corners (chamfer 3.10 px) lies 4.4 m from one on 1 corners that fits the photo better (chamfer 1.50 px) but "
                             "is inconsistent with the sensor priors",
                             0),
              0u)
        << r.reason;
    EXPECT_LT((r.CameraCentre() - here).norm(), 1e-9);  // the rejected pose is the one the sensors admitted
    EXPECT_NEAR(r.scores.at("rival_distance_m"), 4.4, 1e-9);
  }
  // The rival refused by another rule too, fitting worse (as many corners or more at a higher cost, or fewer at a
  // lower one: low seed 12 photo 20, the truth on 1 corner at 2.85 px, a rival on 2 at 3.94 px), the kept pose
  // on min_corners corners, the rule off, or the rival the same pose (within 4 sigmas): the sensors' pose stands.
  EXPECT_TRUE(ChooseVerifiedPose({weak, rival(1, 1.5, false)}, o).localized);
  EXPECT_TRUE(ChooseVerifiedPose({weak, rival(0, 3.5, true)}, o).localized);
  EXPECT_TRUE(ChooseVerifiedPose({weak, rival(2, 3.5, true)}, o).localized);
  EXPECT_FALSE(ChooseVerifiedPose({weak, rival(0, 2.5, true)}, o).localized);
  LocalizationResult one_corner = weak;
  one_corner.scores["corner_inliers"] = 1;
  EXPECT_TRUE(ChooseVerifiedPose({one_corner, rival(0, 1.0, true)}, o).localized);
  LocalizationResult strong = hypothesis(here, 4, true);
  strong.scores["chamfer_mean_px"] = 3.1;
  EXPECT_TRUE(ChooseVerifiedPose({strong, rival(5, 1.5, true)}, o).localized);
  OverheadLocalizerOptions sensors_decide;
  sensors_decide.rivals_refused_by_priors = false;
  EXPECT_TRUE(ChooseVerifiedPose({weak, rival(1, 1.5, true)}, sensors_decide).localized);
  LocalizationResult same = rival(1, 1.5, true);
  same.cam_from_map = weak.cam_from_map * Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.1, 0, 0));
  EXPECT_TRUE(ChooseVerifiedPose({weak, same}, o).localized);
  // None verifies: the first is reported.
  r = ChooseVerifiedPose({hypothesis(here, 1, false), hypothesis(there, 0, false)}, o);
  EXPECT_FALSE(r.localized);
  EXPECT_LT((r.CameraCentre() - here).norm(), 1e-9);
  EXPECT_THROW(ChooseVerifiedPose({}, o), std::invalid_argument);
}

TEST(OverheadLocalizer, RecoversAKnownPoseFromProjectedWallTops) {
  for (const auto& [yaw, tilt] : std::vector<std::pair<double, double>>{{35, 0}, {200, 3}, {290, 5}}) {
    const Scene s = MakeScene(yaw, tilt);
    std::mt19937 rng(11);
    const ImageLines lines = ProjectLines(s, rng);
    OverheadPrior prior;
    prior.camera_z_m = 80.4;  // 0.4 m off
    prior.camera_z_sigma_m = 1.0;
    prior.position_xy = Eigen::Vector2d(-2 + 6, 3 - 4);  // 7 m off
    prior.position_sigma_m = 5;
    const Eigen::Matrix3d truth = s.cam_from_map.rotation.toRotationMatrix().transpose();
    prior.map_from_cam_attitude = Eigen::AngleAxisd(DegToRad(4), Eigen::Vector3d::UnitZ()).toRotationMatrix() * truth;  // yaw 4 deg off
    prior.has_yaw = true;
    prior.yaw_sigma_deg = 5;
    const OverheadLocalizer loc(s.map, OverheadLocalizerOptions());
    const LocalizationResult r = loc.Localize(lines, s.camera, prior);
    ASSERT_TRUE(r.localized) << "yaw " << yaw << " tilt " << tilt << ": " << r.reason;
    EXPECT_LT((r.CameraCentre() - Eigen::Vector3d(-2, 3, 80)).norm(), 0.1) << "yaw " << yaw;  // 1 px = 5.7 cm here
    EXPECT_LT(RadToDeg(RotationAngleBetween(r.cam_from_map.rotation, s.cam_from_map.rotation)), 0.05) << "yaw " << yaw;
    EXPECT_TRUE(r.has_covariance);
    EXPECT_LT(r.reprojection_rms_px, 1.0);
  }
}

// A camera file whose focal length is 3 % short (1358 px for 1400): the wall tops at 12 and 24 m lie at different
// depths, so the bundle adjustment tells the focal from the height. With refine_focal the focal comes back within
// 0.3 % and the pose within 0.1 m, the result carrying the adjusted camera (the corners associated with the focal
// of the round before: with the camera file's, none associated); with it fixed the camera lands 1.8 m low, refused
// by the altitude's prior gate.
TEST(OverheadLocalizer, RefineFocalRecoversAFocalLengthAFewPerCentOff) {
  constexpr double kFocalShare = 0.97;
  const Scene s = MakeScene(35, 2);
  std::mt19937 rng(11);
  const ImageLines lines = ProjectLines(s, rng);
  const Camera short_focal = Camera::Create(CameraModelId::kSimplePinhole, 1400 * kFocalShare, 2000, 1500);
  OverheadPrior prior = MakePrior(s, 80.1, Eigen::Vector2d(1, 2), 2);
  prior.camera_z_sigma_m = 0.3;
  OverheadLocalizerOptions o;
  o.refine_focal = true;
  const LocalizationResult r = OverheadLocalizer(s.map, o).Localize(lines, short_focal, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  ASSERT_TRUE(r.estimated_camera.has_value());
  EXPECT_NEAR(r.estimated_camera->MeanFocalLength(), 1400, 0.003 * 1400);
  EXPECT_NEAR(r.scores.at("focal_factor"), 1 / kFocalShare, 0.003);
  ExpectAtTruth(r, s, Eigen::Vector3d(-2, 3, 80));
  EXPECT_LT(r.reprojection_rms_px, 1.0);
  const LocalizationResult fixed = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, short_focal, prior);
  EXPECT_FALSE(fixed.estimated_camera.has_value());
  EXPECT_EQ(fixed.scores.count("focal_factor"), 0u);
  EXPECT_FALSE(fixed.localized);
  EXPECT_GT((fixed.CameraCentre() - Eigen::Vector3d(-2, 3, 80)).norm(), 1.0);
  // The right focal refines to itself.
  const LocalizationResult right = OverheadLocalizer(s.map, o).Localize(lines, s.camera, prior);
  ASSERT_TRUE(right.localized) << right.reason;
  EXPECT_NEAR(right.scores.at("focal_factor"), 1.0, 0.003);
  // 1 % short (fixed, the prior gate admits a pose 0.6 m low with a 6 cm sigma: the covariance knows nothing of the
  // focal's error, the README's limits): refined, at the truth.
  const Camera one_per_cent = Camera::Create(CameraModelId::kSimplePinhole, 1400 * 0.99, 2000, 1500);
  const LocalizationResult refined = OverheadLocalizer(s.map, o).Localize(lines, one_per_cent, prior);
  ASSERT_TRUE(refined.localized) << refined.reason;
  ExpectAtTruth(refined, s, Eigen::Vector3d(-2, 3, 80));
  // The focal known to 2 % (the prior's focal_sigma_rel): adjusted with that prior, the same; with the right focal
  // the height's variance grows, its marginal over the focal, against the focal held exact.
  OverheadPrior known = prior;
  known.focal_sigma_rel = 0.02;
  const OverheadLocalizerOptions defaults;
  const LocalizationResult with_prior = OverheadLocalizer(s.map, defaults).Localize(lines, one_per_cent, known);
  ASSERT_TRUE(with_prior.localized) << with_prior.reason;
  ExpectAtTruth(with_prior, s, Eigen::Vector3d(-2, 3, 80));
  EXPECT_NEAR(with_prior.scores.at("focal_factor"), 1 / 0.99, 0.003);
  EXPECT_GT(with_prior.scores.at("focal_sigma_rel"), 0);
  EXPECT_LT(with_prior.scores.at("focal_sigma_rel"), 0.01);
  const LocalizationResult exact = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, s.camera, prior);
  const LocalizationResult marginal = OverheadLocalizer(s.map, defaults).Localize(lines, s.camera, known);
  ASSERT_TRUE(exact.localized && marginal.localized) << exact.reason << " / " << marginal.reason;
  EXPECT_GT(marginal.covariance(5, 5), 1.5 * exact.covariance(5, 5));
  known.focal_sigma_rel = -0.1;
  EXPECT_THROW(OverheadLocalizer(s.map, defaults).Localize(lines, s.camera, known), InputError);
}

// The altitude prior keeps its own sigma in the reported covariance: the height's precision with it is the image's
// alone plus 1 / sigma^2 (exact for a prior on the height only), whatever the image residuals' RMS in px. (The whole
// covariance scaled by the residual variance scaled the prior too: 0.3 m held the height as 0.3 m x RMS px.)
TEST(OverheadLocalizer, CovarianceKeepsThePriorsSigmas) {
  const Scene s = MakeScene(35, 0);
  std::mt19937 rng(11);
  const ImageLines lines = ProjectLines(s, rng);
  const auto height_variance = [&](double altitude_sigma_m, double map_sigma_m) {
    OverheadPrior prior = MakePrior(s, 80.0, Eigen::Vector2d(4, -1), 0);
    prior.camera_z_sigma_m = altitude_sigma_m;
    OverheadLocalizerOptions o;
    o.map_sigma_m = map_sigma_m;
    o.jackknife_covariance = false;  // the model's covariance (the jackknife's widening: JackknifeSeesAWrongCorrespondence)
    const LocalizationResult r = OverheadLocalizer(s.map, o).Localize(lines, s.camera, prior);
    EXPECT_TRUE(r.localized) << r.reason;
    EXPECT_TRUE(r.has_covariance);
    return r.covariance(5, 5);  // camera z, m^2
  };
  // Image residuals only: the image holds the height to 4 mm, and a prior about as precise (the true altitude, 1 cm,
  // the floor of a stated altitude sigma) shows its weight.
  const double image_only = height_variance(1000.0, 0), with_prior = height_variance(0.01, 0);
  ASSERT_GT(image_only, 0);
  const double expected = 1.0 / image_only + 1.0 / (0.01 * 0.01);
  EXPECT_NEAR(1.0 / with_prior, expected, 0.1 * expected) << "image-only sigma " << std::sqrt(image_only) << " m";
  // The map's accuracy (map_sigma_m, 3 cm by default) adds to every image residual: the image's own height variance
  // grows, and the prior's weight stays its own.
  const double with_map = height_variance(1000.0, 0.03), with_map_and_prior = height_variance(0.01, 0.03);
  EXPECT_GT(with_map, 2 * image_only);
  const double expected_map = 1.0 / with_map + 1.0 / (0.01 * 0.01);
  EXPECT_NEAR(1.0 / with_map_and_prior, expected_map, 0.1 * expected_map);
}

// Chamfer minima counted distinct 1 cm apart (ambiguity_distance_m): several of them refine to the one true pose,
// which is that pose (same_pose_hypotheses), not an ambiguity between two.
TEST(OverheadLocalizer, MinimaThatRefineToOnePoseAreThatPose) {
  const Scene s = MakeScene(35, 0);
  std::mt19937 rng(11);
  const ImageLines lines = ProjectLines(s, rng);
  const OverheadPrior prior = MakePrior(s, 80.4, Eigen::Vector2d(4, -1), 4);
  OverheadLocalizerOptions o;
  o.ambiguity_distance_m = 0.01;
  o.verify_hypotheses = 10;
  o.verify_cost_margin = 10;
  o.verify_cost_margin_px = 10;
  const LocalizationResult r = OverheadLocalizer(s.map, o).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  EXPECT_GE(r.scores.at("verified_hypotheses"), 2);
  ASSERT_TRUE(r.scores.count("same_pose_hypotheses"));
  EXPECT_GE(r.scores.at("same_pose_hypotheses"), 1);
  EXPECT_LT((r.CameraCentre() - Eigen::Vector3d(-2, 3, 80)).norm(), 0.1);
}

// No GPS over a map 500 m wide, the camera 17 m above the highest roof: the coarse grid's cell cap puts its step
// (0.92 m, 33 working px) beyond the chamfer's basin, so it runs on a pyramid level of the target; the rotation
// hypotheses come from tiles of the map too.
TEST(OverheadLocalizer, WholeMapSearchAtLowAltitude) {
  const Eigen::Vector3d centre(14, -12, 41);
  const Scene s = MakeScene(60, 2, centre, true);
  std::mt19937 rng(5);
  const ImageLines lines = ProjectLines(s, rng);
  const OverheadPrior prior = MakePrior(s, 41.5, std::nullopt, 3);  // no GPS; the altitude 0.5 m off
  // Truncated at 10 px (half the default), the chamfer's basins are narrower than the capped step, as fragmented
  // edges and clutter make them on real photos: without the pyramid the grid misses the truth here (checked).
  OverheadLocalizerOptions o;
  o.fdcm.truncation_px = 10;
  const LocalizationResult r = OverheadLocalizer(s.map, o).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  EXPECT_GT(r.scores.at("coarse_pyramid_factor"), 2.0);
  EXPECT_GT(r.scores.at("rotation_tiles"), 1);
  EXPECT_LT((r.CameraCentre() - centre).norm(), 0.1);
  EXPECT_LT(RadToDeg(RotationAngleBetween(r.cam_from_map.rotation, s.cam_from_map.rotation)), 0.05);
}

// The camera 6 m above a roof near one of its corners: one corner and its two walls in view, every wall facing away
// (no facade in view). Only the GPS fix separates that from a clean corner inside another roof: within
// gps_decides_max_sigmas of the fix it localizes, farther (still inside the prior gate) it is refused.
TEST(OverheadLocalizer, OneCornerOverTheRoofByTheGpsFix) {
  const Eigen::Matrix2d rot = Eigen::Rotation2Dd(0.1).toRotationMatrix();
  const Eigen::Vector2d xy = Eigen::Vector2d(-30, -20) + rot * Eigen::Vector2d(2.5, 2.0);
  const Eigen::Vector3d centre(xy.x(), xy.y(), 30);
  const Scene s = MakeScene(40, 1, centre);
  std::mt19937 rng(3);
  const ImageLines lines = ProjectLines(s, rng, true);
  const OverheadPrior prior = MakePrior(s, 30.2, Eigen::Vector2d(xy + Eigen::Vector2d(2, -1.5)), 1);  // the fix 2.5 m off: 0.83 sigma
  const OverheadLocalizer loc(s.map, OverheadLocalizerOptions());
  const LocalizationResult r = loc.Localize(lines, s.camera, prior);
  ASSERT_TRUE(DecidedByTheFix(r, 1)) << r.reason;
  EXPECT_LT(r.scores.at("facade_px_in_view"), 400);
  EXPECT_LT((r.CameraCentre() - centre).norm(), 0.1);
  // The rule off: refused on its one corner.
  ExpectRefusedWithoutTheFix(s, lines, prior, "too few corner correspondences: 1 corners");
  // A fix of 10 m sigma (2 sigmas: 20 m, beyond the look-alikes inside roofs) never decides.
  OverheadPrior coarse = prior;
  coarse.position_sigma_m = 10;
  EXPECT_FALSE(loc.Localize(lines, s.camera, coarse).localized);
  // The fix 2.5 sigmas off (7.5 m; the prior gate passes it, chi-square 6.3 of 16.3): refused too.
  OverheadPrior far = prior;
  far.position_xy = xy + Eigen::Vector2d(6, -4.5);
  const LocalizationResult r_far = loc.Localize(lines, s.camera, far);
  EXPECT_FALSE(r_far.localized);
  EXPECT_NE(r_far.reason.find("too few corner correspondences"), std::string::npos) << r_far.reason;
}

// The camera 16 m over the gap between two buildings turned 23 deg apart: a wall of each crosses the frame, every
// corner at their tops is out of it (6 m and more) and their facades are in view. No corner agrees; the wall tops
// in two directions (52 deg apart) fix the pose, the facades agree and the GPS fix decides (gps_decides_max_sigmas).
TEST(OverheadLocalizer, NoCornerInViewTwoWallsByTheGpsFix) {
  const Eigen::Vector3d centre(140, 15, 40);
  Scene s = MakeScene(0, 1, centre);
  AddBox(s, {100, 0}, 30, 30, 0, 1);
  AddBox(s, {138, 0}, 30, 30, -0.9, 1);
  std::mt19937 rng(4);
  const ImageLines lines = InFrame(ProjectLines(s, rng, true));
  const Eigen::Vector2d xy = centre.head<2>();
  const OverheadPrior prior = MakePrior(s, 40.3, Eigen::Vector2d(xy + Eigen::Vector2d(2.5, -2)), 2);  // 3.2 m off: 1.07 sigmas
  const OverheadLocalizer loc(s.map, OverheadLocalizerOptions());
  const LocalizationResult r = loc.Localize(lines, s.camera, prior);
  ASSERT_TRUE(DecidedByTheFix(r, 0)) << r.reason;
  EXPECT_GE(r.scores.at("line_direction_spread"), 0.2);
  EXPECT_GE(r.scores.at("facade_px_in_view"), 400);
  EXPECT_GE(r.scores.at("explained_facade_share"), 0.15);
  ExpectAtTruth(r, s, centre);
  // The rule off: refused on no corner.
  ExpectRefusedWithoutTheFix(s, lines, prior, "too few corner correspondences: 0 corners");
  // The gimbal 1 deg off gravity: the lines hold the pose (right here), 0.98 deg from the gimbal's gravity, and a
  // decision by the fix needs all the sensors to agree: refused. Without the tilt check it localizes, as it does
  // when the gimbal is stated as the 0.5 deg one it is.
  OverheadPrior tilted = prior;
  tilted.map_from_cam_attitude = Eigen::AngleAxisd(DegToRad(1.0), Eigen::Vector3d::UnitX()).toRotationMatrix() * *prior.map_from_cam_attitude;
  const LocalizationResult r_tilted = loc.Localize(lines, s.camera, tilted);
  EXPECT_FALSE(r_tilted.localized);
  OverheadLocalizerOptions no_tilt_check;
  no_tilt_check.gps_decides_max_tilt_sigmas = 0;
  no_tilt_check.few_corners_max_tilt_sigmas = 0;  // the gate of every pose on few corners, too
  const LocalizationResult r_unchecked = OverheadLocalizer(s.map, no_tilt_check).Localize(lines, s.camera, tilted);
  ASSERT_TRUE(r_unchecked.localized) << r_unchecked.reason;
  EXPECT_GT(r_unchecked.scores.at("tilt_from_gimbal_deg"), 0.6);
  OverheadLocalizerOptions loose;
  loose.tilt_sigma_deg = 0.5;
  const LocalizationResult r_loose = OverheadLocalizer(s.map, loose).Localize(lines, s.camera, tilted);
  ASSERT_TRUE(r_loose.localized) << r_loose.reason;
  EXPECT_LT((r_loose.CameraCentre() - centre).norm(), 0.15);
  // The fix 1.8 sigmas off and the altitude 2.3 (the lines keep the camera near its true height): the priors'
  // chi-square, about 8.5 of 3 dof, is inside the 0.999 gate of poses on corners (16.3) but outside the 0.95 one
  // (7.8) of a pose that the fix decides.
  OverheadPrior high = prior;
  high.position_xy = xy + Eigen::Vector2d(4.2, -3.4);
  high.camera_z_m = 42.3;
  const LocalizationResult r_high = loc.Localize(lines, s.camera, high);
  EXPECT_FALSE(r_high.localized);
  EXPECT_NE(r_high.reason.find("inconsistent with the sensor priors"), std::string::npos) << r_high.reason;
  OverheadLocalizerOptions one_gate;
  one_gate.few_corner_prior_gate_probability = 0;
  const LocalizationResult r_one_gate = OverheadLocalizer(s.map, one_gate).Localize(lines, s.camera, high);
  ASSERT_TRUE(r_one_gate.localized) << r_one_gate.reason;
  EXPECT_GT(r_one_gate.scores.at("prior_chi2"), ChiSquareQuantile(3, 0.95));
  EXPECT_LT((r_one_gate.CameraCentre() - centre).norm(), 0.3);
}

// MakeScene's buildings and a w x h m box from corner `o`, turned by 0.2 rad, at the high level (24 m); the camera
// 40 m high (1 deg tilted, yaw 10 deg) over `in_box` (box frame, metres): `centre`.
struct BoxView {
  Eigen::Vector2d o;
  Eigen::Matrix2d r;  // box frame to map
  Eigen::Vector3d centre;
  Scene s;
};
BoxView ViewOfABox(const Eigen::Vector2d& o, double w, double h, const Eigen::Vector2d& in_box) {
  BoxView v;
  v.o = o;
  v.r = Eigen::Rotation2Dd(0.2).toRotationMatrix();
  const Eigen::Vector2d xy = o + v.r * in_box;
  v.centre = Eigen::Vector3d(xy.x(), xy.y(), 40);
  v.s = MakeScene(10, 1, v.centre);
  AddBox(v.s, o, w, h, 0.2, 1);
  return v;
}

// Without a GPS fix the whole map is searched: a camera over a roof near its end wall sees the wall's two corners, the
// walls running away from them, and no facade (it is inside the outline). Any roof of that height and width at that
// orientation would show the same (photos of one low scene localized on another scene's map, on 2 corners): refused,
// and localized with the rule off (this map holds no look-alike).
TEST(OverheadLocalizer, TwoCornersWithoutGpsNeedFacades) {
  const BoxView v = ViewOfABox({200, 0}, 16, 40, {8, 6});
  const Scene& s = v.s;
  const Eigen::Vector3d& centre = v.centre;
  std::mt19937 rng(5);
  const ImageLines lines = InFrame(ProjectLines(s, rng, true));
  const OverheadPrior prior = MakePrior(s, 40.3, std::nullopt, 2);
  const LocalizationResult r_default = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, s.camera, prior);
  EXPECT_FALSE(r_default.localized);
  EXPECT_NE(r_default.reason.find("unconfirmed without GPS: 2 corners"), std::string::npos) << r_default.reason;
  OverheadLocalizerOptions any_roof;
  any_roof.no_gps_few_corners_need_facades = false;
  const LocalizationResult r_any = OverheadLocalizer(s.map, any_roof).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r_any.localized) << r_any.reason;
  EXPECT_EQ(r_any.scores.at("corner_inliers"), 2);
  EXPECT_LT(r_any.scores.at("facade_px_in_view"), 400);
  ExpectAtTruth(r_any, s, centre);
}

// The camera 16 m over a 16 x 10 m roof, its four corners in view; 60 m away a 16 x 40 m roof of the same
// orientation and height, whose end wall's two corners fit two of them (its long walls run on where the photo shows
// nothing). With a coarse GPS fix both verify; the pose on four corners outranks the one on two
// (outrank_corner_ratio), with the rule off the photo is ambiguous.
TEST(OverheadLocalizer, APoseOnFourCornersOutranksALookAlikeOnTwo) {
  BoxView v = ViewOfABox({200, 0}, 16, 10, {8, 5});
  AddBox(v.s, {200, 60}, 16, 40, 0.2, 1);
  const Scene& s = v.s;
  const Eigen::Vector3d& centre = v.centre;
  std::mt19937 rng(5);
  const ImageLines lines = InFrame(ProjectLines(s, rng));
  OverheadPrior prior = MakePrior(s, 40.3, Eigen::Vector2d(200, 30), 2);
  prior.position_sigma_m = 20;
  OverheadLocalizerOptions o_off;
  o_off.outrank_corner_ratio = 0;
  o_off.verify_cost_margin = 10;
  o_off.verify_cost_margin_px = 10;
  o_off.verify_hypotheses = 10;
  const LocalizationResult r_off = OverheadLocalizer(s.map, o_off).Localize(lines, s.camera, prior);
  EXPECT_FALSE(r_off.localized);
  EXPECT_NE(r_off.reason.find("ambiguous"), std::string::npos) << r_off.reason;
  OverheadLocalizerOptions o_on = o_off;
  o_on.outrank_corner_ratio = OverheadLocalizerOptions().outrank_corner_ratio;
  const LocalizationResult r_on = OverheadLocalizer(s.map, o_on).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r_on.localized) << r_on.reason;
  EXPECT_EQ(r_on.scores.at("corner_inliers"), 4);
  EXPECT_GE(r_on.scores.at("outranked_hypotheses"), 1);
  ExpectAtTruth(r_on, s, centre);
}

// As TwoCornersWithoutGpsNeedFacades with a 14 x 40 m building and the camera 4 m outside its end wall: the wall's
// facade is in view (1350 px), but the photo shows only a piece of its foot, past min_facade_share and less than
// 400 px (a facade the edges do not explain is no evidence: a look-alike roof predicts one as well). With the whole
// facade in the photo it localizes.
TEST(OverheadLocalizer, TwoCornersWithoutGpsNeedTheirFacadesExplained) {
  const BoxView v = ViewOfABox({200, 0}, 14, 40, {7, -4});
  const Scene& s = v.s;
  const Eigen::Vector3d& centre = v.centre;
  const Eigen::Vector2d& o = v.o;
  const Eigen::Matrix2d& r = v.r;
  const OverheadPrior prior = MakePrior(s, 40.3, std::nullopt, 2);
  std::mt19937 rng(5), rng2(5);
  const ImageLines tops = ProjectLines(s, rng, false), all = ProjectLines(s, rng2, true);
  // The wall tops and the middle half of the facade's foot line only (its vertical edges and the rest of its foot
  // unseen, as against a ground of the facade's colour).
  ImageLines part_foot = tops;
  const auto foot_a = s.camera.Project(s.cam_from_map * Eigen::Vector3d(o.x(), o.y(), 0));
  const Eigen::Vector2d end = o + r * Eigen::Vector2d(14, 0);
  const auto foot_b = s.camera.Project(s.cam_from_map * Eigen::Vector3d(end.x(), end.y(), 0));
  ASSERT_TRUE(foot_a && foot_b);
  part_foot.segments.push_back({*foot_a + 0.25 * (*foot_b - *foot_a), *foot_a + 0.75 * (*foot_b - *foot_a)});
  const LocalizationResult r_edges = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(InFrame(part_foot), s.camera, prior);
  EXPECT_FALSE(r_edges.localized);
  EXPECT_NE(r_edges.reason.find("unconfirmed without GPS: 2 corners"), std::string::npos) << r_edges.reason;
  ASSERT_TRUE(r_edges.scores.count("facade_px_in_view") && r_edges.scores.count("explained_facade_share"));
  const double in_view = r_edges.scores.at("facade_px_in_view"), explained = in_view * r_edges.scores.at("explained_facade_share");
  EXPECT_GE(in_view, 400);
  EXPECT_GE(explained, 0.15 * in_view);  // past min_facade_share: only the explained length refuses it
  EXPECT_LT(explained, 400);
  const LocalizationResult r_facade = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(InFrame(all), s.camera, prior);
  ASSERT_TRUE(r_facade.localized) << r_facade.reason;
  EXPECT_EQ(r_facade.scores.at("corner_inliers"), 2);
  ExpectAtTruth(r_facade, s, centre);
}

// The camera 16 m over a 16 x 10 m roof, its four corners in view; the photo's segments of each wall top: its middle
// half, and at each corner a short piece (15 % of the wall) whose end at the corner lies 5 px off the wall's line,
// as a line detector draws an edge where the contrast along it changes. No two pieces meet within 6 px of a corner:
// by pairs of segments no corner agrees; the lines fitted to each wall's segments meet at the corners, where a piece
// of each ends, and all four agree.
TEST(OverheadLocalizer, CornersWhereTheFittedWallLinesMeet) {
  const BoxView v = ViewOfABox({200, 0}, 16, 10, {8, 5});
  const Scene& s = v.s;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.3);
  ImageLines lines;
  lines.width = s.camera.width;
  lines.height = s.camera.height;
  for (const LevelSegment& seg : s.map.segments) {
    const double z = s.map.levels[static_cast<size_t>(seg.level_id)].z_m;
    const auto pa = s.camera.Project(s.cam_from_map * Eigen::Vector3d(seg.a.x(), seg.a.y(), z));
    const auto pb = s.camera.Project(s.cam_from_map * Eigen::Vector3d(seg.b.x(), seg.b.y(), z));
    if (!pa || !pb) continue;
    const Eigen::Vector2d d = *pb - *pa;
    Eigen::Vector2d n(-d.y(), d.x());
    n.normalize();
    const auto jitter = [&]() { return Eigen::Vector2d(noise(rng), noise(rng)); };
    lines.segments.push_back({*pa + 0.25 * d + jitter(), *pa + 0.75 * d + jitter()});
    lines.segments.push_back({*pa + 5 * n, *pa + 0.15 * d});
    lines.segments.push_back({*pb + 5 * n, *pb - 0.15 * d});
  }
  for (const Segment2d& c : Clutter(150, lines.width, lines.height, rng)) lines.segments.push_back(c);
  lines = InFrame(lines);
  const Eigen::Vector2d gps = v.centre.head<2>() + Eigen::Vector2d(1.0, -1.5);
  const OverheadPrior prior = MakePrior(s, 40.3, gps, 2);
  OverheadLocalizerOptions pairs;
  pairs.fitted_line_corners = false;
  const LocalizationResult r_pairs = OverheadLocalizer(s.map, pairs).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r_pairs.scores.count("corner_inliers")) << r_pairs.reason;
  EXPECT_EQ(r_pairs.scores.at("corner_inliers"), 0) << r_pairs.reason;
  const LocalizationResult r = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  EXPECT_EQ(r.scores.at("corner_inliers"), 4);
  ExpectAtTruth(r, s, v.centre);
}

// The camera 16 m over a 16 x 10 m roof whose walls rise to 24.8 m, their level's 24 m (the outlines say so): at the
// level's scale the roof's outline is 5 % too small (35 px at the photo's edges), at the walls' own tops it fits
// (chamfer 5.8 against 0.6 px; at the levels' minimum no corner agrees and the photo is refused).
TEST(OverheadLocalizer, TheChamferSearchPlacesWallTopsAtTheirOwnHeights) {
  BoxView v = ViewOfABox({200, 0}, 16, 10, {8, 5});
  Scene& s = v.s;
  const size_t n = s.map.segments.size();
  for (size_t i = n - 4; i < n; ++i) {
    const LevelSegment& w = s.map.segments[i];
    s.map.outlines.push_back(PlaneOutline{w.plane_id, 1.0, {{w.a.x(), w.a.y(), 0}, {w.b.x(), w.b.y(), 0}, {w.b.x(), w.b.y(), 24.8}, {w.a.x(), w.a.y(), 24.8}}});
  }
  std::mt19937 rng(4);
  s.map.levels[1].z_m = 24.8;  // the photo: the walls at their tops
  const ImageLines lines = InFrame(ProjectLines(s, rng));
  s.map.levels[1].z_m = 24.0;
  const OverheadPrior prior = MakePrior(s, 40.3, v.centre.head<2>() + Eigen::Vector2d(1.0, -1.5), 2);
  OverheadLocalizerOptions at_levels;
  at_levels.search_wall_top_heights = false;
  const LocalizationResult r_levels = OverheadLocalizer(s.map, at_levels).Localize(lines, s.camera, prior);
  const LocalizationResult r_tops = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r_levels.scores.count("chamfer_mean_px") && r_tops.scores.count("chamfer_mean_px"));
  EXPECT_LT(r_tops.scores.at("chamfer_mean_px"), 0.5 * r_levels.scores.at("chamfer_mean_px"));
  ASSERT_TRUE(r_tops.localized) << r_tops.reason;
  EXPECT_EQ(r_tops.scores.at("corner_inliers"), 4);
  ExpectAtTruth(r_tops, s, v.centre);
}

// A 14 x 40 m building seen at its end, the camera 16 m over its 24 m roof and 1.5 m outside the end wall, whose
// facade is in view: the photo shows the long walls' tops, the end wall's foot and vertical edges, and of its top only
// the middle 30 % (a roof edge the colour of its facade). The chamfer puts the end wall's top on its foot's edge, the
// refinement stays there (0.9 m off, every facade line unexplained: refused); refined again from where the feet go to
// their tops' edge, the pose is the truth, its facades explained (localized by the GPS fix: no corner in the photo).
TEST(OverheadLocalizer, ATopOnItsFacadesFootIsRefinedAgain) {
  const BoxView v = ViewOfABox({200, 0}, 14, 40, {7, -1.5});
  const Scene& s = v.s;
  const auto project = [&](const Eigen::Vector2d& xy, double z) { return *s.camera.Project(s.cam_from_map * Eigen::Vector3d(xy.x(), xy.y(), z)); };
  ImageLines lines;
  lines.width = s.camera.width;
  lines.height = s.camera.height;
  const Eigen::Vector2d c0 = v.o, c1 = v.o + v.r * Eigen::Vector2d(14, 0), c2 = v.o + v.r * Eigen::Vector2d(14, 40), c3 = v.o + v.r * Eigen::Vector2d(0, 40);
  lines.segments.push_back({project(c1, 24), project(c2, 24)});
  lines.segments.push_back({project(c0, 24), project(c3, 24)});
  lines.segments.push_back({project(c0 + 0.02 * (c1 - c0), 0), project(c0 + 0.98 * (c1 - c0), 0)});
  lines.segments.push_back({project(c0 + 0.35 * (c1 - c0), 24), project(c0 + 0.65 * (c1 - c0), 24)});
  lines.segments.push_back({project(c0, 0.5), project(c0, 23.5)});
  lines.segments.push_back({project(c1, 0.5), project(c1, 23.5)});
  std::mt19937 rng(2);
  for (const Segment2d& g : Clutter(150, lines.width, lines.height, rng)) lines.segments.push_back(g);
  lines = InFrame(lines);
  const OverheadPrior prior = MakePrior(s, 40.3, v.centre.head<2>() + Eigen::Vector2d(1, -1), 2);
  OverheadLocalizerOptions once;
  once.facade_shift_retry = false;
  const LocalizationResult r_once = OverheadLocalizer(s.map, once).Localize(lines, s.camera, prior);
  EXPECT_FALSE(r_once.localized);
  EXPECT_NE(r_once.reason.find("too few corner correspondences"), std::string::npos) << r_once.reason;
  ASSERT_TRUE(r_once.has_pose);
  EXPECT_GT((r_once.CameraCentre() - v.centre).norm(), 0.5);
  ASSERT_TRUE(r_once.scores.count("explained_facade_share"));
  EXPECT_LT(r_once.scores.at("explained_facade_share"), 0.15);
  const LocalizationResult r = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  EXPECT_GT(r.scores.at("facade_shift_m"), 0.5);
  EXPECT_GT(r.scores.at("explained_facade_share"), 0.8);
  ExpectAtTruth(r, s, v.centre);
}

// OneCornerIsEnoughWhenItsFacadesAreSeen's photo (a low camera beside a building: one corner and its walls in view,
// the rest ground) searched with the longer padding alone (min_template_px 0.7): a placement 2.9 m off that sees more
// of the building wins and absorbs the truth's minimum; refused. With the minima of the shorter padding (0.4)
// verified too, the truth is among the hypotheses and localized (the default: 0.4, with those of 0.7 verified too).
TEST(OverheadLocalizer, TheMinimaOfBothPaddingsAreVerified) {
  const Eigen::Vector3d centre(1, -31, 30);
  const Scene s = MakeScene(25, 2, centre);
  const OverheadPrior prior = MakePrior(s, 30.2, Eigen::Vector2d(2, -30), 1);
  std::mt19937 rng(7);
  const ImageLines lines = ProjectLines(s, rng, true);
  OverheadLocalizerOptions long_only;
  long_only.min_template_px = 0.7;
  long_only.min_template_alt_px = 0;
  const LocalizationResult r_long = OverheadLocalizer(s.map, long_only).Localize(lines, s.camera, prior);
  EXPECT_FALSE(r_long.localized);
  ASSERT_TRUE(r_long.has_pose);
  EXPECT_GT((r_long.CameraCentre() - centre).norm(), 1.0);
  OverheadLocalizerOptions both = long_only;
  both.min_template_alt_px = 0.4;
  const LocalizationResult r = OverheadLocalizer(s.map, both).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  EXPECT_GE(r.scores.at("padded_template_hypotheses"), 1);
  EXPECT_LT((r.CameraCentre() - centre).norm(), 0.1);
}

// A long narrow building seen at its end, 20 m over the roof: the two corners of the 3 m end wall and the two long
// walls running out of the frame. By points the wall-top directions hardly spread (0.10: the long walls have ten times
// the points of the end wall) and two corners would be refused; counted per wall (spread_points_per_wall; 0.5), the
// end wall is the second direction the two corners need.
TEST(OverheadLocalizer, TwoCornersOfAShortWallBetweenLongOnes) {
  const Eigen::Vector2d o(100, 0);
  const Eigen::Vector2d xy = o + Eigen::Rotation2Dd(0.1).toRotationMatrix() * Eigen::Vector2d(1.5, 9);
  const Eigen::Vector3d centre(xy.x(), xy.y(), 44);
  Scene s = MakeScene(30, 1, centre);
  AddBox(s, o, 3, 80, 0.1, 1);
  std::mt19937 rng(9);
  const ImageLines lines = InFrame(ProjectLines(s, rng));
  const OverheadPrior prior = MakePrior(s, 44.3, Eigen::Vector2d(xy + Eigen::Vector2d(1.5, 2)), 2);
  const LocalizationResult r = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  EXPECT_EQ(r.scores.at("corner_inliers"), 2);
  EXPECT_GE(r.scores.at("line_direction_spread"), 0.2);
  ExpectAtTruth(r, s, centre);
  // Every point counted: the spread falls below min_line_spread and the two corners are too few.
  OverheadLocalizerOptions by_points;
  by_points.spread_points_per_wall = 0;
  const LocalizationResult q = OverheadLocalizer(s.map, by_points).Localize(lines, s.camera, prior);
  EXPECT_FALSE(q.localized);
  EXPECT_LT(q.scores.at("line_direction_spread"), 0.2);  // 0.10
  EXPECT_NE(q.reason.find("too few corner correspondences: 2 corners"), std::string::npos) << q.reason;
  // The segments stopping 25 px short of the two corners, as a line detector's often do at a roof corner of low
  // contrast: still two corners with the default corner_end_px (30), refused with 20 (the GPS fix, 2.5 m off, would
  // decide the pose on its walls: off here).
  ImageLines short_of = lines;
  for (const LevelCorner& c : s.map.corners) {
    if (c.segment_a < static_cast<int>(s.map.segments.size()) - 4) continue;  // the long building's corners only
    const auto q_c = s.camera.Project(s.cam_from_map * c.point);
    if (!q_c) continue;
    for (Segment2d& g : short_of.segments) {
      for (Eigen::Vector2d* end : {&g.a, &g.b}) {
        Eigen::Vector2d& other = end == &g.a ? g.b : g.a;
        if ((*end - *q_c).norm() < 3 && (other - *end).norm() > 50) *end += 25 * (other - *end).normalized();
      }
    }
  }
  const LocalizationResult r_short = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(short_of, s.camera, prior);
  ASSERT_TRUE(r_short.localized) << r_short.reason;
  EXPECT_EQ(r_short.scores.at("corner_inliers"), 2);
  OverheadLocalizerOptions strict_end;
  strict_end.corner_end_px = 20;
  strict_end.gps_decides_max_sigmas = 0;
  EXPECT_FALSE(OverheadLocalizer(s.map, strict_end).Localize(short_of, s.camera, prior).localized);
}

// The gimbal's tilt is gravity in the camera frame: its compass's yaw error turns the whole camera about the
// vertical and leaves that unchanged. A 5 deg tilt at 150 m with the gimbal yaw 8 deg off: the refined pose keeps
// the gimbal's gravity, 0.03 deg and 7 cm from the truth (a prior on the optical axis in the map frame, 0.7 deg off
// the truth's there, pulled the pose 0.29 deg and 0.69 m off).
TEST(OverheadLocalizer, TiltPriorIsGravityInTheCameraFrame) {
  const Eigen::Vector3d centre(-2, 3, 150);
  const Scene s = MakeScene(120, 5, centre);
  std::mt19937 rng(4);
  const ImageLines lines = ProjectLines(s, rng);
  const OverheadPrior prior = MakePrior(s, 150.4, Eigen::Vector2d(0, 1), 8);
  const LocalizationResult r = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  EXPECT_LT(r.scores.at("tilt_from_gimbal_deg"), 0.1);
  EXPECT_LT(RadToDeg(RotationAngleBetween(r.cam_from_map.rotation, s.cam_from_map.rotation)), 0.1);
  EXPECT_LT((r.CameraCentre() - centre).norm(), 0.2);
}

// Map corners are known to a few centimetres: 9 cm off the walls' lines, at 26-38 m depth 3.4-4.9 px, a corner
// still agrees (corner_inlier_m, 0.1 m of the map at its depth), not with the 3 px gate alone.
TEST(OverheadLocalizer, CornersAgreeWithinTheMapAccuracy) {
  const Eigen::Vector3d centre(-2, 3, 50);
  Scene s = MakeScene(35, 1, centre);
  std::mt19937 rng(11);
  const ImageLines lines = ProjectLines(s, rng, true);
  for (size_t i = 0; i < s.map.corners.size(); ++i) {  // 9 cm each, in turn in four directions: no pose absorbs it
    const double a = DegToRad(45 + 90 * static_cast<double>(i % 4));
    s.map.corners[i].point += 0.09 * Eigen::Vector3d(std::cos(a), std::sin(a), 0);
  }
  const OverheadPrior prior = MakePrior(s, 50.3, Eigen::Vector2d(0, 1), 2);
  const LocalizationResult r = OverheadLocalizer(s.map, OverheadLocalizerOptions()).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason << " corners " << r.scores.at("corner_inliers") << " of " << r.scores.at("corner_candidates") << " rms " << r.reprojection_rms_px << " chamfer " << r.scores.at("chamfer_mean_px");
  EXPECT_LT((r.CameraCentre() - centre).norm(), 0.15);
  OverheadLocalizerOptions px_only;
  px_only.corner_inlier_m = 0;
  const LocalizationResult r_px = OverheadLocalizer(s.map, px_only).Localize(lines, s.camera, prior);
  EXPECT_LT(r_px.scores.at("corner_inliers"), r.scores.at("corner_inliers"));
}

// The facades' outer sides come from the level's closed footprints, the feet from the planes' lowest points; a lone
// wall has no inside.
TEST(OverheadLocalizer, FacadeOuterSidesAndFeet) {
  Scene s = MakeScene(35, 0);
  s.map.planes[0].z_min_m = -0.4;
  s.map.segments.push_back(LevelSegment{100, 0, -1, {80, 80}, {100, 80}});  // no plane: no foot
  const OverheadLocalizer loc(s.map, OverheadLocalizerOptions());
  int known = 0;
  for (const TemplateSegment& t : loc.template_segments()) {
    if (t.a.y() > 70) {
      EXPECT_EQ(t.outward.norm(), 0.0);
      EXPECT_TRUE(std::isnan(t.foot_z_m));
      continue;
    }
    // Which box: the template keeps the segment's line; the box whose segment it lies on.
    Eigen::Vector2d mid = Eigen::Vector2d::Zero();
    bool found = false;
    for (size_t first = 0; first + 4 <= 12 && !found; first += 4) {
      for (size_t i = 0; i < 4 && !found; ++i) {
        const LevelSegment& w = s.map.segments[first + i];
        const Eigen::Vector2d d = (w.b - w.a).normalized();
        if (std::abs(Eigen::Vector2d(-d.y(), d.x()).dot(t.a - w.a)) > 1e-6 || std::abs(Eigen::Vector2d(-d.y(), d.x()).dot(t.b - w.a)) > 1e-6) continue;
        found = true;
        for (size_t j = 0; j < 4; ++j) mid += 0.25 * s.map.segments[first + j].a;
        EXPECT_NEAR(t.foot_z_m, first + i == 0 ? -0.4 : 0.0, 1e-12);
      }
    }
    ASSERT_TRUE(found);
    ASSERT_NEAR(t.outward.norm(), 1.0, 1e-9);
    EXPECT_GT(t.outward.dot(0.5 * (t.a + t.b) - mid), 0) << t.a.transpose() << " - " << t.b.transpose();
    ++known;
  }
  EXPECT_EQ(known, 12);
}

// A wall of an open footprint (its neighbours never scanned) has no inside to tell: the map's outer side
// (VerticalPlane::outward, from the ground the scanner saw in front of it) gives it one; without it, none.
TEST(OverheadLocalizer, OpenFootprintsTakeTheirOuterSideFromTheMap) {
  for (const bool known : {true, false}) {
    Scene s = MakeScene(35, 0);
    VerticalPlane lone;
    lone.id = 100;
    lone.normal = {0, -1};
    lone.offset_m = -80;
    lone.a = {80, 80};
    lone.b = {100, 80};
    lone.z_min_m = -0.2;
    lone.z_max_m = s.map.levels[0].z_m;
    lone.outward = known;
    s.map.planes.push_back(lone);
    s.map.segments.push_back(LevelSegment{100, 0, 100, {80, 80}, {100, 80}});
    const OverheadLocalizer loc(s.map, OverheadLocalizerOptions());
    int seen = 0;
    for (const TemplateSegment& t : loc.template_segments()) {
      if (t.a.y() < 70) continue;
      ++seen;
      if (known) EXPECT_EQ(t.outward, Eigen::Vector2d(0, -1));
      else EXPECT_EQ(t.outward.norm(), 0.0);
      EXPECT_NEAR(t.foot_z_m, -0.2, 1e-12);
    }
    EXPECT_EQ(seen, 1) << known;
  }
}

// 40 m over buildings of 12 and 24 m the facades facing the camera show their feet and vertical edges: they join
// the refinement, and the foot corners are found (reported; they do not count as corners).
TEST(OverheadLocalizer, LowViewUsesTheFacades) {
  const Eigen::Vector3d centre(0, 2, 40);
  const Scene s = MakeScene(70, 2, centre);
  std::mt19937 rng(5);
  const ImageLines lines = ProjectLines(s, rng, true);
  const OverheadPrior prior = MakePrior(s, 40.3, Eigen::Vector2d(2, 0), 2);
  for (const bool facades : {true, false}) {
    OverheadLocalizerOptions o;
    o.facades = facades;
    const OverheadLocalizer loc(s.map, o);
    const LocalizationResult r = loc.Localize(lines, s.camera, prior);
    ASSERT_TRUE(r.localized) << "facades " << facades << ": " << r.reason;
    EXPECT_LT((r.CameraCentre() - centre).norm(), 0.05) << "facades " << facades;
    if (facades) {
      EXPECT_GT(r.scores.at("facade_line_point_inliers"), 20);
      EXPECT_GE(r.scores.at("foot_corner_inliers"), 2);
    } else {
      EXPECT_EQ(r.scores.count("facade_line_point_inliers"), 0u);
    }
  }
}

// A low view beside a building that shows one corner of the map and its two walls (the rest of the frame: ground).
// With the facades in view explained by the photo's edges, the one corner suffices; the same photo without its
// facade edges (as when the corner was matched to a clean step inside another roof) is refused.
TEST(OverheadLocalizer, OneCornerIsEnoughWhenItsFacadesAreSeen) {
  const Eigen::Vector3d centre(1, -31, 30);
  const Scene s = MakeScene(25, 2, centre);
  const OverheadPrior prior = MakePrior(s, 30.2, Eigen::Vector2d(2, -30), 1);
  const OverheadLocalizer loc(s.map, OverheadLocalizerOptions());
  std::mt19937 rng(7);
  const ImageLines with = ProjectLines(s, rng, true);
  const LocalizationResult r = loc.Localize(with, s.camera, prior);
  ASSERT_TRUE(r.localized) << r.reason;
  EXPECT_EQ(r.scores.at("corner_inliers"), 1);
  EXPECT_EQ(r.scores.at("single_corner_with_facades"), 1);
  EXPECT_GT(r.scores.at("explained_facade_share"), 0.8);
  EXPECT_LT((r.CameraCentre() - centre).norm(), 0.1);
  // The explained facade length must reach min_facade_view_px itself: a larger minimum that the facades in view
  // still reach but their explained part does not refuses the pose (the GPS fix, 0.5 sigmas off, does not decide
  // it either: its facades do not confirm it then).
  const double facade_px = r.scores.at("facade_px_in_view"), share = r.scores.at("explained_facade_share");
  ASSERT_LT(share, 0.99);
  OverheadLocalizerOptions longer;
  longer.min_facade_view_px = 0.5 * (1 + share) * facade_px;
  EXPECT_FALSE(OverheadLocalizer(s.map, longer).Localize(with, s.camera, prior).localized);
  // The rule off: the same photo is refused on its one corner (the GPS fix off too: its facades confirm it).
  OverheadLocalizerOptions off;
  off.single_corner_facade_share = 0;
  off.gps_decides_max_sigmas = 0;
  const LocalizationResult r_off = OverheadLocalizer(s.map, off).Localize(with, s.camera, prior);
  EXPECT_FALSE(r_off.localized);
  EXPECT_NE(r_off.reason.find("too few corner correspondences"), std::string::npos) << r_off.reason;
  // The fit of a pose on few corners: its RMS gate is max_rms_few_corners_px, or max_rms_facades_confirm_px when
  // its facades confirm it (this one's do): a gate below the pose's RMS on the one refuses it, on the other not.
  // (The px gates alone here: the metric floor, 0.04 m at the corner's depth, is above them at 30 m.)
  OverheadLocalizerOptions strict_few;
  strict_few.max_rms_few_corners_m = 0;
  strict_few.max_rms_few_corners_px = 0.5 * r.reprojection_rms_px;
  EXPECT_TRUE(OverheadLocalizer(s.map, strict_few).Localize(with, s.camera, prior).localized) << "the facades confirm it";
  strict_few.max_rms_facades_confirm_px = 0.5 * r.reprojection_rms_px;
  const LocalizationResult r_strict = OverheadLocalizer(s.map, strict_few).Localize(with, s.camera, prior);
  EXPECT_FALSE(r_strict.localized) << "(the reason reported is that of another hypothesis)";
  // With the metric floor the same strict px gates let it through: 0.04 m of the map at its depth is more.
  strict_few.max_rms_few_corners_m = 0.04;
  EXPECT_TRUE(OverheadLocalizer(s.map, strict_few).Localize(with, s.camera, prior).localized);
  // The gimbal 1 deg off gravity: the pose rests on one corner, and its facades confirm it only when the gimbal
  // agrees (the lines hold the pose 1 deg from the gimbal's gravity): refused, and localized without the check.
  OverheadPrior tilted = prior;
  tilted.map_from_cam_attitude = Eigen::AngleAxisd(DegToRad(1.0), Eigen::Vector3d::UnitX()).toRotationMatrix() * *prior.map_from_cam_attitude;
  const LocalizationResult r_tilted = loc.Localize(with, s.camera, tilted);
  EXPECT_FALSE(r_tilted.localized) << "gimbal 1 deg off";
  EXPECT_NE(r_tilted.reason.find("from the gimbal's gravity"), std::string::npos) << r_tilted.reason;
  OverheadLocalizerOptions no_tilt_check;
  no_tilt_check.gps_decides_max_tilt_sigmas = 0;
  no_tilt_check.few_corners_max_tilt_sigmas = 0;  // the gate of every pose on few corners, too
  const LocalizationResult r_unchecked = OverheadLocalizer(s.map, no_tilt_check).Localize(with, s.camera, tilted);
  ASSERT_TRUE(r_unchecked.localized) << r_unchecked.reason;
  EXPECT_EQ(r_unchecked.scores.at("single_corner_with_facades"), 1);
  EXPECT_GT(r_unchecked.scores.at("tilt_from_gimbal_deg"), 0.6);
  // Without a GPS fix the search spans the whole map, where look-alike corners abound: one corner is not enough.
  OverheadPrior no_gps = prior;
  no_gps.position_xy.reset();
  const LocalizationResult r_no_gps = loc.Localize(with, s.camera, no_gps);
  EXPECT_FALSE(r_no_gps.localized) << "without GPS";
  EXPECT_EQ(r_no_gps.scores.count("single_corner_with_facades"), 0u);
  // Without its facade edges: the map's facades in view go unexplained, refused.
  std::mt19937 rng2(7);
  const LocalizationResult q = loc.Localize(ProjectLines(s, rng2, false), s.camera, prior);
  EXPECT_FALSE(q.localized);
  EXPECT_LT(q.scores.at("explained_facade_share"), 0.1);
  EXPECT_GT(q.scores.at("facade_px_in_view"), 400);
}

// The refined camera 4.5 sigmas from the GPS fix (the truth, found in the search window) is refused by the prior
// gate; without the gate it is localized.
// The sensor prior from the photo's tags, and from a flight log where the photo has none: the log's fields are
// named as its, and the capture time's uncertainty widens them by speed x time sigma.
TEST(OverheadPrior, FlightLogFieldsAreNamedAndWidenedByTheTiming) {
  MapPackage map;
  map.georeference = Georeference(Crs::Enu({52.0, 4.37, 0.0}), Sim3d());  // map frame = ENU at the origin
  FlightLog log;
  log.source = "log.csv";
  for (int k = 0; k < 2; ++k) {  // east at 10 m/s, climbing at 2 m/s, turning 10 deg/s
    FlightLogSample s;
    s.time_utc_s = 1780308000.0 + k;
    const Geodetic g = map.georeference.GeodeticFromMap(Eigen::Vector3d(10.0 * k, 0, 0));
    s.lat_deg = g.lat_deg;
    s.lon_deg = g.lon_deg;
    s.height_above_takeoff_m = 40 + 2 * k;
    s.gimbal_heading_deg = 90 + 10 * k;
    s.gimbal_pitch_deg = -90;
    s.gimbal_roll_deg = 0;
    log.samples.push_back(s);
  }
  ImageGeoTags photo;
  photo.datetime_original = "2026:06:01 10:00:00";  // UTC; SubSec "5": [0.5, 0.6) s, the middle 0.55 s
  photo.subsec_time_original = "5";
  FlightLogMatchOptions lo;
  lo.utc_offset_h = 0.0;
  lo.clock_sigma_s = 0.1;
  lo.gps_sigma_m = 3.0;
  FlightLogMatch match;
  const ImageGeoTags tags = TagsFromFlightLog(log, photo, "p.jpg", lo, &match);
  OverheadPriorOptions po;
  po.takeoff_z_m = 1.0;
  po.altitude_sigma_m = 0.3;
  po.yaw_sigma_deg = 2.0;
  const OverheadPrior p = MakeOverheadPrior(tags, map, po, &match);
  const double time_sigma = std::hypot(0.1 / std::sqrt(12.0), 0.1);
  EXPECT_NEAR(match.time_sigma_s, time_sigma, 1e-9);
  ASSERT_TRUE(p.camera_z_m && p.position_xy && p.map_from_cam_attitude);
  EXPECT_NEAR(*p.camera_z_m, 1.0 + 41.1, 1e-6);
  EXPECT_NEAR(p.camera_z_sigma_m, std::hypot(0.3, 2.0 * time_sigma), 1e-3);
  EXPECT_NEAR(p.position_xy->x(), 5.5, 0.01);
  EXPECT_NEAR(p.position_xy->y(), 0.0, 0.01);
  EXPECT_NEAR(p.position_sigma_m, std::hypot(3.0, 10.0 * time_sigma), 0.01);
  EXPECT_NEAR(p.yaw_sigma_deg, std::hypot(2.0, 10.0 * time_sigma), 1e-3);
  EXPECT_TRUE(p.has_yaw);
  EXPECT_NE(p.altitude_source.find("flight log"), std::string::npos) << p.altitude_source;
  // The camera looks down, the top of its image (camera -y) along the heading, 95.5 deg clockwise from north.
  const Eigen::Vector3d up_in_image = *p.map_from_cam_attitude * -Eigen::Vector3d::UnitY();
  EXPECT_NEAR(std::atan2(up_in_image.x(), up_in_image.y()) * 180 / kPi, 95.5, 0.05);
  // The same values as the photo's own tags: XMP named, the sigmas as given.
  const OverheadPrior own = MakeOverheadPrior(tags, map, po);
  EXPECT_NE(own.altitude_source.find("XMP RelativeAltitude"), std::string::npos);
  EXPECT_NEAR(own.camera_z_sigma_m, 0.3, 1e-12);
  EXPECT_NEAR(own.position_sigma_m, 3.0, 1e-12);
  // A photo with its own altitude keeps it; only the rest comes from the log.
  photo.relative_altitude_m = 60.0;
  const ImageGeoTags mixed = TagsFromFlightLog(log, photo, "p.jpg", lo, &match);
  const OverheadPrior pm = MakeOverheadPrior(mixed, map, po, &match);
  EXPECT_NEAR(*pm.camera_z_m, 61.0, 1e-9);
  EXPECT_NEAR(pm.camera_z_sigma_m, 0.3, 1e-12);
  EXPECT_NE(pm.altitude_source.find("XMP"), std::string::npos);
}

// A localized neighbour's GPS error corrects a photo's fix (first-order Gauss-Markov): 20 s apart at a 100 s
// correlation time, rho = exp(-0.2).
TEST(OverheadPrior, ALocalizedNeighboursGpsErrorCorrectsTheFix) {
  OverheadPrior prior;
  prior.camera_z_m = 50;
  prior.position_xy = Eigen::Vector2d(10, 0);
  prior.position_sigma_m = 3;
  LocalizedNeighbour n;
  n.name = "drone_007.jpg";
  n.time_s = 100;
  n.fix_xy = Eigen::Vector2d(3, 4);  // its fix 5 m off its localized centre
  n.centre_xy = Eigen::Vector2d(0, 0);
  n.centre_sigma_m = 0.05;
  const OverheadPrior p = PriorCorrectedByNeighbour(prior, 120, n, 100);
  const double rho = std::exp(-0.2);
  ASSERT_TRUE(p.position_xy.has_value());
  EXPECT_NEAR(p.position_xy->x(), 10 - rho * 3, 1e-9);
  EXPECT_NEAR(p.position_xy->y(), -rho * 4, 1e-9);
  EXPECT_NEAR(p.position_sigma_m, std::sqrt(9 * (1 - rho * rho) + rho * rho * 0.0025), 1e-9);  // 1.72 m
  EXPECT_NEAR(*p.camera_z_m, 50, 1e-12);
  ASSERT_EQ(p.warnings.size(), 1u);
  EXPECT_NE(p.warnings[0].find("drone_007.jpg"), std::string::npos) << p.warnings[0];
  // Far apart in time the neighbour says nothing: the fix and its sigma stay (to 1e-9 at 30 correlation times).
  const OverheadPrior far = PriorCorrectedByNeighbour(prior, 100 + 3000, n, 100);
  EXPECT_NEAR(far.position_xy->x(), 10, 1e-9);
  EXPECT_NEAR(far.position_sigma_m, 3, 1e-9);
  OverheadPrior no_gps = prior;
  no_gps.position_xy.reset();
  EXPECT_FALSE(PriorCorrectedByNeighbour(no_gps, 120, n, 100).position_xy.has_value());
  EXPECT_THROW(PriorCorrectedByNeighbour(prior, 120, n, 0), InputError);
}

TEST(OverheadLocalizer, PriorGate) {
  EXPECT_NEAR(ChiSquareQuantile(1, 0.999), 10.828, 1e-3);
  EXPECT_NEAR(ChiSquareQuantile(2, 0.999), 13.816, 1e-3);
  EXPECT_NEAR(ChiSquareQuantile(3, 0.999), 16.266, 1e-3);
  EXPECT_NEAR(ChiSquareQuantile(3, 0.95), 7.815, 1e-3);
  const Scene s = MakeScene(35, 0);
  std::mt19937 rng(3);
  const ImageLines lines = ProjectLines(s, rng);
  OverheadPrior prior;
  prior.camera_z_m = 80;
  prior.camera_z_sigma_m = 1.0;
  prior.position_xy = Eigen::Vector2d(-2 + 9, 3);
  prior.position_sigma_m = 2;
  prior.map_from_cam_attitude = s.cam_from_map.rotation.toRotationMatrix().transpose();
  prior.has_yaw = true;
  prior.yaw_sigma_deg = 2;
  const OverheadLocalizer gated(s.map, OverheadLocalizerOptions());
  const LocalizationResult r = gated.Localize(lines, s.camera, prior);
  EXPECT_FALSE(r.localized);
  EXPECT_NE(r.reason.find("inconsistent with the sensor priors"), std::string::npos) << r.reason;
  EXPECT_NEAR(r.scores.at("prior_chi2"), 20.25, 1.0);
  OverheadLocalizerOptions off;
  off.prior_gate_probability = 0;
  const LocalizationResult r_off = OverheadLocalizer(s.map, off).Localize(lines, s.camera, prior);
  ASSERT_TRUE(r_off.localized) << r_off.reason;
  EXPECT_LT((r_off.CameraCentre() - Eigen::Vector3d(-2, 3, 80)).norm(), 0.1);
}

// A red roof on green grass with the same luminance (Y = 105 both): the luminance alone has no edge, the chroma
// channels have the roof's four sides.
TEST(DetectImageLines, ChromaEdgesOfARoofAsBrightAsTheGround) {
  cv::Mat img(600, 800, CV_8UC3, cv::Scalar(40, 140, 60));  // BGR
  cv::rectangle(img, cv::Point(250, 150), cv::Point(550, 450), cv::Scalar(50, 60, 214), cv::FILLED);
  cv::Mat grey;
  cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
  ASSERT_LE(std::abs(grey.at<std::uint8_t>(300, 400) - grey.at<std::uint8_t>(50, 50)), 1);
  const std::string path = (std::filesystem::temp_directory_path() / ("geoloc_overhead_chroma_" + std::to_string(::getpid()) + ".png")).string();
  ASSERT_TRUE(cv::imwrite(path, img));
  const auto long_segments = [](const ImageLines& l) {
    int n = 0;
    for (const Segment2d& s : l.segments) n += s.Length() > 200;
    return n;
  };
  OverheadLocalizerOptions o;
  o.colour_edges = false;
  EXPECT_EQ(long_segments(DetectImageLines(path, o)), 0);
  o.colour_edges = true;
  const ImageLines with_chroma = DetectImageLines(path, o);
  EXPECT_GE(long_segments(with_chroma), 4);
  // Each side of the square (x = 250, 550 or y = 150, 450, +0.5 for pixel centres) has a segment within 2 px.
  for (const auto& [vertical, at] : std::vector<std::pair<bool, double>>{{true, 250}, {true, 550}, {false, 150}, {false, 450}}) {
    bool found = false;
    for (const Segment2d& s : with_chroma.segments) {
      if (s.Length() < 200) continue;
      const double u0 = vertical ? s.a.x() : s.a.y(), u1 = vertical ? s.b.x() : s.b.y();
      found = found || (std::abs(u0 - at) < 2.5 && std::abs(u1 - at) < 2.5);
    }
    EXPECT_TRUE(found) << (vertical ? "x = " : "y = ") << at;
  }
  std::filesystem::remove(path);
}

// A roof on textured ground whose top edge fades towards its right corner (the ground there darkens towards the
// roof's grey): the line detector stops short of that corner; the segments grown along their lines while the image
// gradient keeps their edge (grown_segments) reach all four corners, and none runs on past a corner into the ground's
// texture.
TEST(DetectImageLines, SegmentsGrowToTheCornersTheirEdgesReach) {
  cv::Mat ground(600, 800, CV_32F);
  cv::RNG rng(7);
  rng.fill(ground, cv::RNG::NORMAL, 0, 30);
  cv::GaussianBlur(ground, ground, cv::Size(0, 0), 1.2);
  const std::vector<cv::Point2f> roof = {{250, 200}, {560, 170}, {585, 430}, {275, 460}};  // corners, clockwise
  cv::Mat img(600, 800, CV_8U);
  cv::Mat mask = cv::Mat::zeros(600, 800, CV_8U);
  std::vector<cv::Point> poly;
  for (const cv::Point2f& p : roof) poly.emplace_back(static_cast<int>(p.x), static_cast<int>(p.y));
  cv::fillConvexPoly(mask, poly, 255, cv::LINE_8);
  for (int y = 0; y < 600; ++y) {
    for (int x = 0; x < 800; ++x) {
      // The ground is 150 grey, darkening to 105 within 90 px of the top right corner; the roof is 90.
      const double d = std::hypot(x - 560.0, y - 170.0);
      const double base = mask.at<std::uint8_t>(y, x) ? 90.0 : (d < 90 ? 105.0 + 45.0 * d / 90 : 150.0);
      img.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(base + ground.at<float>(y, x) * (mask.at<std::uint8_t>(y, x) ? 0.3 : 1.0));
    }
  }
  const std::string path = (std::filesystem::temp_directory_path() / ("geoloc_overhead_extend_" + std::to_string(::getpid()) + ".png")).string();
  ASSERT_TRUE(cv::imwrite(path, img));
  // Per side of the roof: how far short of each corner its longest segment along it stops (negative: past it), px.
  const auto gaps = [&](const ImageLines& lines) {
    std::vector<Segment2d> all = lines.segments;
    all.insert(all.end(), lines.grown_segments.begin(), lines.grown_segments.end());
    std::vector<std::pair<double, double>> out;
    for (size_t i = 0; i < 4; ++i) {
      const Eigen::Vector2d a(roof[i].x, roof[i].y), b(roof[(i + 1) % 4].x, roof[(i + 1) % 4].y);
      const Eigen::Vector2d d = (b - a).normalized(), n(-d.y(), d.x());
      const double len = (b - a).norm();
      std::pair<double, double> best{len, len};
      double best_length = 0;
      for (const Segment2d& s : all) {
        if (std::abs(n.dot(s.a - a)) > 3 || std::abs(n.dot(s.b - a)) > 3 || s.Length() <= best_length) continue;
        const double t0 = std::min(d.dot(s.a - a), d.dot(s.b - a)), t1 = std::max(d.dot(s.a - a), d.dot(s.b - a));
        best = {t0, len - t1};
        best_length = s.Length();
      }
      out.push_back(best);
    }
    return out;
  };
  OverheadLocalizerOptions o;
  o.extend_segments_px = 0;
  const ImageLines detected_lines = DetectImageLines(path, o);
  EXPECT_TRUE(detected_lines.grown_segments.empty());
  const auto detected = gaps(detected_lines);
  o.extend_segments_px = 80;
  const ImageLines grown_lines = DetectImageLines(path, o);
  EXPECT_EQ(grown_lines.segments.size(), detected_lines.segments.size());  // the detected ones stay as they are
  const auto grown = gaps(grown_lines);
  // The faded edge: the detector alone stops more than 10 px short of the top right corner (side 0's end).
  EXPECT_GT(detected[0].second, 10);
  // Grown: every side within 4 px of both its corners, and past none by more than 1.5 px beyond where the detector
  // itself ends past it (the rasterized corners: up to 4.4 px).
  for (size_t i = 0; i < 4; ++i) {
    for (const auto& [gap, detected_gap] : {std::pair{grown[i].first, detected[i].first}, std::pair{grown[i].second, detected[i].second}}) {
      EXPECT_LT(gap, 4) << "side " << i;
      EXPECT_GT(gap, std::min(detected_gap, 0.0) - 1.5) << "side " << i;
    }
  }
  std::filesystem::remove(path);
}

// A wall top is seen at the highest level that reaches it: a facade plane with a tall part (24 m, t in [0, 20] m)
// and a low part (12 m, the whole [0, 40] m at that level) gives two wall tops, [0, 20] at 24 m and [20, 40] at
// 12 m; a plane with two disjoint parts at one level (coplanar facades of two buildings) keeps both.
TEST(OverheadLocalizer, WallTopsAtTheHighestLevelThatReachesThem) {
  MapPackage map;
  map.levels = {{0, 12.0, 0.5}, {1, 24.0, 0.5}};
  map.segments.push_back(LevelSegment{0, 0, 7, {0, 0}, {40, 0}});
  map.segments.push_back(LevelSegment{1, 1, 7, {20, 0}, {0, 0}});
  map.segments.push_back(LevelSegment{2, 0, 8, {0, 30}, {10, 30}});
  map.segments.push_back(LevelSegment{3, 0, 8, {25, 30}, {35, 30}});
  // Plane 9: its outline's top is 12.5 m, 0.5 m above its level: its wall top keeps the outline's height for the
  // 6-DoF refinement; plane 10's outline rises to 15 m (a gable) over x in [5, 15]: no wall top there.
  map.segments.push_back(LevelSegment{4, 0, 9, {0, 60}, {20, 60}});
  map.outlines.push_back(PlaneOutline{9, 1.0, {{0, 60, 0}, {20, 60, 0}, {20, 60, 12.5}, {0, 60, 12.5}}});
  map.segments.push_back(LevelSegment{5, 0, 10, {0, 90}, {20, 90}});
  map.outlines.push_back(PlaneOutline{10, 1.0, {{0, 90, 0}, {20, 90, 0}, {20, 90, 12}, {15, 90, 12}, {10, 90, 15}, {5, 90, 12}, {0, 90, 12}}});
  const OverheadLocalizer loc(map, OverheadLocalizerOptions());
  std::vector<std::tuple<double, double, double, double>> tops;  // (z, y, min x, max x)
  int raised = 0, gable_ends = 0;
  for (const TemplateSegment& t : loc.template_segments()) {
    EXPECT_NEAR(t.a.y(), t.b.y(), 1e-9);
    if (t.a.y() > 50 && t.a.y() < 70) {
      ++raised;
      EXPECT_NEAR(t.top_z_m, 12.5, 1e-9);
      EXPECT_NEAR(std::abs(t.b.x() - t.a.x()), 20, 1e-9);
      continue;
    }
    if (t.a.y() > 80) {  // the gable: only the ends where the outline is within 1 m of the level (x <= 6.7, x >= 13.3)
      ++gable_ends;
      EXPECT_TRUE(std::max(t.a.x(), t.b.x()) <= 5 + 1 / 0.6 + 0.3 || std::min(t.a.x(), t.b.x()) >= 15 - 1 / 0.6 - 0.3)
          << t.a.transpose() << " - " << t.b.transpose();
      EXPECT_GT(std::abs(t.b.x() - t.a.x()), 5) << t.a.transpose() << " - " << t.b.transpose();
      continue;
    }
    EXPECT_NEAR(t.top_z_m, t.z_m, 1e-9);
    tops.emplace_back(t.z_m, t.a.y(), std::min(t.a.x(), t.b.x()), std::max(t.a.x(), t.b.x()));
  }
  EXPECT_EQ(raised, 1);
  EXPECT_EQ(gable_ends, 2);
  std::sort(tops.begin(), tops.end());
  ASSERT_EQ(tops.size(), 4u);
  const std::vector<std::tuple<double, double, double, double>> expected = {{12, 0, 20, 40}, {12, 30, 0, 10}, {12, 30, 25, 35}, {24, 0, 0, 20}};
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_NEAR(std::get<0>(tops[i]), std::get<0>(expected[i]), 1e-9) << i;
    EXPECT_NEAR(std::get<1>(tops[i]), std::get<1>(expected[i]), 1e-9) << i;
    EXPECT_NEAR(std::get<2>(tops[i]), std::get<2>(expected[i]), 1e-9) << i;
    EXPECT_NEAR(std::get<3>(tops[i]), std::get<3>(expected[i]), 1e-9) << i;
  }
}

TEST(OverheadLocalizer, HonestFailures) {
  const Scene s = MakeScene(35, 0);
  std::mt19937 rng(1);
  const OverheadLocalizer loc(s.map, OverheadLocalizerOptions());
  OverheadPrior prior;
  prior.camera_z_m = 80;
  prior.position_xy = Eigen::Vector2d(-2, 3);
  // No edges.
  ImageLines empty;
  empty.width = 2000;
  empty.height = 1500;
  EXPECT_NE(loc.Localize(empty, s.camera, prior).reason.find("no edges"), std::string::npos);
  // A few short segments (fog, a blurred field) are no edges either; a few long ones across the image are edges.
  ImageLines faint = empty, few_long = empty;
  for (int i = 0; i < 8; ++i) faint.segments.push_back({{100.0 + 200 * i, 500}, {160.0 + 200 * i, 520}});
  for (int i = 0; i < 6; ++i) few_long.segments.push_back({{100, 200.0 + 200 * i}, {1900, 260.0 + 200 * i}});
  EXPECT_NE(loc.Localize(faint, s.camera, prior).reason.find("no edges"), std::string::npos);
  EXPECT_EQ(loc.Localize(few_long, s.camera, prior).reason.find("no edges"), std::string::npos);
  // Below the roofs.
  OverheadPrior low = prior;
  low.camera_z_m = 20;
  const ImageLines lines = ProjectLines(s, rng);
  EXPECT_NE(loc.Localize(lines, s.camera, low).reason.find("below the highest roof"), std::string::npos);
  // Oblique.
  OverheadPrior oblique = prior;
  oblique.map_from_cam_attitude = Eigen::AngleAxisd(DegToRad(45), Eigen::Vector3d::UnitX()).toRotationMatrix() * NadirMapFromCam(0);
  EXPECT_NE(loc.Localize(lines, s.camera, oblique).reason.find("oblique"), std::string::npos);
  // Clutter only (ground the map does not cover): never localized.
  ImageLines clutter;
  clutter.width = 2000;
  clutter.height = 1500;
  clutter.segments = Clutter(400, 2000, 1500, rng);
  const LocalizationResult r = loc.Localize(clutter, s.camera, prior);
  EXPECT_FALSE(r.localized) << r.reason;
  // A map without segments.
  MapPackage bare;
  bare.levels = s.map.levels;
  EXPECT_THROW(OverheadLocalizer give_up(bare, OverheadLocalizerOptions()), InputError);
}

// One wrong correspondence that the others fit: the image segments of one wall top shifted 2.5 px across it (the
// line detector on a parallel edge, a parapet). The model covariance (residuals at their RMS, each line as two
// points) reports the pose far more precise than the error it makes; the delete-one jackknife, the pose re-solved
// without that line, sees the shift and the reported covariance covers the error.
TEST(OverheadLocalizer, JackknifeSeesAWrongCorrespondence) {
  const Scene s = MakeScene(35, 0);
  const Eigen::Vector3d truth(-2, 3, 80);
  const OverheadPrior prior = MakePrior(s, 80.0, Eigen::Vector2d(4, -1), 0);
  // The centre's error in sigmas of the reported covariance (Mahalanobis), and the worst-axis sigma.
  const auto localize = [&](const ImageLines& lines, bool jackknife) {
    OverheadLocalizerOptions o;
    o.jackknife_covariance = jackknife;
    const LocalizationResult r = OverheadLocalizer(s.map, o).Localize(lines, s.camera, prior);
    EXPECT_TRUE(r.localized && r.has_covariance) << r.reason;
    const Eigen::Vector3d e = r.CameraCentre() - truth;
    return std::make_tuple(r.CameraCentre(), std::sqrt(e.dot(r.covariance.block<3, 3>(3, 3).ldlt().solve(e))), r.MaxPositionSigmaM());
  };
  {  // Right correspondences: the jackknife widens the model's sigma little.
    std::mt19937 rng(11);
    const ImageLines lines = ProjectLines(s, rng);
    const auto [c0, m0, sigma0] = localize(lines, false);
    const auto [c1, m1, sigma1] = localize(lines, true);
    EXPECT_LT((c1 - c0).norm(), 1e-9);  // the same pose
    EXPECT_GE(sigma1, sigma0 - 1e-12);
    EXPECT_LT(sigma1, 1.5 * sigma0);
    EXPECT_LT(m1, 2.5);
  }
  double worst_model = 0, worst_jackknife = 0;
  for (size_t wall = 0; wall < 12; ++wall) {
    std::mt19937 rng(11);
    ImageLines lines = ProjectLines(s, rng);
    for (size_t k = 5 * wall; k < 5 * wall + 5; ++k) {  // the wall's three pieces and two corner ends
      Segment2d& g = lines.segments[k];
      const Eigen::Vector2d d = (g.b - g.a).normalized(), n(-d.y(), d.x());
      g.a += 2.5 * n;
      g.b += 2.5 * n;
    }
    const auto [c0, m0, sigma0] = localize(lines, false);
    const auto [c1, m1, sigma1] = localize(lines, true);
    EXPECT_LT((c1 - c0).norm(), 1e-9) << "wall " << wall;
    EXPECT_LT(m1, 2.5) << "wall " << wall << ": " << (c1 - truth).norm() << " m off at a sigma of " << sigma1 << " m";
    worst_model = std::max(worst_model, m0);
    worst_jackknife = std::max(worst_jackknife, m1);
  }
  // Measured: the model alone up to 4.5 sigmas (wall 1: 0.25 m off at a 0.08 m sigma), with the jackknife 1.5.
  EXPECT_GT(worst_model, 4.0);
  EXPECT_LT(worst_jackknife, 2.0);
}

}  // namespace
}  // namespace geoloc
