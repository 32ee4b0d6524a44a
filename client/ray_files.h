// Streaming readers and writers for the ray, hit and occlusion files of FORMATS.md §4. The
// format follows the file's extension: rays .csv/.rays, hits .csv/.hits, occlusion .csv/.bin.
// Readers hand out blocks of rays, so a 100M-ray file never sits in memory; writers append blocks
// to a temporary file beside the target and rename it on Commit(), so a failed run leaves nothing
// half-written. Errors name the file and the line (text) or byte offset and ray index (binary).
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/hit_fields.h"
#include "common/ray.h"

namespace mortar::client {

enum class FileFormat { kCsv, kBinary };

// Fixed-size binary layouts (little-endian, as every Mortar host).
inline constexpr size_t kBinaryHeaderBytes = 24;  // magic[8], u32 version, u32 reserved, u64 count
inline constexpr size_t kRayRecordBytes = 48;     // .rays version 1: f32 direction and window
inline constexpr size_t kRayRecordBytesV2 = 64;   // .rays version 2: f64 throughout
inline constexpr size_t kHitRecordBytes = 40;
inline constexpr char kRaysMagic[] = "MORTRAYS";
inline constexpr char kHitsMagic[] = "MORTHITS";
inline constexpr uint32_t kBinaryVersion = 1;
inline constexpr char kHitCsvHeader[] = "ray,hit,t,facet,u,v,nx,ny,nz";
// The same with the hit facet's material id last (-1 on a miss), for scenes with materials
// (`mortar-query intersect --materials`). The .hits format has no material field.
inline constexpr char kHitCsvHeaderWithMaterial[] = "ray,hit,t,facet,u,v,nx,ny,nz,material";
inline constexpr char kOcclusionCsvHeader[] = "ray,occluded";

// .csv -> kCsv, `binary_extension` -> kBinary, anything else INVALID_ARGUMENT naming the path
// and the extensions accepted for `what` ("rays", "hits", "occlusion").
absl::StatusOr<FileFormat> FormatForPath(const std::string& path, const char* binary_extension,
                                         const char* what);

// Reads rays from a .csv or .rays file, block by block.
class RayReader {
 public:
  static absl::StatusOr<std::unique_ptr<RayReader>> Open(const std::string& path);
  virtual ~RayReader() = default;

  // Replaces `out` with the next up to `max_rays` rays; `out` is empty at the end of the file.
  virtual absl::Status ReadBlock(size_t max_rays, std::vector<Ray>& out) = 0;
  // The number of rays in the file when the format says so up front (.rays), else nullopt.
  virtual std::optional<uint64_t> count() const = 0;

  const std::string& path() const { return path_; }
  uint64_t rays_read() const { return rays_read_; }
  // True when the file gives directions, tnear and tfar in f64 (.csv, .rays version 2): a client
  // sends them so (FORMATS.md §5.1), rather than rounding them to f32.
  bool f64() const { return f64_; }

 protected:
  explicit RayReader(std::string path) : path_(std::move(path)) {}
  std::string path_;
  uint64_t rays_read_ = 0;
  bool f64_ = false;
};

// Reads hits from a .csv or .hits file, block by block.
class HitReader {
 public:
  static absl::StatusOr<std::unique_ptr<HitReader>> Open(const std::string& path);
  virtual ~HitReader() = default;

  // Replaces `out` with the next up to `max_hits` hits; `out` is empty at the end of the file.
  virtual absl::Status ReadBlock(size_t max_hits, std::vector<Hit>& out) = 0;
  virtual std::optional<uint64_t> count() const = 0;

  const std::string& path() const { return path_; }
  uint64_t hits_read() const { return hits_read_; }

 protected:
  explicit HitReader(std::string path) : path_(std::move(path)) {}
  std::string path_;
  uint64_t hits_read_ = 0;
};

// A file written under a temporary name in the target's directory and renamed into place by
// Commit(). Destroying it uncommitted removes the temporary file.
class AtomicFile {
 public:
  static absl::StatusOr<std::unique_ptr<AtomicFile>> Create(const std::string& path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // Appends. Every kWritebackBytes appended, the kernel is asked to start writing them to disk
  // (sync_file_range, which does not wait), so that Commit's fsync, which must wait for every
  // byte, waits only for the last few instead of the whole file.
  absl::Status Write(const void* data, size_t bytes);
  // Overwrites bytes at `offset` (for a header whose count is known only at the end).
  absl::Status WriteAt(uint64_t offset, const void* data, size_t bytes);
  // Flushes, closes and renames the file to its final name.
  absl::Status Commit();

  const std::string& path() const { return path_; }

 private:
  AtomicFile(std::string path, std::string temp_path, std::FILE* file);
  absl::Status IoError(const char* what) const;
  absl::Status Put(const void* data, size_t bytes);

  static constexpr uint64_t kWritebackBytes = uint64_t{32} << 20;
  std::string path_;
  std::string temp_path_;
  std::FILE* file_;               // owned; null once committed
  uint64_t appended_ = 0;         // bytes appended by Write
  uint64_t writeback_start_ = 0;  // bytes before this offset have been handed to the kernel
};

// Common shape of the writers: Append blocks in order, then Commit once.
template <typename T>
class BlockWriter {
 public:
  virtual ~BlockWriter() = default;
  virtual absl::Status Append(std::span<const T> items) = 0;
  virtual absl::Status Commit() = 0;
  uint64_t written() const { return written_; }

 protected:
  uint64_t written_ = 0;
};

using RayWriter = BlockWriter<Ray>;
using HitWriter = BlockWriter<Hit>;
using OcclusionWriter = BlockWriter<uint8_t>;  // one 0/1 per ray

// Writers for rays (.csv, .rays), hits (.csv, .hits) and occlusion (.csv, .bin).
// A .rays file is written as `version` 1 (f32 direction and window: a ray not exact in f32 is
// refused, naming it) or 2 (f64 throughout); a .csv file holds f64 text, exact either way.
absl::StatusOr<std::unique_ptr<RayWriter>> CreateRayWriter(const std::string& path,
                                                           uint32_t version = 1);
// The columns of a hits CSV as a HitField mask (common/hit_fields.h): FORMATS.md §4's are every
// field but the material. `mortar-query intersect --fields` and `--materials` choose others: the
// header is then `ray,hit` and the chosen fields in HitBatch order (normals as nx,ny,nz, the
// material -1 on a miss), kHitCsvHeaderWithMaterial for every field.
inline constexpr uint32_t kStandardHitColumns = kAllHitFields & ~uint32_t{kHitMaterial};
std::string HitCsvHeader(uint32_t columns);

// Hits with `columns` (CSV); a .hits file holds the standard ones only, and other columns for it
// are refused, naming the reason.
absl::StatusOr<std::unique_ptr<HitWriter>> CreateHitWriter(const std::string& path,
                                                           uint32_t columns = kStandardHitColumns);
absl::StatusOr<std::unique_ptr<OcclusionWriter>> CreateOcclusionWriter(const std::string& path);

// Whole-file conveniences for small files and tests.
absl::StatusOr<std::vector<Ray>> ReadAllRays(const std::string& path);
absl::StatusOr<std::vector<Hit>> ReadAllHits(const std::string& path);
// Writes .rays version 1 when every ray is exact in f32, else version 2.
absl::Status WriteAllRays(const std::string& path, std::span<const Ray> rays);
absl::Status WriteAllHits(const std::string& path, std::span<const Hit> hits);
absl::Status WriteAllOcclusion(const std::string& path, std::span<const uint8_t> occluded);

// One ray from `ox,oy,oz,dx,dy,dz[,tnear,tfar]` (the .csv line syntax, without comments).
absl::StatusOr<Ray> ParseRayText(absl::string_view text);

// The .csv line of hit `index` (no newline): `i,1,t,facet,u,v,nx,ny,nz`, or
// `i,0,inf,-1,0,0,0,0,0` for a miss. Every number is in its shortest text that reads back as the
// same f64 (t) or f32 (u, v, n): the text round-trips exactly.
std::string FormatHitCsvLine(uint64_t index, const Hit& hit,
                             uint32_t columns = kStandardHitColumns);
// The same, appended to `line`.
void AppendHitCsvLine(std::string& line, uint64_t index, const Hit& hit,
                      uint32_t columns = kStandardHitColumns);
// The `columns` fields of such a line alone, each after a comma.
void AppendHitCsvFields(std::string& line, const Hit& hit, uint32_t columns);
// The header fields of `columns` after "ray,hit" (each after a comma).
std::string HitCsvFieldNames(uint32_t columns);

}  // namespace mortar::client
