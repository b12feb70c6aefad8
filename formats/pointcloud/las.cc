#include "formats/pointcloud/las.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"

namespace geoloc {
namespace {

template <typename T>
T Get(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));  // x86-64 and ARM are little-endian, as LAS
  return v;
}
template <typename T>
void Put(std::string* buf, size_t offset, T v) {
  std::memcpy(&(*buf)[offset], &v, sizeof(T));
}

std::string FixedString(const char* p, size_t n) {
  std::string s(p, n);
  const size_t z = s.find('\0');
  if (z != std::string::npos) s.resize(z);
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

constexpr int kFormatSizes[] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

}  // namespace

int LasPointFormatSize(int f) { return f >= 0 && f <= 10 ? kFormatSizes[f] : -1; }

LasPoints ReadLas(const std::string& path, const LasReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "file", path, "cannot open for reading");
  in.seekg(0, std::ios::end);
  const auto size = static_cast<std::uint64_t>(in.tellg());
  in.seekg(0);
  return ReadLas(in, path, size, options);
}

LasPoints ReadLas(std::istream& in, const std::string& source, std::uint64_t stream_size,
                  const LasReadOptions& options) {
  char h[375] = {0};
  const std::uint64_t head_len = std::min<std::uint64_t>(375, stream_size);
  in.read(h, static_cast<std::streamsize>(head_len));
  if (stream_size < 4 || std::memcmp(h, "LASF", 4) != 0) {
    throw InputError(source, "file signature", stream_size < 4 ? "(empty)" : std::string(h, 4),
                     "expected 'LASF': not a LAS file");
  }
  if (stream_size < 227) {
    throw InputError(source, "header", std::to_string(stream_size) + " bytes",
                     "truncated: a LAS header has at least 227 bytes");
  }
  LasPoints out;
  LasHeader& hd = out.header;
  ErrorCollector errors(source);
  hd.file_source_id = Get<std::uint16_t>(h + 4);
  hd.global_encoding = Get<std::uint16_t>(h + 6);
  hd.version_major = static_cast<unsigned char>(h[24]);
  hd.version_minor = static_cast<unsigned char>(h[25]);
  hd.system_identifier = FixedString(h + 26, 32);
  hd.generating_software = FixedString(h + 58, 32);
  hd.creation_day = Get<std::uint16_t>(h + 90);
  hd.creation_year = Get<std::uint16_t>(h + 92);
  const std::uint16_t header_size = Get<std::uint16_t>(h + 94);
  hd.offset_to_points = Get<std::uint32_t>(h + 96);
  hd.num_vlrs = Get<std::uint32_t>(h + 100);
  const std::uint8_t raw_format = static_cast<std::uint8_t>(h[104]);
  hd.record_length = Get<std::uint16_t>(h + 105);
  const std::uint32_t legacy_count = Get<std::uint32_t>(h + 107);
  for (int i = 0; i < 3; ++i) {
    hd.scale[i] = Get<double>(h + 131 + 8 * i);
    hd.offset[i] = Get<double>(h + 155 + 8 * i);
    hd.max[i] = Get<double>(h + 179 + 16 * i);
    hd.min[i] = Get<double>(h + 187 + 16 * i);
  }
  if (raw_format & 0xC0) {
    throw InputError(source, "point data format", std::to_string(raw_format),
                     "compressed LAS (LAZ) is not supported; decompress it first (e.g. laszip -i in.laz -o out.las)");
  }
  hd.point_format = raw_format;
  if (hd.version_major != 1 || hd.version_minor > 4) {
    errors.Add("version", std::to_string(hd.version_major) + "." + std::to_string(hd.version_minor), "expected 1.0-1.4");
  }
  const int min_header = hd.version_minor >= 4 ? 375 : hd.version_minor == 3 ? 235 : 227;
  if (header_size < min_header) {
    errors.Add("header size", std::to_string(header_size), "expected >= " + std::to_string(min_header) + " for LAS 1." + std::to_string(hd.version_minor));
  }
  const int fmt_size = LasPointFormatSize(hd.point_format);
  if (fmt_size < 0) {
    errors.Add("point data format", std::to_string(hd.point_format), "expected 0-10");
  } else if (hd.record_length < fmt_size) {
    errors.Add("point data record length", std::to_string(hd.record_length),
               "expected >= " + std::to_string(fmt_size) + " for point format " + std::to_string(hd.point_format));
  }
  if (hd.offset_to_points < header_size) {
    errors.Add("offset to point data", std::to_string(hd.offset_to_points), "expected >= the header size " + std::to_string(header_size));
  }
  for (int i = 0; i < 3; ++i) {
    if (!(hd.scale[i] > 0) || !std::isfinite(hd.scale[i])) errors.Add(std::string("scale ") + "xyz"[i], FormatValue(hd.scale[i]), "expected a positive finite scale");
    if (!std::isfinite(hd.offset[i])) errors.Add(std::string("offset ") + "xyz"[i], FormatValue(hd.offset[i]), "expected a finite offset");
  }
  hd.num_points = legacy_count;
  if (hd.version_minor >= 4 && header_size >= 375) {
    const std::uint64_t count14 = Get<std::uint64_t>(h + 247);
    if (count14 != 0) hd.num_points = count14;
    if (legacy_count != 0 && count14 != 0 && legacy_count != count14) {
      errors.Add("legacy point count", std::to_string(legacy_count), "disagrees with the 64-bit point count " + std::to_string(count14));
    }
  }
  errors.ThrowIfAny();

  // VLRs: CRS records and the LASzip record.
  std::uint64_t pos = header_size;
  in.seekg(static_cast<std::streamoff>(pos));
  for (std::uint32_t v = 0; v < hd.num_vlrs; ++v) {
    char vh[54];
    if (pos + 54 > hd.offset_to_points || !in.read(vh, 54)) {
      throw InputError(source, "VLR " + std::to_string(v), "at byte " + std::to_string(pos),
                       "truncated or overlapping the point data (header says " + std::to_string(hd.num_vlrs) + " VLRs)");
    }
    const std::string user = FixedString(vh + 2, 16);
    const std::uint16_t record_id = Get<std::uint16_t>(vh + 18);
    const std::uint16_t length = Get<std::uint16_t>(vh + 20);
    if (pos + 54 + length > hd.offset_to_points) {
      throw InputError(source, "VLR " + std::to_string(v) + " length", std::to_string(length),
                       "runs past the start of the point data at byte " + std::to_string(hd.offset_to_points));
    }
    std::string body(length, '\0');
    in.read(body.data(), length);
    if (user == "laszip encoded") {
      throw InputError(source, "VLR", "laszip encoded", "compressed LAS (LAZ) is not supported; decompress it first");
    }
    if (user == "LASF_Projection" && record_id == 2112) hd.wkt = FixedString(body.data(), body.size());
    if (user == "LASF_Projection" && record_id == 34735) hd.has_geotiff = true;
    pos += 54 + length;
  }

  const std::uint64_t needed = static_cast<std::uint64_t>(hd.offset_to_points) + hd.num_points * static_cast<std::uint64_t>(hd.record_length);
  if (needed > stream_size) {
    const std::uint64_t whole = (stream_size - std::min<std::uint64_t>(stream_size, hd.offset_to_points)) / static_cast<std::uint64_t>(hd.record_length);
    throw InputError(source, "point count", std::to_string(hd.num_points),
                     "the file is truncated: it ends at byte " + std::to_string(stream_size) + " but " +
                         std::to_string(hd.num_points) + " points of " + std::to_string(hd.record_length) +
                         " bytes need " + std::to_string(needed) + " bytes (only " + std::to_string(whole) +
                         " whole points present; the first missing point starts at byte " +
                         std::to_string(hd.offset_to_points + whole * static_cast<std::uint64_t>(hd.record_length)) + ")");
  }

  const std::uint64_t n = hd.num_points;
  out.xyz.resize(n);
  out.intensity.resize(n);
  out.classification.resize(n);
  out.point_source_id.resize(n);
  out.user_data.resize(n);
  out.gps_time.assign(n, 0.0);
  const bool extended = hd.point_format >= 6;
  const bool has_time = extended || hd.point_format == 1 || hd.point_format == 3 || hd.point_format == 4 || hd.point_format == 5;
  in.seekg(static_cast<std::streamoff>(hd.offset_to_points));
  const std::uint64_t chunk = std::max<std::uint64_t>(1, options.chunk_points);
  std::string buf;
  for (std::uint64_t start = 0; start < n; start += chunk) {
    const std::uint64_t count = std::min(chunk, n - start);
    buf.resize(count * static_cast<std::uint64_t>(hd.record_length));
    if (!in.read(buf.data(), static_cast<std::streamsize>(buf.size()))) {
      throw InputError(source, "point data", "at byte " + std::to_string(hd.offset_to_points + start * static_cast<std::uint64_t>(hd.record_length)),
                       "read error or unexpected end of file");
    }
    for (std::uint64_t i = 0; i < count; ++i) {
      const char* r = buf.data() + i * static_cast<std::uint64_t>(hd.record_length);
      const std::uint64_t k = start + i;
      for (int a = 0; a < 3; ++a) out.xyz[k][a] = Get<std::int32_t>(r + 4 * a) * hd.scale[a] + hd.offset[a];
      out.intensity[k] = Get<std::uint16_t>(r + 12);
      out.user_data[k] = static_cast<std::uint8_t>(r[17]);
      if (extended) {
        out.classification[k] = static_cast<std::uint8_t>(r[16]);
        out.point_source_id[k] = Get<std::uint16_t>(r + 20);
        out.gps_time[k] = Get<double>(r + 22);
      } else {
        out.classification[k] = static_cast<std::uint8_t>(r[15] & 0x1F);
        out.point_source_id[k] = Get<std::uint16_t>(r + 18);
        if (has_time) out.gps_time[k] = Get<double>(r + 20);
      }
    }
    if (options.progress) options.progress(start + count, n);
  }
  return out;
}

void WriteLas(std::ostream& out, const LasPoints& pts, const LasWriteOptions& o) {
  const size_t n = pts.xyz.size();
  auto check_size = [&](size_t m, const char* name) {
    if (m != 0 && m != n) throw InputError("LAS writer", name, std::to_string(m) + " values", "expected one per point (" + std::to_string(n) + ") or none");
  };
  check_size(pts.intensity.size(), "intensity");
  check_size(pts.classification.size(), "classification");
  check_size(pts.point_source_id.size(), "point_source_id");
  check_size(pts.gps_time.size(), "gps_time");
  check_size(pts.user_data.size(), "user_data");
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (size_t i = 0; i < n; ++i) {
    if (!pts.xyz[i].allFinite()) throw InputError("LAS writer", "point " + std::to_string(i), "non-finite", "expected finite coordinates");
    lo = lo.cwiseMin(pts.xyz[i]);
    hi = hi.cwiseMax(pts.xyz[i]);
  }
  if (n == 0) lo = hi = Eigen::Vector3d::Zero();
  Eigen::Vector3d offset = o.offset;
  for (int a = 0; a < 3; ++a) {
    if (std::isnan(offset[a])) offset[a] = std::floor(lo[a]);
    const double span_lo = (lo[a] - offset[a]) / o.scale[a], span_hi = (hi[a] - offset[a]) / o.scale[a];
    if (span_lo < -2147483648.0 || span_hi > 2147483647.0) {
      throw InputError("LAS writer", std::string("coordinate ") + "xyz"[a], FormatValue(hi[a]),
                       "does not fit int32 with scale " + FormatValue(o.scale[a]) + " and offset " + FormatValue(offset[a]));
    }
  }
  const std::string wkt = o.wkt;
  const bool write_wkt = !wkt.empty();
  const std::uint32_t vlr_bytes = write_wkt ? static_cast<std::uint32_t>(54 + wkt.size() + 1) : 0;
  std::string h(375, '\0');
  std::memcpy(&h[0], "LASF", 4);
  Put<std::uint16_t>(&h, 4, o.file_source_id);
  Put<std::uint16_t>(&h, 6, static_cast<std::uint16_t>(write_wkt ? 0x10 : 0x0));  // bit 4: the CRS is WKT
  h[24] = 1;
  h[25] = 4;
  std::memcpy(&h[26], o.system_identifier.data(), std::min<size_t>(31, o.system_identifier.size()));
  std::memcpy(&h[58], o.generating_software.data(), std::min<size_t>(31, o.generating_software.size()));
  Put<std::uint16_t>(&h, 90, o.creation_day);
  Put<std::uint16_t>(&h, 92, o.creation_year);
  Put<std::uint16_t>(&h, 94, 375);
  Put<std::uint32_t>(&h, 96, 375 + vlr_bytes);
  Put<std::uint32_t>(&h, 100, write_wkt ? 1 : 0);
  h[104] = 6;
  Put<std::uint16_t>(&h, 105, 30);
  Put<std::uint32_t>(&h, 107, 0);  // legacy counts are 0 for point formats 6-10
  for (int a = 0; a < 3; ++a) {
    Put<double>(&h, 131 + 8 * static_cast<size_t>(a), o.scale[a]);
    Put<double>(&h, 155 + 8 * static_cast<size_t>(a), offset[a]);
    Put<double>(&h, 179 + 16 * static_cast<size_t>(a), hi[a]);
    Put<double>(&h, 187 + 16 * static_cast<size_t>(a), lo[a]);
  }
  Put<std::uint64_t>(&h, 247, n);
  Put<std::uint64_t>(&h, 255, n);  // all points are single (first) returns
  out.write(h.data(), static_cast<std::streamsize>(h.size()));
  if (write_wkt) {
    std::string v(54, '\0');
    std::memcpy(&v[2], "LASF_Projection", 15);
    Put<std::uint16_t>(&v, 18, 2112);
    Put<std::uint16_t>(&v, 20, static_cast<std::uint16_t>(wkt.size() + 1));
    std::memcpy(&v[22], "OGC WKT coordinate system", 25);
    out.write(v.data(), 54);
    out.write(wkt.c_str(), static_cast<std::streamsize>(wkt.size() + 1));
  }
  std::string rec(30, '\0');
  for (size_t i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) {
      Put<std::int32_t>(&rec, 4 * static_cast<size_t>(a), static_cast<std::int32_t>(std::llround((pts.xyz[i][a] - offset[a]) / o.scale[a])));
    }
    Put<std::uint16_t>(&rec, 12, pts.intensity.empty() ? 0 : pts.intensity[i]);
    rec[14] = 0x11;  // return 1 of 1
    rec[15] = 0;
    rec[16] = static_cast<char>(pts.classification.empty() ? 1 : pts.classification[i]);
    rec[17] = static_cast<char>(pts.user_data.empty() ? 0 : pts.user_data[i]);
    Put<std::int16_t>(&rec, 18, 0);
    Put<std::uint16_t>(&rec, 20, pts.point_source_id.empty() ? 0 : pts.point_source_id[i]);
    Put<double>(&rec, 22, pts.gps_time.empty() ? 0.0 : pts.gps_time[i]);
    out.write(rec.data(), 30);
  }
}

void WriteLas(const std::string& path, const LasPoints& points, const LasWriteOptions& options) {
  AtomicFileWriter w(path);
  WriteLas(w.stream(), points, options);
  w.Commit();
}

}  // namespace geoloc
