#pragma once
// Map layers from raw laser scans (seed 000, section 4.1): voxel downsampling, normals, the vertical direction,
// region growing (angle tau), vertical RANSAC planes per cluster with least-squares refits, merging of coplanar
// neighbours, the outer side of every wall (the side with open ground in front of it), alpha-shape outlines (CGAL),
// height levels from the histogram of cluster heights (eq. 5), line segments per level and their corners. PCL and CGAL are used only inside this library's .cc files.
#include <cstdint>
#include <string>
#include <vector>

#include "formats/map_package/map_package.h"
#include "formats/pointcloud/point_cloud.h"
#include "mapping/scan_mapping/vertical.h"

namespace geoloc {

struct ScanMapperOptions {
  std::string plane_detector = "region-growing";  // or "cgal-efficient-ransac" (Schnabel et al. 2007, the peer)
  bool estimate_vertical = true;       // false: the input z axis is the vertical (georeferenced scans in a
                                       // projected CRS); the estimates are still computed and reported
  bool check_axis_order = true;        // refuse a scan whose ground faces another axis than z (a wrong axis order)
  double voxel_m = 0.08;               // voxel size of the downsampling, metres
  int outlier_neighbours = 0;          // statistical outlier removal on the downsampled points: k (0: off; a ground
                                       // scan's density falls with range, so the global statistic drops sparse far
                                       // walls: with k = 8 the synthetic campus lost 6 of 60 walls) ...
  double outlier_std_ratio = 3.0;      // ... and the limit, standard deviations above the mean neighbour distance
  std::string normal_method = "hough";  // or "pca"; "hough": Boulch & Marlet 2012 (randomized Hough over neighbour
                                       // triplets, then a refit on the voted plane's neighbours; sharp at corners)
  int normal_neighbours = 16;          // k of the normals
  int hough_neighbours = 30;           // k of the Hough vote (normal_method "hough")
  double region_angle_deg = 5.0;       // tau: neighbours join a region when their normals differ by less
  double region_curvature = 0.05;      // seeds grow further only below this surface variation
  int region_neighbours = 16;          // neighbours examined by region growing
  int min_cluster_points = 100;        // smaller regions are dropped (after downsampling)
  double wall_normal_tolerance_deg = 10;  // a normal within this of horizontal is a wall normal
  double ransac_threshold_m = 0.04;    // point-to-plane inlier distance
  int ransac_iterations = 300;         // samples per plane
  int min_plane_points = 100;          // smaller planes are dropped
  double merge_angle_deg = 2.0;        // coplanar neighbours are merged below this angle ...
  double merge_offset_m = 0.08;        // ... and this offset difference ...
  double merge_gap_m = 1.0;            // ... when their footprints overlap or leave less than this gap
  double alpha_m = 0;                  // alpha-shape radius, metres; 0: 4 x voxel_m
  double min_outline_area_m2 = 1.0;    // a plane's outline is every part of its alpha shape at least this large
  int num_levels = 6;                  // n_s: at most this many top bins of the height histogram ...
  double min_level_weight = 0.03;      // ... each holding at least this share of the wall points
  double level_bin_m = 0.5;            // bin width of the height histogram
  double level_tolerance_m = 0.3;      // a wall reaches a level if its top is within this of it or above
  double corner_max_gap_m = 1.5;       // segment ends may stop this short of their intersection
  std::uint64_t seed = 0;              // RANSAC and Hough sampling
  int threads = 0;                     // neighbours and normals; <= 0: all cores (results do not depend on it)
  bool Check() const;                  // throws InputError naming the bad field
};

struct ScanMapperSummary {
  size_t input_points = 0, downsampled_points = 0, outliers_removed = 0, clusters = 0, vertical_clusters = 0;
  size_t planes_before_merge = 0, planes = 0;
  size_t walls_outward = 0;  // planes whose outer side the points near their foot tell (VerticalPlane::outward)
  VerticalEstimate vertical_pca, vertical_normals;
  Eigen::Matrix3d map_from_scan_rotation = Eigen::Matrix3d::Identity();  // the vertical correction
  std::vector<std::string> warnings;
  double seconds_detection = 0;  // regions + vertical planes (region-growing), or CGAL's Efficient RANSAC
  double seconds_downsample = 0, seconds_normals = 0, seconds_regions = 0, seconds_planes = 0, seconds_outlines = 0,
         seconds_levels = 0, seconds_total = 0;
  std::string BriefReport() const;
};

// Builds the planes, outlines, levels, segments and corners of `map` from a point cloud whose coordinates are small
// (a local frame: callers shift real CRS coordinates first). The map frame is the cloud's frame turned so that the
// estimated vertical is +z. Throws InputError for an empty cloud or one without vertical structure.
ScanMapperSummary BuildScanMap(const PointCloud& cloud, const ScanMapperOptions& options, MapPackage* map);

}  // namespace geoloc
