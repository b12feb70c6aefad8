#pragma once
// SHA-256 (OpenSSL, private): content revisions of map packages, input hashes in provenance, image hashes.
#include <memory>
#include <string>

namespace geoloc {

class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(const void* data, size_t bytes);
  // The digest as 64 lowercase hex digits; finishes the hash (call once).
  std::string Hex();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// SHA-256 of a file's bytes; throws InputError if it cannot be read.
std::string FileSha256(const std::string& path);

}  // namespace geoloc
