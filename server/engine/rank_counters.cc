#include "server/engine/rank_counters.h"

#include <cstring>
#include <utility>

#include "absl/strings/str_format.h"

namespace mortar::server {
namespace {

uint64_t Load(const std::atomic<uint64_t>& counter) {
  return counter.load(std::memory_order_relaxed);
}

}  // namespace

RankCounters::RankCounters(int rank, std::vector<std::string> hosts, Clock::time_point now)
    : rank_(static_cast<size_t>(rank)),
      hosts_(std::move(hosts)),
      start_(now),
      peers_(hosts_.size()),
      heard_(hosts_.size(), now) {}

void RankCounters::Sent(int dest, size_t bytes) {
  Add(own_.messages_sent, 1);
  Add(own_.bytes_sent, bytes);
  if (OffHost(dest)) Add(own_.bytes_sent_off_host, bytes);
}

void RankCounters::Received(int source, size_t bytes) {
  Add(own_.messages_received, 1);
  Add(own_.bytes_received, bytes);
  if (OffHost(source)) Add(own_.bytes_received_off_host, bytes);
}

RankCounts RankCounters::Own() const {
  return RankCounts{Load(own_.rays_accepted),       Load(own_.rays_traced),
                    Load(own_.rays_forwarded),      Load(own_.answers_sent),
                    Load(own_.messages_sent),       Load(own_.bytes_sent),
                    Load(own_.messages_received),   Load(own_.bytes_received),
                    Load(own_.bytes_sent_off_host), Load(own_.bytes_received_off_host)};
}

void RankCounters::Update(int rank, const RankCounts& counts, Clock::time_point now) {
  std::lock_guard<std::mutex> lock(mu_);
  peers_[static_cast<size_t>(rank)] = counts;
  heard_[static_cast<size_t>(rank)] = now;
}

std::vector<RankReport> RankCounters::Report(Clock::time_point now) const {
  std::vector<RankReport> report(hosts_.size());
  std::lock_guard<std::mutex> lock(mu_);
  for (size_t r = 0; r < hosts_.size(); ++r) {
    RankReport& entry = report[r];
    entry.rank = static_cast<int>(r);
    entry.host = hosts_[r];
    if (r == rank_) {
      entry.counts = Own();
    } else {
      entry.counts = peers_[r];
      entry.age_seconds = std::chrono::duration<double>(now - heard_[r]).count();
    }
  }
  return report;
}

double RankCounters::SecondsSinceStart(Clock::time_point now) const {
  return std::chrono::duration<double>(now - start_).count();
}

std::vector<std::string> CounterLines(const std::vector<RankReport>& reports) {
  constexpr double kMiB = 1048576.0;
  std::vector<std::string> lines;
  for (const RankReport& r : reports) {
    const RankCounts& c = r.counts;
    lines.push_back(absl::StrFormat(
        "rank %d on %s (%.1f s old): rays accepted %d, traced %d, forwarded %d, answers sent %d; "
        "MPI sent %d messages %.1f MiB (%.1f MiB off-host), received %d messages %.1f MiB "
        "(%.1f MiB off-host)",
        r.rank, r.host, r.age_seconds, c.rays_accepted, c.rays_traced, c.rays_forwarded,
        c.answers_sent, c.messages_sent, c.bytes_sent / kMiB, c.bytes_sent_off_host / kMiB,
        c.messages_received, c.bytes_received / kMiB, c.bytes_received_off_host / kMiB));
  }
  return lines;
}

std::vector<char> PackCounts(const RankCounts& counts) {
  std::vector<char> buffer(sizeof(RankCounts));
  std::memcpy(buffer.data(), &counts, sizeof(RankCounts));
  return buffer;
}

bool UnpackCounts(const std::vector<char>& buffer, RankCounts& counts) {
  if (buffer.size() != sizeof(RankCounts)) return false;
  std::memcpy(&counts, buffer.data(), sizeof(RankCounts));
  return true;
}

}  // namespace mortar::server
