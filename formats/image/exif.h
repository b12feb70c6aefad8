#pragma once
// EXIF and XMP tags of images that geoloc reads and writes (Exiv2): GPS position, focal length, and the DJI XMP
// tags of drone photos (drone-dji namespace: RelativeAltitude, gimbal and flight attitude).
#include <optional>
#include <string>

namespace geoloc {

struct ImageGeoTags {
  std::optional<double> gps_lat_deg;       // WGS84, positive north
  std::optional<double> gps_lon_deg;       // positive east
  std::optional<double> gps_altitude_m;    // EXIF GPSAltitude (with GPSAltitudeRef; DJI writes the relative altitude)
  std::optional<double> gps_horizontal_error_m;  // EXIF GPSHPositioningError
  std::optional<double> focal_length_mm;
  std::optional<double> focal_length_35mm;  // FocalLengthIn35mmFilm
  std::optional<double> relative_altitude_m;  // XMP drone-dji:RelativeAltitude, above the take-off point
  std::optional<double> absolute_altitude_m;  // XMP drone-dji:AbsoluteAltitude
  std::optional<double> gimbal_yaw_deg, gimbal_pitch_deg, gimbal_roll_deg;  // drone-dji:Gimbal*Degree
  std::optional<double> flight_yaw_deg, flight_pitch_deg, flight_roll_deg;  // drone-dji:Flight*Degree
  std::string make, model;
  std::optional<int> width_px, height_px;  // EXIF PixelXDimension / PixelYDimension
  // Capture time: EXIF DateTimeOriginal "YYYY:MM:DD HH:MM:SS" (the camera's clock, local time), SubSecTimeOriginal
  // (digits of the fraction of that second) and OffsetTimeOriginal ("+HH:MM", the clock minus UTC; rarely written).
  std::optional<std::string> datetime_original, subsec_time_original, offset_time_original;
};

// Reads the tags of an image file. Throws InputError if the file cannot be opened or is not an image Exiv2
// knows; missing tags stay empty.
ImageGeoTags ReadImageGeoTags(const std::string& path);

// Writes the given (non-empty) tags into an existing image file in place, keeping its other metadata.
void WriteImageGeoTags(const std::string& path, const ImageGeoTags& tags);

// A localized pose, written back into an image (geoloc-localize export --format exif). XMP namespace
// "http://geoloc.dev/xmp/1.0/" (prefix geoloc): Yaw/Pitch/Roll, EllipsoidalHeight, PositionSigma, MapRevision.
struct PoseGeoTags {
  double lat_deg = 0, lon_deg = 0;  // WGS84
  double altitude_msl_m = 0;        // above the EGM96 geoid (EXIF GPSAltitude is "above sea level")
  double h_ellipsoidal_m = 0;       // above the WGS84 ellipsoid
  double heading_deg = 0;           // yaw: true north = 0, clockwise (also EXIF GPSImgDirection, ref T)
  double pitch_deg = 0;             // 0 = optical axis horizontal, -90 = nadir (the DJI gimbal convention)
  double roll_deg = 0;              // about the optical axis, positive = clockwise as seen from behind the camera
  std::optional<double> sigma_position_m;  // 1-sigma, also EXIF GPSHPositioningError
  std::string map_revision;
};
// Writes the pose tags into an existing image file in place (other metadata kept); throws InputError naming the
// file when Exiv2 cannot write it.
void WritePoseGeoTags(const std::string& path, const PoseGeoTags& tags);

}  // namespace geoloc
