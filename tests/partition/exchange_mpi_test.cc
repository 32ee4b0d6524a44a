// MPI tests of the round-limited all-to-all exchange and of the status agreement that gates every
// phase. Run under mpiexec at several rank counts (tests/common/mpi_gtest_main.cc is the main).
//
// Every rank calls every collective unconditionally and checks its results afterwards, so a
// failed expectation on one rank never leaves the others waiting in a collective.
#include <gtest/gtest.h>
#include <mpi.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "common/mpi_util.h"
#include "partition/exchange.h"

namespace mortar::partition {
namespace {

uint64_t SplitMix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// Byte `b` of record `seq` sent from `src` to `dst`: every byte of every record is distinct
// enough that a misplaced, duplicated or truncated record shows.
uint8_t RecordByte(int src, int dst, uint64_t seq, uint64_t b) {
  return static_cast<uint8_t>(
      SplitMix((uint64_t(src) << 48) ^ (uint64_t(dst) << 40) ^ (seq << 8) ^ b) & 0xff);
}

class Exchange : public ::testing::Test {
 protected:
  void SetUp() override {
    comm_ = DupWorldReturningErrors();
    rank_ = CommRank(comm_);
    ranks_ = CommSize(comm_);
  }
  void TearDown() override { MPI_Comm_free(&comm_); }

  // Records src -> dst: a deterministic function every rank can evaluate for every pair.
  using CountFn = uint64_t (*)(uint64_t seed, int src, int dst, int ranks);

  // Sends count(seed, rank, dst) records of `record_bytes` to every dst and checks that every
  // record arrives exactly once, intact, grouped by source in send order. With `separate_kept`
  // this rank's own records are passed apart from the send buffer (ExchangeRecords' `kept`).
  // Returns the stats.
  ExchangeStats RunAndCheck(CountFn count, uint64_t seed, uint64_t record_bytes,
                            uint64_t max_round_bytes, bool separate_kept = false) {
    std::vector<uint64_t> send_counts(ranks_);
    uint64_t total = 0;
    for (int d = 0; d < ranks_; ++d) total += send_counts[d] = count(seed, rank_, d, ranks_);
    const uint64_t own = separate_kept ? send_counts[rank_] : 0;
    std::vector<uint8_t> send((total - own) * record_bytes), kept(own * record_bytes);
    uint64_t at = 0;
    for (int d = 0; d < ranks_; ++d) {
      const bool apart = separate_kept && d == rank_;
      for (uint64_t s = 0; s < send_counts[d]; ++s) {
        uint8_t* record = apart ? &kept[s * record_bytes] : &send[at++ * record_bytes];
        for (uint64_t b = 0; b < record_bytes; ++b) record[b] = RecordByte(rank_, d, s, b);
      }
    }
    absl::StatusOr<ExchangeResult> got =
        ExchangeRecords(comm_, send.data(), send_counts, record_bytes, max_round_bytes, nullptr,
                        separate_kept ? kept.data() : nullptr);
    if (got.ok() && separate_kept) {
      EXPECT_EQ(got->from[rank_], kept.data()) << "kept records are used where they are";
    }
    // Every rank must report the same number of rounds: it is a collective decision. Compared
    // before any early return, so a rank that failed alone cannot leave the others waiting.
    uint64_t lo = got.ok() ? got->stats.rounds : ~uint64_t{0}, hi = lo;
    MPI_Allreduce(MPI_IN_PLACE, &lo, 1, MPI_UINT64_T, MPI_MIN, comm_);
    MPI_Allreduce(MPI_IN_PLACE, &hi, 1, MPI_UINT64_T, MPI_MAX, comm_);
    EXPECT_EQ(lo, hi) << "ranks disagree on the number of rounds (or one failed)";
    EXPECT_TRUE(got.ok()) << got.status();
    if (!got.ok()) return {};

    uint64_t expect_records = 0, expect_received = 0, expect_sent = 0;
    if (got->recv_counts.size() != size_t(ranks_) || got->from.size() != size_t(ranks_)) {
      ADD_FAILURE() << "recv_counts and from need one entry per rank";
      return got->stats;
    }
    for (int s = 0; s < ranks_; ++s) {
      const uint64_t n = count(seed, s, rank_, ranks_);
      expect_records += n;
      if (s != rank_) expect_received += n * record_bytes;
      EXPECT_EQ(got->recv_counts[s], n) << "records from rank " << s;
      if (got->recv_counts[s] != n || n == 0) continue;
      const uint8_t* p = got->from[s];
      uint64_t bad = 0, first_bad = 0;
      for (uint64_t q = 0; q < n; ++q) {
        for (uint64_t b = 0; b < record_bytes; ++b) {
          if (p[q * record_bytes + b] != RecordByte(s, rank_, q, b)) {
            if (bad++ == 0) first_bad = q;
            break;
          }
        }
      }
      EXPECT_EQ(bad, 0u) << bad << " of " << n << " records from rank " << s
                         << " differ, the first at #" << first_bad;
    }
    for (int d = 0; d < ranks_; ++d) {
      if (d != rank_) expect_sent += send_counts[d] * record_bytes;
    }
    EXPECT_EQ(got->records, expect_records);
    EXPECT_EQ(got->stats.bytes_sent, expect_sent);
    EXPECT_EQ(got->stats.bytes_received, expect_received);
    return got->stats;
  }

  // The largest count over all pairs of distinct ranks.
  uint64_t MaxRemotePair(CountFn count, uint64_t seed) const {
    uint64_t most = 0;
    for (int s = 0; s < ranks_; ++s) {
      for (int d = 0; d < ranks_; ++d) {
        if (s != d) most = std::max(most, count(seed, s, d, ranks_));
      }
    }
    return most;
  }

  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0, ranks_ = 1;
};

uint64_t RandomUpTo300(uint64_t seed, int src, int dst, int) {
  return SplitMix(seed * 1000003 + uint64_t(src) * 1009 + uint64_t(dst)) % 301;
}
uint64_t Between100And400(uint64_t seed, int src, int dst, int) {
  return 100 + SplitMix(seed * 1000003 + uint64_t(src) * 1009 + uint64_t(dst)) % 301;
}
uint64_t None(uint64_t, int, int, int) { return 0; }
// Everyone sends only to rank 0 (which sends nothing): the most uneven pattern.
uint64_t AllToRankZero(uint64_t, int src, int dst, int) {
  return dst == 0 && src != 0 ? 150 + uint64_t(src) : 0;
}
// Only to oneself: nothing crosses MPI.
uint64_t OnlySelf(uint64_t, int src, int dst, int) { return src == dst ? 77 : 0; }

TEST_F(Exchange, RandomCountsArriveExactlyWithALargeLimit) {
  for (uint64_t record_bytes : {uint64_t{40}, uint64_t{13}, uint64_t{112}}) {
    const ExchangeStats stats = RunAndCheck(RandomUpTo300, 1 + record_bytes, record_bytes, 1 << 30);
    // Everything fits one round, and a round happens only if something crosses ranks.
    const uint64_t want = MaxRemotePair(RandomUpTo300, 1 + record_bytes) > 0 ? 1 : 0;
    EXPECT_EQ(stats.rounds, want) << "record_bytes " << record_bytes;
  }
}

TEST_F(Exchange, TinyRoundLimitTakesHundredsOfRoundsAndDeliversTheSame) {
  constexpr uint64_t kRecordBytes = 24, kLimit = 64;
  const ExchangeStats stats = RunAndCheck(Between100And400, 7, kRecordBytes, kLimit);
  const uint64_t most = MaxRemotePair(Between100And400, 7);
  if (ranks_ == 1) {
    EXPECT_EQ(stats.rounds, 0u) << "one rank: nothing to send";
  } else {
    // 64 bytes hold fewer than one 24-byte record per pair: one record per pair per round.
    EXPECT_GE(stats.rounds, 100u);
    EXPECT_EQ(stats.rounds, most);
  }
}

TEST_F(Exchange, KeptRecordsApartFromTheSendBufferArriveTheSame) {
  for (uint64_t limit : {uint64_t{1} << 30, uint64_t{64}}) {
    const ExchangeStats apart = RunAndCheck(Between100And400, 5, 24, limit, true);
    const ExchangeStats together = RunAndCheck(Between100And400, 5, 24, limit, false);
    EXPECT_EQ(apart.rounds, together.rounds) << "limit " << limit;
    EXPECT_EQ(apart.bytes_sent, together.bytes_sent) << "limit " << limit;
  }
}

TEST_F(Exchange, RoundLimitIsHonouredPerRound) {
  constexpr uint64_t kRecordBytes = 40, kLimit = 4096;
  const ExchangeStats stats = RunAndCheck(Between100And400, 3, kRecordBytes, kLimit);
  const uint64_t quota = RecordsPerPairPerRound(kLimit, kRecordBytes, ranks_);
  EXPECT_GE(quota, 1u);
  EXPECT_LE(quota * kRecordBytes * static_cast<uint64_t>(ranks_), kLimit)
      << "one round must stay under max_round_bytes";
  const uint64_t most = MaxRemotePair(Between100And400, 3);
  EXPECT_EQ(stats.rounds, ranks_ == 1 ? 0 : (most + quota - 1) / quota);
}

TEST_F(Exchange, RecordsPerPairPerRoundNeverStalls) {
  EXPECT_EQ(RecordsPerPairPerRound(1, 112, 4), 1u);
  EXPECT_EQ(RecordsPerPairPerRound(0, 112, 4), 1u);
  EXPECT_EQ(RecordsPerPairPerRound(uint64_t{1} << 62, 1, 1), uint64_t{INT32_MAX})
      << "a count passed to MPI must fit an int";
}

TEST_F(Exchange, ZeroRecords) {
  const ExchangeStats stats = RunAndCheck(None, 0, 40, 1 << 20);
  EXPECT_EQ(stats.rounds, 0u);
  EXPECT_EQ(stats.bytes_sent, 0u);
  EXPECT_EQ(stats.bytes_received, 0u);
  const ExchangeStats tiny = RunAndCheck(None, 0, 40, 1);
  EXPECT_EQ(tiny.rounds, 0u);
}

TEST_F(Exchange, EveryoneSendsToOneRank) {
  // 64 bytes hold less than one 40-byte record per pair: one record per pair per round.
  const ExchangeStats stats = RunAndCheck(AllToRankZero, 0, 40, 64);
  if (ranks_ > 1) {
    EXPECT_GE(stats.rounds, 100u);
  }
}

TEST_F(Exchange, RecordsToSelfNeverCrossMpi) {
  const ExchangeStats stats = RunAndCheck(OnlySelf, 0, 40, 64);
  EXPECT_EQ(stats.rounds, 0u);
  EXPECT_EQ(stats.bytes_sent, 0u);
}

TEST_F(Exchange, BadArgumentsFailOnEveryRank) {
  std::vector<uint64_t> wrong_size(static_cast<size_t>(ranks_) + 1, 0);
  absl::StatusOr<ExchangeResult> a = ExchangeRecords(comm_, nullptr, wrong_size, 40, 1 << 20);
  EXPECT_EQ(a.status().code(), absl::StatusCode::kInvalidArgument) << a.status();
  std::vector<uint64_t> zeros(static_cast<size_t>(ranks_), 0);
  absl::StatusOr<ExchangeResult> b = ExchangeRecords(comm_, nullptr, zeros, 0, 1 << 20);
  EXPECT_EQ(b.status().code(), absl::StatusCode::kInvalidArgument) << b.status();
}

// --- AgreeOnStatus ---

class Agree : public Exchange {};

TEST_F(Agree, AllOkIsOkEverywhere) { EXPECT_TRUE(AgreeOnStatus(comm_, absl::OkStatus()).ok()); }

TEST_F(Agree, OneFailingRankIsReportedByEveryRankAndNamed) {
  for (int bad = 0; bad < ranks_; ++bad) {
    const absl::Status mine =
        rank_ == bad ? absl::NotFoundError("mesh.bin: offset 64: boom on " + std::to_string(bad))
                     : absl::OkStatus();
    const absl::Status got = AgreeOnStatus(comm_, mine);
    EXPECT_EQ(got.code(), absl::StatusCode::kNotFound) << "failing rank " << bad;
    const std::string cause = "mesh.bin: offset 64: boom on " + std::to_string(bad);
    const std::string want = ranks_ == 1 ? cause : "rank " + std::to_string(bad) + ": " + cause;
    EXPECT_EQ(std::string(got.message()), want) << "failing rank " << bad;
  }
}

TEST_F(Agree, TheLowestFailingRankWins) {
  // The last rank and every odd rank fail with their own codes; rank 1 (or 0 alone) must win.
  absl::Status mine = absl::OkStatus();
  if (rank_ % 2 == 1) mine = absl::DataLossError("odd " + std::to_string(rank_));
  if (rank_ == ranks_ - 1) mine = absl::InternalError("last " + std::to_string(rank_));
  const absl::Status got = AgreeOnStatus(comm_, mine);
  int lowest = ranks_ - 1;
  if (ranks_ > 1) lowest = 1;
  const bool lowest_is_last = lowest == ranks_ - 1;
  EXPECT_EQ(got.code(), lowest_is_last ? absl::StatusCode::kInternal : absl::StatusCode::kDataLoss);
  const std::string cause = (lowest_is_last ? "last " : "odd ") + std::to_string(lowest);
  EXPECT_EQ(std::string(got.message()),
            ranks_ == 1 ? cause : "rank " + std::to_string(lowest) + ": " + cause);
}

TEST_F(Agree, EmptyAndLongMessagesTravelIntact) {
  const int bad = ranks_ - 1;
  const absl::Status empty = AgreeOnStatus(
      comm_, rank_ == bad ? absl::Status(absl::StatusCode::kAborted, "") : absl::OkStatus());
  EXPECT_EQ(empty.code(), absl::StatusCode::kAborted);
  std::string long_message(100000, 'x');
  for (size_t i = 0; i < long_message.size(); i += 97) long_message[i] = char('a' + i % 26);
  const absl::Status big = AgreeOnStatus(
      comm_, rank_ == bad ? absl::InvalidArgumentError(long_message) : absl::OkStatus());
  const std::string want =
      ranks_ == 1 ? long_message : "rank " + std::to_string(bad) + ": " + long_message;
  EXPECT_EQ(big.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(std::string(big.message()) == want)
      << "message of " << big.message().size() << " bytes arrived altered";
}

}  // namespace
}  // namespace mortar::partition
