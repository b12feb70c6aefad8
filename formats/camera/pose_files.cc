#include "formats/camera/pose_files.h"

#include <filesystem>

#include <algorithm>

#include <Eigen/SVD>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <set>
#include <sstream>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"

namespace geoloc {

namespace {

double ParseDouble(const std::string& token, const std::string& where, const std::string& field) {
  try {
    size_t used = 0;
    const double v = std::stod(token, &used);
    if (used != token.size() || !std::isfinite(v)) throw std::invalid_argument("");
    return v;
  } catch (const std::exception&) {
    throw InputError(where, field, token, "expected a finite number");
  }
}

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  return s.substr(a, s.find_last_not_of(" \t\r") - a + 1);
}

}  // namespace

std::vector<NamedPose> ReadPosesFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "file", "unreadable", "expected a geoloc poses file (docs/formats/poses.md)");
  std::string line;
  int line_no = 0;
  bool have_magic = false;
  std::string convention;
  std::vector<NamedPose> poses;
  std::set<std::string> names;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string t = Trim(line);
    const std::string where = path + ":" + std::to_string(line_no);
    if (t.empty()) continue;
    if (t[0] == '#') {
      const std::string body = Trim(t.substr(1));
      if (body.rfind("geoloc-poses", 0) == 0) {
        const std::string version = Trim(body.substr(12));
        if (version.rfind("1.", 0) != 0) {
          throw InputError(where, "version", version, "this build reads geoloc-poses 1.x");
        }
        have_magic = true;
      } else if (body.rfind("convention:", 0) == 0) {
        convention = Trim(body.substr(11));
        if (convention != "cam_from_world" && convention != "world_from_cam") {
          throw InputError(where, "convention", convention, "expected cam_from_world or world_from_cam");
        }
      }
      continue;
    }
    if (!have_magic) throw InputError(where, "header", t.substr(0, 40), "expected '# geoloc-poses 1.0' first");
    if (convention.empty()) {
      throw InputError(where, "convention", "missing", "expected '# convention: cam_from_world' before the poses");
    }
    std::istringstream fields(t);
    std::vector<std::string> tok;
    for (std::string s; fields >> s;) tok.push_back(s);
    if (tok.size() != 8) {
      throw InputError(where, "fields", std::to_string(tok.size()), "expected 8: name qw qx qy qz tx ty tz");
    }
    static const char* kFields[] = {"name", "qw", "qx", "qy", "qz", "tx", "ty", "tz"};
    double v[7];
    for (int k = 0; k < 7; ++k) v[k] = ParseDouble(tok[static_cast<size_t>(k + 1)], where, kFields[k + 1]);
    const Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
    if (!(q.norm() > 0.9 && q.norm() < 1.1)) {
      throw InputError(where, "quaternion norm", FormatValue(q.norm()),
                       "expected a unit quaternion w first (qw qx qy qz)");
    }
    if (!names.insert(tok[0]).second) throw InputError(where, "name", tok[0], "duplicate image name");
    Rigid3d pose(q, Eigen::Vector3d(v[4], v[5], v[6]));
    if (convention == "world_from_cam") pose = pose.Inverse();
    poses.push_back({tok[0], pose, line_no});
  }
  if (!have_magic) throw InputError(path, "header", "missing", "expected '# geoloc-poses 1.0'");
  if (poses.empty()) throw InputError(path, "poses", "0", "expected at least one pose");
  return poses;
}

void WritePosesFile(const std::string& path, const std::vector<NamedPose>& poses) {
  std::ostringstream out;
  out << "# geoloc-poses 1.0\n# convention: cam_from_world\n# name qw qx qy qz tx ty tz (metres)\n";
  out << std::setprecision(17);
  for (const NamedPose& p : poses) {
    if (p.name.find_first_of(" \t\n") != std::string::npos) {
      throw InputError(path, "name", p.name, "image names in a poses file cannot contain spaces");
    }
    const Eigen::Quaterniond& q = p.cam_from_world.rotation;
    const Eigen::Vector3d& t = p.cam_from_world.translation;
    out << p.name << ' ' << q.w() << ' ' << q.x() << ' ' << q.y() << ' ' << q.z() << ' ' << t.x() << ' ' << t.y()
        << ' ' << t.z() << '\n';
  }
  WriteFileAtomically(path, out.str());
}

std::vector<NamedPose> ReadColmapImagesFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "file", "unreadable", "expected a COLMAP images.txt");
  std::vector<NamedPose> out;
  int line_no = 0;
  bool pose_line = true;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (!line.empty() && line[0] == '#') continue;
    if (!pose_line) {  // the POINTS2D line that follows each pose line (empty for an image without points)
      pose_line = true;
      continue;
    }
    if (Trim(line).empty()) continue;
    pose_line = false;
    std::istringstream f(line);
    long long id = 0, cam = 0;
    double q[4], t[3];
    std::string name;
    const std::string where = path + ":" + std::to_string(line_no);
    if (!(f >> id >> q[0] >> q[1] >> q[2] >> q[3] >> t[0] >> t[1] >> t[2] >> cam >> name)) {
      throw InputError(where, "pose line", line.substr(0, 60), "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
    }
    const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-3) throw InputError(where, "quaternion norm", std::to_string(norm), "expected 1");
    NamedPose p;
    p.name = name;
    p.cam_from_world = Rigid3d(Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized(), Eigen::Vector3d(t[0], t[1], t[2]));
    p.line = line_no;
    out.push_back(p);
  }
  return out;
}

std::map<int, Camera> ReadCamerasFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "file", "unreadable", "expected a COLMAP cameras.txt file");
  std::map<int, Camera> cameras;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    const std::string where = path + ":" + std::to_string(line_no);
    std::istringstream fields(t);
    std::vector<std::string> tok;
    for (std::string s; fields >> s;) tok.push_back(s);
    if (tok.size() < 5) throw InputError(where, "fields", std::to_string(tok.size()), "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...");
    const double id = ParseDouble(tok[0], where, "CAMERA_ID");
    Camera cam;
    try {
      cam.model_id = CameraModelFromName(tok[1]);
    } catch (const InputError& e) {
      throw InputError(where + ": " + e.what());
    }
    cam.width = static_cast<int>(ParseDouble(tok[2], where, "WIDTH"));
    cam.height = static_cast<int>(ParseDouble(tok[3], where, "HEIGHT"));
    for (size_t k = 4; k < tok.size(); ++k) cam.params.push_back(ParseDouble(tok[k], where, "PARAMS"));
    if (static_cast<int>(cam.params.size()) != CameraModelNumParams(cam.model_id)) {
      throw InputError(where, "PARAMS", std::to_string(cam.params.size()) + " values",
                       std::string("expected ") + std::to_string(CameraModelNumParams(cam.model_id)) + " for " +
                           tok[1] + " (" + CameraModelParamsInfo(cam.model_id) + ")");
    }
    cam.Check(where);
    if (!cameras.emplace(static_cast<int>(id), cam).second) throw InputError(where, "CAMERA_ID", tok[0], "duplicate camera id");
  }
  if (cameras.empty()) throw InputError(path, "cameras", "0", "expected at least one camera line");
  return cameras;
}

void WriteCamerasFile(const std::string& path, const std::map<int, Camera>& cameras) {
  std::ostringstream out;
  out << "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  out << std::setprecision(17);
  for (const auto& [id, cam] : cameras) {
    out << id << ' ' << CameraModelName(cam.model_id) << ' ' << cam.width << ' ' << cam.height;
    for (double p : cam.params) out << ' ' << p;
    out << '\n';
  }
  WriteFileAtomically(path, out.str());
}

namespace {

namespace fs = std::filesystem;

struct RawStrechaCamera {
  Eigen::Matrix3d K, R;  // R: camera -> world
  Eigen::Vector3d centre;
  int width = 0, height = 0;
};

// Reads the 26 numbers of a .camera file in order, then checks them.
RawStrechaCamera ReadRawStrechaCamera(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "file", "unreadable", "cannot open the .camera file");
  std::vector<double> v;
  std::string token;
  while (in >> token) {
    try {
      size_t used = 0;
      v.push_back(std::stod(token, &used));
      if (used != token.size()) throw std::invalid_argument(token);
    } catch (const std::exception&) {
      throw InputError(path.string(), "value " + std::to_string(v.size() + 1), token, "expected a number");
    }
  }
  // K (9), distortion (3), R (9), t (3), width height (2)
  if (v.size() != 26) throw InputError(path.string(), "values", std::to_string(v.size()), "expected 26 numbers (K 3x3, distortion 3, R 3x3, t 3, width height)");
  for (size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) throw InputError(path.string(), "value " + std::to_string(i + 1), FormatValue(v[i]), "expected a finite number");
  }
  RawStrechaCamera c;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) {
      c.K(r, k) = v[static_cast<size_t>(3 * r + k)];
      c.R(r, k) = v[static_cast<size_t>(12 + 3 * r + k)];
    }
  }
  c.centre = Eigen::Vector3d(v[21], v[22], v[23]);
  c.width = static_cast<int>(v[24]);
  c.height = static_cast<int>(v[25]);
  for (int i = 9; i < 12; ++i) {
    if (v[static_cast<size_t>(i)] != 0) throw InputError(path.string(), "distortion", FormatValue(v[static_cast<size_t>(i)]), "expected zeros (Strecha's images are undistorted)");
  }
  if (c.K(0, 1) != 0 || c.K(1, 0) != 0 || c.K(2, 0) != 0 || c.K(2, 1) != 0 || c.K(2, 2) != 1 || !(c.K(0, 0) > 0) || !(c.K(1, 1) > 0)) {
    throw InputError(path.string(), "K", "not [fx 0 cx; 0 fy cy; 0 0 1]", "expected an upper-triangular K without skew");
  }
  const double orth = (c.R.transpose() * c.R - Eigen::Matrix3d::Identity()).norm();
  if (orth > 1e-3 || std::abs(c.R.determinant() - 1) > 1e-3) {
    throw InputError(path.string(), "R", "|R^T R - I| = " + FormatValue(orth), "expected a rotation matrix");
  }
  if (c.width <= 0 || c.height <= 0) throw InputError(path.string(), "width height", std::to_string(c.width) + " " + std::to_string(c.height), "expected positive sizes");
  // Re-orthonormalize (the files carry 6 digits).
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(c.R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  c.R = svd.matrixU() * svd.matrixV().transpose();
  return c;
}

}  // namespace

std::vector<StrechaCamera> ReadStrechaCameras(const std::string& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir, "directory", "missing", "expected Strecha's gt_dense_cameras/ (<image>.camera files)");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() == ".camera") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(dir, "files", "0", "no .camera file");
  std::vector<StrechaCamera> out;
  for (const fs::path& f : files) {
    const RawStrechaCamera c = ReadRawStrechaCamera(f);
    StrechaCamera s;
    s.name = f.stem().string();  // "0000.jpg.camera" -> "0000.jpg"
    s.camera.model_id = CameraModelId::kPinhole;
    s.camera.width = c.width;
    s.camera.height = c.height;
    s.camera.params = {c.K(0, 0), c.K(1, 1), c.K(0, 2), c.K(1, 2)};
    s.camera.Check(f.string());
    // x ~ K R^T (X - c): cam_from_world = [R^T | -R^T c].
    s.cam_from_world.rotation = Eigen::Quaterniond(c.R.transpose()).normalized();
    s.cam_from_world.translation = -(c.R.transpose() * c.centre);
    out.push_back(s);
  }
  return out;
}

}  // namespace geoloc
