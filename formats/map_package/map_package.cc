#include "formats/map_package/map_package.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "formats/core/error.h"

namespace geoloc {

size_t ImageKeypoints::NumWithPoint() const {
  size_t n = 0;
  for (const Eigen::Vector3d& p : points) n += p.allFinite();
  return n;
}

namespace {
template <typename T>
std::set<int> Ids(const std::vector<T>& items, const std::string& layer, ErrorCollector* errors) {
  std::set<int> ids;
  for (const T& item : items) {
    if (!ids.insert(item.id).second) errors->Add(layer + " id", std::to_string(item.id), "duplicate id");
  }
  return ids;
}
}  // namespace

void MapPackage::Check(const std::string& source) const {
  ErrorCollector errors(source);
  const std::set<int> plane_ids = Ids(planes, "planes", &errors);
  const std::set<int> level_ids = Ids(levels, "height_levels", &errors);
  const std::set<int> segment_ids = Ids(segments, "segments", &errors);
  Ids(corners, "corners", &errors);
  const std::set<int> image_ids = Ids(images, "prior_images", &errors);
  for (const VerticalPlane& p : planes) {
    const std::string r = "planes[" + std::to_string(p.id) + "]";
    if (!p.normal.allFinite() || std::abs(p.normal.norm() - 1) > 1e-6) errors.Add(r + ".normal", "", "expected a horizontal unit normal");
    if (!std::isfinite(p.offset_m) || !p.a.allFinite() || !p.b.allFinite() || !std::isfinite(p.z_min_m) || !std::isfinite(p.z_max_m)) {
      errors.Add(r, "non-finite", "expected finite coordinates");
    }
  }
  for (const PlaneOutline& o : outlines) {
    if (!plane_ids.count(o.plane_id)) errors.Add("outlines.plane_id", std::to_string(o.plane_id), "no plane has this id");
    for (const Eigen::Vector3d& v : o.ring) {
      if (!v.allFinite()) errors.Add("outlines[" + std::to_string(o.plane_id) + "]", "non-finite", "expected finite coordinates");
    }
  }
  for (const HeightLevel& l : levels) {
    if (!std::isfinite(l.z_m)) errors.Add("height_levels[" + std::to_string(l.id) + "].z_m", FormatValue(l.z_m), "expected finite");
  }
  for (const LevelSegment& s : segments) {
    const std::string r = "segments[" + std::to_string(s.id) + "]";
    if (!level_ids.count(s.level_id)) errors.Add(r + ".level_id", std::to_string(s.level_id), "no height level has this id");
    if (s.plane_id >= 0 && !plane_ids.count(s.plane_id)) errors.Add(r + ".plane_id", std::to_string(s.plane_id), "no plane has this id");
    if (!s.a.allFinite() || !s.b.allFinite()) errors.Add(r, "non-finite", "expected finite coordinates");
  }
  for (const LevelCorner& c : corners) {
    const std::string r = "corners[" + std::to_string(c.id) + "]";
    if (!level_ids.count(c.level_id)) errors.Add(r + ".level_id", std::to_string(c.level_id), "no height level has this id");
    for (int s : {c.segment_a, c.segment_b}) {
      if (s >= 0 && !segment_ids.count(s)) errors.Add(r + ".segment", std::to_string(s), "no segment has this id");
    }
    if (!c.point.allFinite()) errors.Add(r, "non-finite", "expected finite coordinates");
  }
  for (const PriorImage& im : images) {
    try {
      im.camera.Check(source + ": prior_images[" + std::to_string(im.id) + "].camera");
    } catch (const InputError& e) {
      errors.Add("prior_images[" + std::to_string(im.id) + "].camera", "", e.what());
    }
    if (!im.cam_from_map.translation.allFinite() || !im.cam_from_map.rotation.coeffs().allFinite()) {
      errors.Add("prior_images[" + std::to_string(im.id) + "].cam_from_map", "non-finite", "expected a finite pose");
    }
  }
  std::set<int> keypoint_images;
  for (const ImageKeypoints& k : keypoints) {
    const std::string r = "keypoints[image " + std::to_string(k.image_id) + "]";
    if (!image_ids.count(k.image_id)) errors.Add(r, std::to_string(k.image_id), "no prior image has this id");
    if (!keypoint_images.insert(k.image_id).second) errors.Add(r, std::to_string(k.image_id), "two keypoint sets for one image");
    if (k.descriptors.size() != 128 * k.keypoints.size()) {
      errors.Add(r + ".descriptors", std::to_string(k.descriptors.size()) + " bytes",
                 "expected 128 per keypoint (" + std::to_string(128 * k.keypoints.size()) + ")");
    }
    if (k.points.size() != k.keypoints.size()) {
      errors.Add(r + ".points", std::to_string(k.points.size()), "expected one (possibly NaN) point per keypoint (" + std::to_string(k.keypoints.size()) + ")");
    }
  }
  errors.ThrowIfAny();
}

std::optional<Sim3d> MapFromScanFrame(const MapPackage& map) {
  for (const LayerProvenance& p : map.provenance) {
    const auto j = nlohmann::json::parse(p.parameters_json, nullptr, false);
    if (!j.is_object() || !j.contains("map_from_scan")) continue;
    const auto& q = j["map_from_scan"]["qvec_wxyz"];
    const auto& s = j["map_from_scan"]["shift_subtracted_first"];
    if (!q.is_array() || q.size() != 4 || !s.is_array() || s.size() != 3) continue;
    const Eigen::Quaterniond r(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
    const Eigen::Vector3d shift(s[0].get<double>(), s[1].get<double>(), s[2].get<double>());
    return Sim3d(1.0, r, -(r * shift));
  }
  return std::nullopt;
}

std::vector<const LevelCorner*> CornersSeenFromAbove(const MapPackage& map) {
  std::set<int> segment_ids;
  for (const LevelSegment& s : map.segments) segment_ids.insert(s.id);
  std::vector<const LevelCorner*> tops;
  for (const LevelCorner& c : map.corners) {
    if (!segment_ids.count(c.segment_a) || !segment_ids.count(c.segment_b)) continue;
    bool replaced = false, lower = false;
    for (const LevelCorner*& top : tops) {
      if ((top->point.head<2>() - c.point.head<2>()).norm() > 0.3) continue;
      if (c.point.z() > top->point.z()) {
        top = &c;
        replaced = true;
      } else {
        lower = true;
      }
      break;
    }
    if (!replaced && !lower) tops.push_back(&c);
  }
  return tops;
}

bool MapFrameIsUnscaled(const MapPackage& map) {
  bool unscaled = false;
  for (const LayerProvenance& p : map.provenance) {
    const auto j = nlohmann::json::parse(p.parameters_json, nullptr, false);
    if (!j.is_object()) continue;
    if (j.contains("frame") && j["frame"] == "colmap-arbitrary") unscaled = true;
    if (j.contains("map_scaled_by")) unscaled = false;
  }
  return unscaled;
}

void ScaleMapFrame(double s, MapPackage* m) {
  GEOLOC_CHECK(std::isfinite(s) && s > 0, "ScaleMapFrame: scale must be positive");
  for (VerticalPlane& p : m->planes) {
    p.offset_m *= s;
    p.a *= s;
    p.b *= s;
    p.z_min_m *= s;
    p.z_max_m *= s;
    p.rms_m *= s;
  }
  for (PlaneOutline& o : m->outlines) {
    o.alpha_m *= s;
    for (Eigen::Vector3d& v : o.ring) v *= s;
  }
  for (HeightLevel& l : m->levels) l.z_m *= s;
  for (LevelSegment& g : m->segments) {
    g.a *= s;
    g.b *= s;
  }
  for (LevelCorner& c : m->corners) c.point *= s;
  for (PriorImage& im : m->images) im.cam_from_map.translation *= s;  // p_cam = R (s p) + s t: the centre scales
  for (ImageKeypoints& k : m->keypoints) {
    for (Eigen::Vector3d& p : k.points) p *= s;  // NaN stays NaN
  }
}

}  // namespace geoloc
