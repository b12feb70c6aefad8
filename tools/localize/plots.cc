#include "tools/localize/plots.h"

#include <cairo-svg.h>
#include <cairo.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <sstream>

#include "formats/core/error.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

constexpr double kPi = 3.14159265358979323846;

// Draws one figure into a PNG and an SVG surface; each file goes to a temporary name first, then is renamed.
void RenderBoth(const std::string& stem, int width, int height, const std::function<void(cairo_t*)>& draw) {
  if (!fs::path(stem).parent_path().empty()) fs::create_directories(fs::path(stem).parent_path());
  for (const bool svg : {false, true}) {
    const std::string path = stem + (svg ? ".svg" : ".png");
    const std::string temp = path + ".tmp-" + std::to_string(::getpid());
    cairo_surface_t* surface = svg ? cairo_svg_surface_create(temp.c_str(), width, height)
                                   : cairo_image_surface_create(CAIRO_FORMAT_ARGB32, width, height);
    cairo_t* cr = cairo_create(surface);
    cairo_set_source_rgb(cr, 1, 1, 1);
    cairo_paint(cr);
    cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
    draw(cr);
    cairo_destroy(cr);
    cairo_status_t status = CAIRO_STATUS_SUCCESS;
    if (!svg) status = cairo_surface_write_to_png(surface, temp.c_str());
    cairo_surface_finish(surface);
    if (status == CAIRO_STATUS_SUCCESS) status = cairo_surface_status(surface);
    cairo_surface_destroy(surface);
    std::error_code ec;
    if (status != CAIRO_STATUS_SUCCESS) {
      fs::remove(temp, ec);
      throw InputError(path, "plot", cairo_status_to_string(status), "Cairo could not write the plot");
    }
    fs::rename(temp, path, ec);
    if (ec) throw InputError(path, "plot", ec.message(), "cannot move the plot into place");
  }
}

void Text(cairo_t* cr, double x, double y, const std::string& s, double size, double align_x = 0.0, double align_y = 0.0) {
  cairo_set_font_size(cr, size);
  cairo_text_extents_t e;
  cairo_text_extents(cr, s.c_str(), &e);
  cairo_move_to(cr, x - align_x * e.width - e.x_bearing, y - align_y * e.height - e.y_bearing);
  cairo_show_text(cr, s.c_str());
}

std::string Number(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

const double kColours[][3] = {{0.12, 0.47, 0.71}, {0.84, 0.15, 0.16}, {0.17, 0.63, 0.17}, {1.0, 0.5, 0.05}, {0.58, 0.4, 0.74}};

// One CDF panel in the box (x0, y0, w, h): log10 x from 10^lo to 10^hi.
void CdfPanel(cairo_t* cr, double x0, double y0, double w, double h, const std::vector<ErrorSeries>& series, int lo, int hi,
              const std::string& x_label, const std::vector<double>& thresholds) {
  const auto px = [&](double v) { return x0 + w * (std::log10(std::max(v, std::pow(10.0, lo))) - lo) / (hi - lo); };
  const auto py = [&](double share) { return y0 + h * (1.0 - share); };
  cairo_set_line_width(cr, 1.0);
  for (int d = lo; d <= hi; ++d) {  // decade grid and labels
    cairo_set_source_rgb(cr, 0.85, 0.85, 0.85);
    cairo_move_to(cr, px(std::pow(10.0, d)), y0);
    cairo_line_to(cr, px(std::pow(10.0, d)), y0 + h);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, px(std::pow(10.0, d)), y0 + h + 6, Number(std::pow(10.0, d)), 12, 0.5, 0.0);
  }
  for (int k = 0; k <= 4; ++k) {
    cairo_set_source_rgb(cr, 0.85, 0.85, 0.85);
    cairo_move_to(cr, x0, py(k / 4.0));
    cairo_line_to(cr, x0 + w, py(k / 4.0));
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, x0 - 6, py(k / 4.0), std::to_string(25 * k) + " %", 12, 1.0, 0.5);
  }
  cairo_set_source_rgb(cr, 0.5, 0.5, 0.5);
  const double dashes[] = {4.0, 3.0};
  cairo_set_dash(cr, dashes, 2, 0);
  for (const double t : thresholds) {
    cairo_move_to(cr, px(t), y0);
    cairo_line_to(cr, px(t), y0 + h);
    cairo_stroke(cr);
  }
  cairo_set_dash(cr, nullptr, 0, 0);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, x0, y0, w, h);
  cairo_stroke(cr);
  Text(cr, x0 + w / 2, y0 + h + 26, x_label, 13, 0.5, 0.0);
  for (size_t s = 0; s < series.size(); ++s) {
    std::vector<double> v = series[s].values;
    std::sort(v.begin(), v.end());
    const double total = std::max(1, series[s].total);
    const double* c = kColours[s % 5];
    cairo_set_source_rgb(cr, c[0], c[1], c[2]);
    cairo_set_line_width(cr, 2.0);
    cairo_move_to(cr, x0, py(0));
    for (size_t i = 0; i < v.size(); ++i) {  // a step function
      cairo_line_to(cr, px(v[i]), py(static_cast<double>(i) / total));
      cairo_line_to(cr, px(v[i]), py(static_cast<double>(i + 1) / total));
    }
    cairo_line_to(cr, x0 + w, py(static_cast<double>(v.size()) / total));
    cairo_stroke(cr);
    std::ostringstream label;
    label << series[s].label << " (" << v.size() << "/" << series[s].total << " localized)";
    cairo_rectangle(cr, x0 + 10, y0 + 10 + 18 * s, 14, 3);
    cairo_fill(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, x0 + 30, y0 + 12 + 18 * s, label.str(), 12, 0.0, 0.5);
  }
}

}  // namespace

void WriteErrorCdfPlot(const std::string& stem, const std::vector<ErrorSeries>& position_m, const std::vector<ErrorSeries>& rotation_deg) {
  RenderBoth(stem, 1200, 520, [&](cairo_t* cr) {
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, 600, 14, "Cumulative share of images localized within an error (dashed: 0.25/0.5/5 m, 2/5/10 deg)", 15, 0.5, 0.0);
    CdfPanel(cr, 80, 50, 480, 400, position_m, -3, 1, "camera position error (m, log scale)", {0.25, 0.5, 5.0});
    CdfPanel(cr, 680, 50, 480, 400, rotation_deg, -3, 1, "camera rotation error (deg, log scale)", {2.0, 5.0, 10.0});
  });
}

void WritePlanViewPlot(const std::string& stem, const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>>& walls,
                       const std::vector<Eigen::Vector2d>& prior_cameras, const std::vector<PlanViewCamera>& cameras) {
  Eigen::Vector2d lo(1e300, 1e300), hi(-1e300, -1e300);
  const auto grow = [&](const Eigen::Vector2d& p) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  };
  for (const auto& [a, b] : walls) {
    grow(a);
    grow(b);
  }
  for (const Eigen::Vector2d& p : prior_cameras) grow(p);
  std::vector<double> errors;
  for (const PlanViewCamera& c : cameras) {
    grow(c.truth);
    if (c.estimate) {
      grow(*c.estimate);
      errors.push_back((*c.estimate - c.truth).norm());
    }
  }
  if (lo.x() > hi.x()) throw InputError(stem, "plan view", "empty", "no walls and no cameras to draw");
  const double margin = 0.05 * std::max(1.0, (hi - lo).maxCoeff());
  lo -= Eigen::Vector2d::Constant(margin);
  hi += Eigen::Vector2d::Constant(margin);
  const int width = 1000, plot = 900;
  const double scale = plot / std::max(hi.x() - lo.x(), hi.y() - lo.y());  // px per metre, same on both axes
  const int height = static_cast<int>(scale * (hi.y() - lo.y())) + 110;
  const auto P = [&](const Eigen::Vector2d& p) { return Eigen::Vector2d(50 + scale * (p.x() - lo.x()), 60 + scale * (hi.y() - p.y())); };
  // Error vectors magnified by a power of ten so that the median one is about 15 px long.
  double magnify = 1;
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    const double median = errors[errors.size() / 2];
    if (median > 0) magnify = std::max(1.0, std::pow(10.0, std::floor(std::log10(15.0 / (median * scale)))));
  }
  RenderBoth(stem, width, height, [&](cairo_t* cr) {
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, width / 2.0, 14, "Plan view: true camera positions (green), estimates (blue), error vectors x" + Number(magnify) + " (red)", 15, 0.5, 0.0);
    cairo_set_source_rgb(cr, 0.55, 0.55, 0.55);
    cairo_set_line_width(cr, 1.5);
    for (const auto& [a, b] : walls) {
      const Eigen::Vector2d pa = P(a), pb = P(b);
      cairo_move_to(cr, pa.x(), pa.y());
      cairo_line_to(cr, pb.x(), pb.y());
    }
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.7, 0.75, 0.85);  // the map's prior images
    for (const Eigen::Vector2d& p : prior_cameras) {
      const Eigen::Vector2d q = P(p);
      cairo_rectangle(cr, q.x() - 1.5, q.y() - 1.5, 3, 3);
    }
    cairo_fill(cr);
    for (const PlanViewCamera& c : cameras) {
      const Eigen::Vector2d t = P(c.truth);
      if (c.estimate) {
        const Eigen::Vector2d e = P(*c.estimate);
        const Eigen::Vector2d m = P(c.truth + magnify * (*c.estimate - c.truth));
        cairo_set_source_rgb(cr, 0.84, 0.15, 0.16);
        cairo_set_line_width(cr, 1.5);
        cairo_move_to(cr, t.x(), t.y());
        cairo_line_to(cr, m.x(), m.y());
        cairo_stroke(cr);
        cairo_set_source_rgb(cr, 0.12, 0.47, 0.71);
        cairo_move_to(cr, e.x() - 4, e.y() - 4);
        cairo_line_to(cr, e.x() + 4, e.y() + 4);
        cairo_move_to(cr, e.x() - 4, e.y() + 4);
        cairo_line_to(cr, e.x() + 4, e.y() - 4);
        cairo_stroke(cr);
        cairo_set_source_rgb(cr, 0.17, 0.63, 0.17);
      } else {
        cairo_set_source_rgb(cr, 0.6, 0.6, 0.6);  // not localized
      }
      cairo_arc(cr, t.x(), t.y(), 3.5, 0, 2 * kPi);
      cairo_fill(cr);
    }
    // Scale bar: a round length near a fifth of the width.
    const double bar_m = std::pow(10.0, std::floor(std::log10(0.2 * plot / scale)));
    const double y = height - 30;
    cairo_set_source_rgb(cr, 0, 0, 0);
    cairo_set_line_width(cr, 3);
    cairo_move_to(cr, 50, y);
    cairo_line_to(cr, 50 + bar_m * scale, y);
    cairo_stroke(cr);
    Text(cr, 60 + bar_m * scale, y, Number(bar_m) + " m (map frame x right, y up; grey dots: not localized; pale squares: the map's prior images)", 12, 0.0, 0.5);
  });
}

}  // namespace geoloc::tools
