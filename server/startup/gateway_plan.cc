#include "server/startup/gateway_plan.h"

#include <arpa/inet.h>
#include <ifaddrs.h>
#include <netinet/in.h>

#include <algorithm>
#include <cstdint>
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/mpi_util.h"
#include "common/status_macros.h"

namespace mortar::server {
namespace {

// This host's IPv4 addresses, dotted.
std::vector<std::string> HostAddresses() {
  std::vector<std::string> out;
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return out;
  for (const ifaddrs* a = list; a != nullptr; a = a->ifa_next) {
    if (a->ifa_addr == nullptr || a->ifa_addr->sa_family != AF_INET) continue;
    char text[INET_ADDRSTRLEN] = {};
    const auto* in = reinterpret_cast<const sockaddr_in*>(a->ifa_addr);
    if (inet_ntop(AF_INET, &in->sin_addr, text, sizeof(text)) != nullptr) out.emplace_back(text);
  }
  freeifaddrs(list);
  return out;
}

absl::StatusOr<uint32_t> ParseIpv4(const std::string& text) {
  in_addr a{};
  if (inet_pton(AF_INET, text.c_str(), &a) != 1) {
    return absl::InvalidArgumentError(absl::StrCat("not an IPv4 address: '", text, "'"));
  }
  return ntohl(a.s_addr);
}

// The first of `addresses` within CIDR ("10.77.0.0/24").
absl::StatusOr<std::string> AddressWithin(const std::string& cidr,
                                          const std::vector<std::string>& addresses) {
  const size_t slash = cidr.find('/');
  int bits = -1;
  if (slash == std::string::npos || !absl::SimpleAtoi(cidr.substr(slash + 1), &bits) || bits < 0 ||
      bits > 32) {
    return absl::InvalidArgumentError(
        absl::StrCat("--advertise-host: '", cidr, "' is not an IPv4 CIDR such as 10.0.0.0/24"));
  }
  absl::StatusOr<uint32_t> net = ParseIpv4(cidr.substr(0, slash));
  if (!net.ok())
    return absl::InvalidArgumentError(absl::StrCat("--advertise-host: ", net.status().message()));
  const uint32_t mask = bits == 0 ? 0 : ~uint32_t{0} << (32 - bits);
  for (const std::string& address : addresses) {
    absl::StatusOr<uint32_t> a = ParseIpv4(address);
    if (a.ok() && (*a & mask) == (*net & mask)) return address;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("--advertise-host: this host has no address within ", cidr, " (it has ",
                   addresses.empty() ? "none" : absl::StrJoin(addresses, ", "), ")"));
}

}  // namespace

absl::StatusOr<HostPort> ParseListen(const std::string& listen) {
  const size_t colon = listen.rfind(':');
  HostPort out;
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(listen.substr(colon + 1), &out.port) || out.port < 0 || out.port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen '", listen, "' is not HOST:PORT (port 0 to 65535)"));
  }
  out.host = listen.substr(0, colon);
  return out;
}

bool IsWildcardHost(const std::string& host) {
  return host == "0.0.0.0" || host == "[::]" || host == "*";
}

std::vector<int> ChooseGateways(const std::string& mode, const std::vector<std::string>& hosts) {
  std::vector<int> gateways;
  std::set<std::string> seen;
  for (size_t r = 0; r < hosts.size(); ++r) {
    const bool first_on_host = seen.insert(hosts[r]).second;
    if (r == 0 || mode == "all" || (mode == "node" && first_on_host)) {
      gateways.push_back(static_cast<int>(r));
    }
  }
  return gateways;
}

absl::StatusOr<std::string> ExpandAdvertiseHost(const std::string& pattern,
                                                const std::string& hostname,
                                                const std::vector<std::string>& addresses) {
  std::string out;
  for (size_t i = 0; i < pattern.size();) {
    if (pattern.compare(i, 6, "{host}") == 0) {
      out += hostname;
      i += 6;
    } else if (pattern.compare(i, 4, "{ip:") == 0) {
      const size_t end = pattern.find('}', i);
      if (end == std::string::npos) {
        return absl::InvalidArgumentError(
            absl::StrCat("--advertise-host '", pattern, "': '{ip:' without its '}'"));
      }
      MORTAR_ASSIGN_OR_RETURN(std::string ip,
                              AddressWithin(pattern.substr(i + 4, end - i - 4), addresses));
      out += ip;
      i = end + 1;
    } else {
      out += pattern[i++];
    }
  }
  if (out.empty()) return absl::InvalidArgumentError("--advertise-host is empty");
  return out;
}

absl::StatusOr<GatewayPlan> PlanGateways(MPI_Comm comm, const ServerOptions& options) {
  const std::vector<std::string> hosts = GatherProcessorNames(comm);
  const int rank = CommRank(comm);
  MORTAR_ASSIGN_OR_RETURN(const HostPort listen, ParseListen(options.listen));
  GatewayPlan plan;
  plan.ranks = ChooseGateways(options.gateways, hosts);
  std::set<std::string> gateway_hosts;
  for (int r : plan.ranks) gateway_hosts.insert(hosts[static_cast<size_t>(r)]);
  if (gateway_hosts.size() > 1 && !IsWildcardHost(listen.host)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--gateways ", options.gateways, " puts gateways on ", gateway_hosts.size(),
        " hosts, but --listen ", options.listen,
        " is one host's address: listen on 0.0.0.0:PORT (with --advertise-host where clients "
        "name the hosts otherwise), or serve from rank 0 alone with --gateways rank0"));
  }
  plan.here = std::binary_search(plan.ranks.begin(), plan.ranks.end(), rank);
  const std::string& host = hosts[static_cast<size_t>(rank)];
  const int place = static_cast<int>(std::count(hosts.begin(), hosts.begin() + rank, host));
  const int port =
      listen.port == 0 || options.gateways != "all" ? listen.port : listen.port + place;
  if (port > 65535) {
    return absl::InvalidArgumentError(absl::StrCat("--gateways all: rank ", rank, "'s port ", port,
                                                   " (--listen's plus ", place, ") is past 65535"));
  }
  plan.listen = absl::StrCat(listen.host, ":", port);
  if (!options.advertise_host.empty()) {
    MORTAR_ASSIGN_OR_RETURN(plan.advertise_host,
                            ExpandAdvertiseHost(options.advertise_host, host, HostAddresses()));
  } else {
    plan.advertise_host = IsWildcardHost(listen.host) ? host : listen.host;
  }
  return plan;
}

}  // namespace mortar::server
