#include "tools/localize/align_command.h"

#include <chrono>
#include <filesystem>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <memory>
#include <optional>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/features/features.h"
#include "formats/geodesy/geodesy.h"
#include "formats/geometry/angles.h"
#include "formats/image/exif.h"
#include "localization/overhead/overhead_localizer.h"
#include "tools/common/cli.h"

namespace geoloc::tools {
namespace {

struct AlignOptions {
  std::vector<std::string> images;
  double max_shift = 0.6;
  bool use_priors = false;
  OverheadLocalizerOptions overhead;
};

double Since(std::chrono::steady_clock::time_point t) { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count(); }

// SIFT references of B -> A. The similarity part of a RANSAC homography: rotation (rad) and where B's centre lands,
// minus A's centre. And, when the focal length is known (`f_px` > 0, px), the relative rotation of a RANSAC essential
// matrix (recoverPose): tall buildings seen from 100 m break the homography's one-plane model, not the epipolar
// geometry; its turn about the optical axis is the in-image rotation of B's content in A.
struct SiftPair {
  double rotation = 0;  // homography, rad
  Eigen::Vector2d translation = Eigen::Vector2d::Zero();
  int inliers = 0;
  std::optional<double> essential_rotation;  // rad
  int essential_inliers = 0;
};
bool SiftReference(const std::string& pa, const std::string& pb, double f_px, SiftPair* out) {
  double* rotation = &out->rotation;
  Eigen::Vector2d* translation = &out->translation;
  int* inliers = &out->inliers;
  FeatureOptions fo;
  fo.max_features = 4000;
  const ImageFeatures a = ExtractFeaturesFromFile(pa, fo), b = ExtractFeaturesFromFile(pb, fo);
  if (a.size() < 20 || b.size() < 20) return false;
  const cv::Mat da(static_cast<int>(a.size()), 128, CV_8U, const_cast<std::uint8_t*>(a.descriptors.data()));
  const cv::Mat db(static_cast<int>(b.size()), 128, CV_8U, const_cast<std::uint8_t*>(b.descriptors.data()));
  cv::Mat fa, fb;
  da.convertTo(fa, CV_32F);
  db.convertTo(fb, CV_32F);
  cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> knn;
  matcher.knnMatch(fb, fa, knn, 2);
  std::vector<cv::Point2f> xb, xa;
  for (const auto& m : knn) {
    if (m.size() == 2 && m[0].distance < 0.8f * m[1].distance) {
      xb.emplace_back(b.keypoints[static_cast<size_t>(m[0].queryIdx)].x(), b.keypoints[static_cast<size_t>(m[0].queryIdx)].y());
      xa.emplace_back(a.keypoints[static_cast<size_t>(m[0].trainIdx)].x(), a.keypoints[static_cast<size_t>(m[0].trainIdx)].y());
    }
  }
  if (xb.size() < 8) return false;
  cv::Mat mask;
  const cv::Mat h = cv::findHomography(xb, xa, cv::RANSAC, 4.0, mask, 5000, 0.999);
  if (h.empty()) return false;
  *inliers = cv::countNonZero(mask);
  GEOLOC_LOG(kDebug) << pa << " <- " << pb << ": " << xb.size() << " ratio-test matches, " << *inliers << " homography inliers, H = " << h;
  *rotation = std::atan2(h.at<double>(1, 0) - h.at<double>(0, 1), h.at<double>(0, 0) + h.at<double>(1, 1));
  const double cx = 0.5 * b.width, cy = 0.5 * b.height;
  const double w = h.at<double>(2, 0) * cx + h.at<double>(2, 1) * cy + h.at<double>(2, 2);
  const double u = (h.at<double>(0, 0) * cx + h.at<double>(0, 1) * cy + h.at<double>(0, 2)) / w;
  const double v = (h.at<double>(1, 0) * cx + h.at<double>(1, 1) * cy + h.at<double>(1, 2)) / w;
  *translation = Eigen::Vector2d(u - 0.5 * a.width, v - 0.5 * a.height);
  if (f_px > 0) {
    const cv::Mat k = (cv::Mat_<double>(3, 3) << f_px, 0, 0.5 * a.width, 0, f_px, 0.5 * a.height, 0, 0, 1);
    cv::Mat emask;
    const cv::Mat e = cv::findEssentialMat(xb, xa, k, cv::RANSAC, 0.999, 1.5, emask);
    if (e.rows == 3 && e.cols == 3) {
      cv::Mat r, t;
      out->essential_inliers = cv::recoverPose(e, xb, xa, k, r, t, emask);  // x_A = R x_B + t (camera frames)
      if (out->essential_inliers >= 8) out->essential_rotation = std::atan2(r.at<double>(1, 0), r.at<double>(0, 0));
      GEOLOC_LOG(kDebug) << pa << " <- " << pb << ": " << out->essential_inliers << " essential-matrix inliers, R = " << r;
    }
  }
  return true;
}

// The shift the GPS positions predict: B's nadir ground point seen from A (flat ground at the take-off height).
std::optional<Eigen::Vector2d> GpsShift(const ImageGeoTags& ta, const ImageGeoTags& tb, const ImageLines& la) {
  if (!ta.gps_lat_deg || !ta.gps_lon_deg || !tb.gps_lat_deg || !tb.gps_lon_deg || !ta.gimbal_yaw_deg || !ta.focal_length_35mm || !ta.relative_altitude_m) return std::nullopt;
  const LocalEnu enu({*ta.gps_lat_deg, *ta.gps_lon_deg, 0.0});
  const Eigen::Vector3d d = enu.EnuFromGeodetic({*tb.gps_lat_deg, *tb.gps_lon_deg, 0.0});
  const Eigen::Matrix3d enu_from_cam = EnuFromCamRotation({*ta.gimbal_yaw_deg, ta.gimbal_pitch_deg.value_or(-90.0), ta.gimbal_roll_deg.value_or(0.0)});
  const Eigen::Vector3d p = enu_from_cam.transpose() * Eigen::Vector3d(d.x(), d.y(), -*ta.relative_altitude_m);
  const double f_px = *ta.focal_length_35mm / 36.0 * std::max(la.width, la.height);
  if (p.z() <= 0) return std::nullopt;
  return Eigen::Vector2d(f_px * p.head<2>() / p.z());
}

int RunAlign(const AlignOptions& o) {
  if (o.images.size() < 2) throw InputError("--image", "count", std::to_string(o.images.size()), "give at least two overlapping nadir photos");
  std::cout << "pair                        alt A/B m   hough+fdcm rot deg  shift px        sift rot deg  shift px        "
               "d rot deg  d shift px  gimbal d yaw  gps shift px    d gps px    E rot deg   E inl     d E rot   s\n";
  for (size_t i = 0; i + 1 < o.images.size(); ++i) {
    const std::string& pa = o.images[i];
    const std::string& pb = o.images[i + 1];
    const ImageGeoTags ta = ReadImageGeoTags(pa), tb = ReadImageGeoTags(pb);
    if (!ta.relative_altitude_m || !tb.relative_altitude_m) throw InputError(ta.relative_altitude_m ? pb : pa, "XMP RelativeAltitude", "missing", "the scale between the photos comes from their altitudes");
    if (ta.gimbal_pitch_deg && std::abs(*ta.gimbal_pitch_deg + 90) > 10) throw InputError(pa, "GimbalPitchDegree", std::to_string(*ta.gimbal_pitch_deg), "not a nadir photo");
    // Same camera: the scale from B to A is the altitude ratio (ground at the take-off height).
    const double scale = *tb.relative_altitude_m / *ta.relative_altitude_m;
    const auto t0 = std::chrono::steady_clock::now();
    const ImageLines la = DetectImageLines(pa, o.overhead), lb = DetectImageLines(pb, o.overhead);
    const std::optional<Eigen::Vector2d> gps_shift = GpsShift(ta, tb, la);
    PairPriors priors;
    double max_shift = o.max_shift;
    if (o.use_priors) {
      // B's content appears in A turned by the yaw difference (image axes x right, y down; checked on the pairs of
      // ../shared/data/chia-nadir-drone where SIFT agrees with the gimbal).
      if (ta.gimbal_yaw_deg && tb.gimbal_yaw_deg) priors.rotation_prior_rad = DegToRad(*tb.gimbal_yaw_deg - *ta.gimbal_yaw_deg);
      if (gps_shift) {
        priors.shift_prior_px = *gps_shift;
        max_shift = 0.15;
      }
    }
    const PairAlignment al = AlignOverlappingNadirImages(la, lb, scale, o.overhead, max_shift, priors);
    const double seconds = Since(t0);
    SiftPair sift;
    const double f_px = ta.focal_length_35mm ? *ta.focal_length_35mm / 36.0 * std::max(la.width, la.height) : 0.0;
    const bool have_sift = SiftReference(pa, pb, f_px, &sift);
    const double srot = sift.rotation;
    const Eigen::Vector2d st = sift.translation;
    const double rot = RadToDeg(al.rotation_rad);
    const double drot = WrapDeg180(rot - RadToDeg(srot));
    std::cout << std::left << std::setw(28) << (std::filesystem::path(pa).filename().string() + "/" + std::filesystem::path(pb).filename().string())
              << std::fixed << std::setprecision(1) << std::setw(12) << (std::to_string(static_cast<int>(*ta.relative_altitude_m)) + "/" + std::to_string(static_cast<int>(*tb.relative_altitude_m)))
              << std::setw(20) << WrapDeg180(rot) << std::setw(16) << (std::to_string(static_cast<int>(al.translation_px.x())) + "," + std::to_string(static_cast<int>(al.translation_px.y())));
    if (have_sift) {
      std::cout << std::setw(14) << RadToDeg(srot) << std::setw(16) << (std::to_string(static_cast<int>(st.x())) + "," + std::to_string(static_cast<int>(st.y())))
                << std::setprecision(2) << std::setw(11) << drot << std::setprecision(1) << std::setw(12) << (al.translation_px - st).norm();
    } else {
      std::cout << std::setw(14) << "-" << std::setw(16) << "-" << std::setw(11) << "-" << std::setw(12) << "-";
    }
    if (ta.gimbal_yaw_deg && tb.gimbal_yaw_deg) std::cout << std::setw(14) << WrapDeg180(*tb.gimbal_yaw_deg - *ta.gimbal_yaw_deg); else std::cout << std::setw(14) << "-";
    if (gps_shift) {
      std::cout << std::setw(16) << (std::to_string(static_cast<int>(gps_shift->x())) + "," + std::to_string(static_cast<int>(gps_shift->y())))
                << std::setw(12) << (al.translation_px - *gps_shift).norm();
    } else {
      std::cout << std::setw(16) << "-" << std::setw(12) << "-";
    }
    if (sift.essential_rotation) {
      std::cout << std::setprecision(1) << std::setw(12) << RadToDeg(*sift.essential_rotation) << std::setw(10) << sift.essential_inliers << std::setprecision(2)
                << std::setw(10) << WrapDeg180(rot - RadToDeg(*sift.essential_rotation));
    } else {
      std::cout << std::setw(12) << "-" << std::setw(10) << "-" << std::setw(10) << "-";
    }
    std::cout << std::setprecision(2) << seconds << (al.rotation_from_prior ? "  (rotation: no Hough peak near the gimbal prior, the prior refined)" : "") << "\n";
  }
  std::cout << "(rotation: of B's content in A's image, positive clockwise on screen; gimbal d yaw = yaw B - yaw A; SIFT: "
               "the similarity part of a RANSAC homography; E: the turn about the optical axis of the relative rotation of a RANSAC "
               "essential matrix with the EXIF focal length, and its inliers; gps shift: where B's nadir point falls in A from the two GPS fixes, "
               "the gimbal yaw of A and the altitude, flat ground)\n";
  return cli::kExitOk;
}

}  // namespace

void AddAlignPairCommand(CLI::App& app) {
  auto o = std::make_shared<AlignOptions>();
  CLI::App* c = app.add_subcommand("align-pair", "Rotation and translation between consecutive overlapping nadir photos by the overhead "
                                                 "localizer's Hough + FDCM modules, beside a SIFT homography and the gimbal yaw difference");
  c->add_option("--image", o->images, "Two or more nadir photos (JPEG with DJI XMP RelativeAltitude); consecutive ones are compared")->required()->check(CLI::ExistingFile);
  c->add_option("--max-shift", o->max_shift, "Translation search window, fraction of the image size")->capture_default_str();
  c->add_flag("--use-priors", o->use_priors, "Restrict the rotation to the gimbal yaw difference +- 15 deg and centre the translation window "
                                             "(+- 15 % of the image) on the GPS-predicted shift, as the localizer does with its priors");
  c->add_option("--working-size", o->overhead.working_size_px, "Long side of the chamfer-matching image, px")->capture_default_str();
  cli::SetRun(c, [o] { return RunAlign(*o); });
}

}  // namespace geoloc::tools
