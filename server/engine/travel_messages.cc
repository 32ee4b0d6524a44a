#include "server/engine/travel_messages.h"

#include <algorithm>
#include <cstring>

namespace mortar::server {

using raycast::RouteEntry;
using raycast::RouteHint;
using raycast::TraceItem;
using raycast::TraceResult;

Hit BestHit(const TraceItem& item, const TravelState& state) {
  Hit hit;
  if (!state.hit) return hit;
  hit.hit = true;
  hit.t = item.t_best;
  hit.facet = item.facet_best;
  hit.u = state.u;
  hit.v = state.v;
  std::copy(state.normal, state.normal + 3, hit.normal);
  hit.material = state.material;
  return hit;
}

void SetBest(const Hit& hit, TraceItem& item, TravelState& state) {
  state.hit = hit.hit ? 1 : 0;
  item.t_best = hit.t;
  item.facet_best = hit.facet;
  state.u = hit.u;
  state.v = hit.v;
  std::copy(hit.normal, hit.normal + 3, state.normal);
  state.material = hit.material;
}

size_t TravelMessageBytes(const TravelHeader& header) {
  const uint64_t n = header.count;
  if (header.with_states)
    return sizeof(TravelHeader) + n * (sizeof(TraceItem) + sizeof(TravelState));
  return sizeof(TravelHeader) + n * sizeof(FirstHop) +
         (header.with_runs ? n * sizeof(RouteHint) + header.entries * sizeof(RouteEntry) : 0);
}

void PackTravel(const TravelHeader& header, std::span<const TraceItem> items,
                std::span<const TravelState> states, std::span<const RouteHint> hints,
                std::span<const RouteEntry> entries, std::vector<char>& out) {
  out.resize(TravelMessageBytes(header));
  char* p = out.data();
  auto put = [&p](const void* data, size_t bytes) {
    if (bytes) std::memcpy(p, data, bytes);
    p += bytes;
  };
  put(&header, sizeof(header));
  if (header.with_states) {
    put(items.data(), items.size_bytes());
    put(states.data(), states.size_bytes());
    return;
  }
  for (const TraceItem& item : items) {
    const FirstHop hop{item.ray, item.ray_index, 0};
    put(&hop, sizeof(hop));
  }
  if (header.with_runs) {
    put(hints.data(), hints.size_bytes());
    put(entries.data(), entries.size_bytes());
  }
}

bool UnpackTravel(const std::vector<char>& buffer, TravelHeader& header,
                  std::vector<TraceItem>& items, std::vector<TravelState>& states,
                  std::vector<RouteHint>& hints, std::vector<RouteEntry>& entries) {
  if (!UnpackHeader(buffer, header) || header.count > buffer.size() ||
      header.entries > buffer.size() || buffer.size() != TravelMessageBytes(header)) {
    return false;
  }
  const char* p = buffer.data() + sizeof(TravelHeader);
  auto get = [&p](void* data, size_t bytes) {
    if (bytes) std::memcpy(data, p, bytes);
    p += bytes;
  };
  items.resize(header.count);
  states.assign(header.count, TravelState{});
  hints.clear();
  entries.clear();
  if (header.with_states) {
    get(items.data(), header.count * sizeof(TraceItem));
    get(states.data(), header.count * sizeof(TravelState));
    return true;
  }
  for (TraceItem& item : items) {
    FirstHop hop;
    get(&hop, sizeof(hop));
    item = raycast::FirstItem(hop.ray, hop.ray_index);
  }
  if (!header.with_runs) return true;
  hints.resize(header.count);
  entries.resize(header.entries);
  get(hints.data(), header.count * sizeof(RouteHint));
  get(entries.data(), header.entries * sizeof(RouteEntry));
  for (const RouteHint& h : hints) {
    if (h.count == 0 || h.first > entries.size() || h.count > entries.size() - h.first) {
      return false;
    }
  }
  return true;
}

std::vector<char> PackArrival(const ArrivalHeader& header, std::span<const TraceResult> answers) {
  std::vector<char> buffer(sizeof(ArrivalHeader) + answers.size() * sizeof(RayAnswer));
  std::memcpy(buffer.data(), &header, sizeof(header));
  char* p = buffer.data() + sizeof(ArrivalHeader);
  for (const TraceResult& r : answers) {
    RayAnswer answer{r.ray_index, r.visits, r.hit};
    answer.hit.hit = r.found != 0;
    std::memcpy(p, &answer, sizeof(answer));
    p += sizeof(answer);
  }
  return buffer;
}

std::vector<char> PackArrivalError(ArrivalHeader header, const std::string& text) {
  header.count = 0;
  return Pack(header, std::span<const char>(text.data(), text.size()));
}

bool UnpackArrival(const std::vector<char>& buffer, ArrivalHeader& header,
                   std::vector<TraceResult>& answers, std::string& text) {
  if (!UnpackHeader(buffer, header)) return false;
  answers.clear();
  if (header.status_code != 0) {
    text.assign(buffer.begin() + sizeof(ArrivalHeader), buffer.end());
    return true;
  }
  if (header.count > buffer.size() ||
      buffer.size() != sizeof(ArrivalHeader) + header.count * sizeof(RayAnswer)) {
    return false;
  }
  const char* p = buffer.data() + sizeof(ArrivalHeader);
  answers.resize(header.count);
  for (TraceResult& r : answers) {
    RayAnswer answer;
    std::memcpy(&answer, p, sizeof(answer));
    p += sizeof(answer);
    r = TraceResult{answer.ray_index, raycast::kRouteDone, answer.visits, answer.hit.hit ? 1u : 0u,
                    answer.hit};
  }
  return true;
}

}  // namespace mortar::server
