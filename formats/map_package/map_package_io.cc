#include "formats/map_package/map_package_io.h"

#include <fcntl.h>
#include <gdal_priv.h>
#include <ogrsf_frmts.h>
#include <sqlite3.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <set>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/sha256.h"
#include "formats/core/version.h"

namespace geoloc {
namespace {

constexpr const char* kFormatName = "geoloc-map-package";

std::string Sha256Hex(const void* data, size_t bytes) {
  Sha256 h;
  h.Update(data, bytes);
  return h.Hex();
}

// ------------------------------------------------------------------------------------------------------------
// Canonical serialization and hashing.

// The canonical serialization hashed for checksums and revisions (docs/formats/map-package.md).
class Canonical {
 public:
  void Bytes(const void* p, size_t n) { sha_.Update(p, n); }
  void Int(long long v) { Bytes(&v, sizeof(v)); }
  // -0.0 is hashed as 0.0: SQLite stores REAL -0.0 as the integer 0, so it reads back as +0.0.
  void Real(double v) {
    if (v == 0.0) v = 0.0;
    Bytes(&v, sizeof(v));
  }
  void Text(const std::string& s) {
    Int(static_cast<long long>(s.size()));
    Bytes(s.data(), s.size());
  }
  void Vec(const Eigen::Vector2d& v) { Real(v.x()), Real(v.y()); }
  void Vec(const Eigen::Vector3d& v) { Real(v.x()), Real(v.y()), Real(v.z()); }
  std::string Hex() { return sha_.Hex(); }

 private:
  Sha256 sha_;
};

std::map<std::string, std::string> LayerChecksums(const MapPackage& m) {
  std::map<std::string, std::string> out;
  {
    Canonical h;
    for (const VerticalPlane& p : m.planes) {
      h.Int(p.id), h.Vec(p.normal), h.Real(p.offset_m), h.Vec(p.a), h.Vec(p.b), h.Real(p.z_min_m), h.Real(p.z_max_m);
      h.Int(p.num_points), h.Real(p.rms_m), h.Text(p.source);
      if (m.format_minor >= 2) h.Int(p.outward ? 1 : 0);  // from format 1.2 (older files keep their checksums)
    }
    out["vertical_planes"] = h.Hex();
  }
  {
    Canonical h;
    for (const PlaneOutline& o : m.outlines) {
      h.Int(o.plane_id), h.Real(o.alpha_m), h.Int(static_cast<long long>(o.ring.size()));
      for (const Eigen::Vector3d& v : o.ring) h.Vec(v);
    }
    out["outlines"] = h.Hex();
  }
  {
    Canonical h;
    for (const HeightLevel& l : m.levels) h.Int(l.id), h.Real(l.z_m), h.Real(l.weight);
    out["height_levels"] = h.Hex();
  }
  {
    Canonical h;
    for (const LevelSegment& s : m.segments) h.Int(s.id), h.Int(s.level_id), h.Int(s.plane_id), h.Vec(s.a), h.Vec(s.b);
    out["segments"] = h.Hex();
  }
  {
    Canonical h;
    for (const LevelCorner& c : m.corners) h.Int(c.id), h.Int(c.level_id), h.Vec(c.point), h.Int(c.segment_a), h.Int(c.segment_b);
    out["corners"] = h.Hex();
  }
  {
    Canonical h;
    for (const PriorImage& im : m.images) {
      h.Int(im.id), h.Text(im.name), h.Int(static_cast<int>(im.camera.model_id)), h.Int(im.camera.width), h.Int(im.camera.height);
      for (double p : im.camera.params) h.Real(p);
      const Eigen::Vector4d q = QuaternionToWxyz(im.cam_from_map.rotation);
      for (int i = 0; i < 4; ++i) h.Real(q[i]);
      h.Vec(im.cam_from_map.translation), h.Text(im.image_sha256);
    }
    out["prior_images"] = h.Hex();
  }
  {
    Canonical h;
    for (const ImageKeypoints& k : m.keypoints) {
      h.Int(k.image_id), h.Text(k.descriptor_type), h.Int(static_cast<long long>(k.keypoints.size()));
      h.Bytes(k.keypoints.data(), k.keypoints.size() * sizeof(Eigen::Vector4f));
      h.Bytes(k.descriptors.data(), k.descriptors.size());
      h.Bytes(k.points.data(), k.points.size() * sizeof(Eigen::Vector3d));
    }
    out["keypoints"] = h.Hex();
  }
  {
    Canonical h;
    for (const LayerProvenance& p : m.provenance) {
      h.Text(p.layer), h.Text(p.tool), h.Text(p.command_line), h.Text(p.parameters_json), h.Text(p.inputs_json), h.Text(p.time_utc);
    }
    out["provenance"] = h.Hex();
  }
  {
    Canonical h;
    const Georeference& g = m.georeference;
    h.Text(g.crs().ToString());
    h.Real(g.crs_from_map().scale);
    const Eigen::Vector4d q = QuaternionToWxyz(g.crs_from_map().rotation);
    for (int i = 0; i < 4; ++i) h.Real(q[i]);
    h.Vec(g.crs_from_map().translation);
    h.Real(g.enu_origin().lat_deg), h.Real(g.enu_origin().lon_deg), h.Real(g.enu_origin().h_m);
    const GeoreferenceQuality& gq = m.georeference_quality;
    h.Text(gq.method), h.Int(gq.num_points), h.Int(gq.num_inliers), h.Real(gq.rms_m), h.Text(gq.residuals_json);
    out["georeference"] = h.Hex();
  }
  return out;
}

std::string RevisionFromChecksums(const std::map<std::string, std::string>& sums, const MapPackage& m) {
  Canonical h;
  h.Int(m.format_major), h.Int(m.format_minor);
  for (const auto& [layer, sum] : sums) h.Text(layer), h.Text(sum);
  h.Text(m.parent_revision), h.Text(m.title);
  return h.Hex();
}

// ------------------------------------------------------------------------------------------------------------
// Writing through GDAL/OGR.

void InitGdal() {
  static std::once_flag once;
  std::call_once(once, [] {
    GDALAllRegister();
    CPLSetErrorHandler(CPLQuietErrorHandler);
  });
}

std::string GdalError() {
  const char* msg = CPLGetLastErrorMsg();
  return msg && *msg ? msg : "unknown GDAL error";
}

std::unique_ptr<OGRSpatialReference> SrsFor(const Crs& crs) {
  if (!crs.IsGeoreferenced() || crs.kind() == Crs::Kind::kEnu) return nullptr;  // undefined Cartesian CRS
  auto srs = std::make_unique<OGRSpatialReference>();
  if (srs->importFromEPSG(crs.epsg()) != OGRERR_NONE) {
    throw InputError("map package", "CRS", crs.ToString(), "GDAL cannot create this CRS: " + GdalError());
  }
  srs->SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);  // x = easting, y = northing in every table
  return srs;
}

struct Field {
  const char* name;
  OGRFieldType type;
};

OGRLayer* CreateLayer(GDALDataset* ds, const char* name, const OGRSpatialReference* srs, OGRwkbGeometryType geom,
                      const std::vector<Field>& fields, const std::string& path) {
  char** options = nullptr;
  options = CSLSetNameValue(options, "SPATIAL_INDEX", geom == wkbNone ? "NO" : "YES");
  OGRLayer* layer = ds->CreateLayer(name, const_cast<OGRSpatialReference*>(srs), geom, options);
  CSLDestroy(options);
  if (!layer) throw InputError(path, "layer " + std::string(name), "", "GDAL could not create it: " + GdalError());
  for (const Field& f : fields) {
    OGRFieldDefn defn(f.name, f.type);
    if (layer->CreateField(&defn) != OGRERR_NONE) throw InputError(path, std::string(name) + "." + f.name, "", "GDAL could not create the field: " + GdalError());
  }
  return layer;
}

class FeatureWriter {
 public:
  FeatureWriter(OGRLayer* layer, const std::string& path) : layer_(layer), path_(path), f_(OGRFeature::CreateFeature(layer->GetLayerDefn())) {}
  ~FeatureWriter() { OGRFeature::DestroyFeature(f_); }
  FeatureWriter(const FeatureWriter&) = delete;
  FeatureWriter& operator=(const FeatureWriter&) = delete;
  OGRFeature* f() { return f_; }
  void Commit() {
    f_->SetFID(OGRNullFID);
    if (layer_->CreateFeature(f_) != OGRERR_NONE) throw InputError(path_, layer_->GetName(), "", "GDAL could not write a feature: " + GdalError());
  }

 private:
  OGRLayer* layer_;
  std::string path_;
  OGRFeature* f_;
};

void FsyncFile(const std::string& path, bool dir) {
  const int fd = ::open(path.c_str(), dir ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

}  // namespace

std::string ComputeMapRevision(const MapPackage& m) { return RevisionFromChecksums(LayerChecksums(m), m); }

std::string KeypointsLayerChecksum(const MapPackage& m) { return LayerChecksums(m).at("keypoints"); }

void WriteMapPackage(const std::string& path, MapPackage* m) {
  m->Check(path);
  m->format_major = kMapFormatMajor;
  m->format_minor = kMapFormatMinor;
  const std::map<std::string, std::string> sums = LayerChecksums(*m);
  m->revision = RevisionFromChecksums(sums, *m);
  InitGdal();
  GDALDriver* driver = GetGDALDriverManager()->GetDriverByName("GPKG");
  if (!driver) throw InternalError("GDAL has no GPKG driver");
  const std::string temp = path + ".tmp-" + std::to_string(::getpid()) + ".gpkg";
  std::remove(temp.c_str());
  GDALDataset* ds = driver->Create(temp.c_str(), 0, 0, 0, GDT_Unknown, nullptr);
  if (!ds) throw InputError(path, "output file", temp, "GDAL could not create it: " + GdalError());
  struct Closer {
    GDALDataset*& ds;
    std::string temp;
    bool done = false;
    ~Closer() {
      if (ds) GDALClose(ds);
      if (!done) std::remove(temp.c_str());
    }
  } closer{ds, temp};

  const Georeference& g = m->georeference;
  const std::unique_ptr<OGRSpatialReference> srs = SrsFor(g.crs());
  auto to_crs = [&](const Eigen::Vector3d& p) { return g.IsGeoreferenced() ? g.CrsFromMap(p) : p; };

  auto in_transaction = [&](const std::function<void()>& body) {
    if (ds->StartTransaction() != OGRERR_NONE) throw InputError(path, "transaction", "", GdalError());
    body();
    if (ds->CommitTransaction() != OGRERR_NONE) throw InputError(path, "transaction", "", "commit failed: " + GdalError());
  };

  // Metadata and georeference.
  OGRLayer* meta = CreateLayer(ds, "geoloc_metadata", nullptr, wkbNone, {{"key", OFTString}, {"value", OFTString}}, path);
  const std::vector<std::pair<std::string, std::string>> kv = {
      {"format", kFormatName},
      {"format_version", std::to_string(m->format_major) + "." + std::to_string(m->format_minor)},
      {"revision", m->revision},
      {"parent_revision", m->parent_revision},
      {"title", m->title},
      {"written_by", std::string("geoloc ") + kVersionString},
      {"written_utc", UtcTimestamp()}};
  in_transaction([&] {
    for (const auto& [k, v] : kv) {
      FeatureWriter w(meta, path);
      w.f()->SetField("key", k.c_str());
      w.f()->SetField("value", v.c_str());
      w.Commit();
    }
  });
  OGRLayer* sums_layer = CreateLayer(ds, "geoloc_checksums", nullptr, wkbNone, {{"layer", OFTString}, {"sha256", OFTString}}, path);
  in_transaction([&] {
    for (const auto& [layer, sum] : sums) {
      FeatureWriter w(sums_layer, path);
      w.f()->SetField("layer", layer.c_str());
      w.f()->SetField("sha256", sum.c_str());
      w.Commit();
    }
  });
  OGRLayer* geo = CreateLayer(ds, "georeference", nullptr, wkbNone,
                              {{"crs", OFTString}, {"scale", OFTReal}, {"qw", OFTReal}, {"qx", OFTReal}, {"qy", OFTReal},
                               {"qz", OFTReal}, {"tx", OFTReal}, {"ty", OFTReal}, {"tz", OFTReal}, {"enu_lat_deg", OFTReal},
                               {"enu_lon_deg", OFTReal}, {"enu_h_m", OFTReal}, {"method", OFTString}, {"num_points", OFTInteger},
                               {"num_inliers", OFTInteger}, {"rms_m", OFTReal}, {"residuals_json", OFTString}},
                              path);
  in_transaction([&] {
    FeatureWriter w(geo, path);
    const Eigen::Vector4d q = QuaternionToWxyz(g.crs_from_map().rotation);
    w.f()->SetField("crs", g.crs().ToString().c_str());
    w.f()->SetField("scale", g.crs_from_map().scale);
    w.f()->SetField("qw", q[0]);
    w.f()->SetField("qx", q[1]);
    w.f()->SetField("qy", q[2]);
    w.f()->SetField("qz", q[3]);
    w.f()->SetField("tx", g.crs_from_map().translation.x());
    w.f()->SetField("ty", g.crs_from_map().translation.y());
    w.f()->SetField("tz", g.crs_from_map().translation.z());
    w.f()->SetField("enu_lat_deg", g.enu_origin().lat_deg);
    w.f()->SetField("enu_lon_deg", g.enu_origin().lon_deg);
    w.f()->SetField("enu_h_m", g.enu_origin().h_m);
    w.f()->SetField("method", m->georeference_quality.method.c_str());
    w.f()->SetField("num_points", m->georeference_quality.num_points);
    w.f()->SetField("num_inliers", m->georeference_quality.num_inliers);
    w.f()->SetField("rms_m", m->georeference_quality.rms_m);
    w.f()->SetField("residuals_json", m->georeference_quality.residuals_json.c_str());
    w.Commit();
  });

  // GIS layers. Map-frame values are attributes (exact); the geometry is their view in the CRS.
  OGRLayer* planes = CreateLayer(ds, "vertical_planes", srs.get(), wkbLineString25D,
                                 {{"plane_id", OFTInteger}, {"nx", OFTReal}, {"ny", OFTReal}, {"offset_m", OFTReal},
                                  {"ax", OFTReal}, {"ay", OFTReal}, {"bx", OFTReal}, {"by", OFTReal}, {"z_min_m", OFTReal},
                                  {"z_max_m", OFTReal}, {"num_points", OFTInteger}, {"rms_m", OFTReal}, {"source", OFTString},
                                  {"outward", OFTInteger}},
                                 path);
  in_transaction([&] {
    for (const VerticalPlane& p : m->planes) {
      FeatureWriter w(planes, path);
      OGRFeature* f = w.f();
      f->SetField("plane_id", p.id);
      f->SetField("nx", p.normal.x());
      f->SetField("ny", p.normal.y());
      f->SetField("offset_m", p.offset_m);
      f->SetField("ax", p.a.x());
      f->SetField("ay", p.a.y());
      f->SetField("bx", p.b.x());
      f->SetField("by", p.b.y());
      f->SetField("z_min_m", p.z_min_m);
      f->SetField("z_max_m", p.z_max_m);
      f->SetField("num_points", p.num_points);
      f->SetField("rms_m", p.rms_m);
      f->SetField("source", p.source.c_str());
      f->SetField("outward", p.outward ? 1 : 0);
      OGRLineString ls;
      for (const Eigen::Vector2d& e : {p.a, p.b}) {
        const Eigen::Vector3d c = to_crs(Eigen::Vector3d(e.x(), e.y(), p.z_min_m));
        ls.addPoint(c.x(), c.y(), c.z());
      }
      f->SetGeometry(&ls);
      w.Commit();
    }
  });
  OGRLayer* outlines = CreateLayer(ds, "outlines", srs.get(), wkbPolygon25D,
                                   {{"plane_id", OFTInteger}, {"alpha_m", OFTReal}, {"ring_map_xyz", OFTBinary}}, path);
  in_transaction([&] {
    for (const PlaneOutline& o : m->outlines) {
      FeatureWriter w(outlines, path);
      w.f()->SetField("plane_id", o.plane_id);
      w.f()->SetField("alpha_m", o.alpha_m);
      w.f()->SetField(w.f()->GetFieldIndex("ring_map_xyz"), static_cast<int>(o.ring.size() * sizeof(Eigen::Vector3d)),
                      reinterpret_cast<const GByte*>(o.ring.data()));
      if (o.ring.size() >= 3) {
        OGRLinearRing ring;
        for (const Eigen::Vector3d& v : o.ring) {
          const Eigen::Vector3d c = to_crs(v);
          ring.addPoint(c.x(), c.y(), c.z());
        }
        ring.closeRings();
        OGRPolygon poly;
        poly.addRing(&ring);
        w.f()->SetGeometry(&poly);
      }
      w.Commit();
    }
  });
  OGRLayer* levels = CreateLayer(ds, "height_levels", nullptr, wkbNone,
                                 {{"level_id", OFTInteger}, {"z_m", OFTReal}, {"weight", OFTReal}}, path);
  in_transaction([&] {
    for (const HeightLevel& l : m->levels) {
      FeatureWriter w(levels, path);
      w.f()->SetField("level_id", l.id);
      w.f()->SetField("z_m", l.z_m);
      w.f()->SetField("weight", l.weight);
      w.Commit();
    }
  });
  std::map<int, double> level_z;
  for (const HeightLevel& l : m->levels) level_z[l.id] = l.z_m;
  OGRLayer* segments = CreateLayer(ds, "segments", srs.get(), wkbLineString25D,
                                   {{"segment_id", OFTInteger}, {"level_id", OFTInteger}, {"plane_id", OFTInteger},
                                    {"ax", OFTReal}, {"ay", OFTReal}, {"bx", OFTReal}, {"by", OFTReal}, {"z_m", OFTReal}},
                                   path);
  in_transaction([&] {
    for (const LevelSegment& s : m->segments) {
      FeatureWriter w(segments, path);
      OGRFeature* f = w.f();
      f->SetField("segment_id", s.id);
      f->SetField("level_id", s.level_id);
      f->SetField("plane_id", s.plane_id);
      f->SetField("ax", s.a.x());
      f->SetField("ay", s.a.y());
      f->SetField("bx", s.b.x());
      f->SetField("by", s.b.y());
      f->SetField("z_m", level_z[s.level_id]);
      OGRLineString ls;
      for (const Eigen::Vector2d& e : {s.a, s.b}) {
        const Eigen::Vector3d c = to_crs(Eigen::Vector3d(e.x(), e.y(), level_z[s.level_id]));
        ls.addPoint(c.x(), c.y(), c.z());
      }
      f->SetGeometry(&ls);
      w.Commit();
    }
  });
  OGRLayer* corners = CreateLayer(ds, "corners", srs.get(), wkbPoint25D,
                                  {{"corner_id", OFTInteger}, {"level_id", OFTInteger}, {"x", OFTReal}, {"y", OFTReal},
                                   {"z", OFTReal}, {"segment_a", OFTInteger}, {"segment_b", OFTInteger}},
                                  path);
  in_transaction([&] {
    for (const LevelCorner& c : m->corners) {
      FeatureWriter w(corners, path);
      OGRFeature* f = w.f();
      f->SetField("corner_id", c.id);
      f->SetField("level_id", c.level_id);
      f->SetField("x", c.point.x());
      f->SetField("y", c.point.y());
      f->SetField("z", c.point.z());
      f->SetField("segment_a", c.segment_a);
      f->SetField("segment_b", c.segment_b);
      const Eigen::Vector3d p = to_crs(c.point);
      OGRPoint pt(p.x(), p.y(), p.z());
      f->SetGeometry(&pt);
      w.Commit();
    }
  });
  OGRLayer* cams = CreateLayer(ds, "prior_images", srs.get(), wkbPoint25D,
                               {{"image_id", OFTInteger}, {"name", OFTString}, {"camera_model", OFTString},
                                {"width", OFTInteger}, {"height", OFTInteger}, {"params_f64", OFTBinary}, {"qw", OFTReal},
                                {"qx", OFTReal}, {"qy", OFTReal}, {"qz", OFTReal}, {"tx", OFTReal}, {"ty", OFTReal},
                                {"tz", OFTReal}, {"image_sha256", OFTString}},
                               path);
  in_transaction([&] {
    for (const PriorImage& im : m->images) {
      FeatureWriter w(cams, path);
      OGRFeature* f = w.f();
      const Eigen::Vector4d q = QuaternionToWxyz(im.cam_from_map.rotation);
      f->SetField("image_id", im.id);
      f->SetField("name", im.name.c_str());
      f->SetField("camera_model", CameraModelName(im.camera.model_id));
      f->SetField("width", im.camera.width);
      f->SetField("height", im.camera.height);
      f->SetField(f->GetFieldIndex("params_f64"), static_cast<int>(im.camera.params.size() * sizeof(double)),
                  reinterpret_cast<const GByte*>(im.camera.params.data()));
      f->SetField("qw", q[0]);
      f->SetField("qx", q[1]);
      f->SetField("qy", q[2]);
      f->SetField("qz", q[3]);
      f->SetField("tx", im.cam_from_map.translation.x());
      f->SetField("ty", im.cam_from_map.translation.y());
      f->SetField("tz", im.cam_from_map.translation.z());
      f->SetField("image_sha256", im.image_sha256.c_str());
      const Eigen::Vector3d c = to_crs(im.cam_from_map.InverseTranslation());
      OGRPoint pt(c.x(), c.y(), c.z());
      f->SetGeometry(&pt);
      w.Commit();
    }
  });
  OGRLayer* kps = CreateLayer(ds, "keypoints", nullptr, wkbNone,
                              {{"image_id", OFTInteger}, {"descriptor_type", OFTString}, {"num_keypoints", OFTInteger},
                               {"num_with_point", OFTInteger}, {"keypoints_f32", OFTBinary}, {"descriptors_u8", OFTBinary},
                               {"points_f64", OFTBinary}},
                              path);
  OGRLayer* kp_points = CreateLayer(ds, "keypoint_points", srs.get(), wkbPoint25D,
                                    {{"image_id", OFTInteger}, {"keypoint", OFTInteger}}, path);
  in_transaction([&] {
    for (const ImageKeypoints& k : m->keypoints) {
      FeatureWriter w(kps, path);
      OGRFeature* f = w.f();
      f->SetField("image_id", k.image_id);
      f->SetField("descriptor_type", k.descriptor_type.c_str());
      f->SetField("num_keypoints", static_cast<int>(k.keypoints.size()));
      f->SetField("num_with_point", static_cast<int>(k.NumWithPoint()));
      f->SetField(f->GetFieldIndex("keypoints_f32"), static_cast<int>(k.keypoints.size() * sizeof(Eigen::Vector4f)), reinterpret_cast<const GByte*>(k.keypoints.data()));
      f->SetField(f->GetFieldIndex("descriptors_u8"), static_cast<int>(k.descriptors.size()), k.descriptors.data());
      f->SetField(f->GetFieldIndex("points_f64"), static_cast<int>(k.points.size() * sizeof(Eigen::Vector3d)), reinterpret_cast<const GByte*>(k.points.data()));
      w.Commit();
      for (size_t i = 0; i < k.points.size(); ++i) {
        if (!k.points[i].allFinite()) continue;
        FeatureWriter pw(kp_points, path);
        pw.f()->SetField("image_id", k.image_id);
        pw.f()->SetField("keypoint", static_cast<int>(i));
        const Eigen::Vector3d c = to_crs(k.points[i]);
        OGRPoint pt(c.x(), c.y(), c.z());
        pw.f()->SetGeometry(&pt);
        pw.Commit();
      }
    }
  });
  if (m->descriptor_index && m->descriptor_index->keypoints_sha256 != sums.at("keypoints")) {
    GEOLOC_LOG(kWarning) << path << ": the stored descriptor index was built from other keypoints: not written (rebuild it with geoloc-map index)";
    m->descriptor_index.reset();
  }
  if (m->descriptor_index) {
    // Derived data (docs/formats/map-package.md, "Stored descriptor index"): its own checksum, not in the revision.
    const StoredDescriptorIndex& di = *m->descriptor_index;
    OGRLayer* dl = CreateLayer(ds, "geoloc_descriptor_index", nullptr, wkbNone,
                               {{"kind", OFTString}, {"params", OFTString}, {"keypoints_sha256", OFTString}, {"sha256", OFTString},
                                {"num_bytes", OFTInteger64}, {"data", OFTBinary}},
                               path);
    in_transaction([&] {
      FeatureWriter w(dl, path);
      OGRFeature* f = w.f();
      f->SetField("kind", di.kind.c_str());
      f->SetField("params", di.params.c_str());
      f->SetField("keypoints_sha256", di.keypoints_sha256.c_str());
      f->SetField("sha256", Sha256Hex(di.data.data(), di.data.size()).c_str());
      f->SetField("num_bytes", static_cast<GIntBig>(di.data.size()));
      f->SetField(f->GetFieldIndex("data"), static_cast<int>(di.data.size()), di.data.data());
      w.Commit();
    });
  }
  OGRLayer* prov = CreateLayer(ds, "provenance", nullptr, wkbNone,
                               {{"layer", OFTString}, {"tool", OFTString}, {"command_line", OFTString},
                                {"parameters_json", OFTString}, {"inputs_json", OFTString}, {"time_utc", OFTString}},
                               path);
  in_transaction([&] {
    for (const LayerProvenance& p : m->provenance) {
      FeatureWriter w(prov, path);
      w.f()->SetField("layer", p.layer.c_str());
      w.f()->SetField("tool", p.tool.c_str());
      w.f()->SetField("command_line", p.command_line.c_str());
      w.f()->SetField("parameters_json", p.parameters_json.c_str());
      w.f()->SetField("inputs_json", p.inputs_json.c_str());
      w.f()->SetField("time_utc", p.time_utc.c_str());
      w.Commit();
    }
  });
  CPLErrorReset();
  GDALClose(ds);  // returns void in GDAL 3.6: check the error state instead
  ds = nullptr;
  if (CPLGetLastErrorType() >= CE_Failure) {
    throw InputError(path, "output file", temp, "GDAL failed to finish writing: " + GdalError());
  }
  FsyncFile(temp, false);
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    throw InputError(path, "output file", path, std::string("cannot rename the temporary file onto it: ") + std::strerror(errno));
  }
  closer.done = true;
  const size_t slash = path.find_last_of('/');
  FsyncFile(slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash)), true);
}

// ------------------------------------------------------------------------------------------------------------
// Reading through SQLite.

namespace {

class Db {
 public:
  explicit Db(const std::string& path) : path_(path) {
    if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
      const std::string msg = db_ ? sqlite3_errmsg(db_) : "cannot open";
      sqlite3_close(db_);
      db_ = nullptr;
      throw InputError(path, "file", path, "SQLite cannot open it: " + msg);
    }
    // Pages read through a memory map (no read call per 4 kB page): the keypoint and index BLOBs span tens of
    // thousands of overflow pages.
    sqlite3_exec(db_, "PRAGMA mmap_size = 4294967296", nullptr, nullptr, nullptr);
  }
  ~Db() { sqlite3_close(db_); }
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;

  class Stmt {
   public:
    Stmt(Db& db, const std::string& sql) : db_(db) {
      if (sqlite3_prepare_v2(db.db_, sql.c_str(), -1, &s_, nullptr) != SQLITE_OK) {
        const std::string msg = sqlite3_errmsg(db.db_);
        sqlite3_finalize(s_);
        throw InputError(db.path_, "SQL", sql.substr(0, 80), "the package's schema is not as expected: " + msg);
      }
    }
    ~Stmt() { sqlite3_finalize(s_); }
    Stmt(const Stmt&) = delete;
    Stmt& operator=(const Stmt&) = delete;
    bool Step() {
      const int rc = sqlite3_step(s_);
      if (rc == SQLITE_ROW) return true;
      if (rc == SQLITE_DONE) return false;
      throw InputError(db_.path_, "SQLite", sqlite3_errmsg(db_.db_), "the file is corrupt or truncated");
    }
    int Int(int c) const { return sqlite3_column_int(s_, c); }
    long long Int64(int c) const { return sqlite3_column_int64(s_, c); }
    double Real(int c) const { return sqlite3_column_double(s_, c); }
    std::string Text(int c) const {
      const unsigned char* t = sqlite3_column_text(s_, c);
      return t ? reinterpret_cast<const char*>(t) : "";
    }
    // The column's bytes without a copy (valid until the next Step); size in *bytes.
    const std::uint8_t* BlobView(int c, size_t* bytes) const {
      const void* p = sqlite3_column_blob(s_, c);
      *bytes = p ? static_cast<size_t>(sqlite3_column_bytes(s_, c)) : 0;
      return static_cast<const std::uint8_t*>(p);
    }
    std::string Blob(int c) const {
      const void* p = sqlite3_column_blob(s_, c);
      return p ? std::string(static_cast<const char*>(p), static_cast<size_t>(sqlite3_column_bytes(s_, c))) : std::string();
    }

   private:
    Db& db_;
    sqlite3_stmt* s_ = nullptr;
  };

  // Reads a BLOB cell straight into *out (SQLite's incremental I/O: no intermediate copy of a large BLOB). The
  // buffer is advised to use transparent huge pages before it is first touched: far fewer page faults.
  void ReadBlob(const char* table, const char* column, long long rowid, std::vector<std::uint8_t>* out) {
    sqlite3_blob* blob = nullptr;
    if (sqlite3_blob_open(db_, "main", table, column, rowid, 0, &blob) != SQLITE_OK) {
      const std::string msg = sqlite3_errmsg(db_);
      sqlite3_blob_close(blob);
      throw InputError(path_, std::string(table) + "." + column, "row " + std::to_string(rowid), "cannot read the BLOB: " + msg);
    }
    const size_t n = static_cast<size_t>(sqlite3_blob_bytes(blob));
    out->clear();
    out->shrink_to_fit();
    out->reserve(n);
#ifdef MADV_HUGEPAGE
    constexpr std::uintptr_t kHuge = 2u << 20;
    const std::uintptr_t begin = (reinterpret_cast<std::uintptr_t>(out->data()) + kHuge - 1) & ~(kHuge - 1);
    const std::uintptr_t end = (reinterpret_cast<std::uintptr_t>(out->data()) + n) & ~(kHuge - 1);
    if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#endif
    out->resize(n);
    const int rc = n > 0 ? sqlite3_blob_read(blob, out->data(), static_cast<int>(n), 0) : SQLITE_OK;
    sqlite3_blob_close(blob);
    if (rc != SQLITE_OK) throw InputError(path_, std::string(table) + "." + column, std::to_string(n) + " bytes", "the file is corrupt or truncated");
  }

  bool HasTable(const std::string& name) {
    Stmt s(*this, "SELECT count(*) FROM sqlite_master WHERE type='table' AND name='" + name + "'");
    return s.Step() && s.Int(0) > 0;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
};

const std::vector<std::string> kRequiredTables = {"gpkg_contents", "geoloc_metadata", "geoloc_checksums", "georeference",
                                                  "vertical_planes", "outlines", "height_levels", "segments", "corners",
                                                  "prior_images", "keypoints", "keypoint_points", "provenance"};

void CheckFileHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "file", path, "cannot open for reading");
  char head[100] = {0};
  in.read(head, 100);
  if (in.gcount() < 100 || std::memcmp(head, "SQLite format 3", 16) != 0) {
    throw InputError(path, "file header", in.gcount() < 16 ? "(too short)" : std::string(head, 15),
                     "not a GeoPackage/SQLite file (or truncated to " + std::to_string(in.gcount()) + " bytes)");
  }
  // SQLite: page size at offset 16 (big-endian, 1 = 65536), page count at 28: the file must hold them all.
  const unsigned page = (static_cast<unsigned char>(head[16]) << 8) | static_cast<unsigned char>(head[17]);
  const std::uint64_t page_size = page == 1 ? 65536 : page;
  const std::uint64_t pages = (static_cast<std::uint64_t>(static_cast<unsigned char>(head[28])) << 24) |
                              (static_cast<std::uint64_t>(static_cast<unsigned char>(head[29])) << 16) |
                              (static_cast<std::uint64_t>(static_cast<unsigned char>(head[30])) << 8) |
                              static_cast<unsigned char>(head[31]);
  in.seekg(0, std::ios::end);
  const auto size = static_cast<std::uint64_t>(in.tellg());
  if (pages > 0 && size < pages * page_size) {
    throw InputError(path, "file size", std::to_string(size) + " bytes",
                     "truncated: the SQLite header declares " + std::to_string(pages) + " pages of " +
                         std::to_string(page_size) + " bytes (" + std::to_string(pages * page_size) + " bytes)");
  }
  const std::uint32_t app_id = (static_cast<std::uint32_t>(static_cast<unsigned char>(head[68])) << 24) |
                               (static_cast<std::uint32_t>(static_cast<unsigned char>(head[69])) << 16) |
                               (static_cast<std::uint32_t>(static_cast<unsigned char>(head[70])) << 8) |
                               static_cast<unsigned char>(head[71]);
  if (app_id != 0x47504B47u) {  // "GPKG"
    throw InputError(path, "application_id", std::to_string(app_id), "not a GeoPackage (expected 'GPKG')");
  }
}

std::map<std::string, std::string> ReadMetadata(Db& db) {
  std::map<std::string, std::string> meta;
  Db::Stmt s(db, "SELECT key, value FROM geoloc_metadata");
  while (s.Step()) meta[s.Text(0)] = s.Text(1);
  return meta;
}

// The quaternion exactly as stored (no renormalization, so that checksums over the read values match the written
// ones); refuses values that are not a unit quaternion.
Eigen::Quaterniond StoredQuaternion(const std::string& path, const std::string& where, double w, double x, double y, double z) {
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  if (!std::isfinite(n) || std::abs(n - 1.0) > 1e-9) {
    throw InputError(path, where + " qw qx qy qz", FormatValue(w) + " " + FormatValue(x) + " " + FormatValue(y) + " " + FormatValue(z),
                     "expected a unit quaternion");
  }
  return Eigen::Quaterniond(w, x, y, z);
}

void ParseVersion(const std::string& path, const std::string& v, int* major, int* minor) {
  if (std::sscanf(v.c_str(), "%d.%d", major, minor) != 2) {
    throw InputError(path, "geoloc_metadata.format_version", v, "expected <major>.<minor>");
  }
}

}  // namespace

std::string ReadMapFormatVersion(const std::string& path) {
  CheckFileHeader(path);
  Db db(path);
  if (!db.HasTable("geoloc_metadata")) throw InputError(path, "table geoloc_metadata", "(missing)", "not a geoloc map package");
  const auto meta = ReadMetadata(db);
  const auto it = meta.find("format_version");
  if (it == meta.end()) throw InputError(path, "geoloc_metadata.format_version", "(missing)", "not a geoloc map package");
  return it->second;
}

MapPackage ReadMapPackage(const std::string& path, const MapReadOptions& options) {
  CheckFileHeader(path);
  Db db(path);
  {
    Db::Stmt check(db, "PRAGMA quick_check");
    std::string result;
    while (check.Step()) result += check.Text(0) + " ";
    if (result != "ok ") throw InputError(path, "SQLite integrity check", result.substr(0, 200), "the file is corrupt");
  }
  if (!db.HasTable("geoloc_metadata")) throw InputError(path, "table geoloc_metadata", "(missing)", "not a geoloc map package (a GeoPackage without geoloc's tables)");
  const auto meta = ReadMetadata(db);
  if (meta.count("format") == 0 || meta.at("format") != kFormatName) {
    throw InputError(path, "geoloc_metadata.format", meta.count("format") ? meta.at("format") : "(missing)", std::string("expected ") + kFormatName);
  }
  MapPackage m;
  ParseVersion(path, meta.count("format_version") ? meta.at("format_version") : "", &m.format_major, &m.format_minor);
  const std::string ours = std::to_string(kMapFormatMajor) + "." + std::to_string(kMapFormatMinor);
  if (m.format_major > kMapFormatMajor) {
    throw InputError(path, "format_version", meta.at("format_version"),
                     "this map was written by a newer geoloc (format " + meta.at("format_version") +
                         "); this geoloc " + kVersionString + " reads format " + std::to_string(kMapFormatMajor) +
                         ".x (writes " + ours + "): upgrade geoloc");
  }
  if (m.format_major < kMapFormatMajor) {
    throw InputError(path, "format_version", meta.at("format_version"),
                     "an older major format; run `geoloc-map upgrade` to migrate it to " + ours);
  }
  if (m.format_minor > kMapFormatMinor) {
    GEOLOC_LOG(kWarning) << path << ": format " << meta.at("format_version") << " is newer than this geoloc's " << ours
                         << "; reading the parts this version knows";
  }
  for (const std::string& t : kRequiredTables) {
    if (!db.HasTable(t)) throw InputError(path, "table " + t, "(missing)", "a geoloc map package " + ours + " has this table");
  }
  m.revision = meta.count("revision") ? meta.at("revision") : "";
  m.parent_revision = meta.count("parent_revision") ? meta.at("parent_revision") : "";
  m.title = meta.count("title") ? meta.at("title") : "";

  {
    Db::Stmt s(db, "SELECT crs, scale, qw, qx, qy, qz, tx, ty, tz, enu_lat_deg, enu_lon_deg, enu_h_m, method, num_points, "
                   "num_inliers, rms_m, residuals_json FROM georeference");
    if (!s.Step()) throw InputError(path, "table georeference", "empty", "expected one row");
    const Crs crs = Crs::Parse(s.Text(0), path + ": georeference.crs");
    if (crs.IsGeoreferenced()) {
      Sim3d sim;
      sim.scale = s.Real(1);
      sim.rotation = StoredQuaternion(path, "georeference", s.Real(2), s.Real(3), s.Real(4), s.Real(5));
      sim.translation = Eigen::Vector3d(s.Real(6), s.Real(7), s.Real(8));
      m.georeference = Georeference(crs, sim, Geodetic{s.Real(9), s.Real(10), s.Real(11)});
    }
    m.georeference_quality.method = s.Text(12);
    m.georeference_quality.num_points = s.Int(13);
    m.georeference_quality.num_inliers = s.Int(14);
    m.georeference_quality.rms_m = s.Real(15);
    m.georeference_quality.residuals_json = s.Text(16);
  }
  {
    const bool has_outward = m.format_minor >= 2;  // the column came with format 1.2
    Db::Stmt s(db, std::string("SELECT plane_id, nx, ny, offset_m, ax, ay, bx, by, z_min_m, z_max_m, num_points, rms_m, source") +
                       (has_outward ? ", outward" : "") + " FROM vertical_planes ORDER BY fid");
    while (s.Step()) {
      VerticalPlane p;
      p.id = s.Int(0);
      p.normal = {s.Real(1), s.Real(2)};
      p.offset_m = s.Real(3);
      p.a = {s.Real(4), s.Real(5)};
      p.b = {s.Real(6), s.Real(7)};
      p.z_min_m = s.Real(8);
      p.z_max_m = s.Real(9);
      p.num_points = s.Int(10);
      p.rms_m = s.Real(11);
      p.source = s.Text(12);
      if (has_outward) {
        const int outward = s.Int(13);
        if (outward != 0 && outward != 1) throw InputError(path, "vertical_planes.outward (plane " + std::to_string(p.id) + ")", std::to_string(outward), "expected 0 or 1");
        p.outward = outward == 1;
      }
      m.planes.push_back(p);
    }
  }
  {
    Db::Stmt s(db, "SELECT plane_id, alpha_m, ring_map_xyz FROM outlines ORDER BY fid");
    while (s.Step()) {
      PlaneOutline o;
      o.plane_id = s.Int(0);
      o.alpha_m = s.Real(1);
      const std::string blob = s.Blob(2);
      if (blob.size() % sizeof(Eigen::Vector3d)) throw InputError(path, "outlines.ring_map_xyz", std::to_string(blob.size()) + " bytes", "expected a multiple of 24");
      o.ring.resize(blob.size() / sizeof(Eigen::Vector3d));
      std::memcpy(static_cast<void*>(o.ring.data()), blob.data(), blob.size());
      m.outlines.push_back(std::move(o));
    }
  }
  {
    Db::Stmt s(db, "SELECT level_id, z_m, weight FROM height_levels ORDER BY fid");
    while (s.Step()) m.levels.push_back(HeightLevel{s.Int(0), s.Real(1), s.Real(2)});
  }
  {
    Db::Stmt s(db, "SELECT segment_id, level_id, plane_id, ax, ay, bx, by FROM segments ORDER BY fid");
    while (s.Step()) m.segments.push_back(LevelSegment{s.Int(0), s.Int(1), s.Int(2), {s.Real(3), s.Real(4)}, {s.Real(5), s.Real(6)}});
  }
  {
    Db::Stmt s(db, "SELECT corner_id, level_id, x, y, z, segment_a, segment_b FROM corners ORDER BY fid");
    while (s.Step()) m.corners.push_back(LevelCorner{s.Int(0), s.Int(1), {s.Real(2), s.Real(3), s.Real(4)}, s.Int(5), s.Int(6)});
  }
  {
    Db::Stmt s(db, "SELECT image_id, name, camera_model, width, height, params_f64, qw, qx, qy, qz, tx, ty, tz, image_sha256 FROM prior_images ORDER BY fid");
    while (s.Step()) {
      PriorImage im;
      im.id = s.Int(0);
      im.name = s.Text(1);
      im.camera.model_id = CameraModelFromName(s.Text(2));
      im.camera.width = s.Int(3);
      im.camera.height = s.Int(4);
      const std::string params = s.Blob(5);
      if (params.size() % sizeof(double)) throw InputError(path, "prior_images.params_f64", std::to_string(params.size()) + " bytes", "expected a multiple of 8");
      im.camera.params.resize(params.size() / sizeof(double));
      std::memcpy(im.camera.params.data(), params.data(), params.size());
      im.cam_from_map.rotation = StoredQuaternion(path, "prior_images[" + std::to_string(im.id) + "]", s.Real(6), s.Real(7), s.Real(8), s.Real(9));
      im.cam_from_map.translation = Eigen::Vector3d(s.Real(10), s.Real(11), s.Real(12));
      im.image_sha256 = s.Text(13);
      m.images.push_back(std::move(im));
    }
  }
  if (options.load_keypoints) {
    Db::Stmt s(db, "SELECT image_id, descriptor_type, num_keypoints, keypoints_f32, descriptors_u8, points_f64 FROM keypoints ORDER BY fid");
    while (s.Step()) {
      ImageKeypoints k;
      k.image_id = s.Int(0);
      k.descriptor_type = s.Text(1);
      const size_t n = static_cast<size_t>(s.Int(2));
      // Copied straight from SQLite's buffers (the largest layer: no intermediate copy, no zero-filling).
      size_t kp_bytes = 0, desc_bytes = 0, pts_bytes = 0;
      const std::uint8_t* kp = s.BlobView(3, &kp_bytes);
      const std::uint8_t* desc = s.BlobView(4, &desc_bytes);
      const std::uint8_t* pts = s.BlobView(5, &pts_bytes);
      if (kp_bytes != n * sizeof(Eigen::Vector4f) || desc_bytes != n * 128 || pts_bytes != n * sizeof(Eigen::Vector3d)) {
        throw InputError(path, "keypoints[image " + std::to_string(k.image_id) + "]", std::to_string(n) + " keypoints",
                         "BLOB sizes disagree with num_keypoints (" + std::to_string(kp_bytes) + ", " +
                             std::to_string(desc_bytes) + ", " + std::to_string(pts_bytes) + " bytes)");
      }
      if (n > 0) {
        // Eigen's default constructors leave the values uninitialized: resize + memcpy is one pass (and SQLite's
        // buffers need not be aligned for Eigen's types, so they are not read as such).
        k.keypoints.resize(n);
        k.points.resize(n);
        std::memcpy(static_cast<void*>(k.keypoints.data()), kp, kp_bytes);
        std::memcpy(static_cast<void*>(k.points.data()), pts, pts_bytes);
        k.descriptors.assign(desc, desc + desc_bytes);
      }
      m.keypoints.push_back(std::move(k));
    }
  }
  {
    Db::Stmt s(db, "SELECT layer, tool, command_line, parameters_json, inputs_json, time_utc FROM provenance ORDER BY fid");
    while (s.Step()) m.provenance.push_back(LayerProvenance{s.Text(0), s.Text(1), s.Text(2), s.Text(3), s.Text(4), s.Text(5)});
  }
  m.Check(path);
  std::map<std::string, std::string> stored;
  {
    Db::Stmt s(db, "SELECT layer, sha256 FROM geoloc_checksums");
    while (s.Step()) stored[s.Text(0)] = s.Text(1);
  }
  std::map<std::string, std::string> actual;
  if (options.verify_checksums) {
    actual = LayerChecksums(m);
    for (const auto& [layer, sum] : actual) {
      if (layer == "keypoints" && !options.load_keypoints) continue;
      const auto it = stored.find(layer);
      if (it == stored.end()) throw InputError(path, "geoloc_checksums", layer, "no checksum stored for this layer");
      if (it->second != sum) {
        throw InputError(path, "layer " + layer, "checksum " + sum.substr(0, 12) + "...",
                         "does not match the stored " + it->second.substr(0, 12) + "...: the package was modified outside geoloc or is corrupt");
      }
    }
    if (options.load_keypoints && RevisionFromChecksums(actual, m) != m.revision) {
      throw InputError(path, "geoloc_metadata.revision", m.revision.substr(0, 12) + "...", "does not match the content");
    }
  }
  if (options.load_keypoints && options.load_descriptor_index && db.HasTable("geoloc_descriptor_index")) {
    Db::Stmt s(db, "SELECT kind, params, keypoints_sha256, sha256, num_bytes, rowid FROM geoloc_descriptor_index");
    if (s.Step()) {
      StoredDescriptorIndex di;
      di.kind = s.Text(0);
      di.params = s.Text(1);
      di.keypoints_sha256 = s.Text(2);
      const std::string sha = s.Text(3);
      db.ReadBlob("geoloc_descriptor_index", "data", s.Int64(5), &di.data);
      const size_t blob_bytes = di.data.size();
      if (static_cast<long long>(blob_bytes) != s.Int64(4)) {
        throw InputError(path, "geoloc_descriptor_index.data", std::to_string(blob_bytes) + " bytes", "expected " + std::to_string(s.Int64(4)) + " (truncated?)");
      }
      if (options.verify_checksums && Sha256Hex(di.data.data(), blob_bytes) != sha) {
        throw InputError(path, "geoloc_descriptor_index.sha256", sha.substr(0, 12) + "...", "does not match the stored index: corrupt package");
      }
      const std::string keypoints_sum = options.verify_checksums ? actual.at("keypoints") : (stored.count("keypoints") ? stored.at("keypoints") : "");
      if (di.keypoints_sha256 != keypoints_sum) {
        GEOLOC_LOG(kWarning) << path << ": the stored descriptor index was built from other keypoints (" << di.keypoints_sha256.substr(0, 12)
                             << " vs " << keypoints_sum.substr(0, 12) << "): ignored; rebuild it with geoloc-map index";
      } else {
        m.descriptor_index = std::move(di);
      }
    }
  }
  return m;
}

}  // namespace geoloc
