#pragma once
// The three tiers of failure (docs/architecture.md, "Errors"):
//  1. a broken internal invariant            -> GEOLOC_CHECK (throws InternalError: a bug in geoloc);
//  2. bad input: a file, a field, an option  -> InputError, whose message names the source, field, value and
//                                               what was expected;
//  3. an expected algorithmic outcome        -> a status in a result struct, never an exception.
#include <stdexcept>
#include <string>
#include <vector>

namespace geoloc {

// Base of every exception geoloc throws on purpose.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Bad input from the user: a file, a command-line option, a coordinate. Tools map it to exit code 1.
class InputError : public Error {
 public:
  explicit InputError(const std::string& message) : Error(message) {}
  // "<source>: field '<field>' = '<value>': <expected>", e.g.
  // "points.csv:3: field 'lat' = '123.4': latitude must be in [-90, 90] degrees".
  InputError(const std::string& source, const std::string& field, const std::string& value,
             const std::string& expected);
};

// A broken internal invariant: a bug in geoloc. Tools map it to exit code 3.
class InternalError : public Error {
 public:
  using Error::Error;
};

// Collects several input problems, then throws them as one InputError, so that one run tells the user everything
// that is wrong with a file (as PDAL's LAS header validation does).
class ErrorCollector {
 public:
  explicit ErrorCollector(std::string source) : source_(std::move(source)) {}
  void Add(const std::string& field, const std::string& value, const std::string& expected);
  bool Empty() const { return problems_.empty(); }
  // Throws InputError listing every problem, if any.
  void ThrowIfAny() const;

 private:
  std::string source_;
  std::vector<std::string> problems_;
};

// Formats a double with enough digits to round-trip, for error messages.
std::string FormatValue(double value);
// Formats a double with `decimals` digits after the point (fixed notation), for reasons and reports.
std::string FormatFixed(double value, int decimals);

[[noreturn]] void ThrowInternalError(const char* file, int line, const char* condition, const std::string& message);

}  // namespace geoloc

// Checks an internal invariant; on failure throws InternalError naming the location and the condition.
#define GEOLOC_CHECK(condition, message)                                                  \
  do {                                                                                    \
    if (!(condition)) ::geoloc::ThrowInternalError(__FILE__, __LINE__, #condition, (message)); \
  } while (false)
