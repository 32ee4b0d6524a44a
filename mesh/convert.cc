// ReadForeignMesh's dispatch by extension, and the shared plumbing of the three readers
// (convert_io.h): the block reader, whole-token number parsing and error formatting.
#include "mesh/convert.h"

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <cstring>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "mesh/convert_io.h"

namespace mortar::mesh {
namespace convert_internal {
namespace {

// Big enough that syscalls vanish from the profile, small enough to stay in L2/L3 for a pass.
constexpr uint64_t kBlockBytes = uint64_t{4} << 20;
constexpr size_t kMaxQuotedChars = 40;

// Skips a leading '+' that std::from_chars does not accept; rejects "+-1" and "++1".
bool StripPlus(const char** p, const char* end) {
  if (*p < end && **p == '+') {
    ++*p;
    if (*p < end && (**p == '+' || **p == '-')) return false;
  }
  return *p < end;
}

}  // namespace

absl::StatusOr<BlockReader> BlockReader::Open(const std::string& path) {
  absl::StatusOr<ReadOnlyFile> file = ReadOnlyFile::Open(path);
  if (!file.ok()) return file.status();
  return BlockReader(std::move(file).value());
}

bool BlockReader::Refill(uint64_t n) {
  if (!io_status_.ok() || n > remaining()) return false;
  if (pos_ > 0) {
    std::memmove(buf_.data(), buf_.data() + pos_, end_ - pos_);
    buf_offset_ += pos_;
    end_ -= pos_;
    pos_ = 0;
  }
  const uint64_t file_left = size() - (buf_offset_ + end_);
  // Never hold more than the file has left, whatever `n` or the block size say.
  const uint64_t cap_limit = end_ + file_left;
  uint64_t want = std::min(std::max(n, kBlockBytes), cap_limit);
  if (buf_.size() < want) {
    want = std::min(std::max<uint64_t>(want, 2 * buf_.size()), cap_limit);
    buf_.resize(want);
  }
  const uint64_t to_read = std::min<uint64_t>(buf_.size() - end_, file_left);
  if (to_read > 0) {
    absl::Status st = file_.ReadAt(buf_offset_ + end_, buf_.data() + end_, to_read);
    if (!st.ok()) {
      io_status_ = st;
      return false;
    }
    end_ += to_read;
  }
  return end_ - pos_ >= n;
}

bool BlockReader::Skip(uint64_t n) {
  if (end_ - pos_ >= n) {
    pos_ += n;
    return true;
  }
  if (n > remaining()) return false;
  buf_offset_ = offset() + n;
  pos_ = end_ = 0;
  return true;
}

bool BlockReader::NextLine(absl::string_view* line) {
  uint64_t scanned = 0;  // bytes after pos_ already known to hold no '\n'
  for (;;) {
    const char* start = buf_.data() + pos_;
    const uint64_t avail = end_ - pos_;
    const void* nl =
        avail > scanned ? std::memchr(start + scanned, '\n', avail - scanned) : nullptr;
    uint64_t len = 0;
    if (nl != nullptr) {
      len = static_cast<uint64_t>(static_cast<const char*>(nl) - start);
      pos_ += len + 1;
    } else if (buf_offset_ + end_ == size()) {
      if (avail == 0) return false;  // the file ended with its last '\n'
      len = avail;
      pos_ = end_;
    } else {
      scanned = avail;
      if (!Refill(avail + 1)) return false;
      continue;
    }
    ++line_;
    if (len > 0 && start[len - 1] == '\r') --len;
    *line = absl::string_view(start, len);
    return true;
  }
}

absl::string_view StripBlanks(absl::string_view s) {
  while (!s.empty() && IsBlank(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsBlank(s.back())) s.remove_suffix(1);
  return s;
}

bool EqualsIgnoreCase(absl::string_view a, absl::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    char x = a[i] >= 'A' && a[i] <= 'Z' ? static_cast<char>(a[i] - 'A' + 'a') : a[i];
    char y = b[i] >= 'A' && b[i] <= 'Z' ? static_cast<char>(b[i] - 'A' + 'a') : b[i];
    if (x != y) return false;
  }
  return true;
}

bool ParseDouble(absl::string_view token, double* out) {
  const char* p = token.data();
  const char* end = p + token.size();
  if (!StripPlus(&p, end)) return false;
  std::from_chars_result r = std::from_chars(p, end, *out);
  if (r.ptr != end) return false;
  if (r.ec == std::errc::result_out_of_range) {
    // from_chars leaves *out alone here; strtod yields the +-HUGE_VAL or the underflowed value.
    std::string copy(p, end);
    *out = std::strtod(copy.c_str(), nullptr);
    return true;
  }
  return r.ec == std::errc();
}

bool ParseInt(absl::string_view token, int64_t* out) {
  const char* p = token.data();
  const char* end = p + token.size();
  if (!StripPlus(&p, end)) return false;
  std::from_chars_result r = std::from_chars(p, end, *out);
  return r.ptr == end && r.ec == std::errc();
}

bool ParseUint(absl::string_view token, uint64_t* out) {
  const char* p = token.data();
  const char* end = p + token.size();
  if (!StripPlus(&p, end)) return false;
  std::from_chars_result r = std::from_chars(p, end, *out);
  return r.ptr == end && r.ec == std::errc();
}

std::string Quoted(absl::string_view token) {
  std::string out = "'";
  for (size_t i = 0; i < token.size() && i < kMaxQuotedChars; ++i) {
    unsigned char c = static_cast<unsigned char>(token[i]);
    if (c >= 0x20 && c < 0x7f && c != '\'') {
      out.push_back(static_cast<char>(c));
    } else {
      const char* hex = "0123456789abcdef";
      out += "\\x";
      out.push_back(hex[c >> 4]);
      out.push_back(hex[c & 15]);
    }
  }
  if (token.size() > kMaxQuotedChars) out += "...";
  out.push_back('\'');
  return out;
}

std::string ForeignTextEncoding(absl::string_view head) {
  const auto starts = [&](absl::string_view prefix) {
    return head.substr(0, prefix.size()) == prefix;
  };
  if (starts(absl::string_view("\xFF\xFE\x00\x00", 4))) {
    return "UTF-32 LE (byte-order mark FF FE 00 00)";
  }
  if (starts(absl::string_view("\x00\x00\xFE\xFF", 4))) {
    return "UTF-32 BE (byte-order mark 00 00 FE FF)";
  }
  if (starts("\xFE\xFF")) return "UTF-16 BE (byte-order mark FE FF)";
  if (starts("\xFF\xFE")) return "UTF-16 LE (byte-order mark FF FE)";
  // Without a mark, ASCII text in UTF-16 puts a zero byte beside every character.
  if (head.size() >= 4 && head[0] == 0 && head[2] == 0 && head[1] != 0 && head[3] != 0) {
    return "UTF-16 BE without a byte-order mark";
  }
  if (head.size() >= 4 && head[1] == 0 && head[3] == 0 && head[0] != 0 && head[2] != 0) {
    return "UTF-16 LE without a byte-order mark";
  }
  return "";
}

absl::Status EncodingError(const std::string& path, absl::string_view format,
                           absl::string_view encoding) {
  const bool utf16 = encoding.substr(0, 6) == "UTF-16";
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": the file is ", encoding, "; ", format,
                   " is read as UTF-8 (or ASCII): convert it first, e.g. iconv -f ",
                   utf16 ? "UTF-16" : "UTF-32", " -t UTF-8 IN > OUT"));
}

absl::Status LineError(const std::string& path, uint64_t line, absl::string_view message) {
  return absl::InvalidArgumentError(absl::StrCat(path, ":", line, ": ", message));
}

}  // namespace convert_internal

absl::StatusOr<MeshData> ReadForeignMesh(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": no file extension; expected .obj, .ply or .stl to pick the mesh format"));
  }
  const std::string extension = absl::AsciiStrToLower(path.substr(dot));
  if (extension == ".obj") return ReadObj(path);
  if (extension == ".ply") return ReadPly(path);
  if (extension == ".stl") return ReadStl(path);
  return absl::InvalidArgumentError(absl::StrCat(path, ": unknown mesh format '", path.substr(dot),
                                                 "'; expected .obj, .ply or .stl (any case)"));
}

}  // namespace mortar::mesh
