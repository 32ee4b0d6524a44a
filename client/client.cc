#include "client/client.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/channel_arguments.h>

#include <algorithm>
#include <chrono>
#include <thread>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/grpc_status.h"
#include "client/rpc_messages.h"
#include "client/stream_call.h"
#include "common/file_io.h"
#include "common/status_macros.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace mortar::client {
namespace {

constexpr int kMaxMessageBytes = 1 << 30;
constexpr uint64_t kGrpcDefaultMessageBytes = 4 << 20;
constexpr uint64_t kMessageHeadroomBytes = 4096;
// The largest message the client makes unless told otherwise: big enough that per-message costs
// vanish, small enough that a large input streams with several messages in flight, so encoding,
// tracing and decoding overlap (one 1M-ray message serialises all three).
constexpr uint64_t kDefaultMaxRaysPerMessage = uint64_t{1} << 16;

// A RaySource giving `rays` as its one block.
RaySource OneBlock(std::span<const Ray> rays) {
  return [rays, given = false]() mutable -> absl::StatusOr<std::span<const Ray>> {
    if (given) return std::span<const Ray>();
    given = true;
    return rays;
  };
}

// The first two messages of a call: a call of one message (second.rays == 0) goes unary, more
// stream. first.rays == 0: there is no ray at all.
absl::Status FirstMessages(MessageSource& source, MessageSource::Message& first,
                           MessageSource::Message& second) {
  MORTAR_ASSIGN_OR_RETURN(first.rays, source.Next(first.batch));
  if (first.rays == 0) return absl::OkStatus();
  MORTAR_ASSIGN_OR_RETURN(second.rays, source.Next(second.batch));
  return absl::OkStatus();
}

std::chrono::system_clock::time_point After(double seconds) {
  return std::chrono::system_clock::now() +
         std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6));
}

// TLS credentials when the options name a CA, else insecure ones.
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentials(
    const ClientOptions& options, grpc::ChannelArguments& args) {
  if (options.tls_ca.empty()) {
    if (!options.tls_cert.empty() || !options.tls_key.empty() || !options.tls_server_name.empty()) {
      return absl::InvalidArgumentError(
          "a client certificate or TLS server name without a CA: give the CA (--tls-ca) too");
    }
    return grpc::InsecureChannelCredentials();
  }
  if (options.tls_cert.empty() != options.tls_key.empty()) {
    return absl::InvalidArgumentError(
        "a client certificate needs its key and the key its certificate: give both");
  }
  grpc::SslCredentialsOptions ssl;
  MORTAR_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadPemFile(options.tls_ca, "TLS CA"));
  if (!options.tls_cert.empty()) {
    MORTAR_ASSIGN_OR_RETURN(ssl.pem_cert_chain,
                            ReadPemFile(options.tls_cert, "client certificate"));
    MORTAR_ASSIGN_OR_RETURN(ssl.pem_private_key, ReadPemFile(options.tls_key, "client key"));
  }
  if (!options.tls_server_name.empty()) {
    args.SetSslTargetNameOverride(options.tls_server_name);
  }
  return grpc::SslCredentials(ssl);
}

}  // namespace

absl::StatusOr<std::string> ReadClientToken(const std::string& path) {
  absl::StatusOr<std::string> text = ReadWholeFile(path);
  if (!text.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("token file ", path, ": ", text.status().message()));
  }
  for (absl::string_view line : absl::StrSplit(*text, '\n')) {
    line = absl::StripAsciiWhitespace(line);
    if (!line.empty() && line.front() != '#') return std::string(line);
  }
  return absl::InvalidArgumentError(absl::StrCat("token file ", path, ": no token in it"));
}

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const ClientOptions& options) {
  if (options.target.empty()) return absl::InvalidArgumentError("no server target given");
  if (options.max_in_flight < 1) {
    return absl::InvalidArgumentError("max_in_flight must be at least 1");
  }
  MORTAR_RETURN_IF_ERROR(ValidClientHitFields(options.hit_fields));
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  args.SetMaxSendMessageSize(kMaxMessageBytes);
  // A client started with (or before) its server should not sit out long reconnect backoffs.
  // Not GRPC_ARG_MIN_RECONNECT_BACKOFF_MS: gRPC also takes it as the timeout of each connection
  // attempt, and at 100 ms a loaded server's handshake failed calls with UNAVAILABLE.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  // During a call, a server that went silent (its host or its network gone) is noticed within
  // 7 s instead of the kernel's TCP timeout: a ping every 4 s, 3 s for its answer, and pings go
  // on while nothing else can be sent (gRPC stops after 2 such pings by default). mortard
  // answers pings at any rate.
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 4000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 3000);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  MORTAR_ASSIGN_OR_RETURN(std::shared_ptr<grpc::ChannelCredentials> credentials,
                          ChannelCredentials(options, args));
  std::shared_ptr<grpc::Channel> channel =
      grpc::CreateCustomChannel(options.target, credentials, args);
  if (channel == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat("cannot create a channel to ", options.target));
  }
  return std::unique_ptr<Client>(new Client(options, std::move(channel)));
}

Client::Client(ClientOptions options, std::shared_ptr<grpc::Channel> channel)
    : options_(std::move(options)),
      channel_(std::move(channel)),
      stub_(v1::RayService::NewStub(channel_)) {}

void Client::PrepareContext(grpc::ClientContext& context) const {
  if (options_.deadline_seconds > 0) context.set_deadline(After(options_.deadline_seconds));
  if (!options_.token.empty()) context.AddMetadata("authorization", "Bearer " + options_.token);
}

absl::Status Client::WaitForServing(double timeout_seconds) {
  auto health = grpc::health::v1::Health::NewStub(channel_);
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::microseconds(static_cast<int64_t>(timeout_seconds * 1e6));
  std::string last = "no answer";
  for (;;) {
    grpc::ClientContext context;
    if (!options_.token.empty()) context.AddMetadata("authorization", "Bearer " + options_.token);
    context.set_deadline(After(std::clamp(timeout_seconds, 0.05, 1.0)));
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    grpc::Status status = health->Check(&context, request, &response);
    if (status.ok() && response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
      return absl::OkStatus();
    }
    last = status.ok()
               ? absl::StrCat(
                     "health status ",
                     grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status()))
               : absl::StrCat(absl::StatusCodeToString(ToAbslStatus(status).code()), ": ",
                              status.error_message());
    if (std::chrono::steady_clock::now() >= deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return absl::DeadlineExceededError(absl::StrCat("server ", options_.target, " not SERVING after ",
                                                  timeout_seconds, " s; last seen: ", last));
}

absl::StatusOr<v1::SceneInfo> Client::GetSceneInfo() {
  grpc::ClientContext context;
  PrepareContext(context);
  v1::SceneInfo info;
  MORTAR_RETURN_IF_ERROR(ToAbslStatus(stub_->GetSceneInfo(&context, {}, &info)));
  return info;
}

absl::StatusOr<uint64_t> Client::RaysPerMessage() {
  if (options_.max_rays_per_message > 0) return options_.max_rays_per_message;
  if (rays_per_message_ > 0) return rays_per_message_;
  MORTAR_ASSIGN_OR_RETURN(v1::SceneInfo info, GetSceneInfo());
  const uint64_t bytes =
      info.max_message_bytes() > 0 ? info.max_message_bytes() : kGrpcDefaultMessageBytes;
  uint64_t rays = bytes > kMessageHeadroomBytes ? (bytes - kMessageHeadroomBytes) / 72 : 1;
  if (info.max_batch_rays() > 0) rays = std::min(rays, info.max_batch_rays());
  max_batch_hits_ = info.max_batch_hits();
  rays = std::min(rays, kDefaultMaxRaysPerMessage);
  rays_per_message_ = std::max<uint64_t>(rays, 1);
  return rays_per_message_;
}

absl::Status Client::Run(bool occlusion, const RaySource& next, const HitSink* hit_sink,
                         const OcclusionSink* occlusion_sink, uint64_t total_rays, Hit* hit_out,
                         uint8_t* occluded_out) {
  last_stats_.Clear();
  MORTAR_ASSIGN_OR_RETURN(uint64_t per_message, RaysPerMessage());
  const uint32_t fields = occlusion ? kAllHitFields : options_.hit_fields;
  MessageSource source(next, per_message, fields, options_.ray_precision);
  last_f64_rays_ = 0;
  absl::Cleanup count_f64 = [&] { last_f64_rays_ = source.f64_rays(); };
  MessageSource::Message first, second;
  MORTAR_RETURN_IF_ERROR(FirstMessages(source, first, second));
  if (first.rays == 0) return absl::OkStatus();

  uint64_t done = 0;
  std::vector<Hit> hits;  // one message's answers for a sink, reused message after message
  std::vector<uint8_t> occluded;
  // Validates and delivers one answer; `Answer` is HitBatch or OcclusionBatch.
  auto deliver = [&](const auto& answer, const MessageInfo& m) -> absl::Status {
    AddStats(answer.stats(), last_stats_);
    if constexpr (std::is_same_v<std::decay_t<decltype(answer)>, v1::HitBatch>) {
      if (hit_out != nullptr) {
        MORTAR_RETURN_IF_ERROR(DecodeHitsInto(answer, m, {hit_out + m.first_ray, m.rays}, fields));
      } else {
        hits.resize(m.rays);
        MORTAR_RETURN_IF_ERROR(DecodeHitsInto(answer, m, hits, fields));
        MORTAR_RETURN_IF_ERROR((*hit_sink)(hits));
      }
    } else {
      if (occluded_out != nullptr) {
        MORTAR_RETURN_IF_ERROR(
            DecodeOcclusionInto(answer, m, {occluded_out + m.first_ray, m.rays}));
      } else {
        occluded.resize(m.rays);
        MORTAR_RETURN_IF_ERROR(DecodeOcclusionInto(answer, m, occluded));
        MORTAR_RETURN_IF_ERROR((*occlusion_sink)(occluded));
      }
    }
    done += m.rays;
    if (options_.progress) options_.progress(done, total_rays);
    return absl::OkStatus();
  };

  grpc::ClientContext context;
  PrepareContext(context);
  const MessageInfo only{0, 0, first.rays};
  if (second.rays == 0) {  // one message: the unary RPC, whose errors name rays of the input
    if (occlusion) {
      v1::OcclusionBatch answer;
      MORTAR_RETURN_IF_ERROR(ToAbslStatus(stub_->Occluded(&context, first.batch, &answer)));
      return deliver(answer, only);
    }
    v1::HitBatch answer;
    MORTAR_RETURN_IF_ERROR(ToAbslStatus(stub_->Intersect(&context, first.batch, &answer)));
    return deliver(answer, only);
  }
  if (occlusion) {
    StreamCall<v1::OcclusionBatch> call(
        context, [this](auto* c, auto* reactor) { stub_->async()->OccludedStream(c, reactor); },
        options_.max_in_flight);
    return call.Run(source, std::move(first), std::move(second), deliver);
  }
  StreamCall<v1::HitBatch> call(
      context, [this](auto* c, auto* reactor) { stub_->async()->IntersectStream(c, reactor); },
      options_.max_in_flight);
  return call.Run(source, std::move(first), std::move(second), deliver);
}

absl::Status Client::IntersectBlocks(const RaySource& next, const HitSink& sink,
                                     uint64_t total_rays) {
  return Run(false, next, &sink, nullptr, total_rays);
}

absl::Status Client::OccludedBlocks(const RaySource& next, const OcclusionSink& sink,
                                    uint64_t total_rays) {
  return Run(true, next, nullptr, &sink, total_rays);
}

// The span forms: the whole input is one block, answered straight into place.
absl::Status Client::IntersectInto(std::span<const Ray> rays, std::span<Hit> hits) {
  if (hits.size() != rays.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("IntersectInto: ", rays.size(), " rays but ", hits.size(), " hit slots"));
  }
  return Run(false, OneBlock(rays), nullptr, nullptr, rays.size(), hits.data(), nullptr);
}

absl::Status Client::OccludedInto(std::span<const Ray> rays, std::span<uint8_t> occluded) {
  if (occluded.size() != rays.size()) {
    return absl::InvalidArgumentError(absl::StrCat("OccludedInto: ", rays.size(), " rays but ",
                                                   occluded.size(), " flag slots"));
  }
  return Run(true, OneBlock(rays), nullptr, nullptr, rays.size(), nullptr, occluded.data());
}

absl::StatusOr<std::vector<Hit>> Client::Intersect(std::span<const Ray> rays) {
  std::vector<Hit> hits(rays.size());
  MORTAR_RETURN_IF_ERROR(IntersectInto(rays, hits));
  return hits;
}

absl::StatusOr<std::vector<uint8_t>> Client::Occluded(std::span<const Ray> rays) {
  std::vector<uint8_t> occluded(rays.size());
  MORTAR_RETURN_IF_ERROR(OccludedInto(rays, occluded));
  return occluded;
}

absl::Status Client::IntersectAllBlocks(const RaySource& next, uint32_t max_hits,
                                        const MultiHitSink& sink, uint64_t total_rays) {
  last_stats_.Clear();
  if (max_hits == 0) return absl::InvalidArgumentError("max_hits is 0: ask for 1 hit or more");
  MORTAR_ASSIGN_OR_RETURN(uint64_t per_message, RaysPerMessage());
  if (max_batch_hits_ == 0 && options_.max_rays_per_message == 0) {
    // The option gave the message size: the batch-hits bound still comes from the server.
    MORTAR_ASSIGN_OR_RETURN(v1::SceneInfo info, GetSceneInfo());
    max_batch_hits_ = info.max_batch_hits();
  }
  if (max_batch_hits_ > 0) {
    per_message = std::max<uint64_t>(1, std::min(per_message, max_batch_hits_ / max_hits));
  }
  const uint32_t fields = options_.hit_fields;
  MessageSource source(next, per_message, fields, options_.ray_precision);
  source.set_max_hits(max_hits);
  last_f64_rays_ = 0;
  absl::Cleanup count_f64 = [&] { last_f64_rays_ = source.f64_rays(); };
  MessageSource::Message first, second;
  MORTAR_RETURN_IF_ERROR(FirstMessages(source, first, second));
  if (first.rays == 0) return absl::OkStatus();
  uint64_t done = 0;
  MultiHits part;  // one message's answers, reused message after message
  auto deliver = [&](const v1::MultiHitBatch& answer, const MessageInfo& m) -> absl::Status {
    AddStats(answer.stats(), last_stats_);
    part.count.clear();
    part.more.clear();
    part.offset.assign(1, 0);
    part.hits.clear();
    MORTAR_RETURN_IF_ERROR(DecodeMultiHits(answer, m, max_hits, fields, part));
    MORTAR_RETURN_IF_ERROR(sink(part));
    done += m.rays;
    if (options_.progress) options_.progress(done, total_rays);
    return absl::OkStatus();
  };
  grpc::ClientContext context;
  PrepareContext(context);
  if (second.rays == 0) {
    v1::MultiHitBatch answer;
    MORTAR_RETURN_IF_ERROR(ToAbslStatus(stub_->IntersectAll(&context, first.batch, &answer)));
    return deliver(answer, MessageInfo{0, 0, first.rays});
  }
  StreamCall<v1::MultiHitBatch> call(
      context, [this](auto* c, auto* reactor) { stub_->async()->IntersectAllStream(c, reactor); },
      options_.max_in_flight);
  return call.Run(source, std::move(first), std::move(second), deliver);
}

absl::StatusOr<MultiHits> Client::IntersectAll(std::span<const Ray> rays, uint32_t max_hits) {
  MultiHits all;
  all.count.reserve(rays.size());
  all.more.reserve(rays.size());
  all.offset.reserve(rays.size() + 1);
  MORTAR_RETURN_IF_ERROR(IntersectAllBlocks(
      OneBlock(rays), max_hits,
      [&](const MultiHits& part) {
        all.count.insert(all.count.end(), part.count.begin(), part.count.end());
        all.more.insert(all.more.end(), part.more.begin(), part.more.end());
        const uint64_t base = all.hits.size();
        for (size_t i = 1; i < part.offset.size(); ++i) all.offset.push_back(base + part.offset[i]);
        all.hits.insert(all.hits.end(), part.hits.begin(), part.hits.end());
        return absl::OkStatus();
      },
      rays.size()));
  return all;
}

absl::Status Client::FacetQuery(const v1::FacetQueryRequest& request, const FacetValuesSink& sink) {
  last_stats_.Clear();
  constexpr int kIdsPerCall = 1 << 20;
  uint64_t total = request.ids_size();
  if (request.ids_size() == 0) {
    MORTAR_ASSIGN_OR_RETURN(v1::SceneInfo info, GetSceneInfo());
    total = request.count() > 0                    ? request.count()
            : request.first() < info.facet_count() ? info.facet_count() - request.first()
                                                   : 0;
  }
  const size_t dirs = static_cast<size_t>(request.sun_directions_size());
  uint64_t done = 0, block = 0;
  for (int first_id = 0; first_id == 0 || first_id < request.ids_size(); first_id += kIdsPerCall) {
    v1::FacetQueryRequest part = request;
    uint64_t expected = total;
    if (request.ids_size() > 0) {
      const int n = std::min(kIdsPerCall, request.ids_size() - first_id);
      part.clear_ids();
      part.mutable_ids()->Add(request.ids().begin() + first_id,
                              request.ids().begin() + first_id + n);
      expected = static_cast<uint64_t>(n);
    }
    grpc::ClientContext context;
    PrepareContext(context);
    std::unique_ptr<grpc::ClientReader<v1::FacetValues>> reader = stub_->FacetQuery(&context, part);
    v1::FacetValues values;
    uint64_t got = 0;
    absl::Status local;
    while (reader->Read(&values)) {
      const size_t m = static_cast<size_t>(values.ids_size());
      const size_t sky = request.rays_per_facet() > 0 ? m : 0;
      if (m == 0 || got + m > expected || static_cast<size_t>(values.skyview_size()) != sky ||
          values.lit().size() != m * dirs) {
        local = absl::InternalError(
            absl::StrCat("FacetQuery block ", block, ": ", m, " ids, ", values.skyview_size(),
                         " skyview values and ", values.lit().size(), " lit flags (expected ", sky,
                         " and ", m * dirs, ", at most ", expected - got, " facets left)"));
        break;
      }
      AddStats(values.stats(), last_stats_);
      local = sink(values);
      if (!local.ok()) break;
      got += m;
      done += m;
      ++block;
      if (options_.progress) options_.progress(done, total);
    }
    if (!local.ok()) context.TryCancel();
    const grpc::Status status = reader->Finish();
    if (!local.ok()) return local;
    MORTAR_RETURN_IF_ERROR(ToAbslStatus(status));
    if (got != expected) {
      return absl::InternalError(
          absl::StrCat("FacetQuery: the server answered ", got, " of ", expected, " facets"));
    }
    if (request.ids_size() == 0) break;
  }
  return absl::OkStatus();
}

std::unique_ptr<FacetCursor> Client::OpenFacets(const v1::FacetRequest& request) {
  return std::make_unique<FacetCursor>(*stub_, request,
                                       [this](grpc::ClientContext& c) { PrepareContext(c); });
}

}  // namespace mortar::client
