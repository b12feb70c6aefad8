#include "tools/datasets/strecha.h"

#include <Eigen/Core>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "formats/camera/pose_files.h"
#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "tools/common/cli.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

struct StrechaOptions {
  std::string scene, out;
};

struct StrechaCamera {
  Eigen::Matrix3d K, R;  // R: camera -> world
  Eigen::Vector3d centre;
  int width = 0, height = 0;
};

// Reads the 17 numbers of a .camera file in order, then checks them.
StrechaCamera ReadStrechaCamera(const fs::path& path) {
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
  StrechaCamera c;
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

int RunStrecha(const StrechaOptions& o) {
  const fs::path scene(o.scene);
  const fs::path cams_dir = scene / "gt_dense_cameras";
  const fs::path images_dir = scene / "images";
  if (!fs::is_directory(cams_dir)) throw InputError(cams_dir.string(), "directory", "missing", "expected gt_dense_cameras/ of a Strecha scene");
  if (!fs::is_directory(images_dir)) throw InputError(images_dir.string(), "directory", "missing", "expected images/ of a Strecha scene");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(cams_dir)) {
    if (e.path().extension() == ".camera") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(cams_dir.string(), "files", "0", "no .camera file");

  std::vector<NamedPose> poses;
  Camera camera;
  std::string first;
  for (const fs::path& f : files) {
    const StrechaCamera c = ReadStrechaCamera(f);
    const std::string name = f.stem().string();  // "0000.jpg.camera" -> "0000.jpg"
    if (!fs::exists(images_dir / name)) throw InputError(f.string(), "image", (images_dir / name).string(), "the camera's image does not exist");
    // x ~ K R^T (X - c): cam_from_world = [R^T | -R^T c].
    Rigid3d cam_from_world;
    cam_from_world.rotation = Eigen::Quaterniond(c.R.transpose()).normalized();
    cam_from_world.translation = -(c.R.transpose() * c.centre);
    poses.push_back({name, cam_from_world, 0});
    // One camera for the scene: Strecha's images share K (checked to 0.01 px).
    Camera cam;
    cam.model_id = CameraModelId::kPinhole;
    cam.width = c.width;
    cam.height = c.height;
    cam.params = {c.K(0, 0), c.K(1, 1), c.K(0, 2), c.K(1, 2)};
    if (first.empty()) {
      camera = cam;
      first = f.string();
    } else {
      for (size_t i = 0; i < 4; ++i) {
        if (std::abs(cam.params[i] - camera.params[i]) > 0.01 || cam.width != camera.width || cam.height != camera.height) {
          throw InputError(f.string(), "K", FormatValue(cam.params[i]), "differs from " + first + " (" + FormatValue(camera.params[i]) +
                                                                           "); geoloc-dataset strecha writes one camera per scene");
        }
      }
    }
  }
  fs::create_directories(o.out);
  WritePosesFile((fs::path(o.out) / "poses.txt").string(), poses);
  WriteCamerasFile((fs::path(o.out) / "cameras.txt").string(), {{1, camera}});
  std::ostringstream list;
  for (const NamedPose& p : poses) list << p.name << "\n";
  WriteFileAtomically((fs::path(o.out) / "images.txt").string(), list.str());
  std::cout << "Strecha " << scene.filename().string() << ": " << poses.size() << " cameras, " << camera.width << "x" << camera.height
            << " PINHOLE f = " << camera.params[0] << ", " << camera.params[1] << " px; wrote poses.txt (cam_from_world, the scene's laser frame, metres), cameras.txt, images.txt to "
            << o.out << "\n";
  return cli::kExitOk;
}

}  // namespace

void AddStrechaCommand(CLI::App& app) {
  auto o = std::make_shared<StrechaOptions>();
  CLI::App* c = app.add_subcommand("strecha", "Convert a Strecha scene (images/, gt_dense_cameras/*.camera) into poses, camera and image list");
  c->add_option("--scene", o->scene, "Scene directory, e.g. ../shared/data/strecha/fountain-P11")->required()->check(CLI::ExistingDirectory);
  c->add_option("--out", o->out, "Output directory")->required();
  cli::SetRun(c, [o] { return RunStrecha(*o); });
}

}  // namespace geoloc::tools
