// geoloc-dataset: converts public datasets into geoloc's documented inputs (poses files, cameras.txt, clouds,
// split lists), for the evaluation commands and benchmarks.
#include "tools/common/cli.h"
#include "tools/datasets/kitti.h"
#include "tools/datasets/synthetic.h"

int main(int argc, char** argv) {
  CLI::App app{"geoloc-dataset: convert public datasets into geoloc inputs (docs/formats/poses.md).\n"
               "Available in this version: kitti (KITTI raw drives), synthetic (geoloc-synth scenes). Strecha is not converted yet."};
  geoloc::cli::AddCommonOptions(app, "geoloc-dataset");
  geoloc::tools::AddKittiCommand(app);
  geoloc::tools::AddSyntheticCommand(app);
  return geoloc::cli::RunApp(app, argc, argv);
}
