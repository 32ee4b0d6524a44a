// mortard's life: graceful stop on SIGTERM (to rank 0, or to every rank) with a call in flight,
// the pid file, the chunk cache (written, reused at another rank count, rebuilt when the mesh
// changed), and start-up failures that end every rank with a message. A DRIVER test run at
// MORTAR_TEST_NP = 1, 2, 3; each test starts its own servers.
#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "absl/cleanup/cleanup.h"
#include "client/ray_files.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/common/chunk_conformance.h"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"

namespace mortar::testing {
namespace {

namespace fs = std::filesystem;

constexpr double kStopTimeoutS = 60;
const LandscapeSpec kSmall = {30, 1, 1, 1.0, {0, 0, 0}, 21};

class ServerLifecycle : public ::testing::Test {
 protected:
  void SetUp() override {
    mesh_ = dir_.File("small.mesh");
    absl::StatusOr<MeshReference> ref = WriteLandscapeAndReference(kSmall, mesh_);
    ASSERT_TRUE(ref.ok()) << ref.status();
    reference_ = std::move(*ref);
  }

  ServerConfig Config(int np) const {
    ServerConfig c;
    c.np = np;
    c.mesh = mesh_;
    c.min_facets_per_chunk = 500;
    c.extra_args = {"--max-batch-rays", "2000"};
    return c;
  }

  // Streams many messages while the server is told to stop after the first answer; the call must
  // complete with every answer, and a call started after the signal must be refused.
  void StopWithCallInFlight(bool all_ranks) {
    ServerProcess server(Config(TestNp()), dir_.path());
    std::string error;
    ASSERT_TRUE(server.StartServing(error)) << error;
    const std::vector<Ray> rays = DownRays(reference_.bounds, 200000, 31);
    const std::vector<Ray> crays = rays;
    std::vector<Hit> expected;
    for (const Ray& r : rays) expected.push_back(reference_.tracer->Intersect(r));

    std::unique_ptr<client::Client> c = server.Connect(120, 2000);
    ASSERT_NE(c, nullptr);
    std::atomic<bool> signalled{false};
    std::vector<Hit> hits;
    const std::string address = server.address();
    auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
    auto health = grpc::health::v1::Health::NewStub(channel);
    bool saw_not_serving = false;
    grpc::Status after_call;
    bool after_done = false;
    size_t given = 0;
    const absl::Status st = c->IntersectBlocks(
        [&]() -> absl::StatusOr<std::span<const Ray>> {
          if (given >= crays.size()) return std::span<const Ray>();
          const size_t n = std::min<size_t>(2000, crays.size() - given);
          given += n;
          return std::span<const Ray>(crays.data() + given - n, n);
        },
        [&](std::span<const Hit> block) {
          hits.insert(hits.end(), block.begin(), block.end());
          if (!signalled.exchange(true)) {
            EXPECT_TRUE(all_ranks ? server.SignalAllRanks(SIGTERM) : server.SignalRank0(SIGTERM));
          } else if (!after_done && hits.size() >= 20000) {
            // By now the signal has been seen: health says so, and a new call is refused.
            for (int k = 0; k < 100 && !saw_not_serving; ++k) {
              grpc::ClientContext hc;
              hc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
              grpc::health::v1::HealthCheckResponse resp;
              grpc::Status hs = health->Check(&hc, {}, &resp);
              saw_not_serving = !hs.ok() || resp.status() != resp.SERVING;
              if (!saw_not_serving) std::this_thread::sleep_for(std::chrono::milliseconds(20));
            }
            auto stub = v1::RayService::NewStub(
                grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
            grpc::ClientContext cc;
            cc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
            v1::RayBatch b;
            for (double v : {rays[0].origin[0], rays[0].origin[1], rays[0].origin[2]}) {
              b.add_origins(v);
            }
            for (float v : {0.f, 0.f, -1.f}) b.add_directions(v);
            v1::HitBatch out;
            after_call = stub->Intersect(&cc, b, &out);
            after_done = true;
          }
          return absl::OkStatus();
        });
    ASSERT_TRUE(st.ok()) << st << "\n" << server.Logs();
    ASSERT_EQ(hits.size(), rays.size());
    size_t agree = 0;
    for (size_t i = 0; i < expected.size(); ++i) {
      agree += expected[i].hit == hits[i].hit &&
               (!hits[i].hit || std::abs(expected[i].t - hits[i].t) < kServedTTolerance);
    }
    // Every answer, in order, before and after the signal.
    EXPECT_GE(agree, expected.size() - expected.size() / 1000);
    EXPECT_TRUE(after_done);
    EXPECT_TRUE(saw_not_serving);
    EXPECT_EQ(after_call.error_code(), grpc::StatusCode::UNAVAILABLE) << after_call.error_message();
    ASSERT_TRUE(server.WaitForExit(kStopTimeoutS, error)) << error;
    EXPECT_EQ(server.exit_code(), 0) << server.Logs();
    EXPECT_FALSE(fs::exists(server.pid_file()));
    // After the exit, nothing listens there any more.
    std::unique_ptr<client::Client> late = server.Connect(2);
    ASSERT_NE(late, nullptr);
    EXPECT_FALSE(late->GetSceneInfo().ok());
  }

  TempDir dir_;
  std::string mesh_;
  MeshReference reference_;
};

TEST_F(ServerLifecycle, SigtermToRank0LetsTheCallInFlightFinish) { StopWithCallInFlight(false); }

TEST_F(ServerLifecycle, SigtermToEveryRankLetsTheCallInFlightFinish) {
  StopWithCallInFlight(true);
}

TEST_F(ServerLifecycle, PidFileHoldsRank0PidAndIsRemovedAfterExit) {
  ServerProcess server(Config(TestNp()), dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  const std::string text = ReadFileBytes(server.pid_file());
  const pid_t pid = static_cast<pid_t>(std::atol(text.c_str()));
  const std::vector<pid_t> ranks = server.RankPids();
  ASSERT_EQ(ranks.size(), static_cast<size_t>(TestNp()));
  EXPECT_NE(std::find(ranks.begin(), ranks.end(), pid), ranks.end())
      << "pid file " << text << " is not one of mpiexec's children";
  EXPECT_EQ(text, std::to_string(pid) + "\n");
  ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  EXPECT_EQ(server.exit_code(), 0) << server.Logs();
  EXPECT_FALSE(fs::exists(server.pid_file()));
  EXPECT_TRUE(Contains(server.Stderr() + server.Stdout(), "SIGTERM received")) << server.Logs();
  // The test flags start mpiexec with --bind-to none: every rank may use every CPU.
  EXPECT_FALSE(Contains(server.Stderr() + server.Stdout(), "stay idle")) << server.Logs();
  // mpirun hands the rank a pseudo-terminal, but the log goes to a file here: no colour codes.
  EXPECT_FALSE(Contains(server.Stderr() + server.Stdout(), "\x1b[")) << server.Logs();
}

// Open MPI's default binds a lone rank to one core: mortard says so, and how to fix it.
TEST_F(ServerLifecycle, WarnsWhenMpirunBindsTheRankToOneCoreOfSeveral) {
  if (std::thread::hardware_concurrency() < 2) {
    GTEST_SKIP() << "this machine has one CPU: no binding can leave one idle";
  }
  ServerConfig config = Config(1);
  config.bind_to = "core";
  ServerProcess server(config, dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  const std::string log = server.Stderr() + server.Stdout();
  EXPECT_TRUE(Contains(log, "rank 0 may run on 1 of the")) << server.Logs();
  EXPECT_TRUE(Contains(log, "traces with 1 thread and")) << server.Logs();
  EXPECT_TRUE(Contains(log, "--bind-to none")) << server.Logs();
  EXPECT_TRUE(Contains(log, "--map-by ppr:1:node:pe=")) << server.Logs();
  ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  EXPECT_EQ(server.exit_code(), 0) << server.Logs();
}

TEST_F(ServerLifecycle, SigintStopsGracefullyToo) {
  ServerProcess server(Config(TestNp()), dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  ASSERT_TRUE(server.SignalRank0(SIGINT));
  ASSERT_TRUE(server.WaitForExit(kStopTimeoutS, error)) << error;
  EXPECT_EQ(server.exit_code(), 0) << server.Logs();
}

// --request-timeout bounds each batch, unary or streamed, and the answer says so: a stream ends
// DEADLINE_EXCEEDED with the server's reason even while its client is still writing.
TEST_F(ServerLifecycle, RequestTimeoutEndsUnaryCallsAndStreamsWithTheReason) {
  ServerConfig config = Config(TestNp());
  config.extra_args = {"--request-timeout", "0.0001"};
  ServerProcess server(config, dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  const std::vector<Ray> rays = raycast::testing::LandscapeRays(reference_.bounds, 60000, 8);
  const absl::Status unary = server.client().Intersect(rays).status();
  EXPECT_EQ(unary.code(), absl::StatusCode::kDeadlineExceeded) << unary;
  EXPECT_NE(unary.message().find("--request-timeout of 0.0001 s"), std::string::npos) << unary;
  size_t blocks = 0;
  const absl::Status streamed = server.client().IntersectBlocks(
      [&]() -> absl::StatusOr<std::span<const Ray>> {
        if (blocks++ == 200) return std::span<const Ray>();
        return std::span<const Ray>(rays);
      },
      [](std::span<const Hit>) { return absl::OkStatus(); });
  EXPECT_EQ(streamed.code(), absl::StatusCode::kDeadlineExceeded) << streamed;
  EXPECT_NE(streamed.message().find("--request-timeout of 0.0001 s"), std::string::npos)
      << streamed;
  ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  EXPECT_EQ(server.exit_code(), 0) << server.Logs();
}

// Answers of a server to a fixed ray set, through the client library.
std::vector<Hit> Answers(ServerProcess& server, const std::vector<Ray>& rays) {
  absl::StatusOr<std::vector<Hit>> hits = server.client().Intersect(rays);
  EXPECT_TRUE(hits.ok()) << hits.status();
  return hits.ok() ? *hits : std::vector<Hit>();
}

// mortar-partition --verify on `dir`: its exit status and output.
CommandResult VerifyCache(const std::string& dir) {
  std::vector<std::string> argv = MpiExec(2);
  argv.insert(argv.end(), {ToolPath("mortar-partition"), "--verify", dir});
  return RunCommand(argv);
}

// FORMATS.md §3.1 sha256: a flipped bit in a vertex, an index, a global id or a material id of
// a chunk file (all valid values still, but for the index perhaps) makes the server rebuild the
// cache, naming the file, though every prepared scene is there and no chunk file needs reading;
// mortar-partition --verify refuses the damaged directory and passes the rebuilt one.
void ExpectFlippedBytesRebuildTheCache(const ServerConfig& config, const std::string& work_dir,
                                       const std::vector<Ray>& rays,
                                       const std::vector<Hit>& first) {
  const std::string& cache = config.cache_dir;
  const CommandResult intact = VerifyCache(cache);
  ASSERT_EQ(intact.exit_code, 0) << intact.output;
  EXPECT_TRUE(Contains(intact.output, "intact")) << intact.output;
  std::vector<fs::path> chunk_files;
  for (const auto& e : fs::directory_iterator(cache)) {
    if (e.path().extension() == ".mchunk") chunk_files.push_back(e.path());
  }
  ASSERT_GE(chunk_files.size(), 4u);
  std::sort(chunk_files.begin(), chunk_files.end());
  const char* fields[] = {"vertex", "index", "global id", "material id"};
  for (int k = 0; k < 4; ++k) {
    SCOPED_TRACE(fields[k]);
    const fs::path damaged = chunk_files[k * (chunk_files.size() - 1) / 3];
    std::string bytes = ReadFileBytes(damaged.string());
    uint64_t nv = 0, nf = 0;
    std::memcpy(&nv, bytes.data() + 24, 8);
    std::memcpy(&nf, bytes.data() + 32, 8);
    const uint64_t at[] = {128 + 24 * (nv / 2) + 3, 128 + 24 * nv + 12 * (nf / 2),
                           128 + 24 * nv + 12 * nf + 8 * (nf / 2),
                           128 + 24 * nv + 20 * nf + 2 * (nf / 2)};
    ASSERT_LT(at[k], bytes.size());
    bytes[at[k]] = static_cast<char>(bytes[at[k]] ^ 1);
    WriteFileBytes(damaged.string(), bytes);
    const CommandResult refused = VerifyCache(cache);
    EXPECT_EQ(refused.exit_code, 1) << refused.output;
    EXPECT_TRUE(Contains(refused.output, damaged.string() + ": damaged: SHA-256"))
        << refused.output;

    ServerProcess server(config, work_dir);
    std::string error;
    ASSERT_TRUE(server.StartServing(error)) << error;
    const std::string log = server.Stdout() + server.Stderr();
    EXPECT_TRUE(Contains(log, damaged.string() + ": damaged: SHA-256")) << server.Logs();
    EXPECT_TRUE(Contains(log, "partitioning again")) << server.Logs();
    EXPECT_TRUE(Contains(log, "cache    wrote")) << server.Logs();
    const int64_t diff = FirstDifference(Answers(server, rays), first);
    EXPECT_EQ(diff, -1) << "ray " << diff << " differs after the cache was rebuilt";
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
    const CommandResult rebuilt = VerifyCache(cache);
    EXPECT_EQ(rebuilt.exit_code, 0) << rebuilt.output;
  }
}

TEST_F(ServerLifecycle, CacheIsWrittenReusedAtAnotherNpAndRebuiltWhenTheMeshChanges) {
  const int np = TestNp(), other_np = np % 3 + 1;
  const std::string cache = dir_.File("cache");
  const std::vector<Ray> rays = raycast::testing::LandscapeRays(reference_.bounds, 4000, 5);
  std::vector<Hit> first;
  std::string error;
  {
    ServerConfig config = Config(np);
    config.cache_dir = cache;
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    first = Answers(server, rays);
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
    EXPECT_EQ(server.exit_code(), 0);
    const std::string log = server.Stdout() + server.Stderr();
    EXPECT_TRUE(Contains(log, "cache    wrote")) << server.Logs();
    EXPECT_TRUE(Contains(log, "cached for")) << server.Logs();  // the halos, beside the chunks
    EXPECT_TRUE(Contains(log, "prepared scenes from the cache, wrote")) << server.Logs();
    EXPECT_FALSE(Contains(log, "cache, wrote 0")) << server.Logs();
  }
  ASSERT_TRUE(fs::exists(cache + "/manifest.json"));
  ExpectChunksConform(mesh_, cache);
  const auto written = fs::last_write_time(cache + "/manifest.json");
  {
    ServerConfig config = Config(other_np);
    config.cache_dir = cache;
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    const std::string log = server.Stdout() + server.Stderr();
    EXPECT_TRUE(Contains(log, "(cache " + cache + ")")) << server.Logs();
    EXPECT_FALSE(Contains(log, "partitioning again")) << server.Logs();
    // Every prepared scene is there: chunk files are only checked against their digests, and
    // halos are neither read nor exchanged.
    EXPECT_TRUE(Contains(log, "chunk files only checked (SHA-256")) << server.Logs();
    EXPECT_FALSE(Contains(log, "halo facets")) << server.Logs();
    EXPECT_FALSE(Contains(log, "offered")) << "the halos were exchanged again: " << server.Logs();
    EXPECT_TRUE(Contains(log, "prepared scenes from the cache, wrote 0")) << server.Logs();
    EXPECT_FALSE(Contains(log, "again")) << server.Logs();
    const std::vector<Hit> again = Answers(server, rays);
    const int64_t diff = FirstDifference(again, first);
    EXPECT_EQ(diff, -1) << "ray " << diff << " differs at np " << other_np << " from np " << np;
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  }
  EXPECT_EQ(fs::last_write_time(cache + "/manifest.json"), written) << "the cache was rewritten";
  {
    ServerConfig config = Config(np);
    config.cache_dir = cache;
    ExpectFlippedBytesRebuildTheCache(config, dir_.path(), rays, first);
  }

  // A damaged halo file or prepared scene is not used: the ranks exchange the halos again and
  // prepare that scene again, with the same answers.
  {
    std::vector<fs::path> halos, scenes;
    for (const auto& e : fs::directory_iterator(cache + "/halos")) halos.push_back(e.path());
    for (const auto& e : fs::directory_iterator(cache + "/scenes")) scenes.push_back(e.path());
    ASSERT_FALSE(halos.empty());
    ASSERT_EQ(scenes.size(), halos.size());
    std::sort(halos.begin(), halos.end());
    std::sort(scenes.begin(), scenes.end());
    fs::resize_file(halos[halos.size() / 2], fs::file_size(halos[halos.size() / 2]) - 1);
    fs::resize_file(scenes[0], fs::file_size(scenes[0]) - 8);
    ServerConfig config = Config(np);
    config.cache_dir = cache;
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    const std::string log = server.Stdout() + server.Stderr();
    EXPECT_TRUE(Contains(log, halos[halos.size() / 2].string())) << server.Logs();
    EXPECT_TRUE(Contains(log, "exchanging the halos again")) << server.Logs();
    EXPECT_TRUE(Contains(log, scenes[0].string() + ": offset")) << server.Logs();
    EXPECT_TRUE(Contains(log, "preparing it again")) << server.Logs();
    EXPECT_TRUE(Contains(log, "cached for")) << server.Logs();
    EXPECT_TRUE(Contains(log, "chunk files for 1 prepared scenes missing")) << server.Logs();
    const int64_t diff = FirstDifference(Answers(server, rays), first);
    EXPECT_EQ(diff, -1) << "ray " << diff << " differs after the halo exchange ran again";
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  }

  // A prepared scene missing and a chunk file damaged: the cache is not usable after all, and is
  // partitioned and written again, with the same answers.
  {
    std::vector<fs::path> chunk_files;
    for (const auto& e : fs::directory_iterator(cache)) {
      if (e.path().extension() == ".mchunk") chunk_files.push_back(e.path());
    }
    ASSERT_FALSE(chunk_files.empty());
    std::sort(chunk_files.begin(), chunk_files.end());
    const fs::path damaged = chunk_files.back();
    fs::resize_file(damaged, fs::file_size(damaged) - 4);
    fs::remove(fs::path(cache) / "scenes" / (damaged.filename().string() + ".scene"));
    ServerConfig config = Config(np);
    config.cache_dir = cache;
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    const std::string log = server.Stdout() + server.Stderr();
    EXPECT_TRUE(Contains(log, damaged.string())) << server.Logs();
    EXPECT_TRUE(Contains(log, "partitioning again")) << server.Logs();
    EXPECT_TRUE(Contains(log, "cache    wrote")) << server.Logs();
    const int64_t diff = FirstDifference(Answers(server, rays), first);
    EXPECT_EQ(diff, -1) << "ray " << diff << " differs after the cache was written again";
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  }

  // A version 1 chunk directory (the manifest says so; its chunk files are not even read) is
  // rebuilt as version 2, with a log line saying why.
  {
    std::string manifest = ReadFileBytes(cache + "/manifest.json");
    const size_t at = manifest.find("\"version\": 2");
    ASSERT_NE(at, std::string::npos) << manifest.substr(0, 400);
    manifest.replace(at, 12, "\"version\": 1");
    WriteFileBytes(cache + "/manifest.json", manifest);
    ServerConfig config = Config(np);
    config.cache_dir = cache;
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    const std::string log = server.Stdout() + server.Stderr();
    EXPECT_TRUE(Contains(log, "a version 1 chunk directory")) << server.Logs();
    EXPECT_TRUE(Contains(log, "partitioning again")) << server.Logs();
    EXPECT_TRUE(Contains(log, "cache    wrote")) << server.Logs();
    const int64_t diff = FirstDifference(Answers(server, rays), first);
    EXPECT_EQ(diff, -1) << "ray " << diff << " differs after the version 1 cache was rebuilt";
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  }
  ExpectChunksConform(mesh_, cache);

  // Same path, another landscape: the cache no longer matches and is rebuilt.
  LandscapeSpec changed = kSmall;
  changed.seed = 99;
  ASSERT_TRUE(WriteLandscape(changed, mesh_, error)) << error;
  absl::StatusOr<MeshReference> new_ref = LoadReference(mesh_);
  ASSERT_TRUE(new_ref.ok());
  {
    ServerConfig config = Config(np);
    config.cache_dir = cache;
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    const std::string log = server.Stdout() + server.Stderr();
    EXPECT_TRUE(Contains(log, "is not usable")) << server.Logs();
    EXPECT_TRUE(Contains(log, "differs")) << server.Logs();  // why: size or SHA-256
    EXPECT_TRUE(Contains(log, "cache    wrote")) << server.Logs();
    const std::vector<Hit> rebuilt = Answers(server, rays);
    const std::vector<Hit> ref = raycast::testing::ReferenceHits(*new_ref->tracer, rays);
    const raycast::testing::Agreement a =
        raycast::testing::Compare(rays, rebuilt, ref, 1e-3);
    EXPECT_LE(a.hit_mismatch, rays.size() / 1000) << raycast::testing::Describe(a);
    EXPECT_LE(a.facet_mismatch_far, rays.size() / 1000) << raycast::testing::Describe(a);
    EXPECT_NE(FirstDifference(rebuilt, first), -1) << "answers of the old mesh";
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  }
  ExpectChunksConform(mesh_, cache);
}

// A rank killed (SIGKILL) while mortar-query streams rays: the client gets UNAVAILABLE within 5 s
// and leaves no output file, mpirun exits non-zero, and a new start serves the same answers from
// the cache (what the supervisors do: systemd's Restart=on-failure, the Slurm script's loop).
TEST_F(ServerLifecycle, ARankKilledMidStreamFailsTheClientCleanlyAndARestartServesTheSame) {
  if (TestNp() < 2) GTEST_SKIP() << "needs a rank besides rank 0 to kill";
  const std::string cache = dir_.File("cache");
  const std::vector<Ray> rays = raycast::testing::LandscapeRays(reference_.bounds, 4000, 12);
  ServerConfig config = Config(TestNp());
  config.cache_dir = cache;
  std::string error;
  std::vector<Hit> before;
  {
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    before = Answers(server, rays);
    // Enough rays that the stream is still running when the rank dies.
    const std::string big = dir_.File("big.rays"), out = dir_.File("big.hits");
    ASSERT_TRUE(client::WriteAllRays(big, DownRays(reference_.bounds, 3000000, 5)).ok());
    const std::string log = dir_.File("query.log");
    const pid_t query = fork();
    ASSERT_GE(query, 0);
    if (query == 0) {
      std::freopen(log.c_str(), "w", stdout);
      std::freopen(log.c_str(), "a", stderr);
      const std::string tool = ToolPath("mortar-query");
      execl(tool.c_str(), tool.c_str(), "--server", server.address().c_str(),
            "--max-rays-per-message", "2000", "intersect", "--rays", big.c_str(), "--out",
            out.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    const std::vector<pid_t> ranks = server.RankPids();
    ASSERT_EQ(ranks.size(), static_cast<size_t>(TestNp()));
    pid_t victim = -1;
    for (pid_t p : ranks) {
      if (p != server.rank0_pid()) victim = p;
    }
    ASSERT_GT(victim, 0);
    int status = 0;
    ASSERT_EQ(waitpid(query, &status, WNOHANG), 0)
        << "mortar-query ended before the kill: " << ReadFileBytes(log);
    const auto killed = std::chrono::steady_clock::now();
    ASSERT_EQ(::kill(victim, SIGKILL), 0);
    pid_t done = 0;
    while ((done = waitpid(query, &status, WNOHANG)) == 0 &&
           std::chrono::steady_clock::now() - killed < std::chrono::seconds(30)) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
    if (done == 0) ::kill(query, SIGKILL), waitpid(query, &status, 0);
    const std::string said = ReadFileBytes(log);
    EXPECT_EQ(done, query) << "mortar-query still running 30 s after the kill: " << said;
    EXPECT_LT(seconds, 5.0) << said;
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 3)
        << "status " << status << ": " << said;
    EXPECT_TRUE(Contains(said, "UNAVAILABLE")) << said;
    EXPECT_FALSE(fs::exists(out)) << "a half-written output was left: " << said;
    EXPECT_TRUE(server.WaitForExit(30, error)) << error;
    EXPECT_NE(server.exit_code(), 0) << "mpirun exited 0 after a rank was killed";
    std::printf("[kill] mortar-query got UNAVAILABLE %.2f s after the kill; mpirun exited %d\n",
                seconds, server.exit_code());
  }
  ServerProcess again(config, dir_.path());
  ASSERT_TRUE(again.StartServing(error)) << error;
  EXPECT_TRUE(Contains(again.Stdout() + again.Stderr(), "(cache " + cache + ")")) << again.Logs();
  const int64_t diff = FirstDifference(Answers(again, rays), before);
  EXPECT_EQ(diff, -1) << "ray " << diff << " differs after the restart";
  ASSERT_TRUE(again.Stop(kStopTimeoutS, error)) << error;
}

// A cache that cannot be written (its folder's parent is a file; a full disk: a 64 KiB tmpfs when
// this test may mount one): the server serves from memory all the same, says it could not cache,
// and leaves nothing behind (no partial directory, no temporary one).
TEST_F(ServerLifecycle, ACacheThatCannotBeWrittenIsOnlyAWarning) {
  const std::vector<Ray> rays = raycast::testing::LandscapeRays(reference_.bounds, 2000, 21);
  const std::string blocker = dir_.File("a-file");
  WriteFileBytes(blocker, "not a directory\n");
  const std::string tiny = dir_.File("tiny");
  fs::create_directories(tiny);
  const bool mounted =
      geteuid() == 0 &&
      std::system(("mount -t tmpfs -o size=64k tmpfs " + tiny + " 2>/dev/null").c_str()) == 0;
  absl::Cleanup unmount = [&] {
    if (mounted) (void)std::system(("umount " + tiny + " 2>/dev/null").c_str());
  };
  std::vector<std::string> caches = {blocker + "/cache"};
  if (mounted) caches.push_back(tiny + "/cache");
  for (const std::string& cache : caches) {
    SCOPED_TRACE(cache);
    ServerConfig config = Config(TestNp());
    config.cache_dir = cache;
    ServerProcess server(config, dir_.path());
    std::string error;
    ASSERT_TRUE(server.StartServing(error)) << error;
    const std::string log = server.Stdout() + server.Stderr();
    EXPECT_TRUE(Contains(log, "cache    not written: ")) << server.Logs();
    EXPECT_TRUE(Contains(log, "partitioned in memory")) << server.Logs();
    const std::vector<Hit> hits = Answers(server, rays);
    const raycast::testing::Agreement a = raycast::testing::Compare(
        rays, hits, raycast::testing::ReferenceHits(*reference_.tracer, rays), 1e-3);
    EXPECT_LE(a.hit_mismatch, rays.size() / 1000) << raycast::testing::Describe(a);
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  }
  if (mounted) {
    std::vector<std::string> left;
    for (const auto& e : fs::directory_iterator(tiny)) left.push_back(e.path().string());
    EXPECT_TRUE(left.empty()) << "left on the full disk: " << left[0];
  } else {
    std::printf("[cache] the full-disk case skipped: cannot mount a tmpfs here (needs root)\n");
  }
}

// --- Start-up failures: mpiexec ends non-zero, soon, with a message ---

CommandResult StartExpectingFailure(const std::vector<std::string>& args) {
  std::vector<std::string> argv = MpiExec(TestNp());
  argv.push_back(ToolPath("mortard"));
  argv.insert(argv.end(), args.begin(), args.end());
  return RunCommand(argv, 60);
}

TEST_F(ServerLifecycle, MissingMeshFailsOnAllRanks) {
  const CommandResult r = StartExpectingFailure(
      {"--mesh", dir_.File("nope.mesh"), "--listen", "127.0.0.1:0"});
  EXPECT_FALSE(r.timed_out) << r.output;
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "nope.mesh")) << r.output;
}

TEST_F(ServerLifecycle, TruncatedMeshFailsOnAllRanks) {
  const std::string bad = dir_.File("truncated.mesh");
  const std::string bytes = ReadFileBytes(mesh_);
  WriteFileBytes(bad, bytes.substr(0, bytes.size() / 2));
  const CommandResult r = StartExpectingFailure({"--mesh", bad, "--listen", "127.0.0.1:0"});
  EXPECT_FALSE(r.timed_out) << r.output;
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "truncated.mesh")) << r.output;
}

TEST_F(ServerLifecycle, PortInUseFailsOnAllRanks) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(fd, 1), 0);
  socklen_t len = sizeof addr;
  ASSERT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  const std::string listen = "127.0.0.1:" + std::to_string(ntohs(addr.sin_port));
  const CommandResult r = StartExpectingFailure({"--mesh", mesh_, "--listen", listen});
  ::close(fd);
  EXPECT_FALSE(r.timed_out) << r.output;
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, listen)) << r.output;
  EXPECT_FALSE(Contains(r.output, "mortard: listening on")) << r.output;
}

}  // namespace
}  // namespace mortar::testing
