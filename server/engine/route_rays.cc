#include "server/engine/route_rays.h"

#include <tbb/parallel_for.h>

#include <algorithm>

namespace mortar::server {
namespace {

constexpr size_t kRouteBlock = 4096;

}  // namespace

RayRoutes RouteRays(std::span<const Ray> rays, const RoundContext& context) {
  const size_t n = rays.size(), blocks = (n + kRouteBlock - 1) / kRouteBlock;
  WorkShelf& shelf = *context.shelf;
  RayRoutes out;
  out.begin = shelf.Take<uint32_t>(n + 1);
  out.begin.assign(n + 1, 0);
  // Each block's route array starts with room for the entries rays have had lately, so that it
  // seldom grows by push_back.
  std::vector<std::vector<raycast::RouteEntry>> block_routes(blocks);
  tbb::parallel_for(size_t{0}, blocks, [&](size_t b) {
    const size_t first = b * kRouteBlock, last = std::min(n, first + kRouteBlock);
    uint32_t ends[kRouteBlock];
    const size_t room = context.route_sizer->Reserve(last - first);
    block_routes[b] = shelf.Take<raycast::RouteEntry>(room);
    block_routes[b].reserve(room);
    context.router->RouteAll(rays.subspan(first, last - first), block_routes[b], ends);
    for (size_t i = first; i < last; ++i) {
      out.begin[i + 1] = ends[i - first] - (i == first ? 0 : ends[i - first - 1]);
    }
  });
  for (size_t i = 0; i < n; ++i) out.begin[i + 1] += out.begin[i];
  if (blocks == 1) {
    out.entries = std::move(block_routes[0]);  // a stream's batches, most unary calls: no copy
  } else {
    out.entries = shelf.Take<raycast::RouteEntry>(out.begin[n]);
    out.entries.reserve(out.begin[n]);
    for (auto& r : block_routes) {
      out.entries.insert(out.entries.end(), r.begin(), r.end());
      shelf.Give(std::move(r));
    }
  }
  context.route_sizer->Note(n, out.entries.size());
  return out;
}

}  // namespace mortar::server
