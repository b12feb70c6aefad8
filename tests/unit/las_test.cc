#include <gtest/gtest.h>

#include <cstring>
#include <sstream>

#include "formats/core/error.h"
#include "formats/pointcloud/las.h"

namespace geoloc {
namespace {

LasPoints MakePoints() {
  LasPoints p;
  // UTM-sized coordinates: float32 could not hold them to the millimetre.
  for (int i = 0; i < 1000; ++i) {
    p.xyz.emplace_back(593139.1234 + 0.001 * i, 5763197.5678 - 0.002 * i, 12.3456 + 0.0001 * i);
    p.intensity.push_back(static_cast<std::uint16_t>(i * 37));
    p.classification.push_back(static_cast<std::uint8_t>(i % 2 ? 6 : 2));
    p.user_data.push_back(static_cast<std::uint8_t>(i % 3));
    p.point_source_id.push_back(static_cast<std::uint16_t>(i / 100));
    p.gps_time.push_back(1000.0 + i * 0.5);
  }
  return p;
}

std::string Write(const LasPoints& p, const LasWriteOptions& o = LasWriteOptions()) {
  std::ostringstream out;
  WriteLas(out, p, o);
  return out.str();
}

LasPoints Read(const std::string& bytes, const LasReadOptions& o = LasReadOptions()) {
  std::istringstream in(bytes);
  return ReadLas(in, "test.las", bytes.size(), o);
}

std::string ErrorOf(const std::string& bytes) {
  try {
    Read(bytes);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(LasTest, RoundTripKeepsEveryFieldAndMillimetres) {
  const LasPoints p = MakePoints();
  LasWriteOptions o;
  o.wkt = "PROJCS[\"WGS 84 / UTM zone 31N\"]";
  const std::string bytes = Write(p, o);
  EXPECT_EQ(bytes.size(), 375u + 54u + o.wkt.size() + 1 + 30u * 1000u);
  LasReadOptions ro;
  ro.chunk_points = 64;  // several chunks
  std::uint64_t last = 0;
  ro.progress = [&](std::uint64_t done, std::uint64_t total) {
    EXPECT_EQ(total, 1000u);
    last = done;
  };
  const LasPoints q = Read(bytes, ro);
  EXPECT_EQ(last, 1000u);
  EXPECT_EQ(q.header.version_minor, 4);
  EXPECT_EQ(q.header.point_format, 6);
  EXPECT_EQ(q.header.num_points, 1000u);
  EXPECT_EQ(q.header.wkt, o.wkt);
  ASSERT_EQ(q.xyz.size(), 1000u);
  for (size_t i = 0; i < 1000; ++i) {
    EXPECT_LT((q.xyz[i] - p.xyz[i]).cwiseAbs().maxCoeff(), 0.5e-4 + 1e-9) << i;  // scale 0.1 mm
    EXPECT_EQ(q.intensity[i], p.intensity[i]);
    EXPECT_EQ(q.classification[i], p.classification[i]);
    EXPECT_EQ(q.user_data[i], p.user_data[i]);
    EXPECT_EQ(q.point_source_id[i], p.point_source_id[i]);
    EXPECT_EQ(q.gps_time[i], p.gps_time[i]);
  }
  EXPECT_NEAR(q.header.min.x(), 593139.1234, 1e-9);
}

TEST(LasTest, TruncatedFileNamesTheByteOffset) {
  const std::string bytes = Write(MakePoints());
  const std::string msg = ErrorOf(bytes.substr(0, bytes.size() - 45));
  EXPECT_NE(msg.find("truncated"), std::string::npos) << msg;
  EXPECT_NE(msg.find("998 whole points"), std::string::npos) << msg;
  EXPECT_NE(msg.find("starts at byte " + std::to_string(375 + 998 * 30)), std::string::npos) << msg;
  EXPECT_NE(ErrorOf(bytes.substr(0, 100)).find("at least 227 bytes"), std::string::npos);
  EXPECT_NE(ErrorOf("").find("not a LAS file"), std::string::npos);
  EXPECT_NE(ErrorOf("PK\x03\x04 this is a zip").find("not a LAS file"), std::string::npos);
}

TEST(LasTest, CompressedLazIsRefusedClearly) {
  std::string bytes = Write(MakePoints());
  bytes[104] = static_cast<char>(6 | 0x80);  // LASzip sets the high bit of the point format
  EXPECT_NE(ErrorOf(bytes).find("decompress it first"), std::string::npos);
}

TEST(LasTest, HeaderProblemsAreAllReportedAtOnce) {
  std::string bytes = Write(MakePoints());
  bytes[104] = 12;                                          // unknown point format
  const double zero = 0;
  std::memcpy(&bytes[131], &zero, 8);                       // scale x = 0
  const std::uint32_t legacy = 5;
  std::memcpy(&bytes[107], &legacy, 4);                     // legacy count disagrees with the 64-bit count
  const std::string msg = ErrorOf(bytes);
  EXPECT_NE(msg.find("3 problems"), std::string::npos) << msg;
  EXPECT_NE(msg.find("point data format"), std::string::npos);
  EXPECT_NE(msg.find("scale x"), std::string::npos);
  EXPECT_NE(msg.find("legacy point count"), std::string::npos);
}

TEST(LasTest, ReadsLegacyFormatsAndRejectsUnwritablePoints) {
  // A LAS 1.2 point format 1 file written by hand: 227-byte header, one point.
  std::string b(227 + 28, '\0');
  std::memcpy(&b[0], "LASF", 4);
  b[24] = 1;
  b[25] = 2;
  const std::uint16_t hs = 227, rl = 28;
  const std::uint32_t off = 227, n = 1;
  std::memcpy(&b[94], &hs, 2);
  std::memcpy(&b[96], &off, 4);
  b[104] = 1;
  std::memcpy(&b[105], &rl, 2);
  std::memcpy(&b[107], &n, 4);
  const double scale = 0.01, ox = 84000;
  for (int a = 0; a < 3; ++a) std::memcpy(&b[131 + 8 * a], &scale, 8);
  std::memcpy(&b[155], &ox, 8);
  const std::int32_t x = 80812, y = 44741300, z = 1234;
  std::memcpy(&b[227], &x, 4);
  std::memcpy(&b[231], &y, 4);
  std::memcpy(&b[235], &z, 4);
  b[227 + 15] = static_cast<char>(6 | 0x20);  // class 6 with the synthetic flag bit
  const double t = 42.5;
  std::memcpy(&b[227 + 20], &t, 8);
  const LasPoints p = Read(b);
  ASSERT_EQ(p.xyz.size(), 1u);
  EXPECT_NEAR(p.xyz[0].x(), 84808.12, 1e-9);
  EXPECT_NEAR(p.xyz[0].y(), 447413.0, 1e-9);
  EXPECT_EQ(p.classification[0], 6);
  EXPECT_EQ(p.gps_time[0], 42.5);

  LasPoints bad;
  bad.xyz.emplace_back(NAN, 0, 0);
  std::ostringstream out;
  EXPECT_THROW(WriteLas(out, bad, LasWriteOptions()), InputError);
  LasPoints far;
  far.xyz.emplace_back(0, 0, 0);
  far.xyz.emplace_back(1e6, 0, 0);  // 1000 km at 0.1 mm overflows int32
  EXPECT_THROW(WriteLas(out, far, LasWriteOptions()), InputError);
}

}  // namespace
}  // namespace geoloc
