// GetStats' answer: every rank's counters (server/engine/rank_counters.h) as one rank's engine
// holds them, in the proto's terms.
#pragma once

#include <chrono>
#include <vector>

#include "mortar/v1/mortar.pb.h"
#include "server/engine/rank_counters.h"

namespace mortar::server {

// `answered_by`: the rank whose counters these are; `gateways`: the ranks that serve gRPC.
v1::ServerStats MakeServerStats(const RankCounters& counters, int answered_by,
                                const std::vector<int>& gateways,
                                std::chrono::steady_clock::time_point now);

}  // namespace mortar::server
