// mortar::client::Client: the C++ client of mortar.v1.RayService (FORMATS.md §5). It splits ray
// sets into RayBatch messages the server accepts, uses the unary RPCs for one message and the
// streaming RPCs (several messages in flight) for more, and returns answers in ray order.
#pragma once

#include <grpcpp/channel.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/facet_cursor.h"
#include "common/camera.h"
#include "common/hit_fields.h"
#include "common/ray.h"
#include "mortar/v1/mortar.grpc.pb.h"

namespace mortar::client {

// How rays go on the wire (FORMATS.md §5.1). kAuto sends each message in f32 when every ray's
// direction, tnear and tfar are exactly f32 (nothing is lost: 48 bytes a ray), else in f64
// (72 bytes); kF64 always sends f64; kF32 rounds to the nearest f32, as a server older than §5.1
// needs (a flyover ray 10 km out then lands about a millimetre off).
enum class RayPrecision { kAuto, kF32, kF64 };

struct ClientOptions {
  // The server: one gateway as `target` ("host:port" or any gRPC target string), or several as
  // `targets` (SceneInfo.gateways lists a server's), not both. Given several, the client sends
  // each call, and each streamed message, to the gateway with the fewest rays in flight, and
  // moves it to another when one answers UNAVAILABLE (which then rests 1 s, doubling to 8 s);
  // every gateway gives the same answers.
  std::string target;
  std::vector<std::string> targets;
  double deadline_seconds = 0;  // per call (a whole stream is one call); 0 = none
  // 0: derive from the server's SceneInfo as
  // min(max_batch_rays, (max_message_bytes - 4096) / 72, 65536).
  uint64_t max_rays_per_message = 0;
  int max_in_flight = 4;  // streamed messages written ahead of their answers, per gateway
  // The HitBatch fields Intersect asks for (common/hit_fields.h; RayBatch.hit_fields): the
  // others stay at Hit's defaults (t = +inf, facet 2^64-1, u = v = 0, normal 0, material 0).
  // Must name t, facet, material or normals, so that a hit is told from a miss.
  uint32_t hit_fields = kAllHitFields;
  RayPrecision ray_precision = RayPrecision::kAuto;
  // Who the client is (docs/operations.md, Authentication and TLS). TLS when tls_ca is given:
  // the PEM file of the CA that signed the server's certificate; tls_cert and tls_key (PEM files)
  // add a client certificate for mutual TLS; tls_server_name checks the certificate for that name
  // instead of the target's host. A non-empty token goes with every call as "authorization:
  // Bearer token".
  std::string tls_ca, tls_cert, tls_key, tls_server_name;
  std::string token;
  // Called after each answered message with rays done and the total (0 when unknown).
  std::function<void(uint64_t done, uint64_t total)> progress;
};

// The first token of a token file (one a line, blank lines and '#' comments skipped, as mortard's
// --token-file): what a client sends. Errors name the file.
absl::StatusOr<std::string> ReadClientToken(const std::string& path);

// Supplies rays block by block: each call returns the next block, valid until the next call;
// an empty span ends the input. Blocks need not match message sizes.
using RaySource = std::function<absl::StatusOr<std::span<const Ray>>()>;
// Receives answers in ray order, one call per answered message.
using HitSink = std::function<absl::Status(std::span<const Hit>)>;
using OcclusionSink = std::function<absl::Status(std::span<const uint8_t>)>;

// IntersectAll's answers in ray order: ray i's hits are hits[offset[i], offset[i + 1]), in
// increasing t, count[i] of them; more[i] is 1 when the ray crosses more surfaces past them.
struct MultiHits {
  std::vector<uint32_t> count;
  std::vector<uint8_t> more;
  std::vector<uint64_t> offset{0};  // count.size() + 1 entries
  std::vector<Hit> hits;
  std::span<const Hit> of(size_t ray) const {
    return std::span<const Hit>(hits).subspan(offset[ray], count[ray]);
  }
};
// Receives one answered message of IntersectAll (its rays' counts, flags and hits).
using MultiHitSink = std::function<absl::Status(const MultiHits&)>;
// Receives one block of FacetQuery's answer, its shape checked against the request.
using FacetValuesSink = std::function<absl::Status(const mortar::v1::FacetValues&)>;

class GatewayPool;  // client/gateway_pool.h

class Client {
 public:
  // Creates a channel per target (message limits raised to 1 GiB: the server enforces its own).
  // Does not wait for the server. INVALID_ARGUMENT names a bad target or option.
  static absl::StatusOr<std::unique_ptr<Client>> Connect(const ClientOptions& options);
  ~Client();

  // Polls grpc.health.v1.Health/Check (service "") of every target until each is SERVING; on
  // timeout the error names those that are not and what was seen last of each.
  absl::Status WaitForServing(double timeout_seconds);

  absl::StatusOr<mortar::v1::SceneInfo> GetSceneInfo();
  // Every rank's counters (GetStats), from whichever gateway answers.
  absl::StatusOr<mortar::v1::ServerStats> GetStats();

  // Closest hit of every ray, in ray order.
  absl::StatusOr<std::vector<Hit>> Intersect(std::span<const Ray> rays);
  // One 0/1 per ray: any hit within [tnear, tfar].
  absl::StatusOr<std::vector<uint8_t>> Occluded(std::span<const Ray> rays);
  // As above, into the caller's arrays (one slot per ray), which a caller tracing frame after
  // frame can reuse: each message's answers are decoded straight into place. On error the
  // contents are unspecified.
  absl::Status IntersectInto(std::span<const Ray> rays, std::span<Hit> hits);
  absl::Status OccludedInto(std::span<const Ray> rays, std::span<uint8_t> occluded);

  // Streaming forms for inputs of any size. `next` may be called from a helper thread, `sink`
  // and the progress callback are called from the calling thread; none concurrently with itself.
  // Errors from `next` and `sink` are returned unchanged. `total_rays` only feeds progress.
  // With several targets the messages go out on a stream per gateway and the answers still come
  // to `sink` in ray order; a stream ending UNAVAILABLE has its unanswered messages resent on
  // the others.
  absl::Status IntersectBlocks(const RaySource& next, const HitSink& sink, uint64_t total_rays = 0);
  absl::Status OccludedBlocks(const RaySource& next, const OcclusionSink& sink,
                              uint64_t total_rays = 0);

  // Every surface each ray crosses, nearest first, up to `max_hits` a ray (IntersectAll; 1 to
  // SceneInfo.max_hits), each crossing once (docs/design.md, the crossing rule), with the options'
  // hit_fields. Messages hold at most SceneInfo.max_batch_hits / max_hits rays.
  absl::StatusOr<MultiHits> IntersectAll(std::span<const Ray> rays, uint32_t max_hits);
  absl::Status IntersectAllBlocks(const RaySource& next, uint32_t max_hits,
                                  const MultiHitSink& sink, uint64_t total_rays = 0);

  // Per-facet sky-view factors and sun visibility evaluated on the server (FacetQuery): the
  // request's facets in order, block by block to `sink`. A list of more than 2^20 ids goes as
  // several calls. Each block's shape (ids, skyview and lit values per facet) is checked
  // (INTERNAL naming the block); progress counts facets. A call that ends UNAVAILABLE goes on on
  // another gateway from the first facet not yet answered: a facet's values depend on its id and
  // the request alone, so the blocks are those one call would have given.
  absl::Status FacetQuery(const mortar::v1::FacetQueryRequest& request,
                          const FacetValuesSink& sink);

  // A camera frame generated and traced on the server (TraceCamera, common/camera.h): the hit
  // of every pixel, row-major from the top-left, into `hits` (width x height slots), with the
  // options' hit_fields. Bit for bit the frame's rays (Camera::PixelRay) sent to IntersectInto
  // in f64. `rows_per_message` 0: the server's choice. The camera is checked here first
  // (INVALID_ARGUMENT naming the field); progress counts pixels. A frame that ends UNAVAILABLE
  // is traced again whole on another gateway, over the rows already written (CameraRequest
  // cannot ask for the rest of a frame).
  absl::Status TraceCamera(const CameraSpec& camera, std::span<Hit> hits,
                           uint32_t rows_per_message = 0);

  // Server statistics summed over the messages of the last Intersect/Occluded call (ranks_used
  // is the maximum, as a sum of it means nothing).
  const mortar::v1::TraceStats& last_stats() const { return last_stats_; }
  // Rays of the last call sent in f64 (the rest went in f32).
  uint64_t last_f64_rays() const { return last_f64_rays_; }

  // The message size in use: the option, or derived from SceneInfo on first use.
  absl::StatusOr<uint64_t> RaysPerMessage();

  // Streams facet geometry (GetFacets) under the call deadline of the options; on UNAVAILABLE
  // it goes on on another gateway after the last facet received.
  std::unique_ptr<FacetCursor> OpenFacets(const mortar::v1::FacetRequest& request);

 private:
  Client(ClientOptions options, std::unique_ptr<GatewayPool> pool);
  // One part of FacetQuery: its facets (`expected` of them) to `sink`, resumed on another
  // gateway after UNAVAILABLE; `done` and `block` count over the parts.
  absl::Status FacetQueryPart(const mortar::v1::FacetQueryRequest& part, uint64_t expected,
                              uint64_t total, const FacetValuesSink& sink, uint64_t& done,
                              uint64_t& block);
  // Answers go to the sinks, or (when given) straight into hit_out / occluded_out at their rays.
  absl::Status Run(bool occlusion, const RaySource& next, const HitSink* hit_sink,
                   const OcclusionSink* occlusion_sink, uint64_t total_rays,
                   Hit* hit_out = nullptr, uint8_t* occluded_out = nullptr);

  ClientOptions options_;
  std::unique_ptr<GatewayPool> pool_;  // the channels, one per target
  uint64_t rays_per_message_ = 0;
  uint64_t max_batch_hits_ = 0;  // SceneInfo's, once RaysPerMessage has read it
  mortar::v1::TraceStats last_stats_;
  uint64_t last_f64_rays_ = 0;
};

}  // namespace mortar::client
