#include "tools/datasets/kitti.h"

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "formats/camera/pose_files.h"
#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/progress.h"
#include "formats/geodesy/geodesy.h"
#include "formats/pointcloud/las.h"
#include "tools/common/cli.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

// "key: v1 v2 ..." lines of a KITTI calibration file.
std::map<std::string, std::vector<double>> ReadCalib(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "file", "missing", "expected a KITTI calibration file");
  std::map<std::string, std::vector<double>> out;
  for (std::string line; std::getline(in, line);) {
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::istringstream values(line.substr(colon + 1));
    std::vector<double> v;
    for (double x; values >> x;) v.push_back(x);
    out[line.substr(0, colon)] = v;
  }
  return out;
}

const std::vector<double>& Require(const std::map<std::string, std::vector<double>>& calib, const std::string& key,
                                   size_t count, const fs::path& path) {
  const auto it = calib.find(key);
  if (it == calib.end() || it->second.size() != count) {
    throw InputError(path.string(), key, it == calib.end() ? "missing" : std::to_string(it->second.size()) + " values",
                     "expected " + std::to_string(count) + " numbers");
  }
  return it->second;
}

Rigid3d RigidFromRT(const std::vector<double>& r, const std::vector<double>& t) {
  Eigen::Matrix3d m;
  m << r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8];
  return Rigid3d(m, Eigen::Vector3d(t[0], t[1], t[2]));
}

struct Oxts {
  Geodetic position;
  double roll = 0, pitch = 0, yaw = 0;  // rad
};

Oxts ReadOxts(const fs::path& path) {
  std::ifstream in(path);
  std::vector<double> v;
  for (double x; in >> x;) v.push_back(x);
  if (v.size() < 6) throw InputError(path.string(), "fields", std::to_string(v.size()), "expected the 30 OXTS values");
  Oxts o;
  o.position = {v[0], v[1], v[2]};
  CheckGeodetic(o.position, path.string());
  o.roll = v[3];
  o.pitch = v[4];
  o.yaw = v[5];
  return o;
}

// "2011-09-26 13:08:24.957314930" -> seconds since midnight (a drive never spans midnight in KITTI raw).
std::vector<double> ReadTimestamps(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "file", "missing", "expected a KITTI timestamps file");
  std::vector<double> t;
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.empty()) continue;
    int hh = 0, mm = 0;
    double ss = 0;
    if (line.size() < 19 || std::sscanf(line.c_str() + 11, "%d:%d:%lf", &hh, &mm, &ss) != 3) {
      throw InputError(path.string() + ":" + std::to_string(line_no), "timestamp", line, "expected YYYY-MM-DD hh:mm:ss.nnnnnnnnn");
    }
    t.push_back(hh * 3600.0 + mm * 60.0 + ss);
  }
  return t;
}

// world_from_imu at any time, interpolated between the OXTS records (slerp and linear).
class Trajectory {
 public:
  Trajectory(std::vector<double> times, std::vector<Rigid3d> poses) : t_(std::move(times)), p_(std::move(poses)) {}
  Rigid3d At(double t) const {
    if (t <= t_.front()) return p_.front();
    if (t >= t_.back()) return p_.back();
    const size_t i = static_cast<size_t>(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin());
    return InterpolateRigid3d(p_[i - 1], p_[i], (t - t_[i - 1]) / (t_[i] - t_[i - 1]));
  }

 private:
  std::vector<double> t_;
  std::vector<Rigid3d> p_;
};

struct KittiOptions {
  std::string root, out, split = "every5";
  int first = 0, last = -1;  // frame range, -1 = every frame with an image
  double min_range_m = 3.0, max_range_m = 80.0;  // velodyne points kept
  double velodyne_time_offset_s = 0;  // added to the velodyne timestamps
};

std::string FrameName(int i) {
  std::ostringstream s;
  s << std::setw(10) << std::setfill('0') << i;
  return s.str();
}

int RunKitti(const KittiOptions& o) {
  const fs::path root(o.root);
  // Accept the date directory or the drive directory.
  fs::path drive, date;
  if (fs::exists(root / "oxts")) {
    drive = root;
    date = root.parent_path();
  } else {
    for (const auto& e : fs::directory_iterator(root)) {
      if (e.is_directory() && e.path().filename().string().find("_sync") != std::string::npos) drive = e.path();
    }
    date = root;
    if (drive.empty()) throw InputError(o.root, "directory", "no *_sync drive", "expected a KITTI raw date directory or drive directory");
  }
  const fs::path cam_file = date / "calib_cam_to_cam.txt", velo_file = date / "calib_velo_to_cam.txt",
                 imu_file = date / "calib_imu_to_velo.txt";
  const auto cam = ReadCalib(cam_file), velo = ReadCalib(velo_file), imu = ReadCalib(imu_file);
  const Rigid3d velo_from_imu = RigidFromRT(Require(imu, "R", 9, imu_file), Require(imu, "T", 3, imu_file));
  const Rigid3d cam0_from_velo = RigidFromRT(Require(velo, "R", 9, velo_file), Require(velo, "T", 3, velo_file));
  const Rigid3d rect0_from_cam0 = RigidFromRT(Require(cam, "R_rect_00", 9, cam_file), {0, 0, 0});
  const std::vector<double>& p = Require(cam, "P_rect_00", 12, cam_file);
  const std::vector<double>& size = Require(cam, "S_rect_00", 2, cam_file);
  Camera camera;
  camera.model_id = CameraModelId::kPinhole;
  camera.width = static_cast<int>(size[0]);
  camera.height = static_cast<int>(size[1]);
  // KITTI puts pixel centres at integers, geoloc (as COLMAP) at +0.5.
  camera.params = {p[0], p[5], p[2] + 0.5, p[6] + 0.5};
  camera.Check(cam_file.string());

  std::vector<int> frames;
  for (const auto& e : fs::directory_iterator(drive / "image_00" / "data")) {
    if (e.path().extension() == ".png") frames.push_back(std::stoi(e.path().stem().string()));
  }
  std::sort(frames.begin(), frames.end());
  frames.erase(std::remove_if(frames.begin(), frames.end(), [&](int f) { return f < o.first || (o.last >= 0 && f > o.last); }), frames.end());
  if (frames.empty()) throw InputError(o.root, "image_00/data", "no frame in range", "expected PNG images");

  const Rigid3d rect0_from_imu = rect0_from_cam0 * cam0_from_velo * velo_from_imu;
  const Oxts o0 = ReadOxts(drive / "oxts" / "data" / (FrameName(frames[0]) + ".txt"));
  const LocalEnu enu(o0.position);
  // Every OXTS record of the drive (not only the frames in range): the sensors are interpolated between them.
  const std::vector<double> oxts_times = ReadTimestamps(drive / "oxts" / "timestamps.txt");
  std::vector<double> traj_t;
  std::vector<Rigid3d> traj_p;
  for (size_t i = 0; i < oxts_times.size(); ++i) {
    const fs::path f = drive / "oxts" / "data" / (FrameName(static_cast<int>(i)) + ".txt");
    if (!fs::exists(f)) continue;
    const Oxts ox = ReadOxts(f);
    // The devkit's convertOxtsToPose: R = Rz(yaw) Ry(pitch) Rx(roll); IMU x forward, y left, z up; ENU world.
    const Eigen::Matrix3d r = (Eigen::AngleAxisd(ox.yaw, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(ox.pitch, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(ox.roll, Eigen::Vector3d::UnitX())).toRotationMatrix();
    if (!traj_t.empty() && !(oxts_times[i] > traj_t.back())) {
      throw InputError((drive / "oxts" / "timestamps.txt").string() + ":" + std::to_string(i + 1), "timestamp",
                       FormatValue(oxts_times[i]), "expected increasing times");
    }
    traj_t.push_back(oxts_times[i]);
    traj_p.emplace_back(r, enu.EnuFromGeodetic(ox.position));
  }
  const Trajectory world_from_imu(traj_t, traj_p);
  // Camera poses at the image timestamps (OXTS runs up to ~5 ms off the camera: 6 cm at the drive's 12 m/s).
  const std::vector<double> image_times = ReadTimestamps(drive / "image_00" / "timestamps.txt");
  std::vector<NamedPose> poses;
  for (int f : frames) {
    if (static_cast<size_t>(f) >= image_times.size()) throw InputError((drive / "image_00" / "timestamps.txt").string(), "lines", std::to_string(image_times.size()), "no timestamp for frame " + std::to_string(f));
    poses.push_back({FrameName(f) + ".png", rect0_from_imu * world_from_imu.At(image_times[static_cast<size_t>(f)]).Inverse(), 0});
  }
  fs::create_directories(o.out);
  WritePosesFile((fs::path(o.out) / "poses.txt").string(), poses);
  WriteCamerasFile((fs::path(o.out) / "cameras.txt").string(), {{1, camera}});

  // Splits: map / query image lists.
  std::ostringstream map_list, query_list;
  for (int f : frames) {
    const bool query = o.split == "every5" ? (f % 5 == 0) : (f % 2 == 1);
    (query ? query_list : map_list) << FrameName(f) << ".png\n";
  }
  WriteFileAtomically((fs::path(o.out) / "map_images.txt").string(), map_list.str());
  WriteFileAtomically((fs::path(o.out) / "query_images.txt").string(), query_list.str());

  // Velodyne scans registered in the ENU frame, each point at its own time: the HDL-64E turns clockwise (seen from
  // above) once per scan and faces forward at the scan's timestamp, so a point at azimuth a was measured at
  // t_forward - a / (2 pi) * (t_end - t_start). Without this, points would be off by up to half a scan of motion.
  const std::vector<double> velo_fwd = ReadTimestamps(drive / "velodyne_points" / "timestamps.txt");
  const std::vector<double> velo_start = ReadTimestamps(drive / "velodyne_points" / "timestamps_start.txt");
  const std::vector<double> velo_end = ReadTimestamps(drive / "velodyne_points" / "timestamps_end.txt");
  LasPoints cloud;
  size_t scans = 0;
  std::ostringstream stations;  // the velodyne at each scan's forward time (the range image centre)
  stations << std::setprecision(12) << "id,x,y,z\n";
  ProgressReporter progress("velodyne scans", frames.size(), ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "scans", ""});
  const Rigid3d imu_from_velo = velo_from_imu.Inverse();
  constexpr double kPi = 3.14159265358979323846;
  for (int f : frames) {
    progress.Add();
    const fs::path bin = drive / "velodyne_points" / "data" / (FrameName(f) + ".bin");
    if (!fs::exists(bin)) continue;
    const size_t fi = static_cast<size_t>(f);
    if (fi >= velo_fwd.size() || fi >= velo_start.size() || fi >= velo_end.size()) {
      throw InputError((drive / "velodyne_points").string(), "timestamps", "too few", "no timestamp for scan " + std::to_string(f));
    }
    const double period = velo_end[fi] - velo_start[fi];
    if (!(period > 0.05 && period < 0.2)) throw InputError(bin.string(), "scan period", FormatValue(period) + " s", "expected about 0.1 s");
    std::ifstream in(bin, std::ios::binary);
    const auto bytes = fs::file_size(bin);
    if (bytes % 16 != 0) throw InputError(bin.string(), "size", std::to_string(bytes) + " bytes", "expected a multiple of 16 (x y z reflectance float32)");
    std::vector<float> v(bytes / 4);
    in.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(bytes));
    if (!in) throw InputError(bin.string(), "data", "truncated", "could not read " + std::to_string(bytes) + " bytes");
    const Eigen::Vector3d velo_centre = (world_from_imu.At(velo_fwd[fi]) * imu_from_velo).translation;
    stations << f << "," << velo_centre.x() << "," << velo_centre.y() << "," << velo_centre.z() << "\n";
    for (size_t i = 0; i + 3 < v.size(); i += 4) {
      const Eigen::Vector3d pv(v[i], v[i + 1], v[i + 2]);
      const double range = pv.norm();
      if (!std::isfinite(range) || range < o.min_range_m || range > o.max_range_m) continue;
      const double t = velo_fwd[fi] + o.velodyne_time_offset_s - std::atan2(pv.y(), pv.x()) / (2 * kPi) * period;
      cloud.xyz.push_back(world_from_imu.At(t) * (imu_from_velo * pv));
      cloud.intensity.push_back(static_cast<std::uint16_t>(std::clamp(v[i + 3], 0.f, 1.f) * 65535.f));
      cloud.point_source_id.push_back(static_cast<std::uint16_t>(f));
    }
    ++scans;
  }
  progress.Finish();
  if (scans == 0) throw InputError((drive / "velodyne_points").string(), "scans", "0", "no velodyne scan among the frames");
  WriteLas((fs::path(o.out) / "velodyne.las").string(), cloud);
  WriteFileAtomically((fs::path(o.out) / "stations.csv").string(), stations.str());
  std::ostringstream crs;
  crs << std::setprecision(12) << "ENU:" << o0.position.lat_deg << "," << o0.position.lon_deg << "," << o0.position.h_m << "\n";
  WriteFileAtomically((fs::path(o.out) / "crs.txt").string(), crs.str());
  std::cout << "KITTI " << drive.filename().string() << ": " << frames.size() << " frames, " << scans << " velodyne scans ("
            << cloud.size() << " points) in ENU at frame " << frames[0] << " (" << crs.str().substr(0, crs.str().size() - 1)
            << "); wrote poses.txt, cameras.txt, velodyne.las (point source id = frame), stations.csv, map_images.txt, query_images.txt, crs.txt to " << o.out << "\n";
  return cli::kExitOk;
}

}  // namespace

void AddKittiCommand(CLI::App& app) {
  auto o = std::make_shared<KittiOptions>();
  CLI::App* c = app.add_subcommand("kitti", "Convert a KITTI raw drive (camera 0, OXTS, velodyne) into poses, camera, cloud and split lists");
  c->add_option("--root", o->root, "KITTI date directory (holding calib_*.txt and the *_sync drive) or the drive directory")->required()->check(CLI::ExistingDirectory);
  c->add_option("--out", o->out, "Output directory")->required();
  c->add_option("--split", o->split, "every5: queries = frames 0, 5, 10, ...; odd: queries = odd frames (map = the others)")
      ->check(CLI::IsMember({"every5", "odd"}))->capture_default_str();
  c->add_option("--first", o->first, "First frame")->capture_default_str();
  c->add_option("--last", o->last, "Last frame (-1 = the last with an image)")->capture_default_str();
  c->add_option("--min-range", o->min_range_m, "Velodyne points nearer than this are dropped (the car), metres")->capture_default_str();
  c->add_option("--max-range", o->max_range_m, "Velodyne points farther than this are dropped, metres")->capture_default_str();
  c->add_option("--velodyne-time-offset", o->velodyne_time_offset_s, "Added to the velodyne timestamps, seconds")->capture_default_str();
  cli::SetRun(c, [o] { return RunKitti(*o); });
}

}  // namespace geoloc::tools
