// geoloc-localize: computes where images were taken. A thin dispatcher over the libraries (docs/cli.md).
#include "tools/common/cli.h"
#include "tools/localize/geopose_command.h"

int main(int argc, char** argv) {
  CLI::App app{"geoloc-localize: compute the 6-DoF pose and Earth position of images against a geoloc map.\n"
               "Available in this version: geopose (Earth pose of a given cam_from_map pose). Image localization "
               "(image, batch), merge, export and eval are not implemented yet."};
  geoloc::cli::AddCommonOptions(app, "geoloc-localize");
  geoloc::tools::AddGeoposeCommand(app);
  return geoloc::cli::RunApp(app, argc, argv);
}
