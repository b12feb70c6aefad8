#include "formats/image/exif.h"

#include <exiv2/exiv2.hpp>

#include <cmath>
#include <cstdio>
#include <mutex>
#include <sstream>

#include "formats/core/error.h"

namespace geoloc {
namespace {

constexpr const char* kDjiNs = "http://www.dji.com/drone-dji/1.0/";
constexpr const char* kGeolocNs = "http://geoloc.dev/xmp/1.0/";

void InitExiv2() {
  static std::once_flag once;
  std::call_once(once, [] {
    Exiv2::XmpParser::initialize();
    Exiv2::LogMsg::setLevel(Exiv2::LogMsg::mute);
    for (const auto& [ns, prefix] : {std::pair{kDjiNs, "drone-dji"}, std::pair{kGeolocNs, "geoloc"}}) {
      try {
        Exiv2::XmpProperties::registerNs(ns, prefix);
      } catch (const Exiv2::AnyError&) {
        // already registered
      }
    }
  });
}

// Degrees -> "d/1 m/1 s*1e6/1e6" as EXIF GPS rationals.
std::string DmsRational(double deg) {
  deg = std::abs(deg);
  const double d = std::floor(deg);
  const double m_full = (deg - d) * 60.0;
  const double m = std::floor(m_full);
  const double s = (m_full - m) * 60.0;
  std::ostringstream out;
  out << static_cast<long long>(d) << "/1 " << static_cast<long long>(m) << "/1 " << std::llround(s * 1e6) << "/1000000";
  return out.str();
}

std::string Rational(double v, long long denom = 1000) {
  std::ostringstream out;
  out << std::llround(std::abs(v) * static_cast<double>(denom)) << "/" << denom;
  return out.str();
}

std::optional<double> ExifNumber(const Exiv2::ExifData& exif, const char* key) {
  const auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end() || it->count() == 0) return std::nullopt;
  const double v = it->toFloat(0);
  if (!std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<double> ExifDms(const Exiv2::ExifData& exif, const char* key, const char* ref_key, char negative) {
  const auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end() || it->count() < 3) return std::nullopt;
  double v = it->toFloat(0) + it->toFloat(1) / 60.0 + it->toFloat(2) / 3600.0;
  const auto ref = exif.findKey(Exiv2::ExifKey(ref_key));
  if (ref != exif.end() && !ref->toString().empty() && ref->toString()[0] == negative) v = -v;
  return v;
}

std::optional<double> XmpNumber(const Exiv2::XmpData& xmp, const std::string& key) {
  const auto it = xmp.findKey(Exiv2::XmpKey(key));
  if (it == xmp.end()) return std::nullopt;
  const std::string s = it->toString();
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end == s.c_str() || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::string SignedText(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%+.*f", decimals, v);
  return buf;
}

}  // namespace

ImageGeoTags ReadImageGeoTags(const std::string& path) {
  InitExiv2();
  ImageGeoTags t;
  try {
    auto image = Exiv2::ImageFactory::open(path);
    image->readMetadata();
    const Exiv2::ExifData& exif = image->exifData();
    const Exiv2::XmpData& xmp = image->xmpData();
    t.gps_lat_deg = ExifDms(exif, "Exif.GPSInfo.GPSLatitude", "Exif.GPSInfo.GPSLatitudeRef", 'S');
    t.gps_lon_deg = ExifDms(exif, "Exif.GPSInfo.GPSLongitude", "Exif.GPSInfo.GPSLongitudeRef", 'W');
    t.gps_altitude_m = ExifNumber(exif, "Exif.GPSInfo.GPSAltitude");
    if (t.gps_altitude_m) {
      const auto ref = exif.findKey(Exiv2::ExifKey("Exif.GPSInfo.GPSAltitudeRef"));
      if (ref != exif.end() && ref->toLong(0) == 1) t.gps_altitude_m = -*t.gps_altitude_m;
    }
    t.gps_horizontal_error_m = ExifNumber(exif, "Exif.GPSInfo.GPSHPositioningError");
    t.focal_length_mm = ExifNumber(exif, "Exif.Photo.FocalLength");
    t.focal_length_35mm = ExifNumber(exif, "Exif.Photo.FocalLengthIn35mmFilm");
    if (const auto w = ExifNumber(exif, "Exif.Photo.PixelXDimension")) t.width_px = static_cast<int>(*w);
    if (const auto h = ExifNumber(exif, "Exif.Photo.PixelYDimension")) t.height_px = static_cast<int>(*h);
    const auto make = exif.findKey(Exiv2::ExifKey("Exif.Image.Make"));
    if (make != exif.end()) t.make = make->toString();
    const auto model = exif.findKey(Exiv2::ExifKey("Exif.Image.Model"));
    if (model != exif.end()) t.model = model->toString();
    const auto text = [&exif](const char* key) -> std::optional<std::string> {
      const auto it = exif.findKey(Exiv2::ExifKey(key));
      if (it == exif.end() || it->count() == 0) return std::nullopt;
      std::string v = it->toString();
      while (!v.empty() && (v.back() == ' ' || v.back() == '\0')) v.pop_back();
      if (v.empty()) return std::nullopt;
      return v;
    };
    t.datetime_original = text("Exif.Photo.DateTimeOriginal");
    t.subsec_time_original = text("Exif.Photo.SubSecTimeOriginal");
    t.offset_time_original = text("Exif.Photo.OffsetTimeOriginal");
    t.relative_altitude_m = XmpNumber(xmp, "Xmp.drone-dji.RelativeAltitude");
    t.absolute_altitude_m = XmpNumber(xmp, "Xmp.drone-dji.AbsoluteAltitude");
    t.gimbal_yaw_deg = XmpNumber(xmp, "Xmp.drone-dji.GimbalYawDegree");
    t.gimbal_pitch_deg = XmpNumber(xmp, "Xmp.drone-dji.GimbalPitchDegree");
    t.gimbal_roll_deg = XmpNumber(xmp, "Xmp.drone-dji.GimbalRollDegree");
    t.flight_yaw_deg = XmpNumber(xmp, "Xmp.drone-dji.FlightYawDegree");
    t.flight_pitch_deg = XmpNumber(xmp, "Xmp.drone-dji.FlightPitchDegree");
    t.flight_roll_deg = XmpNumber(xmp, "Xmp.drone-dji.FlightRollDegree");
  } catch (const Exiv2::AnyError& e) {
    throw InputError(path, "image metadata", "", std::string("Exiv2 cannot read it: ") + e.what());
  }
  return t;
}

void WriteImageGeoTags(const std::string& path, const ImageGeoTags& t) {
  InitExiv2();
  try {
    auto image = Exiv2::ImageFactory::open(path);
    image->readMetadata();
    Exiv2::ExifData& exif = image->exifData();
    Exiv2::XmpData& xmp = image->xmpData();
    if (!t.make.empty()) exif["Exif.Image.Make"] = t.make;
    if (!t.model.empty()) exif["Exif.Image.Model"] = t.model;
    if (t.gps_lat_deg && t.gps_lon_deg) {
      exif["Exif.GPSInfo.GPSVersionID"] = "2 3 0 0";
      exif["Exif.GPSInfo.GPSLatitudeRef"] = *t.gps_lat_deg < 0 ? "S" : "N";
      exif["Exif.GPSInfo.GPSLatitude"] = DmsRational(*t.gps_lat_deg);
      exif["Exif.GPSInfo.GPSLongitudeRef"] = *t.gps_lon_deg < 0 ? "W" : "E";
      exif["Exif.GPSInfo.GPSLongitude"] = DmsRational(*t.gps_lon_deg);
      exif["Exif.GPSInfo.GPSMapDatum"] = "WGS-84";
    }
    if (t.gps_altitude_m) {
      exif["Exif.GPSInfo.GPSAltitudeRef"] = Exiv2::byte(*t.gps_altitude_m < 0 ? 1 : 0);
      exif["Exif.GPSInfo.GPSAltitude"] = Exiv2::URational(static_cast<std::uint32_t>(std::llround(std::abs(*t.gps_altitude_m) * 1000)), 1000);
    }
    if (t.gps_horizontal_error_m) exif["Exif.GPSInfo.GPSHPositioningError"] = Rational(*t.gps_horizontal_error_m);
    if (t.focal_length_mm) exif["Exif.Photo.FocalLength"] = Rational(*t.focal_length_mm, 100);
    if (t.focal_length_35mm) exif["Exif.Photo.FocalLengthIn35mmFilm"] = static_cast<std::uint16_t>(std::lround(*t.focal_length_35mm));
    if (t.width_px) exif["Exif.Photo.PixelXDimension"] = static_cast<std::uint32_t>(*t.width_px);
    if (t.height_px) exif["Exif.Photo.PixelYDimension"] = static_cast<std::uint32_t>(*t.height_px);
    if (t.datetime_original) exif["Exif.Photo.DateTimeOriginal"] = *t.datetime_original;
    if (t.subsec_time_original) exif["Exif.Photo.SubSecTimeOriginal"] = *t.subsec_time_original;
    if (t.offset_time_original) exif["Exif.Photo.OffsetTimeOriginal"] = *t.offset_time_original;
    auto put_xmp = [&](const char* key, const std::optional<double>& v, int decimals) {
      if (v) xmp[key] = SignedText(*v, decimals);
    };
    put_xmp("Xmp.drone-dji.RelativeAltitude", t.relative_altitude_m, 2);
    put_xmp("Xmp.drone-dji.AbsoluteAltitude", t.absolute_altitude_m, 2);
    put_xmp("Xmp.drone-dji.GimbalYawDegree", t.gimbal_yaw_deg, 2);
    put_xmp("Xmp.drone-dji.GimbalPitchDegree", t.gimbal_pitch_deg, 2);
    put_xmp("Xmp.drone-dji.GimbalRollDegree", t.gimbal_roll_deg, 2);
    put_xmp("Xmp.drone-dji.FlightYawDegree", t.flight_yaw_deg, 2);
    put_xmp("Xmp.drone-dji.FlightPitchDegree", t.flight_pitch_deg, 2);
    put_xmp("Xmp.drone-dji.FlightRollDegree", t.flight_roll_deg, 2);
    image->writeMetadata();
  } catch (const Exiv2::AnyError& e) {
    throw InputError(path, "image metadata", "", std::string("Exiv2 cannot write it: ") + e.what());
  }
}

void WritePoseGeoTags(const std::string& path, const PoseGeoTags& t) {
  InitExiv2();
  for (const double v : {t.lat_deg, t.lon_deg, t.altitude_msl_m, t.h_ellipsoidal_m, t.heading_deg, t.pitch_deg, t.roll_deg}) {
    if (!std::isfinite(v)) throw InputError(path, "pose", "NaN", "refusing to write a non-finite pose into the image");
  }
  try {
    auto image = Exiv2::ImageFactory::open(path);
    image->readMetadata();
    Exiv2::ExifData& exif = image->exifData();
    Exiv2::XmpData& xmp = image->xmpData();
    exif["Exif.GPSInfo.GPSVersionID"] = "2 3 0 0";
    exif["Exif.GPSInfo.GPSLatitudeRef"] = t.lat_deg < 0 ? "S" : "N";
    exif["Exif.GPSInfo.GPSLatitude"] = DmsRational(t.lat_deg);
    exif["Exif.GPSInfo.GPSLongitudeRef"] = t.lon_deg < 0 ? "W" : "E";
    exif["Exif.GPSInfo.GPSLongitude"] = DmsRational(t.lon_deg);
    exif["Exif.GPSInfo.GPSMapDatum"] = "WGS-84";
    exif["Exif.GPSInfo.GPSAltitudeRef"] = Exiv2::byte(t.altitude_msl_m < 0 ? 1 : 0);
    exif["Exif.GPSInfo.GPSAltitude"] = Exiv2::URational(static_cast<std::uint32_t>(std::llround(std::abs(t.altitude_msl_m) * 1000)), 1000);
    double heading = std::fmod(t.heading_deg, 360.0);
    if (heading < 0) heading += 360.0;
    exif["Exif.GPSInfo.GPSImgDirectionRef"] = "T";
    exif["Exif.GPSInfo.GPSImgDirection"] = Rational(heading, 100);
    if (t.sigma_position_m) exif["Exif.GPSInfo.GPSHPositioningError"] = Rational(*t.sigma_position_m);
    xmp["Xmp.geoloc.Yaw"] = SignedText(heading, 4);
    xmp["Xmp.geoloc.Pitch"] = SignedText(t.pitch_deg, 4);
    xmp["Xmp.geoloc.Roll"] = SignedText(t.roll_deg, 4);
    xmp["Xmp.geoloc.EllipsoidalHeight"] = SignedText(t.h_ellipsoidal_m, 3);
    if (t.sigma_position_m) xmp["Xmp.geoloc.PositionSigma"] = SignedText(*t.sigma_position_m, 3);
    if (!t.map_revision.empty()) xmp["Xmp.geoloc.MapRevision"] = t.map_revision;
    image->writeMetadata();
  } catch (const Exiv2::AnyError& e) {
    throw InputError(path, "image metadata", "", std::string("Exiv2 cannot write it: ") + e.what());
  }
}

}  // namespace geoloc
