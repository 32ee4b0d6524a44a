#include "server/tools/daemon.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>
#include <signal.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/file_io.h"
#include "common/mpi_util.h"
#include "common/status_macros.h"
#include "server/engine/engine.h"
#include "server/service/ray_service.h"
#include "server/service/security.h"
#include "server/startup/cpu_share.h"
#include "server/startup/gateway_plan.h"
#include "server/startup/halo_cache.h"
#include "server/startup/halo_exchange.h"
#include "server/startup/heap_trimmer.h"
#include "server/startup/resident_scene.h"
#include "server/startup/scene_info.h"
#include "server/startup/scene_loader.h"
#include "server/startup/signal_watcher.h"
#include "spdlog/spdlog.h"

namespace mortar::server {
namespace {

constexpr const char* kServiceName = "mortar.v1.RayService";
// When serving fails: how long the calls the engine failed get to send their status, and how long
// MPI_Abort gets before the process ends without it.
constexpr auto kFailedCallsGrace = std::chrono::seconds(2);
constexpr auto kAbortWatchdog = std::chrono::seconds(5);

absl::Status WritePidFile(const std::string& path) {
  MORTAR_ASSIGN_OR_RETURN(AtomicFileWriter writer,
                          AtomicFileWriter::Create(path, /*overwrite=*/true));
  const std::string text = absl::StrCat(getpid(), "\n");
  MORTAR_RETURN_IF_ERROR(writer.Write(text.data(), text.size()));
  return writer.Commit();
}

// A gateway's gRPC server on `listen`, listening before the scene loads so that health can say
// NOT_SERVING; `port` gets the port it listens on.
absl::StatusOr<std::unique_ptr<grpc::Server>> ListenForCalls(
    const ServerOptions& options, const std::string& listen, RayServiceImpl& service, int& port,
    std::shared_ptr<TokenAuthProcessor>& tokens) {
  ServerOptions here = options;
  here.listen = listen;
  MORTAR_ASSIGN_OR_RETURN(ListenSecurity security, MakeListenSecurity(here));
  spdlog::info("security {}: {}", listen, security.description);
  tokens = security.tokens;
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  port = 0;
  builder.AddListeningPort(listen, security.credentials, &port);
  builder.RegisterService(&service);
  builder.SetMaxReceiveMessageSize(static_cast<int>(options.max_message_bytes));
  grpc::ResourceQuota quota("mortard");
  if (options.max_grpc_memory > 0) {
    quota.Resize(options.max_grpc_memory);
    builder.SetResourceQuota(quota);
  }
  // Keepalive (docs/operations.md, Deadlines, keepalive and dead clients): silent connections
  // are pinged and dropped when they do not answer, so a dead client's calls end; clients may
  // ping as often as every 3 s (Mortar's ping every 4 s during a call); idle connections close.
  // No connection-age limit: a stream may rightly run for hours.
  const auto ms = [](double s) { return static_cast<int>(std::min(s * 1000, 2e9)); };
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, ms(options.keepalive_seconds));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, ms(options.keepalive_timeout_seconds));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 3000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
  builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS,
                             ms(options.max_connection_idle_seconds));
  builder.SetMaxSendMessageSize(std::numeric_limits<int>::max());
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot listen on ", listen, " (address in use or not local?)"));
  }
  server->GetHealthCheckService()->SetServingStatus(false);
  return server;
}

// What the load phase hands the build phase: this rank's chunks (or their prepared scenes from
// the cache) and, with seam_test, their halos.
struct SceneParts {
  LoadedScene loaded;
  std::optional<uint64_t> fingerprint;
  CachedScenes cached;
  uint64_t missing = 0;  // prepared scenes missing from the cache, over every rank
  std::vector<std::vector<raycast::HaloFacet>> halos;
};

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// mortard's life on one rank, phase by phase (Serve): listen, load, build the resident scene,
// serve, stop. The signal watcher's callback and the phases share the state below.
class Daemon {
 public:
  Daemon(MPI_Comm comm, const ServerOptions& options)
      : comm_(comm),
        options_(options),
        rank_(CommRank(comm)),
        service_(options),
        watcher_([this](int signo) { OnSignal(signo); }) {}

  absl::Status Serve();

 private:
  void OnSignal(int signo);
  void ReloadTokens();
  // Which ranks are gateways (PlanGateways); rank 0's pid file; each gateway's gRPC server,
  // listening before the scene loads so that health can say NOT_SERVING. Collective: every rank
  // agrees on the outcome and learns every gateway's address.
  absl::Status Listen();
  // Collective: this rank's chunks, from the mesh or the cache (`rebuild_reason`: why a cache
  // found unusable is rebuilt), with the prepared scenes the cache holds for them.
  absl::StatusOr<SceneParts> ReadScene(tbb::task_arena& arena,
                                       const std::string& rebuild_reason = "");
  // Collective: the chunk files a restart deferred, read where a prepared scene is missing and
  // only checked otherwise; a damaged cache is rebuilt (ReadScene again).
  absl::Status ResolveDeferredChunks(tbb::task_arena& arena, SceneParts& parts);
  // Collective, with seam_test and scenes to prepare: the halos, from the cache or exchanged.
  absl::Status LoadHalos(tbb::task_arena& arena, SceneParts& parts);
  // Collective: the BVHs of this rank's chunks, and every rank's figures (rank 0's).
  absl::StatusOr<std::unique_ptr<ResidentScene>> Build(SceneParts parts, tbb::task_arena& arena,
                                                       int threads,
                                                       std::vector<RankFigures>& figures);
  // Serves until stopped: the engine's loop on every rank, calls on each gateway.
  void ServeUntilStopped(ResidentScene& resident, const std::vector<RankFigures>& figures,
                         tbb::task_arena& arena);
  // A gateway, on the engine thread when a stop is asked: health NOT_SERVING, new calls refused,
  // calls in flight given --shutdown-grace, then the server shut down and the engine finished.
  void StartShutdown(Engine& engine);
  // A gateway, once the engine has stopped: the server's end; on rank 0 the pid file and the
  // last log lines.
  void Stopped(const HeapTrimmer& trimmer, const RankCounters& counters);
  // The engine failed (a rank lost, an MPI error): the job ends, on every rank.
  [[noreturn]] void Fail(const absl::Status& run);

  const MPI_Comm comm_;
  const ServerOptions& options_;
  const int rank_;
  std::atomic<Engine*> engine_{nullptr};
  std::atomic<bool> stop_early_{false};
  std::mutex tokens_mu_;
  std::shared_ptr<TokenAuthProcessor> tokens_;  // a gateway's with --token-file
  RayServiceImpl service_;
  GatewayPlan plan_;
  std::unique_ptr<grpc::Server> server_;        // a gateway's
  std::string address_;                         // a gateway's, as clients reach it
  std::vector<std::string> gateway_addresses_;  // every gateway's, rank order
  std::thread shutdown_;
  SignalWatcher watcher_;  // last: its callback uses the members above
};

void Daemon::OnSignal(int signo) {
  if (signo == SIGHUP) {
    // Every gateway reads its token file again (the engine passes the word on).
    if (Engine* e = engine_.load()) {
      e->RequestReload();
    } else {
      ReloadTokens();
    }
    return;
  }
  spdlog::info("rank {}: {} received; stopping gracefully", rank_,
               signo == SIGINT ? "SIGINT" : "SIGTERM");
  stop_early_.store(true);
  if (Engine* e = engine_.load()) e->RequestStop();
}

void Daemon::ReloadTokens() {
  std::lock_guard<std::mutex> lock(tokens_mu_);
  if (tokens_ == nullptr) {
    spdlog::info("rank {}: SIGHUP received; nothing to reload (no --token-file here)", rank_);
  } else if (const absl::Status st = tokens_->Reload(); !st.ok()) {
    spdlog::error("SIGHUP: tokens not reloaded, the {} in force stay: {}", tokens_->token_count(),
                  std::string(st.message()));
  } else {
    spdlog::info("SIGHUP: {} tokens from {}", tokens_->token_count(), options_.token_file);
  }
}

absl::Status Daemon::Listen() {
  absl::StatusOr<GatewayPlan> plan = PlanGateways(comm_, options_);
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm_, plan.status()));
  plan_ = *std::move(plan);
  absl::Status status;
  int port = 0;
  if (rank_ == 0 && !options_.pid_file.empty()) status = WritePidFile(options_.pid_file);
  if (plan_.here && status.ok()) {
    std::shared_ptr<TokenAuthProcessor> tokens;
    absl::StatusOr<std::unique_ptr<grpc::Server>> server =
        ListenForCalls(options_, plan_.listen, service_, port, tokens);
    status = server.status();
    if (server.ok()) server_ = *std::move(server);
    std::lock_guard<std::mutex> lock(tokens_mu_);
    tokens_ = std::move(tokens);
  }
  if (server_ != nullptr) {
    address_ = absl::StrCat(plan_.advertise_host, ":", port);
    const std::string listening = absl::StrCat(ParseListen(plan_.listen)->host, ":", port);
    // Tests and scripts read rank 0's line to learn the port when --listen asked for port 0.
    if (rank_ == 0) {
      std::printf("mortard: listening on %s\n", listening.c_str());
    } else {
      std::printf("mortard: gateway rank %d on %s listening on %s\n", rank_,
                  ProcessorName().c_str(), listening.c_str());
    }
    std::fflush(stdout);
  }
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm_, status));
  MORTAR_ASSIGN_OR_RETURN(std::vector<std::string> addresses, AllgatherStrings(comm_, address_));
  for (int r : plan_.ranks) gateway_addresses_.push_back(addresses[static_cast<size_t>(r)]);
  return absl::OkStatus();
}

absl::StatusOr<SceneParts> Daemon::ReadScene(tbb::task_arena& arena,
                                             const std::string& rebuild_reason) {
  SceneParts parts;
  MORTAR_ASSIGN_OR_RETURN(parts.loaded, LoadScene(comm_, options_, rebuild_reason));
  MORTAR_ASSIGN_OR_RETURN(parts.fingerprint, CacheFingerprint(comm_, parts.loaded, options_));
  // A restart whose prepared scenes are all in the cache, on every rank, needs neither the chunk
  // files nor the halos: it only commits the scenes to Embree.
  MORTAR_ASSIGN_OR_RETURN(
      parts.cached,
      ResidentScene::ReadCachedScenes(parts.loaded, options_, parts.fingerprint, arena, rank_));
  std::vector<uint64_t> missing = {parts.cached.missing};
  MORTAR_RETURN_IF_ERROR(AllreduceSum(comm_, missing));
  parts.missing = missing[0];
  return parts;
}

absl::Status Daemon::ResolveDeferredChunks(tbb::task_arena& arena, SceneParts& parts) {
  if (!parts.loaded.chunks_deferred) return absl::OkStatus();
  const auto t0 = std::chrono::steady_clock::now();
  // Without scenes to make, the chunk files are only checked against their digests.
  const absl::Status read = parts.missing > 0 ? ReadDeferredChunks(comm_, options_, parts.loaded)
                                              : CheckDeferredChunks(comm_, options_, parts.loaded);
  const double seconds = SecondsSince(t0);
  if (!read.ok()) {
    // As a manifest that does not match: the cache is rebuilt, and nothing of it is used.
    MORTAR_ASSIGN_OR_RETURN(parts, ReadScene(arena, std::string(read.message())));
  } else if (parts.missing > 0) {
    spdlog::info(
        "chunks   rank {}: read {} chunk files for {} prepared scenes missing on "
        "{} ranks, {:.3f} s",
        rank_, parts.loaded.chunks.size(), parts.missing, CommSize(comm_), seconds);
  } else if (rank_ == 0) {
    spdlog::info(
        "scenes   every prepared scene is in the cache: chunk files only checked "
        "(SHA-256, {:.3f} s), no halo read",
        seconds);
  }
  return absl::OkStatus();
}

absl::Status Daemon::LoadHalos(tbb::task_arena& arena, SceneParts& parts) {
  if (!options_.seam_test || parts.missing == 0) return absl::OkStatus();
  const auto t0 = std::chrono::steady_clock::now();
  MORTAR_ASSIGN_OR_RETURN(
      Halos got, LoadOrExchangeHalos(comm_, parts.loaded, options_, parts.fingerprint, &arena));
  uint64_t kept = 0;
  for (const auto& h : got.halos) kept += h.size();
  const double seconds = SecondsSince(t0);
  if (got.from_cache) {
    spdlog::info("halo     rank {}: read {} halo facets of {} chunks from the cache, {:.3f} s",
                 rank_, kept, got.halos.size(), seconds);
  } else {
    spdlog::info(
        "halo     rank {}: offered {} seam facets, keeps {} halo facets, sent {} bytes "
        "in {} rounds{}, {:.3f} s",
        rank_, got.exchange.offered, kept, got.exchange.bytes_sent, got.exchange.rounds,
        got.written ? absl::StrCat(", cached for ", got.written, " chunks") : "", seconds);
  }
  parts.halos = std::move(got.halos);
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ResidentScene>> Daemon::Build(SceneParts parts,
                                                             tbb::task_arena& arena, int threads,
                                                             std::vector<RankFigures>& figures) {
  const std::optional<uint64_t> fingerprint = parts.fingerprint;
  absl::StatusOr<std::unique_ptr<ResidentScene>> resident =
      ResidentScene::Build(std::move(parts.loaded), std::move(parts.halos), std::move(parts.cached),
                           options_, fingerprint, arena, threads, rank_);
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm_, resident.status()));
  if (fingerprint.has_value()) {
    const RankFigures& f = (*resident)->figures();
    spdlog::info("scenes   rank {}: read {} of {} prepared scenes from the cache, wrote {}", rank_,
                 f.scenes_read, f.chunks, f.scenes_written);
  }
  MORTAR_ASSIGN_OR_RETURN(figures, GatherFigures(comm_, (*resident)->figures()));
  return resident;
}

void Daemon::StartShutdown(Engine& engine) {
  shutdown_ = std::thread([this, &engine] {
    service_.SetStopping();
    server_->GetHealthCheckService()->SetServingStatus(false);
    const auto grace = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(options_.shutdown_grace_seconds));
    if (!service_.WaitIdle(std::chrono::steady_clock::now() + grace)) {
      spdlog::warn("calls still in flight after --shutdown-grace; cancelling them");
    }
    // Nothing is in flight now (or the grace is over): close every connection at once.
    server_->Shutdown(std::chrono::system_clock::now());
    engine.Finish();
  });
}

void Daemon::ServeUntilStopped(ResidentScene& resident, const std::vector<RankFigures>& figures,
                               tbb::task_arena& arena) {
  const auto peer_timeout = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(options_.peer_timeout_seconds));
  const int gateways = static_cast<int>(plan_.ranks.size());
  Engine engine(comm_, resident.router(), resident.tracer(), resident.owners(), arena,
                options_.RoutingWindow(CommSize(comm_), gateways),
                PeerTimes{peer_timeout / 10, peer_timeout}, plan_.ranks);
  const HeapTrimmer trimmer(options_.heap_trim_seconds, ReadHeapFigures().base_bytes,
                            plan_.here ? &service_.budget() : nullptr,
                            rank_ == 0 ? &engine.counters() : nullptr);
  // Every gateway answers with rank 0's SceneInfo, so that answers are the same through each.
  std::string info_bytes;
  if (rank_ == 0) {
    v1::SceneInfo info = MakeSceneInfo(resident.scene(), figures, options_);
    for (const std::string& address : gateway_addresses_) info.add_gateways(address);
    LogSceneInfo(info);
    info_bytes = info.SerializeAsString();
  }
  if (const absl::Status sent = BroadcastString(comm_, info_bytes); !sent.ok()) Fail(sent);
  engine.set_on_reload([this] { ReloadTokens(); });
  if (plan_.here) {
    v1::SceneInfo info;
    if (!info.ParseFromString(info_bytes)) Fail(Invariant("rank 0's SceneInfo does not parse"));
    service_.SetReady(&engine, std::move(info), rank_, plan_.ranks);
    engine.set_on_stop_requested([this, &engine] { StartShutdown(engine); });
    server_->GetHealthCheckService()->SetServingStatus(true);
    server_->GetHealthCheckService()->SetServingStatus(kServiceName, true);
  }
  if (rank_ == 0) {
    spdlog::info("serving  {} on {} ranks; gateways {}", address_, CommSize(comm_),
                 absl::StrJoin(gateway_addresses_, ","));
  }
  engine_.store(&engine);
  if (stop_early_.load()) engine.RequestStop();
  const absl::Status run = engine.Run();
  if (!run.ok()) Fail(run);
  engine_.store(nullptr);
  if (shutdown_.joinable()) shutdown_.join();
  if (plan_.here) Stopped(trimmer, engine.counters());
}

void Daemon::Fail(const absl::Status& run) {
  spdlog::critical("rank {}: serving failed: {}", rank_, std::string(run.message()));
  // MPI_Abort may wait on a host that cannot be reached (the one lost): the process ends anyway.
  std::thread([] {
    std::this_thread::sleep_for(kFailedCallsGrace + kAbortWatchdog);
    std::fputs("mortard: MPI_Abort did not return; exiting\n", stderr);
    std::_Exit(1);
  }).detach();
  if (server_ != nullptr) {
    // The engine finished every job with the failure: its answers go out before the job ends.
    service_.SetStopping();
    server_->GetHealthCheckService()->SetServingStatus(false);
    server_->Shutdown(std::chrono::system_clock::now() + kFailedCallsGrace);
  } else {
    // The other ranks, which see a lost rank as soon as rank 0 does, abort only after rank 0's
    // calls had their time: an abort from any rank ends every rank at once.
    std::this_thread::sleep_for(kFailedCallsGrace);
  }
  MPI_Abort(MPI_COMM_WORLD, 1);
  std::_Exit(1);
}

void Daemon::Stopped(const HeapTrimmer& trimmer, const RankCounters& counters) {
  server_->Wait();
  if (rank_ != 0) return;
  if (!options_.pid_file.empty()) std::remove(options_.pid_file.c_str());
  const HeapTrimmer::Stats heap = trimmer.stats();
  spdlog::info(
      "stopped; rays in flight peaked at {} (--max-inflight-rays {}); heap {:.1f} MiB "
      "in use, {:.1f} MiB free at the last of {} checks; {} trims gave back {:.1f} MiB",
      service_.budget().peak(), options_.max_inflight_rays, heap.last.in_use_bytes / 1048576.0,
      heap.last.free_bytes / 1048576.0, heap.checks, heap.trims, heap.released_bytes / 1048576.0);
  for (const std::string& line : CounterLines(counters.Report(std::chrono::steady_clock::now()))) {
    spdlog::info("counters {}", line);
  }
}

absl::Status Daemon::Serve() {
  MORTAR_RETURN_IF_ERROR(Listen());
  MORTAR_ASSIGN_OR_RETURN(const CpuShare cpus, ReadCpuShare(comm_));
  if (const std::optional<std::string> warning = CpuShareWarning(cpus, rank_)) {
    spdlog::warn("{}", *warning);
  }
  const int threads = options_.threads > 0 ? options_.threads : DefaultTracingThreads(cpus);
  // The arena's threads trace; the engine thread only moves messages, so it is not counted.
  tbb::global_control parallelism(tbb::global_control::max_allowed_parallelism, threads + 1);
  tbb::task_arena arena(threads, /*reserved_for_masters=*/0);

  MORTAR_ASSIGN_OR_RETURN(SceneParts parts, ReadScene(arena));
  if (rank_ == 0) {
    spdlog::info("load     {} chunks, {} s ({})", parts.loaded.all_chunks.size(),
                 parts.loaded.seconds, parts.loaded.source);
  }
  MORTAR_RETURN_IF_ERROR(ResolveDeferredChunks(arena, parts));
  MORTAR_RETURN_IF_ERROR(LoadHalos(arena, parts));
  std::vector<RankFigures> figures;
  MORTAR_ASSIGN_OR_RETURN(std::unique_ptr<ResidentScene> resident,
                          Build(std::move(parts), arena, threads, figures));
  ServeUntilStopped(*resident, figures, arena);
  return absl::OkStatus();
}

}  // namespace

absl::Status Serve(MPI_Comm comm, const ServerOptions& options) {
  Daemon daemon(comm, options);
  return daemon.Serve();
}

}  // namespace mortar::server
