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
};

// Reads the tags of an image file. Throws InputError if the file cannot be opened or is not an image Exiv2
// knows; missing tags stay empty.
ImageGeoTags ReadImageGeoTags(const std::string& path);

// Writes the given (non-empty) tags into an existing image file in place, keeping its other metadata.
void WriteImageGeoTags(const std::string& path, const ImageGeoTags& tags);

}  // namespace geoloc
