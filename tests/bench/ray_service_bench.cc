// Benchmark, not a test: ray throughput of mortard (under mpiexec, driven through
// mortar::client::Client) against the same rays traced in this process on one whole-mesh
// ChunkScene by as many threads as the service has in total. Two ray sets: coherent
// pinhole-camera rays in scanline order, and incoherent cosine-weighted hemisphere rays from facet
// centroids. Every timed service run is paired with a baseline run just before it, so both see
// the machine in the same state (shared VMs drift by tens of per cent within minutes); the ratio
// is the median of the pairs' ratios. Prints Mrays/s (medians of --repeat), the server's
// statistics, server-side against client wall seconds, and the agreement of the service's hits
// with the baseline's. Run it through tests/bench/ray_service_bench.sh, which generates and caches
// the mesh.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/client.h"
#include "client/rpc_messages.h"
#include "mesh/mesh_reader.h"
#include "raycast/chunk_scene.h"
#include "tests/bench/bench_rays.h"
#include "tests/client/fake_ray_service.h"
#include "tests/raycast/raycast_test_util.h"
#include "tests/server/server_process.h"

namespace mortar::bench {
namespace {

using Clock = std::chrono::steady_clock;

struct Options {
  std::string mesh;
  std::string work_dir = "/tmp/mortar-ray-service-bench";
  std::string cache_dir;  // empty: mortard partitions in memory at every start
  size_t rays = 1000000;
  std::vector<int> ranks = {1, 2};
  int repeat = 3;
  int threads = 0;  // total over all ranks; 0: this machine's cores
  uint64_t seed = 17;
  uint64_t rays_per_message = 0;  // 0: the client's own choice (from SceneInfo)
  int max_in_flight = 4;
  uint32_t camera_rows = 0;  // TraceCamera's rows_per_message (0: the server's default band)
  uint64_t min_facets_per_chunk = 0;  // 0: mortard's default
  double camera_distance = 2000;      // metres from the landscape centre
  bool profile = false;
  bool transport_floor = true;
  std::vector<std::string> server_args;  // passed on to mortard, e.g. --no-seam-test
  std::vector<std::string> sets = {"camera", "hemisphere", "frame"};  // which ray sets to run
  std::vector<std::string> hit_fields;  // the service runs' RayBatch.hit_fields (empty: all)
  uint32_t hit_field_mask = kAllHitFields;
  std::vector<uint32_t> all_hits;  // IntersectAll rows at these max_hits (none: no rows)
};

double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0 : n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string Uptime() {
  std::FILE* f = std::fopen("/proc/loadavg", "r");
  char buf[128] = {0};
  if (f != nullptr) {
    if (std::fgets(buf, sizeof(buf), f) == nullptr) buf[0] = 0;
    std::fclose(f);
  }
  std::string s(buf);
  while (!s.empty() && s.back() == '\n') s.pop_back();
  return s;
}

struct RaySet {
  const char* name;
  std::vector<Ray> rays;
  std::optional<CameraSpec> camera;  // "frame": the camera whose pixels `rays` are
  std::vector<Hit> baseline;
  std::vector<uint8_t> baseline_occluded;
  double baseline_mrays = 0, baseline_occluded_mrays = 0;
};

// The single-process baseline: blocks of 256 rays handed out to `threads` std::threads (not TBB:
// the service's child process inherits the scene through fork, where TBB's workers do not
// survive). Returns the seconds of one pass.
class Baseline {
 public:
  Baseline(const raycast::ChunkScene& scene, int threads) : scene_(scene), threads_(threads) {}

  double Intersect(const std::vector<Ray>& rays, std::vector<Hit>& hits) const {
    hits.resize(rays.size());
    return Time(rays.size(), [&](size_t first, size_t count) {
      return scene_.Intersect(&rays[first], count, &hits[first]);
    });
  }
  double Occluded(const std::vector<Ray>& rays, std::vector<uint8_t>& occluded) const {
    occluded.resize(rays.size());
    return Time(rays.size(), [&](size_t first, size_t count) {
      return scene_.Occluded(&rays[first], count, &occluded[first]);
    });
  }

 private:
  double Time(size_t n, const std::function<void(size_t, size_t)>& trace) const {
    constexpr size_t kBlock = 256;
    const size_t blocks = (n + kBlock - 1) / kBlock;
    std::atomic<size_t> next{0};
    const auto t0 = Clock::now();
    std::vector<std::thread> workers;
    for (int t = 0; t < threads_; ++t) {
      workers.emplace_back([&] {
        for (size_t b; (b = next.fetch_add(1)) < blocks;) {
          const size_t first = kBlock * b;
          trace(first, std::min(kBlock, n - first));
        }
      });
    }
    for (std::thread& w : workers) w.join();
    return Seconds(t0);
  }

  const raycast::ChunkScene& scene_;
  const int threads_;
};

// Median Mrays/s of `repeat` timed baseline passes after one untimed warm-up.
template <class Pass>
double MedianMrays(size_t rays, int repeat, const Pass& pass) {
  if (pass() < 0) return 0;
  std::vector<double> rates;
  for (int i = 0; i < repeat; ++i) {
    const double s = pass();
    if (s < 0) return 0;
    rates.push_back(double(rays) / s / 1e6);
  }
  return Median(rates);
}

struct ServiceRow {
  std::string set;
  int np = 0, threads_per_rank = 0;
  double mrays = 0, baseline_mrays = 0;  // medians over the runs
  double ratio = 0;                       // median of each run's ratio to its paired baseline
  double visits = 0, candidates = 0;
  uint64_t rounds = 0, messages = 0;
  double server_s = 0, wall_s = 0;  // of the median run
  std::string agreement;
  std::string runs;  // every timed run's wall seconds, in order
};

std::string WallList(const std::vector<double>& walls) {
  std::string s;
  for (double w : walls) s += (s.empty() ? "" : " ") + std::to_string(w).substr(0, 5);
  return s;
}

// Client-side cost of one set's messages without the network: RayBatch packing, its
// serialisation (gRPC's send) and parsing (the server's receive), and the same for the answers
// (HitBatch built from `hits` as the server encodes it) plus the client's DecodeHits.
void Profile(const std::vector<Ray>& rays, const std::vector<Hit>& hits,
             uint64_t per_message) {
  double encode = 0, serialize = 0, parse = 0, answer_serialize = 0, answer_decode = 0;
  uint64_t request_bytes = 0, answer_bytes = 0, messages = 0;
  bool given = false;
  const client::RaySource next = [&]() -> absl::StatusOr<std::span<const Ray>> {
    if (given) return std::span<const Ray>();
    given = true;
    return std::span<const Ray>(rays);
  };
  client::MessageSource source(next, per_message);
  uint64_t first = 0;
  for (;;) {
    v1::RayBatch batch;
    auto t0 = Clock::now();
    absl::StatusOr<uint64_t> n = source.Next(batch);
    encode += Seconds(t0);
    if (!n.ok() || *n == 0) break;
    t0 = Clock::now();
    std::string wire = batch.SerializeAsString();
    serialize += Seconds(t0);
    request_bytes += wire.size();
    v1::RayBatch received;
    t0 = Clock::now();
    (void)received.ParseFromString(wire);
    parse += Seconds(t0);

    v1::HitBatch answer;
    for (uint64_t i = first; i < first + *n; ++i) {
      const Hit& h = hits[i];
      answer.add_t(h.t);
      answer.add_facet(h.facet);
      answer.add_u(h.u);
      answer.add_v(h.v);
      for (int k = 0; k < 3; ++k) answer.add_normals(h.normal[k]);
    }
    t0 = Clock::now();
    std::string answer_wire = answer.SerializeAsString();
    answer_serialize += Seconds(t0);
    answer_bytes += answer_wire.size();
    t0 = Clock::now();
    v1::HitBatch got;
    (void)got.ParseFromString(answer_wire);
    absl::StatusOr<std::vector<Hit>> decoded =
        client::DecodeHits(got, client::MessageInfo{messages, first, *n});
    answer_decode += Seconds(t0);
    first += *n;
    ++messages;
  }
  std::printf(
      "    profile: %llu msgs, %.1f MiB rays + %.1f MiB hits; single-threaded s: pack %.3f, "
      "serialise %.3f, parse %.3f | hits serialise %.3f, parse+DecodeHits %.3f\n",
      static_cast<unsigned long long>(messages), request_bytes / 1048576.0,
      answer_bytes / 1048576.0, encode, serialize, parse, answer_serialize, answer_decode);
}

std::string AgreementText(const std::vector<Ray>& rays, const std::vector<Hit>& hits,
                          const std::vector<Hit>& reference) {
  const raycast::testing::Agreement a = raycast::testing::Compare(rays, hits, reference, 1e-3);
  char buf[160];
  std::snprintf(
      buf, sizeof(buf), "hit %.4f%% facet %.4f%% (far %zu)",
      100.0 * double(a.rays - a.hit_mismatch) / double(std::max<size_t>(1, a.rays)),
      100.0 * double(a.both_hit - a.facet_mismatch) / double(std::max<size_t>(1, a.both_hit)),
      a.facet_mismatch_far);
  return buf;
}

std::string OcclusionAgreement(const std::vector<uint8_t>& got, const std::vector<uint8_t>& want) {
  size_t same = 0;
  for (size_t i = 0; i < got.size() && i < want.size(); ++i) same += got[i] == want[i];
  char buf[64];
  std::snprintf(buf, sizeof(buf), "occluded %.4f%%",
                100.0 * double(same) / double(std::max<size_t>(1, want.size())));
  return got.size() == want.size() ? buf : "WRONG SIZE";
}

// Starts mortard at `np` ranks, times both sets and the occlusion query, stops it with SIGTERM.
// A client with the benchmark's message size and messages in flight.
absl::StatusOr<std::unique_ptr<client::Client>> Connect(const Options& o, const std::string& target,
                                                        uint32_t hit_fields = kAllHitFields) {
  client::ClientOptions co;
  co.hit_fields = hit_fields;
  co.target = target;
  co.max_rays_per_message = o.rays_per_message;
  co.max_in_flight = o.max_in_flight;
  return client::Client::Connect(co);
}

bool RunService(const Options& o, int np, int threads, const Baseline& baseline,
                std::vector<RaySet>& sets, std::vector<ServiceRow>& rows) {
  testing::ServerConfig config;
  config.np = np;
  config.mesh = o.mesh;
  config.cache_dir = o.cache_dir;
  config.start_timeout_s = 180;
  if (o.min_facets_per_chunk > 0)
    config.min_facets_per_chunk = o.min_facets_per_chunk;
  else
    config.min_facets_per_chunk = 100000;  // mortard's own default
  const int per_rank = std::max(1, threads / np);
  config.extra_args = {"--threads", std::to_string(per_rank), "--quiet"};
  config.extra_args.insert(config.extra_args.end(), o.server_args.begin(), o.server_args.end());
  testing::ServerProcess server(config, o.work_dir);
  std::string error;
  const auto t0 = Clock::now();
  if (!server.StartServing(error)) {
    std::fprintf(stderr, "np %d: %s\n", np, error.c_str());
    return false;
  }
  std::printf("np %d: serving after %.1f s (%d threads/rank)\n", np, Seconds(t0), per_rank);
  absl::StatusOr<std::unique_ptr<client::Client>> made =
      Connect(o, server.address(), o.hit_field_mask);
  if (!made.ok()) {
    std::fprintf(stderr, "connect: %s\n", made.status().ToString().c_str());
    return false;
  }
  client::Client& c = **made;
  absl::StatusOr<uint64_t> per_message = c.RaysPerMessage();
  if (!per_message.ok()) return false;

  struct Run {
    double wall, baseline, server;  // seconds: service call, its paired baseline pass, server side
    v1::TraceStats stats;
  };
  // `repeat` timed pairs after one untimed warm-up pair: a baseline pass, then the service call.
  auto time_pairs = [&](const std::function<double()>& baseline_pass,
                        const std::function<absl::Status()>& call,
                        const char* what) -> std::optional<std::vector<Run>> {
    std::vector<Run> runs;
    for (int i = 0; i <= o.repeat; ++i) {
      const double b = baseline_pass();
      const auto s0 = Clock::now();
      const absl::Status got = call();
      const double wall = Seconds(s0);
      if (!got.ok() || b < 0) {
        std::fprintf(stderr, "np %d %s: %s\n", np, what,
                     got.ok() ? "baseline trace failed" : got.ToString().c_str());
        return std::nullopt;
      }
      if (i > 0) runs.push_back({wall, b, c.last_stats().server_seconds(), c.last_stats()});
    }
    return runs;
  };
  // The row of the median service run; mrays, baseline and ratio are medians of their own.
  auto make_row = [&](const std::string& name, size_t n, const std::vector<Run>& runs) {
    std::vector<double> walls, baselines, ratios;
    for (const Run& r : runs) {
      walls.push_back(r.wall);
      baselines.push_back(r.baseline);
      ratios.push_back(r.baseline / r.wall);
    }
    std::vector<Run> sorted = runs;
    std::sort(sorted.begin(), sorted.end(),
              [](const Run& a, const Run& b) { return a.wall < b.wall; });
    const Run& med = sorted[sorted.size() / 2];
    ServiceRow row;
    row.set = name;
    row.np = np;
    row.threads_per_rank = per_rank;
    row.mrays = double(n) / Median(walls) / 1e6;
    row.baseline_mrays = double(n) / Median(baselines) / 1e6;
    row.ratio = Median(ratios);
    row.visits = double(med.stats.chunk_visits()) / double(n);
    row.candidates = double(med.stats.chunk_candidates()) / double(n);
    row.rounds = med.stats.rounds();
    row.messages = (n + *per_message - 1) / *per_message;
    row.server_s = med.server;
    row.wall_s = med.wall;
    row.runs = WallList(walls);
    return row;
  };

  bool ok = true;
  std::vector<Hit> baseline_hits;
  std::vector<uint8_t> baseline_occluded;
  for (RaySet& set : sets) {
    const size_t n = set.rays.size();
    const std::span<const Ray> all(set.rays);
    if (!c.Intersect(all.first(std::min<size_t>(n, 20000))).ok()) return false;  // warm-up
    // One answer buffer for every run, as a caller tracing frame after frame keeps its own.
    std::vector<Hit> hits(n);
    const std::optional<std::vector<Run>> runs =
        time_pairs([&] { return baseline.Intersect(set.rays, baseline_hits); },
                   [&] { return c.IntersectInto(all, hits); }, set.name);
    if (!runs) return false;
    ServiceRow row = make_row(set.name, n, *runs);
    row.agreement = AgreementText(set.rays, hits, set.baseline);
    rows.push_back(row);
    if (o.profile) Profile(set.rays, hits, *per_message);

    // Every hit (IntersectAll) of the same rays, against the closest-hit baseline.
    for (const uint32_t k : o.all_hits) {
      absl::StatusOr<client::MultiHits> multi;
      const std::optional<std::vector<Run>> all_runs =
          time_pairs([&] { return baseline.Intersect(set.rays, baseline_hits); },
                     [&] {
                       multi = c.IntersectAll(all, k);
                       return multi.status();
                     },
                     "all-hits");
      if (!all_runs || !multi.ok()) return false;
      ServiceRow arow = make_row(absl::StrCat(set.name, "-all", k), n, *all_runs);
      const auto more = std::count(multi->more.begin(), multi->more.end(), uint8_t{1});
      arow.agreement =
          absl::StrFormat("%.3f hits a ray, %.2f %% with more",
                          double(multi->hits.size()) / double(n), 100.0 * double(more) / double(n));
      rows.push_back(arow);
    }

    if (set.camera) {  // the same frame made on the server (TraceCamera), all fields and t,facet
      rows.back().set = "frame-rays";
      // time_pairs reads `c`'s statistics; TraceCamera calls' are their own client's (the last
      // run's, for all).
      auto with_stats_of = [](std::vector<Run> calls, const client::Client& client) {
        for (Run& r : calls) {
          r.stats = client.last_stats();
          r.server = client.last_stats().server_seconds();
        }
        return calls;
      };
      for (const bool two : {false, true}) {
        absl::StatusOr<std::unique_ptr<client::Client>> frame_client =
            Connect(o, server.address(), two ? kHitT | kHitFacet : o.hit_field_mask);
        if (!frame_client.ok()) return false;
        client::Client& fc = **frame_client;
        std::vector<Hit> frame(n);
        if (!fc.TraceCamera(*set.camera, frame, o.camera_rows).ok()) return false;  // warm-up
        const std::optional<std::vector<Run>> frame_runs =
            time_pairs([&] { return baseline.Intersect(set.rays, baseline_hits); },
                       [&] { return fc.TraceCamera(*set.camera, frame, o.camera_rows); }, "frame");
        if (!frame_runs) return false;
        ServiceRow frow = make_row(two ? "frame-tf" : "frame", n, with_stats_of(*frame_runs, fc));
        if (!two) frow.agreement = AgreementText(set.rays, frame, set.baseline);
        frow.messages = 0;  // one request; the answer's bands
        rows.push_back(frow);
      }
      // The floor of TraceCamera on this server: the same frame, t,facet, with the camera turned
      // to the sky so that no ray meets a chunk box. Generating, routing, encoding, streaming and
      // decoding it is all the service does for a frame besides tracing.
      CameraSpec sky = *set.camera;
      for (int a = 0; a < 3; ++a) sky.look_at[a] = 2 * sky.eye[a] - set.camera->look_at[a];
      absl::StatusOr<std::unique_ptr<client::Client>> sky_client =
          Connect(o, server.address(), kHitT | kHitFacet);
      if (!sky_client.ok()) return false;
      std::vector<Hit> frame(n);
      if (!(**sky_client).TraceCamera(sky, frame, o.camera_rows).ok()) return false;  // warm-up
      const std::optional<std::vector<Run>> sky_runs = time_pairs(
          [&] { return baseline.Intersect(set.rays, baseline_hits); },
          [&] { return (**sky_client).TraceCamera(sky, frame, o.camera_rows); }, "frame-sky");
      if (!sky_runs) return false;
      ServiceRow srow = make_row("frame-sky", n, with_stats_of(*sky_runs, **sky_client));
      const auto seen =
          std::count_if(frame.begin(), frame.end(), [](const Hit& h) { return h.hit; });
      srow.agreement = absl::StrCat("nothing in view: ", seen, " hits");
      srow.messages = 0;
      rows.push_back(srow);
    }

    if (std::string(set.name) == "hemisphere") {
      std::vector<uint8_t> occluded(n);
      const std::optional<std::vector<Run>> occ =
          time_pairs([&] { return baseline.Occluded(set.rays, baseline_occluded); },
                     [&] { return c.OccludedInto(all, occluded); }, "occluded");
      if (!occ) return false;
      ServiceRow orow = make_row("hemi-occl", n, *occ);
      orow.agreement = OcclusionAgreement(occluded, set.baseline_occluded);
      rows.push_back(orow);
    }
  }
  made->reset();
  if (!server.Stop(120, error)) {
    std::fprintf(stderr, "np %d: stop failed: %s\n", np, error.c_str());
    ok = false;
  } else if (server.exit_code() != 0) {
    std::fprintf(stderr, "np %d: mortard exited %d after SIGTERM\n%s\n", np, server.exit_code(),
                 server.Logs().c_str());
    ok = false;
  } else {
    std::printf("np %d: SIGTERM to rank 0 -> exit 0\n", np);
  }
  return ok;
}

// One row as a tab-separated line, and back: how a per-np child process reports to its parent.
std::string RowLine(const ServiceRow& r) {
  std::ostringstream o;
  o.precision(17);
  o << r.set << '\t' << r.np << '\t' << r.threads_per_rank << '\t' << r.mrays << '\t'
    << r.baseline_mrays << '\t' << r.visits << '\t' << r.candidates << '\t' << r.rounds << '\t'
    << r.messages << '\t' << r.server_s << '\t' << r.wall_s << '\t' << r.agreement << '\t' << r.runs
    << '\t' << r.ratio << '\n';
  return o.str();
}

bool ParseRow(const std::string& line, ServiceRow& r) {
  std::vector<std::string> f;
  std::istringstream in(line);
  for (std::string field; std::getline(in, field, '\t');) f.push_back(field);
  if (f.size() != 14) return false;
  r.set = f[0];
  r.np = std::stoi(f[1]);
  r.threads_per_rank = std::stoi(f[2]);
  r.mrays = std::stod(f[3]);
  r.baseline_mrays = std::stod(f[4]);
  r.visits = std::stod(f[5]);
  r.candidates = std::stod(f[6]);
  r.rounds = std::stoull(f[7]);
  r.messages = std::stoull(f[8]);
  r.server_s = std::stod(f[9]);
  r.wall_s = std::stod(f[10]);
  r.agreement = f[11];
  r.runs = f[12];
  r.ratio = std::stod(f[13]);
  return true;
}

// Runs RunService in a child process that inherits the rays and baseline hits. This process
// never uses gRPC: forking mpiexec from a process whose gRPC client has already run left the next
// channel unable to connect (gRPC 1.51's fork handlers), so each rank count gets a fresh process.
bool RunServiceInChild(const Options& o, int np, const Baseline& baseline,
                       std::vector<RaySet>& sets, std::vector<ServiceRow>& rows) {
  int fds[2];
  if (::pipe(fds) != 0) return false;
  std::fflush(stdout);
  std::fflush(stderr);
  const pid_t pid = ::fork();
  if (pid < 0) return false;
  if (pid == 0) {
    ::close(fds[0]);
    std::vector<ServiceRow> mine;
    const bool ok = RunService(o, np, o.threads, baseline, sets, mine);
    std::string text;
    for (const ServiceRow& r : mine) text += RowLine(r);
    for (size_t done = 0; done < text.size();) {
      const ssize_t w = ::write(fds[1], text.data() + done, text.size() - done);
      if (w <= 0) break;
      done += static_cast<size_t>(w);
    }
    ::close(fds[1]);
    std::fflush(stdout);
    std::fflush(stderr);
    ::_exit(ok ? 0 : 1);
  }
  ::close(fds[1]);
  std::string text;
  char buf[4096];
  for (ssize_t r; (r = ::read(fds[0], buf, sizeof(buf))) > 0;) text.append(buf, size_t(r));
  ::close(fds[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    ServiceRow r;
    if (ParseRow(line, r)) rows.push_back(r);
  }
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

// The transport alone: the same client calls against the test fake RayService (answers made up
// from the rays, no scene) on the same cores, so the share of the service's time that gRPC,
// protobuf and the copies take is a measured figure, not a guess. Runs in this process after
// every service run, when no more processes are forked.
// Per set of hit fields asked for (RayBatch.hit_fields): every field (40 bytes a hit), t and
// facet (16), the facet alone (8).
void TransportFloor(const Options& o, const std::vector<RaySet>& sets) {
  testing::FakeBehaviour behaviour;
  behaviour.max_batch_rays = uint64_t{1} << 24;
  testing::FakeServer fake(behaviour);
  std::printf("\ntransport floor (client -> gRPC -> a test server that traces nothing -> back, "
              "median of %d):\n", o.repeat);
  for (const uint32_t fields : {kAllHitFields, kHitT | kHitFacet, uint32_t{kHitFacet}}) {
    absl::StatusOr<std::unique_ptr<client::Client>> made = Connect(o, fake.target(), fields);
    if (!made.ok()) {
      std::fprintf(stderr, "transport floor: %s\n", made.status().ToString().c_str());
      return;
    }
    std::printf(" hit fields %s:\n",
                fields == kAllHitFields ? "all" : HitFieldList(fields).c_str());
    for (const RaySet& set : sets) {
      const std::span<const Ray> all(set.rays);
      std::vector<Hit> hits(all.size());
      const double mrays = MedianMrays(all.size(), o.repeat, [&] {
        const auto t0 = Clock::now();
        return (**made).IntersectInto(all, hits).ok() ? Seconds(t0) : -1.0;
      });
      // Both keep the same two cores busy, so their times add: a service that traced as fast as
      // the baseline and paid nothing but this transport would reach this ratio.
      std::printf("  %-10s %6.2f Mrays/s; ceiling of the ratio 1 / (1 + %.2f / %.2f) = %.2f\n",
                  set.name, mrays, set.baseline_mrays, mrays,
                  mrays > 0 ? 1 / (1 + set.baseline_mrays / mrays) : 0.0);
    }
  }
}

void PrintTable(const std::vector<ServiceRow>& rows) {
  std::printf("\n%-10s %3s %4s %6s %8s %8s %6s %6s %7s %7s %4s %8s %8s %6s  %s\n", "rays", "np",
              "thr", "msgs", "service", "baseline", "ratio", "target", "visits", "cands", "rnds",
              "server_s", "wall_s", "srv%", "agreement with baseline");
  for (const ServiceRow& r : rows) {
    if (r.set == "frame-sky") {
      // Not a ratio to reach: the ceiling this floor leaves for frame-tf (their times add).
      const double ceiling = 1 / (1 + r.baseline_mrays / r.mrays);
      std::printf(
          "%-10s %3d %4d %6s %8.2f %8.2f %6.2f %6s %7.3f %7.3f %4llu %8.3f %8.3f %5.0f%%  "
          "%s; ratio column: the ceiling 1 / (1 + baseline / service) it leaves\n",
          r.set.c_str(), r.np, r.threads_per_rank, "0", r.mrays, r.baseline_mrays, ceiling, "-",
          r.visits, r.candidates, static_cast<unsigned long long>(r.rounds), r.server_s, r.wall_s,
          100 * r.server_s / r.wall_s, r.agreement.c_str());
      continue;
    }
    const double ratio = r.ratio;
    // IntersectAll rows have no target: their baseline is the closest hit.
    const bool all_hits = r.set.find("-all") != std::string::npos;
    const double target = r.set == "camera" ? 0.7 : r.set.rfind("frame", 0) == 0 ? 0.8 : 0.9;
    const std::string target_text =
        all_hits ? std::string("   - ")
                 : absl::StrFormat("%4.1f%s", target, ratio >= target ? " " : "!");
    std::printf(
        "%-10s %3d %4d %6llu %8.2f %8.2f %6.2f %s %7.3f %7.3f %4llu %8.3f %8.3f %5.0f%%  %s\n",
        r.set.c_str(), r.np, r.threads_per_rank, static_cast<unsigned long long>(r.messages),
        r.mrays, r.baseline_mrays, ratio, target_text.c_str(), r.visits, r.candidates,
        static_cast<unsigned long long>(r.rounds), r.server_s, r.wall_s,
        100 * r.server_s / r.wall_s, r.agreement.c_str());
  }
  std::printf("\nwall seconds of every timed run:\n");
  for (const ServiceRow& r : rows) {
    std::printf("  %-10s np %d: %s\n", r.set.c_str(), r.np, r.runs.c_str());
  }
  std::printf(
      "(Mrays/s, median of the runs; baseline = the median of the single-process passes paired "
      "with\n"
      " them; ratio = median of each run's ratio to its paired pass; thr = tracing threads per "
      "rank;\n"
      " visits/cands = chunks traced /"
      "\n"
      " crossed per ray; rnds = dispatch rounds summed over messages; server_s = TraceStats\n"
      " server_seconds summed over messages (decoded request to encoded answer); wall_s = client\n"
      " wall time of the call; ! = below target)\n");
}

int Main(int argc, char** argv) {
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // progress lines show up when piped
  Options o;
  CLI::App app("mortard ray throughput against a single-process Embree baseline");
  app.add_option("--mesh", o.mesh, ".mesh file")->required()->check(CLI::ExistingFile);
  app.add_option("--work", o.work_dir, "Directory for server logs and pid files");
  app.add_option("--cache", o.cache_dir, "mortard --cache directory (reused between rank counts)");
  app.add_option("--rays", o.rays, "Rays per set")->capture_default_str();
  app.add_option("--ranks", o.ranks, "Rank counts")->capture_default_str();
  app.add_option("--repeat", o.repeat, "Timed runs per figure")->capture_default_str();
  app.add_option("--threads", o.threads, "Total threads (0: cores)")->capture_default_str();
  app.add_option("--seed", o.seed, "Hemisphere ray seed")->capture_default_str();
  app.add_option("--rays-per-message", o.rays_per_message, "Client message size (0: derived)");
  app.add_option("--camera-rows", o.camera_rows,
                 "Rows per TraceCamera message band (0: the server's default)")
      ->capture_default_str();
  app.add_option("--max-in-flight", o.max_in_flight, "Client streamed messages ahead")
      ->capture_default_str();
  app.add_option("--min-facets-per-chunk", o.min_facets_per_chunk, "mortard option (0: default)");
  app.add_option("--camera-distance", o.camera_distance, "Metres")->capture_default_str();
  app.add_option("--hit-fields", o.hit_fields,
                 "HitBatch fields the service runs ask for, e.g. --hit-fields t facet (default "
                 "all; the transport floor runs all, t facet and facet)");
  app.add_option("--server-arg", o.server_args,
                 "An argument for mortard (repeatable), e.g. "
                 "--server-arg=--no-seam-test");
  app.add_option("--sets", o.sets,
                 "Ray sets to run (camera, hemisphere; frame: a pinhole frame sent as f64 rays "
                 "and made on the server by TraceCamera, all fields and t,facet)")
      ->check(CLI::IsMember({"camera", "hemisphere", "frame"}))
      ->capture_default_str();
  app.add_option("--all-hits", o.all_hits,
                 "Also time IntersectAll of every set at these max_hits (e.g. --all-hits 1 8), "
                 "against the closest-hit baseline");
  app.add_flag("--profile", o.profile, "Client-side pack/serialise/parse/decode seconds");
  app.add_flag("--transport-floor,!--no-transport-floor", o.transport_floor,
               "Also time the same calls against a server that traces nothing");
  CLI11_PARSE(app, argc, argv);
  if (absl::StatusOr<uint32_t> mask = ParseHitFields(o.hit_fields, "--hit-fields"); mask.ok()) {
    o.hit_field_mask = *mask;
  } else {
    std::fprintf(stderr, "%s\n", std::string(mask.status().message()).c_str());
    return 2;
  }
  if (o.repeat < 1) o.repeat = 1;
  if (o.threads <= 0) o.threads = static_cast<int>(std::thread::hardware_concurrency());
  std::filesystem::create_directories(o.work_dir);
  std::printf("load average at start: %s\n", Uptime().c_str());

  auto t0 = Clock::now();
  absl::StatusOr<mesh::MeshData> mesh = ReadMesh(o.mesh);
  if (!mesh.ok()) {
    std::fprintf(stderr, "%s\n", mesh.status().ToString().c_str());
    return 1;
  }
  const std::array<double, 6> b = raycast::testing::MeshBounds(*mesh);
  std::printf(
      "mesh %s: %llu facets, %llu vertices, bounds x %.0f..%.0f y %.0f..%.0f z %.0f..%.0f "
      "(read %.1f s)\n",
      o.mesh.c_str(), static_cast<unsigned long long>(mesh->facet_count()),
      static_cast<unsigned long long>(mesh->xyz.size() / 3), b[0], b[3], b[1], b[4], b[2], b[5],
      Seconds(t0));
  std::vector<RaySet> sets;
  for (const std::string& name : o.sets) {
    RaySet& s = sets.emplace_back();
    if (name == "camera") {
      s.name = "camera";
      s.rays = CameraRays(b, o.rays, o.camera_distance);
    } else if (name == "frame") {
      s.name = "frame";
      s.camera = FrameCamera(b, o.rays, o.camera_distance);
      const absl::StatusOr<Camera> camera = Camera::Make(*s.camera);
      if (!camera.ok()) {
        std::fprintf(stderr, "frame: %s\n", camera.status().ToString().c_str());
        return 1;
      }
      s.rays.resize(camera->pixels());
      for (uint64_t p = 0; p < camera->pixels(); ++p) camera->PixelRay(p, s.rays[p]);
    } else {
      s.name = "hemisphere";
      s.rays = HemisphereRays(*mesh, o.rays, o.seed);
    }
  }

  // The baseline's scene stays for the service runs, whose child processes inherit it and trace
  // it beside each service call.
  t0 = Clock::now();
  const partition::SceneChunk whole = raycast::testing::WholeChunk(*mesh);
  absl::StatusOr<std::unique_ptr<raycast::ChunkScene>> scene =
      raycast::ChunkScene::Create(raycast::testing::SharedDevice(), whole);
  if (!scene.ok()) {
    std::fprintf(stderr, "%s\n", scene.status().ToString().c_str());
    return 1;
  }
  std::printf("baseline: one ChunkScene of the whole mesh (%.1f s to build), %d threads\n",
              Seconds(t0), o.threads);
  const Baseline baseline(**scene, o.threads);
  for (RaySet& s : sets) {
    s.baseline_mrays = MedianMrays(s.rays.size(), o.repeat,
                                   [&] { return baseline.Intersect(s.rays, s.baseline); });
    s.baseline_occluded_mrays = MedianMrays(
        s.rays.size(), o.repeat, [&] { return baseline.Occluded(s.rays, s.baseline_occluded); });
    if (s.baseline_mrays <= 0 || s.baseline_occluded_mrays <= 0) {
      std::fprintf(stderr, "baseline %s failed\n", s.name);
      return 1;
    }
    size_t hits = 0;
    for (const Hit& h : s.baseline) hits += h.hit;
    std::printf("  %-10s %zu rays, %.1f%% hit: intersect %.2f Mrays/s, occluded %.2f Mrays/s\n",
                s.name, s.rays.size(), 100.0 * double(hits) / double(s.rays.size()),
                s.baseline_mrays, s.baseline_occluded_mrays);
  }

  std::vector<ServiceRow> rows;
  bool ok = true;
  for (int np : o.ranks) ok = RunServiceInChild(o, np, baseline, sets, rows) && ok;
  PrintTable(rows);
  if (o.transport_floor) TransportFloor(o, sets);
  std::printf("load average at end: %s\n", Uptime().c_str());
  return ok ? 0 : 1;
}

}  // namespace
}  // namespace mortar::bench

int main(int argc, char** argv) { return mortar::bench::Main(argc, argv); }
