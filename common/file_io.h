// Positional reads and all-or-nothing writes: the only file I/O the libraries use.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace mortar {

// A file opened read-only; reads are positional (pread), so one object serves many threads.
class ReadOnlyFile {
 public:
  static absl::StatusOr<ReadOnlyFile> Open(const std::string& path);
  ReadOnlyFile(ReadOnlyFile&& other) noexcept;
  ReadOnlyFile& operator=(ReadOnlyFile&& other) noexcept;
  ReadOnlyFile(const ReadOnlyFile&) = delete;
  ReadOnlyFile& operator=(const ReadOnlyFile&) = delete;
  ~ReadOnlyFile();

  uint64_t size() const { return size_; }
  const std::string& path() const { return path_; }

  // Reads exactly `bytes` bytes at `offset`; an error names the path and offset.
  absl::Status ReadAt(uint64_t offset, void* dst, uint64_t bytes) const;

 private:
  ReadOnlyFile(std::string path, int fd, uint64_t size)
      : path_(std::move(path)), fd_(fd), size_(size) {}
  std::string path_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

// The whole of a (small) file, e.g. a manifest.
absl::StatusOr<std::string> ReadWholeFile(const std::string& path);

// A PEM file (a certificate, a key, a CA) for TLS: FailedPrecondition naming `what` and the path
// when it cannot be read or holds no "-----BEGIN " line.
absl::StatusOr<std::string> ReadPemFile(const std::string& path, const std::string& what);

// Writes a file under a temporary name beside `path` and renames it into place on Commit(), so
// readers never see a half-written file. Destroying it uncommitted removes the temporary.
class AtomicFileWriter {
 public:
  // Fails if `path` exists and `overwrite` is false, or if its folder can't be written.
  static absl::StatusOr<AtomicFileWriter> Create(const std::string& path, bool overwrite);
  AtomicFileWriter(AtomicFileWriter&& other) noexcept;
  AtomicFileWriter& operator=(AtomicFileWriter&& other) = delete;
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  ~AtomicFileWriter();

  // Buffered append.
  absl::Status Write(const void* data, uint64_t bytes);
  // Positional write into the part already written or flushed (for headers patched at the end).
  absl::Status WriteAt(uint64_t offset, const void* data, uint64_t bytes);
  uint64_t bytes_written() const { return written_ + buffer_.size(); }
  // Flushes, fsyncs, closes and renames into place.
  absl::Status Commit();

 private:
  AtomicFileWriter(std::string path, std::string tmp, int fd, bool overwrite)
      : path_(std::move(path)), tmp_path_(std::move(tmp)), fd_(fd), overwrite_(overwrite) {}
  absl::Status Flush();
  std::string path_;
  std::string tmp_path_;
  int fd_ = -1;
  bool overwrite_ = false;
  uint64_t written_ = 0;
  std::vector<uint8_t> buffer_;
};

// Writes the concatenation of `parts` to a new file at `path` (which must not exist), checking every
// call; for files made inside a temporary directory that is itself renamed into place.
struct ConstBytes {
  const void* data;
  uint64_t bytes;
};
absl::Status WriteNewFile(const std::string& path, const std::vector<ConstBytes>& parts);

}  // namespace mortar
