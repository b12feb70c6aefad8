#include "tools/map/provenance.h"

#include "formats/core/log.h"
#include "formats/core/sha256.h"
#include "formats/core/version.h"

namespace geoloc::tools {
namespace {
std::string g_command_line;
}

void SetCommandLine(int argc, char** argv) {
  g_command_line.clear();
  for (int i = 0; i < argc; ++i) g_command_line += (i ? " " : "") + std::string(argv[i]);
}

LayerProvenance MakeProvenance(const std::string& layer, const nlohmann::ordered_json& params,
                               const nlohmann::ordered_json& inputs) {
  LayerProvenance p;
  p.layer = layer;
  p.tool = std::string("geoloc-map ") + kVersionString;
  p.command_line = g_command_line;
  p.parameters_json = params.dump();
  p.inputs_json = inputs.dump();
  p.time_utc = UtcTimestamp();
  return p;
}

LayerProvenance MakeProvenanceOfFiles(const std::string& layer, const nlohmann::ordered_json& params,
                                      const std::vector<std::string>& input_files) {
  nlohmann::ordered_json in = nlohmann::ordered_json::array();
  for (const std::string& f : input_files) in.push_back({{"file", f}, {"sha256", FileSha256(f)}});
  return MakeProvenance(layer, params, in);
}

}  // namespace geoloc::tools
