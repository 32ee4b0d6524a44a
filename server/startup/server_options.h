// Every setting of mortard, from flags or a config file (flags override the file). `mortard --help`
// lists the ones an operator sets; --help-all adds the advanced groups.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/status.h"
#include "raycast/chunk_scene.h"

namespace mortar::server {

// The routing window's default: rays a rank, so that every rank has work for all its tracing
// threads while rank 0 holds the routing state of at most this many rays a rank.
inline constexpr uint64_t kRoutingWindowPerRank = 131072;

struct ServerOptions {
  std::string mesh_path;
  uint64_t min_facets_per_chunk = 100000;
  // M (FORMATS.md §2.1): cells above it split; 0: no splitting; -1: 4 × min_facets_per_chunk.
  int64_t max_facets_per_chunk = -1;
  // M as a number.
  uint64_t MaxFacetsPerChunk() const {
    return max_facets_per_chunk < 0 ? 4 * min_facets_per_chunk
                                    : static_cast<uint64_t>(max_facets_per_chunk);
  }
  uint64_t max_exchange_bytes = uint64_t{512} << 20;
  std::string cache_dir;  // empty: partition in memory only
  std::string listen = "127.0.0.1:50051";
  // Which ranks serve gRPC (server/startup/gateway_plan.h): rank0, node (each host's lowest rank)
  // or all; and the host name or address clients reach a gateway by ("{host}", "{ip:CIDR}").
  std::string gateways = "node";
  std::string advertise_host;
  // Who may call (server/service/security.h): TLS from PEM files, mutual with a client CA;
  // bearer tokens.
  std::string tls_cert, tls_key, tls_client_ca;
  std::string token_file;
  bool open_health = true;      // grpc.health.v1.Health answers without a token
  bool allow_insecure = false;  // listen off loopback with neither TLS nor tokens
  std::string pid_file;
  uint64_t max_batch_rays = uint64_t{1} << 20;
  uint32_t max_hits = 64;                       // IntersectAll: the largest RayBatch.max_hits
  uint64_t max_batch_hits = uint64_t{1} << 22;  // IntersectAll: rays x max_hits of one batch
  uint32_t max_rays_per_facet = 4096;           // FacetQuery: the largest rays_per_facet
  uint32_t max_sun_directions = 1440;           // FacetQuery: a day at one a minute
  uint64_t max_message_bytes = uint64_t{64} << 20;
  // Rays each gateway holds for calls at once (server/engine/ray_budget.h); 0: no cap.
  uint64_t max_inflight_rays = uint64_t{1} << 24;
  // Rays the gateways route at once, over all of them (Engine::Submit's routing window, each
  // gateway an equal share); 0: kRoutingWindowPerRank a rank.
  uint64_t routing_window_rays = 0;
  uint64_t RoutingWindow(int ranks, int gateway_count = 1) const {
    const uint64_t total = routing_window_rays > 0
                               ? routing_window_rays
                               : kRoutingWindowPerRank * static_cast<uint64_t>(ranks);
    return std::max<uint64_t>(1, total / static_cast<uint64_t>(gateway_count));
  }
  // gRPC's resource quota on rank 0: memory for connections and messages being read; 0: none.
  uint64_t max_grpc_memory = 0;
  // HTTP/2 keepalive: rank 0 pings a connection idle this long and drops it when no answer comes
  // within the timeout, ending its calls (a client that died holds nothing for hours).
  double keepalive_seconds = 30;
  double keepalive_timeout_seconds = 10;
  double max_connection_idle_seconds = 3600;  // a connection without calls is closed after this
  // glibc malloc arenas (M_ARENA_MAX): each keeps what it freed (mortard never trims below 1 GiB),
  // so more arenas hold more (docs/decisions.md, glibc's malloc); 0: glibc's default.
  int malloc_arenas = 2;
  // Every rank looks at its heap this often and gives free memory back to the kernel when much
  // of it is resident (server/startup/heap_trimmer.h); 0: never, and RSS stays at the highest
  // peak.
  double heap_trim_seconds = 30;
  double request_timeout_seconds = 600;  // the server's own deadline for calls without one
  double shutdown_grace_seconds = 30;    // how long calls in flight may take to finish on stop
  // A rank not heard from for this long is lost and the job ends (server/engine/peer_watch.h).
  double peer_timeout_seconds = 5;
  int threads = 0;  // tracing threads per rank; 0: cores / ranks on the node
  // The scene's memory layout (raycast/scene_layout.h): "quads", "grids,compact", ...
  std::string layout = "quads";
  // Halos at chunk seams and the f64 sliver test: with Embree's robust mode (always on), no
  // cracks within or between chunks (tests/accuracy; docs/design.md, Chunk scenes).
  bool seam_test = true;
  bool quiet = false;
  std::string log_color = "auto";  // ANSI colours in log lines: auto, always, never

  // The Embree scene options these settings ask for (Validate() first): always robust, f32
  // vertices in each chunk's own frame, Embree's medium build quality, and the layout.
  raycast::ChunkSceneOptions SceneOptions() const;
};

// The largest batch a rank-to-rank message can carry (MPI counts are int).
inline constexpr uint64_t kMaxBatchRaysLimit = uint64_t{1} << 24;
// IntersectAll's bounds: rank 0 holds max_hits + 1 crossings of 48 bytes for every ray of a batch.
inline constexpr uint32_t kMaxHitsLimit = 4096;
inline constexpr uint64_t kMaxBatchHitsLimit = uint64_t{1} << 26;

// Registers every option on `app` (including --config and --help-all), and the names of removed
// ones, which fail the parse naming their replacement.
void AddServerOptions(CLI::App& app, ServerOptions& options);

// Cross-field checks CLI11 can't express.
absl::Status Validate(const ServerOptions& options);

}  // namespace mortar::server
