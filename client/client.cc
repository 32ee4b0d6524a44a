// Client's ray calls: messages cut from the input, one message by the unary RPC, more streamed
// (client/stream_call.h with one gateway, client/spread_stream.h with several).
#include "client/client.h"

#include <algorithm>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "client/gateway_pool.h"
#include "client/grpc_status.h"
#include "client/rpc_messages.h"
#include "client/spread_stream.h"
#include "client/stream_call.h"
#include "common/status_macros.h"

namespace mortar::client {
namespace {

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

// The messages after the first two on one stream when there is one gateway (as before there
// were several), else spread over a stream per gateway. `open` starts the RPC on a stub.
template <typename Answer, typename Open, typename Deliver>
absl::Status Stream(GatewayPool& pool, int max_in_flight, const char* what, const Open& open,
                    MessageSource& source, MessageSource::Message first,
                    MessageSource::Message second, Deliver& deliver) {
  if (pool.size() > 1) {
    SpreadStream<Answer> call(pool, what, open, max_in_flight);
    return call.Run(source, std::move(first), std::move(second), deliver);
  }
  grpc::ClientContext context;
  pool.Prepare(context, pool.CallDeadline());
  StreamCall<Answer> call(
      context, [&](grpc::ClientContext* c, auto* reactor) { open(pool.stub(0), c, reactor); },
      max_in_flight);
  return call.Run(source, std::move(first), std::move(second), deliver);
}

// A ray RPC by its unary and streaming forms.
template <typename Answer>
struct RayRpc {
  const char* name;
  const char* stream_name;
  grpc::Status (*unary)(GatewayPool::Stub& stub, grpc::ClientContext& context,
                        const v1::RayBatch& batch, Answer* answer);
  void (*stream)(GatewayPool::Stub& stub, grpc::ClientContext* context,
                 grpc::ClientBidiReactor<v1::RayBatch, Answer>* reactor);
};

const RayRpc<v1::HitBatch> kIntersect{
    "Intersect", "IntersectStream",
    [](auto& stub, auto& context, const auto& batch, auto* answer) {
      return stub.Intersect(&context, batch, answer);
    },
    [](auto& stub, auto* context, auto* reactor) {
      stub.async()->IntersectStream(context, reactor);
    }};
const RayRpc<v1::OcclusionBatch> kOccluded{
    "Occluded", "OccludedStream",
    [](auto& stub, auto& context, const auto& batch, auto* answer) {
      return stub.Occluded(&context, batch, answer);
    },
    [](auto& stub, auto* context, auto* reactor) {
      stub.async()->OccludedStream(context, reactor);
    }};
const RayRpc<v1::MultiHitBatch> kIntersectAll{
    "IntersectAll", "IntersectAllStream",
    [](auto& stub, auto& context, const auto& batch, auto* answer) {
      return stub.IntersectAll(&context, batch, answer);
    },
    [](auto& stub, auto* context, auto* reactor) {
      stub.async()->IntersectAllStream(context, reactor);
    }};

// A call's messages: one goes by the unary RPC (whose errors name rays of the input), more
// stream. The unary call moves to another gateway on UNAVAILABLE (GatewayPool::Unary).
template <typename Answer, typename Deliver>
absl::Status Send(GatewayPool& pool, int max_in_flight, const RayRpc<Answer>& rpc,
                  MessageSource& source, MessageSource::Message first,
                  MessageSource::Message second, Deliver& deliver) {
  if (second.rays == 0) {
    Answer answer;
    MORTAR_RETURN_IF_ERROR(pool.Unary(rpc.name, first.rays, [&](auto& stub, auto& context) {
      answer.Clear();
      return rpc.unary(stub, context, first.batch, &answer);
    }));
    return deliver(answer, MessageInfo{0, 0, first.rays});
  }
  return Stream<Answer>(pool, max_in_flight, rpc.stream_name, rpc.stream, source, std::move(first),
                        std::move(second), deliver);
}

}  // namespace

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

  if (occlusion) {
    return Send(*pool_, options_.max_in_flight, kOccluded, source, std::move(first),
                std::move(second), deliver);
  }
  return Send(*pool_, options_.max_in_flight, kIntersect, source, std::move(first),
              std::move(second), deliver);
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
  return Send(*pool_, options_.max_in_flight, kIntersectAll, source, std::move(first),
              std::move(second), deliver);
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

}  // namespace mortar::client
