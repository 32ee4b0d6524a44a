// Readers of ray and hit files (FORMATS.md §4) and the .csv field parser they share.
#include "client/ray_files.h"

#include <sys/stat.h>

#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"
#include "client/csv_fields.h"
#include "common/status_macros.h"

namespace mortar::client {
namespace {

constexpr const char* kRayFieldNames[] = {"ox", "oy", "oz", "dx", "dy", "dz", "tnear", "tfar"};
constexpr const char* kHitFieldNames[] = {"ray", "hit", "t",  "facet", "u",
                                          "v",   "nx",  "ny", "nz",    "material"};

// Owns a FILE*; closes it on destruction.
struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using UniqueFile = std::unique_ptr<std::FILE, FileCloser>;

absl::StatusOr<UniqueFile> OpenForReading(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  }
  std::setvbuf(f, nullptr, _IOFBF, 1 << 20);
  return UniqueFile(f);
}

struct BinaryHeader {
  uint32_t version = 0;
  uint64_t count = 0;
};

// Reads the 24-byte header of a .rays/.hits file and checks it against the file size; each
// version the file may have is given with its record size (`record_bytes[v - 1]`).
absl::StatusOr<BinaryHeader> ReadBinaryHeader(std::FILE* f, const std::string& path,
                                              const char* magic,
                                              std::span<const size_t> record_bytes,
                                              const char* what) {
  struct stat st;
  if (::fstat(::fileno(f), &st) != 0) {
    return absl::InternalError(absl::StrCat(path, ": cannot stat: ", std::strerror(errno)));
  }
  const uint64_t size = static_cast<uint64_t>(st.st_size);
  if (size < kBinaryHeaderBytes) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": truncated header: the file has ", size,
                                                   " bytes, the header needs ",
                                                   kBinaryHeaderBytes));
  }
  unsigned char header[kBinaryHeaderBytes];
  if (std::fread(header, 1, sizeof header, f) != sizeof header) {
    return absl::DataLossError(absl::StrCat(path, ": cannot read the header"));
  }
  if (std::memcmp(header, magic, 8) != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a ", what, " file: magic at byte offset 0 is '",
                     absl::CHexEscape(absl::string_view(reinterpret_cast<const char*>(header), 8)),
                     "', expected '", magic, "'"));
  }
  uint32_t version, reserved;
  uint64_t count;
  std::memcpy(&version, header + 8, 4);
  std::memcpy(&reserved, header + 12, 4);
  std::memcpy(&count, header + 16, 8);
  if (version == 0 || version > record_bytes.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": unsupported version ", version, " at byte offset 8 (expected ",
        record_bytes.size() == 1 ? "1" : absl::StrCat("1 to ", record_bytes.size()), ")"));
  }
  const uint64_t record = record_bytes[version - 1];
  if (reserved != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": reserved header field at byte offset 12 is ", reserved, ", must be 0"));
  }
  const uint64_t body = size - kBinaryHeaderBytes;
  if (count > body / record) {
    const uint64_t complete = body / record;
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": truncated: the header says ", count, " records (",
        kBinaryHeaderBytes + count * record, " bytes) but the file has ", size, " bytes; record ",
        complete, " at byte offset ", kBinaryHeaderBytes + complete * record, " is incomplete"));
  }
  if (body != count * record) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": size does not match count: the header says ", count, " records (",
        kBinaryHeaderBytes + count * record, " bytes) but the file has ", size, " bytes"));
  }
  return BinaryHeader{version, count};
}

class BinaryRayReader final : public RayReader {
 public:
  BinaryRayReader(std::string path, UniqueFile file, BinaryHeader header)
      : RayReader(std::move(path)),
        file_(std::move(file)),
        count_(header.count),
        record_(header.version == 2 ? kRayRecordBytesV2 : kRayRecordBytes) {
    f64_ = header.version == 2;
  }

  absl::Status ReadBlock(size_t max_rays, std::vector<Ray>& out) override {
    const size_t n = static_cast<size_t>(std::min<uint64_t>(max_rays, count_ - rays_read_));
    buffer_.resize(n * record_);
    if (n > 0 && std::fread(buffer_.data(), record_, n, file_.get()) != n) {
      out.clear();
      return absl::DataLossError(absl::StrCat(path_, ": read failed at ray ", rays_read_,
                                              " (byte offset ", Offset(rays_read_), ")"));
    }
    out.resize(n);  // every field of every ray is written below: no clear() and refill first
    for (size_t i = 0; i < n; ++i) {
      const unsigned char* rec = buffer_.data() + i * record_;
      Ray& r = out[i];
      std::memcpy(r.origin, rec, 24);
      if (f64_) {  // version 2: f64 dx, dy, dz, tnear, tfar
        std::memcpy(r.dir, rec + 24, 24);
        std::memcpy(&r.tnear, rec + 48, 8);
        std::memcpy(&r.tfar, rec + 56, 8);
        continue;
      }
      float d[3], tnear, tfar;
      std::memcpy(d, rec + 24, 12);
      std::memcpy(&tnear, rec + 36, 4);
      std::memcpy(&tfar, rec + 40, 4);
      for (int a = 0; a < 3; ++a) r.dir[a] = d[a];
      r.tnear = tnear;
      r.tfar = tfar;
      uint32_t reserved;
      std::memcpy(&reserved, rec + 44, 4);
      if (reserved != 0) {
        const uint64_t index = rays_read_ + i;
        out.clear();
        return absl::InvalidArgumentError(absl::StrCat(path_, ": ray ", index, " at byte offset ",
                                                       Offset(index), ": reserved field is ",
                                                       reserved, ", must be 0"));
      }
    }
    rays_read_ += n;
    return absl::OkStatus();
  }
  std::optional<uint64_t> count() const override { return count_; }

 private:
  uint64_t Offset(uint64_t index) const { return kBinaryHeaderBytes + index * record_; }
  UniqueFile file_;
  uint64_t count_;
  size_t record_;
  std::vector<unsigned char> buffer_;
};

// Yields the meaningful lines of a .csv file: comments stripped, blank lines skipped.
class CsvLines {
 public:
  CsvLines(std::string path, UniqueFile file) : path_(std::move(path)), file_(std::move(file)) {}
  ~CsvLines() { std::free(line_); }

  // Sets `line` to the next non-blank line; false at the end of the file.
  bool Next(absl::string_view& line) {
    for (;;) {
      ssize_t n = ::getline(&line_, &capacity_, file_.get());
      if (n < 0) return false;
      ++line_number_;
      absl::string_view text(line_, static_cast<size_t>(n));
      if (size_t hash = text.find('#'); hash != absl::string_view::npos)
        text = text.substr(0, hash);
      text = absl::StripAsciiWhitespace(text);
      if (!text.empty()) {
        line = text;
        return true;
      }
    }
  }
  bool failed() const { return std::ferror(file_.get()) != 0; }
  // "path:line: " for error messages about the current line.
  std::string Where() const { return absl::StrCat(path_, ":", line_number_, ": "); }

 private:
  std::string path_;
  UniqueFile file_;
  char* line_ = nullptr;  // owned by getline
  size_t capacity_ = 0;
  uint64_t line_number_ = 0;
};

class CsvRayReader final : public RayReader {
 public:
  CsvRayReader(std::string path, UniqueFile file)
      : RayReader(path), lines_(std::move(path), std::move(file)) {
    f64_ = true;
  }

  absl::Status ReadBlock(size_t max_rays, std::vector<Ray>& out) override {
    out.clear();
    absl::string_view line;
    while (out.size() < max_rays && lines_.Next(line)) {
      absl::StatusOr<Ray> ray = ParseRayText(line);
      if (!ray.ok()) {
        out.clear();
        return absl::InvalidArgumentError(
            absl::StrCat(lines_.Where(), "ray ", rays_read_, ": ", ray.status().message()));
      }
      out.push_back(*ray);
      ++rays_read_;
    }
    if (lines_.failed()) return absl::DataLossError(absl::StrCat(path_, ": read failed"));
    return absl::OkStatus();
  }
  std::optional<uint64_t> count() const override { return std::nullopt; }

 private:
  CsvLines lines_;
};

class BinaryHitReader final : public HitReader {
 public:
  BinaryHitReader(std::string path, UniqueFile file, uint64_t count)
      : HitReader(std::move(path)), file_(std::move(file)), count_(count) {}

  absl::Status ReadBlock(size_t max_hits, std::vector<Hit>& out) override {
    out.clear();
    const size_t n = static_cast<size_t>(std::min<uint64_t>(max_hits, count_ - hits_read_));
    buffer_.resize(n * kHitRecordBytes);
    if (n > 0 && std::fread(buffer_.data(), kHitRecordBytes, n, file_.get()) != n) {
      return absl::DataLossError(absl::StrCat(path_, ": read failed at hit ", hits_read_));
    }
    out.resize(n);
    for (size_t i = 0; i < n; ++i) {
      const unsigned char* rec = buffer_.data() + i * kHitRecordBytes;
      Hit& h = out[i];
      uint32_t flags;
      std::memcpy(&h.t, rec, 8);
      std::memcpy(&h.facet, rec + 8, 8);
      std::memcpy(&h.u, rec + 16, 4);
      std::memcpy(&h.v, rec + 20, 4);
      std::memcpy(h.normal, rec + 24, 12);
      std::memcpy(&flags, rec + 36, 4);
      if ((flags & ~1u) != 0) {
        const uint64_t index = hits_read_ + i;
        out.clear();
        return absl::InvalidArgumentError(absl::StrCat(path_, ": hit ", index, " at byte offset ",
                                                       kBinaryHeaderBytes + index * kHitRecordBytes,
                                                       ": unknown flag bits ", flags));
      }
      h.hit = (flags & 1u) != 0;
    }
    hits_read_ += n;
    return absl::OkStatus();
  }
  std::optional<uint64_t> count() const override { return count_; }

 private:
  UniqueFile file_;
  uint64_t count_;
  std::vector<unsigned char> buffer_;
};

// `material`: the line has the material column (kHitCsvHeaderWithMaterial).
absl::StatusOr<Hit> ParseHitFields(absl::string_view line, uint64_t expected_index, bool material) {
  std::vector<absl::string_view> fields = SplitCsvFields(line);
  const size_t expected = material ? 10 : 9;
  if (fields.size() != expected) {
    return absl::InvalidArgumentError(absl::StrCat(
        "expected ", expected, " comma-separated fields (",
        material ? kHitCsvHeaderWithMaterial : kHitCsvHeader, "), got ", fields.size()));
  }
  uint64_t index = 0, flag = 0;
  MORTAR_RETURN_IF_ERROR(ParseU64Field(fields[0], 1, kHitFieldNames[0], &index));
  if (index != expected_index) {
    return absl::InvalidArgumentError(
        absl::StrCat("ray index ", index, " out of order, expected ", expected_index));
  }
  MORTAR_RETURN_IF_ERROR(ParseU64Field(fields[1], 2, kHitFieldNames[1], &flag));
  if (flag > 1) return absl::InvalidArgumentError("field 2 (hit) must be 0 or 1");
  Hit hit;
  if (flag == 0) {
    if (material && fields[9] != "-1") {
      return absl::InvalidArgumentError("field 10 (material) of a miss must be -1");
    }
    return hit;
  }
  hit.hit = true;
  if (material) {
    uint64_t id = 0;
    MORTAR_RETURN_IF_ERROR(ParseU64Field(fields[9], 10, kHitFieldNames[9], &id));
    if (id > std::numeric_limits<uint16_t>::max()) {
      return absl::InvalidArgumentError(
          absl::StrCat("field 10 (material) is ", id, ", not a u16 material id"));
    }
    hit.material = static_cast<uint16_t>(id);
  }
  MORTAR_RETURN_IF_ERROR(ParseDoubleField(fields[2], 3, kHitFieldNames[2], false, &hit.t));
  MORTAR_RETURN_IF_ERROR(ParseU64Field(fields[3], 4, kHitFieldNames[3], &hit.facet));
  float* floats[] = {&hit.u, &hit.v, &hit.normal[0], &hit.normal[1], &hit.normal[2]};
  for (int i = 0; i < 5; ++i) {
    MORTAR_RETURN_IF_ERROR(
        ParseFloatField(fields[4 + i], 5 + i, kHitFieldNames[4 + i], false, floats[i]));
  }
  return hit;
}

class CsvHitReader final : public HitReader {
 public:
  CsvHitReader(std::string path, UniqueFile file)
      : HitReader(path), lines_(std::move(path), std::move(file)) {}

  absl::Status ReadBlock(size_t max_hits, std::vector<Hit>& out) override {
    out.clear();
    absl::string_view line;
    if (!header_seen_) {
      if (!lines_.Next(line)) return absl::OkStatus();
      material_ = line == kHitCsvHeaderWithMaterial;
      if (line != kHitCsvHeader && !material_) {
        return absl::InvalidArgumentError(absl::StrCat(lines_.Where(), "expected the header '",
                                                       kHitCsvHeader, "' (or '",
                                                       kHitCsvHeaderWithMaterial, "')"));
      }
      header_seen_ = true;
    }
    while (out.size() < max_hits && lines_.Next(line)) {
      absl::StatusOr<Hit> hit = ParseHitFields(line, hits_read_, material_);
      if (!hit.ok()) {
        out.clear();
        return absl::InvalidArgumentError(absl::StrCat(lines_.Where(), hit.status().message()));
      }
      out.push_back(*hit);
      ++hits_read_;
    }
    if (lines_.failed()) return absl::DataLossError(absl::StrCat(path_, ": read failed"));
    return absl::OkStatus();
  }
  std::optional<uint64_t> count() const override { return std::nullopt; }

 private:
  CsvLines lines_;
  bool header_seen_ = false;
  bool material_ = false;
};

}  // namespace

absl::StatusOr<FileFormat> FormatForPath(const std::string& path, const char* binary_extension,
                                         const char* what) {
  if (absl::EndsWith(path, ".csv")) return FileFormat::kCsv;
  if (absl::EndsWith(path, binary_extension)) return FileFormat::kBinary;
  return absl::InvalidArgumentError(absl::StrCat(
      path, ": unknown ", what, " file extension (expected .csv or ", binary_extension, ")"));
}

absl::StatusOr<Ray> ParseRayText(absl::string_view text) {
  std::vector<absl::string_view> fields = SplitCsvFields(text);
  if (fields.size() != 6 && fields.size() != 8) {
    return absl::InvalidArgumentError(absl::StrCat(
        "expected 6 or 8 comma-separated fields (ox,oy,oz,dx,dy,dz[,tnear,tfar]), got ",
        fields.size()));
  }
  Ray ray;
  for (int i = 0; i < 3; ++i) {
    MORTAR_RETURN_IF_ERROR(
        ParseDoubleField(fields[i], i + 1, kRayFieldNames[i], false, &ray.origin[i]));
    MORTAR_RETURN_IF_ERROR(
        ParseDoubleField(fields[3 + i], 4 + i, kRayFieldNames[3 + i], false, &ray.dir[i]));
  }
  if (fields.size() == 8) {
    MORTAR_RETURN_IF_ERROR(ParseDoubleField(fields[6], 7, kRayFieldNames[6], false, &ray.tnear));
    MORTAR_RETURN_IF_ERROR(ParseDoubleField(fields[7], 8, kRayFieldNames[7], true, &ray.tfar));
  }
  return ray;
}

absl::StatusOr<std::unique_ptr<RayReader>> RayReader::Open(const std::string& path) {
  MORTAR_ASSIGN_OR_RETURN(FileFormat format, FormatForPath(path, ".rays", "rays"));
  MORTAR_ASSIGN_OR_RETURN(UniqueFile file, OpenForReading(path));
  if (format == FileFormat::kCsv) return std::make_unique<CsvRayReader>(path, std::move(file));
  constexpr size_t kRecords[] = {kRayRecordBytes, kRayRecordBytesV2};
  MORTAR_ASSIGN_OR_RETURN(BinaryHeader header,
                          ReadBinaryHeader(file.get(), path, kRaysMagic, kRecords, "rays"));
  return std::make_unique<BinaryRayReader>(path, std::move(file), header);
}

absl::StatusOr<std::unique_ptr<HitReader>> HitReader::Open(const std::string& path) {
  MORTAR_ASSIGN_OR_RETURN(FileFormat format, FormatForPath(path, ".hits", "hits"));
  MORTAR_ASSIGN_OR_RETURN(UniqueFile file, OpenForReading(path));
  if (format == FileFormat::kCsv) return std::make_unique<CsvHitReader>(path, std::move(file));
  constexpr size_t kRecords[] = {kHitRecordBytes};
  MORTAR_ASSIGN_OR_RETURN(BinaryHeader header,
                          ReadBinaryHeader(file.get(), path, kHitsMagic, kRecords, "hits"));
  return std::make_unique<BinaryHitReader>(path, std::move(file), header.count);
}

absl::StatusOr<std::vector<Ray>> ReadAllRays(const std::string& path) {
  MORTAR_ASSIGN_OR_RETURN(std::unique_ptr<RayReader> reader, RayReader::Open(path));
  std::vector<Ray> all, block;
  for (;;) {
    MORTAR_RETURN_IF_ERROR(reader->ReadBlock(1 << 16, block));
    if (block.empty()) return all;
    all.insert(all.end(), block.begin(), block.end());
  }
}

absl::StatusOr<std::vector<Hit>> ReadAllHits(const std::string& path) {
  MORTAR_ASSIGN_OR_RETURN(std::unique_ptr<HitReader> reader, HitReader::Open(path));
  std::vector<Hit> all, block;
  for (;;) {
    MORTAR_RETURN_IF_ERROR(reader->ReadBlock(1 << 16, block));
    if (block.empty()) return all;
    all.insert(all.end(), block.begin(), block.end());
  }
}

}  // namespace mortar::client
