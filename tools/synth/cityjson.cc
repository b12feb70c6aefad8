#include "tools/synth/cityjson.h"

#include <algorithm>
#include <cmath>
#include <Eigen/QR>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "formats/core/error.h"
#include "formats/core/log.h"

namespace geoloc::synth {
namespace {

using Json = nlohmann::json;

enum class Semantic { kWall, kRoof, kOther, kUnknown };

Semantic SemanticOf(const std::string& type) {
  if (type == "WallSurface") return Semantic::kWall;
  if (type == "RoofSurface") return Semantic::kRoof;
  return Semantic::kOther;  // GroundSurface, ClosureSurface, OuterFloorSurface, Window, Door, ...
}

struct Polygon {
  std::vector<Eigen::Vector3d> outer;  // CRS coordinates
  Semantic semantic = Semantic::kUnknown;
  int object = 0;
  int building = 0;
};

// Newell's normal of a ring (not normalized); points to the side from which the ring is counter-clockwise.
Eigen::Vector3d NewellNormal(const std::vector<Eigen::Vector3d>& ring) {
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < ring.size(); ++i) {
    const Eigen::Vector3d& a = ring[i];
    const Eigen::Vector3d& b = ring[(i + 1) % ring.size()];
    n.x() += (a.y() - b.y()) * (a.z() + b.z());
    n.y() += (a.z() - b.z()) * (a.x() + b.x());
    n.z() += (a.x() - b.x()) * (a.y() + b.y());
  }
  return n;
}

// Ear clipping of a planar polygon, in the 2D projection that drops its dominant normal axis. Returns index triples
// in the ring's orientation; empty for degenerate rings.
std::vector<Eigen::Vector3i> Triangulate(const std::vector<Eigen::Vector3d>& ring) {
  std::vector<Eigen::Vector3i> out;
  const Eigen::Vector3d n = NewellNormal(ring);
  if (ring.size() < 3 || n.norm() < 1e-9) return out;
  int drop = 0;
  n.cwiseAbs().maxCoeff(&drop);
  const int ax = (drop + 1) % 3, ay = (drop + 2) % 3;
  const double sign = n[drop] > 0 ? 1.0 : -1.0;  // keeps the projected ring counter-clockwise
  std::vector<Eigen::Vector2d> p;
  for (const Eigen::Vector3d& v : ring) p.emplace_back(v[ax], sign * v[ay]);
  std::vector<int> idx(ring.size());
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int>(i);
  auto cross = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
    return (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
  };
  int guard = 0;
  while (idx.size() > 3 && guard++ < 10000) {
    bool clipped = false;
    for (size_t i = 0; i < idx.size(); ++i) {
      const int i0 = idx[(i + idx.size() - 1) % idx.size()], i1 = idx[i], i2 = idx[(i + 1) % idx.size()];
      if (cross(p[static_cast<size_t>(i0)], p[static_cast<size_t>(i1)], p[static_cast<size_t>(i2)]) <= 1e-12) continue;  // reflex
      bool inside = false;
      for (int j : idx) {
        if (j == i0 || j == i1 || j == i2) continue;
        const Eigen::Vector2d& q = p[static_cast<size_t>(j)];
        if (cross(p[static_cast<size_t>(i0)], p[static_cast<size_t>(i1)], q) >= 0 && cross(p[static_cast<size_t>(i1)], p[static_cast<size_t>(i2)], q) >= 0 &&
            cross(p[static_cast<size_t>(i2)], p[static_cast<size_t>(i0)], q) >= 0) {
          inside = true;
          break;
        }
      }
      if (inside) continue;
      out.emplace_back(i0, i1, i2);
      idx.erase(idx.begin() + static_cast<long>(i));
      clipped = true;
      break;
    }
    if (!clipped) break;  // numerically degenerate: give up on the rest
  }
  if (idx.size() == 3) out.emplace_back(idx[0], idx[1], idx[2]);
  return out;
}

int EpsgFromReferenceSystem(const std::string& rs) {
  // "https://www.opengis.net/def/crs/EPSG/0/7415" (1.1, 2.0) or "urn:ogc:def:crs:EPSG::7415" (1.0)
  const size_t pos = rs.find_last_of("/:");
  if (rs.find("EPSG") == std::string::npos || pos == std::string::npos) return 0;
  const std::string num = rs.substr(pos + 1);
  if (num.empty() || num.find_first_not_of("0123456789") != std::string::npos) return 0;
  return std::stoi(num);
}

}  // namespace

bool CityJsonOptions::Check() const {
  if (!(radius_m >= 0)) throw InputError("cityjson options", "radius_m", FormatValue(radius_m), "expected >= 0 m");
  Crs::Parse(default_crs, "default_crs");
  return true;
}

std::string CityJsonScene::BriefReport() const {
  std::ostringstream out;
  out << "CityJSON " << version << " in " << crs.ToString() << ": " << num_objects << " objects, " << geometry.num_buildings
      << " buildings, " << num_wall_polygons << " wall and " << num_roof_polygons << " roof polygons ("
      << num_other_polygons << " other), " << geometry.walls.size() << " vertical walls kept; skipped: "
      << skipped_degenerate << " degenerate polygons, " << skipped_holes << " inner rings, " << skipped_far
      << " objects beyond the radius, " << skipped_unsupported << " unsupported geometries";
  return out.str();
}

CityJsonScene ImportCityJson(const std::string& path, const CityJsonOptions& options) {
  options.Check();
  std::ifstream in(path);
  if (!in) throw InputError(path, "file", path, "cannot open for reading");
  Json doc;
  try {
    doc = Json::parse(in);
  } catch (const Json::parse_error& e) {
    throw InputError(path, "JSON", "byte " + std::to_string(e.byte), std::string("not valid JSON: ") + e.what());
  }
  if (!doc.is_object() || doc.value("type", "") != "CityJSON") {
    throw InputError(path, "type", doc.is_object() ? doc.value("type", "(missing)") : "(not an object)", "expected \"CityJSON\"");
  }
  CityJsonScene result;
  result.version = doc.value("version", "");
  if (result.version.empty() || (result.version[0] != '1' && result.version[0] != '2')) {
    throw InputError(path, "version", result.version, "expected CityJSON 1.x or 2.x");
  }
  // Transform: mandatory from 1.1 on; 1.0 files may store real coordinates.
  Eigen::Vector3d scale = Eigen::Vector3d::Ones(), translate = Eigen::Vector3d::Zero();
  if (doc.contains("transform")) {
    const Json& t = doc["transform"];
    if (!t.contains("scale") || !t.contains("translate") || t["scale"].size() != 3 || t["translate"].size() != 3) {
      throw InputError(path, "transform", t.dump().substr(0, 80), "expected scale [3] and translate [3]");
    }
    for (int i = 0; i < 3; ++i) {
      scale[i] = t["scale"][static_cast<size_t>(i)].get<double>();
      translate[i] = t["translate"][static_cast<size_t>(i)].get<double>();
    }
  } else if (result.version[0] != '1' || result.version == "1.1") {
    throw InputError(path, "transform", "(missing)", "CityJSON " + result.version + " requires a transform");
  }
  int epsg = 0;
  if (doc.contains("metadata") && doc["metadata"].contains("referenceSystem")) {
    epsg = EpsgFromReferenceSystem(doc["metadata"]["referenceSystem"].get<std::string>());
  }
  result.crs = epsg ? Crs::Epsg(epsg) : Crs::Parse(options.default_crs, "default_crs");
  if (!epsg) GEOLOC_LOG(kInfo) << path << ": no referenceSystem in the file; assuming " << options.default_crs;

  const Json& verts = doc.at("vertices");
  std::vector<Eigen::Vector3d> vertices;
  vertices.reserve(verts.size());
  for (size_t i = 0; i < verts.size(); ++i) {
    const Json& v = verts[i];
    if (!v.is_array() || v.size() != 3) throw InputError(path, "vertices[" + std::to_string(i) + "]", v.dump(), "expected [x, y, z]");
    vertices.emplace_back(v[0].get<double>() * scale[0] + translate[0], v[1].get<double>() * scale[1] + translate[1],
                          v[2].get<double>() * scale[2] + translate[2]);
  }
  auto vertex = [&](const Json& idx, const std::string& where) -> Eigen::Vector3d {
    if (!idx.is_number_integer() || idx.get<long long>() < 0 || idx.get<size_t>() >= vertices.size()) {
      throw InputError(path, where, idx.dump(), "vertex index out of range [0, " + std::to_string(vertices.size()) + ")");
    }
    return vertices[idx.get<size_t>()];
  };

  // Collect polygons of Building / BuildingPart objects.
  const Json& objects = doc.at("CityObjects");
  std::map<std::string, int> building_index;
  std::vector<Polygon> polygons;
  std::vector<Eigen::Vector2d> object_centres;
  for (auto it = objects.begin(); it != objects.end(); ++it) {
    const std::string& id = it.key();
    const Json& obj = it.value();
    const std::string type = obj.value("type", "");
    if (type != "Building" && type != "BuildingPart") continue;
    if (!obj.contains("geometry") || obj["geometry"].empty()) continue;
    std::string root = id;
    if (obj.contains("parents") && !obj["parents"].empty()) root = obj["parents"][0].get<std::string>();
    const int building = building_index.emplace(root, static_cast<int>(building_index.size())).first->second;
    // Pick the geometry: the requested LoD, else the highest.
    const Json* geom = nullptr;
    std::string best_lod;
    for (const Json& g : obj["geometry"]) {
      const std::string lod = g.contains("lod") ? (g["lod"].is_string() ? g["lod"].get<std::string>() : g["lod"].dump()) : "";
      if (!options.lod.empty() ? lod == options.lod : (geom == nullptr || lod > best_lod)) {
        geom = &g;
        best_lod = lod;
      }
    }
    if (!geom) continue;
    const std::string gtype = geom->value("type", "");
    const std::string where = "CityObjects." + id + ".geometry(" + gtype + ")";
    // Flatten to a list of surfaces with their semantic value.
    std::vector<std::pair<const Json*, Semantic>> surfaces;
    const Json* sem_surfaces = nullptr;
    const Json* sem_values = nullptr;
    if (geom->contains("semantics")) {
      sem_surfaces = &(*geom)["semantics"]["surfaces"];
      sem_values = &(*geom)["semantics"]["values"];
    }
    auto semantic_of = [&](const Json* value) {
      if (!sem_surfaces || !value || !value->is_number_integer()) return Semantic::kUnknown;
      const size_t k = value->get<size_t>();
      if (k >= sem_surfaces->size()) throw InputError(path, where + ".semantics.values", std::to_string(k), "index past semantics.surfaces");
      return SemanticOf((*sem_surfaces)[k].value("type", ""));
    };
    const Json& b = geom->at("boundaries");
    auto value_at = [&](std::initializer_list<size_t> path_idx) -> const Json* {
      const Json* v = sem_values;
      for (size_t k : path_idx) {
        if (!v || !v->is_array() || k >= v->size()) return nullptr;
        v = &(*v)[k];
      }
      return v;
    };
    if (gtype == "MultiSurface" || gtype == "CompositeSurface") {
      for (size_t s = 0; s < b.size(); ++s) surfaces.emplace_back(&b[s], semantic_of(value_at({s})));
    } else if (gtype == "Solid") {
      for (size_t sh = 0; sh < b.size(); ++sh)
        for (size_t s = 0; s < b[sh].size(); ++s) surfaces.emplace_back(&b[sh][s], semantic_of(value_at({sh, s})));
    } else if (gtype == "MultiSolid" || gtype == "CompositeSolid") {
      for (size_t so = 0; so < b.size(); ++so)
        for (size_t sh = 0; sh < b[so].size(); ++sh)
          for (size_t s = 0; s < b[so][sh].size(); ++s) surfaces.emplace_back(&b[so][sh][s], semantic_of(value_at({so, sh, s})));
    } else {
      ++result.skipped_unsupported;
      GEOLOC_LOG(kWarning) << path << ": " << where << ": geometry type '" << gtype << "' is not supported (skipped)";
      continue;
    }
    Eigen::Vector2d centre = Eigen::Vector2d::Zero();
    int n = 0;
    for (const auto& [surface, semantic] : surfaces) {
      if (!surface->is_array() || surface->empty()) continue;
      Polygon poly;
      for (const Json& idx : (*surface)[0]) poly.outer.push_back(vertex(idx, where));
      if (surface->size() > 1) result.skipped_holes += static_cast<int>(surface->size()) - 1;
      poly.semantic = semantic;
      poly.object = result.num_objects;
      poly.building = building;
      for (const Eigen::Vector3d& v : poly.outer) {
        centre += v.head<2>();
        ++n;
      }
      polygons.push_back(std::move(poly));
    }
    object_centres.push_back(n ? Eigen::Vector2d(centre / n) : Eigen::Vector2d::Zero());
    ++result.num_objects;
  }
  if (polygons.empty()) throw InputError(path, "CityObjects", std::to_string(objects.size()) + " objects", "no Building or BuildingPart geometry to import");

  // Optional radius around the first object.
  std::vector<bool> keep_object(static_cast<size_t>(result.num_objects), true);
  if (options.radius_m > 0) {
    for (int k = 0; k < result.num_objects; ++k) {
      keep_object[static_cast<size_t>(k)] = (object_centres[static_cast<size_t>(k)] - object_centres[0]).norm() <= options.radius_m;
      if (!keep_object[static_cast<size_t>(k)]) ++result.skipped_far;
    }
  }

  // Local frame: the CRS shifted to the centre of the kept buildings, z to their lowest point.
  Eigen::AlignedBox3d box;
  for (const Polygon& p : polygons) {
    if (!keep_object[static_cast<size_t>(p.object)]) continue;
    for (const Eigen::Vector3d& v : p.outer) box.extend(v);
  }
  const Eigen::Vector3d shift(std::floor(box.center().x()), std::floor(box.center().y()), std::floor(box.min().z()));
  result.crs_from_map_translation = shift;
  SceneGeometry& s = result.geometry;
  s.source = "cityjson: " + path;
  s.ground_plane = Eigen::Vector3d(0, 0, box.min().z() - shift.z());
  std::map<int, int> building_remap;
  for (const Polygon& p : polygons) {
    if (!keep_object[static_cast<size_t>(p.object)]) continue;
    std::vector<Eigen::Vector3d> ring;
    for (const Eigen::Vector3d& v : p.outer) ring.push_back(v - shift);
    if (ring.size() > 3 && (ring.front() - ring.back()).norm() < 1e-9) ring.pop_back();  // closed ring written twice
    const Eigen::Vector3d nn = NewellNormal(ring);
    const std::vector<Eigen::Vector3i> tris = Triangulate(ring);
    if (tris.empty() || nn.norm() < 1e-6) {
      ++result.skipped_degenerate;
      continue;
    }
    const Eigen::Vector3d n = nn.normalized();
    Semantic sem = p.semantic;
    if (sem == Semantic::kUnknown) sem = std::abs(n.z()) < 0.17 ? Semantic::kWall : n.z() > 0 ? Semantic::kRoof : Semantic::kOther;
    const int building = building_remap.emplace(p.building, static_cast<int>(building_remap.size())).first->second;
    SurfaceKind kind = SurfaceKind::kRoof;
    int surface = -1;
    if (sem == Semantic::kWall && std::abs(n.z()) < 0.17) {
      ++result.num_wall_polygons;
      // The wall's footprint segment: extreme projections along the horizontal direction with the outside on
      // the right (n = right of a -> b).
      const Eigen::Vector2d nh = n.head<2>().normalized();
      const Eigen::Vector2d d(-nh.y(), nh.x());
      double lo = 1e300, hi = -1e300, zmin = 1e300, zmax = -1e300;
      for (const Eigen::Vector3d& v : ring) {
        lo = std::min(lo, v.head<2>().dot(d));
        hi = std::max(hi, v.head<2>().dot(d));
        zmin = std::min(zmin, v.z());
        zmax = std::max(zmax, v.z());
      }
      double offset = 0;
      for (const Eigen::Vector3d& v : ring) offset += v.head<2>().dot(nh);
      offset /= static_cast<double>(ring.size());
      WallTruth w;
      w.id = static_cast<int>(s.walls.size());
      w.building = building;
      w.part = p.object;
      w.normal = nh;
      w.offset = offset;
      w.a = lo * d + offset * nh;
      w.b = hi * d + offset * nh;
      w.z_bottom_a = w.z_bottom_b = zmin;
      w.z_top = zmax;
      if (hi - lo < 0.05 || zmax - zmin < 0.05) {
        ++result.skipped_degenerate;
        continue;
      }
      kind = SurfaceKind::kWall;
      surface = w.id;
      s.walls.push_back(w);
    } else if (sem == Semantic::kRoof || (sem == Semantic::kWall)) {
      ++result.num_roof_polygons;
      RoofTruth r;
      r.id = static_cast<int>(s.roofs.size());
      r.building = building;
      r.part = p.object;
      double zmin = 1e300, zmax = -1e300;
      for (const Eigen::Vector3d& v : ring) {
        r.outline.push_back(v.head<2>());
        zmin = std::min(zmin, v.z());
        zmax = std::max(zmax, v.z());
      }
      // Counter-clockwise from above.
      if (n.z() < 0) std::reverse(r.outline.begin(), r.outline.end());
      r.z_eave = zmin;
      r.z_ridge = zmax;
      r.pitched = zmax - zmin > 0.3;
      surface = r.id;
      s.roofs.push_back(r);
      for (const Eigen::Vector2d& c : r.outline) s.building_extent.extend(c);
    } else {
      ++result.num_other_polygons;
      continue;  // ground and closure surfaces are not part of what sensors see
    }
    const int base = static_cast<int>(s.mesh.vertices.size());
    for (const Eigen::Vector3d& v : ring) s.mesh.vertices.push_back(v);
    for (const Eigen::Vector3i& t : tris) {
      s.mesh.triangles.emplace_back(base + t[0], base + t[1], base + t[2]);
      s.triangle_kind.push_back(kind);
      s.triangle_surface.push_back(surface);
    }
  }
  s.num_buildings = static_cast<int>(building_remap.size());
  // Ground: the least-squares plane through the bottom ends of the walls that stand on their building's base (the
  // lowest wall bottom of each building; walls above lower roofs are left out). Real terrain is not flat: a
  // building whose base lies above the plane floats above it, one below sinks into it.
  std::map<int, double> base_z;
  for (const WallTruth& w : s.walls) {
    auto [it, inserted] = base_z.emplace(w.building, w.z_bottom_a);
    if (!inserted) it->second = std::min(it->second, w.z_bottom_a);
  }
  std::vector<Eigen::Vector3d> foot;
  for (const WallTruth& w : s.walls) {
    if (w.z_bottom_a > base_z[w.building] + 0.5) continue;
    foot.emplace_back(w.a.x(), w.a.y(), w.z_bottom_a);
    foot.emplace_back(w.b.x(), w.b.y(), w.z_bottom_b);
  }
  if (base_z.size() >= 3 && foot.size() >= 6) {
    Eigen::MatrixXd a(static_cast<long>(foot.size()), 3);
    Eigen::VectorXd z(static_cast<long>(foot.size()));
    for (size_t i = 0; i < foot.size(); ++i) {
      a.row(static_cast<long>(i)) << foot[i].x(), foot[i].y(), 1.0;
      z[static_cast<long>(i)] = foot[i].z();
    }
    const Eigen::Vector3d plane = a.colPivHouseholderQr().solve(z);
    if (plane.allFinite() && std::abs(plane[0]) < 0.2 && std::abs(plane[1]) < 0.2) s.ground_plane = plane;
  } else if (!base_z.empty()) {
    double lowest = 1e300;
    for (const auto& [b, z] : base_z) lowest = std::min(lowest, z);
    s.ground_plane = Eigen::Vector3d(0, 0, lowest);
  }
  if (s.roofs.empty()) throw InputError(path, "RoofSurface", "0", "no roof polygons: cannot place the buildings");
  FinishScene(40.0, &s);
  return result;
}

}  // namespace geoloc::synth
