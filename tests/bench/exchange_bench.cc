// Benchmark (not a test): one exchange of more than 2 GiB between a pair of ranks through
// ExchangeRecords, checked word by word. The seed report's MPI_Alltoallv overflowed here.
//
//   mpirun -np 2 build/bin/exchange_bench [GiB=2.25] [max_round_MiB=512]

#include <mpi.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>

#include "common/big_vector.h"
#include "common/mpi_util.h"
#include "partition/exchange.h"
#include "partition/facet_record.h"

using namespace mortar;
using namespace mortar::partition;

static uint64_t Word(uint64_t i) { return (i + 1) * 0x9E3779B97F4A7C15ull; }

int main(int argc, char** argv) {
  if (!InitMpi(&argc, &argv, MPI_THREAD_FUNNELED).ok()) return 1;
  MPI_Comm comm = DupWorldReturningErrors();
  const int rank = CommRank(comm), ranks = CommSize(comm);
  if (ranks != 2) {
    if (rank == 0) std::fprintf(stderr, "exchange_bench: run with mpirun -np 2\n");
    MPI_Finalize();
    return 2;
  }
  const double gib = argc > 1 ? std::atof(argv[1]) : 2.25;
  const uint64_t round_bytes = (argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 512) << 20;
  constexpr uint64_t kRecord = sizeof(FacetRecord);
  const uint64_t records = uint64_t(gib * double(1ull << 30)) / kRecord;
  const uint64_t words = records * kRecord / 8;

  // Rank 0 sends everything to rank 1; rank 1 sends nothing.
  BigVector<uint64_t> send(rank == 0 ? words : 0);
  for (uint64_t i = 0; i < send.size(); ++i) send[i] = Word(i);
  std::vector<uint64_t> counts = {0, rank == 0 ? records : 0};
  MPI_Barrier(comm);
  const auto t0 = std::chrono::steady_clock::now();
  auto result = ExchangeRecords(comm, reinterpret_cast<const uint8_t*>(send.data()), counts,
                                kRecord, round_bytes);
  MPI_Barrier(comm);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!result.ok()) {
    std::fprintf(stderr, "rank %d: %s\n", rank, std::string(result.status().message()).c_str());
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  uint64_t bad = 0;
  if (rank == 1) {
    const auto* got = reinterpret_cast<const uint64_t*>(result->data.data());
    if (result->records != records) bad = 1;
    for (uint64_t i = 0; i < words && !bad; ++i) bad += got[i] != Word(i);
  }
  MPI_Allreduce(MPI_IN_PLACE, &bad, 1, MPI_UINT64_T, MPI_SUM, comm);
  if (rank == 0) {
    const double bytes = double(records * kRecord);
    std::printf("exchange_bench: %.3f GiB (%llu records of %llu B, > INT_MAX bytes: %s) rank 0 -> 1\n"
                "  max round %llu MiB, rounds %llu, %.2f s, %.2f GiB/s, content %s\n",
                bytes / double(1ull << 30), (unsigned long long)records,
                (unsigned long long)kRecord, bytes > 2147483647.0 ? "yes" : "no",
                (unsigned long long)(round_bytes >> 20),
                (unsigned long long)result->stats.rounds, seconds,
                bytes / double(1ull << 30) / seconds, bad == 0 ? "CORRECT" : "CORRUPT");
  }
  MPI_Comm_free(&comm);
  MPI_Finalize();
  return bad == 0 ? 0 : 1;
}
