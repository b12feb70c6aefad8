#pragma once
// A CityJSON importer (versions 1.0, 1.1, 2.0): Building and BuildingPart objects with Solid, MultiSurface,
// CompositeSurface, MultiSolid or CompositeSolid geometry, the `transform` (scale, translate), semantic surfaces
// (WallSurface, RoofSurface, ...) or, without semantics (LoD1), surfaces classified by their normal. The result is a
// synthetic scene geometry in a local map frame (the CRS coordinates shifted to the buildings' centre), with its
// CRS, so that scans and images of real building shapes can be simulated.
#include <string>
#include <vector>

#include "formats/geodesy/crs.h"
#include "tools/synth/scene.h"

namespace geoloc::synth {

struct CityJsonOptions {
  std::string default_crs = "EPSG:28992";  // used when the file names no referenceSystem (e.g. Den Haag's)
  std::string lod;                          // LoD to use ("2", "2.2", "1"); empty: the highest per object
  double radius_m = 0;                      // > 0: keep only buildings within this distance of the first one
  bool Check() const;
};

struct CityJsonScene {
  SceneGeometry geometry;
  Crs crs;                      // the file's CRS (or default_crs)
  Eigen::Vector3d crs_from_map_translation = Eigen::Vector3d::Zero();  // map = CRS - this
  std::string version;          // CityJSON version of the file
  int num_objects = 0;          // objects with geometry that were imported
  int num_wall_polygons = 0, num_roof_polygons = 0, num_other_polygons = 0;
  int skipped_degenerate = 0, skipped_holes = 0, skipped_far = 0, skipped_unsupported = 0;
  std::string BriefReport() const;
};

// Throws InputError naming the file and the JSON path for malformed input (not CityJSON, an unsupported major
// version, vertex indices out of range, missing transform values, an unknown geometry type) and for files with no
// building geometry at all.
CityJsonScene ImportCityJson(const std::string& path, const CityJsonOptions& options = CityJsonOptions());

}  // namespace geoloc::synth
