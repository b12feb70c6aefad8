#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "formats/core/error.h"
#include "formats/image/exif.h"

namespace geoloc {
namespace {

std::string MakeJpeg(const std::string& name) {
  const std::string path = ::testing::TempDir() + "/" + name;
  cv::Mat img(48, 64, CV_8UC3, cv::Scalar(40, 120, 200));
  EXPECT_TRUE(cv::imwrite(path, img));
  return path;
}

TEST(ExifTest, GpsAndDjiTagsRoundTrip) {
  const std::string path = MakeJpeg("exif_roundtrip.jpg");
  ImageGeoTags t;
  t.gps_lat_deg = -33.92491234;  // southern and western hemispheres exercise the Ref tags
  t.gps_lon_deg = -70.61234567;
  t.gps_altitude_m = -12.5;
  t.gps_horizontal_error_m = 2.5;
  t.focal_length_mm = 4.5;
  t.focal_length_35mm = 24;
  t.relative_altitude_m = 52.3;
  t.absolute_altitude_m = 2612.4;
  t.gimbal_yaw_deg = -157.36;
  t.gimbal_pitch_deg = -90.0;
  t.gimbal_roll_deg = 0.0;
  t.flight_yaw_deg = 12.5;
  t.make = "DJI";
  t.model = "FC3170";
  t.width_px = 64;
  t.height_px = 48;
  t.datetime_original = "2025:10:05 14:03:27";
  t.subsec_time_original = "25";
  t.offset_time_original = "-05:00";
  WriteImageGeoTags(path, t);
  const ImageGeoTags r = ReadImageGeoTags(path);
  ASSERT_TRUE(r.gps_lat_deg && r.gps_lon_deg);
  EXPECT_NEAR(*r.gps_lat_deg, *t.gps_lat_deg, 1e-9);  // 1e-6 arc-seconds resolution
  EXPECT_NEAR(*r.gps_lon_deg, *t.gps_lon_deg, 1e-9);
  EXPECT_NEAR(*r.gps_altitude_m, -12.5, 1e-9);
  EXPECT_NEAR(*r.gps_horizontal_error_m, 2.5, 1e-9);
  EXPECT_NEAR(*r.focal_length_mm, 4.5, 1e-9);
  EXPECT_NEAR(*r.focal_length_35mm, 24, 1e-9);
  EXPECT_NEAR(*r.relative_altitude_m, 52.3, 1e-9);
  EXPECT_NEAR(*r.absolute_altitude_m, 2612.4, 1e-9);
  EXPECT_NEAR(*r.gimbal_yaw_deg, -157.36, 1e-9);
  EXPECT_NEAR(*r.gimbal_pitch_deg, -90.0, 1e-9);
  EXPECT_NEAR(*r.flight_yaw_deg, 12.5, 1e-9);
  EXPECT_FALSE(r.flight_pitch_deg.has_value());
  EXPECT_EQ(r.make, "DJI");
  EXPECT_EQ(r.model, "FC3170");
  EXPECT_EQ(*r.width_px, 64);
  EXPECT_EQ(r.datetime_original.value_or(""), "2025:10:05 14:03:27");
  EXPECT_EQ(r.subsec_time_original.value_or(""), "25");
  EXPECT_EQ(r.offset_time_original.value_or(""), "-05:00");
  std::remove(path.c_str());
}

TEST(ExifTest, MissingTagsStayEmptyAndBadFilesAreInputErrors) {
  const std::string path = MakeJpeg("exif_empty.jpg");
  const ImageGeoTags r = ReadImageGeoTags(path);
  EXPECT_FALSE(r.gps_lat_deg.has_value());
  EXPECT_FALSE(r.relative_altitude_m.has_value());
  EXPECT_FALSE(r.datetime_original.has_value());
  EXPECT_TRUE(r.make.empty());
  std::remove(path.c_str());
  EXPECT_THROW(ReadImageGeoTags("/nonexistent/photo.jpg"), InputError);
  const std::string junk = ::testing::TempDir() + "/not_an_image.jpg";
  std::ofstream(junk) << "this is not a JPEG";
  EXPECT_THROW(ReadImageGeoTags(junk), InputError);
  std::remove(junk.c_str());
}

}  // namespace
}  // namespace geoloc
