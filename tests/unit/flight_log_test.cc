#include "formats/flight_log/flight_log.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>

#include "formats/core/error.h"

namespace geoloc {
namespace {

constexpr double kStart = 1780308000.0;  // 2026-06-01 10:00:00 UTC

// The message of the InputError `f` throws ("" when it throws none).
template <typename F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// An AirData export of a straight flight north-east at 10 Hz for `seconds`: the recording started `start_frac`
// seconds after a whole second; datetime(utc) truncated to the second as AirData writes it.
std::string AirDataLog(double start_frac, int seconds, const std::string& height_column = "height_above_takeoff(meters)", double height_scale = 1) {
  std::ostringstream out;
  out << "time(millisecond),datetime(utc),latitude,longitude," << height_column << ",isPhoto,gimbal_heading(degrees),gimbal_pitch(degrees)\n";
  for (int k = 0; k <= seconds * 10; ++k) {
    const double t = kStart + start_frac + 0.1 * k;
    const std::string utc = FormatUtcTime(std::floor(t + 1e-9));
    char row[256];
    std::snprintf(row, sizeof(row), "%d,%s %s,%.9f,%.9f,%.3f,%d,%.2f,-90.0\n", 100 * k, utc.substr(0, 10).c_str(), utc.substr(11, 8).c_str(), 52.0 + 1e-5 * 0.1 * k,
                  4.37 + 1e-5 * 0.1 * k, (30.0 + 0.5 * 0.1 * k) / height_scale, k == 15 ? 1 : 0, 350.0 + 2.0 * 0.1 * k);
    out << row;
  }
  return out.str();
}

TEST(FlightLogTest, AirDataTimesAreRebuiltFromTheWholeSecondsAndTheMillisecondCounter) {
  // Started 0.37 s after a whole second: the rows narrow the start to one sample interval (0.1 s), whose middle
  // is taken.
  const FlightLog log = ParseFlightLog(AirDataLog(0.37, 30), "test.csv");
  EXPECT_EQ(log.layout, "AirData");
  ASSERT_EQ(log.samples.size(), 301u);
  EXPECT_NEAR(log.samples.front().time_utc_s, kStart + 0.37, 0.05 + 1e-6);
  EXPECT_NEAR(log.samples.back().time_utc_s - log.samples.front().time_utc_s, 30.0, 1e-9);
  EXPECT_EQ(log.photo_event_times_s.size(), 1u);
  EXPECT_NEAR(log.samples[10].height_above_takeoff_m, 30.5, 1e-9);
  EXPECT_NEAR(log.samples[10].gimbal_heading_deg, 352.0, 1e-9);
  EXPECT_NEAR(log.samples[0].gimbal_pitch_deg, -90.0, 1e-9);
  EXPECT_TRUE(std::isnan(log.samples[0].gimbal_roll_deg));  // no such column
}

TEST(FlightLogTest, AirDataHeightsInFeetBecomeMetres) {
  const FlightLog log = ParseFlightLog(AirDataLog(0.0, 2, "height_above_takeoff(feet)", 0.3048), "feet.csv");
  EXPECT_NEAR(log.samples[0].height_above_takeoff_m, 30.0, 1e-3);
  EXPECT_NEAR(log.samples[20].height_above_takeoff_m, 31.0, 1e-3);
}

TEST(FlightLogTest, InterpolationIsLinearAndHeadingsTurnTheShortWayThroughNorth) {
  const FlightLog log = ParseFlightLog(AirDataLog(0.0, 30, "height_above_takeoff(meters)"), "test.csv");
  const double t0 = log.samples.front().time_utc_s;
  // 5.03 s in: between two samples; every quantity is linear in time.
  const FlightLogState st = InterpolateFlightLog(log, t0 + 5.03);
  EXPECT_NEAR(st.sample.lat_deg, 52.0 + 1e-5 * 5.03, 1e-9);
  EXPECT_NEAR(st.sample.height_above_takeoff_m, 30.0 + 0.5 * 5.03, 1e-6);
  // 350 + 2 deg/s: 10 s in it is 370 = 10 deg, past north.
  EXPECT_NEAR(InterpolateFlightLog(log, t0 + 10.05).sample.gimbal_heading_deg, 10.1, 1e-6);
  EXPECT_NEAR(InterpolateFlightLog(log, t0 + 4.95).sample.gimbal_heading_deg, 359.9, 1e-6);
  EXPECT_NEAR(st.vertical_speed_mps, 0.5, 1e-4);
  EXPECT_NEAR(st.heading_rate_dps, 2.0, 1e-4);  // epoch seconds in a double: 0.24 us steps
  // 1e-5 deg of latitude and of longitude per second at 52 N: 1.11 m north, 0.685 m east.
  EXPECT_NEAR(st.horizontal_speed_mps, std::hypot(1.112, 0.685), 0.01);
  EXPECT_NEAR(st.interval_s, 0.1, 1e-6);
}

TEST(FlightLogTest, TimesOutsideTheLogOrInItsGapsAreErrors) {
  const FlightLog log = ParseFlightLog(AirDataLog(0.0, 10), "test.csv");
  const double t0 = log.samples.front().time_utc_s;
  EXPECT_NE(ErrorOf([&] { InterpolateFlightLog(log, t0 - 60); }).find("outside the log"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { InterpolateFlightLog(log, t0 + 10 + 3); }).find("--photo-utc-offset"), std::string::npos);
  EXPECT_EQ(ErrorOf([&] { InterpolateFlightLog(log, t0 + 10 + 1); }), "");  // within max_gap_s of the end: held
  FlightLog gappy = log;
  for (size_t i = 50; i < gappy.samples.size(); ++i) gappy.samples[i].time_utc_s += 5.0;  // 5.1 s between samples 49 and 50
  EXPECT_NE(ErrorOf([&] { InterpolateFlightLog(gappy, t0 + 7.0); }).find("gap"), std::string::npos);
}

TEST(FlightLogTest, GeolocLayoutRoundTrips) {
  FlightLog log;
  for (int k = 0; k < 5; ++k) {
    FlightLogSample s;
    s.time_utc_s = kStart + 0.25 * k;
    s.lat_deg = -33.9 + 1e-6 * k;
    s.lon_deg = -70.6;
    s.height_above_takeoff_m = 50 + k;
    s.gimbal_heading_deg = 123.5;
    s.gimbal_pitch_deg = -89.9;
    s.gimbal_roll_deg = std::nan("");
    s.is_photo = k == 2;
    log.samples.push_back(s);
  }
  log.samples[3].lat_deg = log.samples[3].lon_deg = std::nan("");  // no fix
  const std::string path = ::testing::TempDir() + "/flight_log_roundtrip.csv";
  WriteFlightLog(path, log);
  const FlightLog r = ReadFlightLog(path);
  EXPECT_EQ(r.layout, "geoloc");
  ASSERT_EQ(r.samples.size(), 5u);
  for (size_t k = 0; k < 5; ++k) {
    EXPECT_NEAR(r.samples[k].time_utc_s, log.samples[k].time_utc_s, 1e-3);
    EXPECT_EQ(std::isnan(r.samples[k].lat_deg), std::isnan(log.samples[k].lat_deg));
    if (!std::isnan(log.samples[k].lat_deg)) {
      EXPECT_NEAR(r.samples[k].lat_deg, log.samples[k].lat_deg, 1e-9);
    }
    EXPECT_NEAR(r.samples[k].height_above_takeoff_m, log.samples[k].height_above_takeoff_m, 1e-9);
    EXPECT_TRUE(std::isnan(r.samples[k].gimbal_roll_deg));
    EXPECT_EQ(r.samples[k].is_photo, log.samples[k].is_photo);
  }
  EXPECT_EQ(r.photo_event_times_s.size(), 1u);
  std::remove(path.c_str());
}

TEST(FlightLogTest, BadLogsAreErrorsNamingTheLineAndField) {
  EXPECT_NE(ErrorOf([] { ParseFlightLog("a,b,c\n1,2,3\n", "x.csv"); }).find("not a flight log"), std::string::npos);
  const std::string head = "time_utc,lat_deg,lon_deg,height_above_takeoff_m\n";
  EXPECT_NE(ErrorOf([&] { ParseFlightLog(head + "2026-06-01T10:00:00Z,52,4,30\n", "x.csv"); }).find("at least two"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { ParseFlightLog(head + "2026-06-01T10:00:00Z,95,4,30\n2026-06-01T10:00:01Z,52,4,30\n", "x.csv"); }).find("x.csv:2"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ParseFlightLog(head + "2026-06-01T10:00:00Z,nan,4,30\n2026-06-01T10:00:01Z,52,4,30\n", "x.csv"); }).find("lat_deg"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ParseFlightLog(head + "2026-06-01T10:00:01Z,52,4,30\n2026-06-01T10:00:00Z,52,4,30\n", "x.csv"); }).find("increase"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ParseFlightLog(head + "yesterday,52,4,30\n2026-06-01T10:00:00Z,52,4,30\n", "x.csv"); }).find("time_utc"), std::string::npos);
  // AirData rows whose whole seconds and millisecond counter no single start fits (the clock jumped 3 s).
  std::string jumped = AirDataLog(0.0, 2);
  const size_t at = jumped.find("2026-06-01 10:00:01");
  jumped.replace(at, 19, "2026-06-01 10:00:04");
  EXPECT_NE(ErrorOf([&] { ParseFlightLog(jumped, "j.csv"); }).find("clock jumped"), std::string::npos);
  EXPECT_NE(ErrorOf([] { ReadFlightLog("/nonexistent/log.csv"); }).find("cannot open"), std::string::npos);
}

TEST(FlightLogTest, PhotoCaptureTimeFromDateTimeOriginalSubSecondsAndTheUtcOffset) {
  ImageGeoTags t;
  t.datetime_original = "2026:06:01 11:01:22";  // local, UTC+1
  t.subsec_time_original = "44";
  // Truncated to 10 ms: the middle of [.44, .45).
  const PhotoCaptureTime c = PhotoCaptureTimeUtc(t, "p.jpg", 1.0);
  EXPECT_NEAR(c.time_utc_s, kStart + 82.445, 1e-6);
  EXPECT_NEAR(c.resolution_s, 0.01, 1e-12);
  t.offset_time_original = "+01:00";
  EXPECT_NEAR(PhotoCaptureTimeUtc(t, "p.jpg", std::nullopt).time_utc_s, kStart + 82.445, 1e-6);
  EXPECT_NEAR(PhotoCaptureTimeUtc(t, "p.jpg", 2.0).time_utc_s, kStart + 82.445 - 3600, 1e-6);  // the option wins
  t.subsec_time_original.reset();
  EXPECT_NEAR(PhotoCaptureTimeUtc(t, "p.jpg", std::nullopt).time_utc_s, kStart + 82.5, 1e-6);
  t.offset_time_original.reset();
  EXPECT_NE(ErrorOf([&] { PhotoCaptureTimeUtc(t, "p.jpg", std::nullopt); }).find("OffsetTimeOriginal"), std::string::npos);
  t.subsec_time_original = "4a";
  EXPECT_NE(ErrorOf([&] { PhotoCaptureTimeUtc(t, "p.jpg", 1.0); }).find("SubSecTimeOriginal"), std::string::npos);
  t.subsec_time_original.reset();
  t.datetime_original = "2026-06-01";
  EXPECT_NE(ErrorOf([&] { PhotoCaptureTimeUtc(t, "p.jpg", 1.0); }).find("DateTimeOriginal"), std::string::npos);
  EXPECT_NE(ErrorOf([] { PhotoCaptureTimeUtc(ImageGeoTags(), "p.jpg", 1.0); }).find("p.jpg"), std::string::npos);
}

TEST(FlightLogTest, APhotoKeepsItsOwnTagsAndTakesTheRestWithTheTimingsSigma) {
  const FlightLog log = ParseFlightLog(AirDataLog(0.0, 30), "test.csv");
  ImageGeoTags photo;
  const double t0 = log.samples.front().time_utc_s;
  // A capture instant 12.345 s after the log's first sample, in local time UTC+2.
  const double local = t0 + 12.345 + 7200;
  const std::string s = FormatUtcTime(std::floor(local));
  photo.datetime_original = s.substr(0, 4) + ":" + s.substr(5, 2) + ":" + s.substr(8, 2) + " " + s.substr(11, 8);
  char sub[8];
  std::snprintf(sub, sizeof(sub), "%03d", static_cast<int>(std::floor((local - std::floor(local)) * 1000 + 1e-6)));
  photo.subsec_time_original = sub;
  photo.relative_altitude_m = 99.0;  // its own: kept
  FlightLogMatchOptions o;
  o.utc_offset_h = 2.0;
  o.clock_sigma_s = 0.0;
  o.gps_sigma_m = 2.5;
  FlightLogMatch m;
  const ImageGeoTags t = TagsFromFlightLog(log, photo, "p.jpg", o, &m);
  EXPECT_NEAR(m.capture.time_utc_s, t0 + 12.3455, 1e-3);
  ASSERT_TRUE(t.gps_lat_deg && t.gps_lon_deg && t.gimbal_pitch_deg && t.gimbal_yaw_deg);
  EXPECT_NEAR(*t.gps_lat_deg, 52.0 + 1e-5 * 12.3455, 3e-8);
  EXPECT_NEAR(*t.gps_horizontal_error_m, 2.5, 1e-12);
  EXPECT_NEAR(*t.relative_altitude_m, 99.0, 1e-12);
  EXPECT_NEAR(*t.gimbal_yaw_deg, 350.0 + 2.0 * 12.3455 - 360.0, 5e-3);  // heading 14.7 deg, as DJI's (-180, 180]
  EXPECT_EQ(m.filled, (std::vector<std::string>{"GPS position", "gimbal attitude"}));
  // Milliseconds: sigma 1 ms / sqrt(12); the speeds turn it into metres and degrees.
  EXPECT_NEAR(m.time_sigma_s, 0.001 / std::sqrt(12.0), 1e-9);
  EXPECT_NEAR(m.height_sigma_m, 0.5 * m.time_sigma_s, 1e-9);
  EXPECT_NEAR(m.heading_sigma_deg, 2.0 * m.time_sigma_s, 1e-9);
  EXPECT_NEAR(m.position_sigma_m, m.state.horizontal_speed_mps * m.time_sigma_s, 1e-12);
  EXPECT_FALSE(HasOwnPositionTags(photo));
  EXPECT_TRUE(HasOwnPositionTags(t));
  o.gps_sigma_m = 0;
  EXPECT_NE(ErrorOf([&] { TagsFromFlightLog(log, photo, "p.jpg", o, &m); }).find("gps_sigma_m"), std::string::npos);
}

TEST(FlightLogTest, ThePhotoEventInsideTheCaptureSecondGivesTheInstant) {
  const FlightLog log = ParseFlightLog(AirDataLog(0.0, 10), "test.csv");  // one photo event, at the 16th sample (1.5 s in)
  ASSERT_EQ(log.photo_event_times_s.size(), 1u);
  EXPECT_NEAR(log.sample_interval_s, 0.1, 1e-6);
  const double event = log.photo_event_times_s[0];
  EXPECT_NEAR(event - log.samples.front().time_utc_s, 1.5, 1e-6);
  ImageGeoTags photo;
  photo.datetime_original = "2026:06:01 10:00:01";  // UTC, whole seconds: the event lies inside that second
  FlightLogMatchOptions o;
  o.utc_offset_h = 0.0;
  o.use_photo_events = true;
  FlightLogMatch m;
  TagsFromFlightLog(log, photo, "p.jpg", o, &m);
  EXPECT_TRUE(m.from_photo_event);
  EXPECT_NEAR(m.capture.time_utc_s, event - 0.05, 1e-6);  // the shutter in (event - 0.1 s, event]
  EXPECT_NEAR(m.time_sigma_s, 0.1 / std::sqrt(12.0), 1e-6);  // the sample interval of epoch seconds in doubles
  EXPECT_TRUE(m.warnings.empty());
  // A photo 4 s later has no event near it: its DateTimeOriginal instant stays, and the result says why.
  photo.datetime_original = "2026:06:01 10:00:05";
  TagsFromFlightLog(log, photo, "p.jpg", o, &m);
  EXPECT_FALSE(m.from_photo_event);
  EXPECT_NEAR(m.capture.time_utc_s, 1780308005.5, 1e-6);
  ASSERT_EQ(m.warnings.size(), 1u);
  EXPECT_NE(m.warnings[0].find("0 photo events"), std::string::npos) << m.warnings[0];
  // Without use_photo_events the events still check the clock.
  o.use_photo_events = false;
  TagsFromFlightLog(log, photo, "p.jpg", o, &m);
  ASSERT_TRUE(m.photo_event_offset_s.has_value());
  EXPECT_NEAR(*m.photo_event_offset_s, event - 1780308005.5, 1e-6);
  ASSERT_EQ(m.warnings.size(), 1u);
  EXPECT_NE(m.warnings[0].find("--photo-utc-offset"), std::string::npos) << m.warnings[0];
}

}  // namespace
}  // namespace geoloc
