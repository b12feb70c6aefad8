#include "formats/colmap/colmap_model.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "formats/camera/pose_files.h"
#include "formats/core/atomic_file.h"
#include "formats/core/error.h"

namespace geoloc::colmap {
namespace {

namespace fs = std::filesystem;

Rigid3d PoseFromQt(const double q[4], const double t[3], const std::string& where) {
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-3) throw InputError(where, "quaternion norm", FormatValue(norm), "expected 1");
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(t[i])) throw InputError(where, "translation", FormatValue(t[i]), "expected a finite number");
  }
  return Rigid3d(Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized(), Eigen::Vector3d(t[0], t[1], t[2]));
}

// Cross-checks of a model read from `dir`: cameras of images, track elements against images and point indices,
// point ids of 2D points against the points.
void CheckModel(const Model& m, const std::string& dir) {
  for (const auto& [id, image] : m.images) {
    if (!m.cameras.count(image.camera_id)) {
      throw InputError(dir + ": image " + std::to_string(id) + " (" + image.name + ")", "CAMERA_ID", std::to_string(image.camera_id), "no such camera in the model");
    }
    for (size_t i = 0; i < image.point3d_ids.size(); ++i) {
      const std::int64_t p = image.point3d_ids[i];
      if (p != -1 && !m.points3d.count(p)) {
        throw InputError(dir + ": image " + std::to_string(id) + " (" + image.name + ") point2D " + std::to_string(i), "POINT3D_ID", std::to_string(p),
                         "no such 3D point in the model");
      }
    }
  }
  for (const auto& [id, point] : m.points3d) {
    for (const TrackElement& e : point.track) {
      const auto it = m.images.find(e.image_id);
      if (it == m.images.end()) throw InputError(dir + ": point3D " + std::to_string(id), "track IMAGE_ID", std::to_string(e.image_id), "no such image in the model");
      if (e.point2d_idx < 0 || static_cast<size_t>(e.point2d_idx) >= it->second.points2d.size()) {
        throw InputError(dir + ": point3D " + std::to_string(id), "track POINT2D_IDX", std::to_string(e.point2d_idx),
                         "image " + std::to_string(e.image_id) + " has " + std::to_string(it->second.points2d.size()) + " 2D points");
      }
    }
  }
}

// ---- binary ----

class BinaryReader {
 public:
  explicit BinaryReader(std::string path) : path_(std::move(path)), in_(path_, std::ios::binary) {
    if (!in_) throw InputError(path_, "file", "unreadable", "cannot open the COLMAP model file");
  }
  template <typename T>
  T Read(const char* field) {
    T v;
    in_.read(reinterpret_cast<char*>(&v), sizeof(T));
    if (!in_) throw InputError(path_ + " at byte " + std::to_string(offset_), field, "truncated", "the file ends inside a record");
    offset_ += sizeof(T);
    return v;
  }
  std::string ReadName() {
    std::string s;
    for (char c; (c = Read<char>("NAME")) != '\0';) {
      s.push_back(c);
      if (s.size() > 4096) throw InputError(path_ + " at byte " + std::to_string(offset_), "NAME", s.substr(0, 40) + "...", "no NUL terminator within 4096 bytes");
    }
    return s;
  }
  // A record count, checked against the bytes left (each record needs at least `min_record_bytes`).
  std::uint64_t ReadCount(const char* field, size_t min_record_bytes) {
    const auto n = Read<std::uint64_t>(field);
    const auto size = fs::file_size(path_);
    if (min_record_bytes > 0 && n > (size - offset_) / min_record_bytes) {
      throw InputError(path_ + " at byte " + std::to_string(offset_ - 8), field, std::to_string(n), "more records than the file can hold (" + std::to_string(size) + " bytes): truncated or corrupt");
    }
    return n;
  }
  void ExpectEnd() {
    if (in_.peek() != std::char_traits<char>::eof()) {
      throw InputError(path_ + " at byte " + std::to_string(offset_), "end of file", "trailing bytes", "the record counts do not cover the file");
    }
  }
  std::string where() const { return path_ + " at byte " + std::to_string(offset_); }

 private:
  std::string path_;
  std::ifstream in_;
  size_t offset_ = 0;
};

class BinaryWriter {
 public:
  explicit BinaryWriter(std::ostream& out) : out_(out) {}
  template <typename T>
  void Write(T v) { out_.write(reinterpret_cast<const char*>(&v), sizeof(T)); }
  void WriteName(const std::string& s) { out_.write(s.c_str(), static_cast<std::streamsize>(s.size() + 1)); }

 private:
  std::ostream& out_;
};

std::string Join(const std::string& dir, const char* file) { return (fs::path(dir) / file).string(); }

}  // namespace

Model ReadBinaryModel(const std::string& dir) {
  Model m;
  m.format = "binary";
  {
    BinaryReader r(Join(dir, "cameras.bin"));
    const auto n = r.ReadCount("num_cameras", 24);
    for (std::uint64_t i = 0; i < n; ++i) {
      const std::string where = r.where();
      const int id = r.Read<std::int32_t>("CAMERA_ID");
      const int model_id = r.Read<std::int32_t>("MODEL_ID");
      Camera c;
      try {
        c.model_id = CameraModelFromId(model_id);
      } catch (const InputError&) {
        throw InputError(where + " (camera " + std::to_string(id) + ")", "MODEL_ID", std::to_string(model_id),
                         "a COLMAP camera model geoloc does not support (SIMPLE_PINHOLE 0, PINHOLE 1, SIMPLE_RADIAL 2, RADIAL 3, OPENCV 4, FULL_OPENCV 6)");
      }
      c.width = static_cast<int>(r.Read<std::uint64_t>("WIDTH"));
      c.height = static_cast<int>(r.Read<std::uint64_t>("HEIGHT"));
      c.params.resize(static_cast<size_t>(CameraModelNumParams(c.model_id)));
      for (double& p : c.params) p = r.Read<double>("PARAMS");
      c.Check(where + " (camera " + std::to_string(id) + ")");
      if (!m.cameras.emplace(id, c).second) throw InputError(where, "CAMERA_ID", std::to_string(id), "duplicate camera id");
    }
    r.ExpectEnd();
  }
  {
    BinaryReader r(Join(dir, "images.bin"));
    const auto n = r.ReadCount("num_reg_images", 4 + 56 + 4 + 1 + 8);
    for (std::uint64_t i = 0; i < n; ++i) {
      const std::string where = r.where();
      Image im;
      im.image_id = r.Read<std::int32_t>("IMAGE_ID");
      double q[4], t[3];
      for (double& v : q) v = r.Read<double>("QVEC");
      for (double& v : t) v = r.Read<double>("TVEC");
      im.cam_from_world = PoseFromQt(q, t, where + " (image " + std::to_string(im.image_id) + ")");
      im.camera_id = r.Read<std::int32_t>("CAMERA_ID");
      im.name = r.ReadName();
      const auto np = r.ReadCount("num_points2D", 24);
      im.points2d.resize(np);
      im.point3d_ids.resize(np);
      for (std::uint64_t k = 0; k < np; ++k) {
        const double x = r.Read<double>("X"), y = r.Read<double>("Y");
        im.points2d[k] = Eigen::Vector2d(x, y);
        im.point3d_ids[k] = r.Read<std::int64_t>("POINT3D_ID");
      }
      if (!m.images.emplace(im.image_id, std::move(im)).second) throw InputError(where, "IMAGE_ID", std::to_string(i), "duplicate image id");
    }
    r.ExpectEnd();
  }
  {
    BinaryReader r(Join(dir, "points3D.bin"));
    const auto n = r.ReadCount("num_points3D", 8 + 24 + 3 + 8 + 8);
    for (std::uint64_t i = 0; i < n; ++i) {
      const std::string where = r.where();
      Point3D p;
      p.point3d_id = static_cast<std::int64_t>(r.Read<std::uint64_t>("POINT3D_ID"));
      for (int k = 0; k < 3; ++k) p.xyz[k] = r.Read<double>("XYZ");
      if (!p.xyz.allFinite()) throw InputError(where + " (point3D " + std::to_string(p.point3d_id) + ")", "XYZ", "non-finite", "expected finite coordinates");
      for (auto& c : p.rgb) c = r.Read<std::uint8_t>("RGB");
      p.error_px = r.Read<double>("ERROR");
      const auto tl = r.ReadCount("track_length", 8);
      p.track.resize(tl);
      for (auto& e : p.track) {
        e.image_id = r.Read<std::int32_t>("IMAGE_ID");
        e.point2d_idx = r.Read<std::int32_t>("POINT2D_IDX");
      }
      if (!m.points3d.emplace(p.point3d_id, std::move(p)).second) throw InputError(where, "POINT3D_ID", std::to_string(i), "duplicate point id");
    }
    r.ExpectEnd();
  }
  CheckModel(m, dir);
  return m;
}

Model ReadTextModel(const std::string& dir) {
  Model m;
  m.format = "text";
  m.cameras = ReadCamerasFile(Join(dir, "cameras.txt"));
  {
    const std::string path = Join(dir, "images.txt");
    std::ifstream in(path);
    if (!in) throw InputError(path, "file", "unreadable", "expected a COLMAP images.txt");
    int line_no = 0;
    Image* pending = nullptr;  // the image whose POINTS2D line comes next
    for (std::string line; std::getline(in, line);) {
      ++line_no;
      if (!line.empty() && line[0] == '#') continue;
      const std::string where = path + ":" + std::to_string(line_no);
      if (pending) {  // POINTS2D: X Y POINT3D_ID triples, possibly none
        std::istringstream f(line);
        double x, y;
        long long id;
        while (f >> x >> y >> id) {
          pending->points2d.emplace_back(x, y);
          pending->point3d_ids.push_back(id);
        }
        if (!f.eof()) throw InputError(where, "POINTS2D", line.substr(0, 60), "expected X Y POINT3D_ID triples");
        pending = nullptr;
        continue;
      }
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      std::istringstream f(line);
      Image im;
      double q[4], t[3];
      if (!(f >> im.image_id >> q[0] >> q[1] >> q[2] >> q[3] >> t[0] >> t[1] >> t[2] >> im.camera_id >> im.name)) {
        throw InputError(where, "pose line", line.substr(0, 60), "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
      }
      im.cam_from_world = PoseFromQt(q, t, where);
      const int id = im.image_id;
      const auto [it, inserted] = m.images.emplace(id, std::move(im));
      if (!inserted) throw InputError(where, "IMAGE_ID", std::to_string(id), "duplicate image id");
      pending = &it->second;
    }
  }
  {
    const std::string path = Join(dir, "points3D.txt");
    std::ifstream in(path);
    if (!in) throw InputError(path, "file", "unreadable", "expected a COLMAP points3D.txt");
    int line_no = 0;
    for (std::string line; std::getline(in, line);) {
      ++line_no;
      if (line.empty() || line[0] == '#' || line.find_first_not_of(" \t\r") == std::string::npos) continue;
      const std::string where = path + ":" + std::to_string(line_no);
      std::istringstream f(line);
      Point3D p;
      int rgb[3];
      if (!(f >> p.point3d_id >> p.xyz.x() >> p.xyz.y() >> p.xyz.z() >> rgb[0] >> rgb[1] >> rgb[2] >> p.error_px)) {
        throw InputError(where, "point line", line.substr(0, 60), "expected POINT3D_ID X Y Z R G B ERROR TRACK[]");
      }
      if (!p.xyz.allFinite()) throw InputError(where, "XYZ", "non-finite", "expected finite coordinates");
      for (int k = 0; k < 3; ++k) p.rgb[k] = static_cast<std::uint8_t>(std::clamp(rgb[k], 0, 255));
      TrackElement e;
      while (f >> e.image_id >> e.point2d_idx) p.track.push_back(e);
      if (!f.eof()) throw InputError(where, "TRACK", line.substr(0, 60), "expected IMAGE_ID POINT2D_IDX pairs");
      const std::int64_t id = p.point3d_id;
      if (!m.points3d.emplace(id, std::move(p)).second) throw InputError(where, "POINT3D_ID", std::to_string(id), "duplicate point id");
    }
  }
  CheckModel(m, dir);
  return m;
}

Model ReadModel(const std::string& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir, "directory", "missing", "expected a COLMAP sparse model directory");
  const bool bin = fs::exists(Join(dir, "cameras.bin")) || fs::exists(Join(dir, "images.bin")) || fs::exists(Join(dir, "points3D.bin"));
  const bool txt = fs::exists(Join(dir, "cameras.txt")) || fs::exists(Join(dir, "images.txt")) || fs::exists(Join(dir, "points3D.txt"));
  if (bin) return ReadBinaryModel(dir);
  if (txt) return ReadTextModel(dir);
  throw InputError(dir, "model files", "none", "expected cameras/images/points3D .bin or .txt");
}

void WriteTextModel(const std::string& dir, const Model& model) {
  fs::create_directories(dir);
  WriteCamerasFile(Join(dir, "cameras.txt"), model.cameras);
  {
    AtomicFileWriter w(Join(dir, "images.txt"));
    auto& o = w.stream();
    o << "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
         "#   POINTS2D[] as (X, Y, POINT3D_ID)\n# Number of images: " << model.images.size() << "\n" << std::setprecision(17);
    for (const auto& [id, im] : model.images) {
      const Eigen::Quaterniond& q = im.cam_from_world.rotation;
      const Eigen::Vector3d& t = im.cam_from_world.translation;
      o << id << " " << q.w() << " " << q.x() << " " << q.y() << " " << q.z() << " " << t.x() << " " << t.y() << " " << t.z() << " "
        << im.camera_id << " " << im.name << "\n";
      for (size_t k = 0; k < im.points2d.size(); ++k) {
        o << (k ? " " : "") << im.points2d[k].x() << " " << im.points2d[k].y() << " " << im.point3d_ids[k];
      }
      o << "\n";
    }
    w.Commit();
  }
  {
    AtomicFileWriter w(Join(dir, "points3D.txt"));
    auto& o = w.stream();
    o << "# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
         "# Number of points: " << model.points3d.size() << "\n" << std::setprecision(17);
    for (const auto& [id, p] : model.points3d) {
      o << id << " " << p.xyz.x() << " " << p.xyz.y() << " " << p.xyz.z() << " " << int(p.rgb[0]) << " " << int(p.rgb[1]) << " " << int(p.rgb[2]) << " "
        << p.error_px;
      for (const TrackElement& e : p.track) o << " " << e.image_id << " " << e.point2d_idx;
      o << "\n";
    }
    w.Commit();
  }
}

void WriteBinaryModel(const std::string& dir, const Model& model) {
  fs::create_directories(dir);
  {
    AtomicFileWriter w(Join(dir, "cameras.bin"));
    BinaryWriter b(w.stream());
    b.Write<std::uint64_t>(model.cameras.size());
    for (const auto& [id, c] : model.cameras) {
      b.Write<std::int32_t>(id);
      b.Write<std::int32_t>(static_cast<int>(c.model_id));
      b.Write<std::uint64_t>(static_cast<std::uint64_t>(c.width));
      b.Write<std::uint64_t>(static_cast<std::uint64_t>(c.height));
      for (double p : c.params) b.Write<double>(p);
    }
    w.Commit();
  }
  {
    AtomicFileWriter w(Join(dir, "images.bin"));
    BinaryWriter b(w.stream());
    b.Write<std::uint64_t>(model.images.size());
    for (const auto& [id, im] : model.images) {
      b.Write<std::int32_t>(id);
      const Eigen::Quaterniond& q = im.cam_from_world.rotation;
      for (double v : {q.w(), q.x(), q.y(), q.z()}) b.Write<double>(v);
      for (int k = 0; k < 3; ++k) b.Write<double>(im.cam_from_world.translation[k]);
      b.Write<std::int32_t>(im.camera_id);
      b.WriteName(im.name);
      b.Write<std::uint64_t>(im.points2d.size());
      for (size_t k = 0; k < im.points2d.size(); ++k) {
        b.Write<double>(im.points2d[k].x());
        b.Write<double>(im.points2d[k].y());
        b.Write<std::int64_t>(im.point3d_ids[k]);
      }
    }
    w.Commit();
  }
  {
    AtomicFileWriter w(Join(dir, "points3D.bin"));
    BinaryWriter b(w.stream());
    b.Write<std::uint64_t>(model.points3d.size());
    for (const auto& [id, p] : model.points3d) {
      b.Write<std::uint64_t>(static_cast<std::uint64_t>(id));
      for (int k = 0; k < 3; ++k) b.Write<double>(p.xyz[k]);
      for (auto c : p.rgb) b.Write<std::uint8_t>(c);
      b.Write<double>(p.error_px);
      b.Write<std::uint64_t>(p.track.size());
      for (const TrackElement& e : p.track) {
        b.Write<std::int32_t>(e.image_id);
        b.Write<std::int32_t>(e.point2d_idx);
      }
    }
    w.Commit();
  }
}

}  // namespace geoloc::colmap
