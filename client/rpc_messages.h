// The message layer of the client: packing rays into RayBatch messages, checking and unpacking
// the answers, and naming a server-reported ray by its index in the whole input.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/client.h"
#include "common/hit_fields.h"
#include "common/ray.h"
#include "mortar/v1/mortar.pb.h"

namespace mortar::client {

// Where one message sits in the input.
struct MessageInfo {
  uint64_t index = 0;      // 0-based message number within the call
  uint64_t first_ray = 0;  // index in the whole input of the message's ray 0
  uint64_t rays = 0;
};

// Cuts the blocks of a RaySource into RayBatch messages of at most `max_rays` rays each.
class MessageSource {
 public:
  struct Message {
    v1::RayBatch batch;
    uint64_t rays = 0;
  };

  // `hit_fields` (a HitField mask) goes into every message unless it is every field; the rays go
  // in f32 or f64 as `precision` says.
  MessageSource(const RaySource& next, uint64_t max_rays, uint32_t hit_fields = kAllHitFields,
                RayPrecision precision = RayPrecision::kAuto)
      : next_(next), max_rays_(max_rays), hit_fields_(hit_fields), precision_(precision) {}

  // Fills `batch` with the next message and returns its ray count, 0 at the end of the input.
  // tnear/tfar are left empty when every ray of the message has the defaults (0, +inf).
  absl::StatusOr<uint64_t> Next(v1::RayBatch& batch);
  // Rays of the messages so far that went in f64.
  uint64_t f64_rays() const { return f64_rays_; }
  // IntersectAll: RayBatch.max_hits of every message (0: unset).
  void set_max_hits(uint32_t max_hits) { max_hits_ = max_hits; }

 private:
  const RaySource& next_;
  uint64_t max_rays_;
  uint32_t hit_fields_;
  RayPrecision precision_;
  uint64_t f64_rays_ = 0;
  uint32_t max_hits_ = 0;
  std::span<const Ray> block_;
  size_t position_ = 0;
  bool ended_ = false;
};

// `mask` set to the names of the HitField mask `fields` (cleared: every field).
void SetHitFieldPaths(uint32_t fields, google::protobuf::FieldMask& mask);

// Answers checked against the message they answer: INTERNAL naming the message on a wrong shape.
// The Into forms write the message's m.rays answers to `out` (of that size) and nothing on error.
// `fields` (a HitField mask) are the fields asked for: each must hold a value per ray (material:
// or none, a scene without materials), the others stay at Hit's defaults. A hit is told from a
// miss by its facet, else its t, else its material, else its normal (ValidClientHitFields).
absl::Status DecodeHitsInto(const v1::HitBatch& batch, const MessageInfo& m, std::span<Hit> out,
                            uint32_t fields = kAllHitFields);

// A client's hit_fields: OK when they name t, facet, material or normals, by which a hit is
// told from a miss; else INVALID_ARGUMENT saying so.
absl::Status ValidClientHitFields(uint32_t fields);
absl::Status DecodeOcclusionInto(const v1::OcclusionBatch& batch, const MessageInfo& m,
                                 std::span<uint8_t> out);
absl::StatusOr<std::vector<Hit>> DecodeHits(const v1::HitBatch& batch, const MessageInfo& m);

// One IntersectAll answer, checked against its message (m.rays rays, at most `max_hits` hits a
// ray, `fields` as DecodeHitsInto's): appends each ray's count and more flag, and its hits, to
// the outputs. INTERNAL naming the message on a wrong shape (and a miss among the hits).
absl::Status DecodeMultiHits(const v1::MultiHitBatch& batch, const MessageInfo& m,
                             uint32_t max_hits, uint32_t fields, MultiHits& out);

// Adds one message's statistics to `total` (ranks_used: the maximum).
void AddStats(const v1::TraceStats& stats, v1::TraceStats& total);

// A failed message's status with the first "ray N" of its text, if N is a ray of the message,
// rewritten as "ray N of message K (ray G of the input)"; the rest of the text is kept.
absl::Status AnnotateRayIndex(const absl::Status& status, const MessageInfo& m);

}  // namespace mortar::client
