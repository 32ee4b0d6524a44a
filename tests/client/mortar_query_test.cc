// mortar-query end to end: the binary runs as a subprocess against a fake RayService hosted in
// this test process, through files of every format, one --ray, info, stats, a --server list, and
// every exit code.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>

#include "client/ray_files.h"
#include "gmock/gmock.h"
#include "tests/client/fake_ray_service.h"
#include "tests/common/test_support.h"

namespace mortar::client {
namespace {

using mortar::testing::CommandResult;
using mortar::testing::FakeBehaviour;
using mortar::testing::FakeServer;
using mortar::testing::IndexRay;
using mortar::testing::ListDir;
using mortar::testing::ReadFileBytes;
using mortar::testing::RunCommand;
using mortar::testing::TempDir;
using mortar::testing::WriteFileBytes;
using ::testing::HasSubstr;
using ::testing::Not;

const std::string kQuery = MORTAR_QUERY_BINARY;

CommandResult Query(const FakeServer& server, std::vector<std::string> args) {
  std::vector<std::string> argv = {kQuery, "--server", server.target(), "--deadline", "30"};
  argv.insert(argv.end(), args.begin(), args.end());
  return RunCommand(argv, 60);
}

std::vector<Ray> Rays(uint64_t n) {
  std::vector<Ray> rays;
  for (uint64_t i = 0; i < n; ++i) {
    rays.push_back(IndexRay(i));
    if (i % 7 == 0) rays.back().origin[1] = -1;  // a miss
  }
  return rays;
}

TEST(MortarQuery, IntersectFilesInEveryFormatCombination) {
  FakeServer server;
  TempDir dir;
  const std::vector<Ray> rays = Rays(2500);
  ASSERT_TRUE(WriteAllRays(dir.File("r.csv"), rays).ok());
  ASSERT_TRUE(WriteAllRays(dir.File("r.rays"), rays).ok());
  for (const char* in : {"r.csv", "r.rays"}) {
    for (const char* out : {"h.csv", "h.hits"}) {
      CommandResult r =
          Query(server, {"--no-progress", "--max-rays-per-message", "300", "intersect", "--rays",
                         dir.File(in), "--out", dir.File(out)});
      ASSERT_EQ(r.exit_code, 0) << in << " -> " << out << ": " << r.output;
      absl::StatusOr<std::vector<Hit>> hits = ReadAllHits(dir.File(out));
      ASSERT_TRUE(hits.ok()) << hits.status();
      ASSERT_EQ(hits->size(), rays.size());
      for (size_t i = 0; i < rays.size(); ++i) {
        ASSERT_EQ((*hits)[i].hit, i % 7 != 0) << i;
        if (i % 7 != 0) {
          ASSERT_EQ((*hits)[i].t, static_cast<double>(i)) << i;
        }
      }
    }
  }
  EXPECT_GE(server.service().counters().stream_calls, 4);
}

TEST(MortarQuery, OccludedToCsvAndBin) {
  FakeServer server;
  TempDir dir;
  ASSERT_TRUE(WriteAllRays(dir.File("r.rays"), Rays(5)).ok());
  CommandResult r =
      Query(server, {"occluded", "--rays", dir.File("r.rays"), "--out", dir.File("o.csv")});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadFileBytes(dir.File("o.csv")), "ray,occluded\n0,0\n1,1\n2,0\n3,1\n4,0\n");
  r = Query(server, {"occluded", "--rays", dir.File("r.rays"), "--out", dir.File("o.bin")});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadFileBytes(dir.File("o.bin")), std::string("\0\1\0\1\0", 5));
}

TEST(MortarQuery, OneRayPrintsTheResultInWords) {
  FakeServer server;
  CommandResult r = Query(server, {"intersect", "--ray", "7,0.5,-3,0,0,2"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("hit\n"));
  EXPECT_THAT(r.output, HasSubstr("t       7\n"));
  EXPECT_THAT(r.output, HasSubstr("facet   7\n"));
  EXPECT_THAT(r.output, HasSubstr("normal  0, 0, 2\n"));
  EXPECT_THAT(r.output, HasSubstr("point   7, 0.5, 11\n"));  // origin + t * dir
  r = Query(server, {"intersect", "--ray", "7,-1,-3,0,0,2"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output, "miss\n");
  r = Query(server, {"occluded", "--ray", "3,0,0,1,0,0,0,10"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output, "occluded\n");
}

TEST(MortarQuery, InfoPrintsJsonWithProtoFieldNames) {
  FakeServer server;
  CommandResult r = Query(server, {"--wait", "5", "info"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("\"facet_count\": \"12\""));
  EXPECT_THAT(r.output, HasSubstr("\"mesh_path\": \"fake.mesh\""));
  EXPECT_THAT(r.output, HasSubstr("\"vertex_frame\": \"chunk-f32\""));
  EXPECT_THAT(r.output, HasSubstr("\"degenerate_facets\""));  // zero fields are printed too
}

TEST(MortarQuery, StatsPrintsJsonWithProtoFieldNames) {
  FakeBehaviour b;
  b.rank = 2;
  FakeServer server(b);
  CommandResult r = Query(server, {"stats"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("\"answered_by\": 2"));
  EXPECT_THAT(r.output, HasSubstr("\"uptime_seconds\": 1.5"));
  EXPECT_THAT(r.output, HasSubstr("\"host\": \"fake\""));
  EXPECT_THAT(r.output, HasSubstr("\"mpi_bytes_sent_off_host\": \"0\""));  // zero fields too
}

// A server list spreads the messages over the gateways; the files are those of one gateway.
TEST(MortarQuery, ServerListWritesTheSameFilesAsOneServer) {
  FakeServer a, b;
  TempDir dir;
  ASSERT_TRUE(WriteAllRays(dir.File("r.rays"), Rays(5000)).ok());
  for (const char* out : {"h.hits", "h.csv", "o.bin"}) {
    const std::string sub = out[0] == 'o' ? "occluded" : "intersect";
    std::vector<std::string> files;
    // As `--server "$(cat mortard.address)"` of a file "a,b": blanks and a line end are dropped.
    for (const std::string& servers : {a.target(), " " + a.target() + ", " + b.target() + "\n"}) {
      const std::string path = dir.File(std::to_string(files.size()) + out);
      CommandResult r = RunCommand({kQuery, "--server", servers, "--max-rays-per-message", "300",
                                    sub, "--rays", dir.File("r.rays"), "--out", path});
      ASSERT_EQ(r.exit_code, 0) << servers << ": " << r.output;
      files.push_back(ReadFileBytes(path));
    }
    EXPECT_FALSE(files[0].empty()) << out;
    EXPECT_TRUE(files[0] == files[1]) << out << " differs through two servers";
  }
  EXPECT_GT(b.service().counters().messages, 0);
  EXPECT_GT(a.service().counters().messages, 3 * 17);  // its own runs and its share of the others
  CommandResult r = RunCommand({kQuery, "--server", a.target() + ",," + b.target(), "info"});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("entry 2 is empty"));
  r = RunCommand({kQuery, "--server", a.target() + "," + a.target(), "info"});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("is given twice"));
}

TEST(MortarQuery, ServerErrorExitsThreeWithTheServerMessageAndNoOutput) {
  FakeBehaviour b;
  b.reject_ox = 3;
  FakeServer server(b);
  TempDir dir;
  ASSERT_TRUE(WriteAllRays(dir.File("r.csv"), Rays(10)).ok());
  CommandResult r =
      Query(server, {"intersect", "--rays", dir.File("r.csv"), "--out", dir.File("h.csv")});
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output,
              HasSubstr("mortar-query: server error (INVALID_ARGUMENT): ray 3: rejected by fake"));
  EXPECT_EQ(ListDir(dir.path()), std::vector<std::string>{"r.csv"});
  r = Query(server, {"--max-rays-per-message", "4", "occluded", "--rays", dir.File("r.csv"),
                     "--out", dir.File("o.bin")});
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr("ray 3 of message 0 (ray 3 of the input): rejected by fake"));
}

TEST(MortarQuery, UnreachableOrNotServingServerExitsThree) {
  int port;
  {
    FakeServer gone;
    port = gone.port();
  }
  CommandResult r = RunCommand({kQuery, "--server", "127.0.0.1:" + std::to_string(port), "info"});
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr("server error (UNAVAILABLE)"));
  FakeServer server;
  server.SetServing(false);
  r = Query(server, {"--wait", "0.3", "info"});
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr("NOT_SERVING"));
}

TEST(MortarQuery, BadLocalInputExitsTwo) {
  FakeServer server;
  TempDir dir;
  WriteFileBytes(dir.File("bad.csv"), "1,2,3,0,0,1\n1,2,3,0,zero,1\n");
  CommandResult r =
      Query(server, {"intersect", "--rays", dir.File("bad.csv"), "--out", dir.File("h.csv")});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("bad.csv:2: ray 1: field 5 (dy): 'zero' is not a number"));
  EXPECT_EQ(ListDir(dir.path()), std::vector<std::string>{"bad.csv"});

  r = Query(server, {"intersect", "--rays", dir.File("missing.rays"), "--out", dir.File("h.csv")});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("missing.rays: cannot open"));
  r = Query(server, {"intersect", "--rays", dir.File("bad.csv"), "--out", dir.File("h.txt")});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("unknown hits file extension"));
  r = Query(server, {"intersect", "--ray", "1,2,3"});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--ray '1,2,3': expected 6 or 8"));
  r = Query(server, {"intersect"});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = Query(server, {"intersect", "--ray", "1,2,3,0,0,1", "--rays", dir.File("bad.csv")});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = Query(server, {"--no-such-flag", "info"});
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

TEST(MortarQuery, UnwritableOutputExitsOne) {
  FakeServer server;
  TempDir dir;
  ASSERT_TRUE(WriteAllRays(dir.File("r.csv"), Rays(3)).ok());
  CommandResult r = Query(
      server, {"intersect", "--rays", dir.File("r.csv"), "--out", dir.File("no/such/dir/h.csv")});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("cannot write output"));
}

TEST(MortarQuery, HelpListsExitCodes) {
  CommandResult r = RunCommand({kQuery, "--help"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("Exit codes:"));
  EXPECT_THAT(r.output, HasSubstr("3  server or RPC error"));
}

TEST(MortarQuery, ForcedProgressBarReachesTheTotal) {
  FakeServer server;
  TempDir dir;
  ASSERT_TRUE(WriteAllRays(dir.File("r.rays"), Rays(1000)).ok());
  CommandResult r = Query(server, {"--progress", "--max-rays-per-message", "100", "intersect",
                                   "--rays", dir.File("r.rays"), "--out", dir.File("h.hits")});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("100.0% 1000/1000 rays"));
  r = Query(server, {"intersect", "--rays", dir.File("r.rays"), "--out", dir.File("h.hits")});
  EXPECT_THAT(r.output, Not(HasSubstr("rays/s")));  // not a TTY: no bar by default
}

TEST(MortarQuery, LinksNoMpi) {
  CommandResult r = RunCommand({"ldd", kQuery});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::string lower = r.output;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  EXPECT_THAT(lower, Not(HasSubstr("mpi")));
  EXPECT_THAT(lower, HasSubstr("libgrpc++"));
}

}  // namespace
}  // namespace mortar::client
