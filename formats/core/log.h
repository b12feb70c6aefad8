#pragma once
// The one logger of geoloc: levelled lines on stderr, "[geoloc LEVEL hh:mm:ss.mmm] message".
// Thread-safe; the level is process-wide and set by the tools' --log-level option.
#include <sstream>
#include <string>

namespace geoloc {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3, kOff = 4 };

void SetLogLevel(LogLevel level);
LogLevel GetLogLevel();
// Parses "debug", "info", "warning" (or "warn"), "error", "off"; throws InputError otherwise.
LogLevel ParseLogLevel(const std::string& name);
const char* LogLevelName(LogLevel level);

// The current time as ISO 8601 UTC, "2026-12-13T05:48:50Z" (provenance, metadata).
std::string UtcTimestamp();

// Writes one line if `level` is enabled.
void LogMessage(LogLevel level, const std::string& message);
inline bool LogEnabled(LogLevel level) { return level >= GetLogLevel() && level != LogLevel::kOff; }

}  // namespace geoloc

// Stream-style logging that evaluates its arguments only when the level is enabled:
//   GEOLOC_LOG(kInfo) << "read " << n << " points";
#define GEOLOC_LOG(level)                                          \
  for (bool geoloc_log_once_ = ::geoloc::LogEnabled(::geoloc::LogLevel::level); geoloc_log_once_; \
       geoloc_log_once_ = false)                                   \
  ::geoloc::internal::LogLine(::geoloc::LogLevel::level).stream()

namespace geoloc::internal {
class LogLine {
 public:
  explicit LogLine(LogLevel level) : level_(level) {}
  LogLine(const LogLine&) = delete;
  LogLine& operator=(const LogLine&) = delete;
  ~LogLine() { LogMessage(level_, stream_.str()); }
  std::ostringstream& stream() { return stream_; }

 private:
  LogLevel level_;
  std::ostringstream stream_;
};
}  // namespace geoloc::internal
