// Rank-to-rank messages of the serving loop. Payloads are arrays of trivially copyable structs
// sent as bytes: every rank runs the same binary, so layouts agree.
#pragma once

#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "raycast/trace_item.h"

namespace mortar::server {

enum MessageTag : int {
  kTagWork = 101,         // gateway → owner: rays to trace in the owner's chunks
  kTagResult = 102,       // owner → gateway: what it found and where each ray goes next
  kTagStop = 103,         // rank 0 → all: finish and finalise
  kTagStopRequest = 104,  // any rank → rank 0: this rank was signalled; please stop the job
  kTagTravel = 106,       // gateway or owner → owner: rays to trace on, passed on (ray_relay.h)
  kTagArrival = 107,      // owner → gateway: answers of the rays it finished
  kTagFacetWork = 105,    // gateway → owner: facets whose rays it makes and traces (facet_work.h)
  kTagHeartbeat = 109,    // any rank → all: still here (peer_watch.h), with its RankCounts
  kTagDrain = 110,        // rank 0 → the other gateways: refuse new calls, finish those in flight
  kTagDrained = 111,      // a gateway → rank 0: finished, and nothing of its calls in flight
  kTagReload = 112,       // a signalled rank → the other gateways: read the token file again
};

// kIntersectAll: every crossing (raycast/crossings.h), up to WorkHeader::capacity a ray.
enum class TraceKind : uint32_t { kIntersect = 1, kOccluded = 2, kIntersectAll = 3 };

struct WorkHeader {
  uint64_t job = 0;
  uint32_t round = 0;
  TraceKind kind = TraceKind::kIntersect;
  uint64_t count = 0;     // TraceItems that follow, then as many RouteHints
  uint64_t entries = 0;   // RouteEntries after the hints (the gateway routed every item already)
  uint32_t capacity = 0;  // kIntersectAll: the crossings kept a ray (max_hits + 1)
};

struct ResultHeader {
  uint64_t job = 0;
  uint32_t round = 0;
  int32_t status_code = 0;  // absl::StatusCode; non-zero: the message text follows, no results
  uint64_t count = 0;       // TraceResults that follow
  uint64_t crossings = 0;   // kIntersectAll: Crossings after the results (TraceResult::found each)
  uint64_t extra_visits = 0;  // chunks traced for rays left out of the results (facet work)
};

// The bytes of a work message and of a result message with these counts.
inline size_t WorkMessageBytes(uint64_t items, uint64_t entries) {
  return sizeof(WorkHeader) + items * (sizeof(raycast::TraceItem) + sizeof(raycast::RouteHint)) +
         entries * sizeof(raycast::RouteEntry);
}
inline size_t ResultMessageBytes(uint64_t results, uint64_t crossings) {
  return sizeof(ResultHeader) + results * sizeof(raycast::TraceResult) +
         crossings * sizeof(raycast::Crossing);
}

static_assert(std::is_trivially_copyable_v<raycast::TraceItem>);
static_assert(std::is_trivially_copyable_v<raycast::TraceResult>);
static_assert(std::is_trivially_copyable_v<raycast::RouteEntry>);
static_assert(std::is_trivially_copyable_v<raycast::Crossing>);

// A header followed by `body` as one byte buffer.
template <typename Header, typename T>
std::vector<char> Pack(const Header& header, std::span<const T> body) {
  std::vector<char> buffer(sizeof(Header) + body.size_bytes());
  std::memcpy(buffer.data(), &header, sizeof(Header));
  if (!body.empty()) std::memcpy(buffer.data() + sizeof(Header), body.data(), body.size_bytes());
  return buffer;
}

// A work message: the header, the items, their route hints, and the entries the hints index.
std::vector<char> PackWork(const WorkHeader& header, std::span<const raycast::TraceItem> items,
                           std::span<const raycast::RouteHint> hints,
                           std::span<const raycast::RouteEntry> entries);
// The same into `out` (resized to the message; a buffer kept from an earlier send keeps its
// allocation).
void PackWork(const WorkHeader& header, std::span<const raycast::TraceItem> items,
              std::span<const raycast::RouteHint> hints,
              std::span<const raycast::RouteEntry> entries, std::vector<char>& out);
// Its parts, or false when the buffer's size does not match the header's counts.
bool UnpackWork(const std::vector<char>& buffer, WorkHeader& header,
                std::vector<raycast::TraceItem>& items, std::vector<raycast::RouteHint>& hints,
                std::vector<raycast::RouteEntry>& entries);

// A result message: the header, the results, and the crossings they found (kIntersectAll).
std::vector<char> PackResults(const ResultHeader& header,
                              std::span<const raycast::TraceResult> results,
                              std::span<const raycast::Crossing> crossings);
void PackResults(const ResultHeader& header, std::span<const raycast::TraceResult> results,
                 std::span<const raycast::Crossing> crossings, std::vector<char>& out);
// Its parts, or false when the buffer's size does not match the header's counts.
bool UnpackResults(const std::vector<char>& buffer, ResultHeader& header,
                   std::vector<raycast::TraceResult>& results,
                   std::vector<raycast::Crossing>& crossings);

// The header of a received buffer, or false when it is too short to hold one.
template <typename Header>
bool UnpackHeader(const std::vector<char>& buffer, Header& header) {
  if (buffer.size() < sizeof(Header)) return false;
  std::memcpy(&header, buffer.data(), sizeof(Header));
  return true;
}

// The body of a received buffer as `count` elements of T (copied, so alignment is never an
// issue), or false when the buffer's size does not match.
template <typename Header, typename T>
bool UnpackBody(const std::vector<char>& buffer, uint64_t count, std::vector<T>& out) {
  if (buffer.size() != sizeof(Header) + count * sizeof(T)) return false;
  out.resize(count);
  if (count) std::memcpy(out.data(), buffer.data() + sizeof(Header), count * sizeof(T));
  return true;
}

}  // namespace mortar::server
