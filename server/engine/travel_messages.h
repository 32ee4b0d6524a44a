// The messages of rays that go from owner to owner (server/engine/ray_relay.h): a gateway sends
// each ray to the owner of its first chunk, an owner that cannot finish a ray passes it, with its
// best hit so far, straight to the owner of its next chunk, and the owner that finishes a ray
// answers the ray's gateway. Packed as the round messages are (rank_messages.h): trivially
// copyable structs as bytes, every rank running the same binary.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "raycast/trace_item.h"
#include "server/engine/rank_messages.h"

namespace mortar::server {

// What a ray carries beyond its TraceItem once it has been traced somewhere: the rest of its
// best hit (the item holds its t and facet), and what the answer's statistics need.
struct TravelState {
  float u = 0, v = 0;
  float normal[3] = {0, 0, 0};
  uint16_t material = 0;
  uint8_t hit = 0;
  uint8_t hops = 0;     // owner runs traced so far (the hub's rounds)
  uint32_t visits = 0;  // chunks traced so far
  uint64_t ranks = 0;   // bit r % 64: traced on rank r
};
static_assert(sizeof(TravelState) == 40);
static_assert(std::is_trivially_copyable_v<TravelState>);

// The best hit a ray carries, and back.
Hit BestHit(const raycast::TraceItem& item, const TravelState& state);
void SetBest(const Hit& hit, raycast::TraceItem& item, TravelState& state);

// kTagTravel: rays of job `job` of gateway `origin` for the receiver to trace from each one's
// cursor. A gateway's first hop carries only each ray and its index (FirstHop: cursor 0, no best
// hit, nothing traced yet), and to a rank on the gateway's host each ray's run of its route there
// (RouteHints into RouteEntries, as the routed rounds send them); a later hop carries the items
// and their states.
struct TravelHeader {
  uint64_t job = 0;
  int32_t origin = 0;
  TraceKind kind = TraceKind::kIntersect;
  uint64_t count = 0;
  uint32_t with_states = 0;  // a later hop: items and states
  uint32_t with_runs = 0;    // a first hop with each ray's run here: hints, then `entries` entries
  uint64_t entries = 0;
};

struct FirstHop {
  Ray ray;
  uint32_t ray_index = 0;
  uint32_t reserved = 0;
};
static_assert(sizeof(FirstHop) == 72);

// kTagArrival: answers of finished rays for their gateway (RayAnswer: the ray's visits over every
// owner and its best hit, whose `hit` flag is what was found: a hit, or for Occluded an
// occluder), or an owner's error (the text follows instead); `settled`: the rays of the job this
// message ends. Unpacked as TraceResults with cursor kRouteDone, as the hub's merge takes them.
struct RayAnswer {
  uint32_t ray_index = 0;
  uint32_t visits = 0;
  Hit hit;
};
static_assert(sizeof(RayAnswer) == 48);
struct ArrivalHeader {
  uint64_t job = 0;
  int32_t status_code = 0;  // absl::StatusCode
  uint32_t max_hops = 0;    // the most owner runs of these rays
  uint64_t count = 0;
  uint64_t settled = 0;
  uint64_t ranks = 0;  // the OR of their TravelState::ranks
};

size_t TravelMessageBytes(const TravelHeader& header);
// Into `out` (resized to the message): states with with_states, hints and entries with
// with_runs.
void PackTravel(const TravelHeader& header, std::span<const raycast::TraceItem> items,
                std::span<const TravelState> states, std::span<const raycast::RouteHint> hints,
                std::span<const raycast::RouteEntry> entries, std::vector<char>& out);
// Its parts (states default, hints and entries empty, when the message has none), or false when
// the sizes do not match or a hint lies outside the entries.
bool UnpackTravel(const std::vector<char>& buffer, TravelHeader& header,
                  std::vector<raycast::TraceItem>& items, std::vector<TravelState>& states,
                  std::vector<raycast::RouteHint>& hints,
                  std::vector<raycast::RouteEntry>& entries);

std::vector<char> PackArrival(const ArrivalHeader& header,
                              std::span<const raycast::TraceResult> answers);
std::vector<char> PackArrivalError(ArrivalHeader header, const std::string& text);
// Its answers, or false when the sizes do not match; an error's text goes to `text`.
bool UnpackArrival(const std::vector<char>& buffer, ArrivalHeader& header,
                   std::vector<raycast::TraceResult>& answers, std::string& text);

}  // namespace mortar::server
