// End-to-end tests of mortar-partition as real processes under mpiexec (a DRIVER test: CTest runs
// this binary once per rank count, MORTAR_TEST_NP). Every partition made at np ranks must conform
// to FORMATS.md (the repository's own CheckChunkDirectory, and shared/tools/check_chunks.py in the
// IndependentChecker tests, which skip when ../shared is not beside the checkout) and be
// byte-identical, chunk file for chunk file, to the np=1 reference.
//
// The meshes and the np=1 references are made once by the fixture test E2eData.* (CTest test
// partition_e2e_setup) into $MORTAR_E2E_DATA; run by hand without it, the binary makes its own
// copy in a temporary directory first.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mesh/mesh_reader.h"
#include "mesh/mesh_writer.h"
#include "tests/common/chunk_conformance.h"
#include "tests/common/test_support.h"

namespace mortar::partition {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::CommandResult;
using testing::Contains;

constexpr double kRunTimeoutS = 120;

// A tool from MORTAR_BIN_DIR, else from beside this binary (both build into bin/).
std::string ToolPath(const std::string& name) {
  std::string path = testing::BinDir() + "/" + name;
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    path = (fs::read_symlink("/proc/self/exe", ec).parent_path() / name).string();
  }
  return path;
}

CommandResult Partition(int np, const std::vector<std::string>& args) {
  std::vector<std::string> argv = testing::MpiExec(np);
  argv.push_back(ToolPath("mortar-partition"));
  argv.insert(argv.end(), args.begin(), args.end());
  return testing::RunCommand(argv, kRunTimeoutS);
}

// --- The data sets ---

// Meshes made by `mortar-mesh generate` (with its materials unless --no-materials).
struct GeneratedMesh {
  std::string name;
  std::vector<std::string> args;
  uint64_t min_facets_per_chunk;
  uint32_t index_bytes;  // what the file must declare
  bool utm;              // placed at --origin 500000,4500000,100
  bool vegetation;       // more facets than the terrain's 2·grid² per tile
  uint64_t terrain_facets;
};

void PrintTo(const GeneratedMesh& g, std::ostream* os) { *os << g.name; }

const std::vector<GeneratedMesh>& GeneratedMeshes() {
  static const std::vector<GeneratedMesh> meshes = {
      {"terrain", {"--grid", "100"}, 500, 4, false, false, 20000},
      {"veg_utm",
       {"--grid", "60", "--vegetation", "2", "--origin", "500000,4500000,100", "--seed", "11"},
       400,
       4,
       true,
       true,
       7200},
      // Version 1 (no materials): records without the material id.
      {"veg_wide",
       {"--grid", "80", "--vegetation", "1", "--index-bytes", "8", "--seed", "7", "--no-materials"},
       500,
       8,
       false,
       true,
       12800},
      {"utm_wide",
       {"--grid", "60", "--tiles", "2x1", "--origin", "500000,4500000,100", "--index-bytes", "8"},
       300,
       8,
       true,
       false,
       14400},
      // Dense stands on 1 % of the area: cells above M = 4m split (adaptive headers).
      {"clustered",
       {"--grid", "60", "--vegetation", "4", "--forest-cover", "0.01", "--seed", "3"},
       300,
       4,
       false,
       true,
       7200},
  };
  return meshes;
}

// Edge-case meshes written here with mesh::WriteMesh, each with what its partition must look like.
struct WrittenMesh {
  std::string name;
  uint64_t min_facets_per_chunk;
  mesh::MeshData (*make)();
  void (*expect)(const json& manifest);
};

void PrintTo(const WrittenMesh& w, std::ostream* os) { *os << w.name; }

// A (g+1)² grid over the plane spanned by axes `a` and `b`, the third axis `c` held at `level`
// (or a gentle height field when `flat` is false).
mesh::MeshData Grid(int g, int a, int b, int c, double level, bool flat) {
  mesh::MeshData m;
  for (int j = 0; j <= g; ++j) {
    for (int i = 0; i <= g; ++i) {
      double p[3];
      p[a] = i;
      p[b] = 0.5 * j;
      p[c] = flat ? level : level + std::sin(0.3 * i) * std::cos(0.2 * j);
      m.xyz.insert(m.xyz.end(), p, p + 3);
    }
  }
  for (int j = 0; j < g; ++j) {
    for (int i = 0; i < g; ++i) {
      const uint64_t v = static_cast<uint64_t>(j) * (g + 1) + i;
      m.facets.insert(m.facets.end(), {v, v + 1, v + g + 1, v + 1, v + g + 2, v + g + 1});
    }
  }
  return m;
}

mesh::MeshData NoVerticesNoFacets() { return {}; }

mesh::MeshData VerticesButNoFacets() {
  mesh::MeshData m;
  m.xyz = {0, 0, 0, 5, 5, 5, -3, 2, 1};
  return m;
}

mesh::MeshData OneFacet() {
  mesh::MeshData m;
  m.xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  m.facets = {0, 1, 2};
  return m;
}

// Three facets in three Morton quadrants of [0, 10]²: headers 0, 2 and 3 at m = 1 (n = 2).
mesh::MeshData ThreeFacets() {
  mesh::MeshData m;
  m.xyz = {0, 0, 0, 2, 0, 0, 0, 2, 0, 10, 0, 0, 8, 0, 0, 10, 2, 0, 10, 10, 0, 8, 10, 0, 10, 8, 0};
  m.facets = {0, 1, 2, 3, 4, 5, 6, 7, 8};
  return m;
}

// 1000 identical tiny triangles: half share three vertices, half have their own copies.
mesh::MeshData OneCell() {
  mesh::MeshData m;
  const double tri[9] = {0, 0, 0, 1e-3, 0, 0, 0, 1e-3, 0};
  m.xyz.assign(tri, tri + 9);
  for (int f = 0; f < 1000; ++f) {
    if (f % 2 == 0) {
      m.facets.insert(m.facets.end(), {0, 1, 2});
    } else {
      const uint64_t v = m.vertex_count();
      m.xyz.insert(m.xyz.end(), tri, tri + 9);
      m.facets.insert(m.facets.end(), {v, v + 1, v + 2});
    }
  }
  return m;
}

mesh::MeshData FlatInX() { return Grid(30, 1, 2, 0, 7.5, true); }    // the plane x = 7.5
mesh::MeshData FlatInY() { return Grid(30, 0, 2, 1, -3.25, true); }  // the plane y = -3.25

// A terrain grid with far-away vertices no facet uses interleaved: they must not widen the box.
mesh::MeshData Unreferenced() {
  const mesh::MeshData grid = Grid(20, 0, 1, 2, 1.0, false);
  mesh::MeshData m;
  std::vector<uint64_t> id(grid.vertex_count());
  for (uint64_t v = 0; v < grid.vertex_count(); ++v) {
    if (v % 3 == 0) m.xyz.insert(m.xyz.end(), {1e9, -1e9, 1e9});
    id[v] = m.vertex_count();
    m.xyz.insert(m.xyz.end(), grid.xyz.begin() + 3 * v, grid.xyz.begin() + 3 * v + 3);
  }
  m.xyz.insert(m.xyz.end(), {-1e9, 1e9, -1e9});
  for (uint64_t f : grid.facets) m.facets.push_back(id[f]);
  return m;
}

void ExpectNoChunks(const json& man) {
  EXPECT_TRUE(man.at("chunks").empty());
  EXPECT_EQ(man.at("header_bits"), 0);
}

void ExpectOneChunkOfOneFacet(const json& man) {
  ASSERT_EQ(man.at("chunks").size(), 1u);
  EXPECT_EQ(man["chunks"][0]["facet_count"], 1);
  EXPECT_EQ(man["chunks"][0]["file"], "chunk-0-0.mchunk");
}

void ExpectThreeQuadrants(const json& man) {
  EXPECT_EQ(man.at("header_bits"), 2);
  ASSERT_EQ(man.at("chunks").size(), 3u);
  const int headers[3] = {0, 2, 3};
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(man["chunks"][i]["header"], headers[i]);
    EXPECT_EQ(man["chunks"][i]["facet_count"], 1);
  }
}

void ExpectAllInOneChunk(const json& man) {
  EXPECT_EQ(man.at("header_bits"), 7);  // ceil(log2(1000 / 10))
  ASSERT_EQ(man.at("chunks").size(), 1u);
  EXPECT_EQ(man["chunks"][0]["facet_count"], 1000);
  EXPECT_EQ(man["chunks"][0]["vertex_count"], 3 + 3 * 500);
}

// With Xi = 0 (Yi = 0) every x (y) bit of every header is zero: x bits are the header's bits
// n-1, n-3, ... counted from the top.
void ExpectAxisBitsZero(const json& man, int axis) {
  const int n = man.at("header_bits");
  ASSERT_GE(n, 2);
  uint64_t mask = 0;
  for (int k = axis; k < n; k += 2) mask |= uint64_t{1} << (n - 1 - k);
  EXPECT_EQ(man["bbox"][axis], man["bbox"][axis + 3]) << "zero extent";
  for (const json& c : man.at("chunks")) {
    EXPECT_EQ(c.at("header").get<uint64_t>() & mask, 0u) << c.at("file");
  }
}

void ExpectFlatX(const json& man) { ExpectAxisBitsZero(man, 0); }
void ExpectFlatY(const json& man) { ExpectAxisBitsZero(man, 1); }

void ExpectGridBox(const json& man) {
  EXPECT_EQ(man.at("bbox")[0], 0.0);
  EXPECT_EQ(man.at("bbox")[1], 0.0);
  EXPECT_EQ(man.at("bbox")[3], 20.0);
  EXPECT_EQ(man.at("bbox")[4], 10.0);
}

// A 40² heightfield whose facets have materials (mesh version 2): soil, rock where x > 25, and a
// name no facet uses.
mesh::MeshData WithMaterials() {
  mesh::MeshData m = Grid(40, 0, 1, 2, 0, false);
  m.material_names = {"soil", "rock", "unused"};
  for (uint64_t f = 0; f < m.facet_count(); ++f) {
    m.materials.push_back(m.xyz[3 * m.facets[3 * f]] > 25 ? 1 : 0);
  }
  return m;
}

void ExpectMaterials(const json& man) {
  EXPECT_EQ(man.at("material_bytes"), 2);
  EXPECT_EQ(man.at("materials"), json::array({"soil", "rock", "unused"}));
}

const std::vector<WrittenMesh>& WrittenMeshes() {
  static const std::vector<WrittenMesh> meshes = {
      {"no_vertices", 100, NoVerticesNoFacets, ExpectNoChunks},
      {"no_facets", 100, VerticesButNoFacets, ExpectNoChunks},
      {"one_facet", 1, OneFacet, ExpectOneChunkOfOneFacet},
      {"three_facets", 1, ThreeFacets, ExpectThreeQuadrants},
      {"one_cell", 10, OneCell, ExpectAllInOneChunk},
      {"flat_x", 50, FlatInX, ExpectFlatX},
      {"flat_y", 50, FlatInY, ExpectFlatY},
      {"unreferenced", 50, Unreferenced, ExpectGridBox},
      {"materials", 100, WithMaterials, ExpectMaterials},
  };
  return meshes;
}

std::string MeshIn(const std::string& data, const std::string& name) {
  return data + "/" + name + ".mesh";
}
std::string RefIn(const std::string& data, const std::string& name) {
  return data + "/ref/" + name;
}

// Makes every mesh and its np=1 reference partition under `data` (replacing what was there).
void BuildData(const std::string& data) {
  std::error_code ec;
  fs::remove_all(data, ec);
  ASSERT_TRUE(fs::create_directories(data + "/ref", ec)) << data << ": " << ec.message();
  std::vector<std::pair<std::string, uint64_t>> all;
  for (const GeneratedMesh& g : GeneratedMeshes()) {
    std::vector<std::string> argv = {ToolPath("mortar-mesh"), "generate", "-o",
                                     MeshIn(data, g.name)};
    argv.insert(argv.end(), g.args.begin(), g.args.end());
    const CommandResult r = testing::RunCommand(argv, kRunTimeoutS);
    ASSERT_FALSE(r.timed_out);
    ASSERT_EQ(r.exit_code, 0) << "mortar-mesh generate for " << g.name << ":\n" << r.output;
    all.emplace_back(g.name, g.min_facets_per_chunk);
  }
  for (const WrittenMesh& w : WrittenMeshes()) {
    const absl::Status st = mesh::WriteMesh(MeshIn(data, w.name), w.make(), false);
    ASSERT_TRUE(st.ok()) << w.name << ": " << st;
    all.emplace_back(w.name, w.min_facets_per_chunk);
  }
  for (const auto& [name, m] : all) {
    const CommandResult r = Partition(1, {"--mesh", MeshIn(data, name), "--out", RefIn(data, name),
                                          "--min-facets-per-chunk", std::to_string(m), "--quiet"});
    ASSERT_FALSE(r.timed_out) << name;
    ASSERT_EQ(r.exit_code, 0) << "reference partition of " << name << ":\n" << r.output;
  }
  testing::WriteFileBytes(data + "/READY", "meshes and np=1 references complete\n");
}

// $MORTAR_E2E_DATA (made by the fixture), else a private copy made on first use.
const std::string& DataDir() {
  static const std::string dir = [] {
    const char* env = std::getenv("MORTAR_E2E_DATA");
    if (env != nullptr && *env != '\0') return std::string(env);
    static testing::TempDir own;
    BuildData(own.path() + "/data");
    return own.path() + "/data";
  }();
  return dir;
}

// --- Checks on one partition ---

json ReadManifest(const std::string& dir) {
  return json::parse(testing::ReadFileBytes(dir + "/manifest.json"));
}

std::vector<std::string> ChunkFiles(const std::string& dir) {
  std::vector<std::string> out;
  for (const std::string& name : testing::ListDir(dir)) {
    if (name.size() > 7 && name.ends_with(".mchunk")) out.push_back(name);
  }
  return out;
}

// Temporary directories the tool would leave beside `out`: ".<name>.tmp-*".
std::vector<std::string> Leftovers(const std::string& out) {
  const fs::path p(out);
  const std::string prefix = "." + p.filename().string() + ".tmp-";
  std::vector<std::string> found;
  for (const std::string& name : testing::ListDir(p.parent_path().string())) {
    if (name.starts_with(prefix)) found.push_back(name);
  }
  return found;
}

void ExpectConforms(const std::string& mesh, const std::string& dir) {
  const absl::StatusOr<testing::ChunkConformance> c = testing::CheckChunkDirectory(mesh, dir);
  EXPECT_TRUE(c.ok()) << mesh << " -> " << dir << ": " << c.status();
}

void ExpectIndependentCheckerAccepts(const std::string& mesh, const std::string& dir) {
  const CommandResult r = testing::RunIndependentChecker(mesh, dir);
  EXPECT_FALSE(r.timed_out);
  EXPECT_EQ(r.exit_code, 0) << "check_chunks.py " << mesh << " " << dir << ":\n" << r.output;
  EXPECT_TRUE(Contains(r.output, "OK")) << r.output;
}

// The manifest describes an np-rank partition of `facets` facets: every chunk on a rank < np,
// ranks holding contiguous runs of headers, chunk files present and counts adding up.
void ExpectManifest(const std::string& dir, int np, uint64_t facets, uint64_t m) {
  const json man = ReadManifest(dir);
  EXPECT_EQ(man.at("format"), "mortar-chunks");
  EXPECT_EQ(man.at("version"), 2);
  EXPECT_EQ(man.at("ranks"), np);
  EXPECT_EQ(man.at("mesh").at("facet_count"), facets);
  EXPECT_EQ(man.at("min_facets_per_chunk"), m);
  EXPECT_EQ(man.at("peak_rss_bytes_per_rank").size(), static_cast<size_t>(np));
  for (const char* t : {"load", "morton", "exchange", "remap", "write", "total"}) {
    EXPECT_GE(man.at("timings_s").at(t).get<double>(), 0.0) << t;
  }
  uint64_t sum = 0;
  int last_rank = 0;
  unsigned __int128 last_start = 0;  // on the 64-bit curve (FORMATS.md §2.1)
  std::vector<std::string> listed;
  for (const json& c : man.at("chunks")) {
    const int rank = c.at("rank");
    EXPECT_GE(rank, 0) << c.at("file");
    EXPECT_LT(rank, np) << c.at("file");
    EXPECT_GE(rank, last_rank) << c.at("file") << ": ranks must own contiguous header runs";
    const int bits = c.at("header_bits");
    const unsigned __int128 start =
        bits == 0 ? 0
                  : static_cast<unsigned __int128>(c.at("header").get<uint64_t>()) << (64 - bits);
    EXPECT_TRUE(listed.empty() || start > last_start) << c.at("file") << ": not in curve order";
    last_rank = rank;
    last_start = start;
    sum += c.at("facet_count").get<uint64_t>();
    listed.push_back(c.at("file"));
  }
  EXPECT_EQ(sum, facets);
  std::sort(listed.begin(), listed.end());
  EXPECT_EQ(listed, ChunkFiles(dir));
}

// Same chunk files, byte for byte, and the same manifest apart from ranks and timings.
void ExpectSameChunks(const std::string& dir, const std::string& ref) {
  const std::vector<std::string> got = ChunkFiles(dir), want = ChunkFiles(ref);
  ASSERT_EQ(got, want) << "chunk files differ from the np=1 reference " << ref;
  for (const std::string& name : got) {
    EXPECT_TRUE(testing::ReadFileBytes(dir + "/" + name) ==
                testing::ReadFileBytes(ref + "/" + name))
        << name << " differs from the np=1 reference";
  }
  const json a = ReadManifest(dir), b = ReadManifest(ref);
  EXPECT_EQ(a.at("bbox"), b.at("bbox"));
  EXPECT_EQ(a.at("header_bits"), b.at("header_bits"));
  ASSERT_EQ(a.at("chunks").size(), b.at("chunks").size());
  for (size_t i = 0; i < a["chunks"].size(); ++i) {
    for (const char* key : {"header", "file", "facet_count", "vertex_count", "aabb"}) {
      EXPECT_EQ(a["chunks"][i][key], b["chunks"][i][key]) << "chunk " << i << " " << key;
    }
  }
}

template <class T>
std::string NameOf(const ::testing::TestParamInfo<T>& p) {
  return p.param.name;
}

class E2e : public ::testing::Test {
 protected:
  void SetUp() override {
    np_ = testing::TestNp();
    data_ = DataDir();
    ASSERT_TRUE(fs::exists(data_ + "/READY"))
        << data_ << " is incomplete: run the CTest fixture partition_e2e_setup first";
  }
  // Partitions `mesh` at np ranks into a fresh directory and checks what every run must give.
  std::string PartitionOk(const std::string& mesh, uint64_t m,
                          const std::vector<std::string>& extra = {}) {
    const std::string out = tmp_.File(runs_++ == 0 ? "chunks" : "chunks-" + std::to_string(runs_));
    std::vector<std::string> args = {
        "--mesh", mesh, "--out", out, "--min-facets-per-chunk", std::to_string(m), "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    const CommandResult r = Partition(np_, args);
    EXPECT_FALSE(r.timed_out) << r.output;
    EXPECT_EQ(r.exit_code, 0) << r.output;
    EXPECT_TRUE(Leftovers(out).empty()) << "temporary directory left beside " << out;
    if (r.exit_code != 0) return "";
    return out;
  }
  int np_ = 1;
  int runs_ = 0;
  std::string data_;
  testing::TempDir tmp_;
};

// --- Generated landscapes ---

class GeneratedMeshE2e : public E2e, public ::testing::WithParamInterface<GeneratedMesh> {};

TEST_P(GeneratedMeshE2e, ConformsAndMatchesTheNp1Reference) {
  const GeneratedMesh& g = GetParam();
  const std::string mesh = MeshIn(data_, g.name);
  absl::StatusOr<mesh::MeshFile> file = mesh::MeshFile::Open(mesh);
  ASSERT_TRUE(file.ok()) << file.status();
  const uint64_t facets = file->header().facet_count;
  // The generator did what the data set claims.
  EXPECT_EQ(file->header().index_bytes, g.index_bytes);
  if (g.vegetation) {
    EXPECT_GT(facets, g.terrain_facets);
  } else {
    EXPECT_EQ(facets, g.terrain_facets);
  }

  const std::string out = PartitionOk(mesh, g.min_facets_per_chunk);
  ASSERT_FALSE(out.empty());
  ExpectConforms(mesh, out);
  ExpectManifest(out, np_, facets, g.min_facets_per_chunk);
  ExpectSameChunks(out, RefIn(data_, g.name));
  const json man = ReadManifest(out);
  EXPECT_GE(man.at("header_bits").get<int>(), 5);
  if (g.utm) {
    // Plants near the edge may lean a few metres past the terrain's origin.
    EXPECT_GT(man.at("bbox")[0].get<double>(), 499000.0);
    EXPECT_GT(man.at("bbox")[1].get<double>(), 4499000.0);
  } else {
    EXPECT_LT(man.at("bbox")[0].get<double>(), 1000.0);
  }
}

TEST_P(GeneratedMeshE2e, IndependentCheckerAccepts) {
  if (const auto why = testing::IndependentCheckerMissing()) GTEST_SKIP() << *why;
  const GeneratedMesh& g = GetParam();
  const std::string mesh = MeshIn(data_, g.name);
  const std::string out = PartitionOk(mesh, g.min_facets_per_chunk);
  ASSERT_FALSE(out.empty());
  ExpectIndependentCheckerAccepts(mesh, out);
}

// The large-count path: a tiny per-round limit forces hundreds of exchange rounds, and the
// chunks must come out the same as with one round.
class TinyExchangeE2e : public GeneratedMeshE2e {};

TEST_P(TinyExchangeE2e, GivesTheSameChunksInHundredsOfRounds) {
  const GeneratedMesh& g = GetParam();
  const std::string mesh = MeshIn(data_, g.name);
  absl::StatusOr<mesh::MeshFile> file = mesh::MeshFile::Open(mesh);
  ASSERT_TRUE(file.ok()) << file.status();
  const std::string out =
      PartitionOk(mesh, g.min_facets_per_chunk, {"--max-exchange-bytes", "1024"});
  ASSERT_FALSE(out.empty());
  ExpectManifest(out, np_, file->header().facet_count, g.min_facets_per_chunk);
  ExpectSameChunks(out, RefIn(data_, g.name));
  const json man = ReadManifest(out);
  EXPECT_EQ(man.at("max_exchange_bytes"), 1024);
  if (np_ >= 2) {
    EXPECT_GE(man.at("exchange_rounds").get<uint64_t>(), 100u);
  } else {
    EXPECT_EQ(man.at("exchange_rounds"), 0) << "one rank has nothing to send";
  }
}

// The 40-byte records of meshes past 2^32 facets or vertices, forced on a small mesh: the same
// chunks as the 24-byte records, also over many rounds.
TEST_P(TinyExchangeE2e, WideRecordsGiveTheSameChunks) {
  const GeneratedMesh& g = GetParam();
  const std::string mesh = MeshIn(data_, g.name);
  const std::string out = PartitionOk(mesh, g.min_facets_per_chunk,
                                      {"--wide-records", "--max-exchange-bytes", "1024"});
  ASSERT_FALSE(out.empty());
  ExpectSameChunks(out, RefIn(data_, g.name));
  if (np_ >= 2) {
    EXPECT_GE(ReadManifest(out).at("exchange_rounds").get<uint64_t>(), 100u);
  }
}

INSTANTIATE_TEST_SUITE_P(Landscapes, GeneratedMeshE2e, ::testing::ValuesIn(GeneratedMeshes()),
                         NameOf<GeneratedMesh>);
// Two meshes are enough for the many-rounds path: bare terrain, and vegetation at UTM coordinates.
INSTANTIATE_TEST_SUITE_P(Landscapes, TinyExchangeE2e,
                         ::testing::Values(GeneratedMeshes()[0], GeneratedMeshes()[1]),
                         NameOf<GeneratedMesh>);

// --- Valid edge cases ---

class EdgeCaseE2e : public E2e, public ::testing::WithParamInterface<WrittenMesh> {};

TEST_P(EdgeCaseE2e, ConformsAndMatchesTheNp1Reference) {
  const WrittenMesh& w = GetParam();
  const std::string mesh = MeshIn(data_, w.name);
  absl::StatusOr<mesh::MeshFile> file = mesh::MeshFile::Open(mesh);
  ASSERT_TRUE(file.ok()) << file.status();
  const std::string out = PartitionOk(mesh, w.min_facets_per_chunk);
  ASSERT_FALSE(out.empty());
  ExpectConforms(mesh, out);
  ExpectManifest(out, np_, file->header().facet_count, w.min_facets_per_chunk);
  ExpectSameChunks(out, RefIn(data_, w.name));
  w.expect(ReadManifest(out));
}

TEST_P(EdgeCaseE2e, IndependentCheckerAccepts) {
  if (const auto why = testing::IndependentCheckerMissing()) GTEST_SKIP() << *why;
  const WrittenMesh& w = GetParam();
  const std::string mesh = MeshIn(data_, w.name);
  const std::string out = PartitionOk(mesh, w.min_facets_per_chunk);
  ASSERT_FALSE(out.empty());
  ExpectIndependentCheckerAccepts(mesh, out);
}

INSTANTIATE_TEST_SUITE_P(Meshes, EdgeCaseE2e, ::testing::ValuesIn(WrittenMeshes()),
                         NameOf<WrittenMesh>);

// Three facets in three cells: on np < 3 ranks every rank has work, on np > 3 some ranks idle.
// Adaptive headers (FORMATS.md §2.1) on the clustered scene: the stands' cells split, no chunk
// holds more than M, and the rank loads stay within 1 + (largest chunk) / (N / P); with
// --max-facets-per-chunk 0 the chunks are the n-bit cells, the largest far above M.
TEST_F(E2e, ClusteredVegetationSplitsItsDenseCellsAndBalancesTheRanks) {
  const GeneratedMesh& g = GeneratedMeshes().back();
  ASSERT_EQ(g.name, "clustered");
  const std::string mesh = MeshIn(data_, g.name);
  const uint64_t m = g.min_facets_per_chunk, max_facets = 4 * m;
  const std::string out = PartitionOk(mesh, m);
  ASSERT_FALSE(out.empty());
  const json man = ReadManifest(out);
  EXPECT_EQ(man.at("max_facets_per_chunk"), max_facets);
  const int n = man.at("header_bits");
  uint64_t facets = 0, largest = 0, split = 0;
  std::vector<uint64_t> load(np_, 0);
  for (const json& c : man.at("chunks")) {
    const uint64_t f = c.at("facet_count");
    facets += f;
    largest = std::max(largest, f);
    load[c.at("rank").get<int>()] += f;
    split += c.at("header_bits").get<int>() > n;
  }
  EXPECT_GT(split, 0u) << "no cell split";
  EXPECT_LE(largest, max_facets);
  const double mean = double(facets) / np_;
  const double imbalance = double(*std::max_element(load.begin(), load.end())) / mean;
  EXPECT_LE(imbalance, 1 + double(largest) / mean) << "rank loads " << ::testing::PrintToString(load);

  const std::string flat = PartitionOk(mesh, m, {"--max-facets-per-chunk", "0"});
  ASSERT_FALSE(flat.empty());
  ExpectConforms(mesh, flat);
  uint64_t flat_largest = 0;
  const json flat_man = ReadManifest(flat);
  for (const json& c : flat_man.at("chunks")) {
    EXPECT_EQ(c.at("header_bits"), n);
    flat_largest = std::max(flat_largest, c.at("facet_count").get<uint64_t>());
  }
  EXPECT_GT(flat_largest, 2 * max_facets) << "the scene is not clustered enough to test splits";
}

TEST_F(E2e, MaxFacetsBelowMinFacetsIsRefused) {
  const std::string out = tmp_.File("refused");
  const CommandResult r =
      Partition(np_, {"--mesh", MeshIn(data_, "terrain"), "--out", out, "--min-facets-per-chunk",
                      "500", "--max-facets-per-chunk", "499", "--quiet"});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_TRUE(Contains(r.output, "--max-facets-per-chunk 499 is below --min-facets-per-chunk 500"))
      << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(E2e, ThreeSmallChunksGoToMinOfNpAndThreeRanks) {
  const std::string out = PartitionOk(MeshIn(data_, "three_facets"), 1);
  ASSERT_FALSE(out.empty());
  const json man = ReadManifest(out);
  std::vector<int> chunks_on(np_, 0);
  for (const json& c : man.at("chunks")) ++chunks_on[c.at("rank").get<int>()];
  int busy = 0;
  for (int n : chunks_on) busy += n > 0;
  EXPECT_EQ(busy, std::min(np_, 3)) << man.at("chunks").dump();
}

// --- Options ---

TEST_F(E2e, ConfigFileSetsOptionsAndAFlagOverridesOne) {
  const std::string out = tmp_.File("from-config");
  const std::string config = tmp_.File("mortar.toml");
  std::string toml = "# mortar-partition options\n";
  toml += "mesh = \"" + MeshIn(data_, "terrain") + "\"\n";
  toml += "out = \"" + out + "\"\n";
  toml += "min-facets-per-chunk = 2000\n";
  toml += "max-exchange-bytes = \"8KiB\"\n";
  toml += "quiet = true\n";
  testing::WriteFileBytes(config, toml);
  const CommandResult r = Partition(np_, {"--config", config, "--min-facets-per-chunk", "500"});
  ASSERT_FALSE(r.timed_out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(Contains(r.output, "partitioned ")) << "quiet = true was ignored:\n" << r.output;
  const json man = ReadManifest(out);
  EXPECT_EQ(man.at("min_facets_per_chunk"), 500) << "the flag must override the file";
  EXPECT_EQ(man.at("max_exchange_bytes"), 8192) << "the file's setting must apply";
  ExpectSameChunks(out, RefIn(data_, "terrain"));
}

TEST_F(E2e, ForceReplacesAnExistingOutputDirectory) {
  const std::string out = tmp_.File("chunks");
  fs::create_directories(out);
  testing::WriteFileBytes(out + "/stale.txt", "old run");
  testing::WriteFileBytes(out + "/chunk-ff.mchunk", "old chunk");
  const std::string mesh = MeshIn(data_, "veg_utm");
  const CommandResult r = Partition(
      np_, {"--mesh", mesh, "--out", out, "--min-facets-per-chunk", "400", "--force", "--quiet"});
  ASSERT_FALSE(r.timed_out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(fs::exists(out + "/stale.txt")) << "the old directory must be replaced, not merged";
  ExpectConforms(mesh, out);
  ExpectSameChunks(out, RefIn(data_, "veg_utm"));
  EXPECT_TRUE(Leftovers(out).empty());
}

TEST_F(E2e, SummaryLineReportsTheRun) {
  const std::string out = tmp_.File("chunks");
  const std::string mesh = MeshIn(data_, "terrain");
  const CommandResult r =
      Partition(np_, {"--mesh", mesh, "--out", out, "--min-facets-per-chunk", "500"});
  ASSERT_FALSE(r.timed_out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "20000 facets")) << r.output;
  EXPECT_TRUE(Contains(r.output, "on " + std::to_string(np_) + " ranks")) << r.output;
  EXPECT_FALSE(Contains(r.output, "\r")) << "no progress line when stderr is not a terminal";
  EXPECT_FALSE(Contains(r.output, "\x1b[")) << "no colour codes in a log that is not a terminal";
}

// --- The fixture (CTest test partition_e2e_setup, excluded from the np runs) ---

TEST(E2eData, MakeMeshesAndNp1References) {
  const char* env = std::getenv("MORTAR_E2E_DATA");
  if (env == nullptr || *env == '\0') {
    GTEST_SKIP() << "the CTest fixture sets MORTAR_E2E_DATA; the other tests make their own data";
  }
  BuildData(env);
}

}  // namespace
}  // namespace mortar::partition
