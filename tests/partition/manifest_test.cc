// ParseManifest on manifests a tool or a disk may damage: every integer field must be an integer
// in its type's range (nlohmann's get<T> would cast 5e54 into a u32, which is undefined; found
// by fuzz_manifest), and a manifest Mortar writes parses back to the same values.
#include "partition/manifest.h"

#include <gtest/gtest.h>

#include <string>

#include "tests/common/test_support.h"

namespace mortar::partition {
namespace {

using testing::Contains;

Manifest Sample() {
  Manifest m;
  m.mesh = {"land.mesh", 720, 18, 16, std::string(64, 'a')};
  m.bbox = {0, 0, 0, 3, 3, 1};
  m.min_facets_per_chunk = 4;
  m.max_facets_per_chunk = 16;
  m.header_bits = 2;
  m.ranks = 1;
  m.material_bytes = 2;
  m.materials = {"soil", "leaf"};
  ChunkInfo c;
  c.header = 2;
  c.header_bits = 3;
  c.facet_count = 18;
  c.vertex_count = 16;
  c.aabb = m.bbox;
  m.chunks = {c};
  m.chunk_sha256 = {std::string(64, 'b')};
  m.peak_rss_bytes_per_rank = {1};
  return m;
}

TEST(Manifest, RoundTrips) {
  const std::string text = ManifestJson(Sample());
  absl::StatusOr<Manifest> back = ParseManifest(text, "m.json");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->material_bytes, 2u);
  EXPECT_EQ(back->chunks.size(), 1u);
  EXPECT_EQ(back->chunks[0].header_bits, 3);
  EXPECT_EQ(back->chunk_sha256[0], std::string(64, 'b'));
}

TEST(Manifest, IntegerFieldsMustBeIntegersInRange) {
  const std::string text = ManifestJson(Sample());
  const struct {
    const char* from;
    const char* to;
    const char* says;
  } cases[] = {
      {"\"material_bytes\": 2", "\"material_bytes\": 5555555555555555555555555555555555",
       "\"material_bytes\" is 5.55555555555555"},
      {"\"material_bytes\": 2", "\"material_bytes\": 4294967298",
       "\"material_bytes\" is 4294967298"},
      {"\"material_bytes\": 2", "\"material_bytes\": -2", "\"material_bytes\" is -2"},
      {"\"ranks\": 1", "\"ranks\": 1.5", "\"ranks\" is 1.5"},
      {"\"header_bits\": 3", "\"header_bits\": 1e300", "\"header_bits\" is 1e+300"},
      {"\"facet_count\": 18,\n   \"file\"", "\"facet_count\": \"18\",\n   \"file\"",
       "\"facet_count\" is \"18\""},
      {"\"sha256\": \"bbbb", "\"sha256\": \"Bbbb", "is not 64 lowercase hex digits"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.to);
    std::string bad = text;
    const size_t at = bad.find(c.from);
    ASSERT_NE(at, std::string::npos) << text;
    bad.replace(at, std::string(c.from).size(), c.to);
    const absl::Status st = ParseManifest(bad, "m.json").status();
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << st;
    EXPECT_TRUE(Contains(std::string(st.message()), c.says)) << st;
    EXPECT_TRUE(Contains(std::string(st.message()), "m.json")) << st;
  }
}

}  // namespace
}  // namespace mortar::partition
