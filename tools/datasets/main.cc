// geoloc-dataset: converts public datasets into geoloc's documented inputs (poses files, cameras.txt, clouds,
// split lists), for the evaluation commands and benchmarks.
#include "tools/common/cli.h"
#include "tools/datasets/kitti.h"
#include "tools/datasets/strecha.h"
#include "tools/datasets/synthetic.h"

int main(int argc, char** argv) {
  CLI::App app{"geoloc-dataset: convert public datasets into geoloc inputs (docs/formats/poses.md).\n"
               "Available: kitti (KITTI raw drives), strecha (Strecha multi-view scenes), synthetic (geoloc-synth scenes)."};
  geoloc::cli::AddCommonOptions(app, "geoloc-dataset");
  geoloc::tools::AddKittiCommand(app);
  geoloc::tools::AddStrechaCommand(app);
  geoloc::tools::AddSyntheticCommand(app);
  return geoloc::cli::RunApp(app, argc, argv);
}
