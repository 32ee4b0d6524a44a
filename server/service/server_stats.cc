#include "server/service/server_stats.h"

#include <algorithm>

namespace mortar::server {

v1::ServerStats MakeServerStats(const RankCounters& counters, int answered_by,
                                const std::vector<int>& gateways,
                                std::chrono::steady_clock::time_point now) {
  v1::ServerStats stats;
  stats.set_answered_by(static_cast<uint32_t>(answered_by));
  stats.set_uptime_seconds(counters.SecondsSinceStart(now));
  for (const RankReport& report : counters.Report(now)) {
    const RankCounts& c = report.counts;
    v1::RankCounters& out = *stats.add_ranks();
    out.set_rank(static_cast<uint32_t>(report.rank));
    out.set_host(report.host);
    out.set_gateway(std::find(gateways.begin(), gateways.end(), report.rank) != gateways.end());
    out.set_rays_accepted(c.rays_accepted);
    out.set_rays_traced(c.rays_traced);
    out.set_rays_forwarded(c.rays_forwarded);
    out.set_answers_sent(c.answers_sent);
    out.set_mpi_messages_sent(c.messages_sent);
    out.set_mpi_bytes_sent(c.bytes_sent);
    out.set_mpi_messages_received(c.messages_received);
    out.set_mpi_bytes_received(c.bytes_received);
    out.set_mpi_bytes_sent_off_host(c.bytes_sent_off_host);
    out.set_mpi_bytes_received_off_host(c.bytes_received_off_host);
    out.set_age_seconds(report.age_seconds);
  }
  return stats;
}

}  // namespace mortar::server
