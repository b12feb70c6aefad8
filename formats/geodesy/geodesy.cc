#include "formats/geodesy/geodesy.h"

#include <GeographicLib/Geocentric.hpp>
#include <GeographicLib/LocalCartesian.hpp>
#include <GeographicLib/UTMUPS.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "formats/core/error.h"

namespace geoloc {

void CheckGeodetic(const Geodetic& g, const std::string& source) {
  const std::string value = FormatValue(g.lat_deg) + ", " + FormatValue(g.lon_deg) + ", " + FormatValue(g.h_m);
  if (!std::isfinite(g.lat_deg) || !std::isfinite(g.lon_deg) || !std::isfinite(g.h_m)) {
    throw InputError(source, "lat, lon, h", value, "expected finite numbers (degrees, degrees, metres)");
  }
  if (std::abs(g.lat_deg) > 1000.0 || std::abs(g.lon_deg) > 1000.0) {
    throw InputError(source, "lat, lon", value,
                     "expected degrees, but these look like projected metres (UTM, RD, ECEF?): give the source CRS "
                     "of these coordinates instead of geodetic");
  }
  if (std::abs(g.lat_deg) > 90.0) {
    if (std::abs(g.lon_deg) <= 90.0) {
      throw InputError(source, "lat", FormatValue(g.lat_deg),
                       "latitude must be in [-90, 90] degrees; latitude and longitude look swapped (geoloc reads "
                       "latitude first, then longitude)");
    }
    throw InputError(source, "lat", FormatValue(g.lat_deg), "latitude must be in [-90, 90] degrees");
  }
  if (std::abs(g.lon_deg) > 540.0) {
    throw InputError(source, "lon", FormatValue(g.lon_deg), "longitude must be in [-180, 180] degrees");
  }
}

Eigen::Vector3d EcefFromGeodetic(const Geodetic& g) {
  Eigen::Vector3d x;
  GeographicLib::Geocentric::WGS84().Forward(g.lat_deg, g.lon_deg, g.h_m, x.x(), x.y(), x.z());
  return x;
}

Geodetic GeodeticFromEcef(const Eigen::Vector3d& ecef_m) {
  Geodetic g;
  GeographicLib::Geocentric::WGS84().Reverse(ecef_m.x(), ecef_m.y(), ecef_m.z(), g.lat_deg, g.lon_deg, g.h_m);
  return g;
}

struct LocalEnu::Impl {
  GeographicLib::LocalCartesian lc;
};

LocalEnu::LocalEnu(const Geodetic& origin)
    : origin_(origin),
      impl_(new Impl{GeographicLib::LocalCartesian(origin.lat_deg, origin.lon_deg, origin.h_m,
                                                   GeographicLib::Geocentric::WGS84())}) {
  CheckGeodetic(origin, "ENU origin");
}
LocalEnu::~LocalEnu() = default;
LocalEnu::LocalEnu(const LocalEnu& other) : origin_(other.origin_), impl_(new Impl(*other.impl_)) {}
LocalEnu& LocalEnu::operator=(const LocalEnu& other) {
  origin_ = other.origin_;
  impl_.reset(new Impl(*other.impl_));
  return *this;
}

Eigen::Vector3d LocalEnu::EnuFromGeodetic(const Geodetic& g) const {
  Eigen::Vector3d enu;
  impl_->lc.Forward(g.lat_deg, g.lon_deg, g.h_m, enu.x(), enu.y(), enu.z());
  return enu;
}

Geodetic LocalEnu::GeodeticFromEnu(const Eigen::Vector3d& enu_m) const {
  Geodetic g;
  impl_->lc.Reverse(enu_m.x(), enu_m.y(), enu_m.z(), g.lat_deg, g.lon_deg, g.h_m);
  return g;
}

Eigen::Matrix3d LocalEnu::EcefFromEnuRotation() const {
  // Geocentric::Forward's M maps ENU vectors at the point to ECEF vectors (row-major 3x3).
  double x, y, z;
  std::vector<double> m(9);
  GeographicLib::Geocentric::WGS84().Forward(origin_.lat_deg, origin_.lon_deg, origin_.h_m, x, y, z, m);
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = m[static_cast<size_t>(3 * i + j)];
  return r;
}

int StandardUtmZone(double lat_deg, double lon_deg) {
  CheckGeodetic(Geodetic{lat_deg, lon_deg, 0}, "UTM zone");
  return GeographicLib::UTMUPS::StandardZone(lat_deg, lon_deg);
}

UtmCoordinate UtmFromGeodetic(const Geodetic& g, int zone, int force_north) {
  CheckGeodetic(g, "UTM projection");
  if (zone != kUtmStandardZone && (zone < 0 || zone > 60)) {
    throw InputError("UTM projection", "zone", std::to_string(zone), "expected 1-60 (UTM) or 0 (UPS)");
  }
  if (zone >= 1) {
    const double central = 6.0 * zone - 183.0;
    double dlon = std::fmod(g.lon_deg - central, 360.0);
    if (dlon > 180) dlon -= 360;
    if (dlon < -180) dlon += 360;
    if (std::abs(dlon) > 9.0) {
      throw InputError("UTM projection", "lon", FormatValue(g.lon_deg),
                       "point is " + FormatValue(std::abs(dlon)) + " deg of longitude from the central meridian of "
                       "UTM zone " + std::to_string(zone) + " (" + FormatValue(central) +
                       " deg); it is far outside that zone (wrong zone?)");
    }
    if (g.lat_deg > 84.5 || g.lat_deg < -80.5) {
      throw InputError("UTM projection", "lat", FormatValue(g.lat_deg),
                       "UTM covers 80 S to 84 N; use UPS (zone 0) near the poles");
    }
  }
  UtmCoordinate out;
  try {
    GeographicLib::UTMUPS::Forward(g.lat_deg, g.lon_deg, out.zone, out.north, out.easting_m, out.northing_m,
                                   out.convergence_deg, out.scale, zone == kUtmStandardZone
                                                                       ? GeographicLib::UTMUPS::STANDARD
                                                                       : zone);
    if (force_north >= 0 && (force_north == 1) != out.north) {
      int zone_out;
      GeographicLib::UTMUPS::Transfer(out.zone, out.north, out.easting_m, out.northing_m, out.zone,
                                      force_north == 1, out.easting_m, out.northing_m, zone_out);
      out.north = force_north == 1;
    }
  } catch (const GeographicLib::GeographicErr& e) {
    throw InputError("UTM projection", "lat, lon",
                     FormatValue(g.lat_deg) + ", " + FormatValue(g.lon_deg), std::string("GeographicLib: ") + e.what());
  }
  out.h_m = g.h_m;
  return out;
}

Geodetic GeodeticFromUtm(const UtmCoordinate& utm) {
  const std::string value = FormatValue(utm.easting_m) + ", " + FormatValue(utm.northing_m);
  if (!std::isfinite(utm.easting_m) || !std::isfinite(utm.northing_m) || !std::isfinite(utm.h_m)) {
    throw InputError("UTM coordinate", "easting, northing, h", value, "expected finite metres");
  }
  if (std::abs(utm.easting_m) <= 360.0 && std::abs(utm.northing_m) <= 360.0) {
    throw InputError("UTM coordinate", "easting, northing", value,
                     "expected metres (easting about 166000-834000), but these look like degrees: give the source "
                     "CRS as geodetic (EPSG:4326) instead");
  }
  Geodetic g;
  double gamma, k;
  try {
    GeographicLib::UTMUPS::Reverse(utm.zone, utm.north, utm.easting_m, utm.northing_m, g.lat_deg, g.lon_deg, gamma,
                                   k, /*mgrslimits=*/false);
  } catch (const GeographicLib::GeographicErr& e) {
    throw InputError("UTM coordinate (" + UtmZoneName(utm.zone, utm.north) + ")", "easting, northing", value,
                     std::string("GeographicLib: ") + e.what());
  }
  g.h_m = utm.h_m;
  return g;
}

std::string UtmZoneName(int zone, bool north) {
  if (zone == 0) return north ? "UPS-N" : "UPS-S";
  return std::to_string(zone) + (north ? "N" : "S");
}

int EpsgForUtmZone(int zone, bool north) {
  if (zone == 0) return north ? 32661 : 32761;
  return (north ? 32600 : 32700) + zone;
}

}  // namespace geoloc
