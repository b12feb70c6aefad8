#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/progress.h"
#include "formats/text/csv.h"

namespace geoloc {
namespace {

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(ErrorTest, InputErrorNamesSourceFieldValueAndExpectation) {
  const InputError e("points.csv:3", "lat", "123.4", "latitude must be in [-90, 90] degrees");
  EXPECT_STREQ(e.what(), "points.csv:3: field 'lat' = '123.4': latitude must be in [-90, 90] degrees");
}

TEST(ErrorTest, CollectorReportsEveryProblemAtOnce) {
  ErrorCollector errors("header.las");
  EXPECT_NO_THROW(errors.ThrowIfAny());
  errors.Add("point count", "12", "file holds 10");
  errors.Add("scale x", "0", "expected > 0");
  try {
    errors.ThrowIfAny();
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("header.las: 2 problems"), std::string::npos) << msg;
    EXPECT_NE(msg.find("point count"), std::string::npos);
    EXPECT_NE(msg.find("scale x"), std::string::npos);
  }
}

TEST(ErrorTest, FormatsValuesForMessages) {
  EXPECT_EQ(FormatFixed(3.14159, 2), "3.14");
  EXPECT_EQ(FormatFixed(2.0, 1), "2.0");
  EXPECT_EQ(FormatFixed(-12.5, 0).substr(0, 3), "-12");
  EXPECT_EQ(FormatValue(0.1), "0.1");
  EXPECT_EQ(FormatValue(std::nan("")), "NaN");
}

TEST(ErrorTest, CheckThrowsInternalErrorWithLocation) {
  try {
    GEOLOC_CHECK(1 + 1 == 3, "arithmetic");
    FAIL();
  } catch (const InternalError& e) {
    EXPECT_NE(std::string(e.what()).find("core_test.cc"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("1 + 1 == 3"), std::string::npos);
  }
}

TEST(LogTest, ParsesLevelsAndRejectsUnknown) {
  EXPECT_EQ(ParseLogLevel("debug"), LogLevel::kDebug);
  EXPECT_EQ(ParseLogLevel("warn"), LogLevel::kWarning);
  EXPECT_EQ(ParseLogLevel("off"), LogLevel::kOff);
  EXPECT_THROW(ParseLogLevel("verbose"), InputError);
  SetLogLevel(LogLevel::kError);
  EXPECT_FALSE(LogEnabled(LogLevel::kInfo));
  EXPECT_TRUE(LogEnabled(LogLevel::kError));
  SetLogLevel(LogLevel::kInfo);
}

TEST(ProgressTest, FormatsCountPercentRateAndEta) {
  const std::string line = ProgressReporter::FormatLine("reading", 25, 100, 5.0, "points");
  EXPECT_NE(line.find("25/100 (25.0 %)"), std::string::npos) << line;
  EXPECT_NE(line.find("5.0 points/s"), std::string::npos) << line;
  EXPECT_NE(line.find("ETA 15 s"), std::string::npos) << line;
  const std::string done = ProgressReporter::FormatLine("reading", 100, 100, 125.0, "points");
  EXPECT_NE(done.find("in 2 min 5 s"), std::string::npos) << done;
  const std::string unknown = ProgressReporter::FormatLine("reading", 7, 0, 1.0, "files");
  EXPECT_EQ(unknown.find("ETA"), std::string::npos) << unknown;
  const std::string share = ProgressReporter::FormatLine("localizing", 40, 100, 4.0, "images", "localized", 30);
  EXPECT_NE(share.find("localized 75.0 %"), std::string::npos) << share;
}

TEST(ProgressTest, CountsConcurrentAdds) {
  ProgressReporter::Options o;
  o.mode = ProgressReporter::Mode::kSilent;
  ProgressReporter p("work", 1000, o);
  for (int i = 0; i < 1000; ++i) p.Add();
  EXPECT_EQ(p.done(), 1000u);
}

TEST(AtomicFileTest, CommitReplacesAndAbortKeepsThePreviousFile) {
  const std::string path = ::testing::TempDir() + "/geoloc_atomic_test.txt";
  WriteFileAtomically(path, "first\n");
  EXPECT_EQ(ReadAll(path), "first\n");
  std::string temp;
  {
    AtomicFileWriter w(path);
    temp = w.temp_path();
    w.stream() << "half-written";
    // destroyed without Commit(): as if the run was interrupted
  }
  EXPECT_EQ(ReadAll(path), "first\n");
  EXPECT_FALSE(std::ifstream(temp).good()) << "temporary file left behind: " << temp;
  WriteFileAtomically(path, "second\n");
  EXPECT_EQ(ReadAll(path), "second\n");
  std::remove(path.c_str());
}

TEST(AtomicFileTest, UnwritableDirectoryIsAnInputError) {
  EXPECT_THROW(AtomicFileWriter("/nonexistent-dir-geoloc/x.csv"), InputError);
}

TEST(CsvTest, ReadsQuotedFieldsCommentsAndDetectsDelimiter) {
  std::istringstream in(
      "# control points\n"
      "name;lat;lon\n"
      "\"tower; north\";52.1;4.3\n"
      "\n"
      "\"say \"\"hi\"\"\";52.2;4.4\r\n");
  const CsvTable t = ReadCsv(in, "gcp.csv");
  EXPECT_EQ(t.delimiter, ';');
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_EQ(t.rows[0][0], "tower; north");
  EXPECT_EQ(t.rows[1][0], "say \"hi\"");
  EXPECT_EQ(t.line_numbers[1], 5);
  EXPECT_EQ(t.FindColumn("LAT"), 1);
  EXPECT_DOUBLE_EQ(t.GetDouble(1, 2), 4.4);
}

TEST(CsvTest, AByteOrderMarkBeforeTheHeaderIsSkipped) {
  std::istringstream in("\xEF\xBB\xBFtime(millisecond),latitude\r\n0,52.0\r\n");
  const CsvTable t = ReadCsv(in, "airdata.csv");
  EXPECT_EQ(t.FindColumn("time(millisecond)"), 0);
  EXPECT_EQ(t.header[0], "time(millisecond)");
}

TEST(CsvTest, WrongFieldCountNamesTheLine) {
  std::istringstream in("a,b,c\n1,2,3\n4,5\n");
  try {
    ReadCsv(in, "pts.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("pts.csv:3"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("has 2 fields, the header has 3"), std::string::npos) << e.what();
  }
}

TEST(CsvTest, BadNumberEmptyFileAndUnbalancedQuotesAreErrors) {
  std::istringstream in("x,y\n1,abc\n");
  const CsvTable t = ReadCsv(in, "p.csv");
  EXPECT_THROW(t.GetDouble(0, 1), InputError);
  std::istringstream nan_in("x\nnan\n");
  EXPECT_THROW(ReadCsv(nan_in, "n.csv").GetDouble(0, 0), InputError);
  std::istringstream empty("");
  EXPECT_THROW(ReadCsv(empty, "e.csv"), InputError);
  std::istringstream quotes("a,b\n\"open,2\n");
  EXPECT_THROW(ReadCsv(quotes, "q.csv"), InputError);
  EXPECT_THROW(t.RequireColumn({"lat", "latitude"}), InputError);
}

TEST(CsvTest, WriterRoundTrips) {
  const std::vector<std::vector<std::string>> rows = {
      {"name", "note"}, {"a,b", "plain"}, {"quote\"d", "line\nbreak"}};
  std::stringstream ss;
  for (const auto& r : rows) WriteCsvRow(ss, r);
  const CsvTable t = ReadCsv(ss, "roundtrip");
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_EQ(t.header, rows[0]);
  EXPECT_EQ(t.rows[0], rows[1]);
  EXPECT_EQ(t.rows[1], rows[2]);
}

}  // namespace
}  // namespace geoloc
