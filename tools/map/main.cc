// geoloc-map: map building, georeferencing and inspection. A thin dispatcher: every subcommand is a Run*
// function over the libraries (docs/cli.md).
#include "tools/common/cli.h"
#include "tools/map/crs_commands.h"
#include "tools/map/image_commands.h"
#include "tools/map/sfm_commands.h"
#include "tools/map/package_commands.h"
#include "tools/map/provenance.h"
#include "tools/map/render_diff.h"
#include "tools/map/scan_commands.h"

int main(int argc, char** argv) {
  CLI::App app{"geoloc-map: build, georeference and inspect geoloc map packages.\n"
               "Available in this version: crs (coordinate conversion), import-synthetic, info, validate, upgrade, "
               "export, georef, diff, render, build (from laser scans), eval-scan-map, eval-normals, eval-footprints, add-images "
               "(posed prior images ray-cast into a laser cloud), index, fill-points, eval-keypoints, build-sfm (through COLMAP: "
               "known poses, an imported workspace, or free SfM, which is not reliable yet: README)."};
  geoloc::cli::AddCommonOptions(app, "geoloc-map");
  geoloc::tools::SetCommandLine(argc, argv);
  geoloc::tools::AddCrsCommands(app);
  geoloc::tools::AddPackageCommands(app);
  geoloc::tools::AddRenderDiffCommands(app);
  geoloc::tools::AddScanCommands(app);
  geoloc::tools::AddImageCommands(app);
  geoloc::tools::AddSfmCommands(app);
  return geoloc::cli::RunApp(app, argc, argv);
}
