#include "partition/exchange.h"

#include <algorithm>
#include <climits>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "common/mpi_util.h"
#include "common/status_macros.h"

namespace mortar::partition {
namespace {

// Frees an MPI datatype on every exit path.
struct TypeGuard {
  MPI_Datatype type = MPI_DATATYPE_NULL;
  ~TypeGuard() {
    if (type != MPI_DATATYPE_NULL) MPI_Type_free(&type);
  }
};

std::vector<uint64_t> Offsets(const std::vector<uint64_t>& counts) {
  std::vector<uint64_t> offsets(counts.size() + 1, 0);
  for (size_t i = 0; i < counts.size(); ++i) offsets[i + 1] = offsets[i] + counts[i];
  return offsets;
}

}  // namespace

uint64_t RecordsPerPairPerRound(uint64_t max_round_bytes, uint64_t record_bytes, int ranks) {
  const uint64_t per_pair = max_round_bytes / (record_bytes * static_cast<uint64_t>(ranks));
  return std::clamp<uint64_t>(per_pair, 1, INT_MAX);
}

absl::StatusOr<ExchangeResult> ExchangeRecords(MPI_Comm comm, const uint8_t* send,
                                               const std::vector<uint64_t>& send_counts,
                                               uint64_t record_bytes, uint64_t max_round_bytes,
                                               const std::function<void(uint64_t, uint64_t)>& progress,
                                               const uint8_t* kept) {
  const int ranks = CommSize(comm), rank = CommRank(comm);
  if (send_counts.size() != static_cast<size_t>(ranks) || record_bytes == 0 ||
      record_bytes > INT_MAX) {
    return absl::InvalidArgumentError("ExchangeRecords: bad send counts or record size");
  }
  ExchangeResult result;
  result.recv_counts.assign(ranks, 0);
  MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Alltoall(send_counts.data(), 1, MPI_UINT64_T,
                                                result.recv_counts.data(), 1, MPI_UINT64_T, comm),
                                   "MPI_Alltoall (exchange counts)"));
  std::vector<uint64_t> in_send = send_counts;  // records of each destination held in `send`
  if (kept != nullptr) in_send[rank] = 0;
  const std::vector<uint64_t> send_at = Offsets(in_send);
  std::vector<uint64_t> remote_counts = result.recv_counts;
  remote_counts[rank] = 0;
  const std::vector<uint64_t> recv_at = Offsets(remote_counts);
  result.records = recv_at.back() + result.recv_counts[rank];
  result.data.resize(recv_at.back() * record_bytes);
  for (int r = 0; r < ranks; ++r) {
    if (r == rank) {
      result.from.push_back(kept != nullptr ? kept : send + send_at[r] * record_bytes);
    } else {
      result.from.push_back(result.data.data() + recv_at[r] * record_bytes);
    }
  }

  // Both sides of every pair derive the same per-round amounts from the same totals, so no
  // per-round counts travel.
  const uint64_t quota = RecordsPerPairPerRound(max_round_bytes, record_bytes, ranks);
  uint64_t my_rounds = 0;
  for (int r = 0; r < ranks; ++r) {
    if (r == rank) continue;
    my_rounds = std::max({my_rounds, (send_counts[r] + quota - 1) / quota,
                          (result.recv_counts[r] + quota - 1) / quota});
  }
  uint64_t rounds = 0;
  MORTAR_RETURN_IF_ERROR(MpiStatus(
      MPI_Allreduce(&my_rounds, &rounds, 1, MPI_UINT64_T, MPI_MAX, comm), "MPI_Allreduce"));
  result.stats.rounds = rounds;


  TypeGuard record_type;
  MORTAR_RETURN_IF_ERROR(MpiStatus(
      MPI_Type_contiguous(static_cast<int>(record_bytes), MPI_BYTE, &record_type.type),
      "MPI_Type_contiguous"));
  MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Type_commit(&record_type.type), "MPI_Type_commit"));

  std::vector<MPI_Request> requests;
  requests.reserve(2 * static_cast<size_t>(ranks));
  for (uint64_t round = 0; round < rounds; ++round) {
    requests.clear();
    const uint64_t done = round * quota;
    for (int r = 0; r < ranks; ++r) {
      if (r == rank || result.recv_counts[r] <= done) continue;
      const uint64_t n = std::min(quota, result.recv_counts[r] - done);
      MPI_Request req;
      MORTAR_RETURN_IF_ERROR(MpiStatus(
          MPI_Irecv(result.data.data() + (recv_at[r] + done) * record_bytes, static_cast<int>(n),
                    record_type.type, r, 0, comm, &req),
          "MPI_Irecv"));
      requests.push_back(req);
      result.stats.bytes_received += n * record_bytes;
    }
    for (int k = 1; k < ranks; ++k) {
      // Staggered destinations spread the load instead of everyone sending to rank 0 first.
      const int r = (rank + k) % ranks;
      if (send_counts[r] <= done) continue;
      const uint64_t n = std::min(quota, send_counts[r] - done);
      MPI_Request req;
      MORTAR_RETURN_IF_ERROR(MpiStatus(
          MPI_Isend(send + (send_at[r] + done) * record_bytes, static_cast<int>(n),
                    record_type.type, r, 0, comm, &req),
          "MPI_Isend"));
      requests.push_back(req);
      result.stats.bytes_sent += n * record_bytes;
    }
    MORTAR_RETURN_IF_ERROR(
        MpiStatus(MPI_Waitall(static_cast<int>(requests.size()), requests.data(),
                              MPI_STATUSES_IGNORE),
                  "MPI_Waitall (exchange round)"));
    if (progress) progress(round + 1, rounds);
  }
  return result;
}

}  // namespace mortar::partition
