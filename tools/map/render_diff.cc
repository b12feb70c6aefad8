#include "tools/map/render_diff.h"

#include <cairo-svg.h>
#include <cairo.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <set>

#include "formats/core/error.h"
#include "formats/map_package/map_package_io.h"
#include "tools/common/cli.h"

namespace geoloc::tools {
namespace {

struct RenderOptions {
  std::string map, out;
  int width_px = 1600;
  bool show_cameras = true;
};

// Colours of height levels, low to high.
void LevelColour(size_t i, size_t n, double* r, double* g, double* b) {
  static const double kPalette[][3] = {{0.12, 0.47, 0.71}, {0.17, 0.63, 0.17}, {1.0, 0.5, 0.05}, {0.84, 0.15, 0.16},
                                       {0.58, 0.4, 0.74}, {0.55, 0.34, 0.29}, {0.89, 0.47, 0.76}, {0.5, 0.5, 0.5}};
  (void)n;
  *r = kPalette[i % 8][0];
  *g = kPalette[i % 8][1];
  *b = kPalette[i % 8][2];
}

double NiceLength(double max_m) {
  const double p = std::pow(10.0, std::floor(std::log10(max_m)));
  for (double f : {5.0, 2.0, 1.0}) {
    if (f * p <= max_m) return f * p;
  }
  return p;
}

int RunRender(const RenderOptions& o) {
  MapReadOptions ro;
  ro.load_keypoints = false;
  const MapPackage m = ReadMapPackage(o.map, ro);
  const Georeference& g = m.georeference;
  const bool geo = g.IsGeoreferenced() && g.crs().kind() != Crs::Kind::kEcef;
  // Plan view in CRS coordinates (grid north up) when georeferenced, else in the map frame.
  auto plan = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d { return geo ? Eigen::Vector2d(g.CrsFromMap(p).head<2>()) : Eigen::Vector2d(p.head<2>()); };
  Eigen::AlignedBox2d box;
  for (const VerticalPlane& p : m.planes) {
    box.extend(plan({p.a.x(), p.a.y(), p.z_min_m}));
    box.extend(plan({p.b.x(), p.b.y(), p.z_min_m}));
  }
  for (const LevelSegment& s : m.segments) {
    box.extend(plan({s.a.x(), s.a.y(), 0}));
    box.extend(plan({s.b.x(), s.b.y(), 0}));
  }
  if (o.show_cameras) {
    for (const PriorImage& im : m.images) box.extend(plan(im.cam_from_map.InverseTranslation()));
  }
  if (box.isEmpty()) throw InputError(o.map, "layers", "empty", "nothing to render: the map has no planes, segments or cameras");
  const double margin_m = 0.05 * box.sizes().maxCoeff() + 1.0;
  box.extend(box.min() - Eigen::Vector2d::Constant(margin_m));
  box.extend(box.max() + Eigen::Vector2d::Constant(margin_m));
  const int legend_px = 60;
  const double scale = o.width_px / box.sizes().x();  // pixels per metre
  const int height_px = static_cast<int>(std::ceil(box.sizes().y() * scale)) + legend_px;
  if (height_px > 20000) throw InputError("--width", "width", std::to_string(o.width_px), "the rendering would be taller than 20000 px");
  const bool svg = o.out.size() > 4 && o.out.substr(o.out.size() - 4) == ".svg";
  const std::string temp = o.out + ".tmp-" + std::to_string(::getpid()) + (svg ? ".svg" : ".png");
  cairo_surface_t* surface = svg ? cairo_svg_surface_create(temp.c_str(), o.width_px, height_px)
                                 : cairo_image_surface_create(CAIRO_FORMAT_ARGB32, o.width_px, height_px);
  if (cairo_surface_status(surface) != CAIRO_STATUS_SUCCESS) {
    throw InputError(o.out, "output", o.out, std::string("Cairo cannot create the surface: ") + cairo_status_to_string(cairo_surface_status(surface)));
  }
  cairo_t* cr = cairo_create(surface);
  auto px = [&](const Eigen::Vector2d& p) { return Eigen::Vector2d((p.x() - box.min().x()) * scale, (box.max().y() - p.y()) * scale); };
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  // Planes: thin grey footprints.
  cairo_set_line_width(cr, 1.0);
  cairo_set_source_rgb(cr, 0.7, 0.7, 0.7);
  for (const VerticalPlane& p : m.planes) {
    const Eigen::Vector2d a = px(plan({p.a.x(), p.a.y(), p.z_min_m})), b = px(plan({p.b.x(), p.b.y(), p.z_min_m}));
    cairo_move_to(cr, a.x(), a.y());
    cairo_line_to(cr, b.x(), b.y());
  }
  cairo_stroke(cr);
  // Segments by height level (lowest first, so that high walls draw on top).
  std::vector<HeightLevel> levels = m.levels;
  std::sort(levels.begin(), levels.end(), [](const HeightLevel& a, const HeightLevel& b) { return a.z_m < b.z_m; });
  std::map<int, size_t> rank;
  for (size_t i = 0; i < levels.size(); ++i) rank[levels[i].id] = i;
  cairo_set_line_width(cr, 2.5);
  for (const HeightLevel& l : levels) {
    double r, gg, b;
    LevelColour(rank[l.id], levels.size(), &r, &gg, &b);
    cairo_set_source_rgb(cr, r, gg, b);
    for (const LevelSegment& s : m.segments) {
      if (s.level_id != l.id) continue;
      const Eigen::Vector2d a = px(plan({s.a.x(), s.a.y(), l.z_m})), c = px(plan({s.b.x(), s.b.y(), l.z_m}));
      cairo_move_to(cr, a.x(), a.y());
      cairo_line_to(cr, c.x(), c.y());
    }
    cairo_stroke(cr);
  }
  // Corners.
  cairo_set_source_rgb(cr, 0, 0, 0);
  for (const LevelCorner& c : m.corners) {
    const Eigen::Vector2d p = px(plan(c.point));
    cairo_arc(cr, p.x(), p.y(), 2.5, 0, 2 * M_PI);
    cairo_fill(cr);
  }
  // Prior cameras: a dot and the viewing direction.
  if (o.show_cameras) {
    cairo_set_source_rgb(cr, 0.8, 0.0, 0.6);
    cairo_set_line_width(cr, 1.5);
    for (const PriorImage& im : m.images) {
      const Eigen::Vector3d c = im.cam_from_map.InverseTranslation();
      const Eigen::Vector3d ahead = c + 5.0 * (im.cam_from_map.rotation.conjugate() * Eigen::Vector3d::UnitZ());
      const Eigen::Vector2d p = px(plan(c)), q = px(plan(ahead));
      cairo_arc(cr, p.x(), p.y(), 3.5, 0, 2 * M_PI);
      cairo_fill(cr);
      cairo_move_to(cr, p.x(), p.y());
      cairo_line_to(cr, q.x(), q.y());
      cairo_stroke(cr);
    }
  }
  // Legend: scale bar, north arrow, levels, title.
  const double y0 = height_px - legend_px + 10;
  const double bar_m = NiceLength(0.25 * box.sizes().x());
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 3);
  cairo_move_to(cr, 20, y0 + 25);
  cairo_line_to(cr, 20 + bar_m * scale, y0 + 25);
  cairo_stroke(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 14);
  char text[256];
  std::snprintf(text, sizeof(text), "%g m", bar_m);
  cairo_move_to(cr, 20, y0 + 15);
  cairo_show_text(cr, text);
  double x = 40 + bar_m * scale;
  for (size_t i = 0; i < levels.size() && i < 8; ++i) {
    double r, gg, b;
    LevelColour(i, levels.size(), &r, &gg, &b);
    cairo_set_source_rgb(cr, r, gg, b);
    cairo_rectangle(cr, x, y0 + 12, 14, 14);
    cairo_fill(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    std::snprintf(text, sizeof(text), "%.2f m", levels[i].z_m);
    cairo_move_to(cr, x + 18, y0 + 25);
    cairo_show_text(cr, text);
    x += 100;
  }
  std::snprintf(text, sizeof(text), "%s  %s  rev %.12s", geo ? ("N up (grid), " + g.crs().ToString()).c_str() : "map frame (not georeferenced)",
                o.map.c_str(), m.revision.c_str());
  cairo_set_font_size(cr, 12);
  cairo_move_to(cr, 20, y0 + 45);
  cairo_show_text(cr, text);
  cairo_destroy(cr);
  cairo_status_t st = CAIRO_STATUS_SUCCESS;
  if (!svg) st = cairo_surface_write_to_png(surface, temp.c_str());
  cairo_surface_finish(surface);
  cairo_surface_destroy(surface);
  if (st != CAIRO_STATUS_SUCCESS || std::rename(temp.c_str(), o.out.c_str()) != 0) {
    std::remove(temp.c_str());
    throw InputError(o.out, "output", o.out, std::string("cannot write it: ") + cairo_status_to_string(st));
  }
  std::cout << "wrote " << o.out << " (" << o.width_px << " x " << height_px << " px, " << std::setprecision(3) << scale << " px/m)\n";
  return cli::kExitOk;
}

int RunDiff(const std::string& a_path, const std::string& b_path, double tolerance_m) {
  const MapPackage a = ReadMapPackage(a_path), b = ReadMapPackage(b_path);
  std::cout << "a: " << a_path << " revision " << a.revision << "\n";
  std::cout << "b: " << b_path << " revision " << b.revision << "\n";
  if (a.revision == b.revision) {
    std::cout << "identical content\n";
    return cli::kExitOk;
  }
  if (b.parent_revision == a.revision) std::cout << "b was derived from a\n";
  if (a.parent_revision == b.revision) std::cout << "a was derived from b\n";
  const auto& ga = a.georeference;
  const auto& gb = b.georeference;
  if (ga.crs() != gb.crs()) std::cout << "CRS: " << ga.crs().ToString() << " -> " << gb.crs().ToString() << "\n";
  if (a.georeference_quality.method != b.georeference_quality.method || ga.crs_from_map().translation != gb.crs_from_map().translation ||
      ga.crs_from_map().scale != gb.crs_from_map().scale) {
    const Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    const double moved = ga.IsGeoreferenced() && gb.IsGeoreferenced() && ga.crs() == gb.crs()
                             ? (ga.CrsFromMap(centre) - gb.CrsFromMap(centre)).norm() : std::nan("");
    std::cout << std::fixed << std::setprecision(4) << "georeference: " << a.georeference_quality.method << " -> "
              << b.georeference_quality.method << ", map origin moved " << moved << " m, scale " << std::setprecision(8)
              << ga.crs_from_map().scale << " -> " << gb.crs_from_map().scale << std::setprecision(4) << "\n";
  }
  auto count = [](const char* layer, size_t x, size_t y) {
    if (x != y) std::cout << layer << ": " << x << " -> " << y << "\n";
  };
  count("vertical planes", a.planes.size(), b.planes.size());
  count("outlines", a.outlines.size(), b.outlines.size());
  count("height levels", a.levels.size(), b.levels.size());
  count("segments", a.segments.size(), b.segments.size());
  count("corners", a.corners.size(), b.corners.size());
  count("prior images", a.images.size(), b.images.size());
  count("keypoint sets", a.keypoints.size(), b.keypoints.size());
  std::map<int, const VerticalPlane*> pa;
  for (const VerticalPlane& p : a.planes) pa[p.id] = &p;
  int moved = 0, added = 0, removed = 0;
  std::set<int> seen;
  for (const VerticalPlane& p : b.planes) {
    seen.insert(p.id);
    const auto it = pa.find(p.id);
    if (it == pa.end()) {
      ++added;
      continue;
    }
    const VerticalPlane& q = *it->second;
    const double angle = std::acos(std::clamp(p.normal.dot(q.normal), -1.0, 1.0)) * 180.0 / M_PI;
    const double shift = std::abs(p.offset_m - q.offset_m);
    if (angle > 0.01 || shift > tolerance_m) {
      if (moved < 20) std::cout << std::setprecision(4) << "  plane " << p.id << " moved: " << shift << " m, " << angle << " deg\n";
      ++moved;
    }
  }
  for (const VerticalPlane& p : a.planes) removed += !seen.count(p.id);
  std::cout << "planes: " << moved << " moved (more than " << tolerance_m << " m or 0.01 deg), " << added << " added, " << removed << " removed\n";
  for (const HeightLevel& l : b.levels) {
    for (const HeightLevel& k : a.levels) {
      if (k.id == l.id && std::abs(k.z_m - l.z_m) > tolerance_m) std::cout << "level " << l.id << ": z " << k.z_m << " -> " << l.z_m << " m\n";
    }
  }
  return cli::kExitOk;
}

}  // namespace

void AddRenderDiffCommands(CLI::App& app) {
  auto o = std::make_shared<RenderOptions>();
  CLI::App* render = app.add_subcommand("render", "Draw a plan view of a map (PNG or SVG by the --out extension): wall "
                                                  "footprints, segments coloured by height level, corners, prior cameras, "
                                                  "scale bar; grid north up when georeferenced");
  render->add_option("map", o->map, "Map package (.gpkg)")->required()->check(CLI::ExistingFile);
  render->add_option("--out", o->out, "Output .png or .svg, written atomically")->required();
  render->add_option("--width", o->width_px, "Image width, pixels (the height follows the map's extent)")->capture_default_str()->check(CLI::Range(200, 20000));
  cli::AddFalseFlag(render, "--no-cameras", &o->show_cameras, "Leave out the prior cameras");
  cli::SetRun(render, [o] { return RunRender(*o); });

  auto a = std::make_shared<std::string>(), b = std::make_shared<std::string>();
  auto tol = std::make_shared<double>(0.001);
  CLI::App* diff = app.add_subcommand("diff", "What changed between two map packages: revisions, georeference, layer counts, moved planes, levels");
  diff->add_option("a", *a, "First map package")->required()->check(CLI::ExistingFile);
  diff->add_option("b", *b, "Second map package")->required()->check(CLI::ExistingFile);
  diff->add_option("--tolerance", *tol, "Plane or level shifts below this are not reported, metres")->capture_default_str();
  cli::SetRun(diff, [a, b, tol] { return RunDiff(*a, *b, *tol); });
}

}  // namespace geoloc::tools
