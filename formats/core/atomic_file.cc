#include "formats/core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "formats/core/error.h"

namespace geoloc {
namespace {
std::atomic<int> g_counter{0};

void FsyncPath(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) return;  // best effort for directories on file systems that refuse it
  ::fsync(fd);
  ::close(fd);
}

std::string DirName(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}
}  // namespace

AtomicFileWriter::AtomicFileWriter(std::string path) : path_(std::move(path)) {
  temp_path_ = path_ + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(g_counter++);
  out_.open(temp_path_, std::ios::binary | std::ios::trunc);
  if (!out_) {
    throw InputError(path_, "output file", path_,
                     std::string("cannot create the temporary file ") + temp_path_ + ": " + std::strerror(errno));
  }
}

AtomicFileWriter::~AtomicFileWriter() {
  if (!committed_) {
    out_.close();
    std::remove(temp_path_.c_str());
  }
}

void AtomicFileWriter::Commit() {
  out_.flush();
  if (!out_) throw InputError(path_, "output file", temp_path_, "write failed (disk full?)");
  out_.close();
  FsyncPath(temp_path_, false);
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    std::remove(temp_path_.c_str());
    throw InputError(path_, "output file", path_, "cannot rename the temporary file onto it: " + reason);
  }
  committed_ = true;
  FsyncPath(DirName(path_), true);
}

void WriteFileAtomically(const std::string& path, const std::string& contents) {
  AtomicFileWriter w(path);
  w.stream() << contents;
  w.Commit();
}

}  // namespace geoloc
