// The results file (docs/formats/results.md): round trip, resume, refusals, atomic merge output.
#include "formats/results/results_store.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "formats/core/error.h"

namespace geoloc {
namespace {

namespace fs = std::filesystem;

class ResultsStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("geoloc_results_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  static StoredResult Result(const std::string& key, const std::string& status, const std::string& rev = "rev1") {
    return {key, "/images/" + key, status, "{\"image\": \"/images/" + key + "\", \"status\": \"" + status + "\", \"map_revision\": \"" + rev + "\"}\n"};
  }
  fs::path dir_;
};

TEST_F(ResultsStoreTest, RoundTripAndResume) {
  {
    ResultsStore s = ResultsStore::OpenForWriting(Path("r.sqlite"), "rev1", "{\"mode\":\"ground\"}");
    s.Put(Result("b.jpg", "localized"));
    s.Put(Result("a.jpg", "not_localized"));
    s.Put(Result("a.jpg", "localized"));  // replaces
    EXPECT_EQ(s.Count(), 2);
  }
  ResultsStore s = ResultsStore::OpenForWriting(Path("r.sqlite"), "rev1", "{\"mode\":\"other\"}");
  EXPECT_EQ(s.options_json(), "{\"mode\":\"ground\"}");  // the options the file was created with
  EXPECT_EQ(s.format_version(), "1.0");
  EXPECT_EQ(s.Keys(), (std::set<std::string>{"a.jpg", "b.jpg"}));
  const auto all = ResultsStore::OpenForReading(Path("r.sqlite")).ReadAll();
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].key, "a.jpg");
  EXPECT_EQ(all[0].status, "localized");
  EXPECT_EQ(all[1].json, Result("b.jpg", "localized").json);  // byte for byte
  EXPECT_NO_THROW(s.Validate());
}

TEST_F(ResultsStoreTest, RefusesAnotherMapRevisionAndForeignFiles) {
  { ResultsStore::OpenForWriting(Path("r.sqlite"), "rev1", "{}").Put(Result("a.jpg", "localized")); }
  try {
    ResultsStore::OpenForWriting(Path("r.sqlite"), "rev2", "{}");
    FAIL() << "another map revision was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("another map"), std::string::npos) << e.what();
  }
  std::ofstream(Path("notes.txt")) << "hello";
  EXPECT_THROW(ResultsStore::OpenForWriting(Path("notes.txt"), "rev1", "{}"), InputError);
  EXPECT_THROW(ResultsStore::OpenForReading(Path("missing.sqlite")), InputError);
  EXPECT_THROW(ResultsStore::OpenForWriting(dir_.string(), "rev1", "{}"), InputError);  // a directory
}

TEST_F(ResultsStoreTest, RefusesANewerMajorVersion) {
  { ResultsStore::OpenForWriting(Path("r.sqlite"), "rev1", "{}"); }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(Path("r.sqlite").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE geoloc_results_meta SET value = '2.0' WHERE key = 'format_version'", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  try {
    ResultsStore::OpenForReading(Path("r.sqlite"));
    FAIL() << "a newer major version was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("2.0"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("newer geoloc"), std::string::npos) << e.what();
  }
}

TEST_F(ResultsStoreTest, ValidateFindsInconsistentRows) {
  { ResultsStore::OpenForWriting(Path("r.sqlite"), "rev1", "{}").Put(Result("a.jpg", "localized", "revX")); }
  EXPECT_THROW(ResultsStore::OpenForReading(Path("r.sqlite")).Validate(), InputError);
}

TEST_F(ResultsStoreTest, WritesMergedFilesAtomicallyAndReadsJsonDirectories) {
  WriteResultsFile(Path("m.sqlite"), "rev1", "{}", {Result("a.jpg", "localized"), Result("b.jpg", "error")});
  const ResultsStore m = ResultsStore::OpenForReading(Path("m.sqlite"));
  EXPECT_EQ(m.Count(), 2);
  EXPECT_NO_THROW(m.Validate());
  for (const auto& e : fs::directory_iterator(dir_)) EXPECT_EQ(e.path().string().find(".tmp-"), std::string::npos) << e.path();
  // A write-ahead log beside the target belongs to the old file: refused, the old file kept.
  std::ofstream(Path("m.sqlite-wal")) << "not empty";
  EXPECT_THROW(WriteResultsFile(Path("m.sqlite"), "rev1", "{}", {Result("c.jpg", "localized")}), InputError);
  fs::remove(Path("m.sqlite-wal"));
  EXPECT_EQ(ResultsStore::OpenForReading(Path("m.sqlite")).Count(), 2);
  fs::create_directories(Path("json"));
  std::ofstream(Path("json/q1.json")) << Result("q1.jpg", "localized").json;
  const auto from_dir = ReadResults(Path("json"));
  ASSERT_EQ(from_dir.size(), 1u);
  EXPECT_EQ(from_dir[0].key, "q1");
  std::ofstream(Path("json/bad.json")) << "{ truncated";
  EXPECT_THROW(ReadResults(Path("json")), InputError);
}

}  // namespace
}  // namespace geoloc
