#pragma once
// WGS84 geodesy through GeographicLib: geodetic <-> ECEF <-> local ENU <-> UTM/UPS.
// Angles in degrees, lengths in metres, latitude before longitude (GeographicLib's order), heights above the WGS84
// ellipsoid. GeographicLib and PROJ are included only by this folder's .cc files.
#include <Eigen/Core>
#include <memory>
#include <string>

namespace geoloc {

// A WGS84 geodetic position.
struct Geodetic {
  double lat_deg = 0;  // [-90, 90], positive north
  double lon_deg = 0;  // [-180, 180), positive east
  double h_m = 0;      // height above the WGS84 ellipsoid, metres
};

// Throws InputError naming `source` when the position is not a plausible geodetic position: NaN/inf, latitude
// outside [-90, 90] (with a hint when latitude and longitude look swapped), longitude outside [-540, 540], or
// values of projected metres (|value| > 1000) passed as degrees.
void CheckGeodetic(const Geodetic& g, const std::string& source);

Eigen::Vector3d EcefFromGeodetic(const Geodetic& g);
Geodetic GeodeticFromEcef(const Eigen::Vector3d& ecef_m);

// A local east-north-up tangent frame at `origin` (GeographicLib::LocalCartesian).
class LocalEnu {
 public:
  explicit LocalEnu(const Geodetic& origin);
  ~LocalEnu();
  LocalEnu(const LocalEnu& other);
  LocalEnu& operator=(const LocalEnu& other);

  const Geodetic& origin() const { return origin_; }
  Eigen::Vector3d EnuFromGeodetic(const Geodetic& g) const;
  Geodetic GeodeticFromEnu(const Eigen::Vector3d& enu_m) const;
  // Rotation whose columns are the east, north, up axes in ECEF.
  Eigen::Matrix3d EcefFromEnuRotation() const;

 private:
  struct Impl;
  Geodetic origin_;
  std::unique_ptr<Impl> impl_;
};

// A UTM (zone 1-60) or UPS (zone 0) coordinate.
struct UtmCoordinate {
  int zone = 0;           // 1..60 for UTM, 0 for UPS
  bool north = true;      // hemisphere
  double easting_m = 0;   // with the false easting of 500 km (UTM) or 2000 km (UPS)
  double northing_m = 0;  // with the false northing of 10000 km in the southern hemisphere (UTM)
  double h_m = 0;         // passed through unchanged
  double convergence_deg = 0;  // meridian convergence: bearing of grid north clockwise from true north
  double scale = 1;            // point scale factor
};

inline constexpr int kUtmStandardZone = -1;  // let the standard rules (with Norway/Svalbard exceptions) choose

// The standard UTM zone of a position (1-60, with the Norway and Svalbard exceptions), or 0 (UPS) beyond
// 84 deg N / 80 deg S.
int StandardUtmZone(double lat_deg, double lon_deg);

// Forward projection. zone = kUtmStandardZone picks the standard zone; zone 0 forces UPS; 1-60 force a UTM zone
// (throws InputError if the point is too far from that zone for the projection to be meaningful: more than 9 deg
// of longitude from the central meridian, or UTM beyond 84 N / 80 S by more than 0.5 deg).
// `force_north` = 1 / 0 forces the hemisphere of the northing (-1: the point's own hemisphere).
UtmCoordinate UtmFromGeodetic(const Geodetic& g, int zone = kUtmStandardZone, int force_north = -1);
Geodetic GeodeticFromUtm(const UtmCoordinate& utm);

// "32N", "33S", "UPS-N", "UPS-S".
std::string UtmZoneName(int zone, bool north);
// EPSG code of a WGS84 UTM/UPS zone: 326zz / 327zz, 32661 (UPS north), 32761 (UPS south).
int EpsgForUtmZone(int zone, bool north);

}  // namespace geoloc
