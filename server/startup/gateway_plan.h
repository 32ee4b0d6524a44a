// Which ranks serve gRPC, and at what address clients reach each (docs/operations.md, Gateways).
// A gateway accepts calls, routes their rays and answers them; every gateway holds the same
// chunk table and gives the same answers. `--gateways node` (the default) puts one on each host,
// its lowest rank, so that clients spread over the hosts and no host carries every client's
// traffic; on one host that is rank 0 alone, as with `rank0`. `all` makes every rank one.
#pragma once

#include <mpi.h>

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/startup/server_options.h"

namespace mortar::server {

// HOST:PORT split at the last colon; "[::]:P" keeps its brackets. INVALID_ARGUMENT naming
// --listen when there is no port.
struct HostPort {
  std::string host;
  int port = 0;
};
absl::StatusOr<HostPort> ParseListen(const std::string& listen);
// 0.0.0.0, [::] or "*": every address of the host.
bool IsWildcardHost(const std::string& host);

// The gateways for `mode` ("rank0", "node" or "all") among ranks whose hosts are `hosts` (rank
// order), ascending; rank 0 is always one.
std::vector<int> ChooseGateways(const std::string& mode, const std::vector<std::string>& hosts);

// --advertise-host expanded: "{host}" becomes `hostname`, "{ip:CIDR}" this host's IPv4 address
// within CIDR (from `addresses`, this host's); INVALID_ARGUMENT naming the option when none is
// or the CIDR is not one.
absl::StatusOr<std::string> ExpandAdvertiseHost(const std::string& pattern,
                                                const std::string& hostname,
                                                const std::vector<std::string>& addresses);

struct GatewayPlan {
  std::vector<int> ranks;  // the gateways, ascending
  bool here = false;       // whether this rank is one
  std::string listen;      // this rank's listening address: --listen's, the port shifted by the
                           // rank's place on its host with `all` and a port other than 0
  // What clients dial, less the port (known once listening): --advertise-host expanded, else the
  // listen host, or this host's name when that is a wildcard.
  std::string advertise_host;
};
// Collective. Gateways on several hosts need a wildcard --listen (one host's address can't be
// every host's): anything else is refused, naming --gateways rank0 as the alternative.
absl::StatusOr<GatewayPlan> PlanGateways(MPI_Comm comm, const ServerOptions& options);

}  // namespace mortar::server
