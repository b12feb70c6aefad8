#pragma once
// The provenance record every geoloc-map command writes with the layers it makes (docs/formats/map-package.md):
// tool and version, the command line, the parameters and the input files with their hashes, the time.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "formats/map_package/map_package.h"

namespace geoloc::tools {

// Remembers this run's command line (called once, from main).
void SetCommandLine(int argc, char** argv);

// `inputs`: an array of {"file", "sha256", ...} objects.
LayerProvenance MakeProvenance(const std::string& layer, const nlohmann::ordered_json& params,
                               const nlohmann::ordered_json& inputs);
// The same, hashing the given input files.
LayerProvenance MakeProvenanceOfFiles(const std::string& layer, const nlohmann::ordered_json& params,
                                      const std::vector<std::string>& input_files);

}  // namespace geoloc::tools
