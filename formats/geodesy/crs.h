#pragma once
// Coordinate reference systems and transformations between them.
//
// Coordinate triples are always in this order, whatever the CRS's authority axis order:
//   geodetic (WGS84, or any EPSG geographic CRS): latitude deg, longitude deg, ellipsoidal height m
//   ECEF: X, Y, Z metres;  UTM/UPS and any EPSG projected CRS: easting m, northing m, height m;
//   local ENU: east, north, up metres from its origin.
// WGS84 geodetic, ECEF, UTM/UPS and ENU go through GeographicLib. Any transformation that involves another EPSG
// CRS goes through PROJ directly from source to target (the same operation `cs2cs SRC DST` picks), so that
// datum shifts agree with PROJ. Heights of 2D CRSs pass through unchanged.
#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>

#include "formats/geodesy/geodesy.h"

namespace geoloc {

// Longitude/latitude bounding box in degrees (west may exceed east across the antimeridian).
struct AreaOfUse {
  double west_deg = -180, south_deg = -90, east_deg = 180, north_deg = 90;
  std::string name;
  // Tolerance beyond the bounds before a point counts as far outside, degrees; < 0: max(0.5, 10 % of the extent).
  // UTM zones use 3 deg: projecting into a neighbouring zone is common practice near zone borders.
  double margin_deg = -1;
};

class Crs {
 public:
  enum class Kind {
    kLocal,     // an unreferenced local frame: cannot be transformed
    kGeodetic,  // WGS84 latitude, longitude, ellipsoidal height (EPSG:4326 / EPSG:4979)
    kEcef,      // WGS84 earth-centred earth-fixed (EPSG:4978)
    kUtm,       // WGS84 UTM zone 1-60 or UPS (zone 0), one hemisphere (EPSG:326zz, 327zz, 32661, 32761)
    kEnu,       // local east-north-up tangent frame at an origin
    kEpsg,      // any other EPSG CRS, through PROJ
  };

  // The unreferenced local frame.
  Crs() = default;
  static Crs Geodetic();
  static Crs Ecef();
  static Crs Utm(int zone, bool north);  // throws InputError for zone outside 0..60
  static Crs Enu(const geoloc::Geodetic& origin);
  static Crs Epsg(int code);  // maps WGS84 codes onto the kinds above; asks PROJ for others (throws if unknown)

  // Parses "EPSG:28992", "WGS84" / "EPSG:4326" / "EPSG:4979" / "geodetic", "ECEF" / "EPSG:4978",
  // "UTM:32N" / "UTM:33S" / "UPS:N", "ENU:lat,lon,h", "LOCAL". Throws InputError naming `field` otherwise.
  static Crs Parse(const std::string& text, const std::string& field = "CRS");
  // The string Parse reads back, e.g. "EPSG:28992", "UTM:32N", "ENU:52.1,4.3,0".
  std::string ToString() const;
  // A human name: "WGS 84 / UTM zone 32N", "Amersfoort / RD New".
  std::string Name() const;

  Kind kind() const { return kind_; }
  // EPSG code of the CRS when it has one (0 for local, ENU).
  int epsg() const { return epsg_; }
  int utm_zone() const { return utm_zone_; }
  bool utm_north() const { return utm_north_; }
  const geoloc::Geodetic& enu_origin() const { return enu_origin_; }
  bool IsGeographic() const;  // coordinates are lat/lon degrees
  bool IsProjected() const;   // easting/northing metres (UTM, projected EPSG)
  bool IsGeoreferenced() const { return kind_ != Kind::kLocal; }
  // Area of use (lon/lat bounds), when the CRS has one (UTM zones: their 6-deg band; EPSG: PROJ's area).
  std::optional<AreaOfUse> Area() const;
  // The PROJ definition used for transformations ("EPSG:28992"); empty for kinds without one (local, ENU).
  // For a compound CRS (e.g. EPSG:7415 = RD New + NAP height) this is its horizontal part: geoloc does not convert
  // between vertical datums (no geoid grids are installed), heights pass through unchanged.
  std::string ProjString() const;
  // For a compound CRS: the EPSG code of its horizontal part (0 otherwise).
  int horizontal_epsg() const { return horizontal_epsg_; }

  bool operator==(const Crs& other) const { return ToString() == other.ToString(); }
  bool operator!=(const Crs& other) const { return !(*this == other); }

 private:
  Kind kind_ = Kind::kLocal;
  int epsg_ = 0;
  int utm_zone_ = 0;
  bool utm_north_ = true;
  geoloc::Geodetic enu_origin_;
  bool epsg_geographic_ = false;
  int horizontal_epsg_ = 0;
  std::string name_;
  std::optional<AreaOfUse> area_;
};

struct CrsTransformOptions {
  // Refuse points that lie far outside the area of use of the source or target CRS.
  bool check_area_of_use = true;
  // Tolerance around the area of use, degrees, added to max(0.5, 10 % of the area's extent).
  double area_margin_deg = 0.0;
  bool Check() const { return area_margin_deg >= 0; }
};

// Transforms coordinate triples from one CRS to another. Not thread-safe for concurrent Transform calls on one
// object (PROJ objects are not); give each thread its own transformer.
class CrsTransformer {
 public:
  CrsTransformer(const Crs& source, const Crs& target, CrsTransformOptions options = CrsTransformOptions());
  ~CrsTransformer();
  CrsTransformer(CrsTransformer&&) noexcept;
  CrsTransformer& operator=(CrsTransformer&&) noexcept;

  // Throws InputError (naming the point and the check that failed) for implausible input: NaN, degrees where
  // metres are expected and back, swapped latitude/longitude, points far outside the area of use.
  Eigen::Vector3d Transform(const Eigen::Vector3d& p_in_source) const;

  const Crs& source() const { return source_; }
  const Crs& target() const { return target_; }
  // Description of the operation used ("GeographicLib", or PROJ's name for its operation), for logs and
  // provenance; PROJ's choice may depend on the point, this is the one used by the last Transform call.
  std::string OperationDescription() const;

 private:
  struct Impl;
  Crs source_, target_;
  CrsTransformOptions options_;
  std::unique_ptr<Impl> impl_;
};

// Height above the EGM96 geoid (metres, "above sea level" as EXIF GPSAltitude and most GIS expect it) of a WGS84
// point with an ellipsoidal height, through PROJ and the EGM96 grid of proj-data (egm96_15.gtx). Throws
// InputError when PROJ cannot apply the grid (a height that passed through unchanged is never returned).
double Egm96HeightFromEllipsoidal(const Geodetic& g);

}  // namespace geoloc
