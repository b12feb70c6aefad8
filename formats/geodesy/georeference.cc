#include "formats/geodesy/georeference.h"

#include "formats/core/error.h"

namespace geoloc {

Georeference::Georeference(const Crs& crs, const Sim3d& crs_from_map, std::optional<Geodetic> enu_origin)
    : crs_(crs), crs_from_map_(crs_from_map) {
  if (!crs_.IsGeoreferenced()) {
    throw InputError("georeference", "CRS", crs_.ToString(), "a georeference needs a real CRS");
  }
  if (crs_.IsGeographic()) {
    throw InputError("georeference", "CRS", crs_.ToString(),
                     "the map's CRS must be Cartesian (projected, UTM, ECEF or ENU): a similarity cannot map metres "
                     "to degrees; use the UTM zone of the area instead");
  }
  if (!(crs_from_map_.scale > 0) || !std::isfinite(crs_from_map_.scale) || !crs_from_map_.translation.allFinite()) {
    throw InputError("georeference", "crs_from_map", "scale " + FormatValue(crs_from_map_.scale),
                     "expected a finite similarity with positive scale");
  }
  // The map spans a small area: the area-of-use check is done once per transformation set-up by the users of the
  // georeference (e.g. the GCP fit), not per point here.
  CrsTransformOptions options;
  options.check_area_of_use = false;
  to_geodetic_ = std::make_shared<CrsTransformer>(crs_, Crs::Geodetic(), options);
  from_geodetic_ = std::make_shared<CrsTransformer>(Crs::Geodetic(), crs_, options);
  if (enu_origin) {
    CheckGeodetic(*enu_origin, "georeference ENU origin");
    enu_origin_ = *enu_origin;
  } else {
    const Eigen::Vector3d g = to_geodetic_->Transform(crs_from_map_ * Eigen::Vector3d::Zero());
    enu_origin_ = Geodetic{g.x(), g.y(), g.z()};
  }
  enu_ = std::make_shared<LocalEnu>(enu_origin_);
}

void Georeference::RequireGeoreferenced(const char* what) const {
  if (!IsGeoreferenced()) {
    throw InputError("georeference", "CRS", "LOCAL",
                     std::string(what) + " needs a georeferenced map; run `geoloc-map georef` first");
  }
}

Geodetic Georeference::GeodeticFromMap(const Eigen::Vector3d& p_in_map) const {
  RequireGeoreferenced("a geodetic position");
  const Eigen::Vector3d g = to_geodetic_->Transform(CrsFromMap(p_in_map));
  return Geodetic{g.x(), g.y(), g.z()};
}

Eigen::Vector3d Georeference::MapFromGeodetic(const Geodetic& g) const {
  RequireGeoreferenced("a map position from a geodetic one");
  return MapFromCrs(from_geodetic_->Transform(Eigen::Vector3d(g.lat_deg, g.lon_deg, g.h_m)));
}

Eigen::Vector3d Georeference::EnuFromMap(const Eigen::Vector3d& p_in_map) const {
  return enu_->EnuFromGeodetic(GeodeticFromMap(p_in_map));
}

Eigen::Matrix3d Georeference::EnuFromCrsRotationAt(const Eigen::Vector3d& p_in_map) const {
  RequireGeoreferenced("a heading");
  // Central differences of the CRS -> local ENU (at the point) map along the CRS axes; the polar factor of this
  // Jacobian is the rotation (the scale factor of the projection drops out).
  const Eigen::Vector3d p_crs = CrsFromMap(p_in_map);
  const Eigen::Vector3d g0 = to_geodetic_->Transform(p_crs);
  const LocalEnu local(Geodetic{g0.x(), g0.y(), g0.z()});
  const double step = crs_.kind() == Crs::Kind::kEcef ? 10.0 : 1.0;  // metres
  Eigen::Matrix3d jacobian;
  for (int axis = 0; axis < 3; ++axis) {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d[axis] = step;
    const Eigen::Vector3d gp = to_geodetic_->Transform(p_crs + d);
    const Eigen::Vector3d gm = to_geodetic_->Transform(p_crs - d);
    jacobian.col(axis) = (local.EnuFromGeodetic(Geodetic{gp.x(), gp.y(), gp.z()}) -
                          local.EnuFromGeodetic(Geodetic{gm.x(), gm.y(), gm.z()})) /
                         (2 * step);
  }
  return NearestRotation(jacobian);
}

CameraGeoPose Georeference::GeoPoseFromCamFromMap(const Rigid3d& cam_from_map) const {
  RequireGeoreferenced("a camera geo-pose");
  CameraGeoPose out;
  const Eigen::Vector3d centre_in_map = cam_from_map.InverseTranslation();
  out.position = GeodeticFromMap(centre_in_map);
  out.position_in_crs = CrsFromMap(centre_in_map);
  const Eigen::Matrix3d map_from_cam = cam_from_map.rotation.conjugate().toRotationMatrix();
  const Eigen::Matrix3d crs_from_cam = crs_from_map_.rotation.toRotationMatrix() * map_from_cam;
  const Eigen::Matrix3d enu_from_crs = EnuFromCrsRotationAt(centre_in_map);
  out.hpr = HeadingPitchRollFromRotation(enu_from_crs * crs_from_cam);
  if (crs_.IsProjected() || crs_.kind() == Crs::Kind::kEnu) {
    out.opk = OmegaPhiKappaFromRotation(crs_from_cam);
    // Grid north (CRS y axis) expressed in ENU: its bearing from true north.
    const Eigen::Vector3d grid_north = enu_from_crs.col(1);
    out.meridian_convergence_deg = RadToDeg(std::atan2(grid_north.x(), grid_north.y()));
  }
  return out;
}

}  // namespace geoloc
