#include "formats/pointcloud/text_cloud.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "formats/core/error.h"

namespace geoloc {
namespace {

std::vector<std::string> Tokens(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == ' ' || c == '\t' || c == ',' || c == ';' || c == '\r') {
      if (!cur.empty()) out.push_back(cur), cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

bool ToDouble(const std::string& s, double* v) {
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return !s.empty() && end == s.c_str() + s.size();
}

enum class Col { kX, kY, kZ, kIntensity, kClass, kSkip };

std::vector<Col> ParseColumns(const std::string& spec) {
  std::vector<Col> cols;
  std::stringstream ss(spec);
  std::string name;
  bool x = false, y = false, z = false;
  while (std::getline(ss, name, ',')) {
    if (name == "x") cols.push_back(Col::kX), x = true;
    else if (name == "y") cols.push_back(Col::kY), y = true;
    else if (name == "z") cols.push_back(Col::kZ), z = true;
    else if (name == "intensity" || name == "i") cols.push_back(Col::kIntensity);
    else if (name == "classification" || name == "class") cols.push_back(Col::kClass);
    else if (name == "-" || name.empty()) cols.push_back(Col::kSkip);
    else throw InputError("--columns", "column", name, "expected x, y, z, intensity, classification or -");
  }
  if (!x || !y || !z) throw InputError("--columns", "columns", spec, "must name x, y and z");
  return cols;
}

}  // namespace

PointCloud ReadTextCloud(const std::string& path, const TextCloudOptions& options) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "file", path, "cannot open for reading");
  std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ReadTextCloud(in, path, ext == ".pts", options);
}

PointCloud ReadTextCloud(std::istream& in, const std::string& source, bool pts_header, const TextCloudOptions& options) {
  const std::vector<Col> cols = ParseColumns(options.columns);
  PointCloud out;
  const bool want_i = std::count(cols.begin(), cols.end(), Col::kIntensity) > 0;
  const bool want_c = std::count(cols.begin(), cols.end(), Col::kClass) > 0;
  std::string line;
  int line_no = 0;
  long long declared = -1;
  bool first_data = true;
  while (std::getline(in, line)) {
    ++line_no;
    const std::vector<std::string> tok = Tokens(line);
    if (tok.empty() || tok[0][0] == '#' || tok[0].rfind("//", 0) == 0) continue;
    double v;
    if (first_data && pts_header && tok.size() == 1 && ToDouble(tok[0], &v)) {
      declared = static_cast<long long>(v);
      first_data = false;
      continue;
    }
    if (first_data && !ToDouble(tok[0], &v)) {  // a header line
      first_data = false;
      continue;
    }
    first_data = false;
    if (tok.size() < cols.size()) {
      throw InputError(source + ":" + std::to_string(line_no), "columns", std::to_string(tok.size()),
                       "expected at least " + std::to_string(cols.size()) + " (" + options.columns + ")");
    }
    Eigen::Vector3d p;
    double intensity = 0, cls = 0;
    for (size_t c = 0; c < cols.size(); ++c) {
      if (cols[c] == Col::kSkip) continue;
      if (!ToDouble(tok[c], &v) || !std::isfinite(v)) {
        throw InputError(source + ":" + std::to_string(line_no), "column " + std::to_string(c + 1), tok[c], "expected a finite number");
      }
      switch (cols[c]) {
        case Col::kX: p.x() = v; break;
        case Col::kY: p.y() = v; break;
        case Col::kZ: p.z() = v; break;
        case Col::kIntensity: intensity = v; break;
        case Col::kClass: cls = v; break;
        case Col::kSkip: break;
      }
    }
    out.xyz.push_back(p);
    if (want_i) out.intensity.push_back(static_cast<std::uint16_t>(std::clamp(intensity, 0.0, 65535.0)));
    if (want_c) out.classification.push_back(static_cast<std::uint8_t>(std::clamp(cls, 0.0, 255.0)));
  }
  if (declared >= 0 && static_cast<long long>(out.size()) != declared) {
    throw InputError(source, "PTS point count", std::to_string(declared),
                     "the file holds " + std::to_string(out.size()) + " points (truncated or concatenated?)");
  }
  return out;
}

PointCloud ReadPcd(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "file", path, "cannot open for reading");
  return ReadPcd(in, path);
}

PointCloud ReadPcd(std::istream& in, const std::string& source) {
  std::vector<std::string> fields, types;
  std::vector<int> sizes, counts;
  long long points = -1;
  std::string data, line;
  int line_no = 0;
  while (data.empty() && std::getline(in, line)) {
    ++line_no;
    const std::vector<std::string> tok = Tokens(line);
    if (tok.empty() || tok[0][0] == '#') continue;
    const std::string& key = tok[0];
    const std::vector<std::string> rest(tok.begin() + 1, tok.end());
    if (key == "FIELDS") fields = rest;
    else if (key == "SIZE") for (const auto& s : rest) sizes.push_back(std::atoi(s.c_str()));
    else if (key == "TYPE") types = rest;
    else if (key == "COUNT") for (const auto& s : rest) counts.push_back(std::atoi(s.c_str()));
    else if (key == "POINTS" && !rest.empty()) points = std::atoll(rest[0].c_str());
    else if (key == "DATA" && !rest.empty()) data = rest[0];
    else if (key != "VERSION" && key != "WIDTH" && key != "HEIGHT" && key != "VIEWPOINT") {
      throw InputError(source + ":" + std::to_string(line_no), "header", key, "not a PCD header keyword");
    }
  }
  if (data.empty()) throw InputError(source, "DATA", "(missing)", "not a PCD file, or its header is truncated");
  if (data == "binary_compressed") throw InputError(source, "DATA", data, "compressed PCD is not supported; save it as binary or ascii (pcl_convert_pcd_ascii_binary)");
  if (data != "ascii" && data != "binary") throw InputError(source, "DATA", data, "expected ascii or binary");
  if (counts.empty()) counts.assign(fields.size(), 1);
  if (fields.empty() || sizes.size() != fields.size() || types.size() != fields.size() || counts.size() != fields.size() || points < 0) {
    throw InputError(source, "header", "FIELDS/SIZE/TYPE/COUNT/POINTS", "missing or of different lengths");
  }
  int ix = -1, iy = -1, iz = -1, ii = -1;
  std::vector<int> offset(fields.size());
  int record = 0, column = 0;
  std::vector<int> first_column(fields.size());
  for (size_t f = 0; f < fields.size(); ++f) {
    if (fields[f] == "x") ix = static_cast<int>(f);
    if (fields[f] == "y") iy = static_cast<int>(f);
    if (fields[f] == "z") iz = static_cast<int>(f);
    if (fields[f] == "intensity") ii = static_cast<int>(f);
    offset[f] = record;
    first_column[f] = column;
    record += sizes[f] * counts[f];
    column += counts[f];
  }
  if (ix < 0 || iy < 0 || iz < 0) throw InputError(source, "FIELDS", "", "expected x, y and z");
  for (int f : {ix, iy, iz}) {
    if (types[static_cast<size_t>(f)] != "F" || (sizes[static_cast<size_t>(f)] != 4 && sizes[static_cast<size_t>(f)] != 8)) {
      throw InputError(source, "field " + fields[static_cast<size_t>(f)], types[static_cast<size_t>(f)] + std::to_string(sizes[static_cast<size_t>(f)]), "expected F 4 or F 8");
    }
  }
  PointCloud out;
  out.xyz.reserve(static_cast<size_t>(points));
  std::vector<char> buf(static_cast<size_t>(record));
  auto decode = [&](const char* p, size_t f) -> double {
    const std::string& t = types[f];
    const int s = sizes[f];
    if (t == "F" && s == 4) { float v; std::memcpy(&v, p, 4); return v; }
    if (t == "F" && s == 8) { double v; std::memcpy(&v, p, 8); return v; }
    if (t == "U" && s == 1) return static_cast<unsigned char>(*p);
    if (t == "U" && s == 2) { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
    if (t == "U" && s == 4) { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
    if (t == "I" && s == 4) { std::int32_t v; std::memcpy(&v, p, 4); return v; }
    return 0;
  };
  for (long long k = 0; k < points; ++k) {
    double v[4] = {0, 0, 0, 0};
    const int want[4] = {ix, iy, iz, ii};
    if (data == "binary") {
      if (!in.read(buf.data(), record)) {
        throw InputError(source, "point " + std::to_string(k), "", "the file is truncated: the header says " + std::to_string(points) + " points");
      }
      for (int w = 0; w < 4; ++w) if (want[w] >= 0) v[w] = decode(buf.data() + offset[static_cast<size_t>(want[w])], static_cast<size_t>(want[w]));
    } else {
      if (!std::getline(in, line)) throw InputError(source, "point " + std::to_string(k), "", "the file ends early: the header says " + std::to_string(points) + " points");
      const std::vector<std::string> tok = Tokens(line);
      for (int w = 0; w < 4; ++w) {
        if (want[w] < 0) continue;
        const size_t c = static_cast<size_t>(first_column[static_cast<size_t>(want[w])]);
        if (c >= tok.size() || !ToDouble(tok[c], &v[w])) throw InputError(source, "point " + std::to_string(k), line.substr(0, 60), "expected numbers");
      }
    }
    const Eigen::Vector3d p(v[0], v[1], v[2]);
    if (!p.allFinite()) continue;  // PCL writes NaN for invalid points of organized clouds
    out.xyz.push_back(p);
    if (ii >= 0) out.intensity.push_back(static_cast<std::uint16_t>(std::clamp(v[3], 0.0, 65535.0)));
  }
  return out;
}

}  // namespace geoloc
