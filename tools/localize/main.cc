// geoloc-localize: computes where images were taken. A thin dispatcher over the libraries (docs/cli.md).
#include "tools/common/cli.h"
#include "tools/localize/align_command.h"
#include "tools/localize/export_command.h"
#include "tools/localize/geopose_command.h"
#include "tools/localize/image_command.h"
#include "tools/localize/merge_command.h"

int main(int argc, char** argv) {
  CLI::App app{"geoloc-localize: compute the 6-DoF pose and Earth position of images against a geoloc map.\n"
               "Available in this version: image (ground images against prior images), batch (archives, resumable, "
               "sharded), eval (against ground truth), "
               "export (GeoJSON, KML, GPKG, Shapefile, CSV; COLMAP, kapture, OPK; EXIF/XMP write-back), geopose (Earth pose "
               "of a given cam_from_map pose), image/batch --mode overhead (nadir drone photos against the map's wall tops), "
               "align-pair (overlapping nadir photos), merge (shards)."};
  geoloc::cli::AddCommonOptions(app, "geoloc-localize");
  geoloc::tools::AddGeoposeCommand(app);
  geoloc::tools::AddImageCommand(app);
  geoloc::tools::AddBatchCommand(app);
  geoloc::tools::AddEvalCommand(app);
  geoloc::tools::AddExportCommand(app);
  geoloc::tools::AddAlignPairCommand(app);
  geoloc::tools::AddMergeCommand(app);
  return geoloc::cli::RunApp(app, argc, argv);
}
