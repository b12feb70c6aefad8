#pragma once
// Progress of a long step: a bar with rate and ETA on stderr when stderr is a terminal, otherwise a log line at
// most every `log_interval_s` seconds (and at the end). Thread-safe: workers call Add() concurrently.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace geoloc {

class ProgressReporter {
 public:
  enum class Mode { kAuto, kBar, kLog, kSilent };
  struct Options {
    Mode mode = Mode::kAuto;      // kAuto: a bar if stderr is a TTY, log lines otherwise.
    double log_interval_s = 10.;  // Seconds between log lines in kLog mode.
    double bar_interval_s = 0.1;  // Seconds between redraws of the bar.
    std::string unit = "items";   // What is counted, for the rate ("points", "images").
    std::string share_label;      // When set (e.g. "localized"): the running share of hits, "localized 93.3 %".
  };

  // `total` = 0 means unknown: the bar then shows the count and rate without ETA.
  ProgressReporter(std::string label, std::uint64_t total, Options options);
  ProgressReporter(std::string label, std::uint64_t total) : ProgressReporter(std::move(label), total, Options()) {}
  ~ProgressReporter();
  ProgressReporter(const ProgressReporter&) = delete;
  ProgressReporter& operator=(const ProgressReporter&) = delete;

  // `hits` of the `n` items count towards the running share (Options::share_label).
  void Add(std::uint64_t n = 1, std::uint64_t hits = 0);
  // Prints the final line (idempotent; the destructor calls it).
  void Finish();
  std::uint64_t done() const { return done_.load(); }
  Mode mode() const { return mode_; }

  // The text of one status line, for tests: "label  42/100 (42.0 %)  12.3 items/s  ETA 4 s".
  static std::string FormatLine(const std::string& label, std::uint64_t done, std::uint64_t total,
                                double elapsed_s, const std::string& unit, const std::string& share_label = "",
                                std::uint64_t hits = 0);

 private:
  void MaybeReport(bool force);

  std::string label_;
  std::uint64_t total_;
  Options options_;
  Mode mode_;
  std::atomic<std::uint64_t> done_{0};
  std::atomic<std::uint64_t> hits_{0};
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_report_;
  std::mutex mutex_;
  bool finished_ = false;
};

}  // namespace geoloc
