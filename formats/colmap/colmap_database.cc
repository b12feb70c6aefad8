#include "formats/colmap/colmap_database.h"

#include <sqlite3.h>

#include <cmath>
#include <cstring>
#include <filesystem>

#include "formats/core/error.h"

namespace geoloc::colmap {

struct Database::Impl {
  sqlite3* db = nullptr;
  ~Impl() {
    if (db) sqlite3_close(db);
  }
};

namespace {

class Statement {
 public:
  Statement(sqlite3* db, const std::string& path, const char* sql) : path_(path) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
      throw InputError(path, "sql", sql, std::string("not a COLMAP database: ") + sqlite3_errmsg(db));
    }
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  sqlite3_stmt* get() { return stmt_; }
  bool Step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw InputError(path_, "sqlite", std::to_string(rc), sqlite3_errstr(rc));
  }

 private:
  std::string path_;
  sqlite3_stmt* stmt_ = nullptr;
};

}  // namespace

Database::Database(const std::string& path) : path_(path), impl_(std::make_unique<Impl>()) {
  if (!std::filesystem::is_regular_file(path)) throw InputError(path, "file", "missing", "expected a COLMAP database (database.db)");
  if (sqlite3_open_v2(path.c_str(), &impl_->db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    throw InputError(path, "file", "unreadable", impl_->db ? sqlite3_errmsg(impl_->db) : "sqlite3_open_v2 failed");
  }
  for (const char* table : {"cameras", "images", "keypoints", "descriptors"}) {
    Statement s(impl_->db, path, "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = ?");
    sqlite3_bind_text(s.get(), 1, table, -1, SQLITE_STATIC);
    if (!s.Step() || sqlite3_column_int(s.get(), 0) != 1) {
      throw InputError(path, "table", table, "missing: not a COLMAP database");
    }
  }
}

Database::~Database() = default;

std::map<int, Camera> Database::ReadCameras() const {
  std::map<int, Camera> out;
  Statement s(impl_->db, path_, "SELECT camera_id, model, width, height, params FROM cameras");
  while (s.Step()) {
    const int id = sqlite3_column_int(s.get(), 0);
    const std::string where = path_ + ": cameras row " + std::to_string(id);
    Camera c;
    try {
      c.model_id = CameraModelFromId(sqlite3_column_int(s.get(), 1));
    } catch (const InputError&) {
      throw InputError(where, "model", std::to_string(sqlite3_column_int(s.get(), 1)), "a COLMAP camera model geoloc does not support");
    }
    c.width = sqlite3_column_int(s.get(), 2);
    c.height = sqlite3_column_int(s.get(), 3);
    const int bytes = sqlite3_column_bytes(s.get(), 4);
    const size_t n = static_cast<size_t>(CameraModelNumParams(c.model_id));
    if (static_cast<size_t>(bytes) != n * sizeof(double)) {
      throw InputError(where, "params", std::to_string(bytes) + " bytes", "expected " + std::to_string(n) + " doubles for " + CameraModelName(c.model_id));
    }
    c.params.resize(n);
    std::memcpy(c.params.data(), sqlite3_column_blob(s.get(), 4), static_cast<size_t>(bytes));
    c.Check(where);
    out.emplace(id, c);
  }
  return out;
}

std::vector<DatabaseImage> Database::ReadImages() const {
  std::vector<DatabaseImage> out;
  Statement s(impl_->db, path_, "SELECT image_id, name, camera_id FROM images ORDER BY image_id");
  while (s.Step()) {
    DatabaseImage im;
    im.image_id = sqlite3_column_int(s.get(), 0);
    const unsigned char* name = sqlite3_column_text(s.get(), 1);
    im.name = name ? reinterpret_cast<const char*>(name) : "";
    im.camera_id = sqlite3_column_int(s.get(), 2);
    out.push_back(im);
  }
  return out;
}

std::vector<Eigen::Vector4f> Database::ReadKeypoints(int image_id) const {
  Statement s(impl_->db, path_, "SELECT rows, cols, data FROM keypoints WHERE image_id = ?");
  sqlite3_bind_int(s.get(), 1, image_id);
  std::vector<Eigen::Vector4f> out;
  if (!s.Step()) return out;
  const std::string where = path_ + ": keypoints of image " + std::to_string(image_id);
  const long long rows = sqlite3_column_int64(s.get(), 0), cols = sqlite3_column_int64(s.get(), 1);
  const long long bytes = sqlite3_column_bytes(s.get(), 2);
  if (cols != 2 && cols != 4 && cols != 6) throw InputError(where, "cols", std::to_string(cols), "expected 2, 4 or 6");
  if (rows < 0 || bytes != rows * cols * 4) throw InputError(where, "data", std::to_string(bytes) + " bytes", "expected rows x cols x 4 = " + std::to_string(rows * cols * 4));
  std::vector<float> v(static_cast<size_t>(rows * cols));
  if (bytes > 0) std::memcpy(v.data(), sqlite3_column_blob(s.get(), 2), static_cast<size_t>(bytes));
  out.resize(static_cast<size_t>(rows));
  for (size_t i = 0; i < out.size(); ++i) {
    const float* r = &v[i * static_cast<size_t>(cols)];
    float scale = 1, orientation = 0;
    if (cols == 4) {
      scale = r[2];
      orientation = r[3];
    } else if (cols == 6) {  // affine shape [a11 a12; a21 a22]: COLMAP's FeatureKeypoint::ComputeScale/Orientation
      scale = 0.5f * (std::hypot(r[2], r[4]) + std::hypot(r[3], r[5]));
      orientation = std::atan2(r[4], r[2]);
    }
    out[i] = Eigen::Vector4f(r[0], r[1], scale, orientation);
    if (!out[i].allFinite()) throw InputError(where, "row " + std::to_string(i), "non-finite", "expected finite keypoint values");
  }
  return out;
}

std::vector<std::uint8_t> Database::ReadDescriptors(int image_id) const {
  Statement s(impl_->db, path_, "SELECT rows, cols, data FROM descriptors WHERE image_id = ?");
  sqlite3_bind_int(s.get(), 1, image_id);
  std::vector<std::uint8_t> out;
  if (!s.Step()) return out;
  const std::string where = path_ + ": descriptors of image " + std::to_string(image_id);
  const long long rows = sqlite3_column_int64(s.get(), 0), cols = sqlite3_column_int64(s.get(), 1);
  const long long bytes = sqlite3_column_bytes(s.get(), 2);
  if (cols != 128) throw InputError(where, "cols", std::to_string(cols), "expected 128 (SIFT)");
  if (rows < 0 || bytes != rows * cols) throw InputError(where, "data", std::to_string(bytes) + " bytes", "expected rows x 128 = " + std::to_string(rows * cols));
  out.resize(static_cast<size_t>(bytes));
  if (bytes > 0) std::memcpy(out.data(), sqlite3_column_blob(s.get(), 2), static_cast<size_t>(bytes));
  return out;
}

size_t Database::NumVerifiedPairs() const {
  Statement s(impl_->db, path_, "SELECT count(*) FROM two_view_geometries WHERE rows > 0");
  return s.Step() ? static_cast<size_t>(sqlite3_column_int64(s.get(), 0)) : 0;
}

}  // namespace geoloc::colmap
