#include "server/startup/cpu_share.h"

#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "common/mpi_util.h"
#include "common/status_macros.h"

namespace mortar::server {
namespace {

std::string FirstLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}

// The CPUs of this process's cgroup cpuset (v2, then v1), which a batch system may have narrowed
// to the job's allocation; 0 when neither can be read.
int CgroupCpus() {
  std::ifstream cgroups("/proc/self/cgroup");
  std::string v2_path, v1_path;
  for (std::string line; std::getline(cgroups, line);) {
    // "0::/path" (v2) or "3:cpuset:/path" (v1)
    const std::vector<std::string> parts = absl::StrSplit(line, absl::MaxSplits(':', 2));
    if (parts.size() != 3) continue;
    if (parts[0] == "0" && parts[1].empty()) v2_path = parts[2];
    if (parts[1] == "cpuset") v1_path = parts[2];
  }
  const std::vector<std::string> candidates = {
      "/sys/fs/cgroup" + v2_path + "/cpuset.cpus.effective",
      "/sys/fs/cgroup/cpuset" + v1_path + "/cpuset.effective_cpus",
      "/sys/fs/cgroup/cpuset" + v1_path + "/cpuset.cpus"};
  for (const std::string& path : candidates) {
    const std::optional<std::vector<int>> cpus = ParseCpuList(FirstLine(path));
    if (cpus && !cpus->empty()) return static_cast<int>(cpus->size());
  }
  return 0;
}

}  // namespace

std::string FormatCpuList(const std::vector<int>& cpus) {
  std::string out;
  for (size_t i = 0; i < cpus.size();) {
    size_t j = i;
    while (j + 1 < cpus.size() && cpus[j + 1] == cpus[j] + 1) ++j;
    absl::StrAppend(&out, out.empty() ? "" : ",", cpus[i]);
    if (j > i) absl::StrAppend(&out, "-", cpus[j]);
    i = j + 1;
  }
  return out;
}

std::optional<std::vector<int>> ParseCpuList(const std::string& text) {
  std::vector<int> cpus;
  const absl::string_view list = absl::StripAsciiWhitespace(text);
  if (list.empty()) return cpus;
  for (absl::string_view range : absl::StrSplit(list, ',')) {
    const std::vector<absl::string_view> ends = absl::StrSplit(range, absl::MaxSplits('-', 1));
    int lo = 0, hi = 0;
    if (!absl::SimpleAtoi(ends[0], &lo) || lo < 0) return std::nullopt;
    hi = lo;
    if (ends.size() == 2 && (!absl::SimpleAtoi(ends[1], &hi) || hi < lo)) return std::nullopt;
    for (int c = lo; c <= hi; ++c) cpus.push_back(c);
  }
  std::sort(cpus.begin(), cpus.end());
  cpus.erase(std::unique(cpus.begin(), cpus.end()), cpus.end());
  return cpus;
}

absl::StatusOr<CpuShare> ReadCpuShare(MPI_Comm comm) {
  CpuShare share;
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) {
    for (int c = 0; c < CPU_SETSIZE; ++c) {
      if (CPU_ISSET(c, &set)) share.allowed.push_back(c);
    }
  }
  const int online = static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN));
  if (share.allowed.empty()) {
    for (int c = 0; c < std::max(1, online); ++c) share.allowed.push_back(c);
  }
  const int cgroup = CgroupCpus();
  share.node_cpus = std::max<int>(cgroup > 0 ? cgroup : online, 1);
  MORTAR_ASSIGN_OR_RETURN(const NodePlace node, PlaceOnNode(comm));
  share.local_ranks = std::max(1, node.ranks);
  return share;
}

int DefaultTracingThreads(const CpuShare& share) {
  const int allowed = static_cast<int>(share.allowed.size());
  if (allowed < share.node_cpus) return std::max(1, allowed);
  return std::max(1, share.node_cpus / share.local_ranks);
}

std::optional<std::string> CpuShareWarning(const CpuShare& share, int rank) {
  const int allowed = static_cast<int>(share.allowed.size());
  if (allowed >= share.node_cpus || allowed * share.local_ranks >= share.node_cpus) {
    return std::nullopt;
  }
  const int per_rank = std::max(1, share.node_cpus / share.local_ranks);
  const int idle = share.node_cpus - allowed * share.local_ranks;
  return absl::StrCat(
      "rank ", rank, " may run on ", allowed, " of the ", share.node_cpus,
      " CPUs this node gives the job (CPUs ", FormatCpuList(share.allowed), "), so it traces with ",
      allowed, allowed == 1 ? " thread" : " threads", " and ", idle,
      idle == 1 ? " CPU stays" : " CPUs stay", " idle: mpirun binds each rank to a core by ",
      "default. Start it with --bind-to none (one rank per node), or with --map-by ppr:",
      share.local_ranks, ":node:pe=", per_rank, " to give each rank ", per_rank, " cores");
}

}  // namespace mortar::server
