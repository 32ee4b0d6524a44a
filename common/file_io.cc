#include "common/file_io.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <random>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar {
namespace {

constexpr uint64_t kWriteBufferBytes = 8 << 20;
// One syscall moves at most this much: Linux caps read/write at 0x7ffff000 bytes anyway.
constexpr uint64_t kMaxIoBytes = 1 << 30;

std::string ErrnoText() { return std::strerror(errno); }

absl::Status WriteFully(int fd, const std::string& path, const uint8_t* p, uint64_t bytes,
                        uint64_t offset, bool positional) {
  while (bytes > 0) {
    size_t n = static_cast<size_t>(std::min(bytes, kMaxIoBytes));
    ssize_t w = positional ? ::pwrite(fd, p, n, static_cast<off_t>(offset)) : ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      return absl::InternalError(
          absl::StrCat(path, ": write at offset ", offset, " failed: ", ErrnoText()));
    }
    p += w;
    bytes -= static_cast<uint64_t>(w);
    offset += static_cast<uint64_t>(w);
  }
  return absl::OkStatus();
}

std::string TempNameBeside(const std::string& path) {
  std::random_device rd;
  return absl::StrCat(path, ".tmp-", getpid(), "-", rd() % 1000000);
}

}  // namespace

absl::StatusOr<ReadOnlyFile> ReadOnlyFile::Open(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", ErrnoText()));
  struct stat st;
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a regular file"));
  }
  return ReadOnlyFile(path, fd, static_cast<uint64_t>(st.st_size));
}

ReadOnlyFile::ReadOnlyFile(ReadOnlyFile&& other) noexcept
    : path_(std::move(other.path_)), fd_(other.fd_), size_(other.size_) {
  other.fd_ = -1;
}

ReadOnlyFile& ReadOnlyFile::operator=(ReadOnlyFile&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    path_ = std::move(other.path_);
    fd_ = other.fd_;
    size_ = other.size_;
    other.fd_ = -1;
  }
  return *this;
}

ReadOnlyFile::~ReadOnlyFile() {
  if (fd_ >= 0) ::close(fd_);
}

absl::Status ReadOnlyFile::ReadAt(uint64_t offset, void* dst, uint64_t bytes) const {
  if (offset > size_ || bytes > size_ - offset) {
    return absl::OutOfRangeError(absl::StrCat(path_, ": read of ", bytes, " bytes at offset ",
                                              offset, " runs past the end (", size_, " bytes)"));
  }
  auto* p = static_cast<uint8_t*>(dst);
  while (bytes > 0) {
    size_t n = static_cast<size_t>(std::min(bytes, kMaxIoBytes));
    ssize_t r = ::pread(fd_, p, n, static_cast<off_t>(offset));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      return absl::DataLossError(absl::StrCat(path_, ": read at offset ", offset, " failed: ",
                                              r == 0 ? "unexpected end of file" : ErrnoText()));
    }
    p += r;
    bytes -= static_cast<uint64_t>(r);
    offset += static_cast<uint64_t>(r);
  }
  return absl::OkStatus();
}

absl::StatusOr<AtomicFileWriter> AtomicFileWriter::Create(const std::string& path,
                                                          bool overwrite) {
  std::error_code ec;
  if (!overwrite && std::filesystem::exists(path, ec)) {
    return absl::AlreadyExistsError(
        absl::StrCat(path, ": output exists (pass --force to replace it)"));
  }
  std::string tmp = TempNameBeside(path);
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    return absl::PermissionDeniedError(
        absl::StrCat(path, ": cannot create output: ", ErrnoText()));
  }
  return AtomicFileWriter(path, tmp, fd, overwrite);
}

AtomicFileWriter::AtomicFileWriter(AtomicFileWriter&& other) noexcept
    : path_(std::move(other.path_)),
      tmp_path_(std::move(other.tmp_path_)),
      fd_(other.fd_),
      overwrite_(other.overwrite_),
      written_(other.written_),
      buffer_(std::move(other.buffer_)) {
  other.fd_ = -1;
  other.tmp_path_.clear();
}

AtomicFileWriter::~AtomicFileWriter() {
  if (fd_ >= 0) ::close(fd_);
  if (!tmp_path_.empty()) ::unlink(tmp_path_.c_str());
}

absl::Status AtomicFileWriter::Flush() {
  if (buffer_.empty()) return absl::OkStatus();
  absl::Status st = WriteFully(fd_, tmp_path_, buffer_.data(), buffer_.size(), written_, false);
  written_ += buffer_.size();
  buffer_.clear();
  return st;
}

absl::Status AtomicFileWriter::Write(const void* data, uint64_t bytes) {
  if (fd_ < 0) return absl::FailedPreconditionError(absl::StrCat(path_, ": already committed"));
  const auto* p = static_cast<const uint8_t*>(data);
  if (buffer_.size() + bytes > kWriteBufferBytes) {
    if (absl::Status st = Flush(); !st.ok()) return st;
    if (bytes >= kWriteBufferBytes) {
      absl::Status st = WriteFully(fd_, tmp_path_, p, bytes, written_, false);
      written_ += bytes;
      return st;
    }
  }
  if (buffer_.capacity() < kWriteBufferBytes) buffer_.reserve(kWriteBufferBytes);
  buffer_.insert(buffer_.end(), p, p + bytes);
  return absl::OkStatus();
}

absl::Status AtomicFileWriter::WriteAt(uint64_t offset, const void* data, uint64_t bytes) {
  if (fd_ < 0) return absl::FailedPreconditionError(absl::StrCat(path_, ": already committed"));
  if (absl::Status st = Flush(); !st.ok()) return st;
  return WriteFully(fd_, tmp_path_, static_cast<const uint8_t*>(data), bytes, offset, true);
}

absl::Status AtomicFileWriter::Commit() {
  if (fd_ < 0) return absl::FailedPreconditionError(absl::StrCat(path_, ": already committed"));
  if (absl::Status st = Flush(); !st.ok()) return st;
  if (::fsync(fd_) != 0 || ::close(fd_) != 0) {
    fd_ = -1;
    return absl::InternalError(absl::StrCat(path_, ": cannot flush output: ", ErrnoText()));
  }
  fd_ = -1;
  std::error_code ec;
  if (!overwrite_ && std::filesystem::exists(path_, ec)) {
    return absl::AlreadyExistsError(absl::StrCat(path_, ": appeared while it was being written"));
  }
  if (::rename(tmp_path_.c_str(), path_.c_str()) != 0) {
    return absl::InternalError(absl::StrCat(path_, ": cannot rename into place: ", ErrnoText()));
  }
  tmp_path_.clear();
  return absl::OkStatus();
}

absl::Status WriteNewFile(const std::string& path, const std::vector<ConstBytes>& parts) {
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return absl::InternalError(absl::StrCat(path, ": cannot create: ", ErrnoText()));
  uint64_t offset = 0;
  for (const ConstBytes& part : parts) {
    absl::Status st =
        WriteFully(fd, path, static_cast<const uint8_t*>(part.data), part.bytes, offset, false);
    if (!st.ok()) {
      ::close(fd);
      return st;
    }
    offset += part.bytes;
  }
  if (::close(fd) != 0) {
    return absl::InternalError(absl::StrCat(path, ": cannot close: ", ErrnoText()));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> ReadWholeFile(const std::string& path) {
  MORTAR_ASSIGN_OR_RETURN(ReadOnlyFile file, ReadOnlyFile::Open(path));
  std::string text(file.size(), '\0');
  MORTAR_RETURN_IF_ERROR(file.ReadAt(0, text.data(), text.size()));
  return text;
}

absl::StatusOr<std::string> ReadPemFile(const std::string& path, const std::string& what) {
  absl::StatusOr<std::string> text = ReadWholeFile(path);
  if (!text.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat(what, " ", path, ": ", text.status().message()));
  }
  if (text->find("-----BEGIN ") == std::string::npos) {
    return absl::FailedPreconditionError(
        absl::StrCat(what, " ", path, ": not a PEM file (no '-----BEGIN ' line)"));
  }
  return text;
}

}  // namespace mortar
