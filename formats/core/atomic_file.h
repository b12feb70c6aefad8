#pragma once
// Atomic file output: write to a temporary file beside the target, fsync, then rename over the target, so that
// an interrupted run (Ctrl-C, kill -9, power loss) never leaves a half-written file nor destroys the previous one.
#include <fstream>
#include <string>

namespace geoloc {

class AtomicFileWriter {
 public:
  // Opens "<path>.tmp-<pid>-<n>" in the target's directory; throws InputError if that is not writable.
  explicit AtomicFileWriter(std::string path);
  // Removes the temporary file unless Commit() succeeded.
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  std::ostream& stream() { return out_; }
  // Flushes, fsyncs and renames the temporary file onto the target; throws InputError on failure.
  void Commit();
  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_path_; }

 private:
  std::string path_;
  std::string temp_path_;
  std::ofstream out_;
  bool committed_ = false;
};

// Atomically replaces `path` with `contents`.
void WriteFileAtomically(const std::string& path, const std::string& contents);

}  // namespace geoloc
