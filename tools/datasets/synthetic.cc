#include "tools/datasets/synthetic.h"

#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <iomanip>
#include <sstream>

#include "formats/camera/pose_files.h"
#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "tools/common/cli.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

struct SyntheticOptions {
  std::string scene, out;
};

Camera CameraFromJson(const nlohmann::json& j, const std::string& where) {
  Camera c;
  c.model_id = CameraModelFromName(j.at("model").get<std::string>());
  c.width = j.at("width").get<int>();
  c.height = j.at("height").get<int>();
  c.params = j.at("params").get<std::vector<double>>();
  c.Check(where);
  return c;
}

int RunSynthetic(const SyntheticOptions& o) {
  const fs::path scene_file = fs::path(o.scene) / "scene.json";
  std::ifstream in(scene_file);
  if (!in) throw InputError(scene_file.string(), "file", "missing", "expected a geoloc-synth output directory");
  const auto j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded() || j.value("format", "") != "geoloc-synthetic-scene") {
    throw InputError(scene_file.string(), "format", j.is_discarded() ? "unparsable" : j.value("format", "?"), "expected geoloc-synthetic-scene");
  }
  if (j.value("version", "").rfind("1.", 0) != 0) throw InputError(scene_file.string(), "version", j.value("version", "?"), "this build reads 1.x");
  fs::create_directories(o.out);
  std::map<std::string, std::vector<NamedPose>> poses;  // kind -> poses
  std::map<std::string, std::ostringstream> lists;
  for (const auto& im : j.at("images")) {
    const std::string kind = im.at("kind");
    const auto& q = im.at("cam_from_map").at("qvec_wxyz");
    const auto& t = im.at("cam_from_map").at("tvec");
    const std::string name = fs::path(im.at("file").get<std::string>()).filename().string();
    poses[kind].push_back({name, Rigid3d(Eigen::Quaterniond(q[0], q[1], q[2], q[3]), Eigen::Vector3d(t[0], t[1], t[2])), 0});
    lists[kind] << name << "\n";
  }
  for (const auto& [kind, p] : poses) {
    WritePosesFile((fs::path(o.out) / (kind + "_poses.txt")).string(), p);
    WriteFileAtomically((fs::path(o.out) / (kind + "_images.txt")).string(), lists[kind].str());
  }
  for (const auto& [name, cam] : j.at("cameras").items()) {
    WriteCamerasFile((fs::path(o.out) / (name + "_cameras.txt")).string(), {{1, CameraFromJson(cam, scene_file.string() + ": cameras." + name)}});
  }
  std::ostringstream st;
  st << std::setprecision(12) << "id,x,y,z\n";
  for (const auto& station : j.at("scanner").at("stations")) {
    const auto& p = station.at("position");
    st << station.at("id").get<int>() << "," << p[0].get<double>() << "," << p[1].get<double>() << "," << p[2].get<double>() << "\n";
  }
  WriteFileAtomically((fs::path(o.out) / "stations.csv").string(), st.str());
  std::cout << "scene " << o.scene << ":";
  for (const auto& [kind, p] : poses) std::cout << " " << p.size() << " " << kind;
  std::cout << " images; wrote <kind>_poses.txt, <kind>_images.txt and <camera>_cameras.txt, stations.csv (map frame) to " << o.out << "\n";
  return cli::kExitOk;
}

}  // namespace

void AddSyntheticCommand(CLI::App& app) {
  auto o = std::make_shared<SyntheticOptions>();
  CLI::App* c = app.add_subcommand("synthetic", "Poses, cameras and image lists of a geoloc-synth scene (map frame)");
  c->add_option("--scene", o->scene, "geoloc-synth output directory")->required()->check(CLI::ExistingDirectory);
  c->add_option("--out", o->out, "Output directory")->required();
  cli::SetRun(c, [o] { return RunSynthetic(*o); });
}

}  // namespace geoloc::tools
