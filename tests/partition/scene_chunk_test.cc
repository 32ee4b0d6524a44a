// Unit tests of chunk files (FORMATS.md §3): names, the AABB, the byte layout read back by hand,
// and the reader's errors on corrupt copies.
#include "partition/scene_chunk.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "tests/common/test_support.h"

namespace mortar::partition {
namespace {

using testing::Contains;

SceneChunk MakeChunk(uint32_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> coord(-1000.0, 1000.0);
  SceneChunk c;
  c.header_bits = 6;
  c.header = 37;
  const uint64_t nv = 50, nf = 80;
  std::vector<double> xyz(3 * nv);
  for (double& v : xyz) v = 500000.0 + coord(rng);
  std::vector<uint32_t> facets(3 * nf);
  for (uint32_t& f : facets) f = static_cast<uint32_t>(rng() % nv);
  std::vector<uint64_t> ids(nf);
  uint64_t id = rng() % 100;
  for (uint64_t& g : ids) g = (id += 1 + rng() % 1000);
  c.xyz.assign(xyz.begin(), xyz.end());
  c.facets.assign(facets.begin(), facets.end());
  c.global_ids.assign(ids.begin(), ids.end());
  ComputeAabb(c);
  return c;
}

template <class V>
std::vector<typename V::value_type> Plain(const V& v) {
  return {v.begin(), v.end()};
}

// Version 2 (FORMATS.md §3.1): chunk-<b in decimal>-<h in hex, max(1, ceil(b/4)) digits>; version
// 1 (read only): chunk-<h>.
TEST(ChunkFile, NamesAreLowercaseHexPaddedToCeilNOverFour) {
  EXPECT_EQ(ChunkFileName(0, 0), "chunk-0-0.mchunk");
  EXPECT_EQ(ChunkFileName(1, 1), "chunk-1-1.mchunk");
  EXPECT_EQ(ChunkFileName(5, 6), "chunk-6-05.mchunk");
  EXPECT_EQ(ChunkFileName(0xab, 8), "chunk-8-ab.mchunk");
  EXPECT_EQ(ChunkFileName(0x1ab, 9), "chunk-9-1ab.mchunk");
  EXPECT_EQ(ChunkFileName(3, 9), "chunk-9-003.mchunk");
  EXPECT_EQ(ChunkFileName(~uint64_t{0}, 64), "chunk-64-ffffffffffffffff.mchunk");
  EXPECT_EQ(ChunkFileNameV1(0, 0), "chunk-0.mchunk");
  EXPECT_EQ(ChunkFileNameV1(5, 6), "chunk-05.mchunk");
  EXPECT_EQ(ChunkFileNameV1(3, 9), "chunk-003.mchunk");
}

TEST(ChunkFile, AabbBoundsTheVerticesExactly) {
  SceneChunk c = MakeChunk(1);
  for (int axis = 0; axis < 3; ++axis) {
    double lo = c.xyz[axis], hi = c.xyz[axis];
    for (size_t i = axis; i < c.xyz.size(); i += 3)
      lo = std::min(lo, c.xyz[i]), hi = std::max(hi, c.xyz[i]);
    EXPECT_EQ(c.aabb[axis], lo);
    EXPECT_EQ(c.aabb[axis + 3], hi);
  }
}

TEST(ChunkFile, RoundTripsExactlyAndHasTheFormatsLayout) {
  testing::TempDir dir;
  const SceneChunk c = MakeChunk(2);
  const std::string path = dir.File(ChunkFileName(c.header, c.header_bits));
  ASSERT_TRUE(WriteChunkFile(path, c).ok());
  const std::string bytes = testing::ReadFileBytes(path);
  ASSERT_EQ(bytes.size(), c.FileBytes());
  ASSERT_EQ(bytes.size(), 128 + 24 * c.vertex_count() + 20 * c.facet_count());
  EXPECT_EQ(bytes.substr(0, 8), "MORTCHNK");
  uint32_t u32;
  uint64_t u64;
  std::memcpy(&u32, bytes.data() + 8, 4);
  EXPECT_EQ(u32, 2u);
  std::memcpy(&u32, bytes.data() + 12, 4);
  EXPECT_EQ(u32, 6u);
  std::memcpy(&u64, bytes.data() + 16, 8);
  EXPECT_EQ(u64, 37u);
  std::memcpy(&u64, bytes.data() + 24, 8);
  EXPECT_EQ(u64, c.vertex_count());
  std::memcpy(&u64, bytes.data() + 32, 8);
  EXPECT_EQ(u64, c.facet_count());
  EXPECT_EQ(bytes.substr(88, 40), std::string(40, '\0'))
      << "material_bytes 0 and reserved bytes zero";
  EXPECT_EQ(std::memcmp(bytes.data() + 40, c.aabb.data(), 48), 0);
  EXPECT_EQ(std::memcmp(bytes.data() + 128, c.xyz.data(), 24 * c.vertex_count()), 0);

  absl::StatusOr<SceneChunk> back = ReadChunkFile(path);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->header_bits, c.header_bits);
  EXPECT_EQ(back->header, c.header);
  EXPECT_EQ(back->aabb, c.aabb);
  EXPECT_EQ(Plain(back->xyz), Plain(c.xyz));
  EXPECT_EQ(Plain(back->facets), Plain(c.facets));
  EXPECT_EQ(Plain(back->global_ids), Plain(c.global_ids));
}

TEST(ChunkFile, WriteRefusesAnExistingPath) {
  testing::TempDir dir;
  const std::string path = dir.File("chunk-25.mchunk");
  testing::WriteFileBytes(path, "keep me");
  EXPECT_FALSE(WriteChunkFile(path, MakeChunk(3)).ok());
  EXPECT_EQ(testing::ReadFileBytes(path), "keep me");
}

class CorruptChunk : public ::testing::Test {
 protected:
  void SetUp() override {
    chunk_ = MakeChunk(4);
    ASSERT_TRUE(WriteChunkFile(dir_.File("good.mchunk"), chunk_).ok());
    good_ = testing::ReadFileBytes(dir_.File("good.mchunk"));
  }
  // Writes `bytes` as a chunk file and returns ReadChunkFile's error message ("" if it was read).
  std::string ReadBack(const std::string& bytes) {
    const std::string path = dir_.File("bad-" + std::to_string(files_++) + ".mchunk");
    testing::WriteFileBytes(path, bytes);
    absl::StatusOr<SceneChunk> c = ReadChunkFile(path);
    if (c.ok()) return "";
    std::string message(c.status().message());
    EXPECT_TRUE(Contains(message, path)) << "the error must name the file: " << message;
    return message;
  }
  template <class T>
  std::string With(size_t offset, T value) {
    std::string b = good_;
    std::memcpy(b.data() + offset, &value, sizeof value);
    return b;
  }
  testing::TempDir dir_;
  SceneChunk chunk_;
  std::string good_;
  int files_ = 0;
};

TEST_F(CorruptChunk, TheGoodFileReads) { EXPECT_EQ(ReadBack(good_), ""); }

TEST_F(CorruptChunk, WrongMagic) {
  std::string b = good_;
  b[3] = 'X';
  EXPECT_TRUE(Contains(ReadBack(b), "magic"));
}

TEST_F(CorruptChunk, WrongVersionAndHeaderBits) {
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(8, 3)), "version 3"));
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(8, 0)), "offset 8: version 0"));
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(12, 65)), "header_bits 65"));
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(12, 2)), "offset 12: header_bits 2"));  // h = 37
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(88, 4)), "offset 88: material_bytes 4"));
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(100, 1)), "offset 100: reserved"));
  // material_bytes 2 without the ids: the size no longer agrees.
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(88, 2)), "header implies"));
}

// A version 1 file (the same bytes but for the version) still reads, and has no materials.
TEST_F(CorruptChunk, VersionOneFilesStillRead) {
  EXPECT_EQ(ReadBack(With<uint32_t>(8, 1)), "");
}

TEST_F(CorruptChunk, SizesThatDisagreeWithTheHeader) {
  EXPECT_TRUE(Contains(ReadBack(good_.substr(0, good_.size() - 1)), "header implies"));
  EXPECT_TRUE(Contains(ReadBack(good_ + "x"), "header implies"));
  EXPECT_TRUE(Contains(ReadBack(With<uint64_t>(24, chunk_.vertex_count() + 1)), "header implies"));
  EXPECT_TRUE(Contains(ReadBack(With<uint64_t>(32, chunk_.facet_count() - 1)), "header implies"));
  // Counts whose byte size overflows 64 bits must be caught before any allocation.
  EXPECT_FALSE(ReadBack(With<uint64_t>(24, uint64_t{1} << 62)).empty());
  EXPECT_FALSE(ReadBack(With<uint64_t>(32, ~uint64_t{0})).empty());
  EXPECT_TRUE(Contains(ReadBack(good_.substr(0, 100)), "128-byte header"));
  EXPECT_FALSE(ReadBack("").empty());
}

TEST_F(CorruptChunk, LocalIndexOutOfRange) {
  const size_t facets_at = 128 + 24 * chunk_.vertex_count();
  const std::string msg =
      ReadBack(With<uint32_t>(facets_at + 4 * 7, static_cast<uint32_t>(chunk_.vertex_count())));
  EXPECT_TRUE(Contains(msg, "local index")) << msg;
  EXPECT_TRUE(Contains(msg, "offset " + std::to_string(facets_at + 28))) << msg;
}

TEST_F(CorruptChunk, GlobalIdsNotAscending) {
  const size_t ids_at = 128 + 24 * chunk_.vertex_count() + 12 * chunk_.facet_count();
  EXPECT_TRUE(
      Contains(ReadBack(With<uint64_t>(ids_at + 8 * 5, chunk_.global_ids[3])), "not ascending"));
  // A repeated id is as wrong as a smaller one.
  EXPECT_TRUE(
      Contains(ReadBack(With<uint64_t>(ids_at + 8 * 5, chunk_.global_ids[4])), "not ascending"));
}

// FORMATS.md §3.1 sha256: one flipped bit anywhere, even one that leaves a valid chunk (a vertex's
// last mantissa bit, another material), is refused as damaged, naming the file and both digests.
TEST(ChunkFileDigest, AFlippedBitInAnyFieldIsDamage) {
  testing::TempDir dir;
  SceneChunk c = MakeChunk(5);
  c.materials.resize(c.facet_count());
  for (uint64_t i = 0; i < c.facet_count(); ++i) c.materials[i] = static_cast<uint16_t>(i % 3);
  const std::string good_path = dir.File("good.mchunk");
  std::string sha;
  ASSERT_TRUE(WriteChunkFile(good_path, c, &sha).ok());
  ASSERT_EQ(sha.size(), 64u);
  ASSERT_TRUE(ReadChunkFile(good_path, sha).ok());
  ASSERT_TRUE(CheckChunkFileSha256(good_path, sha).ok());
  const std::string good = testing::ReadFileBytes(good_path);
  const uint64_t nv = c.vertex_count(), nf = c.facet_count();
  const struct {
    const char* field;
    size_t offset;
  } flips[] = {{"vertex", 128 + 24 * 7},
               {"index", 128 + 24 * nv + 4 * 5},
               {"global id", 128 + 24 * nv + 12 * nf + 8 * 9},
               {"material id", 128 + 24 * nv + 20 * nf + 2 * 4},
               {"facet count", 32}};
  for (const auto& flip : flips) {
    SCOPED_TRACE(flip.field);
    std::string bytes = good;
    bytes[flip.offset] = static_cast<char>(bytes[flip.offset] ^ 1);
    const std::string path = dir.File(std::string("flipped ") + flip.field + ".mchunk");
    testing::WriteFileBytes(path, bytes);
    for (const absl::Status& st :
         {ReadChunkFile(path, sha).status(), CheckChunkFileSha256(path, sha)}) {
      EXPECT_EQ(st.code(), absl::StatusCode::kDataLoss) << st;
      const std::string msg(st.message());
      EXPECT_TRUE(Contains(msg, path + ": damaged: SHA-256 ")) << msg;
      EXPECT_TRUE(Contains(msg, "the manifest says " + sha)) << msg;
    }
  }
  // Without the digest, the vertex and material flips are a valid chunk: the check is what sees
  // them.
  std::string bytes = good;
  bytes[128 + 24 * 7] = static_cast<char>(bytes[128 + 24 * 7] ^ 1);
  testing::WriteFileBytes(dir.File("vertex-only.mchunk"), bytes);
  EXPECT_TRUE(ReadChunkFile(dir.File("vertex-only.mchunk")).ok());
}

TEST_F(CorruptChunk, MissingFile) {
  absl::StatusOr<SceneChunk> c = ReadChunkFile(dir_.File("nope.mchunk"));
  ASSERT_FALSE(c.ok());
  EXPECT_TRUE(Contains(std::string(c.status().message()), "nope.mchunk"));
}

}  // namespace
}  // namespace mortar::partition
