// Every malformed ray/hit file is rejected with a message that names the file and the line
// (text) or the byte offset and ray index (binary).
#include <gtest/gtest.h>

#include <cstring>

#include "client/ray_files.h"
#include "gmock/gmock.h"
#include "tests/common/test_support.h"

namespace mortar::client {
namespace {

using mortar::testing::TempDir;
using mortar::testing::WriteFileBytes;
using ::testing::HasSubstr;

std::string RaysHeader(uint64_t count, uint32_t version = 1, uint32_t reserved = 0,
                       const char* magic = "MORTRAYS") {
  std::string h(24, '\0');
  std::memcpy(h.data(), magic, 8);
  std::memcpy(h.data() + 8, &version, 4);
  std::memcpy(h.data() + 12, &reserved, 4);
  std::memcpy(h.data() + 16, &count, 8);
  return h;
}

std::string RayRecord(uint32_t reserved = 0) {
  std::string r(48, '\0');
  float dz = 1;
  std::memcpy(r.data() + 32, &dz, 4);
  std::memcpy(r.data() + 44, &reserved, 4);
  return r;
}

// The error reading `contents` as a file named `name`.
std::string ReadError(const std::string& name, const std::string& contents) {
  TempDir dir;
  WriteFileBytes(dir.File(name), contents);
  absl::StatusOr<std::vector<Ray>> rays = ReadAllRays(dir.File(name));
  EXPECT_FALSE(rays.ok()) << name;
  if (rays.ok()) return "";
  EXPECT_EQ(rays.status().code(), absl::StatusCode::kInvalidArgument) << rays.status();
  EXPECT_THAT(std::string(rays.status().message()), HasSubstr(dir.File(name)));
  return std::string(rays.status().message());
}

TEST(RayFileErrors, UnknownExtensionIsRejectedByEveryReaderAndWriter) {
  TempDir dir;
  WriteFileBytes(dir.File("r.txt"), "1,2,3,4,5,6\n");
  EXPECT_THAT(std::string(ReadAllRays(dir.File("r.txt")).status().message()),
              HasSubstr("unknown rays file extension (expected .csv or .rays)"));
  EXPECT_THAT(std::string(CreateHitWriter(dir.File("h.rays")).status().message()),
              HasSubstr("unknown hits file extension (expected .csv or .hits)"));
  EXPECT_THAT(std::string(CreateOcclusionWriter(dir.File("o.hits")).status().message()),
              HasSubstr("unknown occlusion file extension (expected .csv or .bin)"));
}

TEST(RayFileErrors, MissingFileIsNotFound) {
  absl::StatusOr<std::vector<Ray>> rays = ReadAllRays("/nonexistent/dir/r.rays");
  EXPECT_EQ(rays.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(rays.status().message()), HasSubstr("/nonexistent/dir/r.rays"));
}

TEST(RayFileErrors, CsvWrongFieldCountNamesLineAndRay) {
  std::string e = ReadError("r.csv", "# c\n1,2,3,4,5,6\n\n1,2,3,4,5\n");
  EXPECT_THAT(e, HasSubstr("r.csv:4: ray 1: expected 6 or 8 comma-separated fields"));
  EXPECT_THAT(e, HasSubstr("got 5"));
  EXPECT_THAT(ReadError("r.csv", "1,2,3,4,5,6,7\n"), HasSubstr("r.csv:1: ray 0: "));
  EXPECT_THAT(ReadError("r.csv", "1,2,3,4,5,6,7,8,9\n"), HasSubstr("got 9"));
  EXPECT_THAT(ReadError("r.csv", "1,2,3,4,5,\n"), HasSubstr("field 6 (dz): '' is not a number"));
}

TEST(RayFileErrors, CsvUnparsableFieldsNameTheField) {
  EXPECT_THAT(ReadError("r.csv", "1,2,3,4,x5,6\n"),
              HasSubstr("r.csv:1: ray 0: field 5 (dy): 'x5' is not a number"));
  EXPECT_THAT(ReadError("r.csv", "1,2,3,4,5,6z\n"), HasSubstr("field 6 (dz): '6z'"));
  EXPECT_THAT(ReadError("r.csv", "1 2,2,3,4,5,6\n"), HasSubstr("field 1 (ox): '1 2'"));
  EXPECT_THAT(ReadError("r.csv", "++1,2,3,4,5,6\n"), HasSubstr("field 1 (ox)"));
  // Text rays are f64 (FORMATS.md §4): 1e39 is a direction now, 1e309 is not.
  EXPECT_THAT(ReadError("r.csv", "1,2,3,4,5,1e309\n"),
              HasSubstr("field 6 (dz): '1e309' is out of range for f64"));
  EXPECT_THAT(ReadError("r.csv", "1,nan,3,4,5,6\n"), HasSubstr("field 2 (oy): 'nan' is NaN"));
  EXPECT_THAT(ReadError("r.csv", "inf,2,3,4,5,6\n"),
              HasSubstr("field 1 (ox): 'inf' must be finite"));
  EXPECT_THAT(ReadError("r.csv", "1,2,3,4,5,6,inf,inf\n"), HasSubstr("field 7 (tnear)"));
  EXPECT_THAT(ReadError("r.csv", "1,2,3,4,5,6,0,-inf\n"),
              HasSubstr("field 8 (tfar): '-inf' must not be -infinity"));
}

TEST(RayFileErrors, BinaryWrongMagicVersionReserved) {
  EXPECT_THAT(ReadError("r.rays", RaysHeader(0, 1, 0, "MORTHITS")),
              HasSubstr("not a rays file: magic at byte offset 0 is 'MORTHITS', expected "
                        "'MORTRAYS'"));
  EXPECT_THAT(ReadError("r.rays", RaysHeader(0, 3)),
              HasSubstr("unsupported version 3 at byte offset 8 (expected 1 to 2)"));
  EXPECT_THAT(ReadError("r.rays", RaysHeader(0, 0)),
              HasSubstr("unsupported version 0 at byte offset 8 (expected 1 to 2)"));
  EXPECT_THAT(ReadError("r.rays", RaysHeader(0, 1, 5)),
              HasSubstr("reserved header field at byte offset 12 is 5, must be 0"));
  EXPECT_THAT(ReadError("r.rays", RaysHeader(3) + RayRecord() + RayRecord() + RayRecord(9)),
              HasSubstr("ray 2 at byte offset 120: reserved field is 9, must be 0"));
}

TEST(RayFileErrors, BinaryTruncatedOrSizeMismatch) {
  EXPECT_THAT(ReadError("r.rays", std::string("MORTRAYS\1\0", 10)),
              HasSubstr("truncated header: the file has 10 bytes, the header needs 24"));
  EXPECT_THAT(ReadError("r.rays", RaysHeader(3) + RayRecord() + RayRecord().substr(0, 20)),
              HasSubstr("truncated: the header says 3 records (168 bytes) but the file has 92 "
                        "bytes; record 1 at byte offset 72 is incomplete"));
  EXPECT_THAT(ReadError("r.rays", RaysHeader(1) + RayRecord() + "xx"),
              HasSubstr("size does not match count: the header says 1 records (72 bytes) but "
                        "the file has 74 bytes"));
}

TEST(RayFileErrors, HitFilesAreChecked) {
  TempDir dir;
  WriteFileBytes(dir.File("h.csv"), "ray,t\n");
  EXPECT_THAT(std::string(ReadAllHits(dir.File("h.csv")).status().message()),
              HasSubstr("h.csv:1: expected the header 'ray,hit,t,facet,u,v,nx,ny,nz'"));
  WriteFileBytes(dir.File("h.csv"),
                 "ray,hit,t,facet,u,v,nx,ny,nz\n0,0,inf,-1,0,0,0,0,0\n"
                 "2,0,inf,-1,0,0,0,0,0\n");
  EXPECT_THAT(std::string(ReadAllHits(dir.File("h.csv")).status().message()),
              HasSubstr("h.csv:3: ray index 2 out of order, expected 1"));
  WriteFileBytes(dir.File("h.csv"), "ray,hit,t,facet,u,v,nx,ny,nz\n0,1,1,2,3,4,5,6\n");
  EXPECT_THAT(std::string(ReadAllHits(dir.File("h.csv")).status().message()),
              HasSubstr("h.csv:2: expected 9 comma-separated fields"));
  std::string header = RaysHeader(1, 1, 0, "MORTHITS");
  WriteFileBytes(dir.File("h.hits"), header + std::string(39, '\0'));
  EXPECT_THAT(std::string(ReadAllHits(dir.File("h.hits")).status().message()),
              HasSubstr("truncated: the header says 1 records (64 bytes) but the file has 63"));
  std::string rec(40, '\0');
  rec[36] = 6;
  WriteFileBytes(dir.File("h.hits"), header + rec);
  EXPECT_THAT(std::string(ReadAllHits(dir.File("h.hits")).status().message()),
              HasSubstr("hit 0 at byte offset 24: unknown flag bits 6"));
}

TEST(RayFileErrors, WriterInMissingDirectoryFails) {
  absl::StatusOr<std::unique_ptr<HitWriter>> w = CreateHitWriter("/nonexistent/dir/h.csv");
  EXPECT_FALSE(w.ok());
  EXPECT_THAT(std::string(w.status().message()), HasSubstr("/nonexistent/dir/h.csv"));
}

}  // namespace
}  // namespace mortar::client
