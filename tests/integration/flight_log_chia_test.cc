// Real data: a DJI Mavic Air 2 flight over Chia (../shared/data/chia-nadir-drone) taken as a flight log sampled at
// its photos (the EXIF table of 69 photos, one every 2 s along its runs), leave one out: each held-out photo of
// `images/`, its capture time read from the real JPEG (DateTimeOriginal, local time UTC-5, whole seconds), gets
// its GPS position, height and gimbal from its neighbours 4 s apart. The prediction must fall within the sigma the
// timing adds (speed x 0.3 s) of the photo's own GPS fix, within 0.3 m of its own RelativeAltitude and within the
// default 5 deg yaw sigma of its own gimbal yaw.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "formats/flight_log/flight_log.h"
#include "formats/geometry/angles.h"
#include "formats/image/exif.h"
#include "formats/text/csv.h"
#include "tests/integration/shared_data.h"

namespace geoloc {
namespace {

const std::string kDir = SharedDataset("chia-nadir-drone");
constexpr double kUtcOffsetH = -5.0;  // Colombia

// "YYYY:MM:DD HH:MM:SS" local -> the middle of that second in UTC, through the library's own reading.
double UtcOf(const std::string& datetime_original) {
  ImageGeoTags t;
  t.datetime_original = datetime_original;
  return PhotoCaptureTimeUtc(t, "csv", kUtcOffsetH).time_utc_s;
}

TEST(FlightLogChia, PhotosBetweenTheirNeighboursLandWithinTheTimingSigma) {
  const CsvTable table = ReadCsvFile(kDir + "/exif_all_present_images.csv");
  ASSERT_GE(table.rows.size(), 60u);
  const int name = table.RequireColumn({"FileName"}), time = table.RequireColumn({"DateTimeOriginal"});
  const int lat = table.RequireColumn({"GPSLatitude"}), lon = table.RequireColumn({"GPSLongitude"});
  const int height = table.RequireColumn({"RelativeAltitude"}), yaw = table.RequireColumn({"GimbalYawDegree"});
  const int pitch = table.RequireColumn({"GimbalPitchDegree"}), roll = table.RequireColumn({"GimbalRollDegree"});
  int tested = 0;
  for (const std::string held_out : {"DJI_0018.JPG", "DJI_0048.JPG", "DJI_0114.JPG", "DJI_0118.JPG", "DJI_0122.JPG"}) {
    const std::string path = kDir + "/images/" + held_out;
    ASSERT_TRUE(std::filesystem::exists(path)) << "test data missing: " << path;
    FlightLog log;
    log.source = "exif_all_present_images.csv without " + held_out;
    for (size_t r = 0; r < table.rows.size(); ++r) {
      if (table.rows[r][static_cast<size_t>(name)] == held_out) continue;
      FlightLogSample s;
      s.time_utc_s = UtcOf(table.rows[r][static_cast<size_t>(time)]);
      s.lat_deg = table.GetDouble(r, lat);
      s.lon_deg = table.GetDouble(r, lon);
      s.height_above_takeoff_m = table.GetDouble(r, height);
      s.gimbal_heading_deg = WrapDeg360(table.GetDouble(r, yaw));
      s.gimbal_pitch_deg = table.GetDouble(r, pitch);
      s.gimbal_roll_deg = table.GetDouble(r, roll);
      log.samples.push_back(s);
    }
    std::sort(log.samples.begin(), log.samples.end(), [](const FlightLogSample& a, const FlightLogSample& b) { return a.time_utc_s < b.time_utc_s; });
    const ImageGeoTags own = ReadImageGeoTags(path);  // the real JPEG: DJI's DateTimeOriginal, no SubSec, no offset
    ASSERT_TRUE(own.datetime_original && own.gps_lat_deg && own.gps_lon_deg && own.relative_altitude_m && own.gimbal_yaw_deg) << held_out;
    EXPECT_FALSE(own.subsec_time_original.has_value()) << held_out;
    ImageGeoTags bare;  // the photo as a camera without a link to the flight controller would write it
    bare.datetime_original = own.datetime_original;
    FlightLogMatchOptions o;
    o.utc_offset_h = kUtcOffsetH;
    o.max_gap_s = 5.0;  // the log's samples are 2 s apart, 4 s around the held-out photo
    FlightLogMatch m;
    const ImageGeoTags filled = TagsFromFlightLog(log, bare, path, o, &m);
    ASSERT_TRUE(filled.gps_lat_deg && filled.relative_altitude_m && filled.gimbal_yaw_deg) << held_out;
    constexpr double kMetresPerDeg = DegToRad(6371008.8);
    const double north = (*filled.gps_lat_deg - *own.gps_lat_deg) * kMetresPerDeg;
    const double east = (*filled.gps_lon_deg - *own.gps_lon_deg) * kMetresPerDeg * std::cos(DegToRad(*own.gps_lat_deg));
    const double error_m = std::hypot(north, east);
    const double yaw_error = std::abs(WrapDeg180(*filled.gimbal_yaw_deg - *own.gimbal_yaw_deg));
    std::printf("%s at %s: %.1f m/s, GPS %.2f m off its own fix (timing sigma %.2f m), height %+.2f m, yaw %.2f deg\n", held_out.c_str(),
                FormatUtcTime(m.capture.time_utc_s).c_str(), m.state.horizontal_speed_mps, error_m, m.position_sigma_m,
                *filled.relative_altitude_m - *own.relative_altitude_m, yaw_error);
    EXPECT_NEAR(m.time_sigma_s, std::hypot(1 / std::sqrt(12.0), 0.1), 1e-9) << held_out;  // whole seconds and the default clock sigma
    EXPECT_GT(m.state.horizontal_speed_mps, 5.0) << held_out;  // the runs are flown at 8-13 m/s
    EXPECT_LE(error_m, m.position_sigma_m) << held_out;
    EXPECT_LE(std::abs(*filled.relative_altitude_m - *own.relative_altitude_m), 0.3) << held_out;
    EXPECT_LE(yaw_error, 5.0) << held_out;
    ++tested;
  }
  EXPECT_EQ(tested, 5);
}

}  // namespace
}  // namespace geoloc
