#pragma once
// The georeference of a map: which CRS its coordinates go to, by which similarity, and the local ENU frame used
// for heading/pitch/roll. Map frame: right-handed, metres, z up (see docs/frames.md).
#include <memory>
#include <optional>
#include <string>

#include "formats/geodesy/crs.h"
#include "formats/geometry/angles.h"
#include "formats/geometry/rigid3.h"

namespace geoloc {

// Where a camera stands on Earth and how it is turned, derived from its cam_from_map pose.
struct CameraGeoPose {
  Geodetic position;              // WGS84 lat/lon/ellipsoidal height of the camera centre
  Eigen::Vector3d position_in_crs;  // E, N, h in the map's CRS (or X, Y, Z for ECEF)
  HeadingPitchRoll hpr;           // relative to true north, local ENU at the camera
  std::optional<OmegaPhiKappa> opk;  // relative to the CRS axes (grid north); projected and ENU CRSs only
  double meridian_convergence_deg = 0;  // angle of grid north clockwise from true north at the camera (projected)
};

class Georeference {
 public:
  // Not georeferenced: the local map frame only.
  Georeference() = default;
  // `crs` must be Cartesian (projected, UTM, ECEF or ENU): the similarity maps map metres to CRS metres.
  // `enu_origin` is the origin of the map's ENU frame; when omitted, the geodetic position of the map origin.
  Georeference(const Crs& crs, const Sim3d& crs_from_map, std::optional<Geodetic> enu_origin = std::nullopt);

  bool IsGeoreferenced() const { return crs_.IsGeoreferenced(); }
  const Crs& crs() const { return crs_; }
  const Sim3d& crs_from_map() const { return crs_from_map_; }
  const Geodetic& enu_origin() const { return enu_origin_; }

  Eigen::Vector3d CrsFromMap(const Eigen::Vector3d& p_in_map) const { return crs_from_map_ * p_in_map; }
  Eigen::Vector3d MapFromCrs(const Eigen::Vector3d& p_in_crs) const { return crs_from_map_.Inverse() * p_in_crs; }
  Geodetic GeodeticFromMap(const Eigen::Vector3d& p_in_map) const;
  Eigen::Vector3d MapFromGeodetic(const Geodetic& g) const;
  // East-north-up coordinates (metres) in the ENU frame at enu_origin.
  Eigen::Vector3d EnuFromMap(const Eigen::Vector3d& p_in_map) const;

  // Rotation from CRS axes to the local ENU axes at `p_in_map` (true north). Computed from the CRS's own
  // projection by differentiating it at the point, so it holds the meridian convergence of any projected CRS.
  Eigen::Matrix3d EnuFromCrsRotationAt(const Eigen::Vector3d& p_in_map) const;

  CameraGeoPose GeoPoseFromCamFromMap(const Rigid3d& cam_from_map) const;

 private:
  void RequireGeoreferenced(const char* what) const;

  Crs crs_;
  Sim3d crs_from_map_;
  Geodetic enu_origin_;
  std::shared_ptr<CrsTransformer> to_geodetic_;    // crs -> WGS84 geodetic
  std::shared_ptr<CrsTransformer> from_geodetic_;  // WGS84 geodetic -> crs
  std::shared_ptr<LocalEnu> enu_;
};

}  // namespace geoloc
