// Private plumbing shared by the OBJ, PLY and STL readers: a block-buffered file reader that
// yields lines or raw bytes, whitespace tokens, strict number parsing and error formatting.
#pragma once

#include <cstdint>
#include <cstring>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/file_io.h"
#include "mesh/mesh_writer.h"

namespace mortar::mesh::convert_internal {

// Reads a file front to back through one growing buffer, so that text and binary parsers see
// large contiguous spans without a syscall per token. The buffer never grows past what the file
// still holds, so no header count can make it allocate more than the file's size.
class BlockReader {
 public:
  static absl::StatusOr<BlockReader> Open(const std::string& path);

  const std::string& path() const { return file_.path(); }
  uint64_t size() const { return file_.size(); }
  // File offset of the next unread byte.
  uint64_t offset() const { return buf_offset_ + pos_; }
  uint64_t remaining() const { return size() - offset(); }
  // Line number of the line NextLine returned last (1-based).
  uint64_t line_number() const { return line_; }
  // The first read error, if any; parsers check it when Fill or NextLine reports the end.
  const absl::Status& io_status() const { return io_status_; }

  // Makes at least `n` unread bytes available at data(); false if the file ends first.
  bool Fill(uint64_t n) { return end_ - pos_ >= n || Refill(n); }
  const char* data() const { return buf_.data() + pos_; }
  // Marks `n` bytes (at most those Fill made available) as read.
  void Consume(uint64_t n) { pos_ += n; }
  // Skips `n` bytes that may lie beyond the buffer; false if the file ends first.
  bool Skip(uint64_t n);

  // The next line without its "\n" or "\r\n"; false at the end of the file or on a read error.
  // The view lives until the next call on this reader.
  bool NextLine(absl::string_view* line);

 private:
  explicit BlockReader(ReadOnlyFile file) : file_(std::move(file)) {}
  bool Refill(uint64_t n);

  ReadOnlyFile file_;
  std::vector<char> buf_;
  uint64_t buf_offset_ = 0;  // file offset of buf_[0]
  uint64_t pos_ = 0;         // next unread byte in buf_
  uint64_t end_ = 0;         // end of the valid bytes in buf_
  uint64_t line_ = 0;
  absl::Status io_status_;
};

inline bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

// Removes and returns the first blank-separated token of `*rest` ("" when none is left).
inline absl::string_view NextToken(absl::string_view* rest) {
  const char* p = rest->data();
  const char* end = p + rest->size();
  while (p < end && IsBlank(*p)) ++p;
  const char* start = p;
  while (p < end && !IsBlank(*p)) ++p;
  *rest = absl::string_view(p, static_cast<size_t>(end - p));
  return absl::string_view(start, static_cast<size_t>(p - start));
}

absl::string_view StripBlanks(absl::string_view s);
bool EqualsIgnoreCase(absl::string_view a, absl::string_view b);

// Whole-token parses: a leading '+' is allowed, trailing garbage is not. ParseDouble accepts
// "inf" and "nan" (the callers report non-finite values with the vertex they belong to) and
// returns +-inf or 0 for values outside the range of a double.
bool ParseDouble(absl::string_view token, double* out);
bool ParseInt(absl::string_view token, int64_t* out);
bool ParseUint(absl::string_view token, uint64_t* out);

// A token quoted for an error message, shortened and with unprintable bytes escaped.
std::string Quoted(absl::string_view token);

// The encoding a text file's first bytes show when it is neither UTF-8 nor ASCII, for the error
// that says so: "UTF-16 BE (byte-order mark FE FF)", "UTF-16 LE without a byte-order mark", ...;
// empty when the bytes could be UTF-8 text.
std::string ForeignTextEncoding(absl::string_view head);
// "<path>: the file is <encoding>; <format> is read as UTF-8 (or ASCII): convert it first, e.g.
// iconv -f UTF-16 -t UTF-8".
absl::Status EncodingError(const std::string& path, absl::string_view format,
                           absl::string_view encoding);

// "path:line: message", the form every text-format error takes.
absl::Status LineError(const std::string& path, uint64_t line, absl::string_view message);

// The triangles (p0 p1 p2), (p0 p2 p3), ... of a convex polygon, appended to `facets`.
inline void AppendFan(const std::vector<uint64_t>& poly, std::vector<uint64_t>* facets) {
  for (size_t i = 2; i < poly.size(); ++i) {
    facets->push_back(poly[0]);
    facets->push_back(poly[i - 1]);
    facets->push_back(poly[i]);
  }
}

// Reserves room for `n` more elements if the allocator agrees; a refusal only means the vector
// grows as it fills, so a generous guess never turns into an error.
template <typename T>
void TryReserve(std::vector<T>* v, uint64_t n) {
  try {
    v->reserve(v->size() + n);
  } catch (const std::exception&) {
  }
}

// Runs a reader and turns allocation failures into a status, so that no input can make a reader
// throw: vectors grow with the input, and an absurd but well-formed file must not abort.
template <typename Fn>
absl::StatusOr<MeshData> RunGuarded(const std::string& path, Fn&& fn) {
  try {
    return fn();
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(absl::StrCat(path, ": out of memory while reading"));
  } catch (const std::length_error&) {
    return absl::ResourceExhaustedError(absl::StrCat(path, ": mesh too large to hold in memory"));
  }
}

}  // namespace mortar::mesh::convert_internal
