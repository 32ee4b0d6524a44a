#include "server/startup/server_options.h"

#include "absl/strings/str_cat.h"
#include "common/cli_options.h"
#include "common/log.h"
#include "partition/chunking_options.h"
#include "raycast/scene_layout.h"
#include "server/startup/heap_trimmer.h"

namespace mortar::server {
namespace {

// The groups --help shows, and those only --help-all does.
constexpr const char* kScene = "Scene";
constexpr const char* kEndpoint = "Endpoint";
constexpr const char* kSecurity = "Security";
constexpr const char* kServing = "Serving";
constexpr const char* kLogging = "Logging";

void AddSceneOptions(CLI::App& app, ServerOptions& o) {
  app.add_option("--mesh", o.mesh_path, "Input .mesh file")->required()->group(kScene);
  app.add_option("--cache", o.cache_dir,
                 "Chunk directory to reuse when it was made from this mesh, else to write")
      ->group(kScene);
  app.add_option("--layout", o.layout,
                 "Scene memory layout: triangles, quads or grids (smaller, slower), and compact "
                 "(Embree's compact BVH) or refined (hits recomputed in f64), comma-separated, "
                 "e.g. grids,compact (docs/benchmarks.md, Memory by layout)")
      ->capture_default_str()
      ->type_name("WORDS")
      ->check([](const std::string& layout) {
        raycast::ChunkSceneOptions scene;
        const absl::Status st = raycast::ApplyLayout(layout, scene);
        return st.ok() ? std::string() : std::string(st.message());
      })
      ->group(kScene);
}

void AddEndpointOptions(CLI::App& app, ServerOptions& o) {
  app.add_option("--listen", o.listen,
                 "gRPC address of each gateway (HOST:PORT; port 0: any free one; 0.0.0.0:PORT: "
                 "every address of the gateway's host)")
      ->capture_default_str()
      ->group(kEndpoint);
  app.add_option("--gateways", o.gateways,
                 "Ranks that serve gRPC: node (the lowest rank on each host), rank0, or all "
                 "(every rank; with a port other than 0, the port plus the rank's place on its "
                 "host); SceneInfo.gateways lists them")
      ->capture_default_str()
      ->check(CLI::IsMember({"rank0", "node", "all"}))
      ->group(AdvancedGroup("endpoint"));
  app.add_option("--pid-file", o.pid_file, "Write rank 0's pid here (signal it to stop)")
      ->group(kEndpoint);
  app.add_option("--advertise-host", o.advertise_host,
                 "The host clients reach each gateway by, in SceneInfo.gateways: a name or "
                 "address, with {host} for the gateway's host name and {ip:CIDR} for its "
                 "address within CIDR (default: --listen's host, or {host} for 0.0.0.0)")
      ->type_name("PATTERN")
      ->group(AdvancedGroup("endpoint"));
}

void AddSecurityOptions(CLI::App& app, ServerOptions& o) {
  app.add_option("--tls-cert", o.tls_cert, "TLS: the server's certificate chain (PEM)")
      ->group(kSecurity);
  app.add_option("--tls-key", o.tls_key, "TLS: the certificate's private key (PEM)")
      ->group(kSecurity);
  app.add_option("--tls-client-ca", o.tls_client_ca,
                 "Mutual TLS: clients must present a certificate signed by this CA (PEM)")
      ->group(kSecurity);
  app.add_option("--token-file", o.token_file,
                 "Bearer tokens, one a line ('#' comments): a call without one of them gets "
                 "UNAUTHENTICATED; read again on SIGHUP")
      ->group(kSecurity);
}

void AddAdvancedSecurityOptions(CLI::App& app, ServerOptions& o) {
  const std::string advanced = AdvancedGroup("security");
  app.add_flag("--open-health,!--no-open-health", o.open_health,
               "grpc.health.v1.Health answers without a token (default on)")
      ->group(advanced);
  app.add_flag("--allow-insecure", o.allow_insecure,
               "Listen on an address other hosts can reach with neither TLS nor tokens")
      ->group(advanced);
}

void AddServingOptions(CLI::App& app, ServerOptions& o) {
  app.add_option("--threads", o.threads,
                 "Tracing threads per rank (0: the node's cores shared among its ranks)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024))
      ->group(kServing);
  app.add_option("--max-inflight-rays", o.max_inflight_rays,
                 "Rays rank 0 holds for calls at once, over all calls (64 B each decoded, plus "
                 "their answers); past it a call waits within its deadline, then gets "
                 "RESOURCE_EXHAUSTED; 0: no cap")
      ->capture_default_str()
      ->group(kServing);
  app.add_option("--request-timeout", o.request_timeout_seconds,
                 "Seconds a call may take when the client set no deadline")
      ->capture_default_str()
      ->check(CLI::PositiveNumber)
      ->group(kServing);
}

// What one call may ask for (bad sizes get RESOURCE_EXHAUSTED naming the option).
void AddCallLimitOptions(CLI::App& app, ServerOptions& o) {
  const std::string group = AdvancedGroup("limits");
  app.add_option("--max-batch-rays", o.max_batch_rays,
                 "Rays one RayBatch may hold; more get RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::Range(uint64_t{1}, kMaxBatchRaysLimit))
      ->group(group);
  app.add_option("--max-hits", o.max_hits,
                 "IntersectAll: the most hits a ray may ask for (RayBatch.max_hits)")
      ->capture_default_str()
      ->check(CLI::Range(uint32_t{1}, kMaxHitsLimit))
      ->group(group);
  app.add_option("--max-batch-hits", o.max_batch_hits,
                 "IntersectAll: rays x max_hits one RayBatch may ask for; more get "
                 "RESOURCE_EXHAUSTED (rank 0 holds 48 bytes for each, and one more per ray)")
      ->capture_default_str()
      ->check(CLI::Range(uint64_t{1}, kMaxBatchHitsLimit))
      ->group(group);
  app.add_option("--max-rays-per-facet", o.max_rays_per_facet,
                 "FacetQuery: the most sky-view rays a facet may ask for (rays_per_facet)")
      ->capture_default_str()
      ->check(CLI::Range(uint32_t{1}, uint32_t{1} << 20))
      ->group(group);
  app.add_option("--max-sun-directions", o.max_sun_directions,
                 "FacetQuery: the most sun directions one query may give")
      ->capture_default_str()
      ->check(CLI::Range(uint32_t{1}, uint32_t{1} << 16))
      ->group(group);
  app.add_option("--max-message-bytes", o.max_message_bytes,
                 "Largest gRPC message rank 0 accepts (KiB, MiB, GiB allowed)")
      ->capture_default_str()
      ->transform(CLI::AsSizeValue(false))
      ->check(CLI::Range(uint64_t{1024}, uint64_t{2047} << 20))
      ->group(group);
}

// What rank 0 holds over all calls, besides --max-inflight-rays.
void AddMemoryOptions(CLI::App& app, ServerOptions& o) {
  const std::string group = AdvancedGroup("memory");
  app.add_option("--routing-window", o.routing_window_rays,
                 absl::StrCat("Rays rank 0 routes at once, over all calls (about 300 B each of "
                              "routes, work items and merges at np > 1); a batch past it waits, "
                              "holding only its rays; 0: ",
                              kRoutingWindowPerRank, " a rank"))
      ->capture_default_str()
      ->group(group);
  app.add_option("--max-grpc-memory", o.max_grpc_memory,
                 "Memory gRPC may use on rank 0 for connections and the messages it is reading "
                 "(KiB, MiB, GiB allowed); past it reads wait; 0: no quota")
      ->capture_default_str()
      ->transform(CLI::AsSizeValue(false))
      ->group(group);
  app.add_option("--heap-trim-interval", o.heap_trim_seconds,
                 absl::StrCat("Seconds between the times every rank looks at its heap and gives "
                              "free memory back to the kernel (malloc_trim) when more than ",
                              kTrimSlackBytes >> 20,
                              " MiB of it is resident and more is free than in use, as after a "
                              "burst; 0: never"))
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1e7))
      ->group(group);
  app.add_option("--malloc-arenas", o.malloc_arenas,
                 "glibc malloc arenas (M_ARENA_MAX) for the process; each keeps the memory it "
                 "freed, so more arenas hold more; 0: glibc's default (8 per core)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024))
      ->group(group);
}

void AddConnectionOptions(CLI::App& app, ServerOptions& o) {
  const std::string group = AdvancedGroup("connections");
  app.add_option("--keepalive", o.keepalive_seconds,
                 "Seconds a connection may be silent before rank 0 pings it")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 86400.0))
      ->group(group);
  app.add_option("--keepalive-timeout", o.keepalive_timeout_seconds,
                 "Seconds to wait for a ping's answer before dropping the connection and "
                 "cancelling its calls")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 3600.0))
      ->group(group);
  app.add_option("--max-connection-idle", o.max_connection_idle_seconds,
                 "Seconds a connection without calls stays open")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 1e7))
      ->group(group);
  app.add_option("--shutdown-grace", o.shutdown_grace_seconds,
                 "Seconds calls in flight get to finish after SIGTERM/SIGINT")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber)
      ->group(group);
  app.add_option("--peer-timeout", o.peer_timeout_seconds,
                 "Seconds without word from a rank (each sends a heartbeat every tenth of it) "
                 "before it counts as lost: its calls get UNAVAILABLE naming its host and the job "
                 "ends, for its supervisor to start again on the hosts left")
      ->capture_default_str()
      ->check(CLI::Range(0.5, 3600.0))
      ->group(group);
}

void AddTracingOptions(CLI::App& app, ServerOptions& o) {
  app.add_flag("--seam-test,!--no-seam-test", o.seam_test,
               "Hold the neighbours' facets around each chunk's seams in its scene, and test "
               "slivers in f64 on the f64 ray: no cracks between chunks (--no-seam-test: faster "
               "on thin vegetation, and rays aimed exactly at seams may leak)")
      ->capture_default_str()
      ->group(AdvancedGroup("tracing"));
}

// Options that are gone: each names what replaced it, on the command line or in --config.
void AddRetiredOptions(CLI::App& app) {
  const auto layout = [&](const char* name, const char* instead) {
    AddRetiredOption(app, name, absl::StrCat(name, " was replaced by --layout ", instead));
  };
  layout("--quads", "quads (the default)");
  layout("--no-quads", "triangles");
  layout("--grids", "grids");
  layout("--no-grids", "quads (the default)");
  layout("--compact", "compact (or grids,compact, triangles,compact)");
  layout("--refine-hits", "refined (or grids,refined, ...)");
  layout("--no-refine-hits", "without refined (the default)");
  const auto removed = [&](const char* name, const char* why) {
    AddRetiredOption(app, name, absl::StrCat(name, " was removed: ", why));
  };
  removed("--block-heap", "mortard uses glibc's malloc (and --heap-trim-interval)");
  removed("--no-block-heap", "mortard uses glibc's malloc (and --heap-trim-interval)");
  removed("--facet-query-on-rank0",
          "at np > 1 each facet's owner makes and traces its FacetQuery rays");
  removed("--vertex-frame", "vertices are always f32 relative to their chunk's origin");
  removed("--robust", "scenes are always Embree robust scenes");
  removed("--no-robust", "scenes are always Embree robust scenes (--no-seam-test is faster)");
  removed("--build-quality", "BVHs are built at Embree's medium quality");
  removed("--block-rays", "rays are traced in tasks of 256");
}

}  // namespace

raycast::ChunkSceneOptions ServerOptions::SceneOptions() const {
  raycast::ChunkSceneOptions o;
  o.frame = raycast::SceneFrame::kChunk;
  o.quality = raycast::BuildQuality::kMedium;
  o.robust = true;
  o.seam_test = seam_test;
  // Validate() refuses any layout ApplyLayout does; a refused one would leave the default.
  raycast::ApplyLayout(layout, o).IgnoreError();
  return o;
}

void AddServerOptions(CLI::App& app, ServerOptions& o) {
  UseAdvancedHelp(app);
  app.set_config("--config", "", "TOML or INI file with any of these options; flags override it");
  // A misspelt key would silently keep its default.
  app.allow_config_extras(CLI::config_extras_mode::error);
  AddSceneOptions(app, o);
  AddEndpointOptions(app, o);
  AddSecurityOptions(app, o);
  AddServingOptions(app, o);
  AddLogOptions(app, o.quiet, o.log_color, kLogging, AdvancedGroup("logging"));
  partition::AddChunkingOptions(app, AdvancedGroup("partitioning"), o.min_facets_per_chunk,
                                o.max_facets_per_chunk, o.max_exchange_bytes);
  AddAdvancedSecurityOptions(app, o);
  AddCallLimitOptions(app, o);
  AddMemoryOptions(app, o);
  AddConnectionOptions(app, o);
  AddTracingOptions(app, o);
  AddRetiredOptions(app);
}

absl::Status Validate(const ServerOptions& o) {
  if (o.listen.empty()) return absl::InvalidArgumentError("--listen is empty");
  if (o.listen.find(':') == std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen ", o.listen, ": expected HOST:PORT, e.g. 127.0.0.1:50051"));
  }
  if (o.tls_cert.empty() != o.tls_key.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together: give both or neither");
  }
  if (!o.tls_client_ca.empty() && o.tls_cert.empty()) {
    return absl::InvalidArgumentError(
        "--tls-client-ca needs --tls-cert and --tls-key (mutual TLS is TLS first)");
  }
  raycast::ChunkSceneOptions scene;
  if (absl::Status st = raycast::ApplyLayout(o.layout, scene); !st.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("--layout ", st.message()));
  }
  return absl::OkStatus();
}

}  // namespace mortar::server
