#pragma once
// The localization results file: one SQLite database per batch run (spec: docs/formats/results.md), written one
// image at a time as each finishes. Every result is its own transaction in WAL mode with synchronous=FULL, so an
// interrupted run (Ctrl-C, kill -9, power loss) loses at most the images in flight and never corrupts the file; a
// rerun reads the keys already present and skips them. The file records the map revision it belongs to and the
// options of the run; results of another map revision are refused.
#include <cstdint>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace geoloc {

// One stored result: `key` identifies the image within the archive (its path relative to the archive root),
// `json` is the result document exactly as the localizer wrote it (docs/formats/results.md).
struct StoredResult {
  std::string key;
  std::string image;   // the image path as given to the localizer
  std::string status;  // "localized", "not_localized", "error"
  std::string json;
};

class ResultsStore {
 public:
  static constexpr int kFormatMajor = 1;
  static constexpr int kFormatMinor = 0;

  // Opens `path` for a run against `map_revision`, creating it (with `options_json`) when it does not exist.
  // An existing file of another map revision, a newer major format version or a file that is not a results file
  // is refused with an InputError naming the file, the field and the value.
  static ResultsStore OpenForWriting(const std::string& path, const std::string& map_revision, const std::string& options_json);
  // Opens an existing results file read-only (checks as above, without a revision to compare).
  static ResultsStore OpenForReading(const std::string& path);

  ResultsStore(ResultsStore&&) noexcept;
  ResultsStore& operator=(ResultsStore&&) noexcept;
  ~ResultsStore();

  const std::string& path() const;
  const std::string& map_revision() const;
  const std::string& options_json() const;  // the options the file was created with
  std::string format_version() const;       // "major.minor" as stored

  std::set<std::string> Keys() const;
  std::int64_t Count() const;
  // Stores one result durably (replacing an earlier result of the same key). Thread-safe.
  void Put(const StoredResult& r);
  // All results, sorted by key.
  std::vector<StoredResult> ReadAll() const;
  // SQLite's integrity check and the schema's invariants; throws InputError when the file is damaged.
  void Validate() const;

  struct Impl;  // opaque (SQLite connection)

 private:
  explicit ResultsStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// True when `path` is an SQLite file (by its 16-byte header), i.e. a results file rather than a directory.
bool IsSqliteFile(const std::string& path);

// The results at `path`: a results file, or a directory of per-image result JSON files (geoloc-localize image
// --out-dir; keys are the file stems). Throws InputError naming the file when one cannot be read.
std::vector<StoredResult> ReadResults(const std::string& path);

// Writes `results` as a new results file at `path` atomically (temporary file + rename): the merge of shards.
void WriteResultsFile(const std::string& path, const std::string& map_revision, const std::string& options_json,
                      const std::vector<StoredResult>& results);

}  // namespace geoloc
