#include "tools/localize/merge_command.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "formats/core/error.h"
#include "formats/results/results_store.h"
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
    std::string source;
    nlohmann::json json;
    StoredResult stored;  // copied byte for byte
  };
  std::map<std::string, Entry> merged;  // image key -> its first source
  std::string revision, revision_source, options;
  size_t read = 0, duplicates = 0;
  for (const std::string& input : o.inputs) {
    if (!fs::exists(input)) throw InputError(input, "results", "missing", "expected results files of geoloc-localize batch");
    std::vector<StoredResult> results;
    if (fs::is_directory(input)) {
      results = ReadResults(input);
    } else {
      const ResultsStore store = ResultsStore::OpenForReading(input);
      store.Validate();
      if (options.empty()) options = store.options_json();
      results = store.ReadAll();
    }
    for (const StoredResult& r : results) {
      const std::string where = input + ": " + r.key;
      const auto j = nlohmann::json::parse(r.json, nullptr, false);
      if (j.is_discarded() || !j.is_object() || !j.contains("status") || !j.contains("map_revision")) {
        throw InputError(where, "JSON", "unparsable or not a result", "expected a geoloc-localize result with status and map_revision");
      }
      const std::string rev = j["map_revision"].get<std::string>();
      if (revision.empty()) {
        revision = rev;
        revision_source = where;
      } else if (rev != revision) {
        throw InputError(where, "map_revision", rev.substr(0, 12),
                         "results of another map than " + revision_source + " (" + revision.substr(0, 12) + "): refusing to merge them");
      }
      ++read;
      const auto it = merged.find(r.key);
      if (it == merged.end()) {
        merged.emplace(r.key, Entry{input, j, r});
        continue;
      }
      ++duplicates;
      if (Essential(it->second.json) != Essential(j)) {
        throw InputError(where, "result", "differs from " + it->second.source,
                         "the same image was localized twice with different outcomes: keep one of the inputs");
      }
    }
  }
  if (merged.empty()) throw InputError("--results", "results", "0", "nothing to merge");
  std::vector<StoredResult> out;
  std::map<std::string, int> status;
  for (const auto& [key, entry] : merged) {
    out.push_back(entry.stored);
    ++status[entry.stored.status];
  }
  WriteResultsFile(o.out, revision, options.empty() ? "{}" : options, out);
  ResultsStore::OpenForReading(o.out).Validate();
  std::cout << "merged " << read << " results from " << o.inputs.size() << " inputs into " << merged.size() << " images in " << o.out
            << " (" << duplicates << " duplicates that agreed; map revision " << revision.substr(0, 12) << ")\n";
  for (const auto& [s, n] : status) std::cout << "  " << n << " x " << s << "\n";
  return cli::kExitOk;
}

}  // namespace

void AddMergeCommand(CLI::App& app) {
  auto o = std::make_shared<MergeOptions>();
  CLI::App* c = app.add_subcommand("merge", "Merge the results files of several shards or machines into one: the same map revision "
                                            "everywhere, an image present twice only if both results agree; written atomically");
  c->add_option("--results", o->inputs, "Results files (geoloc-localize batch --out of each shard) or directories of result JSON files")->required();
  c->add_option("--out", o->out, "Merged results file (replaced atomically)")->required();
  cli::SetRun(c, [o] { return RunMerge(*o); });
}

}  // namespace geoloc::tools
