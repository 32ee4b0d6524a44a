// All-to-all exchange of fixed-size records with no 32-bit limit (DESIGN.md step 4).
//
// Open MPI 4.1 has no MPI_Alltoallv_c, and the report's MPI_Alltoallv overflowed past 2^31
// elements. Here totals are u64; the data moves in rounds of point-to-point messages in which each
// rank sends and receives at most `max_round_bytes`, counted in a contiguous record datatype, so no
// count or displacement passed to MPI ever exceeds INT_MAX.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "common/big_vector.h"

namespace mortar::partition {

struct ExchangeStats {
  uint64_t rounds = 0;
  uint64_t bytes_sent = 0;      // to other ranks
  uint64_t bytes_received = 0;  // from other ranks
};

struct ExchangeResult {
  BigVector<uint8_t> data;  // records received from other ranks, by source rank in rank order
  // Where each source's records are, in rank order: this rank's own point into the caller's
  // `send` buffer (never copied), so `send` must outlive the result.
  std::vector<const uint8_t*> from;
  uint64_t records = 0;
  std::vector<uint64_t> recv_counts;  // records from each source rank
  ExchangeStats stats;
};

// Collective. `send` holds sum(send_counts) records of `record_bytes` each, destination 0's first.
// `progress` (may be null) is called on every rank after each round with (round, rounds).
// With `kept`, this rank's own send_counts[rank] records are there instead, and `send` holds only
// the other destinations' (so it may be freed as soon as the exchange returns); from[rank] is
// then `kept`, which must outlive the result.
absl::StatusOr<ExchangeResult> ExchangeRecords(
    MPI_Comm comm, const uint8_t* send, const std::vector<uint64_t>& send_counts,
    uint64_t record_bytes, uint64_t max_round_bytes,
    const std::function<void(uint64_t round, uint64_t rounds)>& progress = {},
    const uint8_t* kept = nullptr);

// Records one pair (source -> destination) may carry in one round: max_round_bytes is split over
// the P destinations, and at least one record always moves so a tiny limit still makes progress.
uint64_t RecordsPerPairPerRound(uint64_t max_round_bytes, uint64_t record_bytes, int ranks);

}  // namespace mortar::partition
