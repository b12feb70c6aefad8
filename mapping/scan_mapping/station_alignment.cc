#include "mapping/scan_mapping/station_alignment.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/gicp.h>
#include <pcl/search/kdtree.h>

#include <cmath>
#include <unordered_set>

#include "formats/core/error.h"

namespace geoloc {
namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr Voxelized(const PointCloud& c, double voxel) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr out(new pcl::PointCloud<pcl::PointXYZ>);
  std::unordered_set<std::uint64_t> seen;
  for (const Eigen::Vector3d& p : c.xyz) {
    const auto ix = static_cast<std::int64_t>(std::floor(p.x() / voxel)), iy = static_cast<std::int64_t>(std::floor(p.y() / voxel)),
               iz = static_cast<std::int64_t>(std::floor(p.z() / voxel));
    const std::uint64_t key = (static_cast<std::uint64_t>(ix & 0x1FFFFF) << 42) | (static_cast<std::uint64_t>(iy & 0x1FFFFF) << 21) |
                              static_cast<std::uint64_t>(iz & 0x1FFFFF);
    if (seen.insert(key).second) out->push_back(pcl::PointXYZ(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())));
  }
  return out;
}

double Rms(const pcl::PointCloud<pcl::PointXYZ>& moving, pcl::search::KdTree<pcl::PointXYZ>& ref, double max_d) {
  double ss = 0;
  int n = 0;
  std::vector<int> idx(1);
  std::vector<float> d2(1);
  for (const pcl::PointXYZ& p : moving) {
    if (ref.nearestKSearch(p, 1, idx, d2) == 1 && d2[0] <= max_d * max_d) {
      ss += d2[0];
      ++n;
    }
  }
  return n ? std::sqrt(ss / n) : std::nan("");
}

}  // namespace

bool StationAlignmentOptions::Check() const {
  if (!(voxel_m > 0.005 && voxel_m < 5)) throw InputError("station alignment", "voxel_m", FormatValue(voxel_m), "expected 0.005-5 m");
  if (!(max_correspondence_m > 0)) throw InputError("station alignment", "max_correspondence_m", FormatValue(max_correspondence_m), "expected > 0 m");
  if (max_iterations < 1) throw InputError("station alignment", "max_iterations", std::to_string(max_iterations), "expected >= 1");
  return true;
}

std::vector<StationCorrection> AlignStations(std::vector<PointCloud>* stations, const StationAlignmentOptions& o) {
  o.Check();
  std::vector<StationCorrection> out;
  if (stations->size() < 2) return out;
  pcl::PointCloud<pcl::PointXYZ>::Ptr reference = Voxelized((*stations)[0], o.voxel_m);
  for (size_t s = 1; s < stations->size(); ++s) {
    StationCorrection c;
    c.station = s;
    pcl::PointCloud<pcl::PointXYZ>::Ptr moving = Voxelized((*stations)[s], o.voxel_m);
    if (moving->size() < 100 || reference->size() < 100) {
      c.reason = "too few points to align";
      out.push_back(c);
      continue;
    }
    pcl::search::KdTree<pcl::PointXYZ> tree;
    tree.setInputCloud(reference);
    c.rms_before_m = Rms(*moving, tree, o.max_correspondence_m);
    pcl::GeneralizedIterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> gicp;
    gicp.setInputSource(moving);
    gicp.setInputTarget(reference);
    gicp.setMaxCorrespondenceDistance(o.max_correspondence_m);
    gicp.setMaximumIterations(o.max_iterations);
    gicp.setTransformationEpsilon(1e-8);
    pcl::PointCloud<pcl::PointXYZ> aligned;
    gicp.align(aligned);
    c.converged = gicp.hasConverged();
    if (!c.converged) {
      c.reason = "GICP did not converge: the station is left as it was";
      out.push_back(c);
      continue;
    }
    const Eigen::Matrix4d t = gicp.getFinalTransformation().cast<double>();
    c.corrected_from_input = Rigid3d(Eigen::Matrix3d(t.topLeftCorner<3, 3>()), Eigen::Vector3d(t.topRightCorner<3, 1>()));
    c.translation_m = c.corrected_from_input.translation.norm();
    c.rotation_deg = RotationAngleBetween(Eigen::Quaterniond::Identity(), c.corrected_from_input.rotation) * 180.0 / M_PI;
    c.rms_after_m = Rms(aligned, tree, o.max_correspondence_m);
    if (!(c.rms_after_m <= c.rms_before_m + 1e-6)) {
      c.converged = false;
      c.reason = "GICP made the fit worse (" + FormatValue(c.rms_before_m) + " -> " + FormatValue(c.rms_after_m) + " m): the station is left as it was";
      c.corrected_from_input = Rigid3d();
      out.push_back(c);
      continue;
    }
    c.reason = "ok";
    for (Eigen::Vector3d& p : (*stations)[s].xyz) p = c.corrected_from_input * p;
    *reference += aligned;
    out.push_back(c);
  }
  return out;
}

}  // namespace geoloc
