#pragma once
// LAS point clouds (ASPRS LAS 1.0-1.4, point data record formats 0-10), our own reader and writer: no LAS library
// is packaged for Debian 12. Spec: ASPRS "LAS Specification 1.4 R15". Little-endian throughout.
// Compressed LAS (LAZ) is detected and refused with a clear error. Coordinates are returned in double precision:
// real scans carry UTM/RD coordinates of 6-7 digits that float32 cannot hold to the millimetre.
#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <istream>
#include <limits>
#include <string>
#include <vector>

#include "formats/pointcloud/point_cloud.h"

namespace geoloc {

struct LasHeader {
  int version_major = 1;
  int version_minor = 4;
  int point_format = 6;           // 0-10
  int record_length = 30;         // bytes per point record (>= the format's size; extra bytes allowed)
  std::uint64_t num_points = 0;
  std::uint32_t offset_to_points = 0;
  std::uint32_t num_vlrs = 0;
  std::uint16_t global_encoding = 0;
  std::uint16_t file_source_id = 0;
  std::uint16_t creation_day = 0;
  std::uint16_t creation_year = 0;
  Eigen::Vector3d scale = Eigen::Vector3d::Constant(0.001);
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  Eigen::Vector3d min = Eigen::Vector3d::Zero(), max = Eigen::Vector3d::Zero();
  std::string system_identifier;
  std::string generating_software;
  std::string wkt;        // OGC WKT CRS from the LASF_Projection VLR 2112, if any
  bool has_geotiff = false;  // GeoKeyDirectory VLR 34735 present
};

// Minimum record length of a point data record format, or -1 if the format is unknown.
int LasPointFormatSize(int point_format);

// The points of a LAS file (classification of formats 0-5: the low 5 bits; gps_time 0 for formats without time)
// and its header.
struct LasPoints : PointCloud {
  LasHeader header;
};

struct LasReadOptions {
  std::uint64_t chunk_points = 1 << 20;  // points read per chunk
  // Called after each chunk with (points read so far, total); may be empty.
  std::function<void(std::uint64_t, std::uint64_t)> progress;
};

// Reads a LAS file. Throws InputError naming the file, the field, the value and (for truncation) the byte offset
// when the header is invalid (every problem at once), the file is LAZ-compressed, or points are missing.
LasPoints ReadLas(const std::string& path, const LasReadOptions& options = LasReadOptions());
LasPoints ReadLas(std::istream& in, const std::string& source, std::uint64_t stream_size,
                  const LasReadOptions& options = LasReadOptions());

struct LasWriteOptions {
  Eigen::Vector3d scale = Eigen::Vector3d::Constant(0.0001);  // 0.1 mm
  // Offset subtracted before scaling; NaN: chosen from the data (the minimum, rounded down to 1 m).
  Eigen::Vector3d offset = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  std::string wkt;                      // OGC WKT of the CRS; written as VLR 2112 (LAS 1.4 requires one for format 6)
  std::string system_identifier = "geoloc";
  std::string generating_software = "geoloc";
  std::uint16_t file_source_id = 0;
  std::uint16_t creation_day = 1;       // fixed, not today's date: outputs must be reproducible
  std::uint16_t creation_year = 2026;
};

// Writes LAS 1.4, point data record format 6, atomically. Throws InputError for coordinates that do not fit the
// scale and offset (int32 range) or are not finite.
void WriteLas(const std::string& path, const LasPoints& points, const LasWriteOptions& options = LasWriteOptions());
void WriteLas(std::ostream& out, const LasPoints& points, const LasWriteOptions& options);

}  // namespace geoloc
