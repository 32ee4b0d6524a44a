// Round trips of every ray, hit and occlusion file format, streaming in blocks, the .csv syntax
// edge cases, and the atomic (temp file + rename) writers.
#include "client/ray_files.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>

#include "tests/common/test_support.h"

namespace mortar::client {
namespace {

using mortar::testing::ListDir;
using mortar::testing::ReadFileBytes;
using mortar::testing::TempDir;
using mortar::testing::WriteFileBytes;

std::vector<Ray> SampleRays() {
  std::vector<Ray> rays;
  for (int i = 0; i < 1000; ++i) {
    Ray r;
    // UTM-sized origins whose last bits matter: an f32 or %.9g would lose them.
    r.origin[0] = 512345.123456789 + i * 1e-7;
    r.origin[1] = 4123456.987654321 - i / 3.0;
    r.origin[2] = -12.0 / (i + 1);
    r.dir[0] = 1.0f / (i + 3);
    r.dir[1] = -0.3f;
    r.dir[2] = std::nextafter(1.0f, 2.0f);
    if (i % 3 == 1) {
      r.tnear = 0.125f * i;
      r.tfar = 1e6f / (i + 1);
    }
    rays.push_back(r);
  }
  return rays;
}

void ExpectSameRays(const std::vector<Ray>& a, const std::vector<Ray>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      ASSERT_EQ(a[i].origin[k], b[i].origin[k]) << "ray " << i;
      ASSERT_EQ(a[i].dir[k], b[i].dir[k]) << "ray " << i;
    }
    ASSERT_EQ(a[i].tnear, b[i].tnear) << "ray " << i;
    ASSERT_EQ(a[i].tfar, b[i].tfar) << "ray " << i;
  }
}

std::vector<Hit> SampleHits() {
  std::vector<Hit> hits(500);
  for (size_t i = 0; i < hits.size(); ++i) {
    if (i % 4 == 0) continue;  // miss
    Hit& h = hits[i];
    h.hit = true;
    h.t = 1234.5678901234567 + i / 7.0;
    h.facet = (uint64_t{1} << 40) + i;
    h.u = 1.0f / 3;
    h.v = 0.1f * static_cast<float>(i % 10);
    h.normal[0] = 0.6f;
    h.normal[1] = -0.8f;
    h.normal[2] = 1e-7f * static_cast<float>(i);
  }
  return hits;
}

void ExpectSameHits(const std::vector<Hit>& a, const std::vector<Hit>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].hit, b[i].hit) << "hit " << i;
    ASSERT_EQ(a[i].t, b[i].t) << "hit " << i;
    ASSERT_EQ(a[i].facet, b[i].facet) << "hit " << i;
    ASSERT_EQ(a[i].u, b[i].u) << "hit " << i;
    ASSERT_EQ(a[i].v, b[i].v) << "hit " << i;
    for (int k = 0; k < 3; ++k) ASSERT_EQ(a[i].normal[k], b[i].normal[k]) << "hit " << i;
  }
}

TEST(RayFiles, CsvAndBinaryRaysRoundTripExactly) {
  TempDir dir;
  const std::vector<Ray> rays = SampleRays();
  for (const char* name : {"r.csv", "r.rays"}) {
    ASSERT_TRUE(WriteAllRays(dir.File(name), rays).ok()) << name;
    absl::StatusOr<std::vector<Ray>> back = ReadAllRays(dir.File(name));
    ASSERT_TRUE(back.ok()) << back.status();
    ExpectSameRays(rays, *back);
  }
  EXPECT_EQ(ReadFileBytes(dir.File("r.rays")).size(), kBinaryHeaderBytes + 48 * rays.size());
}

// f64 rays (FORMATS.md §4 version 2): every bit of the direction and window survives, in .rays
// version 2 and in text; version 1 refuses them rather than rounding.
TEST(RayFiles, F64RaysRoundTripExactlyInVersion2AndText) {
  TempDir dir;
  std::vector<Ray> rays = SampleRays();
  for (size_t i = 0; i < rays.size(); ++i) {
    rays[i].dir[0] = 1.0 / (static_cast<double>(i) + 3);
    rays[i].dir[1] = -0.3;
    if (i % 3 == 1) rays[i].tfar = 1e6 / (static_cast<double>(i) + 1);
  }
  for (const char* name : {"r.csv", "r.rays"}) {
    ASSERT_TRUE(WriteAllRays(dir.File(name), rays).ok()) << name;
    absl::StatusOr<std::unique_ptr<RayReader>> reader = RayReader::Open(dir.File(name));
    ASSERT_TRUE(reader.ok()) << reader.status();
    EXPECT_TRUE((*reader)->f64()) << name;
    absl::StatusOr<std::vector<Ray>> back = ReadAllRays(dir.File(name));
    ASSERT_TRUE(back.ok()) << back.status();
    ExpectSameRays(rays, *back);
  }
  const std::string bytes = ReadFileBytes(dir.File("r.rays"));
  EXPECT_EQ(bytes.size(), kBinaryHeaderBytes + 64 * rays.size());
  uint32_t version = 0;
  double dy = 0, tfar = 0;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&dy, bytes.data() + 24 + 64 + 32, 8);    // ray 1: f64 dy at record offset 32
  std::memcpy(&tfar, bytes.data() + 24 + 64 + 56, 8);  // and tfar at 56
  EXPECT_EQ(version, 2u);
  EXPECT_EQ(dy, -0.3);
  EXPECT_EQ(tfar, 1e6 / 2);
  // Version 1 holds f32: a ray it would round is refused, by index, and nothing is left behind.
  absl::StatusOr<std::unique_ptr<RayWriter>> v1 = CreateRayWriter(dir.File("v1.rays"), 1);
  ASSERT_TRUE(v1.ok()) << v1.status();
  const absl::Status refused = (*v1)->Append(rays);
  EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("ray 0 has a direction or window that is not exactly an f32"),
            std::string::npos)
      << refused;
  v1->reset();
  EXPECT_FALSE(std::filesystem::exists(dir.File("v1.rays")));
  // f32 rays stay version 1 (48 bytes a ray); the reader says they are not f64.
  ASSERT_TRUE(WriteAllRays(dir.File("f32.rays"), SampleRays()).ok());
  EXPECT_FALSE(RayReader::Open(dir.File("f32.rays")).value()->f64());
}

TEST(RayFiles, BinaryRaysLayoutMatchesFormats) {
  TempDir dir;
  Ray r;
  r.origin[0] = 1.5;
  r.dir[2] = -2;
  ASSERT_TRUE(WriteAllRays(dir.File("one.rays"), {&r, 1}).ok());
  const std::string bytes = ReadFileBytes(dir.File("one.rays"));
  ASSERT_EQ(bytes.size(), 72u);
  EXPECT_EQ(bytes.substr(0, 8), "MORTRAYS");
  uint32_t version, reserved;
  uint64_t count;
  double ox;
  float dz, tfar;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&reserved, bytes.data() + 12, 4);
  std::memcpy(&count, bytes.data() + 16, 8);
  std::memcpy(&ox, bytes.data() + 24, 8);
  std::memcpy(&dz, bytes.data() + 24 + 32, 4);
  std::memcpy(&tfar, bytes.data() + 24 + 40, 4);
  EXPECT_EQ(version, 1u);
  EXPECT_EQ(reserved, 0u);
  EXPECT_EQ(count, 1u);
  EXPECT_EQ(ox, 1.5);
  EXPECT_EQ(dz, -2.0f);
  EXPECT_TRUE(std::isinf(tfar));
}

TEST(RayFiles, HitsRoundTripInCsvAndBinary) {
  TempDir dir;
  const std::vector<Hit> hits = SampleHits();
  for (const char* name : {"h.csv", "h.hits"}) {
    ASSERT_TRUE(WriteAllHits(dir.File(name), hits).ok()) << name;
    absl::StatusOr<std::vector<Hit>> back = ReadAllHits(dir.File(name));
    ASSERT_TRUE(back.ok()) << back.status();
    ExpectSameHits(hits, *back);
  }
  EXPECT_EQ(ReadFileBytes(dir.File("h.hits")).size(), kBinaryHeaderBytes + 40 * hits.size());
}

TEST(RayFiles, HitCsvLinesAreExact) {
  Hit miss;
  EXPECT_EQ(FormatHitCsvLine(7, miss), "7,0,inf,-1,0,0,0,0,0");
  Hit h;
  h.hit = true;
  h.t = 0.1;
  h.facet = 42;
  h.u = 0.25f;
  h.v = 0.5f;
  h.normal[2] = 1;
  EXPECT_EQ(FormatHitCsvLine(3, h), "3,1,0.1,42,0.25,0.5,0,0,1");
  TempDir dir;
  std::vector<Hit> two = {miss, h};
  ASSERT_TRUE(WriteAllHits(dir.File("h.csv"), two).ok());
  EXPECT_EQ(ReadFileBytes(dir.File("h.csv")),
            "ray,hit,t,facet,u,v,nx,ny,nz\n0,0,inf,-1,0,0,0,0,0\n"
            "1,1,0.1,42,0.25,0.5,0,0,1\n");

  // Other columns (intersect --fields, --materials): ray, hit and those, each as above.
  h.material = 3;
  EXPECT_EQ(HitCsvHeader(kStandardHitColumns), kHitCsvHeader);
  EXPECT_EQ(HitCsvHeader(kAllHitFields), kHitCsvHeaderWithMaterial);
  EXPECT_EQ(HitCsvHeader(kHitT | kHitFacet), "ray,hit,t,facet");
  EXPECT_EQ(HitCsvHeader(kHitNormals | kHitMaterial), "ray,hit,nx,ny,nz,material");
  EXPECT_EQ(FormatHitCsvLine(3, h, kHitT | kHitFacet), "3,1,0.1,42");
  EXPECT_EQ(FormatHitCsvLine(7, miss, kHitT | kHitFacet), "7,0,inf,-1");
  EXPECT_EQ(FormatHitCsvLine(3, h, kHitNormals | kHitMaterial), "3,1,0,0,1,3");
  EXPECT_EQ(FormatHitCsvLine(7, miss, kHitU | kHitNormals | kHitMaterial), "7,0,0,0,0,0,-1");
  EXPECT_EQ(FormatHitCsvLine(3, h, kAllHitFields), "3,1,0.1,42,0.25,0.5,0,0,1,3");
  EXPECT_FALSE(CreateHitWriter(dir.File("h.hits"), kHitT | kHitFacet).ok());
  ASSERT_TRUE(CreateHitWriter(dir.File("h.hits")).ok());
}

TEST(RayFiles, OcclusionCsvAndBinary) {
  TempDir dir;
  const std::vector<uint8_t> occ = {1, 0, 0, 1, 1};
  ASSERT_TRUE(WriteAllOcclusion(dir.File("o.csv"), occ).ok());
  ASSERT_TRUE(WriteAllOcclusion(dir.File("o.bin"), occ).ok());
  EXPECT_EQ(ReadFileBytes(dir.File("o.csv")), "ray,occluded\n0,1\n1,0\n2,0\n3,1\n4,1\n");
  EXPECT_EQ(ReadFileBytes(dir.File("o.bin")), std::string("\1\0\0\1\1", 5));
}

TEST(RayFiles, ReaderStreamsFixedSizeBlocks) {
  TempDir dir;
  const std::vector<Ray> rays = SampleRays();
  for (const char* name : {"r.csv", "r.rays"}) {
    ASSERT_TRUE(WriteAllRays(dir.File(name), rays).ok());
    absl::StatusOr<std::unique_ptr<RayReader>> reader = RayReader::Open(dir.File(name));
    ASSERT_TRUE(reader.ok()) << reader.status();
    std::vector<Ray> block, all;
    std::vector<size_t> sizes;
    for (;;) {
      ASSERT_TRUE((*reader)->ReadBlock(300, block).ok());
      if (block.empty()) break;
      sizes.push_back(block.size());
      all.insert(all.end(), block.begin(), block.end());
    }
    EXPECT_EQ(sizes, (std::vector<size_t>{300, 300, 300, 100})) << name;
    EXPECT_EQ((*reader)->rays_read(), 1000u);
    ExpectSameRays(rays, all);
  }
}

TEST(RayFiles, CsvCommentsBlankLinesSpacesAndInfinity) {
  TempDir dir;
  WriteFileBytes(dir.File("r.csv"),
                 "# header comment\n"
                 "\n"
                 "  1, 2 ,3,0,0,1   # trailing comment\n"
                 "\t\r\n"
                 "4,5,6,1e-3,-2.5E2,+0.5,0.25,inf\r\n"
                 "7,8,9,0,1,0,0,Infinity\n"
                 "# last\n");
  absl::StatusOr<std::vector<Ray>> rays = ReadAllRays(dir.File("r.csv"));
  ASSERT_TRUE(rays.ok()) << rays.status();
  ASSERT_EQ(rays->size(), 3u);
  EXPECT_EQ((*rays)[0].origin[1], 2.0);
  EXPECT_EQ((*rays)[0].tnear, 0.0f);
  EXPECT_TRUE(std::isinf((*rays)[0].tfar));
  EXPECT_EQ((*rays)[1].dir[0], 1e-3);  // read as f64, not rounded to f32
  EXPECT_EQ((*rays)[1].dir[1], -250.0);
  EXPECT_EQ((*rays)[1].dir[2], 0.5);
  EXPECT_EQ((*rays)[1].tnear, 0.25);
  EXPECT_TRUE(std::isinf((*rays)[1].tfar));
  EXPECT_TRUE(std::isinf((*rays)[2].tfar));
}

TEST(RayFiles, EmptyFilesHoldNoRays) {
  TempDir dir;
  WriteFileBytes(dir.File("e.csv"), "# nothing\n\n");
  ASSERT_TRUE(WriteAllRays(dir.File("e.rays"), {}).ok());
  for (const char* name : {"e.csv", "e.rays"}) {
    absl::StatusOr<std::vector<Ray>> rays = ReadAllRays(dir.File(name));
    ASSERT_TRUE(rays.ok()) << rays.status();
    EXPECT_TRUE(rays->empty());
  }
}

TEST(RayFiles, UncommittedWriterLeavesNothingBehind) {
  TempDir dir;
  {
    absl::StatusOr<std::unique_ptr<HitWriter>> w = CreateHitWriter(dir.File("h.hits"));
    ASSERT_TRUE(w.ok());
    std::vector<Hit> hits = SampleHits();
    ASSERT_TRUE((*w)->Append(hits).ok());
    EXPECT_EQ(ListDir(dir.path()).size(), 1u);  // the temporary file
    EXPECT_EQ(ListDir(dir.path())[0].rfind(".h.hits.tmp-", 0), 0u);
  }
  EXPECT_TRUE(ListDir(dir.path()).empty());
}

TEST(RayFiles, CommitReplacesAnExistingFileAtomically) {
  TempDir dir;
  WriteFileBytes(dir.File("o.csv"), "old contents\n");
  absl::StatusOr<std::unique_ptr<OcclusionWriter>> w = CreateOcclusionWriter(dir.File("o.csv"));
  ASSERT_TRUE(w.ok());
  const uint8_t one = 1;
  ASSERT_TRUE((*w)->Append({&one, 1}).ok());
  EXPECT_EQ(ReadFileBytes(dir.File("o.csv")), "old contents\n");
  ASSERT_TRUE((*w)->Commit().ok());
  EXPECT_EQ(ReadFileBytes(dir.File("o.csv")), "ray,occluded\n0,1\n");
  EXPECT_EQ(ListDir(dir.path()), std::vector<std::string>{"o.csv"});
}

// Past AtomicFile's writeback step (32 MiB, handed to the kernel as it goes): every record and
// the header's count, patched at Commit, read back as written.
TEST(RayFiles, LargeHitsFileReadsBackWhole) {
  TempDir dir;
  constexpr size_t kHits = (size_t{40} << 20) / kHitRecordBytes + 12345;
  std::vector<Hit> hits(kHits);
  for (size_t i = 0; i < kHits; ++i) {
    if (i % 3 == 0) continue;  // a miss
    hits[i].hit = true;
    hits[i].t = 0.5 + static_cast<double>(i);
    hits[i].facet = i * 7;
    hits[i].u = 0.25f;
    hits[i].v = 0.5f;
    hits[i].normal[2] = 1;
  }
  absl::StatusOr<std::unique_ptr<HitWriter>> w = CreateHitWriter(dir.File("big.hits"));
  ASSERT_TRUE(w.ok()) << w.status();
  for (size_t first = 0; first < kHits; first += 65536) {
    const size_t n = std::min<size_t>(65536, kHits - first);
    ASSERT_TRUE((*w)->Append({hits.data() + first, n}).ok());
  }
  ASSERT_TRUE((*w)->Commit().ok());
  EXPECT_EQ(std::filesystem::file_size(dir.File("big.hits")),
            kBinaryHeaderBytes + kHits * kHitRecordBytes);
  absl::StatusOr<std::vector<Hit>> back = ReadAllHits(dir.File("big.hits"));
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), kHits);
  for (size_t i = 0; i < kHits; ++i) {
    ASSERT_EQ((*back)[i].hit, hits[i].hit) << i;
    ASSERT_EQ((*back)[i].t, hits[i].t) << i;
    ASSERT_EQ((*back)[i].facet, hits[i].facet) << i;
  }
}

TEST(RayFiles, ParseRayTextAcceptsSixOrEightFields) {
  absl::StatusOr<Ray> r = ParseRayText("1,2,3,4,5,6");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->dir[2], 6.0f);
  r = ParseRayText("1,2,3,4,5,6,0.5,10");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->tfar, 10.0f);
  EXPECT_FALSE(ParseRayText("1,2,3,4,5,6,7").ok());
}

}  // namespace
}  // namespace mortar::client
