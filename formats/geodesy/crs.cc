#include "formats/geodesy/crs.h"

#include <proj.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <mutex>
#include <sstream>

#include "formats/core/error.h"
#include "formats/core/log.h"

namespace geoloc {
namespace {

// A PROJ context for metadata look-ups (Crs::Epsg), shared and guarded by a mutex.
std::mutex g_meta_mutex;
PJ_CONTEXT* MetaContext() {
  static PJ_CONTEXT* ctx = [] {
    PJ_CONTEXT* c = proj_context_create();
    proj_log_level(c, PJ_LOG_NONE);
    return c;
  }();
  return ctx;
}

struct PjDeleter {
  void operator()(PJ* p) const { proj_destroy(p); }
};
using PjPtr = std::unique_ptr<PJ, PjDeleter>;

bool IsGeographicType(PJ_TYPE t) {
  return t == PJ_TYPE_GEOGRAPHIC_2D_CRS || t == PJ_TYPE_GEOGRAPHIC_3D_CRS || t == PJ_TYPE_GEOGRAPHIC_CRS;
}

double ParseDouble(const std::string& s, const std::string& field, const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || !std::isfinite(v)) {
    throw InputError(field, "CRS", text, "'" + s + "' is not a number");
  }
  return v;
}

std::string Upper(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
  return s;
}

bool InsideArea(const AreaOfUse& a, double lon, double lat, double extra_margin) {
  const double lon_extent = a.west_deg <= a.east_deg ? a.east_deg - a.west_deg : a.east_deg + 360 - a.west_deg;
  const double lat_extent = a.north_deg - a.south_deg;
  const double mlon = (a.margin_deg >= 0 ? a.margin_deg : std::max(0.5, 0.1 * lon_extent)) + extra_margin;
  const double mlat = (a.margin_deg >= 0 ? std::min(a.margin_deg, 0.5) : std::max(0.5, 0.1 * lat_extent)) + extra_margin;
  if (lat < a.south_deg - mlat || lat > a.north_deg + mlat) return false;
  if (lon_extent + 2 * mlon >= 360) return true;
  // Distance of lon east of (west - margin), modulo 360.
  double d = std::fmod(lon - (a.west_deg - mlon), 360.0);
  if (d < 0) d += 360;
  return d <= lon_extent + 2 * mlon;
}

std::string FormatTriple(const Eigen::Vector3d& p) {
  return FormatValue(p.x()) + ", " + FormatValue(p.y()) + ", " + FormatValue(p.z());
}

std::string AreaText(const AreaOfUse& a) {
  std::ostringstream out;
  out << "lon " << a.west_deg << " to " << a.east_deg << " deg, lat " << a.south_deg << " to " << a.north_deg
      << " deg";
  if (!a.name.empty()) out << " (" << a.name << ")";
  return out.str();
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// Crs

Crs Crs::Geodetic() {
  Crs c;
  c.kind_ = Kind::kGeodetic;
  c.epsg_ = 4979;
  c.name_ = "WGS 84 (geodetic latitude, longitude, ellipsoidal height)";
  return c;
}

Crs Crs::Ecef() {
  Crs c;
  c.kind_ = Kind::kEcef;
  c.epsg_ = 4978;
  c.name_ = "WGS 84 (geocentric, ECEF)";
  return c;
}

Crs Crs::Utm(int zone, bool north) {
  if (zone < 0 || zone > 60) {
    throw InputError("CRS", "UTM zone", std::to_string(zone), "expected 1-60, or 0 for UPS");
  }
  Crs c;
  c.kind_ = Kind::kUtm;
  c.utm_zone_ = zone;
  c.utm_north_ = north;
  c.epsg_ = EpsgForUtmZone(zone, north);
  c.name_ = zone == 0 ? std::string("WGS 84 / UPS ") + (north ? "North" : "South")
                      : "WGS 84 / UTM zone " + UtmZoneName(zone, north);
  AreaOfUse a;
  if (zone == 0) {
    a.south_deg = north ? 60 : -90;
    a.north_deg = north ? 90 : -60;
  } else {
    a.west_deg = 6.0 * zone - 186.0;
    a.east_deg = a.west_deg + 6.0;
    a.south_deg = north ? 0 : -80;
    a.north_deg = north ? 84 : 0;
  }
  a.name = c.name_;
  a.margin_deg = 3.0;
  c.area_ = a;
  return c;
}

Crs Crs::Enu(const geoloc::Geodetic& origin) {
  CheckGeodetic(origin, "ENU origin");
  Crs c;
  c.kind_ = Kind::kEnu;
  c.enu_origin_ = origin;
  c.name_ = "local east-north-up";
  return c;
}

Crs Crs::Epsg(int code) {
  if (code == 4326 || code == 4979) {
    Crs c = Geodetic();
    c.epsg_ = code;
    return c;
  }
  if (code == 4978) return Ecef();
  if (code > 32600 && code <= 32660) return Utm(code - 32600, true);
  if (code > 32700 && code <= 32760) return Utm(code - 32700, false);
  if (code == 32661) return Utm(0, true);
  if (code == 32761) return Utm(0, false);

  std::lock_guard<std::mutex> lock(g_meta_mutex);
  PJ_CONTEXT* ctx = MetaContext();
  const std::string def = "EPSG:" + std::to_string(code);
  PjPtr crs(proj_create(ctx, def.c_str()));
  if (!crs) throw InputError("CRS", "EPSG code", std::to_string(code), "PROJ does not know " + def);
  const PJ_TYPE type = proj_get_type(crs.get());
  PJ_TYPE horizontal = type;
  int horizontal_epsg = 0;
  if (type == PJ_TYPE_COMPOUND_CRS) {
    PjPtr sub(proj_crs_get_sub_crs(ctx, crs.get(), 0));
    if (sub) {
      horizontal = proj_get_type(sub.get());
      const char* auth = proj_get_id_auth_name(sub.get(), 0);
      const char* code_str = proj_get_id_code(sub.get(), 0);
      if (auth && code_str && std::string(auth) == "EPSG") horizontal_epsg = std::atoi(code_str);
    }
    if (horizontal_epsg == 0) {
      throw InputError("CRS", "EPSG code", std::to_string(code),
                       def + " is a compound CRS whose horizontal part has no EPSG code; give the horizontal CRS instead");
    }
  }
  if (horizontal != PJ_TYPE_PROJECTED_CRS && !IsGeographicType(horizontal) && horizontal != PJ_TYPE_GEOCENTRIC_CRS) {
    throw InputError("CRS", "EPSG code", std::to_string(code),
                     def + " is not a projected, geographic or geocentric CRS (PROJ type " +
                         std::to_string(static_cast<int>(type)) + ")");
  }
  Crs c;
  c.kind_ = Kind::kEpsg;
  c.epsg_ = code;
  c.epsg_geographic_ = IsGeographicType(horizontal);
  c.horizontal_epsg_ = horizontal_epsg;
  const char* name = proj_get_name(crs.get());
  c.name_ = name ? name : def;
  double w, s, e, n;
  const char* area_name = nullptr;
  if (proj_get_area_of_use(ctx, crs.get(), &w, &s, &e, &n, &area_name) && w > -1000) {
    AreaOfUse a{w, s, e, n, area_name ? area_name : ""};
    c.area_ = a;
  }
  return c;
}

Crs Crs::Parse(const std::string& text, const std::string& field) {
  const std::string t = Upper(text);
  if (t == "LOCAL") return Crs();
  if (t == "WGS84" || t == "GEODETIC" || t == "LATLON") return Geodetic();
  if (t == "ECEF") return Ecef();
  if (t.rfind("EPSG:", 0) == 0) {
    const std::string num = t.substr(5);
    if (num.empty() || num.find_first_not_of("0123456789") != std::string::npos || num.size() > 9) {
      throw InputError(field, "CRS", text, "expected EPSG:<number>, e.g. EPSG:28992");
    }
    return Epsg(std::stoi(num));
  }
  if (t.rfind("UTM:", 0) == 0 && t.size() >= 6) {
    const char hemi = t.back();
    const std::string num = t.substr(4, t.size() - 5);
    if ((hemi == 'N' || hemi == 'S') && !num.empty() && num.find_first_not_of("0123456789") == std::string::npos &&
        num.size() <= 2) {
      const int zone = std::stoi(num);
      if (zone >= 1 && zone <= 60) return Utm(zone, hemi == 'N');
    }
    throw InputError(field, "CRS", text, "expected UTM:<zone 1-60><N|S>, e.g. UTM:31N");
  }
  if (t == "UPS:N" || t == "UPS:S") return Utm(0, t == "UPS:N");
  if (t.rfind("ENU:", 0) == 0) {
    std::vector<std::string> parts;
    std::stringstream ss(text.substr(4));
    std::string item;
    while (std::getline(ss, item, ',')) parts.push_back(item);
    if (parts.size() != 3) throw InputError(field, "CRS", text, "expected ENU:<lat deg>,<lon deg>,<h m>");
    return Enu(geoloc::Geodetic{ParseDouble(parts[0], field, text), ParseDouble(parts[1], field, text),
                                ParseDouble(parts[2], field, text)});
  }
  throw InputError(field, "CRS", text,
                   "expected EPSG:<code>, WGS84, ECEF, UTM:<zone><N|S>, UPS:<N|S>, ENU:<lat>,<lon>,<h> or LOCAL");
}

std::string Crs::ToString() const {
  switch (kind_) {
    case Kind::kLocal: return "LOCAL";
    case Kind::kGeodetic: return epsg_ == 4326 ? "EPSG:4326" : "WGS84";
    case Kind::kEcef: return "ECEF";
    case Kind::kUtm: return utm_zone_ == 0 ? (utm_north_ ? "UPS:N" : "UPS:S") : "UTM:" + UtmZoneName(utm_zone_, utm_north_);
    case Kind::kEnu: {
      std::ostringstream out;
      out.precision(12);
      out << "ENU:" << enu_origin_.lat_deg << "," << enu_origin_.lon_deg << "," << enu_origin_.h_m;
      return out.str();
    }
    case Kind::kEpsg: return "EPSG:" + std::to_string(epsg_);
  }
  return "?";
}

std::string Crs::Name() const { return kind_ == Kind::kLocal ? "local (not georeferenced)" : name_; }

bool Crs::IsGeographic() const { return kind_ == Kind::kGeodetic || (kind_ == Kind::kEpsg && epsg_geographic_); }
bool Crs::IsProjected() const { return kind_ == Kind::kUtm || (kind_ == Kind::kEpsg && !epsg_geographic_); }
std::optional<AreaOfUse> Crs::Area() const { return area_; }

std::string Crs::ProjString() const {
  switch (kind_) {
    case Kind::kGeodetic:
    case Kind::kEcef:
    case Kind::kUtm:
    case Kind::kEpsg: return "EPSG:" + std::to_string(horizontal_epsg_ ? horizontal_epsg_ : epsg_);
    case Kind::kLocal:
    case Kind::kEnu: return "";
  }
  return "";
}

// ---------------------------------------------------------------------------------------------------------------
// CrsTransformer

struct CrsTransformer::Impl {
  bool use_proj = false;
  PJ_CONTEXT* ctx = nullptr;
  PjPtr op;              // source -> target (PROJ mode)
  PjPtr source_to_geo;   // source -> EPSG:4979 for area checks (PROJ mode, non-geographic source)
  std::optional<LocalEnu> source_enu, target_enu;
  mutable std::string last_operation;
  mutable bool warned_ballpark = false;

  ~Impl() {
    op.reset();
    source_to_geo.reset();
    if (ctx) proj_context_destroy(ctx);
  }
};

namespace {
// The PROJ definition used for a CRS on the PROJ path: ENU goes through geodetic WGS84.
std::string ProjPivotDefinition(const Crs& crs) {
  if (crs.kind() == Crs::Kind::kEnu) return "EPSG:4979";
  return crs.ProjString();
}
bool ProjPivotIsGeographic(const Crs& crs) { return crs.kind() == Crs::Kind::kEnu || crs.IsGeographic(); }

PjPtr CreateOperation(PJ_CONTEXT* ctx, const std::string& src, const std::string& dst) {
  PjPtr raw(proj_create_crs_to_crs(ctx, src.c_str(), dst.c_str(), nullptr));
  if (!raw) {
    throw InputError("CRS transformation", "source -> target", src + " -> " + dst,
                     std::string("PROJ found no transformation: ") +
                         proj_context_errno_string(ctx, proj_context_errno(ctx)));
  }
  PjPtr norm(proj_normalize_for_visualization(ctx, raw.get()));
  if (!norm) throw InternalError("proj_normalize_for_visualization failed for " + src + " -> " + dst);
  return norm;
}

// Runs a PROJ operation on (lat,lon,h) or (x,y,z) triples in geoloc's order.
Eigen::Vector3d RunProj(PJ_CONTEXT* ctx, PJ* op, const Eigen::Vector3d& in, bool in_geographic, bool out_geographic,
                        const std::string& what) {
  PJ_COORD c = in_geographic ? proj_coord(in.y(), in.x(), in.z(), 0) : proj_coord(in.x(), in.y(), in.z(), 0);
  proj_errno_reset(op);
  const PJ_COORD r = proj_trans(op, PJ_FWD, c);
  if (!std::isfinite(r.v[0]) || !std::isfinite(r.v[1]) || std::abs(r.v[0]) > 1e30) {
    const int err = proj_errno(op);
    throw InputError(what, "coordinates", FormatTriple(in),
                     std::string("PROJ could not transform this point: ") +
                         (err ? proj_context_errno_string(ctx, err) : "no result"));
  }
  return out_geographic ? Eigen::Vector3d(r.v[1], r.v[0], r.v[2]) : Eigen::Vector3d(r.v[0], r.v[1], r.v[2]);
}

bool IsGeographicLibKind(Crs::Kind k) {
  return k == Crs::Kind::kGeodetic || k == Crs::Kind::kEcef || k == Crs::Kind::kUtm || k == Crs::Kind::kEnu;
}
}  // namespace

CrsTransformer::CrsTransformer(const Crs& source, const Crs& target, CrsTransformOptions options)
    : source_(source), target_(target), options_(options), impl_(new Impl) {
  if (!options_.Check()) throw InputError("CRS transformation", "area_margin_deg", FormatValue(options_.area_margin_deg), "expected >= 0");
  for (const Crs* c : {&source_, &target_}) {
    if (!c->IsGeoreferenced()) {
      throw InputError("CRS transformation", c == &source_ ? "source CRS" : "target CRS", "LOCAL",
                       "a local frame is not georeferenced and cannot be transformed; georeference the map first");
    }
  }
  if (source_.kind() == Crs::Kind::kEnu) impl_->source_enu.emplace(source_.enu_origin());
  if (target_.kind() == Crs::Kind::kEnu) impl_->target_enu.emplace(target_.enu_origin());
  impl_->use_proj = !(IsGeographicLibKind(source_.kind()) && IsGeographicLibKind(target_.kind()));
  if (impl_->use_proj) {
    impl_->ctx = proj_context_create();
    proj_log_level(impl_->ctx, PJ_LOG_NONE);
    impl_->op = CreateOperation(impl_->ctx, ProjPivotDefinition(source_), ProjPivotDefinition(target_));
    if (!ProjPivotIsGeographic(source_)) {
      impl_->source_to_geo = CreateOperation(impl_->ctx, ProjPivotDefinition(source_), "EPSG:4979");
    }
  }
  impl_->last_operation = impl_->use_proj ? "PROJ" : "GeographicLib";
  for (const Crs* c : {&source_, &target_}) {
    if (c->horizontal_epsg()) {
      GEOLOC_LOG(kInfo) << c->ToString() << " (" << c->Name() << ") is a compound CRS: its horizontal part EPSG:"
                        << c->horizontal_epsg() << " is transformed, heights pass through unchanged (no vertical "
                        << "datum conversion)";
    }
  }
}

CrsTransformer::~CrsTransformer() = default;
CrsTransformer::CrsTransformer(CrsTransformer&&) noexcept = default;
CrsTransformer& CrsTransformer::operator=(CrsTransformer&&) noexcept = default;

std::string CrsTransformer::OperationDescription() const { return impl_->last_operation; }

Eigen::Vector3d CrsTransformer::Transform(const Eigen::Vector3d& p) const {
  const std::string what = "point (" + FormatTriple(p) + ") in " + source_.ToString();
  if (!p.allFinite()) throw InputError(what, "coordinates", FormatTriple(p), "expected finite numbers");

  // 1. Plausibility of the input in its own CRS.
  if (source_.IsGeographic()) {
    CheckGeodetic(geoloc::Geodetic{p.x(), p.y(), p.z()}, what);
  } else if (source_.IsProjected() && std::abs(p.x()) <= 360.0 && std::abs(p.y()) <= 360.0 &&
             source_.kind() == Crs::Kind::kUtm) {
    throw InputError(what, "easting, northing", FormatValue(p.x()) + ", " + FormatValue(p.y()),
                     "expected metres, but these look like degrees: if they are latitude/longitude, use --from "
                     "EPSG:4326");
  }

  // 2. Geodetic position of the input, for the GeographicLib path and the area-of-use check.
  std::optional<geoloc::Geodetic> geo;
  if (!impl_->use_proj || options_.check_area_of_use) {
    switch (source_.kind()) {
      case Crs::Kind::kGeodetic: geo = geoloc::Geodetic{p.x(), p.y(), p.z()}; break;
      case Crs::Kind::kEcef: geo = GeodeticFromEcef(p); break;
      case Crs::Kind::kUtm: {
        UtmCoordinate u;
        u.zone = source_.utm_zone();
        u.north = source_.utm_north();
        u.easting_m = p.x();
        u.northing_m = p.y();
        u.h_m = p.z();
        geo = GeodeticFromUtm(u);
        break;
      }
      case Crs::Kind::kEnu: geo = impl_->source_enu->GeodeticFromEnu(p); break;
      case Crs::Kind::kEpsg: {
        if (source_.IsGeographic()) {
          geo = geoloc::Geodetic{p.x(), p.y(), p.z()};  // close enough to WGS84 for an area check
        } else {
          const Eigen::Vector3d g = RunProj(impl_->ctx, impl_->source_to_geo.get(), p, false, true, what);
          geo = geoloc::Geodetic{g.x(), g.y(), g.z()};
        }
        break;
      }
      case Crs::Kind::kLocal: break;
    }
  }

  // 3. Area of use of source and target.
  if (options_.check_area_of_use && geo) {
    for (const Crs* c : {&source_, &target_}) {
      const std::optional<AreaOfUse> area = c->Area();
      if (!area || InsideArea(*area, geo->lon_deg, geo->lat_deg, options_.area_margin_deg)) continue;
      std::string hint;
      if (source_.IsGeographic() && InsideArea(*area, geo->lat_deg, geo->lon_deg, options_.area_margin_deg)) {
        hint = "; latitude and longitude look swapped (geoloc reads latitude first)";
      } else if (source_.IsProjected() && std::abs(p.x()) <= 360.0 && std::abs(p.y()) <= 360.0) {
        hint = "; the input looks like degrees where metres are expected (wrong --from CRS?)";
      } else if (c == &target_ && c->kind() == Crs::Kind::kUtm) {
        hint = "; wrong UTM zone? the standard zone here is " +
               UtmZoneName(StandardUtmZone(geo->lat_deg, geo->lon_deg), geo->lat_deg >= 0);
      } else if (c == &source_) {
        hint = "; are these coordinates really in " + source_.ToString() + "?";
      }
      throw InputError(what, "position",
                       "lat " + FormatValue(geo->lat_deg) + ", lon " + FormatValue(geo->lon_deg),
                       "far outside the area of use of " + c->ToString() + " (" + AreaText(*area) + ")" + hint);
    }
  }

  // 4. The transformation itself.
  if (impl_->use_proj) {
    Eigen::Vector3d in = p;
    if (source_.kind() == Crs::Kind::kEnu) {
      const geoloc::Geodetic g = impl_->source_enu->GeodeticFromEnu(p);
      in = Eigen::Vector3d(g.lat_deg, g.lon_deg, g.h_m);
    }
    Eigen::Vector3d out = RunProj(impl_->ctx, impl_->op.get(), in, ProjPivotIsGeographic(source_),
                                  ProjPivotIsGeographic(target_), what);
    if (PJ* used = proj_trans_get_last_used_operation(impl_->op.get())) {
      const char* name = proj_get_name(used);
      impl_->last_operation = std::string("PROJ: ") + (name ? name : "?");
      if (!impl_->warned_ballpark && impl_->last_operation.find("allpark") != std::string::npos) {
        impl_->warned_ballpark = true;
        GEOLOC_LOG(kWarning) << "PROJ has only a ballpark transformation " << source_.ToString() << " -> "
                             << target_.ToString() << " (" << impl_->last_operation
                             << "): results may be off by metres";
      }
      proj_destroy(used);
    }
    if (target_.kind() == Crs::Kind::kEnu) {
      out = impl_->target_enu->EnuFromGeodetic(geoloc::Geodetic{out.x(), out.y(), out.z()});
    }
    return out;
  }

  geoloc::Geodetic g = *geo;
  g.lon_deg = std::remainder(g.lon_deg, 360.0);
  if (g.lon_deg >= 180.0) g.lon_deg -= 360.0;
  switch (target_.kind()) {
    case Crs::Kind::kGeodetic: return {g.lat_deg, g.lon_deg, g.h_m};
    case Crs::Kind::kEcef: return EcefFromGeodetic(g);
    case Crs::Kind::kUtm: {
      const UtmCoordinate u = UtmFromGeodetic(g, target_.utm_zone(), target_.utm_north() ? 1 : 0);
      return {u.easting_m, u.northing_m, u.h_m};
    }
    case Crs::Kind::kEnu: return impl_->target_enu->EnuFromGeodetic(g);
    case Crs::Kind::kEpsg:
    case Crs::Kind::kLocal: break;
  }
  throw InternalError("CrsTransformer: unreachable target kind");
}

double Egm96HeightFromEllipsoidal(const Geodetic& g) {
  CheckGeodetic(g, "EGM96 height");
  struct Op {
    PJ_CONTEXT* ctx = proj_context_create();
    PjPtr op;
    Op() {
      PjPtr raw(proj_create_crs_to_crs(ctx, "EPSG:4979", "EPSG:4326+5773", nullptr));
      if (raw) op.reset(proj_normalize_for_visualization(ctx, raw.get()));
    }
    ~Op() {
      op.reset();
      proj_context_destroy(ctx);
    }
  };
  thread_local Op op;  // PROJ objects are not shared between threads
  if (!op.op) throw InputError("EGM96 height", "PROJ operation", "EPSG:4979 -> EPSG:4326+5773", "PROJ found no transformation");
  proj_errno_reset(op.op.get());
  const PJ_COORD r = proj_trans(op.op.get(), PJ_FWD, proj_coord(g.lon_deg, g.lat_deg, g.h_m, 0));
  if (!std::isfinite(r.v[2]) || r.v[2] == g.h_m || std::abs(r.v[2] - g.h_m) > 200) {
    throw InputError("EGM96 height", "geoid grid", "egm96_15.gtx",
                     "PROJ could not apply the EGM96 geoid here (is proj-data installed?): heights above sea level are unknown");
  }
  return r.v[2];
}

}  // namespace geoloc
