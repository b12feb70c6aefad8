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
#include <unordered_map>
#include <Eigen/Eigenvalues>

#include "formats/camera/pose_files.h"
#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/progress.h"
#include "formats/geodesy/geodesy.h"
#include "formats/geometry/angles.h"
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
  Eigen::Vector3d velocity_enu = Eigen::Vector3d::Zero();  // (ve, vn, vu), m/s
};

Oxts ReadOxts(const fs::path& path) {
  std::ifstream in(path);
  std::vector<double> v;
  for (double x; in >> x;) v.push_back(x);
  if (v.size() < 11) throw InputError(path.string(), "fields", std::to_string(v.size()), "expected the 30 OXTS values");
  Oxts o;
  o.position = {v[0], v[1], v[2]};
  CheckGeodetic(o.position, path.string());
  o.roll = v[3];
  o.pitch = v[4];
  o.yaw = v[5];
  o.velocity_enu = Eigen::Vector3d(v[7], v[6], v[10]);
  for (int i : {6, 7, 10}) {
    if (!std::isfinite(v[static_cast<size_t>(i)])) throw InputError(path.string(), "field " + std::to_string(i + 1), FormatValue(v[static_cast<size_t>(i)]), "expected a finite velocity");
  }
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
  bool deskew = true;                 // place each velodyne point at its own time (false: the whole scan at its forward time)
  // Positions: "gps" takes the OXTS positions as they are; "velocity" integrates the INS velocity (vn, ve, vu) for
  // the short-term motion and follows the GPS positions only at time scales beyond gps_smoothing_s (see RunKitti).
  std::string position_source = "velocity";
  double gps_smoothing_s = 10.0;      // 1-sigma of the Gaussian that low-passes GPS minus integrated velocity, seconds
  // Added to the OXTS yaw (a heading bias of the INS, or of the IMU-velodyne calibration), degrees; "auto": the
  // offset that makes overlapping velodyne scans agree best (EstimateHeadingOffset).
  std::string heading_offset = "auto";
};

struct VelodyneScan {
  int frame = 0;
  double forward_time = 0, period = 0.1;  // seconds
  std::vector<float> xyzr;                // x y z reflectance per point, velodyne frame
};

// Local planes of one scan in its own frame, on a voxel grid: the centroid and normal of the points of each voxel
// that are spread over a plane (not a line, not a blob).
class VoxelPlanes {
 public:
  VoxelPlanes(const std::vector<Eigen::Vector3d>& points, double voxel_m) : voxel_(voxel_m) {
    struct Acc {
      int n = 0;
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
    };
    std::unordered_map<std::int64_t, Acc> acc;
    for (const Eigen::Vector3d& p : points) {
      Acc& a = acc[Key(p)];
      ++a.n;
      a.sum += p;
      a.outer += p * p.transpose();
    }
    for (const auto& [key, a] : acc) {
      if (a.n < 8) continue;
      const Eigen::Vector3d c = a.sum / a.n;
      const Eigen::Matrix3d cov = a.outer / a.n - c * c.transpose();
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
      const Eigen::Vector3d l = eig.eigenvalues();
      if (l(1) < 0.03 * 0.03 || l(0) > 0.05 * l(1)) continue;  // a line or a blob
      const Eigen::Vector3d n = eig.eigenvectors().col(0);
      if (std::abs(n.z()) > 0.8) continue;                     // the road: no information on the heading
      planes_.emplace(key, Plane{c, n});
    }
  }
  // Distance from p to the plane of its voxel; negative when the voxel holds no plane.
  double Distance(const Eigen::Vector3d& p) const {
    const auto it = planes_.find(Key(p));
    return it == planes_.end() ? -1.0 : std::abs(it->second.normal.dot(p - it->second.centroid));
  }

 private:
  struct Plane {
    Eigen::Vector3d centroid, normal;
  };
  std::int64_t Key(const Eigen::Vector3d& p) const {
    const auto c = [&](double v) { return static_cast<std::int64_t>(std::floor(v / voxel_)) & 0x1FFFFF; };
    return (c(p.x()) << 42) | (c(p.y()) << 21) | c(p.z());
  }
  double voxel_;
  std::unordered_map<std::int64_t, Plane> planes_;
};

struct HeadingFit {
  double offset_deg = 0;
  double cost = 0, cost_at_zero = 0;  // mean truncated squared point-to-plane distance, m^2
  int pairs = 0;
};

std::string FrameName(int i) {
  std::ostringstream s;
  s << std::setw(10) << std::setfill('0') << i;
  return s.str();
}

// The heading offset (added to the OXTS yaw) under which overlapping velodyne scans agree best. A heading error
// e of the INS (or of the IMU-velodyne calibration's yaw) places two scans taken d metres apart with a relative
// offset of about e * d across the direction of travel, while each scan and its camera stay consistent: scans
// `gap` frames apart (about 6 m) are compared by the truncated point-to-plane distance of one scan's points to the
// other's local vertical planes, over a grid of offsets, then refined.
HeadingFit EstimateHeadingOffset(const std::vector<VelodyneScan>& scans, const Trajectory& world_from_imu, const Rigid3d& imu_from_velo,
                                 const KittiOptions& o) {
  constexpr double kVoxel = 0.3, kTruncation = 0.15, kMaxRange = 40;  // metres
  constexpr int kMinGap = 4, kMaxGap = 8;                               // frames between the two scans of a pair
  const auto points_of = [&](const VelodyneScan& s, int stride) {
    std::vector<Eigen::Vector3d> pts;
    for (size_t i = 0; i + 3 < s.xyzr.size(); i += 4 * static_cast<size_t>(stride)) {
      const Eigen::Vector3d p(s.xyzr[i], s.xyzr[i + 1], s.xyzr[i + 2]);
      const double r = p.norm();
      if (std::isfinite(r) && r >= o.min_range_m && r <= kMaxRange) pts.push_back(p);
    }
    return pts;
  };
  struct Pair {
    size_t ref = 0;
    std::vector<Eigen::Vector3d> query;  // the other scan's points, in its own velodyne frame
    Eigen::Matrix3d rotation;            // velo_ref_from_velo_query, rotation part (independent of the offset)
    Eigen::Matrix3d imu_rotation_ref;    // R_ref^T (world -> imu_ref)
    Eigen::Vector3d baseline_world;      // p_query - p_ref (IMU positions)
  };
  std::vector<std::unique_ptr<VoxelPlanes>> planes(scans.size());
  std::vector<Pair> pairs;
  for (size_t i = 0; i < scans.size(); ++i) {
    for (size_t j = i + 1; j < scans.size(); ++j) {
      const int gap = scans[j].frame - scans[i].frame;
      if (gap < kMinGap) continue;
      if (gap > kMaxGap) break;
      if (!planes[i]) planes[i] = std::make_unique<VoxelPlanes>(points_of(scans[i], 1), kVoxel);
      const Rigid3d wi = world_from_imu.At(scans[i].forward_time), wj = world_from_imu.At(scans[j].forward_time);
      Pair p;
      p.ref = i;
      p.query = points_of(scans[j], 8);
      p.imu_rotation_ref = wi.rotation.toRotationMatrix().transpose();
      p.rotation = p.imu_rotation_ref * wj.rotation.toRotationMatrix();
      p.baseline_world = wj.translation - wi.translation;
      pairs.push_back(std::move(p));
      break;  // one partner per scan: the first at least kMinGap frames later
    }
  }
  HeadingFit fit;
  fit.pairs = static_cast<int>(pairs.size());
  if (pairs.empty()) return fit;
  const Rigid3d velo_from_imu = imu_from_velo.Inverse();
  const auto cost = [&](double offset_deg) {
    const Eigen::Matrix3d rz_inv = Eigen::AngleAxisd(-offset_deg * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    double sum = 0;
    size_t n = 0;
    for (const Pair& p : pairs) {
      // imu_ref_from_imu_query under the offset: [R_ref^T R_q | R_ref^T Rz(-offset) (p_q - p_ref)].
      const Rigid3d imu_ref_from_imu_q(p.rotation, p.imu_rotation_ref * (rz_inv * p.baseline_world));
      const Rigid3d velo_ref_from_velo_q = velo_from_imu * imu_ref_from_imu_q * imu_from_velo;
      for (const Eigen::Vector3d& q : p.query) {
        const double d = planes[p.ref]->Distance(velo_ref_from_velo_q * q);
        sum += d < 0 ? kTruncation * kTruncation : std::min(d, kTruncation) * std::min(d, kTruncation);
        ++n;
      }
    }
    return sum / static_cast<double>(std::max<size_t>(1, n));
  };
  // Coarse grid over +-3 deg, then a finer one around the best.
  double best = 0, best_cost = cost(0);
  fit.cost_at_zero = best_cost;
  for (double step : {0.1, 0.01}) {
    const double centre = best;
    const double half = step == 0.1 ? 3.0 : 0.1;
    for (double e = centre - half; e <= centre + half + 1e-9; e += step) {
      const double c = cost(e);
      if (c < best_cost) {
        best_cost = c;
        best = e;
      }
    }
  }
  if (std::abs(best) > 2.95) GEOLOC_LOG(kWarning) << "the fitted heading offset " << best << " deg is at the edge of the search (+-3 deg): check the data";
  fit.offset_deg = best;
  fit.cost = best_cost;
  return fit;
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
  std::vector<Eigen::Vector3d> velocities;  // ENU, m/s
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
    velocities.push_back(ox.velocity_enu);
  }
  // The OXTS positions of this drive wander by decimetres over seconds (pos_accuracy 0.43-0.48 m, no RTK fix): the
  // direction of travel they give between frames 5 m apart is up to 2 deg off the one the images show (essential
  // matrices) and the velodyne scans agree with. The INS velocity is smooth; its integral, pulled towards the GPS
  // positions only at long time scales (Gaussian low-pass of their difference), keeps both the short-term motion
  // and the absolute position (docs/benchmarks.md, issue 6).
  if (o.position_source == "velocity" && traj_t.size() >= 2) {
    std::vector<Eigen::Vector3d> integrated(traj_t.size(), Eigen::Vector3d::Zero());
    for (size_t i = 1; i < traj_t.size(); ++i) integrated[i] = integrated[i - 1] + 0.5 * (traj_t[i] - traj_t[i - 1]) * (velocities[i - 1] + velocities[i]);
    std::vector<Eigen::Vector3d> offset(traj_t.size());
    for (size_t i = 0; i < traj_t.size(); ++i) offset[i] = traj_p[i].translation - integrated[i];
    const double inv2s2 = 1.0 / (2 * o.gps_smoothing_s * o.gps_smoothing_s);
    for (size_t i = 0; i < traj_t.size(); ++i) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double wsum = 0;
      for (size_t j = 0; j < traj_t.size(); ++j) {
        const double dt = traj_t[j] - traj_t[i];
        if (dt * dt * inv2s2 > 20) continue;
        const double w = std::exp(-dt * dt * inv2s2);
        sum += w * offset[j];
        wsum += w;
      }
      traj_p[i].translation = integrated[i] + sum / wsum;
    }
  }
  // The velodyne scans of the frames in range, read once.
  const std::vector<double> velo_fwd = ReadTimestamps(drive / "velodyne_points" / "timestamps.txt");
  const std::vector<double> velo_start = ReadTimestamps(drive / "velodyne_points" / "timestamps_start.txt");
  const std::vector<double> velo_end = ReadTimestamps(drive / "velodyne_points" / "timestamps_end.txt");
  std::vector<VelodyneScan> scans;
  for (int f : frames) {
    const fs::path bin = drive / "velodyne_points" / "data" / (FrameName(f) + ".bin");
    if (!fs::exists(bin)) continue;
    const size_t fi = static_cast<size_t>(f);
    if (fi >= velo_fwd.size() || fi >= velo_start.size() || fi >= velo_end.size()) {
      throw InputError((drive / "velodyne_points").string(), "timestamps", "too few", "no timestamp for scan " + std::to_string(f));
    }
    VelodyneScan scan;
    scan.frame = f;
    scan.forward_time = velo_fwd[fi];
    scan.period = velo_end[fi] - velo_start[fi];
    if (!(scan.period > 0.05 && scan.period < 0.2)) throw InputError(bin.string(), "scan period", FormatValue(scan.period) + " s", "expected about 0.1 s");
    std::ifstream in(bin, std::ios::binary);
    const auto bytes = fs::file_size(bin);
    if (bytes % 16 != 0) throw InputError(bin.string(), "size", std::to_string(bytes) + " bytes", "expected a multiple of 16 (x y z reflectance float32)");
    scan.xyzr.resize(bytes / 4);
    in.read(reinterpret_cast<char*>(scan.xyzr.data()), static_cast<std::streamsize>(bytes));
    if (!in) throw InputError(bin.string(), "data", "truncated", "could not read " + std::to_string(bytes) + " bytes");
    scans.push_back(std::move(scan));
  }
  if (scans.empty()) throw InputError((drive / "velodyne_points").string(), "scans", "0", "no velodyne scan among the frames");
  const Rigid3d imu_from_velo = velo_from_imu.Inverse();
  double heading_offset_deg = 0;
  if (o.heading_offset == "auto") {
    const HeadingFit fit = EstimateHeadingOffset(scans, Trajectory(traj_t, traj_p), imu_from_velo, o);
    heading_offset_deg = fit.offset_deg;
    if (fit.pairs == 0) {
      GEOLOC_LOG(kWarning) << "no velodyne scans 4-8 frames apart among the frames: heading offset not fitted, 0 deg (give --heading-offset)";
    } else {
      std::cout << "heading offset " << std::fixed << std::setprecision(2) << fit.offset_deg << " deg, fitted to " << fit.pairs
                << " pairs of overlapping velodyne scans (truncated point-to-plane cost " << std::setprecision(4) << fit.cost << " m^2 against "
                << fit.cost_at_zero << " at 0 deg)" << std::defaultfloat << "\n";
    }
  } else {
    try {
      size_t used = 0;
      heading_offset_deg = std::stod(o.heading_offset, &used);
      if (used != o.heading_offset.size() || !std::isfinite(heading_offset_deg)) throw std::invalid_argument(o.heading_offset);
    } catch (const std::exception&) {
      throw InputError("--heading-offset", "value", o.heading_offset, "expected degrees or auto");
    }
  }
  const Eigen::Matrix3d heading_fix = Eigen::AngleAxisd(heading_offset_deg * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  for (Rigid3d& pose : traj_p) pose.rotation = Eigen::Quaterniond(heading_fix * pose.rotation.toRotationMatrix()).normalized();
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
  LasPoints cloud;
  std::ostringstream stations;  // the velodyne at each scan's forward time (the range image centre)
  stations << std::setprecision(12) << "id,x,y,z\n";
  ProgressReporter progress("velodyne scans", scans.size(), ProgressReporter::Options{ProgressReporter::Mode::kAuto, 10., 0.1, "scans", ""});
  for (const VelodyneScan& scan : scans) {
    progress.Add();
    const std::vector<float>& v = scan.xyzr;
    const Eigen::Vector3d velo_centre = (world_from_imu.At(scan.forward_time) * imu_from_velo).translation;
    stations << scan.frame << "," << velo_centre.x() << "," << velo_centre.y() << "," << velo_centre.z() << "\n";
    for (size_t i = 0; i + 3 < v.size(); i += 4) {
      const Eigen::Vector3d pv(v[i], v[i + 1], v[i + 2]);
      const double range = pv.norm();
      if (!std::isfinite(range) || range < o.min_range_m || range > o.max_range_m) continue;
      const double t = scan.forward_time + o.velodyne_time_offset_s - (o.deskew ? std::atan2(pv.y(), pv.x()) / (2 * kPi) * scan.period : 0.0);
      cloud.xyz.push_back(world_from_imu.At(t) * (imu_from_velo * pv));
      cloud.intensity.push_back(static_cast<std::uint16_t>(std::clamp(v[i + 3], 0.f, 1.f) * 65535.f));
      cloud.point_source_id.push_back(static_cast<std::uint16_t>(scan.frame));
    }
  }
  progress.Finish();
  WriteLas((fs::path(o.out) / "velodyne.las").string(), cloud);
  WriteFileAtomically((fs::path(o.out) / "stations.csv").string(), stations.str());
  std::ostringstream crs;
  crs << std::setprecision(12) << "ENU:" << o0.position.lat_deg << "," << o0.position.lon_deg << "," << o0.position.h_m << "\n";
  WriteFileAtomically((fs::path(o.out) / "crs.txt").string(), crs.str());
  std::cout << "KITTI " << drive.filename().string() << ": " << frames.size() << " frames, " << scans.size() << " velodyne scans ("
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
  c->add_option("--positions", o->position_source,
                 "gps: the OXTS positions as they are (KITTI devkit); velocity: the integrated INS velocity, following the GPS beyond --gps-smoothing")
      ->check(CLI::IsMember({"gps", "velocity"}))->capture_default_str();
  c->add_option("--gps-smoothing", o->gps_smoothing_s, "With --positions velocity: time scale beyond which the positions follow the GPS, seconds")
      ->check(CLI::PositiveNumber)->capture_default_str();
  c->add_option("--heading-offset", o->heading_offset,
                 "Added to the OXTS yaw (a heading bias of the INS), degrees; auto: fitted so that velodyne scans about 6 m apart agree")
      ->capture_default_str();
  cli::AddFalseFlag(c, "--no-deskew", &o->deskew, "Place every point of a velodyne scan at the scan's forward time (default: each point at the time its azimuth was measured)");
  cli::SetRun(c, [o] { return RunKitti(*o); });
}

}  // namespace geoloc::tools
