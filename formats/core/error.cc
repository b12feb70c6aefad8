#include "formats/core/error.h"

#include <cmath>
#include <sstream>

namespace geoloc {

InputError::InputError(const std::string& source, const std::string& field, const std::string& value,
                       const std::string& expected)
    : Error(source + ": field '" + field + "' = '" + value + "': " + expected) {}

void ErrorCollector::Add(const std::string& field, const std::string& value, const std::string& expected) {
  problems_.push_back("field '" + field + "' = '" + value + "': " + expected);
}

void ErrorCollector::ThrowIfAny() const {
  if (problems_.empty()) return;
  std::ostringstream out;
  out << source_ << ": " << problems_.size() << (problems_.size() == 1 ? " problem" : " problems");
  for (const std::string& p : problems_) out << "\n  - " << p;
  throw InputError(out.str());
}

std::string FormatFixed(double value, int decimals) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(decimals);
  out << value;
  return out.str();
}

std::string FormatValue(double value) {
  if (std::isnan(value)) return "NaN";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  std::ostringstream out;
  out.precision(15);
  out << value;
  return out.str();
}

void ThrowInternalError(const char* file, int line, const char* condition, const std::string& message) {
  std::ostringstream out;
  out << "internal error (a bug in geoloc, please report it) at " << file << ":" << line << ": check '" << condition
      << "' failed: " << message;
  throw InternalError(out.str());
}

}  // namespace geoloc
