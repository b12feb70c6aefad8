#include "tools/datasets/strecha.h"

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

int RunStrecha(const StrechaOptions& o) {
  const fs::path scene(o.scene);
  const fs::path cams_dir = scene / "gt_dense_cameras";
  const fs::path images_dir = scene / "images";
  if (!fs::is_directory(cams_dir)) throw InputError(cams_dir.string(), "directory", "missing", "expected gt_dense_cameras/ of a Strecha scene");
  if (!fs::is_directory(images_dir)) throw InputError(images_dir.string(), "directory", "missing", "expected images/ of a Strecha scene");
  std::vector<NamedPose> poses;
  Camera camera;
  std::string first;
  for (const StrechaCamera& c : ReadStrechaCameras(cams_dir.string())) {
    const std::string file = (cams_dir / (c.name + ".camera")).string();
    if (!fs::exists(images_dir / c.name)) throw InputError(file, "image", (images_dir / c.name).string(), "the camera's image does not exist");
    poses.push_back({c.name, c.cam_from_world, 0});
    // One camera for the scene: Strecha's images share K (checked to 0.01 px).
    if (first.empty()) {
      camera = c.camera;
      first = file;
      continue;
    }
    for (size_t i = 0; i < 4; ++i) {
      if (std::abs(c.camera.params[i] - camera.params[i]) > 0.01 || c.camera.width != camera.width || c.camera.height != camera.height) {
        throw InputError(file, "K", FormatValue(c.camera.params[i]), "differs from " + first + " (" + FormatValue(camera.params[i]) +
                                                                       "); geoloc-dataset strecha writes one camera per scene");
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
