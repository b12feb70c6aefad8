#include "mapping/sfm_mapping/colmap_sfm.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <mutex>
#include <regex>
#include <set>
#include <sstream>
#include <thread>
#include <cstring>
#include <limits>

#include "formats/colmap/colmap_database.h"
#include "formats/colmap/colmap_model.h"
#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/progress.h"

extern char** environ;

namespace geoloc {

namespace fs = std::filesystem;

void SfmImportOptions::Check() const {
  ErrorCollector e("SfM import options");
  if (min_track_length < 2) e.Add("min_track_length", std::to_string(min_track_length), "expected >= 2");
  if (!(max_reprojection_error_px > 0)) e.Add("max_reprojection_error_px", FormatValue(max_reprojection_error_px), "expected > 0 px");
  if (!(min_triangulation_angle_deg >= 0 && min_triangulation_angle_deg < 90)) e.Add("min_triangulation_angle_deg", FormatValue(min_triangulation_angle_deg), "expected in [0, 90) degrees");
  if (descriptors != "geoloc" && descriptors != "colmap-l1root") e.Add("descriptors", descriptors, "expected geoloc or colmap-l1root");
  e.ThrowIfAny();
}

void ColmapRunOptions::Check() const {
  features.Check();
  ErrorCollector e("COLMAP options");
  if (workspace.empty()) e.Add("workspace", "(empty)", "expected a directory");
  if (matcher != "exhaustive" && matcher != "sequential") e.Add("matcher", matcher, "expected exhaustive or sequential");
  if (sequential_overlap < 1) e.Add("sequential_overlap", std::to_string(sequential_overlap), "expected >= 1");
  if (threads < 0) e.Add("threads", std::to_string(threads), "expected >= 0");
  if (!(max_ratio > 0 && max_ratio <= 1)) e.Add("max_ratio", FormatValue(max_ratio), "expected in (0, 1]");
  if (init_min_inliers < 15) e.Add("init_min_inliers", std::to_string(init_min_inliers), "expected >= 15");
  e.ThrowIfAny();
}

std::string SfmImportSummary::BriefReport() const {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(1);
  const auto pct = [&](size_t n) { return keypoints ? 100.0 * static_cast<double>(n) / static_cast<double>(keypoints) : 0.0; };
  s << images << " registered images, " << keypoints << " keypoints, " << with_point << " with a 3D point (" << pct(with_point) << " %) from "
    << points3d_used << " of " << points3d << " triangulated points; dropped: track too short " << dropped_short_track << ", reprojection error "
    << dropped_reprojection << ", triangulation angle " << dropped_angle << "; median reprojection " << std::setprecision(2) << median_reprojection_px << " px";
  if (!not_registered.empty()) {
    s << "; NOT REGISTERED by COLMAP: " << not_registered.size() << " images (";
    for (size_t i = 0; i < not_registered.size() && i < 10; ++i) s << (i ? ", " : "") << not_registered[i];
    s << (not_registered.size() > 10 ? ", ..." : "") << ")";
  }
  return s.str();
}

std::string ColmapRunSummary::BriefReport() const {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(1);
  s << "COLMAP " << colmap_version << ": " << verified_pairs << " verified image pairs; features " << seconds_features << " s (geoloc SIFT), import "
    << seconds_import << " s, matching " << seconds_matching << " s, reconstruction " << seconds_reconstruction << " s; model " << model_dir;
  if (models > 1) s << " (the largest of " << models << " models)";
  return s.str();
}

namespace {

// Runs argv[0] with stdout and stderr appended to `log_path`; returns the exit status (or 128 + signal).
int RunProcess(const std::vector<std::string>& argv, const std::string& log_path) {
  std::ofstream(log_path, std::ios::app) << "$";
  {
    std::ofstream log(log_path, std::ios::app);
    for (const std::string& a : argv) log << " " << a;
    log << "\n";
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e) {
    if (std::string(*e).rfind("QT_QPA_PLATFORM=", 0) != 0) env.emplace_back(*e);
  }
  env.emplace_back("QT_QPA_PLATFORM=offscreen");  // COLMAP's CLI links Qt; there is no display here
  std::vector<char*> args, envp;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  for (const std::string& e : env) envp.push_back(const_cast<char*>(e.c_str()));
  envp.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0].c_str(), &actions, nullptr, args.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw InputError(argv[0], "executable", "not runnable", std::string("cannot start it: ") + std::strerror(rc) + " (is COLMAP installed? tools/install-deps.sh)");
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw InternalError("waitpid failed for " + argv[0]);
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return 1;
}

std::string LogTail(const std::string& log_path, size_t lines) {
  std::ifstream in(log_path);
  std::vector<std::string> all;
  for (std::string l; std::getline(in, l);) all.push_back(l);
  std::ostringstream s;
  for (size_t i = all.size() > lines ? all.size() - lines : 0; i < all.size(); ++i) s << "\n    " << all[i];
  return s.str();
}

// Runs one COLMAP stage; a non-zero exit throws with the log's tail.
double RunStage(const std::string& stage, std::vector<std::string> argv, const std::string& log_dir) {
  const std::string log = (fs::path(log_dir) / (stage + ".log")).string();
  GEOLOC_LOG(kInfo) << "colmap " << argv[1] << " (log: " << log << ")";
  const auto t0 = std::chrono::steady_clock::now();
  const int rc = RunProcess(argv, log);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (rc != 0) throw InputError(log, "colmap " + argv[1], "exit status " + std::to_string(rc), "COLMAP failed; the end of its log:" + LogTail(log, 15));
  return s;
}

std::string ParamsList(const Camera& c) {
  std::ostringstream s;
  s << std::setprecision(17);
  for (size_t i = 0; i < c.params.size(); ++i) s << (i ? "," : "") << c.params[i];
  return s.str();
}

// COLMAP's L1-root SIFT (uint8 = min(255, 512 sqrt(d / |d|_1)) of a descriptor d that is already clipped and
// renormalized as SIFT does) -> geoloc's L2 form (OpenCV's: that d at unit L2 norm, x 512, saturated).
void L1RootToL2(std::uint8_t* d) {
  double v[128];
  double n2 = 0;
  for (int i = 0; i < 128; ++i) {
    const double x = d[i] / 512.0;
    v[i] = x * x;
    n2 += v[i] * v[i];
  }
  if (!(n2 > 0)) return;
  const double s = 512.0 / std::sqrt(n2);
  for (int i = 0; i < 128; ++i) d[i] = static_cast<std::uint8_t>(std::min(255.0, std::round(v[i] * s)));
}

// geoloc's L2 SIFT -> COLMAP's L1-root form (RootSIFT, Arandjelovic & Zisserman 2012), which COLMAP's matcher is
// tuned for (its ratio and distance thresholds): min(255, round(512 sqrt(d / |d|_1))).
void L2ToL1Root(const std::uint8_t* d, int* out) {
  double l1 = 0;
  for (int i = 0; i < 128; ++i) l1 += d[i];
  for (int i = 0; i < 128; ++i) out[i] = l1 > 0 ? static_cast<int>(std::min(255.0, std::round(512.0 * std::sqrt(d[i] / l1)))) : 0;
}

}  // namespace

std::string ColmapVersion(const std::string& colmap) {
  char tmpl[] = "/tmp/geoloc-colmap-version.XXXXXX";
  const int fd = mkstemp(tmpl);
  if (fd < 0) throw InternalError("mkstemp failed");
  close(fd);
  const int rc = RunProcess({colmap, "help"}, tmpl);
  std::ifstream in(tmpl);
  std::stringstream text;
  text << in.rdbuf();
  fs::remove(tmpl);
  std::smatch m;
  const std::string t = text.str();
  if (rc != 0 || !std::regex_search(t, m, std::regex("COLMAP ([0-9]+\\.[0-9]+(\\.[0-9]+)?)"))) {
    throw InputError(colmap, "version", rc != 0 ? "exit status " + std::to_string(rc) : "unrecognized", "`" + colmap + " help` did not print 'COLMAP <version>'");
  }
  return m[1];
}

ColmapRunSummary RunColmapReconstruction(const std::string& image_dir, const std::vector<SfmImage>& images, const Camera& camera,
                                         const ColmapRunOptions& o) {
  o.Check();
  camera.Check("camera");
  if (images.size() < 2) throw InputError(image_dir, "images", std::to_string(images.size()), "SfM needs at least 2 images");
  const bool posed = images[0].cam_from_map.has_value();
  for (const SfmImage& im : images) {
    if (im.cam_from_map.has_value() != posed) throw InputError(im.name, "pose", posed ? "missing" : "given", "either every image has a pose or none");
    if (!fs::is_regular_file(fs::path(image_dir) / im.name)) throw InputError((fs::path(image_dir) / im.name).string(), "file", "missing", "no such image");
  }
  ColmapRunSummary sum;
  sum.colmap_version = ColmapVersion(o.colmap);
  if (!o.required_version.empty() && sum.colmap_version.rfind(o.required_version, 0) != 0) {
    throw InputError(o.colmap, "version", sum.colmap_version, "geoloc is tested with COLMAP " + o.required_version + " (its CLI options and formats); pass --colmap-version to accept another");
  }
  const fs::path ws(o.workspace);
  const fs::path feat_dir = ws / "features", log_dir = ws / "logs";
  fs::create_directories(feat_dir);
  fs::create_directories(log_dir);
  const std::string db_path = (ws / "database.db").string();
  const int threads = o.threads > 0 ? o.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));

  // 1. geoloc's SIFT features, one text file per image in feature_importer's format (NUM_FEATURES 128, then
  // X Y SCALE ORIENTATION D1..D128); files of a previous run with the same options are kept.
  {
    const auto t0 = std::chrono::steady_clock::now();
    std::ostringstream tag;
    tag << "max_features=" << o.features.max_features << " equalization=" << o.features.equalization << " contrast=" << o.features.contrast_threshold
        << " edge=" << o.features.edge_threshold << " layers=" << o.features.octave_layers << " sigma=" << o.features.sigma
        << " descriptors=l1root";
    const fs::path tag_path = feat_dir / "OPTIONS";
    std::string old_tag;
    if (std::ifstream t(tag_path); t) std::getline(t, old_tag);
    if (old_tag != tag.str()) {
      if (!old_tag.empty() && fs::exists(db_path)) {
        throw InputError(db_path, "features", "made with other options (" + old_tag + ")", "use a new --workspace for other feature options");
      }
      for (const auto& e : fs::recursive_directory_iterator(feat_dir)) {
        if (e.is_regular_file() && e.path().extension() == ".txt") fs::remove(e.path());
      }
    }
    std::vector<const SfmImage*> todo;
    for (const SfmImage& im : images) {
      if (!fs::exists(feat_dir / (im.name + ".txt"))) todo.push_back(&im);
    }
    ProgressReporter progress("SIFT features", todo.size(), ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "images", ""});
    std::atomic<size_t> next{0};
    std::mutex error_mutex;
    std::exception_ptr error;
    auto work = [&] {
      for (size_t i; (i = next++) < todo.size();) {
        try {
          const SfmImage& im = *todo[i];
          const std::string path = (fs::path(image_dir) / im.name).string();
          const ImageFeatures f = ExtractFeaturesFromFile(path, o.features);
          if (f.width != camera.width || f.height != camera.height) {
            throw InputError(path, "size", std::to_string(f.width) + "x" + std::to_string(f.height),
                             "the camera is " + std::to_string(camera.width) + "x" + std::to_string(camera.height));
          }
          const fs::path out = feat_dir / (im.name + ".txt");
          fs::create_directories(out.parent_path());
          std::ostringstream s;
          s << f.size() << " 128\n" << std::setprecision(9);
          for (size_t k = 0; k < f.size(); ++k) {
            const Eigen::Vector4f& kp = f.keypoints[k];
            s << kp[0] << " " << kp[1] << " " << kp[2] << " " << kp[3];
            int root[128];
            L2ToL1Root(&f.descriptors[k * 128], root);
            for (int j = 0; j < 128; ++j) s << " " << root[j];
            s << "\n";
          }
          WriteFileAtomically(out.string(), s.str());
          progress.Add();
        } catch (...) {
          std::lock_guard<std::mutex> lock(error_mutex);
          if (!error) error = std::current_exception();
          next = todo.size();
        }
      }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(work);
    work();
    for (std::thread& t : pool) t.join();
    progress.Finish();
    if (error) std::rethrow_exception(error);
    WriteFileAtomically(tag_path.string(), tag.str() + "\n");
    sum.seconds_features = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  std::ostringstream list;
  for (const SfmImage& im : images) list << im.name << "\n";
  const std::string list_path = (ws / "image_list.txt").string();
  WriteFileAtomically(list_path, list.str());

  // 2. Import into COLMAP's database (one camera, the given one) and match.
  std::vector<std::string> importer = {o.colmap, "feature_importer", "--database_path", db_path, "--image_path", image_dir,
                                       "--import_path", feat_dir.string() + "/", "--image_list_path", list_path,
                                       "--ImageReader.camera_model", CameraModelName(camera.model_id), "--ImageReader.single_camera", "1"};
  importer.insert(importer.end(), {"--ImageReader.camera_params", ParamsList(camera)});
  sum.seconds_import = RunStage("feature_importer", importer, log_dir.string());
  {
    const colmap::Database db(db_path);
    std::set<std::string> in_db;
    for (const colmap::DatabaseImage& d : db.ReadImages()) {
      if (!db.ReadKeypoints(d.image_id).empty()) in_db.insert(d.name);
    }
    for (const SfmImage& im : images) {
      if (!in_db.count(im.name)) throw InputError(db_path, "image", im.name, "COLMAP's feature_importer did not import its features (see logs/feature_importer.log)");
    }
  }
  std::vector<std::string> match = {o.colmap, o.matcher + "_matcher", "--database_path", db_path, "--SiftMatching.use_gpu", "0",
                                    "--SiftMatching.num_threads", std::to_string(threads), "--SiftMatching.max_ratio", FormatValue(o.max_ratio)};
  if (o.matcher == "sequential") {
    match.insert(match.end(), {"--SequentialMatching.overlap", std::to_string(o.sequential_overlap), "--SequentialMatching.loop_detection", "0"});
  }
  sum.seconds_matching = RunStage(o.matcher + "_matcher", match, log_dir.string());
  const std::string refine = o.refine_intrinsics ? "1" : "0";
  const std::vector<std::string> ba = {"--Mapper.ba_refine_focal_length", refine, "--Mapper.ba_refine_principal_point", "0",
                                       "--Mapper.ba_refine_extra_params", refine, "--Mapper.num_threads", std::to_string(threads)};

  // 3. Reconstruct.
  if (posed) {
    // The known poses as a COLMAP text model with the database's ids, no points: point_triangulator's input.
    const colmap::Database db(db_path);
    sum.verified_pairs = db.NumVerifiedPairs();
    const auto db_cameras = db.ReadCameras();
    colmap::Model input;
    std::map<std::string, colmap::DatabaseImage> by_name;
    for (const colmap::DatabaseImage& d : db.ReadImages()) by_name[d.name] = d;
    for (const SfmImage& im : images) {
      const colmap::DatabaseImage& d = by_name.at(im.name);
      const Camera& db_camera = db_cameras.at(d.camera_id);
      if (db_camera.model_id != camera.model_id || db_camera.params != camera.params || db_camera.width != camera.width) {
        throw InputError(db_path, "camera of " + im.name, std::string(CameraModelName(db_camera.model_id)) + " " + ParamsList(db_camera),
                         "the workspace holds this image with another camera than the given one (" + ParamsList(camera) + "): use a new --workspace");
      }
      colmap::Image ci;
      ci.image_id = d.image_id;
      ci.camera_id = d.camera_id;
      ci.name = im.name;
      ci.cam_from_world = *im.cam_from_map;
      input.images[d.image_id] = ci;
      input.cameras[d.camera_id] = db_cameras.at(d.camera_id);
    }
    const fs::path in_dir = ws / "input", out_dir = ws / "sparse" / "triangulated";
    colmap::WriteTextModel(in_dir.string(), input);
    fs::remove_all(out_dir);
    fs::create_directories(out_dir);
    std::vector<std::string> tri = {o.colmap, "point_triangulator", "--database_path", db_path, "--image_path", image_dir,
                                    "--input_path", in_dir.string(), "--output_path", out_dir.string()};
    tri.insert(tri.end(), ba.begin(), ba.end());
    sum.seconds_reconstruction = RunStage("point_triangulator", tri, log_dir.string());
    sum.model_dir = out_dir.string();
    sum.models = 1;
  } else {
    const fs::path out_dir = ws / "sparse";
    fs::remove_all(out_dir);
    fs::create_directories(out_dir);
    std::vector<std::string> map = {o.colmap, "mapper", "--database_path", db_path, "--image_path", image_dir, "--output_path", out_dir.string(),
                                    "--image_list_path", list_path, "--Mapper.init_min_num_inliers", std::to_string(o.init_min_inliers)};
    map.insert(map.end(), ba.begin(), ba.end());
    sum.seconds_reconstruction = RunStage("mapper", map, log_dir.string());
    sum.verified_pairs = colmap::Database(db_path).NumVerifiedPairs();
    size_t best = 0;
    for (const auto& e : fs::directory_iterator(out_dir)) {
      if (!e.is_directory()) continue;
      ++sum.models;
      const colmap::Model m = colmap::ReadModel(e.path().string());
      if (m.images.size() > best) {
        best = m.images.size();
        sum.model_dir = e.path().string();
      }
    }
    if (sum.models == 0) {
      throw InputError((log_dir / "mapper.log").string(), "models", "0", "COLMAP's mapper reconstructed nothing (too few matches between the images?)");
    }
  }
  return sum;
}

SfmImportSummary ImportColmapReconstruction(const colmap::Model& model, const colmap::Database& database, const SfmImportOptions& o,
                                            const Sim3d& map_from_model, MapPackage* map) {
  o.Check();
  SfmImportSummary sum;
  std::map<std::string, colmap::DatabaseImage> db_by_name;
  for (const colmap::DatabaseImage& d : database.ReadImages()) db_by_name[d.name] = d;
  std::set<std::string> registered;
  for (const auto& [id, im] : model.images) registered.insert(im.name);
  if (o.expected_images.empty()) {
    for (const auto& [name, d] : db_by_name) {
      if (!registered.count(name)) sum.not_registered.push_back(name);
    }
  } else {
    for (const std::string& name : o.expected_images) {
      if (!registered.count(name)) sum.not_registered.push_back(name);
    }
  }
  // Largest angle between the rays of each track (a pairwise maximum over at most 20 of its views).
  std::map<std::int64_t, double> tri_angle_deg;
  std::map<int, Eigen::Vector3d> centres;
  for (const auto& [id, im] : model.images) centres[id] = im.cam_from_world.Inverse().translation;
  for (const auto& [pid, p] : model.points3d) {
    std::vector<Eigen::Vector3d> rays;
    for (size_t k = 0; k < p.track.size() && rays.size() < 20; ++k) rays.push_back((centres.at(p.track[k].image_id) - p.xyz).normalized());
    double best = 0;
    for (size_t a = 0; a < rays.size(); ++a) {
      for (size_t b = a + 1; b < rays.size(); ++b) best = std::max(best, std::acos(std::clamp(rays[a].dot(rays[b]), -1.0, 1.0)));
    }
    tri_angle_deg[pid] = best * 180.0 / 3.14159265358979323846;
  }
  sum.points3d = model.points3d.size();

  int next_id = 1;
  for (const PriorImage& p : map->images) next_id = std::max(next_id, p.id + 1);
  std::vector<PriorImage> new_images;
  std::vector<ImageKeypoints> new_keypoints;
  std::set<std::int64_t> used;
  std::vector<double> errors;
  const Eigen::Vector3d nan3 = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  for (const auto& [id, im] : model.images) {
    const std::string where = database.path() + ": image " + im.name;
    const auto it = db_by_name.find(im.name);
    if (it == db_by_name.end()) throw InputError(where, "image", im.name, "the model's image is not in the database: not the database the model was made from");
    std::vector<Eigen::Vector4f> kps = database.ReadKeypoints(it->second.image_id);
    std::vector<std::uint8_t> desc = database.ReadDescriptors(it->second.image_id);
    if (im.points2d.empty() && !kps.empty()) {
      // point_triangulator keeps an input image it found no verified match for, without 2D points: nothing of it
      // was triangulated, so it is as good as not registered.
      sum.not_registered.push_back(im.name + " (no verified matches)");
      continue;
    }
    if (kps.size() != im.points2d.size() || desc.size() != kps.size() * 128) {
      throw InputError(where, "keypoints", std::to_string(kps.size()) + " keypoints, " + std::to_string(desc.size() / 128) + " descriptors",
                       "the model has " + std::to_string(im.points2d.size()) + " 2D points for this image: the database and the model disagree");
    }
    for (size_t k = 0; k < kps.size(); ++k) {
      if ((kps[k].head<2>().cast<double>() - im.points2d[k]).norm() > 0.01) {
        throw InputError(where, "keypoint " + std::to_string(k), "at (" + FormatValue(kps[k][0]) + ", " + FormatValue(kps[k][1]) + ")",
                         "the model's 2D point is at (" + FormatValue(im.points2d[k].x()) + ", " + FormatValue(im.points2d[k].y()) + "): the database and the model disagree");
      }
    }
    if (o.descriptors == "colmap-l1root") {
      for (size_t k = 0; k < kps.size(); ++k) L1RootToL2(&desc[k * 128]);
    }
    const Camera& camera = model.cameras.at(im.camera_id);
    PriorImage prior;
    prior.id = next_id++;
    prior.name = im.name;
    prior.camera = camera;
    prior.cam_from_map = map_from_model.TransformCamFromWorld(im.cam_from_world);
    ImageKeypoints kp;
    kp.image_id = prior.id;
    kp.descriptor_type = "SIFT-128-uint8";
    kp.keypoints = std::move(kps);
    kp.descriptors = std::move(desc);
    kp.points.assign(kp.keypoints.size(), nan3);
    for (size_t k = 0; k < kp.keypoints.size(); ++k) {
      ++sum.keypoints;
      const std::int64_t pid = im.point3d_ids[k];
      if (pid < 0) continue;
      const colmap::Point3D& p = model.points3d.at(pid);
      if (static_cast<int>(p.track.size()) < o.min_track_length) {
        ++sum.dropped_short_track;
        continue;
      }
      if (tri_angle_deg.at(pid) < o.min_triangulation_angle_deg) {
        ++sum.dropped_angle;
        continue;
      }
      const auto proj = camera.Project(im.cam_from_world * p.xyz);
      const double err = proj ? (*proj - im.points2d[k]).norm() : std::numeric_limits<double>::infinity();
      if (!(err <= o.max_reprojection_error_px) || p.error_px > o.max_reprojection_error_px) {
        ++sum.dropped_reprojection;
        continue;
      }
      kp.points[k] = map_from_model * p.xyz;
      errors.push_back(err);
      used.insert(pid);
      ++sum.with_point;
    }
    new_images.push_back(std::move(prior));
    new_keypoints.push_back(std::move(kp));
  }
  sum.images = new_images.size();
  sum.points3d_used = used.size();
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(errors.size() / 2), errors.end());
    sum.median_reprojection_px = errors[errors.size() / 2];
  }
  for (auto& p : new_images) map->images.push_back(std::move(p));
  for (auto& k : new_keypoints) map->keypoints.push_back(std::move(k));
  return sum;
}

}  // namespace geoloc
