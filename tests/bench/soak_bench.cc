// The soak benchmark (tests/bench/soak.sh MINUTES; it prints figures and is not a test): 8
// clients mixing Intersect, Occluded, both streams, cancelled streams and expired deadlines
// against a 2-rank mortard for MINUTES. Reports calls and errors by code, p50 and p99 latency by
// kind, rank 0's RSS every 10 s, and checks a sample of rays every 10 s: bit for bit the answers
// of the first sample, which agree with the f64 reference. The goal, and its exit status (1 when
// missed): no unexpected error, every sample equal, rank 0's RSS over the last half of the run
// growing by at most 1 % (a plateau), and never above the bound the README states: its RSS once
// loaded plus k bytes for each ray --max-inflight-rays lets it hold.
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <map>
#include <mutex>
#include <random>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "CLI/CLI.hpp"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"

namespace mortar::testing {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kMiB = 1048576.0;

// The goal's numbers. k: rank 0's bytes a ray it may hold beyond its RSS once loaded, at np 2,
// above what capped soaks measured (docs/benchmarks.md, Soak).
constexpr double kMaxLastHalfGrowth = 0.01;
constexpr double kDefaultBytesPerRay = 700;
constexpr uint64_t kMortardMaxInflightRays = uint64_t{1} << 24;  // mortard's default

enum Kind { kUnaryIntersect, kUnaryOccluded, kStreamIntersect, kStreamOccluded, kCancel, kLate };
const char* kKindNames[] = {"intersect",       "occluded",         "intersect stream",
                            "occluded stream", "cancelled stream", "expired deadline"};

struct Settings {
  double minutes = 30;
  int clients = 8, np = 2;
  uint64_t max_inflight_rays = kMortardMaxInflightRays;
  double bytes_per_ray = kDefaultBytesPerRay;
  std::vector<std::string> server_args;
};

struct Tally {
  std::mutex mu;
  std::map<std::string, uint64_t> codes;  // "kind: CODE" -> calls
  std::vector<std::vector<double>> latency = std::vector<std::vector<double>>(6);
  uint64_t unexpected = 0;
  std::string first_unexpected;
};

struct Sample {
  double seconds;
  uint64_t rss;
};

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * v.size()))];
}

// Whether a call's outcome is one its kind expects. A call with a 2 ms deadline may still make it
// on an idle server, and under a binding --max-inflight-rays the server refuses it at once
// (RESOURCE_EXHAUSTED) when room would not come before its deadline; a cancelled stream ends
// ABORTED by the client's own sink.
bool Expected(Kind kind, const absl::Status& st) {
  if (st.ok()) return kind != kCancel;
  if (kind == kCancel) return st.code() == absl::StatusCode::kAborted;
  if (kind == kLate) {
    return st.code() == absl::StatusCode::kDeadlineExceeded ||
           st.code() == absl::StatusCode::kResourceExhausted;
  }
  return false;
}

// One client's loop of random calls from `pool` until `stop`.
void ClientLoop(int c, ServerProcess& server, const std::vector<Ray>& pool,
                const std::atomic<bool>& stop, Tally& tally) {
  std::mt19937_64 rng(1000 + c);
  std::unique_ptr<client::Client> quick = server.Connect(60, 4096);
  std::unique_ptr<client::Client> late = server.Connect(0.002, 4096);
  while (!stop.load()) {
    const Kind kind = static_cast<Kind>(rng() % 6);
    const size_t n =
        kind == kUnaryIntersect || kind == kUnaryOccluded ? 1 + rng() % 4000 : 20000 + rng() % 40000;
    const size_t at = rng() % (pool.size() - n);
    const std::span<const Ray> rays(pool.data() + at, n);
    const auto t0 = Clock::now();
    absl::Status st;
    if (kind == kUnaryIntersect || kind == kStreamIntersect) {
      st = quick->Intersect(rays).status();
    } else if (kind == kUnaryOccluded || kind == kStreamOccluded) {
      st = quick->Occluded(rays).status();
    } else if (kind == kCancel) {
      // The sink refuses the second answer: the client cancels the stream.
      int answers = 0;
      size_t given = 0;
      st = quick->IntersectBlocks(
          [&]() -> absl::StatusOr<std::span<const Ray>> {
            if (given >= n) return std::span<const Ray>();
            const size_t k = std::min<size_t>(4096, n - given);
            given += k;
            return rays.subspan(given - k, k);
          },
          [&](std::span<const Hit>) {
            return ++answers < 2 ? absl::OkStatus() : absl::AbortedError("soak: cancelled");
          });
    } else {
      st = late->Intersect(rays).status();
    }
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    std::lock_guard<std::mutex> lock(tally.mu);
    tally.codes[std::string(kKindNames[kind]) + ": " +
                (st.ok() ? "OK" : absl::StatusCodeToString(st.code()))] += 1;
    tally.latency[kind].push_back(ms);
    if (!Expected(kind, st) && tally.unexpected++ == 0) tally.first_unexpected = st.ToString();
  }
}

void PrintCalls(const Settings& s, Tally& tally) {
  uint64_t calls = 0;
  for (const auto& [code, count] : tally.codes) calls += count;
  std::printf("soak: %.1f minutes, %d clients, %d ranks: %llu calls\n", s.minutes, s.clients, s.np,
              static_cast<unsigned long long>(calls));
  for (const auto& [code, count] : tally.codes) {
    std::printf("  %-40s %llu\n", code.c_str(), static_cast<unsigned long long>(count));
  }
  for (int k = 0; k < 6; ++k) {
    std::printf("  latency %-18s p50 %8.2f ms  p99 %8.2f ms  (%zu calls)\n", kKindNames[k],
                Percentile(tally.latency[k], 0.5), Percentile(tally.latency[k], 0.99),
                tally.latency[k].size());
  }
}

// The growth over the last half: the highest sample from half time on against the one at half
// time. A plateau grows by nothing there, whatever the first minutes did.
double PrintGrowth(const std::vector<Sample>& rss, double minutes) {
  const auto half = std::find_if(rss.begin(), rss.end(),
                                 [&](const Sample& p) { return p.seconds >= minutes * 30; });
  if (half == rss.end() || half->rss == 0) return 0;
  uint64_t highest = 0;
  for (auto it = half; it != rss.end(); ++it) highest = std::max(highest, it->rss);
  const auto minute = std::find_if(rss.begin(), rss.end(),
                                   [](const Sample& p) { return p.seconds >= 60; });
  const double growth = double(highest) / double(half->rss) - 1;
  std::printf(
      "soak: rank 0 RSS at 1 min %.1f MiB, at half time (%.1f min) %.1f MiB, at the end %.1f MiB; "
      "highest from half time on %.1f MiB: growth over the last half %.2f %% (goal <= %.0f %%)\n",
      minute != rss.end() ? minute->rss / kMiB : 0.0, half->seconds / 60, half->rss / kMiB,
      rss.back().rss / kMiB, highest / kMiB, 100 * growth, 100 * kMaxLastHalfGrowth);
  return growth;
}

// Rank 0's own view of its heap (server/startup/heap_trimmer.h logs it a minute in, every 10
// minutes and at stop): a heap in use that grows would be a leak; free memory that grows, the
// allocator.
// Returns the most rays in flight at once over the run (the stop line), 0 if not logged.
uint64_t PrintHeapLines(const std::string& logs) {
  static const std::regex kHeap(
      R"((\d\d:\d\d:\d\d)\S* info (?:memory   RSS [0-9.]+ MiB; |stopped; rays in flight peaked at (\d+).*; )heap ([0-9.]+) MiB in use, ([0-9.]+) MiB free(?:; rays in flight (\d+), at most (\d+))?)");
  uint64_t peak = 0;
  for (auto it = std::sregex_iterator(logs.begin(), logs.end(), kHeap);
       it != std::sregex_iterator(); ++it) {
    const std::smatch& m = *it;
    const std::string most = m[2].matched ? m[2].str() : m[6].str();
    if (m[2].matched) peak = std::stoull(m[2].str());
    std::printf("soak: rank 0 at %s: heap %s MiB in use, %s MiB free; rays in flight %s, at most %s\n",
                m[1].str().c_str(), m[3].str().c_str(), m[4].str().c_str(),
                m[5].matched ? m[5].str().c_str() : "-", most.empty() ? "-" : most.c_str());
  }
  return peak;
}

// The bound: rank 0's highest RSS against its RSS once loaded plus k a ray of the cap. Also the
// bytes a ray it took at the most rays it held, the figure k is fitted from.
bool PrintBound(const Settings& s, uint64_t loaded, uint64_t highest, uint64_t peak_rays) {
  const double bound = double(loaded) + s.bytes_per_ray * double(s.max_inflight_rays);
  std::printf(
      "soak: rank 0 RSS once loaded %.1f MiB, highest %.1f MiB; bound %.1f MiB (loaded + %.0f B "
      "x --max-inflight-rays %llu): %s\n",
      loaded / kMiB, highest / kMiB, bound / kMiB, s.bytes_per_ray,
      static_cast<unsigned long long>(s.max_inflight_rays),
      double(highest) <= bound ? "within" : "EXCEEDED");
  if (peak_rays > 0 && highest > loaded) {
    std::printf("soak: at most %llu rays in flight: %.0f B a ray above the loaded RSS\n",
                static_cast<unsigned long long>(peak_rays), double(highest - loaded) / peak_rays);
  }
  return double(highest) <= bound;
}

int Run(int argc, char** argv) {
  Settings s;
  CLI::App app{"mortard soak: mixed calls from many clients for a long time"};
  app.add_option("--minutes", s.minutes)->capture_default_str();
  app.add_option("--clients", s.clients)->capture_default_str();
  app.add_option("--np", s.np)->capture_default_str();
  app.add_option("--max-inflight-rays", s.max_inflight_rays, "Passed to mortard; the bound's cap")
      ->capture_default_str();
  app.add_option("--bytes-per-ray", s.bytes_per_ray, "k of the bound (docs/benchmarks.md, Soak)")
      ->capture_default_str();
  app.add_option("--server-arg", s.server_args, "An option for mortard (repeat for each word)");
  CLI11_PARSE(app, argc, argv);

  TempDir dir;
  const std::string mesh = dir.File("soak.mesh");
  std::string error;
  if (!WriteLandscape({120, 1, 1, 1.0, {500000, 4000000, 100}, 7}, mesh, error)) {
    std::fprintf(stderr, "soak: %s\n", error.c_str());
    return 2;
  }
  absl::StatusOr<MeshReference> ref = LoadReference(mesh);
  if (!ref.ok()) return 2;
  ServerConfig config;
  config.np = s.np;
  config.mesh = mesh;
  config.min_facets_per_chunk = 4000;
  config.extra_args = {"--max-inflight-rays", std::to_string(s.max_inflight_rays)};
  config.extra_args.insert(config.extra_args.end(), s.server_args.begin(), s.server_args.end());
  ServerProcess server(config, dir.path());
  if (!server.StartServing(error)) {
    std::fprintf(stderr, "soak: %s\n", error.c_str());
    return 2;
  }
  absl::StatusOr<v1::SceneInfo> info = server.client().GetSceneInfo();
  if (!info.ok() || info->rank_summaries_size() == 0) return 2;
  const uint64_t loaded = info->rank_summaries(0).rss_bytes();
  // The load's own peak (partition, halos, BVH builds), which serving may stay under.
  const uint64_t loading_peak = ProcStatusBytes(server.rank0_pid(), "VmHWM:");
  const std::vector<Ray> pool = raycast::testing::LandscapeRays(ref->bounds, 200000, 1);
  const std::vector<Ray> sample(pool.begin(), pool.begin() + 5000);
  const std::vector<Hit> reference = raycast::testing::ReferenceHits(*ref->tracer, sample);
  absl::StatusOr<std::vector<Hit>> first = server.client().Intersect(sample);
  if (!first.ok()) return 2;
  const raycast::testing::Agreement a = raycast::testing::Compare(sample, *first, reference, 1e-3);
  std::printf("soak: sample of %zu rays against the f64 reference: %s\n", sample.size(),
              raycast::testing::Describe(a).c_str());

  Tally tally;
  std::atomic<bool> stop{false};
  std::vector<std::thread> threads;
  for (int c = 0; c < s.clients; ++c) {
    threads.emplace_back([&, c] { ClientLoop(c, server, pool, stop, tally); });
  }
  const auto start = Clock::now();
  std::vector<Sample> rss;
  uint64_t differing = 0, sample_errors = 0;
  while (std::chrono::duration<double>(Clock::now() - start).count() < s.minutes * 60) {
    std::this_thread::sleep_for(std::chrono::seconds(10));
    const double t = std::chrono::duration<double>(Clock::now() - start).count();
    rss.push_back({t, ProcStatusBytes(server.rank0_pid(), "VmRSS:")});
    absl::StatusOr<std::vector<Hit>> again = server.client().Intersect(sample);
    // A sample call that fails (under a binding --max-inflight-rays it may wait past its
    // deadline) says nothing of the answers; it is counted apart, and it misses the goal too.
    const int64_t diff = again.ok() ? FirstDifference(*again, *first) : -1;
    if (diff != -1) ++differing;
    if (!again.ok()) ++sample_errors;
    // Threads: the status line counts them as a plain number ("Threads:\t17"), read as KiB.
    std::printf(
        "soak: %6.0f s  rank 0 RSS %7.1f MiB (anon %.1f)  threads %llu  sample %s\n", t,
        rss.back().rss / kMiB, ProcStatusBytes(server.rank0_pid(), "RssAnon:") / kMiB,
        static_cast<unsigned long long>(ProcStatusBytes(server.rank0_pid(), "Threads:") / 1024),
        !again.ok() ? ("FAILED: " + again.status().ToString()).c_str()
        : diff == -1 ? "equal"
                     : "DIFFERS");
    std::fflush(stdout);
  }
  stop.store(true);
  for (std::thread& th : threads) th.join();
  // Between samples too: the kernel's high-water mark, taken before the server stops.
  const uint64_t highest = ProcStatusBytes(server.rank0_pid(), "VmHWM:");

  PrintCalls(s, tally);
  const double growth = PrintGrowth(rss, s.minutes);
  std::printf("soak: unexpected errors %llu%s%s; samples differing %llu, failed %llu\n",
              static_cast<unsigned long long>(tally.unexpected),
              tally.unexpected ? ", first: " : "", tally.first_unexpected.c_str(),
              static_cast<unsigned long long>(differing),
              static_cast<unsigned long long>(sample_errors));
  if (!server.Stop(120, error)) std::fprintf(stderr, "soak: %s\n", error.c_str());
  const uint64_t peak_rays = PrintHeapLines(server.Stdout() + server.Stderr());
  std::printf("soak: rank 0 RSS highest while loading %.1f MiB, over the run %.1f MiB%s\n",
              loading_peak / kMiB, highest / kMiB,
              highest > loading_peak ? "" : " (the load's peak: serving stayed under it)");
  const bool bounded = PrintBound(s, loaded, highest, peak_rays);
  const bool met = tally.unexpected == 0 && differing == 0 && sample_errors == 0 &&
                   growth <= kMaxLastHalfGrowth && bounded;
  std::printf("soak: goal %s\n", met ? "met" : "NOT met");
  return met ? 0 : 1;
}

}  // namespace
}  // namespace mortar::testing

int main(int argc, char** argv) { return mortar::testing::Run(argc, argv); }
