#include "formats/results/results_store.h"

#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>

#include "formats/core/error.h"
#include "formats/core/version.h"

namespace geoloc {
namespace {

namespace fs = std::filesystem;

constexpr int kApplicationId = 0x474C5253;  // 'GLRS': geoloc results

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

class Statement {
 public:
  Statement(sqlite3* db, const char* sql, const std::string& path) : path_(path) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
      throw InputError(path, "schema", sqlite3_errmsg(db), "not a geoloc results file (or a damaged one)");
    }
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  void Bind(int i, const std::string& s) { sqlite3_bind_text(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_TRANSIENT); }
  bool Step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw InputError(path_, "sqlite", sqlite3_errmsg(sqlite3_db_handle(stmt_)), "could not read or write the results file");
  }
  std::string Text(int col) const {
    const unsigned char* t = sqlite3_column_text(stmt_, col);
    return t ? std::string(reinterpret_cast<const char*>(t), static_cast<size_t>(sqlite3_column_bytes(stmt_, col))) : std::string();
  }
  sqlite3_stmt* get() { return stmt_; }

 private:
  sqlite3_stmt* stmt_ = nullptr;
  std::string path_;
};

void Exec(sqlite3* db, const std::string& sql, const std::string& path) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err ? err : "unknown";
    sqlite3_free(err);
    throw InputError(path, "sqlite", msg, "could not write the results file (disk full or read-only?)");
  }
}

const char* kSchema = R"sql(
CREATE TABLE geoloc_results_meta (key TEXT PRIMARY KEY NOT NULL, value TEXT NOT NULL);
CREATE TABLE geoloc_results (
  key TEXT PRIMARY KEY NOT NULL,
  image TEXT NOT NULL,
  status TEXT NOT NULL CHECK (length(status) > 0),
  json TEXT NOT NULL,
  written_utc TEXT NOT NULL);
)sql";

void CreateSchema(sqlite3* db, const std::string& path, const std::string& map_revision, const std::string& options_json) {
  Exec(db, "PRAGMA application_id = " + std::to_string(kApplicationId) + ";", path);
  Exec(db, "BEGIN IMMEDIATE;", path);
  Exec(db, kSchema, path);
  Statement ins(db, "INSERT INTO geoloc_results_meta (key, value) VALUES (?1, ?2)", path);
  const std::string version = std::to_string(ResultsStore::kFormatMajor) + "." + std::to_string(ResultsStore::kFormatMinor);
  for (const auto& [k, v] : std::vector<std::pair<std::string, std::string>>{
           {"format", "geoloc-results"}, {"format_version", version}, {"map_revision", map_revision},
           {"options", options_json}, {"created_utc", UtcNow()}, {"tool", std::string("geoloc ") + kVersionString}}) {
    sqlite3_reset(ins.get());
    ins.Bind(1, k);
    ins.Bind(2, v);
    ins.Step();
  }
  Exec(db, "COMMIT;", path);
}

}  // namespace

struct ResultsStore::Impl {
  sqlite3* db = nullptr;
  std::string path, revision, options, version;
  mutable std::mutex mutex;
  ~Impl() {
    if (db) sqlite3_close(db);
  }
};

namespace {

std::unique_ptr<ResultsStore::Impl> OpenDb(const std::string& path, bool writable) {
  auto impl = std::make_unique<ResultsStore::Impl>();
  impl->path = path;
  const int flags = writable ? (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) : SQLITE_OPEN_READONLY;
  if (sqlite3_open_v2(path.c_str(), &impl->db, flags | SQLITE_OPEN_FULLMUTEX, nullptr) != SQLITE_OK) {
    throw InputError(path, "file", impl->db ? sqlite3_errmsg(impl->db) : "cannot open", "could not open the results file");
  }
  sqlite3_busy_timeout(impl->db, 30000);  // another process (a second shard into the same file) may hold the lock
  return impl;
}

// Reads and checks the meta table of an opened file.
void ReadMeta(ResultsStore::Impl& impl) {
  {
    Statement app(impl.db, "PRAGMA application_id", impl.path);
    const int id = app.Step() ? sqlite3_column_int(app.get(), 0) : 0;
    if (id != kApplicationId) {
      throw InputError(impl.path, "application_id", std::to_string(id), "not a geoloc results file (expected 'GLRS')");
    }
  }
  Statement meta(impl.db, "SELECT key, value FROM geoloc_results_meta", impl.path);
  std::string format;
  while (meta.Step()) {
    const std::string k = meta.Text(0), v = meta.Text(1);
    if (k == "format") format = v;
    if (k == "format_version") impl.version = v;
    if (k == "map_revision") impl.revision = v;
    if (k == "options") impl.options = v;
  }
  if (format != "geoloc-results") throw InputError(impl.path, "format", format, "not a geoloc results file");
  int major = 0, minor = 0;
  if (std::sscanf(impl.version.c_str(), "%d.%d", &major, &minor) != 2) {
    throw InputError(impl.path, "format_version", impl.version, "expected major.minor");
  }
  if (major > ResultsStore::kFormatMajor) {
    throw InputError(impl.path, "format_version", impl.version,
                     "written by a newer geoloc (this one reads results format " + std::to_string(ResultsStore::kFormatMajor) + "." +
                         std::to_string(ResultsStore::kFormatMinor) + " and older): upgrade geoloc");
  }
  if (impl.revision.empty()) throw InputError(impl.path, "map_revision", "", "the results file names no map revision");
}

}  // namespace

ResultsStore::ResultsStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ResultsStore::ResultsStore(ResultsStore&&) noexcept = default;
ResultsStore& ResultsStore::operator=(ResultsStore&&) noexcept = default;
ResultsStore::~ResultsStore() = default;

ResultsStore ResultsStore::OpenForWriting(const std::string& path, const std::string& map_revision, const std::string& options_json) {
  if (fs::is_directory(path)) {
    throw InputError(path, "results", "a directory", "batch results are one SQLite file (docs/formats/results.md): give a file path, e.g. results.sqlite");
  }
  const bool exists = fs::exists(path) && fs::file_size(path) > 0;
  if (exists && !IsSqliteFile(path)) throw InputError(path, "header", "not SQLite", "not a geoloc results file: refusing to overwrite it");
  if (!fs::path(path).parent_path().empty()) fs::create_directories(fs::path(path).parent_path());
  auto impl = OpenDb(path, true);
  Exec(impl->db, "PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL;", path);
  if (!exists) CreateSchema(impl->db, path, map_revision, options_json);
  ReadMeta(*impl);
  if (impl->revision != map_revision) {
    throw InputError(path, "map_revision", impl->revision.substr(0, 12),
                     "these results come from another map (this one is " + map_revision.substr(0, 12) +
                         "): refusing to resume into them; use another --out");
  }
  return ResultsStore(std::move(impl));
}

ResultsStore ResultsStore::OpenForReading(const std::string& path) {
  if (!fs::is_regular_file(path)) throw InputError(path, "file", "missing", "expected a geoloc results file");
  if (!IsSqliteFile(path)) throw InputError(path, "header", "not SQLite", "not a geoloc results file");
  auto impl = OpenDb(path, false);
  ReadMeta(*impl);
  return ResultsStore(std::move(impl));
}

const std::string& ResultsStore::path() const { return impl_->path; }
const std::string& ResultsStore::map_revision() const { return impl_->revision; }
const std::string& ResultsStore::options_json() const { return impl_->options; }
std::string ResultsStore::format_version() const { return impl_->version; }

std::set<std::string> ResultsStore::Keys() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db, "SELECT key FROM geoloc_results", impl_->path);
  std::set<std::string> keys;
  while (s.Step()) keys.insert(s.Text(0));
  return keys;
}

std::int64_t ResultsStore::Count() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db, "SELECT count(*) FROM geoloc_results", impl_->path);
  return s.Step() ? sqlite3_column_int64(s.get(), 0) : 0;
}

void ResultsStore::Put(const StoredResult& r) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db, "INSERT OR REPLACE INTO geoloc_results (key, image, status, json, written_utc) VALUES (?1, ?2, ?3, ?4, ?5)", impl_->path);
  s.Bind(1, r.key);
  s.Bind(2, r.image);
  s.Bind(3, r.status);
  s.Bind(4, r.json);
  s.Bind(5, UtcNow());
  s.Step();  // autocommit: one durable transaction per result
}

std::vector<StoredResult> ResultsStore::ReadAll() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db, "SELECT key, image, status, json FROM geoloc_results ORDER BY key", impl_->path);
  std::vector<StoredResult> out;
  while (s.Step()) out.push_back({s.Text(0), s.Text(1), s.Text(2), s.Text(3)});
  return out;
}

void ResultsStore::Validate() const {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    Statement s(impl_->db, "PRAGMA integrity_check", impl_->path);
    const std::string first = s.Step() ? s.Text(0) : "no answer";
    if (first != "ok") throw InputError(impl_->path, "integrity_check", first, "the results file is damaged");
  }
  for (const StoredResult& r : ReadAll()) {
    const auto j = nlohmann::json::parse(r.json, nullptr, false);
    if (j.is_discarded() || !j.is_object()) throw InputError(impl_->path, "json of " + r.key, "unparsable", "a result document must be a JSON object");
    if (j.value("status", "") != r.status) {
      throw InputError(impl_->path, "status of " + r.key, r.status, "differs from the status in its JSON (" + j.value("status", "") + ")");
    }
    if (j.value("map_revision", "") != impl_->revision) {
      throw InputError(impl_->path, "map_revision of " + r.key, j.value("map_revision", "").substr(0, 12), "differs from the file's map revision");
    }
  }
}

bool IsSqliteFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char header[16] = {};
  return in.read(header, 16) && std::string(header, 16) == std::string("SQLite format 3\0", 16);
}

std::vector<StoredResult> ReadResults(const std::string& path) {
  if (!fs::is_directory(path)) return ResultsStore::OpenForReading(path).ReadAll();
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(path)) {
    if (e.path().extension() == ".json") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  std::vector<StoredResult> out;
  for (const fs::path& f : files) {
    std::ifstream in(f, std::ios::binary);
    std::stringstream buffer;
    buffer << in.rdbuf();
    const auto j = nlohmann::json::parse(buffer.str(), nullptr, false);
    if (j.is_discarded() || !j.is_object() || !j.contains("status")) {
      throw InputError(f.string(), "JSON", "unparsable or not a result", "expected a geoloc-localize result with a status");
    }
    out.push_back({f.stem().string(), j.value("image", ""), j["status"].get<std::string>(), buffer.str()});
  }
  if (out.empty()) throw InputError(path, "results", "0 JSON files", "expected a results file (geoloc-localize batch --out) or the --out-dir of geoloc-localize image");
  return out;
}

void WriteResultsFile(const std::string& path, const std::string& map_revision, const std::string& options_json,
                      const std::vector<StoredResult>& results) {
  if (fs::is_directory(path)) throw InputError(path, "results", "a directory", "expected a file path for the results file");
  if (!fs::path(path).parent_path().empty()) fs::create_directories(fs::path(path).parent_path());
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  fs::remove(tmp);
  {
    auto impl = OpenDb(tmp, true);
    Exec(impl->db, "PRAGMA journal_mode = DELETE; PRAGMA synchronous = FULL;", tmp);
    CreateSchema(impl->db, tmp, map_revision, options_json);
    Exec(impl->db, "BEGIN IMMEDIATE;", tmp);
    {
      Statement s(impl->db, "INSERT INTO geoloc_results (key, image, status, json, written_utc) VALUES (?1, ?2, ?3, ?4, ?5)", tmp);
      const std::string now = UtcNow();
      for (const StoredResult& r : results) {
        sqlite3_reset(s.get());
        s.Bind(1, r.key);
        s.Bind(2, r.image);
        s.Bind(3, r.status);
        s.Bind(4, r.json);
        s.Bind(5, now);
        s.Step();
      }
    }
    Exec(impl->db, "COMMIT;", tmp);
  }
  // A write-ahead log beside the target belongs to the old file (a run still writing it, or one killed): renaming
  // a new database under it would replay the old log into the new file.
  if (fs::exists(path + "-wal") && fs::file_size(path + "-wal") > 0) {
    fs::remove(tmp);
    throw InputError(path + "-wal", "write-ahead log", std::to_string(fs::file_size(path + "-wal")) + " bytes",
                     "the existing results file is being written or was interrupted: let its batch finish (or rerun it) first, or write elsewhere");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp);
    throw InputError(path, "file", ec.message(), "could not replace the results file");
  }
}

}  // namespace geoloc
