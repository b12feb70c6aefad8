#include "tools/localize/merge_command.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "tools/common/cli.h"

namespace geoloc::tools {
namespace {

namespace fs = std::filesystem;

struct MergeOptions {
  std::vector<std::string> inputs;
  std::string out;
};

// What must agree when one image has results in two inputs (timings and tool runs may differ).
nlohmann::json Essential(const nlohmann::json& j) {
  nlohmann::json e;
  for (const char* k : {"image", "status", "reason", "map_revision", "pose", "num_inliers"}) {
    if (j.contains(k)) e[k] = j[k];
  }
  return e;
}

int RunMerge(const MergeOptions& o) {
  struct Entry {
    fs::path source;
    nlohmann::json json;
    std::string text;  // the file as written (copied byte for byte)
  };
  std::map<std::string, Entry> merged;  // result file name -> its first source
  std::string revision, revision_source;
  size_t read = 0, duplicates = 0;
  for (const std::string& dir : o.inputs) {
    if (!fs::is_directory(dir)) throw InputError(dir, "results", "not a directory", "expected result directories of geoloc-localize batch");
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir)) {
      if (e.path().extension() == ".json") files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) {
      std::ifstream in(f, std::ios::binary);
      std::stringstream buffer;
      buffer << in.rdbuf();
      const std::string text = buffer.str();
      const auto j = nlohmann::json::parse(text, nullptr, false);
      if (j.is_discarded() || !j.is_object() || !j.contains("status") || !j.contains("map_revision")) {
        throw InputError(f.string(), "JSON", "unparsable or not a result", "expected a geoloc-localize result with status and map_revision");
      }
      const std::string rev = j["map_revision"].get<std::string>();
      if (revision.empty()) {
        revision = rev;
        revision_source = f.string();
      } else if (rev != revision) {
        throw InputError(f.string(), "map_revision", rev.substr(0, 12),
                         "results of another map than " + revision_source + " (" + revision.substr(0, 12) + "): refusing to merge them");
      }
      ++read;
      const std::string name = f.filename().string();
      const auto it = merged.find(name);
      if (it == merged.end()) {
        merged.emplace(name, Entry{f, j, text});
        continue;
      }
      ++duplicates;
      if (Essential(it->second.json) != Essential(j)) {
        throw InputError(f.string(), "result", "differs from " + it->second.source.string(),
                         "the same image was localized twice with different outcomes: keep one of the inputs");
      }
    }
  }
  if (merged.empty()) throw InputError("--results", "results", "0 JSON files", "nothing to merge");
  fs::create_directories(o.out);
  std::map<std::string, int> status;
  for (const auto& [name, entry] : merged) {
    WriteFileAtomically((fs::path(o.out) / name).string(), entry.text);
    ++status[entry.json["status"].get<std::string>()];
  }
  std::cout << "merged " << read << " results from " << o.inputs.size() << " directories into " << merged.size() << " images in " << o.out
            << " (" << duplicates << " duplicates that agreed; map revision " << revision.substr(0, 12) << ")\n";
  for (const auto& [s, n] : status) std::cout << "  " << n << " x " << s << "\n";
  return cli::kExitOk;
}

}  // namespace

void AddMergeCommand(CLI::App& app) {
  auto o = std::make_shared<MergeOptions>();
  CLI::App* c = app.add_subcommand("merge", "Merge the result directories of several shards or machines into one: the same map revision "
                                            "everywhere, an image present twice only if both results agree; files written atomically");
  c->add_option("--results", o->inputs, "Result directories (geoloc-localize batch --out of each shard)")->required();
  c->add_option("--out", o->out, "Merged results directory (created; files in it are replaced)")->required();
  cli::SetRun(c, [o] { return RunMerge(*o); });
}

}  // namespace geoloc::tools
