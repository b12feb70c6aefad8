#pragma once
// The map package on disk: one GeoPackage (OGC GeoPackage 1.3, SQLite) file. Spec: docs/formats/map-package.md.
// GIS layers are real feature tables in the map's CRS (written through GDAL/OGR, so QGIS and ogrinfo read them);
// everything else is in attribute tables. Writes are atomic; reads validate schema, version, checksums and
// references, and fail with a precise InputError.
#include <string>

#include "formats/map_package/map_package.h"

namespace geoloc {

struct MapReadOptions {
  bool load_keypoints = true;    // the largest layer; skip it for inspection commands
  bool verify_checksums = true;  // recompute every layer's checksum and the revision
  bool load_descriptor_index = true;  // the stored descriptor index, if any (only with load_keypoints)
};

// Writes `map` to `path` atomically (temporary file, fsync, rename): an interrupted write leaves the previous file
// intact. Sets map->revision to the new content revision. Throws InputError for an invalid map or unwritable path.
void WriteMapPackage(const std::string& path, MapPackage* map);

// Reads and validates a package. Throws InputError naming the file and what is wrong: not a GeoPackage, corrupt
// or truncated (SQLite integrity check), not a geoloc map, a newer major format version, a missing table, a
// checksum mismatch, broken references.
MapPackage ReadMapPackage(const std::string& path, const MapReadOptions& options = MapReadOptions());

// The content revision of a map: SHA-256 over a canonical serialization of every layer, the georeference, the
// parent revision and the title (independent of SQLite's file layout). 64 hex digits.
std::string ComputeMapRevision(const MapPackage& map);

// The checksum of the keypoints layer (the one a StoredDescriptorIndex names).
std::string KeypointsLayerChecksum(const MapPackage& map);

// The format version stored in a package without reading the rest ("1.0"); throws InputError if unreadable.
std::string ReadMapFormatVersion(const std::string& path);

}  // namespace geoloc
