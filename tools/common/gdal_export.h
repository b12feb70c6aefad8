#pragma once
// Vector exports through GDALVectorTranslate (the library behind ogr2ogr), written atomically: into a temporary
// path beside the output, then renamed over it, so an interrupted export never leaves half a file.
#include <gdal.h>

#include <string>
#include <vector>

namespace geoloc::tools {

// Translates the open vector dataset `src` with ogr2ogr-style `args` (e.g. {"-f", "GeoJSON", "-t_srs", "EPSG:4326"})
// into `out_path`. Throws InputError naming out_path and `format` with GDAL's message when GDAL cannot write it.
void VectorTranslateAtomically(GDALDatasetH src, std::vector<std::string> args, const std::string& out_path,
                               const std::string& format);

}  // namespace geoloc::tools
