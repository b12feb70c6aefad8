#include "tools/common/cli.h"

#include <cmath>
#include <iostream>
#include <sstream>

#include <glog/logging.h>

#include "formats/core/error.h"
#include "formats/core/log.h"
#include "formats/core/version.h"

namespace geoloc::cli {
namespace {
int g_exit_code = kExitOk;
}  // namespace

CLI::Option* AddFalseFlag(CLI::App* command, const std::string& name, bool* target, const std::string& help) {
  return command->add_flag_callback(name, [target] { *target = false; }, help);
}

void SetRun(CLI::App* command, std::function<int()> run) {
  command->callback([run = std::move(run)] { g_exit_code = run(); });
}

std::vector<double> ParseNumberList(const std::string& text, const std::string& option, size_t count,
                                    const std::string& layout) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || end != item.c_str() + item.size() || !std::isfinite(v)) {
      throw InputError(option, "value " + std::to_string(out.size() + 1), item, "expected a finite number");
    }
    out.push_back(v);
  }
  if (out.empty() || (count && out.size() != count)) {
    throw InputError(option, "values", text,
                     "expected " + (count ? std::to_string(count) + " " : std::string()) + "comma-separated numbers: " + layout);
  }
  return out;
}

std::string ExitCodesHelp() {
  return "Exit codes: 0 ok, 1 bad input (options, files, coordinates), 2 partial results, 3 internal error.";
}

void AddCommonOptions(CLI::App& app, const std::string& tool_name) {
  app.set_version_flag("--version", std::string(tool_name) + " (geoloc) " + kVersionString);
  app.add_option_function<std::string>(
         "--log-level",
         [](const std::string& level) {
           SetLogLevel(ParseLogLevel(level));
           // Ceres' own messages (glog), e.g. a rank-deficient covariance the localizers already report as a status.
           FLAGS_minloglevel = level == "debug" ? google::GLOG_INFO : google::GLOG_FATAL;
         },
         "Log verbosity on stderr: debug, info, warning, error, off (default: info)")
      ->check(CLI::IsMember({"debug", "info", "warning", "warn", "error", "off"}))
      ->trigger_on_parse();
  app.footer(ExitCodesHelp());
  app.require_subcommand(1);  // tools without subcommands override this
}

int RunApp(CLI::App& app, int argc, char** argv) {
  try {
    g_exit_code = kExitOk;
    if (!google::IsGoogleLoggingInitialized()) google::InitGoogleLogging(argc > 0 ? argv[0] : "geoloc");
    FLAGS_logtostderr = true;
    FLAGS_minloglevel = google::GLOG_FATAL;  // --log-level debug lowers it
    app.parse(argc, argv);
    return g_exit_code;
  } catch (const CLI::Success& e) {
    return app.exit(e);  // --help, --version
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitUserError;
  } catch (const InputError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return kExitUserError;
  } catch (const InternalError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return kExitInternalError;
  } catch (const std::exception& e) {
    std::cerr << "internal error: " << e.what() << "\n";
    return kExitInternalError;
  }
}

}  // namespace geoloc::cli
