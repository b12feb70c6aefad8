#pragma once
// What every geoloc executable shares: documented exit codes, common options, and the exception-to-exit-code
// mapping. See docs/cli.md.
#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace geoloc::cli {

// Exit codes of every geoloc tool.
enum ExitCode : int {
  kExitOk = 0,             // everything asked for was done
  kExitUserError = 1,      // bad input: options, files, coordinates (the message names what and where)
  kExitPartial = 2,        // some items failed (e.g. images not localized), results for the others were written
  kExitInternalError = 3,  // a bug in geoloc or an unexpected system failure
};

// Adds --log-level and --version to a tool's top-level app.
void AddCommonOptions(CLI::App& app, const std::string& tool_name);

// Parses argv, runs the selected subcommand's callback, and maps exceptions to exit codes:
// CLI parse errors and InputError -> 1, InternalError and other exceptions -> 3. --help/--version -> 0.
int RunApp(CLI::App& app, int argc, char** argv);

// A flag that turns `*target` off (--no-...). (CLI11 2.1's own "--no-x{false}" and "!--no-x" forms print that
// default spec in --help.)
CLI::Option* AddFalseFlag(CLI::App* command, const std::string& name, bool* target, const std::string& help);

// Makes `run` the action of subcommand `command`; its return value becomes the tool's exit code.
void SetRun(CLI::App* command, std::function<int()> run);

// Parses "a,b,c" into numbers; `count` = 0 accepts any count. Throws InputError naming `option`, the value and
// `layout` (e.g. "lat,lon,h") for non-numbers, non-finite values or a wrong count.
std::vector<double> ParseNumberList(const std::string& text, const std::string& option, size_t count,
                                    const std::string& layout);

// Text appended to every --help: the exit codes.
std::string ExitCodesHelp();

}  // namespace geoloc::cli
