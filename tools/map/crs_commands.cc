#include "tools/map/crs_commands.h"

#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/geodesy/crs.h"
#include "formats/text/csv.h"
#include "tools/common/cli.h"

namespace geoloc::tools {
namespace {

struct CrsConvertOptions {
  std::string from;                 // source CRS
  std::string to;                   // target CRS, or "UTM" for the standard zone of each point
  std::vector<std::string> points;  // "a,b[,c]" in the source CRS's order
  std::string input;                // CSV file
  std::string output = "-";         // CSV file, "-" = stdout
  std::string columns;              // "a,b[,c]" input column names
  bool no_area_check = false;
};

std::vector<std::string> Split(const std::string& s, char delim) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, delim)) out.push_back(item);
  return out;
}

// Candidate input column names per coordinate, for the kind of the source CRS.
std::vector<std::vector<std::string>> DefaultColumns(const Crs& crs) {
  if (crs.IsGeographic()) {
    return {{"lat", "latitude", "lat_deg"}, {"lon", "long", "longitude", "lng", "lon_deg"},
            {"h", "height", "ellipsoidal_height", "alt", "altitude", "z"}};
  }
  switch (crs.kind()) {
    case Crs::Kind::kEcef: return {{"X", "x"}, {"Y", "y"}, {"Z", "z"}};
    case Crs::Kind::kEnu: return {{"e", "east", "x"}, {"n", "north", "y"}, {"u", "up", "z"}};
    default: return {{"E", "easting", "x"}, {"N", "northing", "y"}, {"h", "height", "z", "elevation", "alt"}};
  }
}

std::vector<std::string> OutputColumns(const Crs& crs) {
  if (crs.IsGeographic()) return {"lat", "lon", "h"};
  switch (crs.kind()) {
    case Crs::Kind::kEcef: return {"X", "Y", "Z"};
    case Crs::Kind::kEnu: return {"e", "n", "u"};
    default: return {"E", "N", "h"};
  }
}

std::string FormatCoordinate(double v, bool degrees) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(degrees ? 10 : 4) << v;
  return out.str();
}

// Converts one point. Returns the output triple and, for automatic UTM, the zone name.
class PointConverter {
 public:
  PointConverter(const CrsConvertOptions& options) : source_(Crs::Parse(options.from, "--from")) {
    transform_options_.check_area_of_use = !options.no_area_check;
    auto_utm_ = options.to == "UTM" || options.to == "utm";
    if (auto_utm_) {
      to_geodetic_ = std::make_unique<CrsTransformer>(source_, Crs::Geodetic(), transform_options_);
    } else {
      target_ = Crs::Parse(options.to, "--to");
      transformer_ = std::make_unique<CrsTransformer>(source_, target_, transform_options_);
    }
  }

  const Crs& source() const { return source_; }
  bool auto_utm() const { return auto_utm_; }
  bool target_geographic() const { return !auto_utm_ && target_.IsGeographic(); }
  std::vector<std::string> output_columns() const {
    return auto_utm_ ? std::vector<std::string>{"E", "N", "h"} : OutputColumns(target_);
  }

  Eigen::Vector3d Convert(const Eigen::Vector3d& p, std::string* zone) {
    if (!auto_utm_) return transformer_->Transform(p);
    const Eigen::Vector3d g = to_geodetic_->Transform(p);
    const UtmCoordinate u = UtmFromGeodetic(Geodetic{g.x(), g.y(), g.z()});
    *zone = UtmZoneName(u.zone, u.north);
    return {u.easting_m, u.northing_m, u.h_m};
  }
  std::string Operation() const {
    return auto_utm_ ? to_geodetic_->OperationDescription() + ", then the standard UTM zone (GeographicLib)"
                     : transformer_->OperationDescription();
  }

 private:
  Crs source_, target_;
  CrsTransformOptions transform_options_;
  bool auto_utm_ = false;
  std::unique_ptr<CrsTransformer> transformer_, to_geodetic_;
};

Eigen::Vector3d ParsePoint(const std::string& text) {
  const std::vector<double> v = cli::ParseNumberList(text, "--point", 0, "2 or 3 numbers, e.g. 52.0116,4.3571,45.3");
  if (v.size() < 2 || v.size() > 3) {
    throw InputError("--point", "point", text, "expected 2 or 3 comma-separated numbers, e.g. 52.0116,4.3571,45.3");
  }
  return {v[0], v[1], v.size() == 3 ? v[2] : 0.0};
}

int RunCrsConvert(const CrsConvertOptions& options) {
  if (options.points.empty() == options.input.empty()) {
    throw InputError("crs convert", "--point / --input", "",
                     "give either one or more --point values or an --input CSV file");
  }
  PointConverter converter(options);
  const bool out_deg = converter.target_geographic();

  if (!options.points.empty()) {
    for (const std::string& text : options.points) {
      std::string zone;
      const Eigen::Vector3d q = converter.Convert(ParsePoint(text), &zone);
      if (!zone.empty()) std::cout << zone << " ";
      std::cout << FormatCoordinate(q.x(), out_deg) << " " << FormatCoordinate(q.y(), out_deg) << " "
                << FormatCoordinate(q.z(), false) << "\n";
    }
    GEOLOC_LOG(kDebug) << "operation: " << converter.Operation();
    return cli::kExitOk;
  }

  const CsvTable table = ReadCsvFile(options.input);
  std::vector<int> cols;
  bool has_height = true;
  if (!options.columns.empty()) {
    const std::vector<std::string> names = Split(options.columns, ',');
    if (names.size() < 2 || names.size() > 3) {
      throw InputError("--columns", "columns", options.columns, "expected 2 or 3 comma-separated column names");
    }
    for (const std::string& n : names) cols.push_back(table.RequireColumn({n}));
    has_height = names.size() == 3;
  } else {
    const auto defaults = DefaultColumns(converter.source());
    cols.push_back(table.RequireColumn(defaults[0]));
    cols.push_back(table.RequireColumn(defaults[1]));
    int h = -1;
    for (const std::string& n : defaults[2]) {
      if ((h = table.FindColumn(n)) >= 0) break;
    }
    if (h < 0 && converter.source().kind() == Crs::Kind::kEcef) cols.push_back(table.RequireColumn(defaults[2]));
    if (h >= 0) cols.push_back(h);
    has_height = cols.size() == 3;
  }
  if (!has_height) GEOLOC_LOG(kInfo) << options.input << ": no height column; heights are taken as 0 m";

  std::vector<std::string> header = table.header;
  std::vector<std::string> out_names = converter.output_columns();
  if (converter.auto_utm()) out_names.insert(out_names.begin(), "utm_zone");
  for (std::string& n : out_names) {
    if (table.FindColumn(n) >= 0) n = "out_" + n;
    header.push_back(n);
  }

  // Convert everything first, collecting every bad row, so that nothing is written for a file with errors.
  std::ostringstream body;
  WriteCsvRow(body, header, table.delimiter);
  ErrorCollector errors(options.input);
  for (size_t r = 0; r < table.rows.size(); ++r) {
    try {
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (size_t i = 0; i < cols.size(); ++i) p[static_cast<int>(i)] = table.GetDouble(r, cols[i]);
      std::string zone;
      const Eigen::Vector3d q = converter.Convert(p, &zone);
      std::vector<std::string> row = table.rows[r];
      if (converter.auto_utm()) row.push_back(zone);
      row.push_back(FormatCoordinate(q.x(), out_deg));
      row.push_back(FormatCoordinate(q.y(), out_deg));
      row.push_back(FormatCoordinate(q.z(), false));
      WriteCsvRow(body, row, table.delimiter);
    } catch (const InputError& e) {
      errors.Add("line " + std::to_string(table.line_numbers[r]), "", e.what());
    }
  }
  errors.ThrowIfAny();
  if (options.output == "-") {
    std::cout << body.str();
  } else {
    WriteFileAtomically(options.output, body.str());
    GEOLOC_LOG(kInfo) << "wrote " << table.rows.size() << " points to " << options.output << " ("
                      << converter.Operation() << ")";
  }
  return cli::kExitOk;
}

int RunCrsInfo(const std::string& text) {
  const Crs crs = Crs::Parse(text);
  std::cout << "crs: " << crs.ToString() << "\n";
  std::cout << "name: " << crs.Name() << "\n";
  std::cout << "epsg: " << (crs.epsg() ? std::to_string(crs.epsg()) : std::string("none")) << "\n";
  std::cout << "type: "
            << (crs.IsGeographic() ? "geographic (lat deg, lon deg, h m)"
                : crs.IsProjected() ? "projected (E m, N m, h m)"
                : crs.kind() == Crs::Kind::kEcef ? "geocentric (X, Y, Z m)"
                : crs.kind() == Crs::Kind::kEnu ? "local east-north-up (e, n, u m)"
                                                 : "local (not georeferenced)")
            << "\n";
  if (const auto area = crs.Area()) {
    std::cout << "area of use: lon " << area->west_deg << " to " << area->east_deg << ", lat " << area->south_deg
              << " to " << area->north_deg;
    if (!area->name.empty()) std::cout << " (" << area->name << ")";
    std::cout << "\n";
  }
  return cli::kExitOk;
}

}  // namespace

void AddCrsCommands(CLI::App& app) {
  CLI::App* crs = app.add_subcommand("crs", "Coordinate reference systems: convert coordinates, describe a CRS");
  crs->require_subcommand(1);
  const std::string crs_help =
      "EPSG:<code> (any CRS PROJ knows), WGS84 (= EPSG:4979, lat deg, lon deg, ellipsoidal h m), ECEF, "
      "UTM:<zone><N|S>, UPS:<N|S>, ENU:<lat>,<lon>,<h>";

  auto options = std::make_shared<CrsConvertOptions>();
  CLI::App* convert = crs->add_subcommand(
      "convert",
      "Convert coordinates between CRSs. Coordinates are always given as lat,lon,h for geographic CRSs "
      "(latitude first, degrees, metres), E,N,h for projected ones (metres), X,Y,Z for ECEF, e,n,u for ENU. "
      "Output: 10 decimals for degrees, 4 for metres.");
  convert->add_option("--from", options->from, "Source CRS: " + crs_help)->required();
  convert->add_option("--to", options->to, "Target CRS: same forms as --from, or UTM for each point's standard zone")
      ->required();
  convert->add_option("--point", options->points, "A point a,b[,c] in the source CRS's order (repeatable)");
  convert->add_option("--input", options->input,
                      "CSV file with a header; its other columns are copied to the output")
      ->check(CLI::ExistingFile);
  convert->add_option("--output", options->output, "Output CSV file (written atomically), or - for stdout")
      ->capture_default_str();
  convert->add_option("--columns", options->columns,
                      "Input column names a,b[,c] (default: lat/lon/h, E/N/h, X/Y/Z or e/n/u by the source CRS, "
                      "with common aliases; missing height = 0 m)");
  convert->add_flag("--no-area-check", options->no_area_check,
                    "Accept points far outside the area of use of the source or target CRS");
  cli::SetRun(convert, [options] { return RunCrsConvert(*options); });

  auto info_crs = std::make_shared<std::string>();
  CLI::App* info = crs->add_subcommand("info", "Describe a CRS: name, EPSG code, axis order, area of use");
  info->add_option("crs", *info_crs, "The CRS: " + crs_help)->required();
  cli::SetRun(info, [info_crs] { return RunCrsInfo(*info_crs); });
}

}  // namespace geoloc::tools
