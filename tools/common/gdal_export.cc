#include "tools/common/gdal_export.h"

#include <gdal_utils.h>
#include <unistd.h>

#include <filesystem>

#include "formats/core/error.h"

namespace geoloc::tools {

namespace fs = std::filesystem;

void VectorTranslateAtomically(GDALDatasetH src, std::vector<std::string> args, const std::string& out_path,
                               const std::string& format) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  GDALVectorTranslateOptions* opts = GDALVectorTranslateOptionsNew(argv.data(), nullptr);
  const fs::path out(out_path);
  const std::string temp = (out.parent_path() / (".tmp-" + std::to_string(::getpid()) + "-" + out.filename().string())).string();
  fs::remove_all(temp);
  int usage_error = 0;
  CPLErrorReset();
  GDALDatasetH dst = GDALVectorTranslate(temp.c_str(), nullptr, 1, &src, opts, &usage_error);
  GDALVectorTranslateOptionsFree(opts);
  const std::string err = CPLGetLastErrorMsg();
  if (dst) GDALClose(dst);
  if (!dst || usage_error) {
    fs::remove_all(temp);
    throw InputError(out_path, "export", format, "GDAL could not write it: " + err);
  }
  std::error_code ec;
  if (fs::is_directory(out)) fs::remove_all(out, ec);  // drivers that write a directory (Shapefile)
  fs::rename(temp, out, ec);
  if (ec) throw InputError(out_path, "output", out_path, "cannot move the export into place: " + ec.message());
}

}  // namespace geoloc::tools
