#include "formats/pointcloud/ply.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"

namespace geoloc {
namespace {

enum class Type { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ParseType(const std::string& s, Type* t) {
  static const std::map<std::string, Type> kTypes = {
      {"char", Type::kInt8},    {"int8", Type::kInt8},     {"uchar", Type::kUint8},   {"uint8", Type::kUint8},
      {"short", Type::kInt16},  {"int16", Type::kInt16},   {"ushort", Type::kUint16}, {"uint16", Type::kUint16},
      {"int", Type::kInt32},    {"int32", Type::kInt32},   {"uint", Type::kUint32},   {"uint32", Type::kUint32},
      {"float", Type::kFloat32}, {"float32", Type::kFloat32}, {"double", Type::kFloat64}, {"float64", Type::kFloat64}};
  const auto it = kTypes.find(s);
  if (it == kTypes.end()) return false;
  *t = it->second;
  return true;
}

int SizeOf(Type t) {
  switch (t) {
    case Type::kInt8: case Type::kUint8: return 1;
    case Type::kInt16: case Type::kUint16: return 2;
    case Type::kInt32: case Type::kUint32: case Type::kFloat32: return 4;
    case Type::kFloat64: return 8;
  }
  return 0;
}

double Decode(const char* p, Type t, bool swap) {
  char b[8];
  const int n = SizeOf(t);
  std::memcpy(b, p, static_cast<size_t>(n));
  if (swap) std::reverse(b, b + n);
  switch (t) {
    case Type::kInt8: { std::int8_t v; std::memcpy(&v, b, 1); return v; }
    case Type::kUint8: { std::uint8_t v; std::memcpy(&v, b, 1); return v; }
    case Type::kInt16: { std::int16_t v; std::memcpy(&v, b, 2); return v; }
    case Type::kUint16: { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
    case Type::kInt32: { std::int32_t v; std::memcpy(&v, b, 4); return v; }
    case Type::kUint32: { std::uint32_t v; std::memcpy(&v, b, 4); return v; }
    case Type::kFloat32: { float v; std::memcpy(&v, b, 4); return v; }
    case Type::kFloat64: { double v; std::memcpy(&v, b, 8); return v; }
  }
  return 0;
}

struct Property {
  std::string name;
  Type type = Type::kFloat32;
  bool is_list = false;
};
struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Property> properties;
};

int FindProperty(const Element& e, std::initializer_list<const char*> names) {
  for (const char* n : names) {
    for (size_t i = 0; i < e.properties.size(); ++i) {
      if (e.properties[i].name == n) return static_cast<int>(i);
    }
  }
  return -1;
}

}  // namespace

PointCloud ReadPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "file", path, "cannot open for reading");
  return ReadPly(in, path);
}

PointCloud ReadPly(std::istream& in, const std::string& source) {
  std::string line;
  int line_no = 0;
  auto next_line = [&]() -> bool {
    if (!std::getline(in, line)) return false;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    return true;
  };
  if (!next_line() || line != "ply") throw InputError(source, "line 1", line.substr(0, 20), "expected 'ply': not a PLY file");
  std::string format;
  std::vector<Element> elements;
  bool ended = false;
  while (next_line()) {
    std::istringstream ss(line);
    std::string key;
    ss >> key;
    const std::string where = source + ":" + std::to_string(line_no);
    if (key == "format") {
      std::string version;
      ss >> format >> version;
      if ((format != "ascii" && format != "binary_little_endian" && format != "binary_big_endian") || version != "1.0") {
        throw InputError(where, "format", format + " " + version, "expected ascii, binary_little_endian or binary_big_endian 1.0");
      }
    } else if (key == "element") {
      Element e;
      long long count = -1;
      ss >> e.name >> count;
      if (e.name.empty() || count < 0) throw InputError(where, "element", line, "expected 'element <name> <count>'");
      e.count = static_cast<std::uint64_t>(count);
      elements.push_back(e);
    } else if (key == "property") {
      if (elements.empty()) throw InputError(where, "property", line, "a property before any element");
      Property p;
      std::string type;
      ss >> type;
      if (type == "list") {
        std::string count_type, item_type;
        ss >> count_type >> item_type >> p.name;
        p.is_list = true;
        if (!ParseType(count_type, &p.type) || !ParseType(item_type, &p.type)) throw InputError(where, "property list", line, "unknown type");
      } else {
        ss >> p.name;
        if (!ParseType(type, &p.type)) throw InputError(where, "property type", type, "expected char, uchar, short, ushort, int, uint, float, double (or int8..float64)");
      }
      elements.back().properties.push_back(p);
    } else if (key == "end_header") {
      ended = true;
      break;
    } else if (key != "comment" && key != "obj_info" && !key.empty()) {
      throw InputError(where, "header", line.substr(0, 40), "unknown header keyword");
    }
  }
  if (!ended) throw InputError(source, "header", "line " + std::to_string(line_no), "the file ends before end_header");
  if (format.empty()) throw InputError(source, "format", "(missing)", "the header has no format line");
  size_t vi = elements.size();
  for (size_t i = 0; i < elements.size(); ++i) {
    if (elements[i].name == "vertex") vi = i;
  }
  if (vi == elements.size()) throw InputError(source, "element vertex", "(missing)", "a point cloud needs a vertex element");
  const Element& ve = elements[vi];
  const int ix = FindProperty(ve, {"x"}), iy = FindProperty(ve, {"y"}), iz = FindProperty(ve, {"z"});
  if (ix < 0 || iy < 0 || iz < 0) throw InputError(source, "vertex properties", "", "expected x, y and z");
  const int ii = FindProperty(ve, {"intensity", "scalar_intensity", "scalar_Intensity"});
  const int ic = FindProperty(ve, {"classification", "scalar_classification", "label"});
  const int is = FindProperty(ve, {"point_source_id"});
  const int iu = FindProperty(ve, {"user_data"});
  for (const Property& p : ve.properties) {
    if (p.is_list) throw InputError(source, "vertex property " + p.name, "list", "list properties in the vertex element are not supported");
  }
  const bool binary = format != "ascii";
  const bool swap = format == "binary_big_endian";
  PointCloud out;
  const std::uint64_t n = ve.count;
  out.xyz.resize(n);
  if (ii >= 0) out.intensity.resize(n);
  if (ic >= 0) out.classification.resize(n);
  if (is >= 0) out.point_source_id.resize(n);
  if (iu >= 0) out.user_data.resize(n);
  // Elements before the vertices must be skipped: only fixed-size ones can be.
  for (size_t e = 0; e < vi; ++e) {
    for (std::uint64_t k = 0; k < elements[e].count; ++k) {
      if (!binary) {
        if (!next_line()) throw InputError(source, "element " + elements[e].name, "line " + std::to_string(line_no), "the file ends early");
        continue;
      }
      for (const Property& p : elements[e].properties) {
        if (p.is_list) throw InputError(source, "element " + elements[e].name, "list property " + p.name, "cannot skip list properties before the vertices in a binary file");
        in.ignore(SizeOf(p.type));
      }
    }
  }
  std::vector<int> offsets;
  int record = 0;
  for (const Property& p : ve.properties) {
    offsets.push_back(record);
    record += SizeOf(p.type);
  }
  std::vector<double> values(ve.properties.size());
  std::vector<char> buf(static_cast<size_t>(record));
  const std::streamoff body_start = in.tellg();
  for (std::uint64_t k = 0; k < n; ++k) {
    if (binary) {
      if (!in.read(buf.data(), record)) {
        throw InputError(source, "vertex " + std::to_string(k), "at byte " + std::to_string(body_start + static_cast<std::streamoff>(k) * record),
                         "the file is truncated: the header says " + std::to_string(n) + " vertices");
      }
      for (size_t p = 0; p < ve.properties.size(); ++p) values[p] = Decode(buf.data() + offsets[p], ve.properties[p].type, swap);
    } else {
      if (!next_line()) throw InputError(source, "vertex " + std::to_string(k), "line " + std::to_string(line_no + 1), "the file ends early: the header says " + std::to_string(n) + " vertices");
      std::istringstream ss(line);
      for (size_t p = 0; p < ve.properties.size(); ++p) {
        std::string token;
        char* end = nullptr;
        if (ss >> token) values[p] = std::strtod(token.c_str(), &end);
        if (token.empty() || end != token.c_str() + token.size()) throw InputError(source + ":" + std::to_string(line_no), "property " + ve.properties[p].name, line.substr(0, 60), "expected a number");
      }
    }
    out.xyz[k] = Eigen::Vector3d(values[static_cast<size_t>(ix)], values[static_cast<size_t>(iy)], values[static_cast<size_t>(iz)]);
    if (!out.xyz[k].allFinite()) throw InputError(source, "vertex " + std::to_string(k), "non-finite", "expected finite coordinates");
    if (ii >= 0) out.intensity[k] = static_cast<std::uint16_t>(std::clamp(values[static_cast<size_t>(ii)], 0.0, 65535.0));
    if (ic >= 0) out.classification[k] = static_cast<std::uint8_t>(std::clamp(values[static_cast<size_t>(ic)], 0.0, 255.0));
    if (is >= 0) out.point_source_id[k] = static_cast<std::uint16_t>(std::clamp(values[static_cast<size_t>(is)], 0.0, 65535.0));
    if (iu >= 0) out.user_data[k] = static_cast<std::uint8_t>(std::clamp(values[static_cast<size_t>(iu)], 0.0, 255.0));
  }
  return out;
}

void WritePly(std::ostream& out, const PointCloud& c, const std::string& comment) {
  const size_t n = c.xyz.size();
  auto has = [&](size_t m, const char* name) {
    if (m != 0 && m != n) throw InputError("PLY writer", name, std::to_string(m) + " values", "expected one per point or none");
    return m == n && n > 0;
  };
  const bool wi = has(c.intensity.size(), "intensity"), wc = has(c.classification.size(), "classification");
  const bool ws = has(c.point_source_id.size(), "point_source_id"), wu = has(c.user_data.size(), "user_data");
  out << "ply\nformat binary_little_endian 1.0\n";
  if (!comment.empty()) out << "comment " << comment << "\n";
  out << "element vertex " << n << "\nproperty double x\nproperty double y\nproperty double z\n";
  if (wi) out << "property ushort intensity\n";
  if (wc) out << "property uchar classification\n";
  if (ws) out << "property ushort point_source_id\n";
  if (wu) out << "property uchar user_data\n";
  out << "end_header\n";
  for (size_t i = 0; i < n; ++i) {
    if (!c.xyz[i].allFinite()) throw InputError("PLY writer", "point " + std::to_string(i), "non-finite", "expected finite coordinates");
    out.write(reinterpret_cast<const char*>(c.xyz[i].data()), 24);
    if (wi) out.write(reinterpret_cast<const char*>(&c.intensity[i]), 2);
    if (wc) out.write(reinterpret_cast<const char*>(&c.classification[i]), 1);
    if (ws) out.write(reinterpret_cast<const char*>(&c.point_source_id[i]), 2);
    if (wu) out.write(reinterpret_cast<const char*>(&c.user_data[i]), 1);
  }
}

void WritePly(const std::string& path, const PointCloud& cloud, const std::string& comment) {
  AtomicFileWriter w(path);
  WritePly(w.stream(), cloud, comment);
  w.Commit();
}

}  // namespace geoloc
