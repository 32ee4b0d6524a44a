// The repository's own conformance check (tests/common/chunk_conformance.h) accepts what
// mortar-partition writes and refuses each way a chunk directory can break FORMATS.md §3, naming
// the rule: the check the partition and server tests rely on when ../shared is absent can fail.
#include "tests/common/chunk_conformance.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/common/test_support.h"

namespace mortar::testing {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class ChunkConformanceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    const CommandResult gen =
        RunCommand({BinDir() + "/mortar-mesh", "generate", "-o", Mesh(), "--grid", "30",
                    "--vegetation", "1", "--origin", "500000,4500000,50", "--seed", "3"});
    ASSERT_EQ(gen.exit_code, 0) << gen.output;
    std::vector<std::string> argv = MpiExec(TestNp());
    argv.insert(argv.end(), {BinDir() + "/mortar-partition", "--mesh", Mesh(), "--out",
                             dir_->File("good"), "--min-facets-per-chunk", "100", "--quiet"});
    const CommandResult part = RunCommand(argv, 120);
    ASSERT_EQ(part.exit_code, 0) << part.output;
    ASSERT_GE(TestNp(), 2) << "registered at np 2: the contiguity case needs two ranks";
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static std::string Mesh() { return dir_->File("scene.mesh"); }

  // A fresh copy of the good directory to break.
  std::string Copy() {
    const std::string out = dir_->File("broken-" + std::to_string(copies_++));
    fs::copy(dir_->File("good"), out, fs::copy_options::recursive);
    return out;
  }
  json Manifest(const std::string& dir) { return json::parse(ReadFileBytes(dir + "/manifest.json")); }
  void WriteManifest(const std::string& dir, const json& man) {
    WriteFileBytes(dir + "/manifest.json", man.dump(2));
  }
  // The first chunk listed, as a path.
  std::string FirstChunk(const std::string& dir) {
    return dir + "/" + Manifest(dir)["chunks"][0]["file"].get<std::string>();
  }
  void Patch(const std::string& path, size_t at, const void* bytes, size_t n) {
    std::string b = ReadFileBytes(path);
    ASSERT_LE(at + n, b.size());
    std::memcpy(b.data() + at, bytes, n);
    WriteFileBytes(path, b);
  }
  uint64_t Field(const std::string& path, size_t at) {
    uint64_t v;
    std::memcpy(&v, ReadFileBytes(path).data() + at, 8);
    return v;
  }
  void ExpectRefused(const std::string& dir, const std::string& why) {
    const absl::StatusOr<ChunkConformance> c = CheckChunkDirectory(Mesh(), dir);
    ASSERT_FALSE(c.ok()) << "a broken directory was accepted (" << why << ")";
    EXPECT_NE(c.status().message().find(why), std::string::npos) << c.status();
  }

  static TempDir* dir_;
  static int copies_;  // copies made by every test of the suite, so that names never repeat
};

TempDir* ChunkConformanceTest::dir_ = nullptr;
int ChunkConformanceTest::copies_ = 0;

TEST_F(ChunkConformanceTest, AcceptsWhatThePartitionerWritesWithItsFigures) {
  const absl::StatusOr<ChunkConformance> c = CheckChunkDirectory(Mesh(), dir_->File("good"));
  ASSERT_TRUE(c.ok()) << c.status();
  const json man = Manifest(dir_->File("good"));
  EXPECT_EQ(c->chunks, man["chunks"].size());
  EXPECT_EQ(c->header_bits, man["header_bits"].get<int>());
  ASSERT_EQ(c->facets_per_rank.size(), 2u);
  EXPECT_EQ(c->facets_per_rank[0] + c->facets_per_rank[1], c->facets);
  EXPECT_GT(c->facets_per_rank[0], 0u);
  EXPECT_GT(c->facets_per_rank[1], 0u);
}

TEST_F(ChunkConformanceTest, RefusesAVertexOneUlpOff) {
  const std::string dir = Copy(), chunk = FirstChunk(dir);
  double x;
  std::memcpy(&x, ReadFileBytes(chunk).data() + 128, 8);
  x = std::nextafter(x, 1e300);
  Patch(chunk, 128, &x, 8);
  ExpectRefused(dir, "local vertex 0");
}

TEST_F(ChunkConformanceTest, RefusesGlobalIdsOutOfOrder) {
  const std::string dir = Copy(), chunk = FirstChunk(dir);
  const uint64_t nv = Field(chunk, 24), nf = Field(chunk, 32);
  ASSERT_GE(nf, 2u);
  const size_t ids = 128 + 24 * nv + 12 * nf;
  const uint64_t a = Field(chunk, ids), b = Field(chunk, ids + 8);
  Patch(chunk, ids, &b, 8);
  Patch(chunk, ids + 8, &a, 8);
  ExpectRefused(dir, "not strictly ascending");
}

TEST_F(ChunkConformanceTest, RefusesALocalFacetOnAnotherVertex) {
  const std::string dir = Copy(), chunk = FirstChunk(dir);
  const uint64_t nv = Field(chunk, 24);
  uint32_t index;
  std::memcpy(&index, ReadFileBytes(chunk).data() + 128 + 24 * nv, 4);
  index = (index + 1) % static_cast<uint32_t>(nv);
  Patch(chunk, 128 + 24 * nv, &index, 4);
  ExpectRefused(dir, "is not the mesh's");
}

TEST_F(ChunkConformanceTest, RefusesANonZeroReservedByte) {
  const std::string dir = Copy();
  const uint8_t one = 1;
  Patch(FirstChunk(dir), 100, &one, 1);
  ExpectRefused(dir, "reserved byte 100");
}

TEST_F(ChunkConformanceTest, RefusesAnAabbThatDoesNotBoundItsFacets) {
  const std::string dir = Copy(), chunk = FirstChunk(dir);
  double min_x;
  std::memcpy(&min_x, ReadFileBytes(chunk).data() + 40, 8);
  min_x -= 1;
  Patch(chunk, 40, &min_x, 8);
  ExpectRefused(dir, "AABB");
}

TEST_F(ChunkConformanceTest, RefusesAMissingChunkFile) {
  const std::string dir = Copy();
  fs::remove(FirstChunk(dir));
  ExpectRefused(dir, "chunk files but");
}

TEST_F(ChunkConformanceTest, RefusesAMisnamedChunkFile) {
  const std::string dir = Copy(), chunk = FirstChunk(dir);
  json man = Manifest(dir);
  man["chunks"][0]["file"] = "chunk-zz.mchunk";
  WriteManifest(dir, man);
  fs::rename(chunk, dir + "/chunk-zz.mchunk");
  ExpectRefused(dir, "does not match header");
}

TEST_F(ChunkConformanceTest, RefusesAManifestBoxOrHeaderBitsOrCountsThatDisagree) {
  {
    const std::string dir = Copy();
    json man = Manifest(dir);
    man["bbox"][0] = man["bbox"][0].get<double>() - 1e-6;
    WriteManifest(dir, man);
    ExpectRefused(dir, "manifest bbox");
  }
  {
    const std::string dir = Copy();
    json man = Manifest(dir);
    man["header_bits"] = man["header_bits"].get<int>() + 1;
    WriteManifest(dir, man);
    ExpectRefused(dir, "header_bits");
  }
  {
    const std::string dir = Copy();
    json man = Manifest(dir);
    man["chunks"][0]["facet_count"] = man["chunks"][0]["facet_count"].get<uint64_t>() + 1;
    WriteManifest(dir, man);
    ExpectRefused(dir, "disagrees with the file");
  }
}

TEST_F(ChunkConformanceTest, RefusesRanksThatAreNotContiguousAlongTheCurve) {
  const std::string dir = Copy();
  json man = Manifest(dir);
  man["chunks"][0]["rank"] = 1;  // before rank 0's other chunks
  WriteManifest(dir, man);
  ExpectRefused(dir, "contiguous runs");
}

TEST_F(ChunkConformanceTest, RefusesADuplicatedFacet) {
  // A chunk file copied under another chunk's name: its facets are then in two chunks.
  const std::string dir = Copy();
  json man = Manifest(dir);
  ASSERT_GE(man["chunks"].size(), 2u);
  const std::string second = dir + "/" + man["chunks"][1]["file"].get<std::string>();
  fs::copy_file(FirstChunk(dir), second, fs::copy_options::overwrite_existing);
  ExpectRefused(dir, "does not match header");
}

}  // namespace
}  // namespace mortar::testing
