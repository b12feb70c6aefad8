#include "formats/pointcloud/cloud_file.h"

#include <cctype>
#include <filesystem>

#include "formats/core/error.h"
#include "formats/pointcloud/las.h"
#include "formats/pointcloud/ply.h"
#include "formats/pointcloud/text_cloud.h"

namespace geoloc {

PointCloud ReadPointCloudFile(const std::string& path, const std::string& text_columns) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".laz") {
    throw InputError(path, "file type", ".laz",
                     "compressed LAS is not supported; decompress it first (e.g. laszip -i in.laz -o out.las)");
  }
  if (ext == ".las") return ReadLas(path, LasReadOptions());
  if (ext == ".ply") return ReadPly(path);
  if (ext == ".pcd") return ReadPcd(path);
  if (ext == ".xyz" || ext == ".pts" || ext == ".txt" || ext == ".csv") {
    TextCloudOptions o;
    if (!text_columns.empty()) o.columns = text_columns;
    return ReadTextCloud(path, o);
  }
  throw InputError(path, "file type", ext, "expected .las, .ply, .pcd, .xyz, .pts, .txt or .csv");
}

}  // namespace geoloc
