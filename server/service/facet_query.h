// FacetQuery (mortar.v1): sky-view factors and sun visibility of facets, evaluated on the server.
// The gateway reads each block of facets from the mesh file, lays out their rays
// (server/engine/facet_block.h) and hands the block to the engine as one Occluded job whose rays
// are made on the tracing threads; the answer reduces each facet's flags to its values
// (facet_answer.h, which also runs the adaptive rounds). Here: the request's checks.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "mortar/v1/mortar.pb.h"
#include "server/engine/facet_block.h"
#include "server/engine/facet_work.h"
#include "server/startup/server_options.h"

namespace mortar::server {

// The request checked against the scene's facet count and the server's limits: INVALID_ARGUMENT
// naming the field and value (an id past the facet count, a range past it, rays_per_facet above
// --max-rays-per-facet, more sun directions than --max-sun-directions, a zero or non-finite sun
// direction, a tolerance that is not finite and positive or comes without rays_per_facet,
// nothing asked for).
absl::StatusOr<FacetQuerySpec> DecodeFacetQuery(const v1::FacetQueryRequest& request,
                                                uint64_t facet_count, const ServerOptions& options);

// The most rays of one block's job (a round's, in adaptive rounds).
uint64_t FacetBlockRays(const ServerOptions& options);

// The owners of the scene's chunks (SceneInfo.chunks), for FacetQuery's owner-made rays.
FacetOwners FacetOwnersOf(const v1::SceneInfo& info);

}  // namespace mortar::server
