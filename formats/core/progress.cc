#include "formats/core/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <sstream>

#include "formats/core/log.h"

namespace geoloc {
namespace {
double Seconds(std::chrono::steady_clock::duration d) { return std::chrono::duration<double>(d).count(); }

std::string FormatDuration(double s) {
  std::ostringstream out;
  if (s < 60) {
    out << static_cast<int>(s + 0.5) << " s";
  } else if (s < 3600) {
    out << static_cast<int>(s / 60) << " min " << static_cast<int>(s) % 60 << " s";
  } else {
    out << static_cast<int>(s / 3600) << " h " << (static_cast<int>(s) % 3600) / 60 << " min";
  }
  return out.str();
}
}  // namespace

ProgressReporter::ProgressReporter(std::string label, std::uint64_t total, Options options)
    : label_(std::move(label)), total_(total), options_(std::move(options)), mode_(options_.mode) {
  if (mode_ == Mode::kAuto) mode_ = isatty(STDERR_FILENO) ? Mode::kBar : Mode::kLog;
  if (GetLogLevel() > LogLevel::kInfo) mode_ = Mode::kSilent;
  start_ = last_report_ = std::chrono::steady_clock::now();
}

ProgressReporter::~ProgressReporter() { Finish(); }

std::string ProgressReporter::FormatLine(const std::string& label, std::uint64_t done, std::uint64_t total,
                                         double elapsed_s, const std::string& unit, const std::string& share_label,
                                         std::uint64_t hits) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(1);
  out << label << "  " << done;
  if (total > 0) out << "/" << total << " (" << 100.0 * static_cast<double>(done) / static_cast<double>(total) << " %)";
  const double rate = elapsed_s > 0 ? static_cast<double>(done) / elapsed_s : 0.0;
  out << "  " << rate << " " << unit << "/s";
  if (total > 0 && done > 0 && done < total) {
    out << "  ETA " << FormatDuration(static_cast<double>(total - done) / rate);
  } else if (done >= total && total > 0) {
    out << "  in " << FormatDuration(elapsed_s);
  }
  if (!share_label.empty() && done > 0) out << "  " << share_label << " " << 100.0 * static_cast<double>(hits) / static_cast<double>(done) << " %";
  return out.str();
}

void ProgressReporter::Add(std::uint64_t n, std::uint64_t hits) {
  hits_ += hits;
  done_ += n;
  MaybeReport(false);
}

void ProgressReporter::MaybeReport(bool force) {
  if (mode_ == Mode::kSilent) return;
  std::unique_lock<std::mutex> lock(mutex_, std::try_to_lock);
  if (!lock.owns_lock() && !force) return;  // another thread is reporting; skip rather than wait
  if (!lock.owns_lock()) lock.lock();
  const auto now = std::chrono::steady_clock::now();
  const double interval = mode_ == Mode::kBar ? options_.bar_interval_s : options_.log_interval_s;
  if (!force && Seconds(now - last_report_) < interval) return;
  last_report_ = now;
  const std::uint64_t done = done_.load();
  const std::string line = FormatLine(label_, done, total_, Seconds(now - start_), options_.unit, options_.share_label, hits_.load());
  if (mode_ == Mode::kBar) {
    std::string bar;
    if (total_ > 0) {
      const int width = 30;
      const int filled = static_cast<int>(width * std::min(1.0, static_cast<double>(done) / static_cast<double>(total_)));
      bar = "[" + std::string(filled, '#') + std::string(width - filled, '.') + "] ";
    }
    std::fprintf(stderr, "\r\033[K%s%s", bar.c_str(), line.c_str());
    std::fflush(stderr);
  } else {
    LogMessage(LogLevel::kInfo, line);
  }
}

void ProgressReporter::Finish() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (finished_) return;
    finished_ = true;
  }
  MaybeReport(true);
  if (mode_ == Mode::kBar) {
    std::fputc('\n', stderr);
    std::fflush(stderr);
  }
}

}  // namespace geoloc
